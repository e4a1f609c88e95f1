"""Keyword arguments → native configuration: ``hydroarm.envs.to_native_json`` and
the helpers of ``hydroarm.envs.config``."""

from __future__ import annotations

import json
import math
from enum import Enum
from typing import Any

import numpy as np
import pytest

import hydroarm
from hydroarm import ConfigError, PlantParams, _native
from hydroarm.envs import to_native_json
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
