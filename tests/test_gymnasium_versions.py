"""hydroarm on the gymnasium versions it declares: the floor in pyproject.toml and
the newest release tested (the venv itself holds the version RLlib pins).

Each version is installed once (``pip install --no-deps --target``, cached in
``.venv/gymnasium-versions/``) and put first on ``PYTHONPATH`` of a subprocess
that builds, checks and steps the environments. The release below the floor
fails at import: it has no ``AutoresetMode``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CACHE = ROOT / ".venv" / "gymnasium-versions"
NEWEST = "1.4.0"
"""The newest gymnasium release this suite is run against."""


def declared_floor() -> str:
    """The ``gymnasium>=X`` of pyproject.toml's dependencies (tomllib is 3.11+)."""
    text = (ROOT / "pyproject.toml").read_text()
    deps = text.split("dependencies = [", 1)[1].split("]", 1)[0]
    match = re.search(r'"gymnasium>=([0-9.]+)[,"]', deps)
    assert match, deps
    return match.group(1)


def _installed(version: str) -> Path:
    target = CACHE / version
    if not (target / "gymnasium").exists():
        subprocess.run(
            [sys.executable, "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
             "--no-deps", "--target", str(target), f"gymnasium=={version}"],
            check=True, capture_output=True, timeout=300,
        )  # fmt: skip
    return target


SCRIPT = r"""
import gymnasium as gym, numpy as np
from gymnasium.utils.env_checker import check_env
from packaging.version import Version
assert Version(gym.__version__) == Version(VERSION), gym.__version__
import hydroarm
env = gym.make("hydroarm/ResidualTracking-v0", duration=0.2)
check_env(env.unwrapped, skip_render_check=True)
obs, _ = env.reset(seed=1)
for _ in range(30):
    obs, r, term, trunc, info = env.step(np.zeros(2, dtype=np.float32))
    if term or trunc:
        obs, _ = env.reset()
assert np.isfinite(obs).all() and np.isfinite(r)
for mode in (gym.vector.AutoresetMode.NEXT_STEP, gym.vector.AutoresetMode.SAME_STEP):
    venv = gym.make_vec("hydroarm/Tracking-v0", num_envs=3, duration=0.05, autoreset_mode=mode)
    o, _ = venv.reset(seed=2)
    for _ in range(8):
        o, r, te, tr, info = venv.step(np.zeros((3, 2), dtype=np.float32))
    assert o.shape == (3, 22) and np.isfinite(o).all()
    assert venv.metadata["autoreset_mode"] == mode
res = hydroarm.evaluate("fteso-gftsmc", duration=0.1)
assert np.isfinite(res.metrics()["tracking_mean_abs"]).all()
print("ok", VERSION)
"""


def _run(version: str) -> subprocess.CompletedProcess[str]:
    target = _installed(version)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(target), str(ROOT / "python")])}
    return subprocess.run(
        [sys.executable, "-c", f"VERSION = {version!r}\n" + SCRIPT],
        capture_output=True, text=True, timeout=300, env=env,
    )  # fmt: skip


@pytest.mark.parametrize("which", ["floor", "newest"])
def test_environments_work_on_the_declared_gymnasium_versions(which: str) -> None:
    version = declared_floor() if which == "floor" else NEWEST
    res = _run(version)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.strip().endswith(f"ok {version}")


def test_the_floor_is_tight_the_release_before_it_lacks_autoreset_mode() -> None:
    major, minor = (int(x) for x in declared_floor().split(".")[:2])
    below = f"{major}.{minor - 1}.0"
    res = _run(below)
    assert res.returncode != 0
    assert "AutoresetMode" in res.stderr
