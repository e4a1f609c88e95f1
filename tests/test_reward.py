"""The power term of the reward: ``w_p Σ_j mean|τ_j θ̇_j|`` (off by default)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hydroarm  # noqa: F401  (registers the ids)
from hydroarm import ConfigError


def test_power_is_reported_unweighted_and_weighted_into_the_reward() -> None:
    on = gym.make("hydroarm/ResidualTracking-v0", duration=0.3, reward={"w_p": 0.2})
    off = gym.make("hydroarm/ResidualTracking-v0", duration=0.3)
    on.reset(seed=2)
    off.reset(seed=2)
    energy = 0.0
    while True:
        a = np.full(2, 0.1, dtype=np.float32)
        _, r_on, term, trunc, info_on = on.step(a)
        _, r_off, _, _, info_off = off.step(a)
        assert info_on["power"] == info_off["power"] > 0.0
        assert r_off - r_on == pytest.approx(0.2 * info_on["power"], rel=1e-12, abs=1e-15)
        energy += info_on["power"] * 1e-4 * 100
        if term or trunc:
            break
    # Summed over the episode, the power is the energy metric.
    assert energy == pytest.approx(sum(info_on["episode_metrics"]["energy"]), rel=1e-9)


def test_vector_infos_carry_the_power() -> None:
    envs = gym.make_vec("hydroarm/Tracking-v0", num_envs=3, duration=0.1)
    envs.reset(seed=0)
    _, _, _, _, infos = envs.step(np.zeros((3, 2), dtype=np.float32))
    assert infos["power"].shape == (3,) and np.all(infos["power"] >= 0.0)
    envs.close()


@pytest.mark.parametrize("value", [-1.0, float("nan"), 2e6])
def test_a_power_weight_out_of_its_domain_is_refused(value: float) -> None:
    with pytest.raises(ConfigError, match=r"`reward\.w_p`"):
        gym.make("hydroarm/Tracking-v0", reward={"w_p": value})
