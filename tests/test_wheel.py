"""The wheel as users install it: ``maturin build`` makes one abi3 wheel for
CPython >= 3.10, and a fresh venv holding only that wheel and its declared
dependencies makes an environment, steps it and runs ``hydroarm.evaluate``.

The build reuses the release artefacts of ``make develop`` (same features and
profile), so it costs a link and a zip; the venv's packages come from pip's cache.
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

SCRIPT = """
import json, math, sys
import gymnasium as gym
import hydroarm
env = gym.make("hydroarm/Tracking-v0", duration=0.2)
obs, _ = env.reset(seed=0)
obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
result = hydroarm.evaluate("fteso-gftsmc", duration=1.0)
print(json.dumps({
    "module": hydroarm._native.__file__,
    "finite": bool(all(math.isfinite(x) for x in obs) and math.isfinite(reward)),
    "isa": hydroarm.envs.default_config()["instruction_set"],
    "error": result.metrics()["tracking_mean_abs"],
}))
"""


def test_the_abi3_wheel_installs_alone_and_runs(tmp_path: Path) -> None:
    dist = tmp_path / "dist"
    maturin = Path(sys.executable).parent / "maturin"
    subprocess.run(
        [str(maturin), "build", "--release", "--quiet", "--out", str(dist)],
        cwd=ROOT,
        check=True,
        capture_output=True,
    )
    wheels = list(dist.glob("*.whl"))
    assert len(wheels) == 1, wheels
    wheel = wheels[0]
    assert "-cp310-abi3-" in wheel.name, wheel.name
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
    assert "hydroarm/_native.abi3.so" in names, names
    assert not any("cpython-" in n for n in names), names

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run(
        [str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check", str(wheel)],
        check=True,
        capture_output=True,
    )
    # Run outside the checkout, so that nothing but the installed wheel is importable.
    done = subprocess.run(
        [str(python), "-c", SCRIPT], cwd=tmp_path, check=True, capture_output=True, text=True
    )
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["module"].startswith(str(venv)), out
    assert out["finite"]
    assert out["isa"] == "auto"
    assert 0.0 < out["error"][0] < 0.1 and 0.0 < out["error"][1] < 0.1, out
