"""The public helpers of ``hydroarm.envs`` (named render state, action checks,
autoreset modes, exports) and that ``hydroarm.sb3`` and ``agents/`` use only
public names."""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import load_env_creator
from gymnasium.vector import AutoresetMode

import hydroarm
import hydroarm.envs
from hydroarm import ConfigError
from hydroarm.envs import (
    RenderState,
    TrackingEnv,
    TrackingVectorEnv,
    check_actions,
    native_batch,
    parse_autoreset_mode,
)
from hydroarm.envs.render import Geometry, render_frame

ROOT = Path(__file__).resolve().parent.parent


def _row(state: RenderState) -> list[float]:
    return [*state.theta, *state.theta_dot, *state.theta_d, *state.tau, state.t]


# -- the named render state ------------------------------------------------------


def test_render_state_is_the_state_the_observation_and_the_frame() -> None:
    env = TrackingEnv(control="direct", duration=0.5, render_mode="rgb_array", render_size=64)
    env.reset(seed=1)
    geometry = Geometry.from_config(env.config)
    actions = [np.array([0.5, -0.25]), np.array([-1.0, 1.0]), np.zeros(2)]
    for k, action in enumerate(actions, start=1):
        obs, *_ = env.step(action)
        state = env.render_state
        assert state.theta == tuple(env.state[:2])
        assert state.theta_dot == tuple(env.state[2:])
        # Observation 10, 11 is θd / angle_scale (1 rad), in float32.
        assert np.array_equal(np.float32(state.theta_d), obs[10:12])
        assert state.t == pytest.approx(k * env.dt)
        # The frame is drawn from exactly these nine numbers.
        frame = env.render()
        assert frame is not None
        assert np.array_equal(frame, render_frame(_row(state), geometry, 64))
    # The last action was zero: no torque; the one before pushed joint 1 down
    # and joint 2 up (direct control, τ = a·φ through the limiter).
    assert state.tau == (0.0, 0.0)
    env.reset(seed=1)
    env.step(np.array([-1.0, 1.0]))
    assert env.render_state.tau[0] < 0.0 < env.render_state.tau[1]
    env.reset(seed=2)
    assert env.render_state.tau == (0.0, 0.0) and env.render_state.t == 0.0


def test_vector_render_state_of_each_environment_is_its_single_one() -> None:
    kwargs: dict[str, Any] = {"duration": 0.2, "control": "residual"}
    vec = TrackingVectorEnv(num_envs=3, **kwargs)
    singles = [TrackingEnv(**kwargs) for _ in range(3)]
    vec.reset(seed=10)
    for i, env in enumerate(singles):
        env.reset(seed=10 + i)
    rng = np.random.default_rng(0)
    for _ in range(5):
        actions = rng.uniform(-1, 1, size=(3, 2))
        vec.step(actions)
        for i, env in enumerate(singles):
            env.step(actions[i])
        assert vec.render_state == tuple(env.render_state for env in singles)
        for i in range(3):
            assert vec.render_state_of(i) == singles[i].render_state
            assert vec.render_state_of(i).theta == tuple(vec.state_of(i)[:2])
    # The three environments differ, so a wrong index could not pass.
    assert len({s.theta for s in vec.render_state}) == 3


def test_render_state_of_a_native_batch() -> None:
    batch = native_batch(2, duration=0.2)
    batch.reset(seeds=[4, 5])
    batch.step(np.full((2, 2), 0.5))
    for i in range(2):
        state = RenderState.of(batch, i)
        assert _row(state) == batch.buffers()["render_state"][i].tolist()
        assert state == RenderState.from_row(batch.buffers()["render_state"][i])
        assert state.theta == tuple(batch.state(i)[:2])
    with pytest.raises(IndexError, match="index 2 out of range for 2"):
        RenderState.of(batch, 2)
    with pytest.raises(IndexError):
        RenderState.of(batch, -1)
    with pytest.raises(ValueError, match="9 entries, got 8"):
        RenderState.from_row(np.zeros(8))


# -- actions and autoreset modes --------------------------------------------------


def test_check_actions_is_what_step_accepts() -> None:
    actions = np.zeros((3, 2), dtype=np.float32)
    assert check_actions(actions, (3, 2)) is actions  # no copy
    as_list = check_actions([[1, 0], [0, 1], [1, 1]], (3, 2))
    assert as_list.shape == (3, 2) and as_list.dtype.kind == "i"
    objects = check_actions(np.array([0.5, 1], dtype=object), (2,))
    assert objects.dtype == np.float64 and objects.tolist() == [0.5, 1.0]
    with pytest.raises(ValueError, match=r"shape \(3, 2\), got shape \(2, 3\)"):
        check_actions(np.zeros((2, 3)), (3, 2))
    with pytest.raises(TypeError, match="real numbers"):
        check_actions(np.array(["a", "b"]), (2,))
    with pytest.raises(TypeError, match="real numbers"):
        check_actions(np.array([1j, 0]), (2,))
    with pytest.raises(TypeError, match="must be numbers"):
        check_actions(np.array(["a", 1], dtype=object), (2,))
    # The environments raise the same errors.
    env = TrackingEnv(duration=0.1)
    env.reset(seed=0)
    with pytest.raises(TypeError, match="real numbers"):
        env.step(np.array(["a", "b"]))
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.step(np.zeros(3))


@pytest.mark.parametrize(
    ("mode", "autoreset", "expected"),
    [
        (None, None, AutoresetMode.NEXT_STEP),
        (AutoresetMode.DISABLED, None, AutoresetMode.DISABLED),
        ("SameStep", None, AutoresetMode.SAME_STEP),
        ("SAME_STEP", None, AutoresetMode.SAME_STEP),
        ("same_step", None, AutoresetMode.SAME_STEP),
        (None, "disabled", AutoresetMode.DISABLED),
        ("Disabled", "disabled", AutoresetMode.DISABLED),
    ],
)
def test_parse_autoreset_mode(mode: Any, autoreset: Any, expected: AutoresetMode) -> None:
    assert parse_autoreset_mode(mode, autoreset) is expected
    env = TrackingVectorEnv(duration=0.1, autoreset_mode=mode, autoreset=autoreset)
    assert env.autoreset_mode is expected


@pytest.mark.parametrize(
    ("mode", "autoreset", "message"),
    [
        ("sometimes", None, "`autoreset_mode` = 'sometimes'"),
        (None, "sometimes", "`autoreset` = 'sometimes'"),
        ("NextStep", "same_step", "disagrees with autoreset_mode='NextStep'"),
    ],
)
def test_parse_autoreset_mode_rejects(mode: Any, autoreset: Any, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_autoreset_mode(mode, autoreset)


# -- exports and entry points ----------------------------------------------------

# What the removed hydroarm.envs.tracking exported, and what hydroarm.envs adds.
PUBLIC = (
    "CONFIG_FIELDS",
    "DIVERGED",
    "ENV_IDS",
    "METRIC_NAMES",
    "REWARD_TERMS",
    "TASKS",
    "EnvConfigKwargs",
    "EnvState",
    "NativeOutputs",
    "RenderState",
    "TrackingEnv",
    "TrackingVectorEnv",
    "VectorEnvConfigKwargs",
    "check_actions",
    "controller_entries",
    "config_patch",
    "default_config",
    "default_episode_steps",
    "native_batch",
    "parse_autoreset_mode",
    "register_envs",
    "to_native_json",
)


def test_hydroarm_envs_exports_every_public_name() -> None:
    assert sorted(hydroarm.envs.__all__) == sorted(PUBLIC)
    for name in PUBLIC:
        assert getattr(hydroarm.envs, name) is not None
    assert hydroarm.TrackingEnv is TrackingEnv
    assert hydroarm.TrackingVectorEnv is TrackingVectorEnv
    from hydroarm.evaluate import METRIC_NAMES

    assert METRIC_NAMES is hydroarm.envs.METRIC_NAMES


@pytest.mark.parametrize("env_id", hydroarm.envs.ENV_IDS)
def test_entry_points_load_the_classes(env_id: str) -> None:
    spec = gym.spec(env_id)
    assert isinstance(spec.entry_point, str) and isinstance(spec.vector_entry_point, str)
    assert load_env_creator(spec.entry_point) is TrackingEnv
    assert load_env_creator(spec.vector_entry_point) is TrackingVectorEnv


# -- sb3 and agents/ use the public API only -------------------------------------


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _private_uses(source: str) -> list[str]:
    """Imports of underscore names from hydroarm and attributes like ``hydroarm._native``."""
    found: list[str] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "hydroarm":
            parts = (node.module or "").split(".") + [alias.name for alias in node.names]
            found += [f"from {node.module} import {p}" for p in parts if _private(p)]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "hydroarm" and any(_private(p) for p in parts):
                    found.append(f"import {alias.name}")
        elif (
            isinstance(node, ast.Attribute)
            and _private(node.attr)
            and isinstance(node.value, ast.Name)
            and node.value.id == "hydroarm"
        ):
            found.append(f"hydroarm.{node.attr}")
    return found


def test_the_import_check_sees_private_uses() -> None:
    sample = (
        "import hydroarm._native\n"
        "from hydroarm import _native\n"
        "from hydroarm.envs.config import _build_native\n"
        "x = hydroarm._native.VecEnv\n"
        "from hydroarm.envs import native_batch\n"
        "v = hydroarm.__version__\n"
        "import numpy._core\n"
    )
    assert _private_uses(sample) == [
        "import hydroarm._native",
        "from hydroarm import _native",
        "from hydroarm.envs.config import _build_native",
        "hydroarm._native",
    ]


def test_sb3_and_agents_use_only_public_names() -> None:
    files = [ROOT / "python" / "hydroarm" / "sb3.py", *sorted((ROOT / "agents").glob("*.py"))]
    assert len(files) > 5
    uses = {
        str(path.relative_to(ROOT)): _private_uses(path.read_text(encoding="utf-8"))
        for path in files
    }
    assert {path: found for path, found in uses.items() if found} == {}
