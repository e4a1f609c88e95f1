"""Keyword arguments → the native configuration.

Every field of the native ``EnvConfig`` (``crates/hydroarm-env/src/config.rs``)
is a keyword argument of the environments. This module checks the keyword
arguments (:func:`config_patch`), writes them as the JSON text the native layer
reads (:func:`to_native_json`, the one place a configuration becomes JSON) and
builds the native batch from them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from enum import Enum
from typing import Any, Literal, TypedDict

import numpy as np

from hydroarm import _native
from hydroarm._native import ConfigError, PlantParams

__all__ = [
    "CONFIG_FIELDS",
    "TASKS",
    "EnvConfigKwargs",
    "VectorEnvConfigKwargs",
    "config_patch",
    "default_episode_steps",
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
    control: Literal["direct", "residual"]
    baseline: str
    residual_scale: float
    observer_params: Mapping[str, Any]
    law_params: Mapping[str, Any]
    limiter: Mapping[str, Any]
    velocity: Literal["xhat1_dot", "xhat2"]
    reference: Mapping[str, Any]
    disturbance: Mapping[str, Any]
    sensor_noise: float
    continuous_disturbance: bool
    plant: PlantParams | Mapping[str, Any]
    nominal: PlantParams | Mapping[str, Any]
    randomize: Mapping[str, Any]
    initial_state: Mapping[str, Any]
    observation: Mapping[str, Any]
    reward: Mapping[str, Any]
    max_error: float
    num_threads: int
    instruction_set: Literal["auto", "baseline", "avx2", "avx512"]


class VectorEnvConfigKwargs(EnvConfigKwargs, total=False):
    """:class:`EnvConfigKwargs` plus the vector environment's autoreset mode."""

    autoreset: Literal["next_step", "same_step", "disabled"]


def _default_config(task: str) -> dict[str, Any]:
    if task not in TASKS:
        raise ConfigError(f"invalid config `task` = {task!r}: must be one of {', '.join(TASKS)}")
    config: dict[str, Any] = json.loads(_native.default_env_config(task, "direct"))
    return config


CONFIG_FIELDS: tuple[str, ...] = tuple(_default_config("tracking"))
"""Every native configuration field (each a keyword argument)."""


def default_episode_steps(task: str) -> int:
    """Agent steps per episode of ``task`` at its defaults (``max_episode_steps``)."""
    c = _default_config(task)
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
    environment's fields (after :func:`config_patch`) and of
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


def _build_native(num_envs: int, task: str, patch: Mapping[str, Any]) -> _native.VecEnv:
    """The native batch; a native error that does not name its field is retried
    field by field to name it."""
    try:
        return _native.VecEnv(num_envs, to_native_json(patch), task)
    except ConfigError as exc:
        message = str(exc)
        if message.startswith("invalid config `") or len(patch) == 0:
            raise
        for key, value in patch.items():
            try:
                _native.VecEnv(1, to_native_json({key: value}), task)
            except ConfigError as single:
                detail = str(single).removeprefix("invalid config: ")
                if str(single).startswith("invalid config `"):
                    raise single from exc
                raise ConfigError(f"invalid config `{key}`: {detail}") from exc
        raise
