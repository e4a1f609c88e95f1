"""Every Python example in README.md runs as written and does what its comments say."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import hydroarm

README = Path(__file__).resolve().parent.parent / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)


def _evaluate(ns: dict[str, Any], out: str, files: set[str]) -> None:
    result, mismatch = ns["result"], ns["mismatch"]
    assert result.traces["tau"].shape == (20001, 2)  # one row per tick of 2 s at 1e-4 s
    assert "(20001, 2)" in out.splitlines()
    assert len(result.metrics()["tracking_mean_abs"]) == 2
    assert mismatch.traces["tau"].shape == (20001, 2)
    # A different true arm and sensor noise: a different run.
    assert not np.array_equal(mismatch.traces["theta"], result.traces["theta"])
    assert str(hydroarm.list_baselines()[:5]) in out
    assert tuple(hydroarm.list_baselines()[:5]) == hydroarm.PAPER_BASELINES


def _single(ns: dict[str, Any], out: str, files: set[str]) -> None:
    obs, info, frame = ns["obs"], ns["info"], ns["frame"]
    assert obs.shape == (22,) and obs.dtype == np.float32
    assert ns["truncated"] and not ns["terminated"]  # the loop ran to the episode's end
    assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8
    rms = info["episode_metrics"]["tracking_rms"]
    assert f"tracking RMS (rad): {rms}" in out and len(rms) == 2


def _vector(ns: dict[str, Any], out: str, files: set[str]) -> None:
    # 100 steps of 50-step episodes: episodes ended, ``rms`` has a row for
    # each environment whose episode ended at that step.
    assert ns["obs"].shape == (64, 22) and ns["obs"].dtype == np.float32
    rms = ns["rms"]
    assert rms.ndim == 2 and 1 <= rms.shape[0] <= 64 and rms.shape[1] == 2
    assert np.isfinite(rms).all() and (rms > 0).all()


def _sb3(ns: dict[str, Any], out: str, files: set[str]) -> None:
    assert {"ppo_residual_tracking.zip", "vecnormalize.pkl"} <= files
    assert ns["action"].shape == (4, 2) and (np.abs(ns["action"]) <= 1.0).all()


def _plant(ns: dict[str, Any], out: str, files: set[str]) -> None:
    plant, x, d = ns["plant"], ns["x"], ns["d"]
    assert plant.params.payload_mass == 0.5
    assert x.shape == (4,) and np.isfinite(x).all()
    # From rest the arm sinks under its weight: the step moved it.
    assert not np.array_equal(x, np.zeros(4))
    assert np.array_equal(x, plant.rk4_step(np.zeros(4), np.zeros(2), d, dt=1e-3))


def _native_batch(ns: dict[str, Any], out: str, files: set[str]) -> None:
    assert "20.0" in out.splitlines()
    assert ns["config"] == {"reward": {"w_u": 0.1}, "randomize": {"cd": [0.8, 1.6]}}
    batch, state, out = ns["batch"], ns["state"], ns["out"]
    assert out.obs.shape == (8, 22) and batch.episode_steps == 50
    row = out.render_state[0]
    assert np.array_equal(ns["error"], row[4:6] - row[0:2])
    assert state.t == pytest.approx(0.01) and state.t == row[8]


def _snapshot(ns: dict[str, Any], out: str, files: set[str]) -> None:
    # The example asserts the replay itself; the rewards are of a moving arm.
    first = ns["first"]
    assert len(first) == 5 and len(set(first)) == 5
    assert isinstance(ns["state"], hydroarm.EnvState)


# What each kind of example must leave behind, found by a call it makes.
CHECKS: dict[str, Callable[[dict[str, Any], str, set[str]], None]] = {
    "hydroarm.evaluate(": _evaluate,
    "gym.make(": _single,
    "gym.make_vec(": _vector,
    "hydroarm.sb3.make_vec_env(": _sb3,
    "hydroarm.Plant(": _plant,
    "native_batch(": _native_batch,
    "env.get_state(": _snapshot,
}


def test_readme_has_the_promised_examples() -> None:
    for needle in CHECKS:
        assert sum(needle in block for block in BLOCKS) == 1, needle


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_example_runs(
    index: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    block = BLOCKS[index]
    checks = [check for needle, check in CHECKS.items() if needle in block]
    assert checks, f"README.md block {index} has no check here: add one to CHECKS"
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)  # two cores: more threads only contend
    monkeypatch.chdir(tmp_path)  # examples may save files
    namespace: dict[str, Any] = {"__name__": "__readme__"}
    exec(compile(block, f"README.md block {index}", "exec"), namespace)
    out = capsys.readouterr().out
    files = {p.name for p in tmp_path.iterdir()}
    for check in checks:
        check(namespace, out, files)
