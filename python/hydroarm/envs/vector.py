"""The vector tracking environment, :class:`TrackingVectorEnv`: one native batch
(``hydroarm._native.VecEnv``) of ``num_envs`` environments."""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray
from typing_extensions import Unpack

from hydroarm._native import ConfigError, PlantParams
from hydroarm.envs.common import (
    _DIVERGED_ARRAY,
    _RENDER_MODES,
    REWARD_TERMS,
    EnvState,
    RenderState,
    _check_render,
    _metrics,
    _NativeBatch,
    _seed_value,
    check_actions,
    controller_entries,
)
from hydroarm.envs.config import (
    VectorEnvConfigKwargs,
    _build_native,
    _check_num_envs,
    _check_task,
    config_patch,
    default_episode_steps,
)
from hydroarm.envs.render import Geometry, HumanViewer, render_frame, tile

__all__ = ["TrackingVectorEnv", "parse_autoreset_mode"]

# The modes as module constants: looking a member up on the enum class costs
# about as much as the rest of a step's Python code.
_SAME_STEP = AutoresetMode.SAME_STEP
_NEXT_STEP = AutoresetMode.NEXT_STEP

_AUTORESET_NATIVE = {
    AutoresetMode.NEXT_STEP: "next_step",
    AutoresetMode.SAME_STEP: "same_step",
    AutoresetMode.DISABLED: "disabled",
}


class TrackingVectorEnv(_NativeBatch, VectorEnv[NDArray[np.float32], NDArray[Any], NDArray[Any]]):
    r"""``num_envs`` tracking environments stepped together in native code.

    One native batch (``hydroarm._native.VecEnv``): environment ``i`` behaves
    exactly as a :class:`TrackingEnv` of the same configuration reset with
    ``seed + i`` (see that class for the task, spaces, reward and episode end),
    whatever ``num_envs`` and ``num_threads`` are. ``gymnasium.make_vec(id,
    num_envs=N)`` returns this class.

    ## Arguments

    * ``num_envs``: the batch size.
    * ``autoreset_mode``: a ``gymnasium.vector.AutoresetMode`` or its value or
      name (``"NextStep"``, ``"SAME_STEP"``, …); the native field ``autoreset``
      (``"next_step"``, ``"same_step"``, ``"disabled"``) is accepted too.
      Default ``NEXT_STEP``; ``metadata["autoreset_mode"]`` says which.
    * ``max_episode_steps``: accepted because ``gymnasium.make_vec`` passes the
      registered value; the native ``duration`` sets the episode length. A
      value other than the registered one (the task's default length) must
      equal the native length, otherwise ``ConfigError``: set ``duration``.
    * ``task``, ``render_mode``, ``render_size`` and every configuration field,
      as for :class:`TrackingEnv`.

    ## Autoreset

    * ``NEXT_STEP``: the step after an episode's end resets that environment,
      ignores its action and returns its first observation with reward 0 and
      both flags false.
    * ``SAME_STEP``: the ending step resets it at once: the returned
      observation is the new episode's first, and ``info["final_obs"]`` (an
      object array, ``None`` where no episode ended) and ``info["final_info"]``
      hold the ended episode's last observation and info.
    * ``DISABLED``: ended environments stay ended; stepping one raises
      ``hydroarm.HydroarmError`` until ``reset(options={"reset_mask": mask})``.

    ## Info

    A dict of arrays (gymnasium's vector convention: key ``k`` has the mask
    ``_k`` of the environments it is valid for): ``"tracking_error"``,
    ``"torque_penalty"``, ``"action_rate_penalty"``, ``"power"`` (float64) and
    ``"diverged"`` (strings ``""``, ``"max_error"``, ``"non_finite"``) for the
    environments that stepped (not those reset by ``NEXT_STEP``, nor in
    ``SAME_STEP`` those whose episode ended: theirs is in ``final_info``), and
    ``"episode_metrics"`` (a dict of ``(num_envs, 2)`` float64 arrays, one per
    metric of :class:`TrackingEnv`, with their own masks) when an episode ended.
    The masks of the reward terms and of ``"diverged"`` are one read-only array
    (shared from step to step while every environment steps, as is
    ``"diverged"`` while none diverges): copy one before changing it.

    ## Seeding

    ``reset(seed=s)`` gives environment ``i`` the seed ``s + i`` and seeds
    ``np_random`` with ``s``; ``seed`` may be a list with one int or ``None`` per
    environment. Without a seed each environment continues its own stream; an
    environment's first reset without a seed draws its seed from ``np_random``.

    ## Rendering

    ``render_mode="rgb_array"``: :meth:`render` returns one image with the first
    ``min(num_envs, 4)`` environments tiled in a grid; :meth:`render_frames`
    gives per-environment frames. ``"human"`` shows the grid in a matplotlib
    window at every reset and step. :meth:`render_state_of` gives what an
    environment's frame draws by name (:class:`~hydroarm.envs.RenderState`).

    ## Examples

    >>> import gymnasium as gym
    >>> import numpy as np
    >>> import hydroarm
    >>> envs = gym.make_vec("hydroarm/Tracking-v0", num_envs=8, duration=0.5)
    >>> obs, infos = envs.reset(seed=0)
    >>> obs.shape
    (8, 22)
    >>> obs, rewards, terminated, truncated, infos = envs.step(np.zeros((8, 2), np.float32))
    >>> infos["tracking_error"].shape
    (8,)
    >>> envs.close()
    """

    metadata: dict[str, Any] = {
        "render_modes": _RENDER_MODES,
        "render_fps": 100,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    # A class default: gymnasium's VectorEnv.__del__ closes an environment
    # whose __init__ raised before setting it.
    _viewer: HumanViewer | None = None

    def __init__(
        self,
        num_envs: int = 1,
        task: str = "tracking",
        render_mode: str | None = None,
        render_size: int = 256,
        autoreset_mode: AutoresetMode | str | None = None,
        max_episode_steps: int | None = None,
        **config: Unpack[VectorEnvConfigKwargs],
    ) -> None:
        _check_num_envs(num_envs)
        _check_render(render_mode, render_size)
        _check_task(task)
        patch = config_patch(config)
        mode = parse_autoreset_mode(autoreset_mode, patch.get("autoreset"))
        patch["autoreset"] = _AUTORESET_NATIVE[mode]
        native = _build_native(int(num_envs), task, patch)
        if (
            max_episode_steps is not None
            and max_episode_steps != default_episode_steps(task)
            and max_episode_steps != native.episode_steps
        ):
            raise ConfigError(
                f"invalid config `max_episode_steps` = {max_episode_steps}: the episode has "
                f"{native.episode_steps} agent steps (duration / (dt_ctrl * frame_skip)); "
                "set `duration` to change its length"
            )
        self._task = task
        self._attach(native)
        parsed = self.config
        self.num_envs = int(num_envs)
        self.autoreset_mode = mode
        self.render_mode = render_mode
        self.render_size = int(render_size)
        self.metadata = dict(type(self).metadata)
        self.metadata["autoreset_mode"] = mode
        self.metadata["render_fps"] = round(1.0 / (parsed["dt_ctrl"] * parsed["frame_skip"]))
        self._geometry = Geometry.from_config(parsed)
        self._viewer = None
        self.single_observation_space = spaces.Box(
            -np.inf, np.inf, shape=(native.obs_dim,), dtype=np.float32
        )
        self.single_action_space = spaces.Box(
            -1.0, 1.0, shape=(native.action_dim,), dtype=np.float32
        )
        self._action_shape = (self.num_envs, native.action_dim)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._seeded = np.zeros(self.num_envs, dtype=bool)

    # -- the batch (see _NativeBatch) ------------------------------------------

    @property
    def state(self) -> NDArray[np.float64]:
        """The true states ``[θ1, θ2, θ̇1, θ̇2]``, one row per environment: ``(num_envs, 4)``."""
        native = self._native
        return np.array([native.state(i) for i in range(self.num_envs)], dtype=np.float64)

    @property
    def plant_params(self) -> tuple[PlantParams, ...]:
        """The true plant of each environment's episode (after randomisation)."""
        return tuple(self.plant_params_of(i) for i in range(self.num_envs))

    def state_of(self, index: int) -> NDArray[np.float64]:
        """The true state ``[θ1, θ2, θ̇1, θ̇2]`` of environment ``index`` alone."""
        return np.array(self._native.state(index), dtype=np.float64)

    def plant_params_of(self, index: int) -> PlantParams:
        """The true plant of environment ``index``'s episode alone (after randomisation)."""
        return PlantParams(**json.loads(self._native.plant_params(index)))

    @property
    def render_state(self) -> tuple[RenderState, ...]:
        """What each environment's frame draws, by name (:class:`RenderState`)."""
        return tuple(self.render_state_of(i) for i in range(self.num_envs))

    def render_state_of(self, index: int) -> RenderState:
        """What environment ``index``'s frame draws, by name: ``θ``, ``θ̇``, ``θd``,
        the applied torque ``τ`` and the time ``t``."""
        return RenderState.of(self._native, index)

    def episode_metrics(self, index: int) -> dict[str, list[float]]:
        """The metrics of environment ``index``'s last finished episode."""
        return _metrics(self._native.episode_metrics(index))

    def controller_params(self, episode: bool = False) -> dict[str, NDArray[np.float64]]:
        """Every environment's controller parameters in use by key
        (``(num_envs, 2)`` arrays), for every parameter the baseline uses:
        the episodes', scaled by the last actions' factors in the ``gains``
        modes; with ``episode=True``, the episodes' before scheduling."""
        rows = [self._controller(i, episode) for i in range(self.num_envs)]
        return {key: np.stack([r[key] for r in rows]) for key in rows[0]}

    # -- gymnasium API -------------------------------------------------------

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Resets every environment, or those of ``options["reset_mask"]``.

        Args:
            seed: ``None``, an int ``s`` (environment ``i`` gets ``s + i``) or a
                list of ``num_envs`` ints or ``None``.
            options: ``{"reset_mask": mask}`` with a boolean array of shape
                ``(num_envs,)`` resets only the selected environments;
                ``{"controller": {key: value}}`` sets the controller parameters
                (``"law.k1"``, ``"observer.k3"``, ...) of the environments
                reset, for this and later episodes, to a number, a ``(2,)``
                array (joint 1, joint 2) or a ``(num_envs, 2)`` array (per
                environment; rows of environments not reset are ignored).
                A bad key, value or shape raises ``ConfigError`` and changes
                nothing; no other option is supported.

        Returns:
            The observations and ``infos["controller"]``: the episodes'
            controller parameters by key, ``(num_envs, 2)`` arrays, with
            ``infos["_controller"]`` the environments reset.
        """
        n = self.num_envs
        options = dict(options or {})
        controller = options.pop("controller", None)
        mask = np.ones(n, dtype=bool)
        if "reset_mask" in options:
            mask = options.pop("reset_mask")
            if not isinstance(mask, np.ndarray):
                raise TypeError(f"options['reset_mask'] must be a numpy array, got {type(mask)}")
            if mask.shape != (n,):
                raise ValueError(f"options['reset_mask'] must have shape ({n},), got {mask.shape}")
            if mask.dtype != np.bool_:
                raise TypeError(f"options['reset_mask'] must have dtype bool, got {mask.dtype}")
            if not mask.any():
                raise ValueError("options['reset_mask'] must select at least one environment")
        if options:
            raise ValueError(f"unsupported reset options {sorted(options)}")
        if controller is not None:
            self._native.set_controllers(controller_entries(controller, n, np.flatnonzero(mask)))
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            base = _seed_value(seed, "seed")
            seeds = [base + i for i in range(n)]
            super().reset(seed=int(seed))
        elif isinstance(seed, (Sequence, np.ndarray)):
            if len(seed) != n:
                raise ValueError(f"seed has {len(seed)} entries for {n} environments")
            seeds = [
                None if s is None else _seed_value(s, f"seed[{i}]") for i, s in enumerate(seed)
            ]
        else:
            raise TypeError(f"seed must be an int, a list of ints or None, got {seed!r}")
        for i in np.flatnonzero(mask & ~self._seeded):
            if seeds[i] is None:
                seeds[i] = int(self.np_random.integers(2**63))
        seeded = np.array([s is not None for s in seeds]) & mask
        unseeded = mask & ~seeded
        if seeded.any():
            self._native.reset(seeds=[0 if s is None else s for s in seeds], mask=seeded.tolist())
        if unseeded.any():
            self._native.reset(mask=unseeded.tolist())
        self._seeded |= mask
        if self.render_mode == "human":
            self.render()
        return self._outputs.obs.copy(), {
            "controller": self.controller_params(episode=True),
            "_controller": mask.copy(),
        }

    def step(
        self, actions: NDArray[Any]
    ) -> tuple[
        NDArray[np.float32],
        NDArray[np.float64],
        NDArray[np.bool_],
        NDArray[np.bool_],
        dict[str, Any],
    ]:
        """Steps every environment; see the class docstring for autoreset and infos."""
        native, out, mode = self._native, self._outputs, self.autoreset_mode
        if type(actions) is not np.ndarray or actions.dtype.kind not in "biuf":
            actions = check_actions(actions, self._action_shape)
        if mode is not _SAME_STEP:
            # The arrays and infos come new from the native step, with the
            # masks of the environments it stepped (not only reset) and the
            # ended episodes' metrics; the native batch holds which
            # environments the next step resets.
            result = native.step_vector(actions)
            if self.render_mode == "human":
                self.render()
            return result
        # Same-step autoreset: the final observations and infos of the
        # episodes that ended beside the new episodes' first ones.
        native.step(actions)
        terminated = out.terminated.copy()
        truncated = out.truncated.copy()
        ended = terminated | truncated
        if not ended.any():
            infos = self._step_info(np.ones(self.num_envs, dtype=bool))
        else:
            infos = self._step_info(~ended)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(ended):
                final_obs[i] = out.final_obs[i].copy()
            final_info = self._step_info(ended)
            final_info["episode_metrics"] = native.episode_metrics_arrays(ended)
            final_info["_episode_metrics"] = ended.copy()
            infos["final_obs"], infos["_final_obs"] = final_obs, ended.copy()
            infos["final_info"], infos["_final_info"] = final_info, ended.copy()
        if self.render_mode == "human":
            self.render()
        return out.obs.copy(), out.rewards.copy(), terminated, truncated, infos

    def _step_info(self, mask: NDArray[np.bool_]) -> dict[str, Any]:
        terms = self._outputs.reward_terms
        info: dict[str, Any] = {}
        # One read-only mask for every key, as the native step gives.
        mask = mask.copy()
        mask.flags.writeable = False
        for k, name in enumerate(REWARD_TERMS):
            info[name] = terms[:, k].copy()
            info[f"_{name}"] = mask
        info["diverged"] = _DIVERGED_ARRAY[self._outputs.diverged]
        info["_diverged"] = mask
        return info

    def get_state(self, index: int) -> EnvState:
        """A snapshot of environment ``index``: everything its future depends on
        (see :class:`EnvState`). :meth:`set_state` continues from it bit for bit,
        here or in another environment of the same configuration."""
        pending = self.autoreset_mode is _NEXT_STEP and self._native.awaiting_reset(index)
        return EnvState(self._native.get_state(index), pending)

    def set_state(self, index: int, state: EnvState) -> NDArray[np.float32]:
        """Puts environment ``index`` in ``state`` (from :meth:`get_state` of this
        class or of :class:`~hydroarm.envs.TrackingEnv`) and returns its
        observation there. The other environments are untouched.

        Raises:
            StateError: ``state`` belongs to another configuration or is not a
                snapshot; the environment is left as it was.
        """
        if not isinstance(state, EnvState):
            raise TypeError(f"state must be an EnvState from get_state(), got {state!r}")
        self._native.set_state(index, state.native)
        self._seeded[index] = True
        obs: NDArray[np.float32] = self._outputs.obs[index].copy()
        return obs

    def __getstate__(self) -> dict[str, Any]:
        # The native batch is not picklable: its configuration and every
        # environment's snapshot are, and rebuild it.
        return {
            "num_envs": self.num_envs,
            "task": self._task,
            "config": self._native.config,
            "render_mode": self.render_mode,
            "render_size": self.render_size,
            "autoreset_mode": self.autoreset_mode,
            "states": [self.get_state(i) for i in range(self.num_envs)],
            "seeded": self._seeded.copy(),
            "np_random": getattr(self, "_np_random", None),
            "np_random_seed": getattr(self, "_np_random_seed", None),
            "spec": self.spec,
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        config = json.loads(state["config"])
        config.pop("autoreset")
        TrackingVectorEnv.__init__(
            self,
            state["num_envs"],
            task=state["task"],
            render_mode=state["render_mode"],
            render_size=state["render_size"],
            autoreset_mode=state["autoreset_mode"],
            **config,
        )
        for i, env_state in enumerate(state["states"]):
            self.set_state(i, env_state)
        self._seeded = state["seeded"]
        self._np_random = state["np_random"]
        self._np_random_seed = state["np_random_seed"]
        self.spec = state["spec"]

    def render_frames(self, indices: Sequence[int] | None = None) -> tuple[NDArray[np.uint8], ...]:
        """One ``H × W × 3`` uint8 frame per environment of ``indices`` (all by default),
        whatever the render mode."""
        chosen = range(self.num_envs) if indices is None else indices
        states = self._outputs.render_state
        return tuple(render_frame(states[i], self._geometry, self.render_size) for i in chosen)

    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override]
        """The first ``min(num_envs, 4)`` environments tiled in a grid (``"rgb_array"``),
        or shown in a window (``"human"``)."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() was called without a render_mode; pass render_mode='rgb_array' "
                "or 'human' to gymnasium.make_vec"
            )
            return None
        grid = tile(self.render_frames(range(min(self.num_envs, 4))))
        if self.render_mode == "rgb_array":
            return grid
        if self._viewer is None:
            self._viewer = HumanViewer(self.spec.id if self.spec is not None else "hydroarm")
        self._viewer.show(grid, self.metadata["render_fps"])
        return None

    def close_extras(self, **kwargs: Any) -> None:
        """Closes the window of ``"human"`` rendering."""
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def __repr__(self) -> str:
        name = self.spec.id if self.spec is not None else f"task={self._task!r}"
        return f"TrackingVectorEnv({name}, num_envs={self.num_envs})"


def parse_autoreset_mode(
    mode: AutoresetMode | str | None = None, autoreset: Any = None
) -> AutoresetMode:
    """The autoreset mode that :class:`TrackingVectorEnv`'s ``autoreset_mode``
    and the native field ``autoreset`` ask for together.

    Args:
        mode: a ``gymnasium.vector.AutoresetMode``, its value or name in any
            case (``"NextStep"``, ``"SAME_STEP"``, …), a native name, or None.
        autoreset: the native field: ``"next_step"``, ``"same_step"``,
            ``"disabled"`` or None.

    Returns:
        The mode given, ``NEXT_STEP`` if neither is.

    Raises:
        ConfigError: an unknown mode, or both given and different.
    """
    parsed: AutoresetMode | None = None
    if mode is not None:
        if isinstance(mode, AutoresetMode):
            parsed = mode
        else:
            by_text = {m.value.lower(): m for m in AutoresetMode}
            by_text.update({m.name.lower(): m for m in AutoresetMode})
            by_text.update({v: m for m, v in _AUTORESET_NATIVE.items()})
            key = str(mode).lower()
            if key not in by_text:
                raise ConfigError(
                    f"invalid config `autoreset_mode` = {mode!r}: must be an AutoresetMode or "
                    "one of 'NextStep', 'SameStep', 'Disabled'"
                )
            parsed = by_text[key]
    if autoreset is not None:
        from_native = {v: m for m, v in _AUTORESET_NATIVE.items()}.get(autoreset)
        if from_native is None:
            raise ConfigError(
                f"invalid config `autoreset` = {autoreset!r}: must be 'next_step', 'same_step' "
                "or 'disabled'"
            )
        if parsed is not None and parsed != from_native:
            raise ConfigError(
                f"invalid config `autoreset` = {autoreset!r}: disagrees with "
                f"autoreset_mode={mode!r}"
            )
        parsed = from_native
    return parsed or AutoresetMode.NEXT_STEP
