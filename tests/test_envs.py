"""The Gymnasium environments: checkers, seeding, parity, autoreset, bad input.

Every registered id gets gymnasium's checks (``check_env``, same seed → same
rollout, different seed → different rollout, observations in their space,
pickling, vector-vs-single parity). Episodes are shortened with ``duration``
so that the whole file runs in seconds.
"""

from __future__ import annotations

import pickle
import resource
import typing
import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AsyncVectorEnv, AutoresetMode
from numpy.typing import NDArray

import hydroarm
from hydroarm import ConfigError, HydroarmError, PlantParams
from hydroarm.envs import ENV_IDS, TrackingEnv, TrackingVectorEnv
from hydroarm.envs.common import METRIC_NAMES
from hydroarm.envs.config import (
    CONFIG_FIELDS,
    EnvConfigKwargs,
    VectorEnvConfigKwargs,
    default_episode_steps,
)

SHORT: dict[str, Any] = {"duration": 0.5}  # 50 agent steps
# Box(-inf, inf) observations are intended (as in MuJoCo's environments), and
# check_env recommends finite bounds with a warning, an error under pytest's
# filterwarnings=error; only that recommendation is silenced.
INFINITE_BOX = ".*A Box observation space (minimum|maximum) value is"


def make(env_id: str, **kwargs: Any) -> TrackingEnv:
    """The unwrapped single environment of ``env_id`` with short episodes."""
    env = gym.make(env_id, **{**SHORT, **kwargs}).unwrapped
    assert isinstance(env, TrackingEnv)
    return env


# The action length of each id at its default schedule (docs/model.md §12.2).
ACTION_DIMS = {"hydroarm/GainScheduling-v0": 8, "hydroarm/ResidualGainScheduling-v0": 10}


def dim_of(env_id: str) -> int:
    return ACTION_DIMS.get(env_id, 2)


def actions_for(
    steps: int, n: int | None = None, seed: int = 0, dim: int = 2
) -> NDArray[np.float32]:
    rng = np.random.default_rng(seed)
    shape = (steps, dim) if n is None else (steps, n, dim)
    return rng.uniform(-1.0, 1.0, size=shape).astype(np.float32)


def rollout(
    env: TrackingEnv, seed: int | None, actions: NDArray[np.float32]
) -> tuple[NDArray[np.float32], NDArray[np.float64], list[dict[str, Any]]]:
    """Observations (reset + every step), rewards and infos; stops at the episode end."""
    obs, _ = env.reset(seed=seed)
    observations, rewards, infos = [obs], [], []
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards), infos


# -- registration and checkers ------------------------------------------------


def test_import_hydroarm_registers_every_id() -> None:
    assert set(ENV_IDS) == {
        "hydroarm/Tracking-v0",
        "hydroarm/ResidualTracking-v0",
        "hydroarm/PaperTracking-v0",
        "hydroarm/GainScheduling-v0",
        "hydroarm/ResidualGainScheduling-v0",
    }
    for env_id in ENV_IDS:
        spec = gym.spec(env_id)
        assert spec.entry_point == "hydroarm.envs.single:TrackingEnv"
        assert spec.vector_entry_point == "hydroarm.envs.vector:TrackingVectorEnv"
    assert hydroarm.TrackingEnv is TrackingEnv
    assert hydroarm.TrackingVectorEnv is TrackingVectorEnv


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_max_episode_steps_is_the_native_default_length(env_id: str) -> None:
    spec = gym.spec(env_id)
    env = gym.make(env_id)
    assert spec.max_episode_steps == env.unwrapped.episode_steps  # type: ignore[attr-defined]
    assert spec.max_episode_steps == default_episode_steps(spec.kwargs["task"])
    assert spec.max_episode_steps == (1000 if spec.kwargs["task"] == "tracking" else 2000)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array", **SHORT)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=INFINITE_BOX)
        check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_vec_returns_the_native_vector_env(env_id: str) -> None:
    envs = gym.make_vec(env_id, num_envs=3, **SHORT)
    assert type(envs) is TrackingVectorEnv
    assert envs.num_envs == 3
    assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    a = dim_of(env_id)
    obs_dim = 20 + a  # the previous action is the whole action
    assert envs.single_observation_space == gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
    assert envs.single_action_space == gym.spaces.Box(-1.0, 1.0, (a,), np.float32)
    assert envs.observation_space.shape == (3, obs_dim)
    assert envs.action_space.shape == (3, a)
    obs, infos = envs.reset(seed=0)
    assert obs in envs.observation_space and set(infos) == {"controller", "_controller"}
    obs, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())
    assert obs.dtype == np.float32 and rewards.dtype == np.float64
    assert terminated.dtype == np.bool_ and truncated.dtype == np.bool_
    for key in ("tracking_error", "torque_penalty", "action_rate_penalty", "diverged"):
        assert infos[key].shape == (3,) and infos[f"_{key}"].all()
    assert list(infos["diverged"]) == ["", "", ""]
    assert envs.spec is not None and envs.spec.id == env_id
    envs.close()


def test_privileged_observation_adds_the_true_state() -> None:
    env = make("hydroarm/Tracking-v0", observation={"privileged": True})
    assert env.observation_space.shape == (26,)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs[22:24], env.state[:2], rtol=1e-6)
    np.testing.assert_allclose(obs[24:26], env.state[2:] / 2.0, rtol=1e-6)
    features = hydroarm._native.observation_features(True)
    assert len(features) * 2 == 26 and features[-2:] == ["true_theta", "true_theta_dot"]


# -- seeding ----------------------------------------------------------------


def _random_variant(env_id: str) -> dict[str, Any]:
    """The paper scenario is deterministic (no random draw at all); sensor noise
    gives it something to seed."""
    return {"sensor_noise": 1e-3} if "Paper" in env_id else {}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_rollout(env_id: str) -> None:
    actions = actions_for(60, dim=dim_of(env_id))
    a = rollout(make(env_id, **_random_variant(env_id)), 7, actions)
    b = rollout(make(env_id, **_random_variant(env_id)), 7, actions)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    # assert_equal: NaN (the recovery time without an impulse) equals NaN.
    np.testing.assert_equal(a[2], b[2])
    assert "episode_metrics" in a[2][-1]  # the episode ended (truncated or diverged)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_different_seed_different_rollout(env_id: str) -> None:
    actions = actions_for(20, dim=dim_of(env_id))
    a = rollout(make(env_id, **_random_variant(env_id)), 1, actions)
    b = rollout(make(env_id, **_random_variant(env_id)), 2, actions)
    assert not np.array_equal(a[0], b[0])


def test_paper_scenario_does_not_depend_on_the_seed() -> None:
    actions = actions_for(10)
    a = rollout(make("hydroarm/PaperTracking-v0"), 1, actions)
    b = rollout(make("hydroarm/PaperTracking-v0"), 2, actions)
    assert np.array_equal(a[0], b[0])


def test_unseeded_first_reset_draws_from_np_random() -> None:
    first = [make("hydroarm/Tracking-v0").reset()[0] for _ in range(2)]
    assert not np.array_equal(first[0], first[1])  # entropy-seeded np_random
    env = make("hydroarm/Tracking-v0")
    env.np_random = np.random.default_rng(5)
    again = make("hydroarm/Tracking-v0")
    again.np_random = np.random.default_rng(5)
    assert np.array_equal(env.reset()[0], again.reset()[0])


def test_reset_without_seed_continues_the_stream() -> None:
    env = make("hydroarm/Tracking-v0")
    first, _ = env.reset(seed=3)
    second, _ = env.reset()
    assert not np.array_equal(first, second)
    assert env.np_random_seed == 3
    replay = make("hydroarm/Tracking-v0")
    replay.reset(seed=3)
    assert np.array_equal(replay.reset()[0], second)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_observations_stay_in_the_space(env_id: str) -> None:
    env = make(env_id)
    observations, _, _ = rollout(env, 0, actions_for(60, seed=1, dim=dim_of(env_id)) * 3.0)
    for obs in observations:
        assert obs in env.observation_space
        assert np.isfinite(obs).all()


# -- vector environment ------------------------------------------------------


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_env_matches_single_envs(env_id: str) -> None:
    n, seed, steps = 3, 11, 50
    variant = _random_variant(env_id)
    envs = gym.make_vec(env_id, num_envs=n, **SHORT, **variant)
    actions = actions_for(steps, n, dim=dim_of(env_id))
    obs, _ = envs.reset(seed=seed)
    vector = [obs]
    rewards, ended = [], []
    for a in actions:
        obs, reward, terminated, truncated, _ = envs.step(a)
        vector.append(obs)
        rewards.append(reward)
        ended.append(terminated | truncated)
    for i in range(n):
        single_obs, single_rewards, infos = rollout(
            make(env_id, **variant), seed + i, actions[:, i]
        )
        k = len(single_rewards)  # up to the single episode's end (it may diverge)
        assert np.array_equal(single_obs, np.array(vector)[: k + 1, i])
        assert np.array_equal(single_rewards, np.array(rewards)[:k, i])
        assert "episode_metrics" in infos[-1] and np.array(ended)[k - 1, i]


@pytest.mark.parametrize("control", ["direct", "residual"])
def test_thread_count_does_not_change_results(control: str) -> None:
    # The native batch splits into halves on 16-lane block boundaries while a
    # half exceeds ceil(blocks / (4 threads)) blocks: with 2 threads, 34
    # environments split into 16 + 16 + 2 (two full blocks and a tail stepped
    # as single lanes), one piece per task; a batch of 16 never splits.
    n, steps = 34, 60  # past the end of the 50-step episodes: autoreset too
    variant = {
        "control": control,
        "sensor_noise": 1e-4,
        "randomize": {"cd": [0.8, 1.6], "m2": [1.5, 2.5]},
    }
    actions = actions_for(steps, n)

    def run(threads: int) -> dict[str, NDArray[Any]]:
        envs = TrackingVectorEnv(num_envs=n, num_threads=threads, **SHORT, **variant)
        trace: dict[str, list[NDArray[Any]]] = {"obs": [envs.reset(seed=0)[0]]}
        for name in ("rewards", "terminated", "truncated", "ended", "tracking_rms"):
            trace[name] = []
        for a in actions:
            obs, rewards, terminated, truncated, infos = envs.step(a)
            trace["obs"].append(obs)
            trace["rewards"].append(rewards)
            trace["terminated"].append(terminated)
            trace["truncated"].append(truncated)
            if "episode_metrics" in infos:
                trace["ended"].append(infos["_episode_metrics"])
                trace["tracking_rms"].append(infos["episode_metrics"]["tracking_rms"])
        return {"state": envs.state} | {name: np.array(values) for name, values in trace.items()}

    serial = run(1)
    # Every environment ended an episode (direct control with random actions
    # mostly by |e| > max_error, at different steps) and went on with the next.
    assert (serial["terminated"] | serial["truncated"]).any(axis=0).all()
    # Every environment has its own trajectory, so lanes mixed up between
    # threads would show.
    assert len({row.tobytes() for row in serial["state"]}) == n
    for threads in (2, 3, 0):  # 0: rayon's global pool
        parallel = run(threads)
        for name, values in serial.items():
            assert parallel[name].dtype == values.dtype, (threads, name)
            assert np.array_equal(parallel[name], values), (threads, name)


def test_vector_state_and_plant_params_are_the_batch() -> None:
    randomize = {"cd": [0.8, 1.6], "payload_mass": [0.0, 0.5]}
    envs = TrackingVectorEnv(num_envs=3, randomize=randomize, **SHORT)
    envs.reset(seed=7)
    envs.step(actions_for(1, 3)[0])
    state, params = envs.state, envs.plant_params
    assert state.shape == (3, 4) and state.dtype == np.float64
    assert isinstance(params, tuple) and len(params) == 3
    assert len({p.cd for p in params}) == 3  # randomised per environment
    for i in range(3):
        # Environment i is a single environment seeded 7 + i.
        single = make("hydroarm/Tracking-v0", randomize=randomize)
        single.reset(seed=7 + i)
        single.step(actions_for(1, 3)[0, i])
        assert np.array_equal(state[i], single.state) and params[i] == single.plant_params
        assert np.array_equal(envs.state_of(i), state[i])
        assert envs.plant_params_of(i) == params[i]
    state[:] = 0.0  # a copy
    assert not np.array_equal(envs.state, state)


def test_vector_reset_seed_list_and_mask() -> None:
    envs = TrackingVectorEnv(num_envs=3, **SHORT)
    obs, _ = envs.reset(seed=[5, None, 9])
    assert np.array_equal(obs[0], make("hydroarm/Tracking-v0").reset(seed=5)[0])
    assert np.array_equal(obs[2], make("hydroarm/Tracking-v0").reset(seed=9)[0])
    envs.step(np.zeros((3, 2)))
    before = envs.step(np.zeros((3, 2)))[0]
    after, _ = envs.reset(seed=20, options={"reset_mask": np.array([False, True, False])})
    assert np.array_equal(after[[0, 2]], before[[0, 2]])
    assert np.array_equal(after[1], make("hydroarm/Tracking-v0").reset(seed=21)[0])
    with pytest.raises(TypeError, match="reset_mask"):
        envs.reset(options={"reset_mask": [True, True, True]})
    with pytest.raises(ValueError, match="at least one"):
        envs.reset(options={"reset_mask": np.zeros(3, dtype=bool)})
    with pytest.raises(ValueError, match="unsupported reset options"):
        envs.reset(options={"bogus": 1})
    with pytest.raises(ValueError, match="3 environments"):
        envs.reset(seed=[1, 2])


# -- autoreset ---------------------------------------------------------------

THREE_STEPS: dict[str, Any] = {"duration": 0.03}


def _single_episode(seed: int, actions: NDArray[np.float32]) -> dict[str, Any]:
    """A single environment's 3-step episode and the first observation after it."""
    env = make("hydroarm/Tracking-v0", **THREE_STEPS)
    env.reset(seed=seed)
    steps = [env.step(a) for a in actions]
    next_obs, _ = env.reset()
    return {"steps": steps, "next_obs": next_obs}


def test_autoreset_next_step() -> None:
    envs = TrackingVectorEnv(num_envs=2, **THREE_STEPS)
    assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    actions = actions_for(4, 2)
    envs.reset(seed=0)
    for a in actions[:2]:
        _, _, terminated, truncated, infos = envs.step(a)
        assert not (terminated | truncated).any() and "episode_metrics" not in infos
    last_obs, rewards, terminated, truncated, infos = envs.step(actions[2])
    assert truncated.all() and not terminated.any()
    assert infos["_episode_metrics"].all()
    reset_obs, rewards_after, terminated, truncated, infos_after = envs.step(actions[3])
    assert (rewards_after == 0).all() and not (terminated | truncated).any()
    assert not infos_after["_tracking_error"].any() and "episode_metrics" not in infos_after
    for i in range(2):
        single = _single_episode(i, actions[:3, i])
        obs, reward, _, trunc, info = single["steps"][2]
        assert trunc and np.array_equal(last_obs[i], obs) and rewards[i] == reward
        for name in METRIC_NAMES:
            # assert_equal: NaN (the recovery time without an impulse) equals NaN.
            np.testing.assert_equal(
                list(infos["episode_metrics"][name][i]), info["episode_metrics"][name]
            )
        assert np.array_equal(reset_obs[i], single["next_obs"])


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, "SameStep", "same_step"])
def test_autoreset_same_step(mode: AutoresetMode | str) -> None:
    envs = TrackingVectorEnv(num_envs=2, autoreset_mode=mode, **THREE_STEPS)
    assert envs.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    actions = actions_for(3, 2)
    envs.reset(seed=0)
    for a in actions[:2]:
        assert "final_obs" not in envs.step(a)[4]
    obs, rewards, terminated, truncated, infos = envs.step(actions[2])
    assert truncated.all() and infos["_final_obs"].all() and infos["_final_info"].all()
    assert not infos["_tracking_error"].any()  # the ended step's info is in final_info
    final_info = infos["final_info"]
    assert final_info["_tracking_error"].all() and final_info["_episode_metrics"].all()
    for i in range(2):
        single = _single_episode(i, actions[:, i])
        last, reward, _, _, info = single["steps"][2]
        assert np.array_equal(infos["final_obs"][i], last)
        assert rewards[i] == reward
        assert final_info["tracking_error"][i] == info["tracking_error"]
        assert final_info["diverged"][i] == info["diverged"] == ""
        assert (
            list(final_info["episode_metrics"]["tracking_rms"][i])
            == (info["episode_metrics"]["tracking_rms"])
        )
        assert np.array_equal(obs[i], single["next_obs"])
    assert "final_obs" not in envs.step(actions[0])[4]


def test_autoreset_disabled() -> None:
    envs = TrackingVectorEnv(num_envs=2, autoreset_mode=AutoresetMode.DISABLED, **THREE_STEPS)
    assert envs.metadata["autoreset_mode"] is AutoresetMode.DISABLED
    envs.reset(seed=0)
    for _ in range(3):
        _, _, terminated, truncated, infos = envs.step(np.zeros((2, 2)))
    assert truncated.all() and infos["_episode_metrics"].all()
    with pytest.raises(HydroarmError, match="reset it first"):
        envs.step(np.zeros((2, 2)))
    envs.reset(options={"reset_mask": np.array([True, False])})
    with pytest.raises(HydroarmError, match="environment 1"):
        envs.step(np.zeros((2, 2)))
    envs.reset(options={"reset_mask": np.array([False, True])})
    _, rewards, terminated, truncated, infos = envs.step(np.zeros((2, 2)))
    assert not (terminated | truncated).any() and infos["_tracking_error"].all()


def test_autoreset_mode_arguments() -> None:
    assert TrackingVectorEnv(autoreset="disabled").autoreset_mode is AutoresetMode.DISABLED
    assert TrackingVectorEnv(autoreset_mode="DISABLED").autoreset_mode is AutoresetMode.DISABLED
    with pytest.raises(ConfigError, match="autoreset_mode"):
        TrackingVectorEnv(autoreset_mode="sometimes")
    with pytest.raises(ConfigError, match="disagrees"):
        TrackingVectorEnv(autoreset_mode="NextStep", autoreset="same_step")
    with pytest.raises(ConfigError, match="`autoreset`"):
        make("hydroarm/Tracking-v0", autoreset="same_step")


# -- episode length and gymnasium's TimeLimit ---------------------------------


def _episode_length(env: gym.Env[Any, Any]) -> tuple[int, dict[str, Any]]:
    env.reset(seed=0)
    for steps in range(1, 10_000):
        _, _, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        if terminated or truncated:
            return steps, info
    raise AssertionError("no episode end")


# The baseline holds the arm (a zero direct torque lets it fall and terminate).
HOLDING = "hydroarm/ResidualTracking-v0"


def test_native_truncation_rules_a_shorter_episode() -> None:
    steps, info = _episode_length(gym.make(HOLDING, duration=0.3))
    assert steps == 30 and "episode_metrics" in info and info["diverged"] == ""


def test_a_longer_episode_needs_max_episode_steps() -> None:
    # 10 s at frame_skip=50 is 2000 steps; the registration's TimeLimit is 1000.
    longer = {"frame_skip": 50}
    steps, info = _episode_length(gym.make(HOLDING, max_episode_steps=-1, **longer))
    assert steps == 2000 and "episode_metrics" in info
    steps, info = _episode_length(gym.make(HOLDING, **longer))
    assert steps == 1000 and "episode_metrics" not in info  # TimeLimit cut it, as documented


def test_make_vec_max_episode_steps() -> None:
    envs = gym.make_vec("hydroarm/Tracking-v0", num_envs=1, duration=0.3)  # registered 1000
    assert envs.unwrapped.episode_steps == 30  # type: ignore[attr-defined]
    gym.make_vec("hydroarm/Tracking-v0", num_envs=1, duration=0.3, max_episode_steps=30)
    with pytest.raises(ConfigError, match="max_episode_steps"):
        gym.make_vec("hydroarm/Tracking-v0", num_envs=1, duration=0.3, max_episode_steps=40)


# -- pickling ----------------------------------------------------------------


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickle_round_trip(env_id: str) -> None:
    env = make(env_id, reward={"w_u": 0.5})
    dim = dim_of(env_id)
    env.reset(seed=4, options={"controller": {"law.psi": 3.0}})
    env.step(np.ones(dim, dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    assert isinstance(clone, TrackingEnv)
    assert clone.config == env.config and clone.spec == env.spec
    assert clone.task == env.task
    # The clone continues the episode where the original is, with its controller.
    assert np.array_equal(clone.step(np.zeros(dim))[0], env.step(np.zeros(dim))[0])
    actions = actions_for(20, dim=dim)
    a, b = rollout(env, 9, actions), rollout(clone, 9, actions)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert clone.controller_params(episode=True)["law.psi"].tolist() == [3.0, 3.0]
    wrapped = pickle.loads(pickle.dumps(gym.make(env_id, **SHORT)))
    assert wrapped.reset(seed=1)[0].shape == (20 + dim,)


def test_pickle_keeps_np_random() -> None:
    env = make("hydroarm/Tracking-v0")
    env.np_random = np.random.default_rng(1)
    clone = pickle.loads(pickle.dumps(env))
    assert np.array_equal(env.reset()[0], clone.reset()[0])


def _make_short() -> gym.Env[Any, Any]:
    return gym.make("hydroarm/Tracking-v0", duration=0.3)


def test_async_vector_env() -> None:
    envs = AsyncVectorEnv([_make_short] * 2)
    try:
        obs, _ = envs.reset(seed=3)
        actions = actions_for(31, 2)
        trace = [obs]
        for a in actions:
            obs, _, _, _, _ = envs.step(a)
            trace.append(obs)
    finally:
        envs.close()
    for i in range(2):
        single, _, _ = rollout(make("hydroarm/Tracking-v0", duration=0.3), 3 + i, actions[:, i])
        assert np.array_equal(np.array(trace)[: len(single), i], single)


# -- the paper's controller ----------------------------------------------------


def test_residual_zero_action_reproduces_evaluate() -> None:
    duration = 0.5
    env = make("hydroarm/PaperTracking-v0", duration=duration)
    assert env.config["control"] == "residual"
    result = hydroarm.evaluate("fteso-gftsmc", duration=duration)
    theta, theta_dot = result.traces["theta"], result.traces["theta_dot"]
    frame_skip = env.config["frame_skip"]
    env.reset(seed=0)
    for k in range(env.episode_steps + 1):
        state = env.state
        assert np.array_equal(state[:2], theta[k * frame_skip]), k
        assert np.array_equal(state[2:], theta_dot[k * frame_skip]), k
        if k < env.episode_steps:
            env.step(np.zeros(2, dtype=np.float32))


def test_direct_control_on_the_paper_task() -> None:
    env = make("hydroarm/PaperTracking-v0", control="direct")
    assert env.config["control"] == "direct"
    env.reset(seed=0)
    env.step(np.zeros(2, dtype=np.float32))


# -- bad input ---------------------------------------------------------------


def _twins(**kwargs: Any) -> tuple[TrackingEnv, TrackingEnv]:
    a, b = make("hydroarm/Tracking-v0", **kwargs), make("hydroarm/Tracking-v0", **kwargs)
    a.reset(seed=0)
    b.reset(seed=0)
    return a, b


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_raises_and_changes_nothing(bad: float) -> None:
    env, twin = _twins()
    for e in (env, twin):
        e.step(np.array([0.3, -0.2], dtype=np.float32))
    obs_before, state_before = env.outputs.obs.copy(), env.state
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.1, bad], dtype=np.float32))
    assert np.array_equal(env.outputs.obs, obs_before)
    assert np.array_equal(env.state, state_before)
    a = np.array([0.5, 0.5], dtype=np.float32)
    assert np.array_equal(env.step(a)[0], twin.step(a)[0])  # random streams untouched too


def test_non_finite_action_in_a_batch_changes_no_environment() -> None:
    envs = TrackingVectorEnv(num_envs=3, **SHORT)
    envs.reset(seed=0)
    before = envs.state
    actions = np.zeros((3, 2))
    actions[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"actions\[2, 1\]"):
        envs.step(actions)
    assert np.array_equal(envs.state, before)


@pytest.mark.parametrize("shape", [(3,), (1, 2), (), (2, 1)])
def test_wrong_action_shape_raises(shape: tuple[int, ...]) -> None:
    env = make("hydroarm/Tracking-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(shape, dtype=np.float32))


def test_wrong_batch_action_shape_raises() -> None:
    envs = TrackingVectorEnv(num_envs=3)
    envs.reset(seed=0)
    for shape in [(2, 2), (3, 3), (6,)]:
        with pytest.raises(ValueError, match="shape"):
            envs.step(np.zeros(shape))


def test_out_of_range_actions_are_clipped() -> None:
    env, twin = _twins()
    for raw in ([5.0, -3.0], [1.5, 0.2], [-7.0, 1e9]):
        obs, reward, *_ = env.step(np.array(raw, dtype=np.float32))
        clipped = np.clip(np.array(raw, dtype=np.float32), -1.0, 1.0)
        twin_obs, twin_reward, *_ = twin.step(clipped)
        assert np.array_equal(obs, twin_obs) and reward == twin_reward
        assert np.array_equal(obs[20:22], clipped)  # the observed previous action


@pytest.mark.parametrize(
    "convert",
    [
        lambda a: a.astype(np.float32),
        lambda a: a.astype(np.float64),
        lambda a: a.astype(np.int64),
        lambda a: a.tolist(),
        lambda a: tuple(int(x) for x in a),
        lambda a: a.astype(np.int8)[::-1][::-1],
    ],
)
def test_action_dtypes_are_converted(convert: Callable[[NDArray[Any]], Any]) -> None:
    env, twin = _twins()
    for raw in ([1, 0], [-1, 1], [0, -1]):
        reference = np.array(raw, dtype=np.float64)
        obs, reward, *_ = env.step(convert(reference))
        twin_obs, twin_reward, *_ = twin.step(reference.astype(np.float32))
        assert np.array_equal(obs, twin_obs) and reward == twin_reward


@pytest.mark.parametrize(
    "bad", [np.array(["a", "b"]), ["a", "b"], "ab", np.array([object(), object()]), [1j, 0]]
)
def test_non_numeric_action_is_rejected(bad: Any) -> None:
    env = make("hydroarm/Tracking-v0")
    env.reset(seed=0)
    state = env.state
    with pytest.raises(TypeError, match="actions must be"):
        env.step(bad)
    assert np.array_equal(env.state, state)


def test_unstable_config_terminates_without_nan() -> None:
    huge = {"disturbance": {"kind": "sines", "count": 1, "amplitude": [1e4, 1e4]}}
    env = make("hydroarm/Tracking-v0", **huge)
    observations, _, infos = rollout(env, 0, np.zeros((50, 2), dtype=np.float32))
    assert infos[-1]["diverged"] == "max_error" and len(infos) < 50
    assert np.isfinite(observations).all()
    assert "episode_metrics" in infos[-1]
    envs = TrackingVectorEnv(num_envs=2, autoreset_mode="SameStep", **SHORT, **huge)
    envs.reset(seed=0)
    obs, rewards, terminated, _, infos = envs.step(np.zeros((2, 2)))
    assert terminated.all() and list(infos["final_info"]["diverged"]) == ["max_error"] * 2
    assert np.isfinite(obs).all() and np.isfinite(rewards).all()


def test_overflowing_state_is_reported_non_finite() -> None:
    # Observer gains at the top of their domain make the unlimited baseline blow
    # up within one agent step: the state overflows before |e| reaches max_error.
    env = make(
        "hydroarm/ResidualTracking-v0",
        baseline="fteso-gftsmc-unlimited",
        observer_params={"k1": 1e6, "k2": 1e10, "k3": 1e14},
        max_error=100.0,
    )
    observations, rewards, infos = rollout(env, 0, np.zeros((50, 2), dtype=np.float32))
    assert infos[-1]["diverged"] == "non_finite"
    assert np.isfinite(observations).all() and np.isfinite(env.state).all()


# -- keyword arguments ---------------------------------------------------------


def test_every_config_field_is_a_keyword() -> None:
    single = set(typing.get_type_hints(EnvConfigKwargs))
    vector = set(typing.get_type_hints(VectorEnvConfigKwargs))
    assert vector == set(CONFIG_FIELDS)
    assert single == set(CONFIG_FIELDS) - {"autoreset"}


def test_nested_keywords_merge_into_the_defaults() -> None:
    env = make(
        "hydroarm/Tracking-v0",
        reward={"w_u": 0.1},
        randomize={"cd": [0.8, 1.6]},
        plant=PlantParams(payload_mass=0.5),
        nominal={"m2": 2.5},
        observation={"error_scale": np.float64(0.02)},
        initial_state={"theta": np.array([-0.1, 0.1])},
    )
    config = env.config
    assert config["reward"] == {"e_scale": 1e-3, "w_u": 0.1, "w_da": 0.01, "w_p": 0.0}
    assert config["randomize"]["cd"] == [0.8, 1.6] and config["randomize"]["cm"] is None
    assert config["plant"]["payload_mass"] == 0.5 and config["nominal"]["m2"] == 2.5
    assert config["observation"]["error_scale"] == 0.02
    assert config["initial_state"]["theta"] == [-0.1, 0.1]
    env.reset(seed=0)
    assert 0.8 <= env.plant_params.cd <= 1.6 and env.plant_params.payload_mass == 0.5


def test_baseline_parameters_are_keywords_and_run_like_evaluate() -> None:
    params = {
        "observer_params": {"k1": 90.0, "k2": 4220.0, "k3": 3750.0},
        "law_params": {"k1": [40.0, 25.0], "epsilon": 3.0, "varpi": 30.0},
        "limiter": {"mu": 800.0},
        "velocity": "xhat2",
    }
    env = make("hydroarm/PaperTracking-v0", duration=0.3, **params)
    config = env.config
    assert config["observer_params"]["k2"] == 4220.0 and config["observer_params"]["alpha1"] == 0.7
    assert config["law_params"]["k1"] == [40.0, 25.0] and config["law_params"]["psi"] == 5.0
    env.reset(seed=0)
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(2))
        if terminated or truncated:
            break
    ref = hydroarm.evaluate("fteso-gftsmc", duration=0.3, **params)
    # The environment's metrics cover [0, T); evaluate's also t = T.
    e = np.abs(ref.traces["theta_d"][:-1] - ref.traces["theta"][:-1]).mean(axis=0)
    np.testing.assert_allclose(info["episode_metrics"]["tracking_mean_abs"], e, rtol=1e-12)
    default = make("hydroarm/PaperTracking-v0", duration=0.3)
    default.reset(seed=0)
    for _ in range(30):
        _, _, _, _, dinfo = default.step(np.zeros(2))
    assert (
        dinfo["episode_metrics"]["tracking_mean_abs"]
        != info["episode_metrics"]["tracking_mean_abs"]
    )


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_unknown_keyword_raises_config_error(env_id: str) -> None:
    with pytest.raises(ConfigError, match="`bogus`"):
        gym.make(env_id, bogus=1)
    with pytest.raises(ConfigError, match="`bogus`"):
        gym.make_vec(env_id, num_envs=2, bogus=1)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"reward": {"w_u": -1.0}}, "reward.w_u"),
        ({"reward": {"w_x": 1.0}}, "w_x"),
        ({"duration": "long"}, "`duration`"),
        ({"duration": float("nan")}, "`duration`"),
        ({"frame_skip": 0}, "frame_skip"),
        ({"frame_skip": 1.5}, "`frame_skip`"),
        ({"control": "bogus"}, "`control`"),
        ({"plant": object()}, "`plant`"),
        ({"plant": {"m1": -1.0}}, "plant.m1"),
        ({"randomize": {"cd": [1.6, 0.8]}}, r"randomize.cd\[1\]"),
        ({"baseline": "nonsense"}, "nonsense"),
        ({"render_size": 8}, "`render_size`"),
        ({"task": "swim"}, "`task`"),
        ({"reward": {1: 2}}, "`reward`"),
        ({"max_episode_steps_typo": 3}, "max_episode_steps_typo"),
        ({"observer_params": {"k3": 0.0}}, "observer_params.k3"),
        ({"law_params": {"k2": [60.0, -1.0]}}, r"law_params.k2\[1\]"),
        ({"law_params": {"varpi": float("inf")}}, "law_params.varpi"),
        ({"law_params": {"gain": 1.0}}, "gain"),
        ({"classical_params": {"pd": {"kp": [-1.0, 1.0]}}}, r"classical_params.pd.kp\[0\]"),
        (
            {"classical_params": {"pid": {"integral_limit": [1.0, 0.0]}}},
            r"classical_params.pid.integral_limit\[1\]` = 0",
        ),
        ({"limiter": {"mu": -5.0}}, "limiter.mu"),
    ],
)
def test_invalid_keyword_raises_config_error(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        gym.make("hydroarm/Tracking-v0", **kwargs)


def test_invalid_render_mode() -> None:
    with pytest.raises(ConfigError, match="`render_mode`"):
        TrackingEnv(render_mode="ansi")
    with pytest.raises(ConfigError, match="`render_mode`"):
        TrackingVectorEnv(render_mode="ansi")


def test_invalid_num_envs() -> None:
    with pytest.raises(ConfigError, match="num_envs"):
        gym.make_vec("hydroarm/Tracking-v0", num_envs=0)


def test_reset_options_are_rejected() -> None:
    env = make("hydroarm/Tracking-v0")
    env.reset(options={})
    with pytest.raises(ValueError, match="only the option 'controller'"):
        env.reset(options={"x": 1})


# -- memory ------------------------------------------------------------------


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        resident_pages = int(f.read().split()[1])
    return resident_pages * resource.getpagesize()


@pytest.mark.slow
def test_a_million_agent_steps_do_not_grow_memory() -> None:
    envs = TrackingVectorEnv(num_envs=1000, frame_skip=1, duration=0.01)  # 100-step episodes
    actions = np.zeros((1000, 2))
    envs.reset(seed=0)
    for _ in range(200):  # warm up: allocator pools, episode ends, metrics dicts
        envs.step(actions)
    before = _rss_bytes()
    for _ in range(1000):  # 10⁶ agent steps, 10 episode ends per environment
        envs.step(actions)
    growth = _rss_bytes() - before
    assert growth < 4 * 2**20, f"RSS grew by {growth / 2**20:.1f} MiB"


# -- disturbance recovery time (docs/model.md §13) -------------------------------

_IMPULSES = {
    "kind": "sum",
    "terms": [
        {"kind": "paper"},
        {
            "kind": "impulses",
            "rate": 1.0,
            "amplitude": [-5.0, 5.0],
            "pulse_duration": [0.02, 0.2],
            "step_probability": 0.2,
        },
    ],
}
_RECOVERY = [name for name in METRIC_NAMES if name.startswith("recovery_")]


def test_recovery_metrics_are_keys_and_match_evaluate_on_a_vector_lane() -> None:
    assert _RECOVERY == [
        "recovery_mean",
        "recovery_max",
        "recovery_unrecovered",
        "recovery_impulses",
        "recovery_overflow",
    ]
    duration, seed = 6.0, 5
    envs = TrackingVectorEnv(
        num_envs=2, task="paper", control="residual", duration=duration, disturbance=_IMPULSES
    )
    envs.reset(seed=seed)
    zeros = np.zeros((2, 2), dtype=np.float32)
    while True:
        _, _, terminated, truncated, infos = envs.step(zeros)
        if (terminated | truncated).all():
            break
    assert truncated.all()
    lane = {name: list(infos["episode_metrics"][name][0]) for name in METRIC_NAMES}
    assert lane["recovery_impulses"][0] > 0
    assert np.isfinite(lane["recovery_mean"]).all() and np.isfinite(lane["recovery_max"]).all()
    # `evaluate` over the environment's samples [0, T): one period shorter.
    result = hydroarm.evaluate(
        "fteso-gftsmc",
        scenario={"reference": {"kind": "paper"}, "disturbance": _IMPULSES},
        duration=duration - 1e-4,
        seed=seed,
    )
    metrics = result.metrics()
    assert list(metrics) == list(METRIC_NAMES)
    for name in _RECOVERY:
        assert metrics[name] == lane[name], name
    # The single environment reports the same keys and bits.
    env = make("hydroarm/PaperTracking-v0", duration=duration, disturbance=_IMPULSES)
    env.reset(seed=seed)
    done = False
    while not done:
        _, _, terminated_one, truncated_one, info = env.step(np.zeros(2, dtype=np.float32))
        done = terminated_one or truncated_one
    np.testing.assert_equal(info["episode_metrics"], lane)


def test_recovery_without_impulses_is_nan_and_settings_are_checked() -> None:
    metrics = hydroarm.evaluate("fteso-gftsmc", duration=0.5).metrics()
    assert np.isnan(metrics["recovery_mean"]).all() and np.isnan(metrics["recovery_max"]).all()
    assert metrics["recovery_impulses"] == [0.0, 0.0]
    assert metrics["recovery_unrecovered"] == [0.0, 0.0]
    for recovery, field in (
        ({"tolerance": 0.0}, "recovery.tolerance"),
        ({"tolerance": float("nan")}, "recovery.tolerance"),
        ({"hold": -1.0}, "recovery.hold"),
        ({"hold": float("inf")}, "recovery.hold"),
    ):
        with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
            hydroarm.evaluate("fteso-gftsmc", duration=0.1, recovery=recovery)
        with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
            make("hydroarm/Tracking-v0", recovery=recovery)
    with pytest.raises(ConfigError, match="holds"):
        make("hydroarm/Tracking-v0", recovery={"holds": 1.0})


def _noise(generator: str) -> dict[str, Any]:
    """The default tracking disturbance with its noise drawn by `generator`."""
    return {
        "kind": "sum",
        "terms": [
            {"kind": "sines"},
            {
                "kind": "ornstein_uhlenbeck",
                "sigma": [0.5, 0.5],
                "tau_c": 0.2,
                "generator": generator,
            },
        ],
    }


def _noisy_rollout(generator: str, seed: int) -> NDArray[np.float32]:
    envs = gym.make_vec(
        "hydroarm/Tracking-v0", num_envs=20, duration=0.1, disturbance=_noise(generator)
    )
    obs, _ = envs.reset(seed=seed)
    rows = [obs]
    for _ in range(5):
        obs, *_ = envs.step(np.zeros((20, 2), dtype=np.float32))
        rows.append(obs)
    envs.close()
    return np.stack(rows)


def test_the_noise_generator_is_a_disturbance_key() -> None:
    # 20 environments: a block of 16 in lanes and four narrower ones.
    splitmix = _noisy_rollout("splitmix", 3)
    np.testing.assert_array_equal(splitmix, _noisy_rollout("splitmix", 3))
    assert np.isfinite(splitmix).all()
    assert not np.array_equal(splitmix, _noisy_rollout("chacha8", 3))
    with pytest.raises(ConfigError, match="mt19937"):
        gym.make("hydroarm/Tracking-v0", disturbance=_noise("mt19937"))
