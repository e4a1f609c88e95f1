"""stable-baselines3 vectorised environment over one native batch.

:func:`make_vec_env` builds a :class:`HydroarmVecEnv`: ``n_envs`` environments
stepped together in native code (no ``DummyVecEnv`` of single environments),
with SB3's conventions: same-step autoreset, ``infos[i]["terminal_observation"]``
and ``infos[i]["TimeLimit.truncated"]``, float32 rewards. It is a plain
``VecEnv``, so ``VecMonitor`` (episode returns and lengths, ``"episode"``
infos) and ``VecNormalize`` wrap it as any other.

>>> from stable_baselines3 import PPO
>>> from stable_baselines3.common.vec_env import VecMonitor, VecNormalize
>>> import hydroarm.sb3
>>> venv = VecNormalize(VecMonitor(hydroarm.sb3.make_vec_env(
...     "hydroarm/ResidualTracking-v0", n_envs=4, seed=0, duration=0.5)))
>>> model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, device="cpu", seed=0)
>>> model = model.learn(256)

This module imports stable-baselines3 (``pip install "hydroarm[sb3]"``).
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import EnvSpec
from gymnasium.vector import AutoresetMode
from numpy.typing import NDArray
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvStepReturn,
)

from hydroarm import ConfigError
from hydroarm.envs import (
    DIVERGED,
    REWARD_TERMS,
    TrackingVectorEnv,
    check_actions,
    controller_entries,
    parse_autoreset_mode,
)
from hydroarm.envs.render import HumanViewer, tile

__all__ = ["HydroarmVecEnv", "make_vec_env"]

# What get_attr / env_method answer, per environment.
_ATTRIBUTES = (
    "action_space",
    "config",
    "episode_metrics",
    "episode_steps",
    "metadata",
    "observation_space",
    "plant_params",
    "render_mode",
    "spec",
    "state",
    "task",
)
_METHODS = (
    "episode_metrics",
    "get_wrapper_attr",
    "plant_params",
    "render",
    "reset",
    "state",
)


class HydroarmVecEnv(VecEnv):
    """A stable-baselines3 ``VecEnv`` over one :class:`~hydroarm.TrackingVectorEnv`.

    The batch runs in same-step autoreset: a step that ends an episode returns
    the next episode's first observation, with the last one in
    ``infos[i]["terminal_observation"]``. Every step's ``infos[i]`` holds the
    unweighted reward terms ``"tracking_error"``, ``"torque_penalty"``,
    ``"action_rate_penalty"``, ``"power"``, ``"diverged"`` (``""``, ``"max_error"``,
    ``"non_finite"``) and ``"TimeLimit.truncated"`` (truncated and not
    terminated); at an episode's end also ``"terminal_observation"`` and
    ``"episode_metrics"`` (as :class:`~hydroarm.TrackingEnv`'s). ``"episode"``
    is left to ``VecMonitor``.

    Seeding follows SB3: :meth:`seed` stores ``seed + i`` for environment ``i``
    and the next :meth:`reset` uses them once; afterwards every environment
    continues its own random stream (the first unseeded reset draws its seeds
    from the batch's ``np_random``).

    Attributes and methods of the environments (``get_attr``, ``env_method``)
    are answered per environment from the batch: ``get_attr`` supports
    ``action_space``, ``observation_space`` (the single spaces), ``config``,
    ``episode_metrics`` (last finished episode), ``episode_steps``,
    ``metadata``, ``plant_params`` (the current episode's true plant),
    ``render_mode``, ``spec``, ``state`` (``[θ1, θ2, θ̇1, θ̇2]``) and ``task``;
    ``env_method`` supports ``episode_metrics``, ``plant_params``, ``state``,
    ``get_wrapper_attr(name)`` (as ``get_attr``), ``render`` (one frame each)
    and ``reset(seed=None)`` (resets the selected environments, returns
    ``(obs, {})`` each). Others raise ``AttributeError``. The configuration
    is fixed at construction, so :meth:`set_attr` raises ``AttributeError``
    for every attribute: build a new environment instead.
    :meth:`env_is_wrapped` is ``False`` for every wrapper (no gymnasium wrapper
    sits between the batch and this class).

    Attributes:
        env: the :class:`~hydroarm.TrackingVectorEnv` (same-step autoreset)
            whose native batch this steps.
    """

    def __init__(self, env: TrackingVectorEnv) -> None:
        if env.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ConfigError(
                "invalid config `autoreset_mode`: HydroarmVecEnv needs AutoresetMode.SAME_STEP "
                f"(stable-baselines3's convention), got {env.autoreset_mode}"
            )
        self.env = env
        self._actions: NDArray[Any] | None = None
        self._viewer: HumanViewer | None = None
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        # SB3's default metadata lists "human" for rgb_array (through OpenCV);
        # here "human" goes through matplotlib.
        self.metadata = dict(env.metadata)

    # -- stepping ------------------------------------------------------------

    def reset(self) -> NDArray[np.float32]:
        """Resets every environment with the seeds of :meth:`seed` (once) and
        the options of :meth:`set_options` (once): ``{"controller": {key:
        value}}`` per environment sets its controller parameters, as
        :meth:`TrackingVectorEnv.reset <hydroarm.TrackingVectorEnv.reset>`
        does (a number or a ``(2,)`` array per key). ``reset_infos[i]["controller"]``
        gives each environment's parameters for the episode."""
        entries = []
        for i, options in enumerate(self._options):
            options = dict(options or {})
            controller = options.pop("controller", None)
            if options:
                raise ValueError(
                    f"HydroarmVecEnv supports only the reset option 'controller', got {options}"
                )
            if controller is not None:
                entries += controller_entries(controller, self.num_envs, [i])
        if entries:
            self.env.native.set_controllers(entries)
        obs, info = self.env.reset(seed=list(self._seeds))
        params = info["controller"]
        self.reset_infos = [
            {"controller": {key: v[i].copy() for key, v in params.items()}}
            for i in range(self.num_envs)
        ]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        actions, self._actions = self._actions, None
        # SB3's per-environment infos straight from the batch's arrays
        # (TrackingVectorEnv.native), not through gymnasium's dict-of-arrays infos.
        native, out = self.env.native, self.env.outputs
        native.step(check_actions(actions, (self.num_envs, native.action_dim)))
        if self.render_mode == "human":
            self.env.render()
        obs = out.obs.copy()
        rewards = out.rewards.astype(np.float32)
        terminated = out.terminated
        truncated = out.truncated
        dones = terminated | truncated
        terms = out.reward_terms.tolist()
        diverged = out.diverged.tolist()
        time_limit = (truncated & ~terminated).tolist()
        infos: list[dict[str, Any]] = [
            {
                REWARD_TERMS[0]: t[0],
                REWARD_TERMS[1]: t[1],
                REWARD_TERMS[2]: t[2],
                REWARD_TERMS[3]: t[3],
                "diverged": DIVERGED[d],
                "TimeLimit.truncated": limit,
            }
            for t, d, limit in zip(terms, diverged, time_limit, strict=True)
        ]
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = out.final_obs[i].copy()
            infos[i]["episode_metrics"] = self.env.episode_metrics(int(i))
        return obs, rewards, dones, infos

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Stores ``seed + i`` for environment ``i``, used by the next :meth:`reset`."""
        return super().seed(seed)

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        self.env.close()

    # -- rendering -----------------------------------------------------------

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One frame per environment (``render_mode="rgb_array"``); each frame
        takes a millisecond or two to draw."""
        if self.render_mode != "rgb_array":
            warnings.warn(
                f"The render mode is {self.render_mode}, but get_images() needs 'rgb_array'",
                stacklevel=2,
            )
            return [None for _ in range(self.num_envs)]
        return list(self.env.render_frames())

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """The first ``min(n_envs, 4)`` environments tiled in a grid.

        ``mode`` defaults to the render mode; ``"human"`` shows the grid in a
        matplotlib window (also when the render mode is ``"rgb_array"``).
        """
        mode = mode or self.render_mode
        if self.render_mode is None or mode not in ("human", "rgb_array"):
            warnings.warn(
                f"render(mode={mode!r}) needs render_mode 'rgb_array' or 'human', "
                f"the environment has {self.render_mode!r}",
                stacklevel=2,
            )
            return None
        if mode == "rgb_array" and self.render_mode != "rgb_array":
            warnings.warn("render(mode='rgb_array') needs render_mode='rgb_array'", stacklevel=2)
            return None
        if mode == "human" and self.render_mode == "human":
            self.env.render()
            return None
        grid = tile(self.env.render_frames(range(min(self.num_envs, 4))))
        if mode == "human":
            if self._viewer is None:
                self._viewer = HumanViewer("hydroarm")
            self._viewer.show(grid, self.env.metadata["render_fps"])
            return None
        return grid

    # -- the environments' attributes -----------------------------------------

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        chosen = list(self._get_indices(indices))
        for i in chosen:
            if not 0 <= i < self.num_envs:
                raise IndexError(f"environment index {i} out of range for {self.num_envs}")
        return chosen

    def _attr(self, name: str, i: int) -> Any:
        env = self.env
        if name == "action_space":
            return env.single_action_space
        if name == "observation_space":
            return env.single_observation_space
        if name == "config":
            return env.config
        if name == "episode_metrics":
            return env.episode_metrics(i)
        if name == "episode_steps":
            return env.episode_steps
        if name == "metadata":
            return dict(env.metadata)
        if name == "plant_params":
            return env.plant_params_of(i)
        if name == "render_mode":
            return env.render_mode
        if name == "spec":
            return env.spec
        if name == "state":
            return env.state_of(i)
        if name == "task":
            return env.task
        raise AttributeError(
            f"HydroarmVecEnv environments have no attribute {name!r}; "
            f"supported: {', '.join(_ATTRIBUTES)}"
        )

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """``attr_name`` of each selected environment (see the class docstring)."""
        return [self._attr(attr_name, i) for i in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Always raises ``AttributeError``: the batch's configuration is fixed."""
        raise AttributeError(
            f"cannot set {attr_name!r}: the environments of a HydroarmVecEnv share one native "
            "batch whose configuration is fixed at construction; build a new one with "
            f"hydroarm.sb3.make_vec_env(..., {attr_name}=...) instead"
        )

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Calls ``method_name`` for each selected environment (see the class docstring)."""
        chosen = self._indices(indices)
        if method_name in ("episode_metrics", "plant_params", "state"):
            return [self._attr(method_name, i) for i in chosen]
        if method_name == "get_wrapper_attr":
            return [self._attr(str(method_args[0]), i) for i in chosen]
        if method_name == "render":
            return list(self.env.render_frames(chosen))
        if method_name == "reset":
            return self._reset_some(chosen, *method_args, **method_kwargs)
        raise AttributeError(
            f"HydroarmVecEnv environments have no method {method_name!r}; "
            f"supported: {', '.join(_METHODS)}"
        )

    def _reset_some(
        self, chosen: list[int], seed: int | None = None, options: dict[str, Any] | None = None
    ) -> list[tuple[NDArray[np.float32], dict[str, Any]]]:
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[chosen] = True
        seeds: list[int | None] = [None] * self.num_envs
        if seed is not None:
            for i in chosen:
                seeds[i] = seed
        obs, _ = self.env.reset(seed=seeds, options={**(options or {}), "reset_mask": mask})
        return [(obs[i].copy(), {}) for i in chosen]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper[Any, Any, Any, Any]], indices: VecEnvIndices = None
    ) -> list[bool]:
        """``False`` for each environment: no gymnasium wrapper is applied."""
        return [False for _ in self._indices(indices)]


def make_vec_env(
    env_id: str | EnvSpec,
    n_envs: int = 1,
    seed: int | None = None,
    **kwargs: Any,
) -> HydroarmVecEnv:
    """``n_envs`` environments of a registered hydroarm id as one SB3 ``VecEnv``.

    Args:
        env_id: a registered id (``"hydroarm/Tracking-v0"``, …) or its spec.
        n_envs: the batch size.
        seed: if given, environment ``i`` is seeded with ``seed + i`` at the
            first reset (SB3's ``VecEnv.seed``).
        **kwargs: ``render_mode``, ``render_size`` and the configuration
            fields of :class:`~hydroarm.TrackingEnv`. The autoreset mode is
            always same-step; asking for another raises ``ConfigError``.

    Raises:
        ConfigError: an unknown or invalid keyword argument (named).
        ValueError: ``env_id`` is not a hydroarm environment.
    """
    spec = env_id if isinstance(env_id, EnvSpec) else gym.spec(env_id)
    if spec.vector_entry_point != "hydroarm.envs.vector:TrackingVectorEnv":
        raise ValueError(f"{spec.id} is not a hydroarm environment")
    mode, native_mode = kwargs.pop("autoreset_mode", None), kwargs.pop("autoreset", None)
    if mode is not None or native_mode is not None:
        requested = parse_autoreset_mode(mode, native_mode)
        if requested != AutoresetMode.SAME_STEP:
            raise ConfigError(
                f"invalid config `autoreset_mode` = {requested}: stable-baselines3 needs "
                "same-step autoreset, which make_vec_env always uses"
            )
    options = {**spec.kwargs, **kwargs}
    env = TrackingVectorEnv(num_envs=n_envs, autoreset_mode=AutoresetMode.SAME_STEP, **options)
    env.spec = copy.deepcopy(spec)
    env.spec.kwargs = {**options, "num_envs": n_envs}
    venv = HydroarmVecEnv(env)
    if seed is not None:
        venv.seed(seed)
    return venv
