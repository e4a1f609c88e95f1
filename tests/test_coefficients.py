"""The kernel's polynomial coefficients (crates/hydroarm-numerics/src/fast.rs)
are those that crates/hydroarm-numerics/coefficients.py computes and checks."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

pytest.importorskip("mpmath")

ROOT = Path(__file__).resolve().parent.parent
FAST_RS = ROOT / "crates" / "hydroarm-numerics" / "src" / "fast.rs"
SCRIPT = ROOT / "crates" / "hydroarm-numerics" / "coefficients.py"


def _script():
    spec = importlib.util.spec_from_file_location("coefficients", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _rust_array(name: str) -> list[float]:
    """The values of `const NAME: [f64; n] = [...]` in fast.rs."""
    match = re.search(
        rf"const {name}: \[f64; (\d+)\] = \[(.*?)\];", FAST_RS.read_text(encoding="utf-8"), re.S
    )
    assert match, name
    values = []
    for item in match.group(2).split(","):
        item = item.strip().replace("_", "")
        if not item:
            continue
        # An entry is a literal or a literal halved (`x / 2.0`).
        parts = [p.strip() for p in item.split("/")]
        value = float(parts[0])
        for divisor in parts[1:]:
            value /= float(divisor)
        values.append(value)
    assert len(values) == int(match.group(1)), name
    return values


def test_rust_constants_are_the_scripts() -> None:
    c = _script()
    assert _rust_array("SIN_MINIMAX") == c.SIN
    assert _rust_array("COS_MINIMAX") == c.COS
    assert _rust_array("ATANH_MINIMAX") == c.ATANH
    assert _rust_array("EXP_CHEBYSHEV") == c.exp_coefficients()


def test_the_script_checks_every_set(capsys: pytest.CaptureFixture[str]) -> None:
    _script().main()  # asserts each error bound
    out = capsys.readouterr().out
    assert out.count(": ") == 5  # the exp coefficients and four errors
