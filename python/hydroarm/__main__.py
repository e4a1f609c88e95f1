"""``python -m hydroarm``: the ``hydroarm`` command line."""

import sys

from hydroarm.cli import main

sys.exit(main())
