"""The wheel as users install it: ``maturin build`` makes one abi3 wheel for
CPython >= 3.10, and a fresh venv holding only that wheel and its declared
dependencies makes an environment, steps it and runs ``hydroarm.evaluate``.

The build reuses the artefacts of ``make develop`` (same features, and the cargo
profile the Makefile names in ``HYDROARM_CARGO_PROFILE``: ``checked`` under
``make test``, else ``release``), so it costs a link and a zip; the venv's packages
come from pip's cache.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROFILE = os.environ.get("HYDROARM_CARGO_PROFILE", "release")

SCRIPT = """
import json, math, sys
import gymnasium as gym
import numpy as np
import hydroarm
env = gym.make("hydroarm/Tracking-v0", duration=0.2)
obs, _ = env.reset(seed=0)
obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
result = hydroarm.evaluate("fteso-gftsmc", duration=1.0)
# The run-time dispatch: every instruction set the CPU has gives baseline's bits.
flags = open("/proc/cpuinfo").read().split()
wanted = {"avx2": ["avx2", "fma"], "avx512": ["avx512f", "avx512dq", "avx512vl", "avx2", "fma"]}
same = {}
for isa in ["baseline"] + [k for k, need in wanted.items() if all(f in flags for f in need)]:
    batch = hydroarm.envs.native_batch(16, control="residual", instruction_set=isa)
    batch.reset(seed=3)
    batch.step(np.full((16, 2), 0.2))
    same[isa] = batch.buffers()["obs"].tobytes()
print(json.dumps({
    "module": hydroarm._native.__file__,
    "finite": bool(all(math.isfinite(x) for x in obs) and math.isfinite(reward)),
    "isas": sorted(same),
    "same_bits": len(set(same.values())) == 1,
    "error": result.metrics()["tracking_mean_abs"],
}))
"""


def test_the_abi3_wheel_installs_alone_and_runs(tmp_path: Path) -> None:
    dist = tmp_path / "dist"
    maturin = Path(sys.executable).parent / "maturin"
    subprocess.run(
        [str(maturin), "build", "--profile", PROFILE, "--quiet", "--out", str(dist)],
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
    flags = Path("/proc/cpuinfo").read_text().split()
    assert ("avx2" in out["isas"]) == ("avx2" in flags and "fma" in flags), out
    assert out["same_bits"], out
    assert 0.0 < out["error"][0] < 0.1 and 0.0 < out["error"][1] < 0.1, out
