"""Gymnasium environments of the underwater arm, registered on ``import hydroarm``.

================================  ========  ========  =================  ===================
id                                task      control   max_episode_steps  episode
================================  ========  ========  =================  ===================
``hydroarm/Tracking-v0``          tracking  direct    1000               10 s, random
``hydroarm/ResidualTracking-v0``  tracking  residual  1000               10 s, random
``hydroarm/PaperTracking-v0``     paper     residual  2000               20 s, the paper's
================================  ========  ========  =================  ===================

``tracking``: random smooth references (quintic splines through random
way-points) and random disturbances (sines + Ornstein–Uhlenbeck noise +
impulses), new every episode. ``paper``: ``θd = sin t``, the paper's
disturbance, the arm at rest at zero. ``residual`` adds the agent's torque to
the paper's FTESO-GFTSMC controller (``baseline``), so a zero action is that
controller; ``PaperTracking-v0`` takes ``control="direct"`` too.

``gymnasium.make(id, **kwargs)`` gives a :class:`TrackingEnv`,
``gymnasium.make_vec(id, num_envs=N, **kwargs)`` one native
:class:`TrackingVectorEnv` of ``N`` environments; every configuration field is
a keyword argument (see :class:`TrackingEnv`).
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from hydroarm.envs.config import default_episode_steps, to_native_json
from hydroarm.envs.single import TrackingEnv
from hydroarm.envs.vector import TrackingVectorEnv

__all__ = [
    "ENV_IDS",
    "TrackingEnv",
    "TrackingVectorEnv",
    "register_envs",
    "to_native_json",
]

_ENVS: dict[str, dict[str, str]] = {
    "hydroarm/Tracking-v0": {"task": "tracking", "control": "direct"},
    "hydroarm/ResidualTracking-v0": {"task": "tracking", "control": "residual"},
    "hydroarm/PaperTracking-v0": {"task": "paper", "control": "residual"},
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
