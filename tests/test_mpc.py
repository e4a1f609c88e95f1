"""The iLQR yardstick of agents/examples.py on the nominal plant."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import hydroarm

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from agents.examples import ILQRPolicy, ILQRResidualPolicy  # noqa: E402


def observation(x: np.ndarray, theta_d: np.ndarray) -> np.ndarray:
    """The observation of state ``x`` tracking a constant ``theta_d``, default scales,
    the observer's velocity estimate equal to the true rate."""
    obs = np.zeros(22, dtype=np.float32)
    obs[0:2] = (theta_d - x[:2]) / 0.01
    obs[8:10] = x[2:] / 2.0
    obs[10:12] = theta_d
    return obs


def test_ilqr_drives_the_error_down_on_the_nominal_plant() -> None:
    # The plant is the policy's own model and there is no disturbance, so the
    # only mismatch is the integration (10 RK4 steps of 1 ms against one of
    # 10 ms, about 1e-5 rad per step): the error must fall from 0.1 rad to
    # the level that mismatch allows. The bound, 1 % of the initial error
    # after 1 s, is loose against that.
    plant = hydroarm.Plant()
    policy = ILQRPolicy()
    theta_d = np.array([0.3, -0.5])
    x = np.concatenate([theta_d + [0.1, -0.1], np.zeros(2)])
    for _ in range(100):
        tau = policy(observation(x, theta_d)) * policy.phi
        for _ in range(10):
            x = plant.rk4_step(x, tau, np.zeros(2), 1e-3)
    assert np.max(np.abs(x[:2] - theta_d)) < 1e-3
    assert np.max(np.abs(x[2:])) < 1e-2


def test_one_iteration_does_not_increase_the_cost() -> None:
    policy = ILQRPolicy()
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = np.concatenate([rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)])
        theta_d = rng.uniform(-1, 1, 2)
        x0, x_ref, tau_ff = policy.reference(observation(x, theta_d))
        u = rng.uniform(-20, 20, (policy.horizon, 2))
        xs, u_clipped = policy.rollout(x0, u)
        before = policy.cost(xs, u_clipped, x_ref, tau_ff)
        _, _, after = policy.iterate(x0, u, x_ref, tau_ff)
        assert after <= before
        assert after < before  # from a random plan there is a descent


def test_residual_mode_returns_the_difference_to_the_baseline() -> None:
    direct, residual = ILQRPolicy(), ILQRResidualPolicy()
    obs = observation(np.array([0.2, 0.1, 0.0, 0.0]), np.array([0.2, 0.1]))
    obs[18:20] = [0.1, -0.05]  # the baseline's torque / phi
    tau = direct(obs) * direct.phi
    want = np.clip((tau - obs[18:20].astype(np.float64) * 50.0) / 5.0, -1, 1)
    np.testing.assert_allclose(residual(obs), want, rtol=1e-12, atol=1e-12)
    assert residual(obs[None]).shape == (1, 2)
