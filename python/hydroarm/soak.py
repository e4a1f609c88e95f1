"""A soak run of the vector environment: many steps, frequent resets, randomisation,
sensor noise and random actions, with the process's memory reported at intervals.

:func:`run_soak` steps ``gymnasium.make_vec("hydroarm/ResidualTracking-v0", ...)``
(the public surface a training loop uses) with short episodes, so that every
environment resets every few steps, and records the resident set size (RSS,
from ``/proc/self/statm``) every ``interval`` env-steps. It also counts
non-finite observations or rewards (there must be none) and episodes. A leak
shows as RSS growing with the steps; a healthy run is flat after warm-up. It
is a benchmark, not a test: ``hydroarm soak`` runs it.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["SoakResult", "format_soak", "rss_mib", "run_soak"]

SOAK_KWARGS: dict[str, Any] = {
    "duration": 0.01,
    "frame_skip": 10,
    "sensor_noise": 1e-4,
    "randomize": {"cd": [0.84, 1.56], "cm": [0.7, 1.3], "payload_mass": [0.0, 0.5]},
}
"""The soak's environment: 10 ms episodes of 10 agent steps of 10 ticks (each
environment resets every 11 calls: its 10 steps and the next-step autoreset),
the ``hard`` set's randomisation and sensor noise."""


def rss_mib() -> float:
    """The current resident set size of this process, MiB (``/proc/self/statm``)."""
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


@dataclass
class SoakResult:
    """What a soak run measured."""

    num_envs: int
    num_threads: int
    env_steps: int
    episodes: int
    non_finite: int
    seconds: float
    samples: list[tuple[int, float, float]] = field(default_factory=list)
    """(env-steps so far, seconds so far, RSS MiB) at each interval."""

    @property
    def rss_growth_mib(self) -> float:
        """RSS at the end minus RSS after the first interval (the warm-up)."""
        if len(self.samples) < 2:
            return 0.0
        return self.samples[-1][2] - self.samples[0][2]


def run_soak(
    env_steps: int,
    num_envs: int = 1024,
    *,
    num_threads: int = 1,
    interval: int = 10_000_000,
    seed: int = 0,
    progress: Callable[[tuple[int, float, float]], None] | None = None,
) -> SoakResult:
    """Steps ``num_envs`` environments until ``env_steps`` env-steps have run."""
    import gymnasium as gym

    import hydroarm  # noqa: F401 (registers the ids)

    envs = gym.make_vec(
        "hydroarm/ResidualTracking-v0",
        num_envs=num_envs,
        num_threads=num_threads,
        **SOAK_KWARGS,
    )
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, size=(64, num_envs, 2)).astype(np.float32)
    obs, _ = envs.reset(seed=seed)
    steps = episodes = non_finite = 0
    next_sample = interval
    result = SoakResult(num_envs, num_threads, 0, 0, 0, 0.0)
    start = time.perf_counter()
    k = 0
    while steps < env_steps:
        obs, reward, terminated, truncated, _ = envs.step(actions[k % len(actions)])
        k += 1
        steps += num_envs
        episodes += int(np.count_nonzero(terminated | truncated))
        if not (np.isfinite(obs).all() and np.isfinite(reward).all()):
            non_finite += 1
        if steps >= next_sample or steps >= env_steps:
            next_sample += interval
            sample = (steps, time.perf_counter() - start, rss_mib())
            result.samples.append(sample)
            if progress is not None:
                progress(sample)
    envs.close()
    result.env_steps = steps
    result.episodes = episodes
    result.non_finite = non_finite
    result.seconds = time.perf_counter() - start
    return result


def format_soak(result: SoakResult) -> str:
    """The soak's table: RSS at each interval, then the totals."""
    lines = [
        f"soak: {result.num_envs} environments, {result.num_threads} thread(s), "
        f"{SOAK_KWARGS['frame_skip']} ticks per env-step, "
        f"{SOAK_KWARGS['duration'] * 1e3:g} ms episodes, randomised plant, sensor noise",
        f"{'env-steps':>14}  {'seconds':>9}  {'RSS MiB':>9}",
    ]
    for steps, seconds, rss in result.samples:
        lines.append(f"{steps:>14,}  {seconds:>9.1f}  {rss:>9.1f}")
    lines.append(
        f"{result.env_steps:,} env-steps, {result.episodes:,} episodes in "
        f"{result.seconds:.0f} s ({result.env_steps / max(result.seconds, 1e-9):,.0f} "
        f"env-steps/s); RSS growth after the first interval {result.rss_growth_mib:+.1f} MiB; "
        f"non-finite outputs: {result.non_finite}"
    )
    return "\n".join(lines)
