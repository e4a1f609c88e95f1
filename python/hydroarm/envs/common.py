"""What :class:`TrackingEnv` and :class:`TrackingVectorEnv` share.

The names of the native outputs (reward terms, divergence codes, episode
metrics, the render state), the checks of actions, seeds and render options,
and the base class that reads the configuration off a native batch.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hydroarm import _native
from hydroarm._native import ActionError, ConfigError
from hydroarm._native import VecEnv as NativeVecEnv

__all__ = [
    "DIVERGED",
    "METRIC_NAMES",
    "REWARD_TERMS",
    "EnvState",
    "NativeOutputs",
    "RenderState",
    "check_actions",
    "controller_entries",
]

REWARD_TERMS: tuple[str, ...] = tuple(_native.REWARD_TERM_NAMES)
"""The info keys of the unweighted reward terms, in the native ``reward_terms`` order."""

DIVERGED: tuple[str, ...] = tuple(_native.DIVERGENCE_NAMES)
"""``info["diverged"]`` by native code: none, ``|θd − θ| > max_error``, non-finite state."""

METRIC_NAMES: tuple[str, ...] = (
    "tracking_mean_abs",
    "tracking_rms",
    "tracking_max",
    "observer_angle_mean_abs",
    "observer_angle_rms",
    "observer_angle_max",
    "observer_velocity_mean_abs",
    "observer_velocity_rms",
    "observer_velocity_max",
    "observer_disturbance_mean_abs",
    "observer_disturbance_rms",
    "observer_disturbance_max",
    "peak_torque",
    "rms_torque",
    "energy",
    "chattering",
    "recovery_mean",
    "recovery_max",
    "recovery_unrecovered",
    "recovery_impulses",
    "recovery_overflow",
)
"""Every per-joint metric of :meth:`hydroarm.EvaluationResult.metrics`, which are
also the keys of an episode's ``info["episode_metrics"]`` (docs/model.md §13).
The ``recovery_*`` keys are the disturbance recovery time: mean and max over the
impulses (s, NaN in an episode without one), the impulses not recovered from,
the impulses seen and those not measured (a full ring)."""

_DIVERGED_ARRAY = np.array(DIVERGED)
_RENDER_MODES = ["human", "rgb_array"]


def _check_render(render_mode: str | None, render_size: int) -> None:
    if render_mode is not None and render_mode not in _RENDER_MODES:
        raise ConfigError(
            f"invalid config `render_mode` = {render_mode!r}: must be None, 'human' or 'rgb_array'"
        )
    if isinstance(render_size, bool) or not isinstance(render_size, (int, np.integer)):
        raise ConfigError(f"invalid config `render_size` = {render_size!r}: must be an int")
    if render_size < 32:
        raise ConfigError(f"invalid config `render_size` = {render_size}: must be at least 32")


def check_actions(actions: Any, shape: tuple[int, ...]) -> NDArray[Any]:
    """``actions`` as a numeric array of ``shape``, as the environments' ``step``
    checks them before stepping (values, NaN included, are checked natively).

    Any real numeric dtype, a list or an object array of numbers is accepted
    and not copied when it already is a numeric array.

    Raises:
        TypeError: ``actions`` are not real numbers (strings, complex, objects).
        ActionError: their shape is not ``shape`` (a ``ValueError``).
    """
    array = np.asarray(actions)
    if array.dtype.kind not in "biuf":
        if array.dtype.kind == "O":
            try:
                array = array.astype(np.float64)
            except (TypeError, ValueError) as exc:
                raise TypeError(f"actions must be numbers, got {actions!r}") from exc
        else:
            raise TypeError(f"actions must be real numbers, got an array of dtype {array.dtype}")
    if array.shape != shape:
        raise ActionError(f"actions must have shape {shape}, got shape {array.shape}")
    return array


@dataclass(frozen=True)
class NativeOutputs:
    """The output arrays of a native batch, by name (``VecEnv.buffers()``),
    each with one entry or row per environment and rewritten in place by every
    ``reset``, ``step`` and ``set_state``. Copy what you keep."""

    obs: NDArray[np.float32]
    """Observations, ``(num_envs, obs_dim)``."""
    rewards: NDArray[np.float64]
    """Rewards of the last step."""
    terminated: NDArray[np.bool_]
    """Episodes that ended by failure in the last step."""
    truncated: NDArray[np.bool_]
    """Episodes that ended by the time limit in the last step."""
    final_obs: NDArray[np.float32]
    """Final observations of episodes reset in the same step (same-step autoreset)."""
    has_final: NDArray[np.bool_]
    """Whether ``final_obs`` holds one."""
    reward_terms: NDArray[np.float64]
    """Unweighted reward terms ``(num_envs, 4)`` in :data:`REWARD_TERMS` order."""
    diverged: NDArray[np.uint8]
    """Divergence codes, indices of :data:`DIVERGED`."""
    render_state: NDArray[np.float64]
    """Render state rows ``(num_envs, 9)``; see :class:`RenderState`."""

    @classmethod
    def of(cls, batch: NativeVecEnv) -> NativeOutputs:
        """The arrays of ``batch`` (a missing or unknown name is a ``TypeError``)."""
        return cls(**batch.buffers())


@dataclass(frozen=True)
class EnvState:
    """A snapshot of one environment, from ``get_state``: everything its future
    depends on (plant, observer, pending measurement, scenario cursors and
    random streams, counters, metric sums), so that ``set_state`` continues
    bit for bit. Picklable; restore it into an environment of the same
    configuration (the thread count and autoreset mode may differ)."""

    native: bytes
    """The native snapshot."""
    reset_pending: bool = False
    """The episode had ended and the next step resets it (next-step autoreset)."""


@dataclass(frozen=True)
class RenderState:
    """One environment's render state by name: the row of the native
    ``render_state`` (``θ1, θ2, θ̇1, θ̇2, θd1, θd2, τ1, τ2, t``) that
    :func:`hydroarm.envs.render.render_frame` draws, written at every reset and
    step. Each pair is ``(joint 1, joint 2)``, float64 as the native values.

    >>> import hydroarm
    >>> env = hydroarm.TrackingEnv(duration=0.5)
    >>> _ = env.reset(seed=0)
    >>> state = env.render_state
    >>> state.theta == tuple(env.state[:2]), state.t
    (True, 0.0)
    """

    theta: tuple[float, float]
    """The true joint angles ``θ`` (rad)."""
    theta_dot: tuple[float, float]
    """The true joint velocities ``θ̇`` (rad/s)."""
    theta_d: tuple[float, float]
    """The reference ``θd`` at time ``t`` (rad)."""
    tau: tuple[float, float]
    """The torque applied over the last control tick (N·m; zero after a reset)."""
    t: float
    """The simulated time of the episode (s)."""

    @classmethod
    def from_row(cls, row: ArrayLike) -> RenderState:
        """The named fields of a 9-entry render state row."""
        r = np.asarray(row, dtype=np.float64).reshape(-1)
        if r.shape != (9,):
            raise ValueError(f"a render state has 9 entries, got {r.shape[0]}")
        v = r.tolist()
        return cls((v[0], v[1]), (v[2], v[3]), (v[4], v[5]), (v[6], v[7]), v[8])

    @classmethod
    def of(cls, batch: NativeVecEnv, index: int) -> RenderState:
        """Environment ``index``'s render state in a native batch (:func:`native_batch`)."""
        n = batch.num_envs
        if not 0 <= index < n:
            raise IndexError(f"environment index {index} out of range for {n} environments")
        return cls.from_row(batch.buffers()["render_state"][index])


def controller_entries(
    values: Any, num_envs: int, indices: Any
) -> list[tuple[int, list[tuple[str, tuple[float, float]]]]]:
    """The native ``set_controllers`` entries of ``options["controller"]`` for
    the environments ``indices``: a mapping of parameter keys (``"law.k1"``,
    ``"observer.k3"``, ``"limiter.mu"``, ...) to a number (both joints of
    every environment), a ``(2,)`` array (joint 1, joint 2 of every
    environment) or a ``(num_envs, 2)`` array (per environment and joint).

    Raises:
        ConfigError: not a mapping, or a value of another shape (naming
            ``controller.<key>`` and the shape).
    """
    if not isinstance(values, Mapping):
        raise ConfigError(
            f"invalid config `controller` = {values!r}: must be a dict of parameter keys "
            "(e.g. 'law.k1') to values"
        )
    per_env: dict[str, NDArray[np.float64]] = {}
    for key, value in values.items():
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ConfigError(
                f"invalid config `controller.{key}` = {value!r}: not numbers"
            ) from exc
        if array.shape == ():
            array = np.full((num_envs, 2), float(array))
        elif array.shape == (2,):
            array = np.broadcast_to(array, (num_envs, 2))
        elif array.shape != (num_envs, 2):
            raise ConfigError(
                f"invalid config `controller.{key}` has shape {array.shape}: must be a number, "
                f"(2,) (per joint) or ({num_envs}, 2) (per environment and joint)"
            )
        per_env[str(key)] = array
    return [
        (int(i), [(key, (float(a[i, 0]), float(a[i, 1]))) for key, a in per_env.items()])
        for i in indices
    ]


def _seed_value(seed: Any, what: str) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"{what} must be an int or None, got {seed!r}")
    if not 0 <= int(seed) < 2**64:
        raise ValueError(f"{what} must be in [0, 2**64), got {seed}")
    return int(seed)


def _metrics(native: Mapping[str, Any]) -> dict[str, list[float]]:
    return {name: list(native[name]) for name in METRIC_NAMES}


class _NativeBatch:
    """What both environment classes read off their native batch."""

    _native: NativeVecEnv
    _task: str

    _outputs: NativeOutputs

    def _attach(self, native: NativeVecEnv) -> None:
        self._native = native
        self._outputs = NativeOutputs.of(native)

    @property
    def outputs(self) -> NativeOutputs:
        """The native batch's output arrays, by name (rewritten in place by every call)."""
        return self._outputs

    @property
    def native(self) -> NativeVecEnv:
        """The native batch (its arrays are rewritten in place by every call)."""
        return self._native

    @property
    def task(self) -> str:
        """``"tracking"`` or ``"paper"``."""
        return self._task

    @property
    def config(self) -> dict[str, Any]:
        """The resolved configuration (a fresh dict on every access)."""
        config: dict[str, Any] = json.loads(self._native.config)
        return config

    @property
    def episode_steps(self) -> int:
        """Agent steps per episode (the native truncation)."""
        return self._native.episode_steps

    @property
    def schedule(self) -> tuple[str, ...]:
        """The parameters the action schedules, in action order (after the
        residual's two components in ``"gains+residual"``); empty unless
        ``control`` is ``"gains"`` or ``"gains+residual"``."""
        return tuple(self._native.schedule)

    def _controller(self, index: int, episode: bool = False) -> dict[str, NDArray[np.float64]]:
        get = self._native.episode_controller if episode else self._native.controller
        return {key: np.array(v, dtype=np.float64) for key, v in get(index)}
