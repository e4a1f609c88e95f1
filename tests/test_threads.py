"""The automatic thread count (``num_threads=0``, the default): the cores the
process may use for large batches, one thread for calls too small to split,
and never more than ``RAYON_NUM_THREADS`` / ``OMP_NUM_THREADS`` allow. Each
case runs in a subprocess, so its environment variables and CPU affinity are
its own."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable

import numpy as np
import pytest

from hydroarm import _native
from hydroarm.envs import native_batch

CAPS = ("RAYON_NUM_THREADS", "OMP_NUM_THREADS")
CORES = len(os.sched_getaffinity(0))


def threads(
    variables: dict[str, str],
    num_envs: int = 4096,
    frame_skip: int = 100,
    num_threads: int = 0,
    preexec: Callable[[], None] | None = None,
) -> int:
    """``num_threads`` of a native batch built in a fresh process."""
    patch = json.dumps({"frame_skip": frame_skip, "num_threads": num_threads})
    code = f"from hydroarm import _native; print(_native.VecEnv({num_envs}, {patch!r}).num_threads)"
    env = {k: v for k, v in os.environ.items() if k not in CAPS} | variables
    done = subprocess.run(
        [sys.executable, "-c", code],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        preexec_fn=preexec,
    )
    return int(done.stdout.strip())


def test_large_batches_use_every_core_and_small_calls_one_thread() -> None:
    assert threads({}) == CORES
    assert threads({}, num_envs=16, frame_skip=1) == 1
    # 48 environments are three blocks of 16: no more than three threads.
    assert threads({}, num_envs=48, frame_skip=10_000) == min(CORES, 3)


@pytest.mark.parametrize("name", CAPS)
def test_the_usual_variables_cap_the_count(name: str) -> None:
    assert threads({name: "1"}) == 1
    # Not a positive integer: ignored.
    assert threads({name: "0"}) == CORES
    assert threads({name: "many"}) == CORES


def test_the_cpu_affinity_caps_the_count() -> None:
    assert threads({}, preexec=lambda: os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})) == 1


def test_an_explicit_setting_wins_over_the_variables() -> None:
    assert threads({"OMP_NUM_THREADS": "1"}, num_threads=2) == 2
    assert threads({}, num_threads=1) == 1


def test_the_automatic_count_gives_the_same_bits_as_one_thread() -> None:
    def run(num_threads: int) -> tuple[np.ndarray, np.ndarray]:
        batch = native_batch(256, control="residual", num_threads=num_threads, sensor_noise=1e-4)
        assert num_threads == 0 or batch.num_threads == num_threads
        batch.reset(seed=7)
        out = batch.buffers()
        rng = np.random.default_rng(0)
        for _ in range(5):
            batch.step(rng.uniform(-1, 1, size=(256, 2)))
        return out["obs"].copy(), out["rewards"].copy()

    serial = run(1)
    for other in (run(0), run(2)):
        assert np.array_equal(other[0], serial[0]) and np.array_equal(other[1], serial[1])
    assert _native.VecEnv(1).num_threads == 1
