"""Gymnasium environments of the underwater arm, registered on ``import hydroarm``.

======================================  ========  ==============  =====  =======
id                                      task      control         steps  episode
======================================  ========  ==============  =====  =======
``hydroarm/Tracking-v0``                tracking  direct          1000   10 s
``hydroarm/ResidualTracking-v0``        tracking  residual        1000   10 s
``hydroarm/PaperTracking-v0``           paper     residual        2000   20 s
``hydroarm/GainScheduling-v0``          tracking  gains           1000   10 s
``hydroarm/ResidualGainScheduling-v0``  tracking  gains+residual  1000   10 s
======================================  ========  ==============  =====  =======

``steps`` is ``max_episode_steps``.

``tracking``: random smooth references (quintic splines through random
way-points) and random disturbances (sines + Ornstein–Uhlenbeck noise +
impulses), new every episode. ``paper``: ``θd = sin t``, the paper's
disturbance, the arm at rest at zero. ``residual`` adds the agent's torque to
the paper's FTESO-GFTSMC controller (``baseline``), so a zero action is that
controller; ``PaperTracking-v0`` takes ``control="direct"`` too. ``gains``
schedules the baseline's own parameters instead (``schedule``: which ones, by
how much), ``gains+residual`` does both; a zero action is again the baseline.

``gymnasium.make(id, **kwargs)`` gives a :class:`TrackingEnv`,
``gymnasium.make_vec(id, num_envs=N, **kwargs)`` one native
:class:`TrackingVectorEnv` of ``N`` environments; every configuration field is
a keyword argument (see :class:`TrackingEnv`).

The modules: :mod:`~hydroarm.envs.config` (keyword arguments → the native
configuration: :func:`config_patch`, :func:`to_native_json`,
:func:`native_batch`, :func:`default_config`), :mod:`~hydroarm.envs.single`
(:class:`TrackingEnv`), :mod:`~hydroarm.envs.vector`
(:class:`TrackingVectorEnv`, :func:`parse_autoreset_mode`),
:mod:`~hydroarm.envs.common` (what both share: :class:`RenderState`,
:func:`check_actions`, the names of the native outputs) and
:mod:`~hydroarm.envs.render` (the frames). Every public name is here too.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from hydroarm.envs.common import (
    DIVERGED,
    METRIC_NAMES,
    REWARD_TERMS,
    EnvState,
    NativeOutputs,
    RenderState,
    check_actions,
    controller_entries,
)
from hydroarm.envs.config import (
    CONFIG_FIELDS,
    TASKS,
    EnvConfigKwargs,
    VectorEnvConfigKwargs,
    config_patch,
    default_config,
    default_episode_steps,
    native_batch,
    to_native_json,
)
from hydroarm.envs.single import TrackingEnv
from hydroarm.envs.vector import TrackingVectorEnv, parse_autoreset_mode

__all__ = [
    "CONFIG_FIELDS",
    "DIVERGED",
    "EnvState",
    "NativeOutputs",
    "ENV_IDS",
    "METRIC_NAMES",
    "REWARD_TERMS",
    "TASKS",
    "EnvConfigKwargs",
    "RenderState",
    "TrackingEnv",
    "TrackingVectorEnv",
    "VectorEnvConfigKwargs",
    "check_actions",
    "controller_entries",
    "config_patch",
    "default_config",
    "default_episode_steps",
    "native_batch",
    "parse_autoreset_mode",
    "register_envs",
    "to_native_json",
]

_ENVS: dict[str, dict[str, str]] = {
    "hydroarm/Tracking-v0": {"task": "tracking", "control": "direct"},
    "hydroarm/ResidualTracking-v0": {"task": "tracking", "control": "residual"},
    "hydroarm/PaperTracking-v0": {"task": "paper", "control": "residual"},
    "hydroarm/GainScheduling-v0": {"task": "tracking", "control": "gains"},
    "hydroarm/ResidualGainScheduling-v0": {"task": "tracking", "control": "gains+residual"},
}

ENV_IDS: tuple[str, ...] = tuple(_ENVS)
"""Every registered id."""


def register_envs() -> None:
    """Registers the ids with Gymnasium; a no-op for ids already there.

    ``import hydroarm`` calls it. A process that creates environments by id
    without importing hydroarm (a Ray worker) calls it first, e.g. as Ray's
    ``runtime_env={"worker_process_setup_hook": "hydroarm.envs.register_envs"}``.
    """
    for env_id, kwargs in _ENVS.items():
        if env_id in registry:  # a reload must not warn about overriding
            continue
        register(
            id=env_id,
            entry_point="hydroarm.envs.single:TrackingEnv",
            vector_entry_point="hydroarm.envs.vector:TrackingVectorEnv",
            max_episode_steps=default_episode_steps(kwargs["task"]),
            kwargs=dict(kwargs),
        )


register_envs()
