"""State snapshots (get_state / set_state, pickle, deepcopy) and the typed
errors of the boundary: each failure has its own class, configuration errors
name the dotted path of the field, and a second thread gets a clear error."""

from __future__ import annotations

import copy
import json
import pickle
import threading
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import hydroarm
from hydroarm import (
    ActionError,
    BusyError,
    ConfigError,
    EnvState,
    HydroarmError,
    LengthError,
    ResetNeeded,
    StateError,
    ThreadPoolError,
)
from hydroarm.envs import TrackingEnv, TrackingVectorEnv, native_batch

# Randomised plants, sensor noise and the default random scenario (splines,
# sines + Ornstein–Uhlenbeck + impulses): every part of the state matters.
VARIED: dict[str, Any] = {
    "sensor_noise": 1e-4,
    "randomize": {"cd": [0.8, 1.6], "m2": [1.5, 2.5]},
    "duration": 0.06,
    "frame_skip": 10,
}


def actions(k: int, shape: tuple[int, ...] = (2,)) -> np.ndarray:
    return (0.6 * np.sin(0.37 * k + np.arange(np.prod(shape)))).reshape(shape)


def roll(env: Any, start: int, steps: int) -> list[tuple[Any, ...]]:
    """Steps ``env`` and returns everything each step gave, copied."""
    out = []
    for k in range(start, start + steps):
        obs, reward, terminated, truncated, info = env.step(actions(k))
        if terminated or truncated:
            obs, _ = env.reset()
        out.append((obs.copy(), reward, terminated, truncated, info["tracking_error"]))
    return out


def assert_same(a: list[tuple[Any, ...]], b: list[tuple[Any, ...]]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x[0], y[0]) and x[1:] == y[1:]


def test_a_restored_state_continues_bit_for_bit_across_episode_ends() -> None:
    env = TrackingEnv(control="residual", **VARIED)
    env.reset(seed=5)
    roll(env, 0, 25)
    state = env.get_state()
    obs_at_snapshot = env.unwrapped.outputs.obs[0].copy()
    # 60 steps after the snapshot cross the 60-step episode's end and a reset.
    assert env.episode_steps == 60
    expected = roll(env, 25, 60)
    restored_obs = env.set_state(state)
    assert np.array_equal(restored_obs, obs_at_snapshot)
    assert_same(roll(env, 25, 60), expected)
    # Into another environment of the same configuration, another seed.
    other = TrackingEnv(control="residual", **VARIED)
    other.reset(seed=999)
    other.set_state(state)
    assert_same(roll(other, 25, 60), expected)


def test_the_splitmix_noises_state_is_part_of_the_state() -> None:
    noise = {"kind": "ornstein_uhlenbeck", "generator": "splitmix"}
    config = {
        **VARIED,
        "sensor_noise_generator": "splitmix",
        "disturbance": {"kind": "sum", "terms": [{"kind": "sines"}, noise]},
    }
    env = TrackingEnv(control="residual", **config)
    env.reset(seed=5)
    roll(env, 0, 25)
    state = env.get_state()
    expected = roll(env, 25, 60)
    other = TrackingEnv(control="residual", **config)
    other.reset(seed=999)
    other.set_state(state)
    assert_same(roll(other, 25, 60), expected)
    # The state is of this configuration: one with the other generator refuses it.
    chacha = TrackingEnv(control="residual", **{**config, "sensor_noise_generator": "chacha8"})
    chacha.reset(seed=5)
    with pytest.raises(StateError):
        chacha.set_state(state)


def test_a_pid_baselines_integral_is_part_of_the_state() -> None:
    env = TrackingEnv(control="residual", baseline="none-pid", **VARIED)
    env.reset(seed=5)
    roll(env, 0, 25)
    state = env.get_state()
    expected = roll(env, 25, 60)
    other = TrackingEnv(control="residual", baseline="none-pid", **VARIED)
    other.reset(seed=999)
    other.set_state(state)
    assert_same(roll(other, 25, 60), expected)
    # A reset starts the integral at zero again: the same as a fresh environment.
    env.reset(seed=5)
    fresh = TrackingEnv(control="residual", baseline="none-pid", **VARIED)
    fresh.reset(seed=5)
    assert_same(roll(env, 0, 30), roll(fresh, 0, 30))


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_pickled_and_deep_copied_environments_keep_their_episode(how: str) -> None:
    env = TrackingEnv(control="residual", **VARIED)
    env.reset(seed=8)
    roll(env, 0, 17)
    twin = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    assert np.array_equal(twin.state, env.state)
    assert_same(roll(twin, 17, 50), roll(env, 17, 50))
    assert isinstance(pickle.loads(pickle.dumps(env.get_state())), EnvState)


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
@pytest.mark.parametrize("mode", ["next_step", "same_step"])
def test_pickled_and_deep_copied_vector_environments_keep_every_episode(
    how: str, mode: str
) -> None:
    vec = gym.make_vec(
        "hydroarm/ResidualTracking-v0",
        num_envs=3,
        vectorization_mode="vector_entry_point",
        autoreset_mode=mode,
        **VARIED,
    )
    vec.reset(seed=2)
    for k in range(30):
        vec.step(actions(k, (3, 2)))
    twin = pickle.loads(pickle.dumps(vec)) if how == "pickle" else copy.deepcopy(vec)
    assert twin.spec == vec.spec and twin.autoreset_mode == vec.autoreset_mode
    ends = 0
    for k in range(30, 100):  # crosses the 60-step episodes' ends and resets
        a, b = vec.step(actions(k, (3, 2))), twin.step(actions(k, (3, 2)))
        for x, y in zip(a[:4], b[:4], strict=True):
            assert np.array_equal(x, y)
        assert np.array_equal(a[4]["tracking_error"], b[4]["tracking_error"])
        ends += int(a[2].sum() + a[3].sum())
    assert ends == 3


def test_vector_snapshots_move_between_batches_and_touch_no_other_environment() -> None:
    vec = TrackingVectorEnv(5, control="residual", num_threads=2, **VARIED)
    vec.reset(seed=3)
    for k in range(12):
        vec.step(actions(k, (5, 2)))
    state = vec.get_state(2)
    state_at_snapshot = vec.state_of(2)
    single = TrackingEnv(control="residual", **VARIED)
    single.reset(seed=0)
    single.set_state(state)
    expected = []
    for k in range(12, 40):
        obs, *_ = vec.step(actions(k, (5, 2)))
        expected.append(obs[2].copy())
    got = []
    for k in range(12, 40):
        obs, *_ = single.step(actions(k, (5, 2))[2])
        got.append(obs)
    assert np.array_equal(np.array(got), np.array(expected))

    before = [vec.state_of(i) for i in range(5)]
    obs = vec.set_state(0, state)
    assert np.array_equal(vec.state_of(0), state_at_snapshot)
    assert np.array_equal(obs, vec.outputs.obs[0])
    for i in range(1, 5):
        assert np.array_equal(vec.state_of(i), before[i])


def test_a_snapshot_taken_as_an_episode_ends_carries_its_next_step_autoreset() -> None:
    vec = TrackingVectorEnv(2, **VARIED)  # next-step autoreset
    steps = vec.episode_steps
    vec.reset(seed=4)
    for k in range(steps - 1):
        vec.step(actions(k, (2, 2)))
        assert not vec.get_state(1).reset_pending
    *_, truncated, _ = vec.step(actions(steps - 1, (2, 2)))
    assert truncated.all()
    state = vec.get_state(1)
    assert state.reset_pending
    other = TrackingVectorEnv(2, **VARIED)
    other.reset(seed=9)
    other.set_state(0, state)
    assert other.get_state(0).reset_pending and not other.get_state(1).reset_pending
    # Both continue with the autoreset: reward 0, the step's infos masked out.
    obs, rewards, _, _, infos = vec.step(actions(steps, (2, 2)))
    obs_other, rewards_other, _, _, infos_other = other.step(actions(steps, (2, 2)))
    assert rewards[1] == rewards_other[0] == 0.0
    assert not infos["_tracking_error"][1] and not infos_other["_tracking_error"][0]
    assert infos_other["_tracking_error"][1]
    assert np.array_equal(obs[1], obs_other[0])
    assert not other.get_state(0).reset_pending
    # Without next-step autoreset no step resets it: nothing is pending.
    same_step = TrackingVectorEnv(2, autoreset_mode="same_step", **VARIED)
    same_step.reset(seed=4)
    for k in range(steps):
        *_, truncated, _ = same_step.step(actions(k, (2, 2)))
    assert truncated.all() and not same_step.get_state(1).reset_pending


def test_snapshots_of_another_configuration_or_not_snapshots_are_refused() -> None:
    env = TrackingEnv(**VARIED)
    env.reset(seed=1)
    state = env.get_state()
    other = TrackingEnv(**{**VARIED, "sensor_noise": 2e-4})
    other.reset(seed=1)
    before = other.state
    with pytest.raises(StateError, match="another configuration"):
        other.set_state(state)
    assert np.array_equal(other.state, before)
    with pytest.raises(StateError, match="not a hydroarm environment state"):
        env.set_state(EnvState(b"\x00" * 40))
    with pytest.raises(TypeError, match="EnvState"):
        env.set_state(state.native)  # type: ignore[arg-type]
    assert issubclass(StateError, ValueError) and issubclass(StateError, HydroarmError)


def test_each_failure_has_its_own_class() -> None:
    env = TrackingEnv(duration=0.05)
    with pytest.raises(ResetNeeded, match=r"reset\(\) before step\(\)"):
        env.step(np.zeros(2))
    env.reset(seed=0)
    with pytest.raises(ActionError, match="finite"):
        env.step(np.array([0.0, np.nan]))
    with pytest.raises(ActionError, match="shape"):
        env.step(np.zeros(3))
    batch = native_batch(3)
    with pytest.raises(LengthError, match="seeds has 2 entries, expected 3"):
        batch.reset(seeds=[1, 2])
    with pytest.raises(LengthError, match="mask has 4 entries"):
        batch.reset(mask=[True] * 4)
    with pytest.raises(IndexError, match="out of range"):
        batch.get_state(3)
    for cls, builtin in [
        (ActionError, ValueError),
        (LengthError, ValueError),
        (ResetNeeded, RuntimeError),
        (BusyError, RuntimeError),
        (ThreadPoolError, RuntimeError),
        (ConfigError, ValueError),
    ]:
        assert issubclass(cls, HydroarmError) and issubclass(cls, builtin), cls


@pytest.mark.parametrize(
    ("kwargs", "path"),
    [
        ({"reward": {"w_uu": 1.0}}, "reward.w_uu"),
        ({"reward": {"w_u": "x"}}, "reward.w_u"),
        ({"observation": {"error_scale": [1]}}, "observation.error_scale"),
        ({"limiter": {"phi_maxx": 3.0}}, "limiter"),
    ],
)
def test_config_errors_name_the_dotted_path_from_the_native_layer(
    kwargs: dict[str, Any], path: str
) -> None:
    with pytest.raises(ConfigError, match=f"invalid config `{path}"):
        hydroarm._native.VecEnv(1, json.dumps(kwargs))
    with pytest.raises(ConfigError, match=f"`{path}"):
        gym.make("hydroarm/Tracking-v0", **kwargs)


def test_a_second_thread_gets_a_busy_error_not_a_borrow_error() -> None:
    env = TrackingVectorEnv(2048, frame_skip=100, num_threads=1)
    env.reset(seed=0)
    zeros = np.zeros((2048, 2))
    errors: list[BaseException] = []
    started, done = threading.Event(), threading.Event()

    def stepper() -> None:
        try:
            started.set()
            for _ in range(6):
                env.native.step(zeros)
        finally:
            done.set()

    thread = threading.Thread(target=stepper)
    thread.start()
    started.wait()
    attempts = 0
    while not done.is_set() and attempts < 100_000:
        attempts += 1
        try:
            env.native.state(0)
        except BaseException as exc:  # noqa: BLE001 - every kind is recorded
            errors.append(exc)
    thread.join()
    assert errors, "the second thread never met the first"
    assert all(isinstance(e, BusyError) for e in errors), {type(e) for e in errors}
    assert "another thread" in str(errors[0])


def test_float32_actions_step_exactly_as_their_float64_values() -> None:
    # float32 (the action space's dtype) is read without numpy's conversion.
    a, b = native_batch(4, control="residual"), native_batch(4, control="residual")
    a.reset(seed=1)
    b.reset(seed=1)
    rng = np.random.default_rng(3)
    for _ in range(5):
        act = rng.uniform(-1, 1, size=(4, 2)).astype(np.float32)
        a.step(act)
        b.step(act.astype(np.float64))
        assert np.array_equal(a.buffers()["obs"], b.buffers()["obs"])
    with pytest.raises(ActionError, match=r"actions\[2, 1\]"):
        a.step(np.array([[0, 0], [0, 0], [0, np.nan], [0, 0]], dtype=np.float32))
    with pytest.raises(ActionError, match="shape"):
        a.step(np.zeros((4, 3), dtype=np.float32))
    # A non-contiguous float32 view is read as well.
    wide = np.zeros((4, 4), dtype=np.float32)
    a.step(wide[:, ::2])
