"""Keyword arguments → the native configuration.

Every field of the native ``EnvConfig`` (``crates/hydroarm-env/src/config.rs``)
is a keyword argument of the environments. This module checks the keyword
arguments (:func:`config_patch`), writes them as the JSON text the native layer
reads (:func:`to_native_json`, the one place a configuration becomes JSON) and
builds native batches from them (:func:`native_batch`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from enum import Enum
from typing import Any, Literal, TypedDict

import numpy as np
from typing_extensions import Unpack

from hydroarm import _native
from hydroarm._native import ConfigError, PlantParams
from hydroarm._native import VecEnv as NativeVecEnv

__all__ = [
    "CONFIG_FIELDS",
    "TASKS",
    "EnvConfigKwargs",
    "VectorEnvConfigKwargs",
    "config_patch",
    "default_config",
    "default_episode_steps",
    "native_batch",
    "to_native_json",
]

TASKS: tuple[str, ...] = ("tracking", "paper")
"""The native tasks: random smooth references and disturbances, or the paper's scenario."""


class EnvConfigKwargs(TypedDict, total=False):
    """The native configuration fields, as keyword arguments (``EnvConfig`` in
    ``crates/hydroarm-env/src/config.rs``). Omitted fields keep the task's
    default; nested fields are merged into the default (a tagged object with a
    different ``"kind"`` replaces it)."""

    dt_ctrl: float
    frame_skip: int
    n_sub: int
    duration: float
    control: Literal["direct", "residual", "gains", "gains+residual"]
    baseline: str
    residual_scale: float
    schedule: Mapping[str, Any]
    observer_params: Mapping[str, Any]
    law_params: Mapping[str, Any]
    classical_params: Mapping[str, Any]
    limiter: Mapping[str, Any]
    velocity: Literal["xhat1_dot", "xhat2"]
    reference: Mapping[str, Any]
    disturbance: Mapping[str, Any]
    current: Mapping[str, Any]
    ou_generator: Literal["chacha8", "splitmix"] | None
    sensor_noise: float
    sensor_noise_generator: Literal["chacha8", "splitmix"]
    continuous_disturbance: bool
    plant: PlantParams | Mapping[str, Any]
    nominal: PlantParams | Mapping[str, Any]
    randomize: Mapping[str, Any]
    initial_state: Mapping[str, Any]
    observation: Mapping[str, Any]
    reward: Mapping[str, Any]
    max_error: float
    recovery: Mapping[str, Any]
    num_threads: int
    instruction_set: Literal["auto", "baseline", "avx2", "avx512"]


class VectorEnvConfigKwargs(EnvConfigKwargs, total=False):
    """:class:`EnvConfigKwargs` plus the vector environment's autoreset mode."""

    autoreset: Literal["next_step", "same_step", "disabled"]


def _check_task(task: str) -> None:
    if task not in TASKS:
        raise ConfigError(f"invalid config `task` = {task!r}: must be one of {', '.join(TASKS)}")


def _check_num_envs(num_envs: Any) -> None:
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
        raise ConfigError(f"invalid config `num_envs` = {num_envs!r}: must be an int")
    if num_envs < 1:
        raise ConfigError(f"invalid config `num_envs` = {num_envs}: must be at least 1")


def default_config(task: str = "tracking", control: str = "direct") -> dict[str, Any]:
    """Every native configuration field of ``task`` at its default, with ``control``
    (``"direct"`` or ``"residual"``): a fresh dict on every call.

    Raises:
        ConfigError: an unknown task or control mode.
    """
    _check_task(task)
    config: dict[str, Any] = json.loads(_native.default_env_config(task, control))
    return config


CONFIG_FIELDS: tuple[str, ...] = tuple(default_config("tracking"))
"""Every native configuration field (each a keyword argument)."""


def default_episode_steps(task: str) -> int:
    """Agent steps per episode of ``task`` at its defaults (``max_episode_steps``)."""
    c = default_config(task)
    return max(int(round(c["duration"] / (c["dt_ctrl"] * c["frame_skip"]))), 1)


def _jsonable(value: Any, path: str) -> Any:
    """``value`` as plain JSON data; anything else is a ConfigError naming ``path``."""
    if isinstance(value, PlantParams):
        return value.to_dict()
    if isinstance(value, Enum):
        return _jsonable(value.value, path)
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.generic):
        return _jsonable(value.item(), path)
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ConfigError(f"invalid config `{path}` = {value}: must be finite")
        return value
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist(), path)
    if isinstance(value, Mapping):
        out: dict[str, Any] = {}
        for key, item in value.items():
            if not isinstance(key, str):
                raise ConfigError(f"invalid config `{path}`: keys must be strings, got {key!r}")
            out[key] = _jsonable(item, f"{path}.{key}")
        return out
    if isinstance(value, (list, tuple)):
        return [_jsonable(item, f"{path}[{i}]") for i, item in enumerate(value)]
    raise ConfigError(
        f"invalid config `{path}`: a {type(value).__name__} is not a configuration value "
        "(use numbers, strings, booleans, None, lists and dicts, or hydroarm.PlantParams)"
    )


def _jsonable_fields(config: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in config.items():
        if not isinstance(key, str):
            raise ConfigError(f"invalid config: keys must be strings, got {key!r}")
        out[key] = _jsonable(value, key)
    return out


def to_native_json(config: Mapping[str, Any]) -> str:
    """``config`` as the JSON text the native layer reads.

    The one conversion of a configuration mapping to native JSON: of an
    environment's fields (:func:`config_patch`, :func:`native_batch`) and of
    :func:`hydroarm.evaluate`'s run. Field names are not checked here (they
    differ between the two); the native layer rejects unknown ones.
    ``PlantParams``, enums, numpy scalars and arrays become plain JSON data.

    >>> to_native_json({"reward": {"w_u": 0.1}, "randomize": {"cd": (0.8, 1.6)}})
    '{"reward": {"w_u": 0.1}, "randomize": {"cd": [0.8, 1.6]}}'

    Raises:
        ConfigError: a non-finite number, a key that is not a string or a value
            that is not JSON data (numbers, strings, booleans, None, lists,
            dicts, ``PlantParams``, numpy scalars and arrays); the message names
            its path, e.g. ``reward.w_u`` or ``randomize.cd[0]``.
    """
    return json.dumps(_jsonable_fields(config), allow_nan=False)


def config_patch(config: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments as a JSON-ready patch of the native configuration.

    Raises:
        ConfigError: an unknown field, or a value that is not JSON data
            (numbers, strings, booleans, None, lists, dicts, ``PlantParams``,
            numpy scalars and arrays), or a non-finite number; the message
            names the field. Values themselves are checked by the native layer.
    """
    unknown = [k for k in config if k not in CONFIG_FIELDS]
    if unknown:
        raise ConfigError(
            f"unknown config field `{unknown[0]}`; expected one of {', '.join(CONFIG_FIELDS)}"
        )
    return _jsonable_fields(config)


def _build_native(num_envs: int, task: str, patch: Mapping[str, Any]) -> NativeVecEnv:
    """The native batch; its ``ConfigError`` names the failing field's dotted path."""
    return _native.VecEnv(num_envs, to_native_json(patch), task)


def native_batch(
    num_envs: int = 1, task: str = "tracking", **config: Unpack[VectorEnvConfigKwargs]
) -> NativeVecEnv:
    """A bare native batch of ``num_envs`` environments of ``task`` configured by
    keyword arguments, checked as :class:`~hydroarm.envs.TrackingVectorEnv` checks them.

    The batch (``hydroarm._native.VecEnv``) has no Gymnasium layer: ``reset``
    and ``step`` write its arrays (``buffers()``, by name in
    :class:`~hydroarm.envs.NativeOutputs`: ``obs``, ``rewards``, ``terminated``,
    ``truncated``, ``render_state``, …) in place, and ``episode_metrics(i)``
    includes the native ``samples``. Its autoreset is the ``autoreset`` field
    (``"next_step"`` unless given). Environment ``i`` reset with seed ``s``
    steps exactly as a :class:`~hydroarm.envs.TrackingEnv` of the same keyword
    arguments reset with ``s``. :class:`~hydroarm.envs.RenderState` reads its
    render state by name.

    >>> batch = native_batch(2, "tracking", duration=0.5, control="residual")
    >>> batch.reset(seeds=[0, 1])
    >>> batch.buffers()["obs"].shape, batch.episode_steps
    ((2, 22), 50)

    Raises:
        ConfigError: an invalid ``num_envs`` or ``task``, an unknown field or
            an invalid value (named).
    """
    _check_num_envs(num_envs)
    _check_task(task)
    return _build_native(int(num_envs), task, config_patch(config))
