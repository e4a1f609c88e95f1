"""The stable-baselines3 surface: ``hydroarm.sb3.make_vec_env`` and ``HydroarmVecEnv``."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

import hydroarm
from hydroarm import ConfigError, TrackingEnv, TrackingVectorEnv
from hydroarm.envs import ENV_IDS
from hydroarm.sb3 import HydroarmVecEnv, make_vec_env

SHORT: dict[str, Any] = {"duration": 0.5}
THREE_STEPS: dict[str, Any] = {"duration": 0.03}


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread() -> Iterator[None]:
    # Two torch threads on a two-core machine make the small updates here an
    # order of magnitude slower; one is plenty.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def single(env_id: str = "hydroarm/Tracking-v0", **kwargs: Any) -> TrackingEnv:
    env = gym.make(env_id, **kwargs).unwrapped
    assert isinstance(env, TrackingEnv)
    return env


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_check_env(env_id: str) -> None:
    check_env(gym.make(env_id, **SHORT))
    check_env(gym.make(env_id, **SHORT).unwrapped)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_vec_env_is_one_native_batch(env_id: str) -> None:
    venv = make_vec_env(env_id, n_envs=3, seed=0, **SHORT)
    assert isinstance(venv, HydroarmVecEnv) and isinstance(venv, VecEnv)
    assert isinstance(venv.env, TrackingVectorEnv) and venv.env.native.num_envs == 3
    assert venv.num_envs == 3
    a = venv.env.native.action_dim  # 2, or 2 per scheduled parameter (+ 2)
    assert a == {"gains": 8, "gains+residual": 10}.get(gym.spec(env_id).kwargs["control"], 2)
    assert venv.observation_space == gym.spaces.Box(-np.inf, np.inf, (20 + a,), np.float32)
    assert venv.action_space == gym.spaces.Box(-1.0, 1.0, (a,), np.float32)
    assert venv.env.metadata["autoreset_mode"] is gym.vector.AutoresetMode.SAME_STEP
    assert venv.get_attr("task")[0] == gym.spec(env_id).kwargs["task"]
    obs = venv.reset()
    assert obs.shape == (3, 20 + a) and obs.dtype == np.float32
    venv.close()


def test_episode_end_follows_sb3_conventions() -> None:
    venv = make_vec_env("hydroarm/Tracking-v0", n_envs=2, seed=10, **THREE_STEPS)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, size=(3, 2, 2)).astype(np.float32)
    venv.reset()
    for a in actions[:2]:
        _, _, dones, infos = venv.step(a)
        assert not dones.any()
        assert all(info["TimeLimit.truncated"] is False for info in infos)
        assert all("terminal_observation" not in info for info in infos)
    obs, rewards, dones, infos = venv.step(actions[2])
    assert dones.all() and rewards.dtype == np.float32
    for i, info in enumerate(infos):
        env = single(**THREE_STEPS)
        env.reset(seed=10 + i)
        for a in actions[:, i]:
            last, reward, terminated, truncated, single_info = env.step(a)
        assert truncated and not terminated
        assert info["TimeLimit.truncated"] is True
        assert np.array_equal(info["terminal_observation"], last)
        assert rewards[i] == np.float32(reward)
        # assert_equal: NaN (the recovery time without an impulse) equals NaN.
        np.testing.assert_equal(info["episode_metrics"], single_info["episode_metrics"])
        assert info["tracking_error"] == single_info["tracking_error"]
        assert info["diverged"] == ""
        assert "episode" not in info  # VecMonitor's job
        assert np.array_equal(obs[i], env.reset()[0])  # same-step autoreset


def test_termination_is_not_a_time_limit() -> None:
    huge = {"disturbance": {"kind": "sines", "count": 1, "amplitude": [1e4, 1e4]}}
    venv = make_vec_env("hydroarm/Tracking-v0", n_envs=2, seed=0, **huge)
    venv.reset()
    _, _, dones, infos = venv.step(np.zeros((2, 2), dtype=np.float32))
    assert dones.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is False and info["diverged"] == "max_error"
        assert np.isfinite(info["terminal_observation"]).all()


def test_seed_is_used_once_by_reset() -> None:
    venv = make_vec_env("hydroarm/Tracking-v0", n_envs=3, **SHORT)
    assert venv.seed(5) == [5, 6, 7]
    first = venv.reset()
    reference = TrackingVectorEnv(num_envs=3, **SHORT).reset(seed=5)[0]
    assert np.array_equal(first, reference)
    second = venv.reset()  # the seeds were used up: the streams continue
    assert not np.array_equal(first, second)
    seeded = make_vec_env("hydroarm/Tracking-v0", n_envs=3, seed=5, **SHORT)
    assert np.array_equal(seeded.reset(), reference)


def test_bad_actions() -> None:
    venv = make_vec_env("hydroarm/Tracking-v0", n_envs=2, seed=0)
    venv.reset()
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.array([[0.0, np.nan], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 2)))
    with pytest.raises(TypeError, match="actions must be"):
        venv.step(np.array([["a", "b"], ["c", "d"]]))


def test_attributes_and_methods() -> None:
    venv = make_vec_env(
        "hydroarm/Tracking-v0", n_envs=3, seed=0, randomize={"cd": [0.8, 1.6]}, **SHORT
    )
    venv.reset()
    assert venv.get_attr("render_mode") == [None, None, None]
    configs = venv.get_attr("config")
    assert len(configs) == 3 and configs[0]["randomize"]["cd"] == [0.8, 1.6]
    configs[0]["duration"] = 99.0  # a copy
    assert venv.get_attr("config", indices=0)[0]["duration"] == 0.5
    params = venv.get_attr("plant_params")
    assert len({p.cd for p in params}) == 3  # randomised per environment
    assert venv.env_method("plant_params", indices=[1]) == [params[1]]
    assert params == list(venv.env.plant_params)
    assert np.array_equal(venv.get_attr("state", indices=[2])[0], venv.env.state[2])
    assert venv.env_method("get_wrapper_attr", "episode_steps") == [50, 50, 50]
    assert venv.has_attr("config") and not venv.has_attr("bogus")
    with pytest.raises(AttributeError, match="supported"):
        venv.get_attr("bogus")
    with pytest.raises(AttributeError, match="fixed at construction"):
        venv.set_attr("reward", {"w_u": 1.0})
    with pytest.raises(AttributeError, match="no method"):
        venv.env_method("bogus")
    with pytest.raises(IndexError):
        venv.get_attr("state", indices=[3])
    assert venv.env_is_wrapped(Monitor) == [False, False, False]
    obs, info = venv.env_method("reset", seed=42, indices=[1])[0]
    assert info == {}
    assert np.array_equal(obs, single(randomize={"cd": [0.8, 1.6]}, **SHORT).reset(seed=42)[0])


def test_rendering() -> None:
    venv = make_vec_env("hydroarm/Tracking-v0", n_envs=4, seed=0, render_mode="rgb_array")
    venv.reset()
    assert venv.render_mode == "rgb_array"
    grid = venv.render()
    assert grid is not None and grid.shape == (512, 512, 3) and grid.dtype == np.uint8
    images = venv.get_images()
    assert len(images) == 4 and all(i is not None and i.shape == (256, 256, 3) for i in images)
    assert len(venv.env_method("render", indices=[0, 3])) == 2
    plain = make_vec_env("hydroarm/Tracking-v0", n_envs=1)
    with pytest.warns(UserWarning, match="render"):
        assert plain.render() is None


def test_make_vec_env_arguments() -> None:
    with pytest.raises(ConfigError, match="same-step"):
        make_vec_env("hydroarm/Tracking-v0", autoreset_mode="NextStep")
    with pytest.raises(ConfigError, match="same-step"):
        make_vec_env("hydroarm/Tracking-v0", autoreset="disabled")
    make_vec_env("hydroarm/Tracking-v0", autoreset="same_step")
    with pytest.raises(ConfigError, match="`bogus`"):
        make_vec_env("hydroarm/Tracking-v0", bogus=1)
    with pytest.raises(ValueError, match="not a hydroarm environment"):
        make_vec_env("CartPole-v1")
    venv = make_vec_env(gym.spec("hydroarm/PaperTracking-v0"), n_envs=2, control="direct")
    assert venv.get_attr("config")[0]["control"] == "direct"
    assert venv.env.spec is not None and venv.env.spec.kwargs["num_envs"] == 2


def _wrapped(env_id: str, n_envs: int, seed: int) -> VecNormalize:
    return VecNormalize(VecMonitor(make_vec_env(env_id, n_envs=n_envs, seed=seed, **SHORT)))


def test_ppo_learns_saves_and_reloads(tmp_path: Path) -> None:
    venv = _wrapped("hydroarm/ResidualTracking-v0", n_envs=4, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=128, n_epochs=2, device="cpu", seed=0)
    model.learn(2048)
    assert len(model.ep_info_buffer) > 0  # VecMonitor's "episode" infos reached the model
    episode = model.ep_info_buffer[-1]
    assert episode["l"] == 50 and np.isfinite(episode["r"])
    model.save(tmp_path / "ppo")
    venv.save(str(tmp_path / "vecnormalize.pkl"))
    loaded = PPO.load(tmp_path / "ppo", device="cpu")
    eval_env = VecNormalize.load(
        str(tmp_path / "vecnormalize.pkl"),
        VecMonitor(make_vec_env("hydroarm/ResidualTracking-v0", n_envs=4, seed=1, **SHORT)),
    )
    eval_env.training = False
    obs = eval_env.reset()
    action, _ = loaded.predict(obs, deterministic=True)
    expected, _ = model.predict(obs, deterministic=True)
    assert action.shape == (4, 2) and np.array_equal(action, expected)
    episodes = 0
    for _ in range(50):
        obs, _, _, infos = eval_env.step(loaded.predict(obs, deterministic=True)[0])
        episodes += sum("episode" in info for info in infos)
    assert episodes == 4


def test_sac_learns_saves_and_reloads(tmp_path: Path) -> None:
    venv = make_vec_env("hydroarm/Tracking-v0", n_envs=1, seed=0, **SHORT)
    model = SAC(
        "MlpPolicy",
        VecMonitor(venv),
        learning_starts=100,
        batch_size=64,
        policy_kwargs={"net_arch": [64, 64]},
        device="cpu",
        seed=0,
    )
    model.learn(300)
    assert model.num_timesteps == 300
    model.save(tmp_path / "sac")
    loaded = SAC.load(tmp_path / "sac", device="cpu")
    obs = venv.reset()
    action, _ = loaded.predict(obs, deterministic=True)
    assert action.shape == (1, 2) and np.all(np.abs(action) <= 1.0)
    assert np.array_equal(action, model.predict(obs, deterministic=True)[0])


def test_vec_monitor_reports_episodes() -> None:
    venv = VecMonitor(make_vec_env("hydroarm/ResidualTracking-v0", n_envs=2, seed=0, **SHORT))
    venv.reset()
    episodes = []
    for _ in range(50):
        _, _, dones, infos = venv.step(np.zeros((2, 2), dtype=np.float32))
        episodes += [info["episode"] for info in infos if "episode" in info]
    assert dones.all() and len(episodes) == 2
    assert all(e["l"] == 50 for e in episodes)
    assert all("episode_metrics" in info for info in infos)


def test_sb3_is_optional_and_reached_as_hydroarm_sb3() -> None:
    # A fresh interpreter: this one has imported stable-baselines3 already.
    script = (
        "import sys\n"
        "import hydroarm\n"
        "assert 'stable_baselines3' not in sys.modules, 'import hydroarm imported SB3'\n"
        "assert 'hydroarm.sb3' not in sys.modules, 'import hydroarm imported hydroarm.sb3'\n"
        "import hydroarm.sb3\n"
        "assert 'stable_baselines3' in sys.modules\n"
        "venv = hydroarm.sb3.make_vec_env('hydroarm/Tracking-v0', n_envs=2, duration=0.03)\n"
        "print(type(venv).__module__, type(venv).__name__, venv.num_envs)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["hydroarm.sb3", "HydroarmVecEnv", "2"]
    assert hydroarm.sb3.__all__ == ["HydroarmVecEnv", "make_vec_env"]
