"""Gain scheduling and per-environment controller parameters on the Python
surfaces: gymnasium.make / make_vec, reset options and infos, the SB3 VecEnv,
bad input (docs/model.md §12.1–§12.2)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import hydroarm
from hydroarm import ConfigError
from hydroarm.sb3 import make_vec_env

SHORT: dict[str, Any] = {"duration": 0.2, "frame_skip": 20, "sensor_noise": 1e-4}
KEYS = ["observer.bandwidth", "law.k1", "law.psi", "law.varpi"]


def test_the_registered_ids_schedule_the_default_parameters() -> None:
    env = gym.make("hydroarm/GainScheduling-v0", **SHORT)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (8,), np.float32)
    assert env.observation_space.shape == (28,)
    assert env.unwrapped.schedule == tuple(KEYS)  # type: ignore[attr-defined]
    both = gym.make("hydroarm/ResidualGainScheduling-v0", **SHORT)
    assert both.action_space.shape == (10,) and both.observation_space.shape == (30,)
    names = hydroarm._native.observation_features(False, 5, False)
    assert names.count("previous_action") == 5 and len(names) * 2 == 30
    # The kwarg on the other ids does the same.
    same = gym.make("hydroarm/Tracking-v0", control="gains", **SHORT)
    assert same.action_space.shape == (8,)


def test_a_zero_action_is_the_residual_modes_zero_action() -> None:
    gains = gym.make("hydroarm/GainScheduling-v0", **SHORT)
    residual = gym.make("hydroarm/ResidualTracking-v0", **SHORT)
    og, _ = gains.reset(seed=3)
    orr, _ = residual.reset(seed=3)
    for _ in range(15):  # past the 10-step episode: reset again
        og, rg, tg, ug, _ = gains.step(np.zeros(8, np.float32))
        orr, rr, tr, ur, _ = residual.step(np.zeros(2, np.float32))
        assert np.array_equal(og[:20], orr[:20]) and rg == rr and (tg, ug) == (tr, ur)
        if tg or ug:
            og, _ = gains.reset()
            orr, _ = residual.reset()


def test_reset_options_set_the_controller_and_info_reports_it() -> None:
    env = gym.make("hydroarm/GainScheduling-v0", **SHORT)
    _, info = env.reset(seed=0)
    assert info["controller"]["law.k1"].tolist() == [60.0, 60.0]
    assert "law.kp" not in info["controller"]  # GFTSMC has no Kp
    _, info = env.reset(options={"controller": {"law.k1": [40.0, 70.0], "observer.k3": 2e4}})
    assert info["controller"]["law.k1"].tolist() == [40.0, 70.0]
    assert info["controller"]["observer.k3"].tolist() == [2e4, 2e4]
    # Later episodes keep them; a scheduled step scales them within the range.
    _, info = env.reset()
    assert info["controller"]["law.k1"].tolist() == [40.0, 70.0]
    env.step(np.array([0, 0, 1, -1, 0, 0, 0, 0], np.float32))
    k1 = env.unwrapped.controller_params()["law.k1"]  # type: ignore[attr-defined]
    np.testing.assert_allclose(k1, [160.0, 17.5], rtol=1e-14)
    episode = env.unwrapped.controller_params(episode=True)  # type: ignore[attr-defined]
    assert episode["law.k1"].tolist() == [40.0, 70.0]
    for bad, match in [
        ({"law.gain": 1.0}, "`controller.law.gain`"),
        ({"law.kp": 1.0}, "not a parameter of the baseline"),
        ({"law.k1": [1.0, 2.0, 3.0]}, r"`controller.law.k1` has shape \(3,\)"),
        ({"law.k1": -1.0}, r"`controller.law.k1\[0\]` = -1"),
        ({"law.k1": 1e5}, "schedule.law.k1"),
    ]:
        with pytest.raises(ConfigError, match=match):
            env.reset(options={"controller": bad})
        # Nothing changed.
        _, info = env.reset()
        assert info["controller"]["law.k1"].tolist() == [40.0, 70.0]
    with pytest.raises(ValueError, match="only the option 'controller'"):
        env.reset(options={"gains": 1})


def test_per_environment_values_in_a_batch_equal_each_environment_alone() -> None:
    n = 4
    k1 = np.array([[30.0, 40.0], [60.0, 60.0], [90.0, 50.0], [45.0, 120.0]])
    envs = gym.make_vec("hydroarm/GainScheduling-v0", num_envs=n, **SHORT)
    obs, infos = envs.reset(seed=10, options={"controller": {"law.k1": k1}})
    assert np.array_equal(infos["controller"]["law.k1"], k1) and infos["_controller"].all()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(8, n, 8)).astype(np.float32)
    batch = [obs]
    for a in actions:
        batch.append(envs.step(a)[0])
    for i in range(n):
        env = gym.make("hydroarm/GainScheduling-v0", **SHORT)
        o, _ = env.reset(seed=10 + i, options={"controller": {"law.k1": k1[i]}})
        alone = [o] + [env.step(a[i])[0] for a in actions]
        for k, (b, s) in enumerate(zip(batch, alone, strict=True)):
            assert np.array_equal(b[i], s), f"env {i} step {k}"
    # Rows of environments not reset are ignored; a wrong shape is refused.
    mask = np.array([True, False, False, False])
    _, infos = envs.reset(options={"reset_mask": mask, "controller": {"law.k1": k1 * 2}})
    params = envs.controller_params(episode=True)  # type: ignore[attr-defined]
    assert params["law.k1"][0].tolist() == (k1[0] * 2).tolist()
    assert np.array_equal(params["law.k1"][1:], k1[1:])
    with pytest.raises(ConfigError, match=r"shape \(3, 2\)"):
        envs.reset(options={"controller": {"law.k1": k1[:3]}})


def test_randomised_controller_parameters_follow_the_seed() -> None:
    kwargs = dict(SHORT, randomize={"controller": {"law.varpi": [40.0, 120.0]}})
    draws = []
    for seed in (5, 5, 6):
        envs = gym.make_vec("hydroarm/ResidualTracking-v0", num_envs=3, **kwargs)
        _, infos = envs.reset(seed=seed)
        draws.append(infos["controller"]["law.varpi"])
    assert np.array_equal(draws[0], draws[1]) and not np.array_equal(draws[0], draws[2])
    assert ((draws[0] >= 40.0) & (draws[0] <= 120.0)).all()
    with pytest.raises(ConfigError, match="randomize.controller"):
        gym.make("hydroarm/Tracking-v0", randomize={"controller": {"law.gain": [1, 2]}})


def test_bad_schedules_are_refused_naming_the_field() -> None:
    for schedule, match in [
        ({"law": ["gain"]}, r"`schedule.law` = \"gain\""),
        ({"range": 1.0}, r"`schedule.range` = 1"),
        ({"law": ["kp"]}, "not a parameter of the baseline fteso-gftsmc"),
        ({"law": ["k2"], "observer": []}, None),
    ]:
        if match is None:
            env = gym.make("hydroarm/GainScheduling-v0", schedule=schedule)
            assert env.action_space.shape == (2,)
            continue
        with pytest.raises(ConfigError, match=match):
            gym.make("hydroarm/GainScheduling-v0", schedule=schedule)
    smc = gym.make("hydroarm/GainScheduling-v0", baseline="fteso-smc")
    assert smc.unwrapped.schedule == tuple(KEYS)  # type: ignore[attr-defined]
    with pytest.raises(ConfigError, match="not a parameter of the baseline fteso-smc"):
        gym.make("hydroarm/GainScheduling-v0", baseline="fteso-smc", schedule={"law": ["k2"]})
    pid = gym.make("hydroarm/GainScheduling-v0", baseline="none-pid")
    assert pid.unwrapped.schedule == (  # type: ignore[attr-defined]
        "observer.bandwidth",
        "law.kp",
        "law.ki",
        "law.kd",
    )
    env = gym.make("hydroarm/GainScheduling-v0", **SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(8,\)"):
        env.step(np.zeros(2, np.float32))
    with pytest.raises(ValueError, match=r"actions\[3\] = nan"):
        env.step(np.array([0, 0, 0, np.nan, 0, 0, 0, 0], np.float32))


def test_the_sb3_vec_env_takes_controller_options() -> None:
    venv = make_vec_env("hydroarm/GainScheduling-v0", 2, seed=0, **SHORT)
    assert venv.action_space.shape == (8,)
    venv.set_options([{"controller": {"law.psi": 2.0}}, {}])
    venv.reset()
    assert venv.reset_infos[0]["controller"]["law.psi"].tolist() == [2.0, 2.0]
    assert venv.reset_infos[1]["controller"]["law.psi"].tolist() == [5.0, 5.0]
    obs, rewards, dones, infos = venv.step(np.zeros((2, 8), np.float32))
    assert obs.shape == (2, 28) and rewards.shape == (2,)
    venv.set_options({"gains": 1})
    with pytest.raises(ValueError, match="only the reset option 'controller'"):
        venv.reset()


def test_the_mean_error_observation_is_appended() -> None:
    env = gym.make("hydroarm/ResidualTracking-v0", observation={"mean_error": True}, **SHORT)
    assert env.observation_space.shape == (24,)
    obs, _ = env.reset(seed=0)
    assert obs[22:24].tolist() == obs[0:2].tolist()
    features = hydroarm._native.observation_features(False, 1, True)
    assert features[-1] == "mean_tracking_error"


def test_evaluate_takes_per_joint_controller_values_as_an_environment_does() -> None:
    values = {"observer.k1": [150.0, 210.0], "law.varpi": [60.0, 95.0], "limiter.mu": 3000.0}
    result = hydroarm.evaluate(duration=0.3, controller=values)
    env = gym.make("hydroarm/PaperTracking-v0", control="gains", duration=0.3, frame_skip=30)
    _, info = env.reset(seed=0, options={"controller": values})
    assert info["controller"]["observer.k1"].tolist() == [150.0, 210.0]
    theta = result.traces["theta"]
    for k in range(1, 11):
        env.step(np.zeros(8, np.float32))
        state = env.unwrapped.state  # type: ignore[attr-defined]
        assert state[:2].tolist() == theta[30 * k].tolist(), k
    default = hydroarm.evaluate(duration=0.3)
    assert not np.array_equal(default.traces["theta"], theta)
    with pytest.raises(ConfigError, match="`controller.law.kp`"):
        hydroarm.evaluate(duration=0.1, controller={"law.kp": 1.0})
