"""Hand-written policies for ``agents/evaluate.py --policy`` and :func:`evaluate_policy`.

A policy maps one observation (float32, shape ``(22,)``, features in the order
of ``hydroarm._native.observation_features(False)``) to an action in
``[-1, 1]²``. The first two features are the tracking error ``θd − y`` divided
by ``observation.error_scale`` (0.01 rad by default).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray


def proportional_residual(obs: NDArray[np.float32]) -> NDArray[np.float64]:
    """A proportional residual on the measured error: ``a = 0.5 e / 0.01 rad``.

    In residual mode (5 N·m per unit action) that is 250 N·m/rad added to
    FTESO-GFTSMC's torque, held over each 10 ms agent step.
    """
    return np.clip(0.5 * np.asarray(obs[:2], dtype=np.float64), -1.0, 1.0)


def zero(obs: NDArray[Any]) -> NDArray[np.float64]:
    """The zero action: the baseline alone in residual mode, no torque in direct mode."""
    return np.zeros(2)


class ILQRPolicy:
    """An iLQR model-predictive controller on the nominal plant: a yardstick.

    Every agent step it re-plans ``horizon`` steps of ``dt`` (the agent step,
    ``dt_ctrl × frame_skip`` = 10 ms by default) on the *nominal* model
    (``PlantParams()``, still water, no disturbance: it knows nothing the
    environment draws), each step one RK4 step ``Plant.rk4_step`` with the
    torque held, linearised by ``Plant.step_jacobian``. It applies the first
    torque of the plan.

    State: what a real controller has, ``θ = θd − e`` from the measured
    tracking error and ``θ̇ = x̂2``, the observer's velocity estimate (the
    environment's FTESO), both read from the observation. The reference: only
    the current sample ``(θd, θ̇d, θ̈d)`` is observable, so the plan holds it,
    ``θd(t) = θd + θ̇d t + ½ θ̈d t²`` over the horizon.

    Cost over the horizon, ``Σ_k ½ |θ_k − θd_k|²_Q + ½ |θ̇_k − θ̇d_k|²_Qv +
    ½ |τ_k − τff_k|²_R`` plus the terminal angle and rate terms, with
    ``Q = w_angle I``, ``Qv = w_rate I``, ``R = w_torque I`` and ``τff`` the
    nominal inverse dynamics of the held reference (so holding the arm up
    against gravity costs nothing). Torques are clipped to ``±phi`` in every
    rollout. Warm start: the previous plan shifted by one step, or ``τff``
    when the measured state is far from what the previous plan predicted (a
    new episode). Each step runs ``iterations`` iLQR iterations, each a
    backward Riccati pass with regularisation ``mu`` and a forward line
    search over step fractions ``1, ½, ¼, ⅛`` that keeps the first that
    lowers the cost.

    The policy is batched (one plan per row of the batch ``run_episodes``
    steps). ``control`` is the environment's mode: ``"direct"`` returns
    ``τ/phi``, ``"residual"`` returns ``(τ − τ_baseline)/residual_scale`` with the
    baseline's torque read from the observation. The scales must be the
    environment's ``observation`` settings (the defaults here are its defaults).
    """

    batched = True

    def __init__(
        self,
        *,
        control: str = "direct",
        horizon: int = 20,
        dt: float = 0.01,
        iterations: int = 2,
        w_angle: float = 1e6,
        w_rate: float = 1e2,
        w_torque: float = 1.0,
        mu: float = 1e-6,
        phi: float = 50.0,
        residual_scale: float = 5.0,
        error_scale: float = 0.01,
        velocity_scale: float = 2.0,
        angle_scale: float = 1.0,
        acceleration_scale: float = 5.0,
    ) -> None:
        import hydroarm

        if control not in ("direct", "residual"):
            raise ValueError(f"control must be 'direct' or 'residual', got {control!r}")
        self.plant = hydroarm.Plant()
        self.control = control
        self.horizon, self.dt, self.iterations = horizon, dt, iterations
        self.q = np.array([w_angle, w_angle, w_rate, w_rate])
        self.r = w_torque
        self.mu = mu
        self.phi, self.residual_scale = phi, residual_scale
        self.scales = (error_scale, velocity_scale, angle_scale, acceleration_scale)
        self._plans: dict[int, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
        self.solve_seconds: list[float] = []

    # -- the problem ---------------------------------------------------------

    def reference(
        self, obs: NDArray[np.float32]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(x0, x_ref, τff)``: the state, the held reference ``(N+1, 4)`` and its
        feed-forward ``(N, 2)``."""
        e_s, v_s, a_s, acc_s = self.scales
        o = np.asarray(obs, dtype=np.float64)
        theta_d, theta_d_dot, theta_d_ddot = o[10:12] * a_s, o[12:14] * v_s, o[14:16] * acc_s
        x0 = np.concatenate([theta_d - o[0:2] * e_s, o[8:10] * v_s])
        t = self.dt * np.arange(self.horizon + 1)[:, None]
        x_ref = np.concatenate(
            [theta_d + theta_d_dot * t + 0.5 * theta_d_ddot * t**2, theta_d_dot + theta_d_ddot * t],
            axis=1,
        )
        tau_ff = np.stack(
            [
                self.plant.mass_matrix(x[:2]) @ theta_d_ddot + self.plant.bias_torque(x[:2], x[2:])
                for x in x_ref[:-1]
            ]
        )
        return x0, x_ref, tau_ff

    def rollout(
        self, x0: NDArray[np.float64], u: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """States ``(N+1, 4)`` under the torques ``u`` clipped to ``±phi``, and those torques."""
        u = np.clip(u, -self.phi, self.phi)
        xs = np.empty((len(u) + 1, 4))
        xs[0] = x0
        zero = np.zeros(2)
        for k, uk in enumerate(u):
            xs[k + 1] = self.plant.rk4_step(xs[k], uk, zero, self.dt)
        return xs, u

    def cost(
        self,
        xs: NDArray[np.float64],
        u: NDArray[np.float64],
        x_ref: NDArray[np.float64],
        tau_ff: NDArray[np.float64],
    ) -> float:
        """The plan's cost."""
        dx = xs - x_ref
        return float(0.5 * np.sum(self.q * dx**2) + 0.5 * self.r * np.sum((u - tau_ff) ** 2))

    def iterate(
        self,
        x0: NDArray[np.float64],
        u: NDArray[np.float64],
        x_ref: NDArray[np.float64],
        tau_ff: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        """One iLQR iteration from the torques ``u``: ``(u, states, cost)``, never a higher cost."""
        xs, u = self.rollout(x0, u)
        j0 = self.cost(xs, u, x_ref, tau_ff)
        n = len(u)
        zero = np.zeros(2)
        vx = self.q * (xs[n] - x_ref[n])
        vxx = np.diag(self.q)
        ks = np.empty((n, 2))
        gains = np.empty((n, 2, 4))
        for k in range(n - 1, -1, -1):
            a, b = self.plant.step_jacobian(xs[k], u[k], zero, dt=self.dt)
            qx = self.q * (xs[k] - x_ref[k]) + a.T @ vx
            qu = self.r * (u[k] - tau_ff[k]) + b.T @ vx
            vxx_b = vxx @ b
            qxx = np.diag(self.q) + a.T @ vxx @ a
            quu = self.r * np.eye(2) + b.T @ vxx_b + self.mu * np.eye(2)
            qux = vxx_b.T @ a
            quu_inv = np.linalg.inv(quu)
            ks[k] = -quu_inv @ qu
            gains[k] = -quu_inv @ qux
            vx = qx + gains[k].T @ quu @ ks[k] + gains[k].T @ qu + qux.T @ ks[k]
            vxx = qxx + gains[k].T @ quu @ gains[k] + gains[k].T @ qux + qux.T @ gains[k]
            vxx = 0.5 * (vxx + vxx.T)
        for alpha in (1.0, 0.5, 0.25, 0.125):
            new_x = np.empty_like(xs)
            new_x[0] = x0
            new_u = np.empty_like(u)
            for k in range(n):
                uk = u[k] + alpha * ks[k] + gains[k] @ (new_x[k] - xs[k])
                new_u[k] = np.clip(uk, -self.phi, self.phi)
                new_x[k + 1] = self.plant.rk4_step(new_x[k], new_u[k], zero, self.dt)
            j = self.cost(new_x, new_u, x_ref, tau_ff)
            if j < j0:
                return new_u, new_x, j
        return u, xs, j0

    def plan(self, row: int, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        """The first torque of row ``row``'s plan at ``obs``."""
        x0, x_ref, tau_ff = self.reference(obs)
        previous = self._plans.get(row)
        u = tau_ff.copy()
        if previous is not None:
            old_u, old_x = previous
            # The previous plan's prediction of this state; far from it, a new episode.
            if np.max(np.abs(old_x[1, :2] - x0[:2])) < 0.05:
                u = np.concatenate([old_u[1:], old_u[-1:]])
        xs = x0[None]
        for _ in range(self.iterations):
            u, xs, _ = self.iterate(x0, u, x_ref, tau_ff)
        if xs.shape[0] == 1:
            xs, u = self.rollout(x0, u)
        self._plans[row] = (u, xs)
        first: NDArray[np.float64] = u[0]
        return first

    def action(self, tau: NDArray[np.float64], obs: NDArray[np.float32]) -> NDArray[np.float64]:
        """The action that makes the environment apply ``tau``."""
        if self.control == "direct":
            a = tau / self.phi
        else:
            a = (tau - np.asarray(obs[18:20], dtype=np.float64) * self.phi) / self.residual_scale
        return np.clip(a, -1.0, 1.0)

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        batch = np.atleast_2d(obs)
        out = np.empty((len(batch), 2))
        for row, o in enumerate(batch):
            start = time.perf_counter()
            out[row] = self.action(self.plan(row, o), o)
            self.solve_seconds.append(time.perf_counter() - start)
        return out if np.ndim(obs) == 2 else out[0]


class ILQRResidualPolicy(ILQRPolicy):
    """:class:`ILQRPolicy` for the residual control mode."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**{"control": "residual", **kwargs})
