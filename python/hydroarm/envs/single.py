"""The single tracking environment, :class:`TrackingEnv`: a native batch of one
(``hydroarm._native.VecEnv``); there is no second implementation."""

from __future__ import annotations

import json
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from typing_extensions import Unpack

from hydroarm import _native
from hydroarm._native import ConfigError, PlantParams
from hydroarm.envs.common import (
    _RENDER_MODES,
    EnvState,
    RenderState,
    _check_render,
    _metrics,
    _NativeBatch,
    _seed_value,
    check_actions,
    controller_entries,
)
from hydroarm.envs.config import EnvConfigKwargs, _build_native, _check_task, config_patch
from hydroarm.envs.render import Geometry, HumanViewer, render_frame

__all__ = ["TrackingEnv"]


class TrackingEnv(_NativeBatch, gym.Env[NDArray[np.float32], NDArray[Any]]):
    r"""Joint-space trajectory tracking with a two-link underwater manipulator.

    ## Description

    The arm of Wang et al. (J. Mar. Sci. Eng. 2025, 13(6), 1038) moves in a
    vertical plane under water: two cylindrical links (``L1 = 0.14`` m,
    ``L2 = 0.26`` m) with rigid-body dynamics, Morison drag and added mass by
    strip theory, and gravity reduced by buoyancy, integrated by RK4 at the
    control rate ``dt_ctrl = 1e-4`` s. An external torque disturbance acts on
    both joints. The agent must make the joint angles ``θ = [θ1, θ2]`` (``θ1``
    from the horizontal, ``θ2`` relative to link 1) follow a reference
    ``θd(t)``. The paper's controller, FTESO-GFTSMC (a finite-time extended
    state observer feeding a global fast terminal sliding mode law), runs at
    every control tick: its state estimates are part of the observation, and in
    residual control the agent corrects its torque.

    The task (``task``) sets the scenario:

    * ``"tracking"``: a random smooth reference (a C² quintic spline through
      random way-points) and a random disturbance (three random sines plus
      Ornstein–Uhlenbeck noise plus random impulses and steps), new every
      episode; the arm starts near ``θd(0)``; 10 s episodes.
    * ``"paper"``: the paper's experiment, ``θd = [sin t, sin t]`` rad,
      ``d = [sin(0.2πt), sin(0.4πt)]`` N·m, the arm at rest at ``θ = 0``; 20 s.

    This class is a native batch of one environment; :class:`TrackingVectorEnv`
    is the same batch with ``num_envs`` environments.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: one value per joint, held for ``frame_skip``
    control ticks (100 × 0.1 ms = 10 ms per agent step by default).

    * ``control="direct"``: the commanded torque is ``τw = a · φ``, with
      ``φ = limiter.phi_max = 50`` N·m.
    * ``control="residual"``: ``τw = τw_baseline + a · residual_scale``
      (``residual_scale = 5`` N·m); ``a = 0`` is the paper's controller.
    * ``control="gains"``: ``Box(-1, 1, (2 K,), float32)``, two values (joint 1,
      joint 2) per scheduled parameter of ``schedule``, in its order
      (``env.schedule`` lists them): for the step, each scheduled parameter
      ``p_j`` of the baseline becomes ``p_j · exp(a · ln R)``, a factor in
      ``[1/R, R]`` (``schedule["range"]``, 4); ``observer.bandwidth`` ``ω``
      scales the observer's ``(k1, k2, k3)`` by ``(ω, ω², ω³)``. ``a = 0`` is
      the unscheduled baseline, bit for bit. The default schedule is
      ``observer: ["bandwidth"]`` and ``law: ["k1", "psi", "varpi"]`` for the
      sliding-mode laws (``k2`` in place of ``k1`` for FTSMC, ``["kp",
      "kd"]`` / ``["kp", "ki", "kd"]`` for PD and CTC / PID), an 8-value
      action (docs/model.md §12.2).
    * ``control="gains+residual"``: ``(2 + 2 K,)``, the residual torque
      (as in ``residual``) first, then the scheduled factors.

    The limiter then applies the smooth start and the bound,
    ``τ = clamp(τw (1 − exp(−μ t)), −φ, φ)``. Actions outside ``[-1, 1]`` are
    clipped to it (the clipped action is the one observed and penalised); NaN
    or infinite actions raise ``ValueError`` and leave the environment
    untouched, as does a wrong shape; any real numeric dtype or a list is
    converted, anything else (strings, objects) raises ``TypeError``.

    ## Observation Space

    ``Box(-inf, inf, (22,), float32)`` (``(26,)`` with
    ``observation={"privileged": True}``). Each feature is two entries, joint 1
    then joint 2: feature ``k`` is at indices ``2k`` and ``2k + 1``. ``y`` is the
    measured angle (``θ`` plus ``sensor_noise``), ``x̂1, x̂2, x̂3`` are the
    observer's estimates of ``θ``, ``θ̇`` and the lumped disturbance. The
    scales are the fields of ``observation`` (defaults shown).

    | Index | Name | Meaning | Scaling |
    |---|---|---|---|
    | 0, 1 | `tracking_error` | `θd − y` (rad) | `/ error_scale` (0.01 rad) |
    | 2, 3 | `error_rate` | `θ̇d − x̂2` (rad/s) | `/ velocity_scale` (2 rad/s) |
    | 4, 5 | `sin_theta` | `sin y` | none |
    | 6, 7 | `cos_theta` | `cos y` | none |
    | 8, 9 | `velocity_estimate` | `x̂2` (rad/s) | `/ velocity_scale` (2 rad/s) |
    | 10, 11 | `theta_d` | `θd` (rad) | `/ angle_scale` (1 rad) |
    | 12, 13 | `theta_d_dot` | `θ̇d` (rad/s) | `/ velocity_scale` (2 rad/s) |
    | 14, 15 | `theta_d_ddot` | `θ̈d` (rad/s²) | `/ acceleration_scale` (5 rad/s²) |
    | 16, 17 | `disturbance_estimate` | `x̂3` (rad/s²) | `/ disturbance_scale` (50 rad/s²) |
    | 18, 19 | `baseline_torque` | the baseline law's `τw` (N·m) | `/ φ` (limiter.phi_max, 50 N·m) |
    | 20, 21 | `previous_action` | the last (clipped) action, 0 after reset | none |
    | 22, 23 | `true_theta` | `θ` (rad), privileged only | `/ angle_scale` (1 rad) |
    | 24, 25 | `true_theta_dot` | `θ̇` (rad/s), privileged only | `/ velocity_scale` (2 rad/s) |
    | last 2 | `mean_tracking_error` | `θd − y`, mean over the step's ticks | `/ error_scale` |

    ``mean_tracking_error`` is there with ``observation={"mean_error": True}``.

    In the ``gains`` modes ``previous_action`` is the whole last action,
    ``2 K`` values (``2 + 2 K`` with the residual): the scheduled factors in
    use, as ``a = ln(factor) / ln R``, after the residual; the indices after
    it shift by as much.

    Values are clamped to ``±1e30`` so that they are always finite.
    ``hydroarm._native.observation_features(privileged, channels, mean_error)``
    lists the names (``channels``: the action's length / 2).

    ## Rewards

    Per agent step, with the means over its ``frame_skip`` control ticks,
    ``e_j = θd_j − θ_j`` the true tracking error and ``τ_j`` the applied torque:

    ``r = − Σ_j mean|e_j| / e_scale − w_u Σ_j mean (τ_j / φ)² − w_da Σ_j (a_j − a_prev,j)²
    − w_p Σ_j mean|τ_j θ̇_j|``

    | Term (info key) | Unweighted value, per step | Weight (default) |
    |---|---|---|
    | `tracking_error` | `Σ_j mean abs(e_j)` (rad) | `1 / e_scale` (`e_scale = 1e-3` rad) |
    | `torque_penalty` | `Σ_j mean (τ_j / φ)²` | `w_u` (0.01) |
    | `action_rate_penalty` | `Σ_j (a_j − a_prev,j)²` | `w_da` (0.01) |
    | `power` | `Σ_j mean abs(τ_j θ̇_j)` (W) | `w_p` (0, off) |

    ``power`` is the step's share of the ``energy`` metric divided by the
    step's duration: summed over an episode, times the duration, it is the
    energy.

    ``a_prev`` is 0 at the first step. A 1 mrad error on each joint costs 2 per
    step. The weights are the fields of ``reward``.

    ## Starting State

    ``"tracking"``: ``θ = θd(0) + δθ``, ``θ̇ = θ̇d(0) + δθ̇`` with ``δθ`` uniform
    in ``[-0.05, 0.05]`` rad and ``δθ̇`` in ``[-0.1, 0.1]`` rad/s per joint, a
    new reference and disturbance drawn per episode; ``"paper"``: ``θ = θ̇ = 0``.
    The observer starts at zero. ``initial_state`` changes the distribution and
    ``randomize`` draws plant parameters per episode.

    ## Episode End

    * Termination: a tracking error ``|θd_j − θ_j|`` exceeds ``max_error``
      (1 rad) at any control tick (``info["diverged"] == "max_error"``), or the
      state stops being finite (``"non_finite"``; the state keeps its last
      finite value and the observation stays finite).
    * Truncation: after ``duration`` seconds, ``round(duration / (dt_ctrl ·
      frame_skip))`` agent steps (1000 for ``"tracking"``, 2000 for ``"paper"``).
      The environment truncates itself; the registered ``max_episode_steps``
      (the same numbers) only adds gymnasium's ``TimeLimit``, which agrees at
      the defaults. An episode made shorter (``duration``) ends natively before
      the limit; to make it *longer*, also pass ``max_episode_steps=-1`` (no
      ``TimeLimit``) or the new step count to ``gymnasium.make``, otherwise
      ``TimeLimit`` cuts it short.

    Stepping after the episode ended raises ``hydroarm.HydroarmError``: call
    :meth:`reset` (vector environments and wrappers do).

    ## Arguments

    Every field of the native ``EnvConfig`` is a keyword argument of the class
    and of ``gymnasium.make`` (nested ones as dicts merged into the defaults,
    e.g. ``reward={"w_u": 0.1}``, ``randomize={"cd": [0.8, 1.6]}``,
    ``plant=hydroarm.PlantParams(payload_mass=0.5)`` or a dict); an unknown
    field or an invalid value raises ``hydroarm.ConfigError`` naming it.
    ``hydroarm.envs.default_config(task)`` gives every default.

    * ``task``: ``"tracking"`` or ``"paper"`` (set by the registered id).
    * ``render_mode``: ``None``, ``"rgb_array"`` (``render()`` returns an
      ``H × W × 3`` uint8 image) or ``"human"`` (a matplotlib window).
    * ``render_size``: side of the rendered image in pixels (256).
    * ``dt_ctrl`` (1e-4 s), ``frame_skip`` (100), ``n_sub`` (1 RK4 step per
      tick), ``duration`` (s).
    * ``control``: ``"direct"`` or ``"residual"``; ``baseline``: the
      controller's name (``hydroarm.list_baselines()``, ``"fteso-gftsmc"``);
      ``residual_scale`` (5 N·m); the baseline's parameters
      ``observer_params`` (``k1, k2, k3``, ``alpha1..3``, ``eta1..3``),
      ``law_params`` (``k1, k2`` per joint, ``p, q``, ``epsilon``, ``psi``,
      ``varpi``), ``classical_params`` (the ``pd``, ``pid``, ``ctc`` laws'
      ``kp``, ``kd``, PID's ``ki`` and ``integral_limit``, per joint) and
      ``limiter`` (``mu``, ``phi_max``), each merged into the defaults;
      ``velocity`` (``"xhat1_dot"`` or ``"xhat2"``).
    * ``reference``, ``disturbance``: the scenario generators (tagged by
      ``"kind"``); ``current``: the ocean current (``"none"``, the default,
      ``"constant"``, ``"sines"``, ``"ornstein_uhlenbeck"`` or ``"sum"``, in
      m/s; drawn per episode, docs/model.md §4.3); ``ou_generator``
      (``"splitmix"`` or ``"chacha8"``: the generator of every
      Ornstein–Uhlenbeck term of the disturbance and the current; ``None``,
      the default, keeps each term's own ``generator``); ``sensor_noise``
      (rad) and ``sensor_noise_generator`` (``"splitmix"``, the default, or
      ``"chacha8"``; docs/model.md §8); ``continuous_disturbance``
      (evaluate a smooth disturbance and current at the RK4 stage times,
      default False).
    * ``plant`` (the true plant), ``nominal`` (the controller's model),
      ``randomize`` (per-episode ranges of ``cd, cm, payload_mass, m1, m2, rho``),
      ``initial_state`` (``relative_to_reference``, ``theta``, ``theta_dot``).
    * ``observation`` (scales, ``privileged``), ``reward`` (``e_scale``,
      ``w_u``, ``w_da``, ``w_p``), ``max_error`` (rad).
    * ``recovery``: when an impulse of the disturbance counts as recovered from,
      for the episode metrics: ``tolerance`` (rad, default 2e-3) and ``hold``
      (s, default 0.5); see docs/model.md §13.
    * ``num_threads``: threads stepping the batch; 0 (the default) chooses from
      the batch's work, the cores the process may use and ``RAYON_NUM_THREADS`` /
      ``OMP_NUM_THREADS`` (Ray sets the latter to a worker's CPU share), never
      more than one when a call is too small to split; 1 steps serially.
    * ``instruction_set``: vector instructions of the kernel (``"auto"``, the
      fastest the CPU has; ``"baseline"``, ``"avx2"``, ``"avx512"``). Every
      choice gives the same bits; an unsupported one raises ``ConfigError``.

    ``autoreset`` applies to vector environments only and is rejected here.

    ## Info

    Every step: ``"tracking_error"``, ``"torque_penalty"``,
    ``"action_rate_penalty"``, ``"power"`` (the unweighted reward terms, floats) and
    ``"diverged"`` (``""``, ``"max_error"`` or ``"non_finite"``). At the end of
    an episode also ``"episode_metrics"``: a dict with the keys of
    :meth:`hydroarm.EvaluationResult.metrics` (``tracking_mean_abs``,
    ``tracking_rms``, …, ``chattering``, ``recovery_mean``, ``recovery_max``,
    ``recovery_unrecovered``, ``recovery_impulses``, ``recovery_overflow``), each
    a list ``[joint 1, joint 2]``; the recovery times are NaN in an episode
    without an impulse.
    ``reset`` returns an empty info.

    ## Seeding

    ``reset(seed=s)`` seeds both ``np_random`` and the native random stream of
    the episode with ``s``, so a vector environment reset with ``seed=s`` has
    environment ``i`` identical to this one reset with ``s + i``. ``reset()``
    without a seed continues the native stream. The first reset without any
    seed draws the native seed from ``np_random`` (which gymnasium seeds from
    entropy), so unseeded environments differ from each other.

    ## Pickling

    A pickled environment holds its resolved configuration, ``np_random`` and
    spec; unpickling rebuilds the native environment, whose episode restarts:
    call :meth:`reset` before stepping. ``copy.deepcopy`` does the same.

    ## Examples

    >>> import gymnasium as gym
    >>> import numpy as np
    >>> import hydroarm
    >>> env = gym.make("hydroarm/Tracking-v0", duration=0.5, reward={"w_u": 0.1})
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, obs.dtype
    ((22,), dtype('float32'))
    >>> obs, reward, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
    >>> sorted(info)
    ['action_rate_penalty', 'diverged', 'power', 'torque_penalty', 'tracking_error']
    >>> env.close()
    """

    metadata: dict[str, Any] = {"render_modes": _RENDER_MODES, "render_fps": 100}

    def __init__(
        self,
        task: str = "tracking",
        render_mode: str | None = None,
        render_size: int = 256,
        **config: Unpack[EnvConfigKwargs],
    ) -> None:
        if "autoreset" in config or "autoreset_mode" in config:
            name = "autoreset" if "autoreset" in config else "autoreset_mode"
            raise ConfigError(
                f"invalid config `{name}`: a single TrackingEnv does not reset itself; "
                "autoreset applies to TrackingVectorEnv (gymnasium.make_vec) and hydroarm.sb3"
            )
        _check_render(render_mode, render_size)
        _check_task(task)
        patch = config_patch(config)
        patch["autoreset"] = "disabled"
        self._setup(task, _build_native(1, task, patch), render_mode, render_size)

    def _setup(
        self, task: str, native: _native.VecEnv, render_mode: str | None, render_size: int
    ) -> None:
        self._task = task
        self._attach(native)
        config = self.config
        self.render_mode = render_mode
        self.render_size = int(render_size)
        self.metadata = dict(type(self).metadata)
        self.metadata["render_fps"] = round(1.0 / (config["dt_ctrl"] * config["frame_skip"]))
        self._geometry = Geometry.from_config(config)
        self._viewer: HumanViewer | None = None
        self._native_seeded = False
        self.observation_space = spaces.Box(
            -np.inf, np.inf, shape=(native.obs_dim,), dtype=np.float32
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(native.action_dim,), dtype=np.float32)
        self._action_shape = (native.action_dim,)

    # -- the batch (see _NativeBatch) ------------------------------------------

    @property
    def dt(self) -> float:
        """Simulated time per agent step (s)."""
        config = self.config
        return float(config["dt_ctrl"] * config["frame_skip"])

    @property
    def state(self) -> NDArray[np.float64]:
        """The true state ``[θ1, θ2, θ̇1, θ̇2]``."""
        return np.array(self._native.state(0), dtype=np.float64)

    @property
    def plant_params(self) -> PlantParams:
        """The true plant of the current episode (after randomisation)."""
        return PlantParams(**json.loads(self._native.plant_params(0)))

    @property
    def render_state(self) -> RenderState:
        """What :meth:`render` draws, by name: ``θ``, ``θ̇``, ``θd``, the applied
        torque ``τ`` and the time ``t``."""
        return RenderState.of(self._native, 0)

    # -- gymnasium API -------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Starts an episode; see the class docstring's Seeding section.

        Args:
            seed: seeds ``np_random`` and the episode's native random stream.
            options: ``{"controller": {key: value}}`` sets controller
                parameters (``"law.k1"``, ``"observer.k3"``, ``"limiter.mu"``,
                ...; :meth:`controller_params` lists the keys) to a number or
                a ``(2,)`` array (joint 1, joint 2) for this and later
                episodes; randomised ones (``randomize["controller"]``) are
                still drawn over them. A bad key or value raises
                ``ConfigError`` and changes nothing; any other option raises
                ``ValueError``.

        Returns:
            The first observation and ``info["controller"]``, the controller
            parameters of the episode by key (``(2,)`` arrays).
        """
        options = dict(options or {})
        controller = options.pop("controller", None)
        if options:
            raise ValueError(
                f"TrackingEnv.reset supports only the option 'controller', got {sorted(options)}"
            )
        if controller is not None:
            self._native.set_controllers(controller_entries(controller, 1, [0]))
        super().reset(seed=seed)
        if seed is not None:
            native_seed: int | None = _seed_value(seed, "seed")
        elif not self._native_seeded:
            native_seed = int(self.np_random.integers(2**63))
        else:
            native_seed = None
        self._native.reset(seed=native_seed)
        self._native_seeded = True
        if self.render_mode == "human":
            self.render()
        return self._outputs.obs[0].copy(), {"controller": self._controller(0)}

    def step(
        self, action: NDArray[Any]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Advances ``frame_skip`` control ticks with ``action`` held."""
        if type(action) is not np.ndarray or action.dtype.kind not in "biuf":
            action = check_actions(action, self._action_shape)
        # (obs, reward, terminated, truncated, info), the info with the reward
        # terms and "diverged" already in it.
        step = self._native.step_single(action)
        if step[2] or step[3]:
            step[4]["episode_metrics"] = _metrics(self._native.episode_metrics(0))
        if self.render_mode == "human":
            self.render()
        return step

    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override, unused-ignore]
        """The current frame (``"rgb_array"``), or shows it in a window (``"human"``)."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() was called without a render_mode; pass render_mode='rgb_array' "
                "or 'human' to gymnasium.make"
            )
            return None
        frame = render_frame(self._outputs.render_state[0], self._geometry, self.render_size)
        if self.render_mode == "rgb_array":
            return frame
        if self._viewer is None:
            self._viewer = HumanViewer(self.spec.id if self.spec is not None else "hydroarm")
        self._viewer.show(frame, self.metadata["render_fps"])
        return None

    def close(self) -> None:
        """Closes the window of ``"human"`` rendering; safe to call twice."""
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def episode_metrics(self) -> dict[str, list[float]]:
        """The metrics of the last finished episode (as ``info["episode_metrics"]``)."""
        return _metrics(self._native.episode_metrics(0))

    def controller_params(self, episode: bool = False) -> dict[str, NDArray[np.float64]]:
        """The controller parameters in use by key (``(2,)`` arrays, joint 1
        and joint 2), for every parameter the baseline uses: the episode's,
        scaled by the last action's factors in the ``gains`` modes; with
        ``episode=True``, the episode's before scheduling."""
        return self._controller(0, episode)

    # -- pickling ------------------------------------------------------------

    # -- state snapshots ------------------------------------------------------

    def get_state(self) -> EnvState:
        """A snapshot of the environment: everything its future depends on
        (see :class:`EnvState`). :meth:`set_state` continues from it bit for
        bit, in this environment or another of the same configuration."""
        out = self._outputs
        ended = bool(out.terminated[0] or out.truncated[0])
        return EnvState(self._native.get_state(0), reset_pending=ended)

    def set_state(self, state: EnvState) -> NDArray[np.float32]:
        """Puts the environment in ``state`` (from :meth:`get_state`) and returns
        its observation there.

        Raises:
            StateError: ``state`` belongs to another configuration or is not a
                snapshot; the environment is left as it was.
        """
        if not isinstance(state, EnvState):
            raise TypeError(f"state must be an EnvState from get_state(), got {state!r}")
        self._native.set_state(0, state.native)
        self._native_seeded = True
        obs: NDArray[np.float32] = self._outputs.obs[0].copy()
        return obs

    def __getstate__(self) -> dict[str, Any]:
        return {
            "task": self._task,
            "config": self._native.config,
            "native_state": self._native.get_state(0),
            "native_seeded": self._native_seeded,
            "render_mode": self.render_mode,
            "render_size": self.render_size,
            "np_random": self._np_random,
            "np_random_seed": self._np_random_seed,
            "spec": self.spec,
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        native = _native.VecEnv(1, state["config"], state["task"])
        self._setup(state["task"], native, state["render_mode"], state["render_size"])
        native.set_state(0, state["native_state"])
        self._native_seeded = state["native_seeded"]
        self._np_random = state["np_random"]
        self._np_random_seed = state["np_random_seed"]
        self.spec = state["spec"]

    def __repr__(self) -> str:
        return f"TrackingEnv(task={self._task!r}, control={self.config['control']!r})"
