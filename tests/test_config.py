"""Keyword arguments → native configuration: ``hydroarm.envs.to_native_json``,
``native_batch`` and ``default_config`` (``hydroarm.envs.config``)."""

from __future__ import annotations

import json
import math
from enum import Enum
from typing import Any

import numpy as np
import pytest

import hydroarm
from hydroarm import ConfigError, PlantParams, _native
from hydroarm.envs import (
    CONFIG_FIELDS,
    TASKS,
    NativeOutputs,
    default_config,
    native_batch,
    to_native_json,
)
from hydroarm.evaluate import to_json


class _Control(Enum):
    RESIDUAL = "residual"


@pytest.mark.parametrize(
    ("config", "path"),
    [
        ({"duration": math.nan}, "`duration` = nan"),
        ({"reward": {"w_u": math.inf}}, "`reward.w_u` = inf"),
        ({"randomize": {"cd": [0.8, -math.inf]}}, "`randomize.cd[1]` = -inf"),
        ({"randomize": {"cd": (0.8, np.float32("nan"))}}, "`randomize.cd[1]` = nan"),
        ({"initial_state": {"theta": np.array([0.0, np.nan])}}, "`initial_state.theta[1]` = nan"),
        (
            {"scenario": {"disturbance": {"kind": "bias", "value": [1.0, math.nan]}}},
            "`scenario.disturbance.value[1]` = nan",
        ),
    ],
)
def test_non_finite_numbers_raise_naming_their_path(config: dict[str, Any], path: str) -> None:
    with pytest.raises(ConfigError) as raised:
        to_native_json(config)
    assert str(raised.value) == f"invalid config {path}: must be finite"


@pytest.mark.parametrize(
    ("config", "needle"),
    [
        ({"plant": object()}, "`plant`: a object is not a configuration value"),
        ({"reward": {"w_u": 1j}}, "`reward.w_u`: a complex"),
        ({"reward": {1: 0.1}}, "`reward`: keys must be strings, got 1"),
        ({2: 0.1}, "keys must be strings, got 2"),
    ],
)
def test_values_json_cannot_hold_raise_naming_their_path(config: Any, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        to_native_json(config)


def test_python_and_numpy_values_become_plain_json() -> None:
    plant = PlantParams(payload_mass=0.5)
    text = to_native_json(
        {
            "plant": plant,
            "control": _Control.RESIDUAL,
            "frame_skip": np.int64(50),
            "sensor_noise": np.float32(0.25),
            "randomize": {"cd": (0.8, 1.6), "m1": np.array([0.9, 1.1])},
            "continuous_disturbance": np.bool_(False),
            "limiter": None,
        }
    )
    assert json.loads(text) == {
        "plant": plant.to_dict(),
        "control": "residual",
        "frame_skip": 50,
        "sensor_noise": 0.25,
        "randomize": {"cd": [0.8, 1.6], "m1": [0.9, 1.1]},
        "continuous_disturbance": False,
        "limiter": None,
    }
    assert "NaN" not in text and "Infinity" not in text


def test_floats_keep_every_bit() -> None:
    value = 0.1 + 0.2  # 0.30000000000000004: not its shortest neighbour
    assert json.loads(to_native_json({"residual_scale": value}))["residual_scale"] == value
    assert json.loads(to_native_json({"residual_scale": np.float64(value)})) == {
        "residual_scale": value
    }


def test_the_native_layer_reads_what_it_writes() -> None:
    config = {
        "plant": PlantParams(payload_mass=0.5),
        "randomize": {"cd": (0.8, 1.6)},
        "reward": {"w_u": np.float64(0.1)},
        "frame_skip": np.int32(20),
        "control": "residual",
    }
    resolved = json.loads(_native.VecEnv(1, to_native_json(config), "tracking").config)
    assert resolved["plant"] == PlantParams(payload_mass=0.5).to_dict()
    assert resolved["randomize"]["cd"] == [0.8, 1.6]
    assert resolved["reward"]["w_u"] == 0.1
    assert resolved["frame_skip"] == 20
    assert resolved["control"] == "residual"


def test_evaluate_and_the_environments_share_the_conversion() -> None:
    assert to_json is to_native_json
    scenario = {"reference": {"kind": "paper"}, "disturbance": {"value": [0.0, math.nan]}}
    with pytest.raises(ConfigError, match=r"`scenario.disturbance.value\[1\]` = nan"):
        hydroarm.evaluate(scenario=scenario, duration=0.01)
    with pytest.raises(ConfigError, match=r"`randomize.cd\[0\]` = nan"):
        hydroarm.TrackingEnv(randomize={"cd": [math.nan, 1.0]})
    # numpy values reach the native run as their plain values.
    a = hydroarm.evaluate(duration=0.05, initial_state=[0.1, 0.0, 0.0, 0.0], seed=np.int64(3))
    b = hydroarm.evaluate(duration=0.05, initial_state=[0.1, 0.0, 0.0, 0.0], seed=3)
    assert a.config == b.config and np.array_equal(a.traces["theta"], b.traces["theta"])


# -- native_batch and default_config ------------------------------------------


def test_native_batch_steps_as_the_environments() -> None:
    kwargs: dict[str, Any] = {"duration": 0.3, "control": "residual", "reward": {"w_u": 0.1}}
    batch = native_batch(2, "tracking", **kwargs)
    batch.reset(seeds=[3, 4])
    out = NativeOutputs.of(batch)
    singles = [hydroarm.TrackingEnv(**kwargs) for _ in range(2)]
    first = [env.reset(seed=3 + i)[0] for i, env in enumerate(singles)]
    assert np.array_equal(out.obs, np.stack(first))
    rng = np.random.default_rng(0)
    for _ in range(batch.episode_steps):
        actions = rng.uniform(-1, 1, size=(2, 2))
        batch.step(actions)
        for i, env in enumerate(singles):
            obs, reward, terminated, truncated, _ = env.step(actions[i])
            assert np.array_equal(out.obs[i], obs) and out.rewards[i] == reward
            assert (out.terminated[i], out.truncated[i]) == (terminated, truncated)
    assert out.truncated.all()
    metrics = batch.episode_metrics(1)
    assert metrics["samples"] == 3000  # 30 agent steps of 100 control ticks
    # assert_equal: NaN (the recovery time without an impulse) equals NaN.
    np.testing.assert_equal(
        {k: list(v) for k, v in metrics.items() if k != "samples"},
        singles[1].episode_metrics(),
    )
    assert json.loads(batch.config) == singles[0].config | {"autoreset": "next_step"}


def test_ou_generator_draws_the_default_scenarios_noise() -> None:
    # ou_generator="chacha8" is the default scenario with its noise term's
    # generator set: the same bits, and other noise than the default's
    # (splitmix).
    disturbance = default_config("tracking")["disturbance"]
    kinds = [term["kind"] for term in disturbance["terms"]]
    assert kinds.count("ornstein_uhlenbeck") == 1
    for term in disturbance["terms"]:
        if term["kind"] == "ornstein_uhlenbeck":
            assert term["generator"] == "splitmix"
            term["generator"] = "chacha8"

    def rollout(**kwargs: Any) -> np.ndarray:
        batch = native_batch(3, "tracking", duration=0.2, control="residual", **kwargs)
        batch.reset(seeds=[5, 6, 7])
        out = NativeOutputs.of(batch)
        rows = []
        for _ in range(batch.episode_steps):
            batch.step(np.zeros((3, 2)))
            rows.append(out.obs.copy())
        return np.stack(rows)

    chacha8 = rollout(ou_generator="chacha8")
    np.testing.assert_array_equal(rollout(disturbance=disturbance), chacha8)
    assert not np.array_equal(rollout(), chacha8)
    np.testing.assert_array_equal(rollout(ou_generator="splitmix"), rollout())
    assert json.loads(native_batch(1, ou_generator="splitmix").config)["ou_generator"] == "splitmix"
    assert default_config()["ou_generator"] is None
    assert default_config()["sensor_noise_generator"] == "splitmix"
    with pytest.raises(ConfigError, match="ou_generator"):
        native_batch(1, ou_generator="pcg64")


def test_native_batch_takes_the_autoreset_field() -> None:
    batch = native_batch(1, "paper", duration=0.02, autoreset="same_step")
    assert json.loads(batch.config)["autoreset"] == "same_step"
    batch.reset(seed=0)
    batch.step(np.zeros((1, 2)))
    batch.step(np.zeros((1, 2)))
    out = NativeOutputs.of(batch)
    assert out.truncated[0] and out.has_final[0]  # the same step reset it


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: native_batch(0), "invalid config `num_envs` = 0: must be at least 1"),
        (lambda: native_batch(True), "invalid config `num_envs` = True: must be an int"),
        (lambda: native_batch(1, "storm"), "invalid config `task` = 'storm'"),
        (lambda: native_batch(1, rewrad={}), "unknown config field `rewrad`"),
        (lambda: native_batch(1, reward={"w_u": math.nan}), "`reward.w_u` = nan"),
        (lambda: native_batch(1, duration=-1.0), "`duration`"),
        (lambda: native_batch(1, autoreset="sometimes"), "`autoreset`"),
    ],
)
def test_native_batch_names_what_is_wrong(call: Any, message: str) -> None:
    with pytest.raises(ConfigError) as raised:
        call()
    assert message in str(raised.value)


def test_default_config_is_the_native_default() -> None:
    for task in TASKS:
        for control in ("direct", "residual"):
            config = default_config(task, control)
            assert config == json.loads(_native.default_env_config(task, control))
            assert config["control"] == control
            assert tuple(config) == CONFIG_FIELDS
    assert default_config() == default_config("tracking", "direct")
    assert default_config("paper")["reference"] != default_config("tracking")["reference"]
    fresh = default_config()
    fresh["reward"]["w_u"] = 99.0
    assert default_config()["reward"]["w_u"] != 99.0
    with pytest.raises(ConfigError, match="`task` = 'storm'"):
        default_config("storm")
