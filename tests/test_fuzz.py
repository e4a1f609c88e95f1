"""Property-based fuzzing of the configuration surface and the step API (hypothesis).

Every generated case either is refused with ``ConfigError`` naming a field it
changed, or builds, resets and steps with finite observations and rewards.
Actions that are refused (NaN, inf, wrong shape) raise and leave the state
untouched. The configurations are the default's leaves (nested ones, list
items and the scenario generators' kinds included), each replaced at random
by an ordinary, extreme, non-finite or ill-typed value, so new fields are
fuzzed without this file changing.

A few hundred cases run by default; ``pytest -m slow tests/test_fuzz.py``
runs 10⁴ (``HYDROARM_FUZZ_EXAMPLES`` sets the count).
"""

from __future__ import annotations

import copy
import json
import math
import os
import re
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from hydroarm import ConfigError, HydroarmError, _native

DEFAULTS: dict[str, Any] = json.loads(_native.default_env_config("tracking", "residual"))
# Fields that only choose how the batch runs, fuzzed by the step cases instead.
RUNTIME = {"autoreset", "num_threads", "instruction_set"}


def _leaves(node: Any, path: str) -> Iterator[tuple[str, Any]]:
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, f"{path}.{key}" if path else key)
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from _leaves(value, f"{path}[{i}]")
    yield path, node


LEAVES = [
    (p, v) for p, v in _leaves(DEFAULTS, "") if p and p.split(".")[0].split("[")[0] not in RUNTIME
]

EXTREME_FLOATS = [
    0.0, -0.0, -1.0, 1e-300, 5e-324, -5e-324, 1e-12, 1e12, 1e300, -1e300,
    math.inf, -math.inf, math.nan, 2.0**53, 1e6, -1e6,
]  # fmt: skip
OTHER_KINDS = {
    "reference": [
        {"kind": "paper"},
        {"kind": "multi_sine"},
        {"kind": "point_to_point"},
    ],
    "disturbance": [
        {"kind": "paper"},
        {"kind": "none"},
        {"kind": "ornstein_uhlenbeck"},
        {"kind": "impulses"},
        {"kind": "bias"},
    ],
}


def _value_for(default: Any) -> st.SearchStrategy[Any]:
    """Replacement values for a leaf whose default is ``default``."""
    weird = st.sampled_from([None, "x", [], {}, True, [1.0, 2.0, 3.0]])
    if isinstance(default, bool):
        return st.one_of(st.booleans(), weird)
    if isinstance(default, int):
        return st.one_of(
            st.integers(-3, 3 * max(default, 1)),
            st.sampled_from([0, -1, 2**31, 2**63 - 1, 2**64, -(2**63)]),
            st.sampled_from(EXTREME_FLOATS),
            weird,
        )
    if isinstance(default, float):
        near = abs(default) if default != 0 else 1.0
        return st.one_of(
            st.floats(-10 * near, 10 * near),
            st.floats(allow_nan=True, allow_infinity=True),
            st.sampled_from(EXTREME_FLOATS),
            weird,
        )
    if isinstance(default, str):
        return st.one_of(st.sampled_from([default, "", "bogus", "fteso-smc", "eso-gftsmc"]), weird)
    return weird


@st.composite
def configs(draw: st.DrawFn) -> tuple[dict[str, Any], list[str]]:
    """A configuration patch and the dotted paths it changed."""
    config = copy.deepcopy(DEFAULTS)
    changed: list[str] = []
    for _ in range(draw(st.integers(1, 3))):
        if draw(st.booleans()) and draw(st.integers(0, 4)) == 0:
            section = draw(st.sampled_from(sorted(OTHER_KINDS)))
            config[section] = copy.deepcopy(draw(st.sampled_from(OTHER_KINDS[section])))
            changed.append(section)
            continue
        path, default = draw(st.sampled_from(LEAVES))
        if _set(config, path, draw(_value_for(default))):
            changed.append(path)
    config = {k: v for k, v in config.items() if k not in RUNTIME}
    # Keep the accepted cases cheap: short episodes unless the case changed it.
    if not any(p.startswith("duration") for p in changed):
        config["duration"] = 0.05
    return config, changed


def _set(config: dict[str, Any], path: str, value: Any) -> bool:
    """``config[path] = value``; False if an earlier change removed the path."""
    parts = re.findall(r"[^.\[\]]+|\[\d+\]", path)
    node: Any = config
    for part in parts[:-1]:
        try:
            node = node[int(part[1:-1])] if part.startswith("[") else node[part]
        except (KeyError, IndexError, TypeError):
            return False
    last = parts[-1]
    try:
        if last.startswith("["):
            node[int(last[1:-1])] = value
        else:
            if not isinstance(node, dict) or last not in node:
                return False
            node[last] = value
    except (IndexError, TypeError):
        return False
    return True


def _names_a_changed_field(message: str, changed: list[str]) -> bool:
    for path in changed:
        candidates = {path, re.sub(r"\[\d+\]$", "", path)}
        parts = path.split(".")
        candidates.update(".".join(parts[:i]) for i in range(1, len(parts)))
        candidates.update(re.sub(r"\[\d+\]", "", c) for c in list(candidates))
        if any(f"`{c}" in message for c in candidates if c):
            return True
    return False


def _steps(config: dict[str, Any], num_envs: int) -> int:
    ticks = int(config.get("frame_skip", 100)) * int(config.get("n_sub", 1)) * num_envs
    return max(1, min(8, 400_000 // max(ticks, 1)))


def check_case(
    case: tuple[dict[str, Any], list[str]],
    num_envs: int,
    num_threads: int,
    mode: str,
    seed: int,
) -> str:
    """Builds and steps one case; returns "refused" or "stepped", or fails the test."""
    config, changed = case
    try:
        envs = gym.make_vec(
            "hydroarm/ResidualTracking-v0",
            num_envs=num_envs,
            num_threads=num_threads,
            autoreset_mode=gym.vector.AutoresetMode[mode],
            **config,
        )
    except ConfigError as exc:
        assert _names_a_changed_field(str(exc), changed), (str(exc), changed)
        return "refused"
    rng = np.random.default_rng(seed)
    obs, _ = envs.reset(seed=seed)
    assert np.isfinite(obs).all(), (config, changed)
    for k in range(_steps(config, num_envs)):
        bad = k % 3 == 1
        if bad:
            before = np.array(envs.unwrapped.state, copy=True)
            kind = rng.integers(4)
            if kind == 0:
                action = np.full((num_envs, 2), np.nan, dtype=np.float32)
            elif kind == 1:
                action = np.full((num_envs, 2), np.inf, dtype=np.float32)
            elif kind == 2:
                action = np.zeros((num_envs, 3), dtype=np.float32)
            else:
                action = np.zeros((num_envs + 1, 2), dtype=np.float32)
            with pytest.raises((ValueError, HydroarmError)):
                envs.step(action)
            after = np.array(envs.unwrapped.state)
            for b, a in zip(before, after, strict=True):
                np.testing.assert_array_equal(b, a)
            continue
        scale = [1.0, 1e6, 3e38][int(rng.integers(3))]
        action = (rng.uniform(-1, 1, size=(num_envs, 2)) * scale).astype(np.float32)
        obs, reward, terminated, truncated, info = envs.step(action)
        assert np.isfinite(obs).all(), (config, changed)
        assert np.isfinite(reward).all(), (config, changed)
    envs.close()
    return "stepped"


EXAMPLES = int(os.environ.get("HYDROARM_FUZZ_EXAMPLES", "300"))
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    derandomize=True,
)


CASES = {
    "case": configs(),
    "num_envs": st.integers(1, 20),
    "num_threads": st.integers(0, 3),
    "mode": st.sampled_from(["NEXT_STEP", "SAME_STEP"]),
    "seed": st.integers(0, 2**32 - 1),
}


@FUZZ
@given(**CASES)
def test_every_configuration_is_refused_naming_a_field_or_steps_finite(
    case: tuple[dict[str, Any], list[str]], num_envs: int, num_threads: int, mode: str, seed: int
) -> None:
    event(check_case(case, num_envs, num_threads, mode, seed))


@pytest.mark.slow
@settings(FUZZ, max_examples=int(os.environ.get("HYDROARM_FUZZ_EXAMPLES", "10000")))
@given(**CASES)
def test_fuzz_slow(
    case: tuple[dict[str, Any], list[str]], num_envs: int, num_threads: int, mode: str, seed: int
) -> None:
    event(check_case(case, num_envs, num_threads, mode, seed))


def test_the_leaves_cover_every_nested_field() -> None:
    paths = {p for p, _ in LEAVES}
    for needle in (
        "reward.w_u",
        "reference.max_angle",
        "initial_state.theta[1]",
        "law_params.k1[0]",
        "observer_params.k3",
        "plant.rho",
        "sensor_noise",
    ):
        assert needle in paths, needle  # fmt: skip
