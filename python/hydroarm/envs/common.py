"""What :class:`TrackingEnv` and :class:`TrackingVectorEnv` share.

The names of the native outputs (reward terms, divergence codes, episode
metrics), the checks of actions, seeds and render options, and the base class
that reads the configuration off a native batch.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hydroarm._native import ConfigError
from hydroarm._native import VecEnv as NativeVecEnv

__all__ = ["DIVERGED", "METRIC_NAMES", "REWARD_TERMS"]

REWARD_TERMS: tuple[str, ...] = ("tracking_error", "torque_penalty", "action_rate_penalty")
"""The info keys of the unweighted reward terms, in the native ``reward_terms`` order."""

DIVERGED: tuple[str, ...] = ("", "max_error", "non_finite")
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
)
"""Every per-joint metric of :meth:`hydroarm.EvaluationResult.metrics`, which are
also the keys of an episode's ``info["episode_metrics"]``."""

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


def _as_actions(actions: Any, shape: tuple[int, ...]) -> NDArray[Any]:
    """``actions`` as a numeric array of ``shape`` (values are checked natively)."""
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
        raise ValueError(f"actions must have shape {shape}, got shape {array.shape}")
    return array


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
