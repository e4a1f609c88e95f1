"""The tracking environments: :class:`TrackingEnv` and :class:`TrackingVectorEnv`.

Both are thin layers over the native batch ``hydroarm._native.VecEnv``: the
vector environment is one native batch of ``num_envs`` environments and the
single environment is a native batch of one (there is no second
implementation). This module also turns keyword arguments into the native
configuration (:func:`config_patch`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from enum import Enum
from typing import Any, Literal, TypedDict

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray
from typing_extensions import Unpack

from hydroarm import _native
from hydroarm._native import ConfigError, PlantParams
from hydroarm._native import VecEnv as NativeVecEnv
from hydroarm.envs.render import Geometry, HumanViewer, render_frame, tile
from hydroarm.evaluate import METRIC_NAMES

__all__ = [
    "DIVERGED",
    "METRIC_NAMES",
    "REWARD_TERMS",
    "TASKS",
    "EnvConfigKwargs",
    "TrackingEnv",
    "TrackingVectorEnv",
    "VectorEnvConfigKwargs",
    "config_patch",
    "default_episode_steps",
]

TASKS: tuple[str, ...] = ("tracking", "paper")
"""The native tasks: random smooth references and disturbances, or the paper's scenario."""

REWARD_TERMS: tuple[str, ...] = ("tracking_error", "torque_penalty", "action_rate_penalty")
"""The info keys of the unweighted reward terms, in the native ``reward_terms`` order."""

DIVERGED: tuple[str, ...] = ("", "max_error", "non_finite")
"""``info["diverged"]`` by native code: none, ``|θd − θ| > max_error``, non-finite state."""

_DIVERGED_ARRAY = np.array(DIVERGED)
_RENDER_MODES = ["human", "rgb_array"]
_AUTORESET_NATIVE = {
    AutoresetMode.NEXT_STEP: "next_step",
    AutoresetMode.SAME_STEP: "same_step",
    AutoresetMode.DISABLED: "disabled",
}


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
    return {key: _jsonable(value, key) for key, value in config.items()}


def _build_native(num_envs: int, task: str, patch: Mapping[str, Any]) -> _native.VecEnv:
    """The native batch; a native error that does not name its field is retried
    field by field to name it."""
    try:
        return _native.VecEnv(num_envs, json.dumps(patch, allow_nan=False), task)
    except ConfigError as exc:
        message = str(exc)
        if message.startswith("invalid config `") or len(patch) == 0:
            raise
        for key, value in patch.items():
            try:
                _native.VecEnv(1, json.dumps({key: value}), task)
            except ConfigError as single:
                detail = str(single).removeprefix("invalid config: ")
                if str(single).startswith("invalid config `"):
                    raise single from exc
                raise ConfigError(f"invalid config `{key}`: {detail}") from exc
        raise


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

    Values are clamped to ``±1e30`` so that they are always finite.
    ``hydroarm._native.observation_features(privileged)`` lists the names.

    ## Rewards

    Per agent step, with the means over its ``frame_skip`` control ticks,
    ``e_j = θd_j − θ_j`` the true tracking error and ``τ_j`` the applied torque:

    ``r = − Σ_j mean|e_j| / e_scale − w_u Σ_j mean (τ_j / φ)² − w_da Σ_j (a_j − a_prev,j)²``

    | Term (info key) | Unweighted value, per step | Weight (default) |
    |---|---|---|
    | `tracking_error` | `Σ_j mean abs(e_j)` (rad) | `1 / e_scale` (`e_scale = 1e-3` rad) |
    | `torque_penalty` | `Σ_j mean (τ_j / φ)²` | `w_u` (0.01) |
    | `action_rate_penalty` | `Σ_j (a_j − a_prev,j)²` | `w_da` (0.01) |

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
    ``hydroarm._native.default_env_config(task)`` gives every default.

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
      ``varpi``) and ``limiter`` (``mu``, ``phi_max``), each merged into the
      paper's values; ``velocity`` (``"xhat1_dot"`` or ``"xhat2"``).
    * ``reference``, ``disturbance``: the scenario generators (tagged by
      ``"kind"``); ``sensor_noise`` (rad); ``continuous_disturbance``
      (evaluate a smooth disturbance at the RK4 stage times, default False).
    * ``plant`` (the true plant), ``nominal`` (the controller's model),
      ``randomize`` (per-episode ranges of ``cd, cm, payload_mass, m1, m2, rho``),
      ``initial_state`` (``relative_to_reference``, ``theta``, ``theta_dot``).
    * ``observation`` (scales, ``privileged``), ``reward`` (``e_scale``,
      ``w_u``, ``w_da``), ``max_error`` (rad).
    * ``num_threads``: threads stepping the batch (1; 0 for rayon's global pool).
    * ``instruction_set``: vector instructions of the kernel (``"auto"``, the
      fastest the CPU has; ``"baseline"``, ``"avx2"``, ``"avx512"``). Every
      choice gives the same bits; an unsupported one raises ``ConfigError``.

    ``autoreset`` applies to vector environments only and is rejected here.

    ## Info

    Every step: ``"tracking_error"``, ``"torque_penalty"``,
    ``"action_rate_penalty"`` (the unweighted reward terms, floats) and
    ``"diverged"`` (``""``, ``"max_error"`` or ``"non_finite"``). At the end of
    an episode also ``"episode_metrics"``: a dict with the keys of
    :meth:`hydroarm.EvaluationResult.metrics` (``tracking_mean_abs``,
    ``tracking_rms``, …, ``chattering``), each a list ``[joint 1, joint 2]``.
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
    ['action_rate_penalty', 'diverged', 'torque_penalty', 'tracking_error']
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
        _default_config(task)
        patch = config_patch(config)
        patch["autoreset"] = "disabled"
        self._setup(task, _build_native(1, task, patch), render_mode, render_size)

    def _setup(
        self, task: str, native: _native.VecEnv, render_mode: str | None, render_size: int
    ) -> None:
        self._task = task
        self._native = native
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
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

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

    # -- gymnasium API -------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Starts an episode; see the class docstring's Seeding section.

        Args:
            seed: seeds ``np_random`` and the episode's native random stream.
            options: no options are supported; a non-empty dict raises ``ValueError``.
        """
        if options:
            raise ValueError(f"TrackingEnv.reset supports no options, got {sorted(options)}")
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
        return self._native.obs[0].copy(), {}

    def step(
        self, action: NDArray[Any]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Advances ``frame_skip`` control ticks with ``action`` held."""
        native = self._native
        native.step(_as_actions(action, (2,)).reshape(1, 2))
        terminated = bool(native.terminated[0])
        truncated = bool(native.truncated[0])
        terms = native.reward_terms[0]
        info: dict[str, Any] = {
            REWARD_TERMS[0]: float(terms[0]),
            REWARD_TERMS[1]: float(terms[1]),
            REWARD_TERMS[2]: float(terms[2]),
            "diverged": DIVERGED[int(native.diverged[0])],
        }
        if terminated or truncated:
            info["episode_metrics"] = _metrics(native.episode_metrics(0))
        if self.render_mode == "human":
            self.render()
        return native.obs[0].copy(), float(native.rewards[0]), terminated, truncated, info

    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override, unused-ignore]
        """The current frame (``"rgb_array"``), or shows it in a window (``"human"``)."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() was called without a render_mode; pass render_mode='rgb_array' "
                "or 'human' to gymnasium.make"
            )
            return None
        frame = render_frame(self._native.render_state[0], self._geometry, self.render_size)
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

    # -- pickling ------------------------------------------------------------

    def __getstate__(self) -> dict[str, Any]:
        return {
            "task": self._task,
            "config": self._native.config,
            "render_mode": self.render_mode,
            "render_size": self.render_size,
            "np_random": self._np_random,
            "np_random_seed": self._np_random_seed,
            "spec": self.spec,
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        native = _native.VecEnv(1, state["config"], state["task"])
        self._setup(state["task"], native, state["render_mode"], state["render_size"])
        self._np_random = state["np_random"]
        self._np_random_seed = state["np_random_seed"]
        self.spec = state["spec"]

    def __repr__(self) -> str:
        return f"TrackingEnv(task={self._task!r}, control={self.config['control']!r})"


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
    ``"torque_penalty"``, ``"action_rate_penalty"`` (float64) and
    ``"diverged"`` (strings ``""``, ``"max_error"``, ``"non_finite"``) for the
    environments that stepped (not those reset by ``NEXT_STEP``, nor in
    ``SAME_STEP`` those whose episode ended: theirs is in ``final_info``), and
    ``"episode_metrics"`` (a dict of ``(num_envs, 2)`` float64 arrays, one per
    metric of :class:`TrackingEnv`, with their own masks) when an episode ended.

    ## Seeding

    ``reset(seed=s)`` gives environment ``i`` the seed ``s + i`` and seeds
    ``np_random`` with ``s``; ``seed`` may be a list with one int or ``None`` per
    environment. Without a seed each environment continues its own stream; an
    environment's first reset without a seed draws its seed from ``np_random``.

    ## Rendering

    ``render_mode="rgb_array"``: :meth:`render` returns one image with the first
    ``min(num_envs, 4)`` environments tiled in a grid; :meth:`render_frames`
    gives per-environment frames. ``"human"`` shows the grid in a matplotlib
    window at every reset and step.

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
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise ConfigError(f"invalid config `num_envs` = {num_envs!r}: must be an int")
        if num_envs < 1:
            raise ConfigError(f"invalid config `num_envs` = {num_envs}: must be at least 1")
        _check_render(render_mode, render_size)
        _default_config(task)
        patch = config_patch(config)
        mode = _autoreset_mode(autoreset_mode, patch.get("autoreset"))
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
        self._native = native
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
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._seeded = np.zeros(self.num_envs, dtype=bool)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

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

    def episode_metrics(self, index: int) -> dict[str, list[float]]:
        """The metrics of environment ``index``'s last finished episode."""
        return _metrics(self._native.episode_metrics(index))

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
                ``(num_envs,)`` resets only the selected environments; no other
                option is supported.
        """
        n = self.num_envs
        options = dict(options or {})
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
        self._autoreset &= ~mask
        if self.render_mode == "human":
            self.render()
        return self._native.obs.copy(), {}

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
        native = self._native
        native.step(_as_actions(actions, (self.num_envs, 2)))
        terminated = native.terminated.copy()
        truncated = native.truncated.copy()
        ended = terminated | truncated
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            stepped = ~self._autoreset
            self._autoreset = ended
        else:
            stepped = np.ones(self.num_envs, dtype=bool)
        infos: dict[str, Any]
        if self.autoreset_mode == AutoresetMode.SAME_STEP and ended.any():
            infos = self._step_info(stepped & ~ended)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(ended):
                final_obs[i] = native.final_obs[i].copy()
            final_info = self._step_info(ended)
            final_info["episode_metrics"] = self._episode_metrics(ended)
            final_info["_episode_metrics"] = ended.copy()
            infos["final_obs"], infos["_final_obs"] = final_obs, ended.copy()
            infos["final_info"], infos["_final_info"] = final_info, ended.copy()
        else:
            infos = self._step_info(stepped)
            if ended.any():
                infos["episode_metrics"] = self._episode_metrics(ended)
                infos["_episode_metrics"] = ended.copy()
        if self.render_mode == "human":
            self.render()
        return native.obs.copy(), native.rewards.copy(), terminated, truncated, infos

    def _step_info(self, mask: NDArray[np.bool_]) -> dict[str, Any]:
        terms = self._native.reward_terms
        info: dict[str, Any] = {}
        for k, name in enumerate(REWARD_TERMS):
            info[name] = terms[:, k].copy()
            info[f"_{name}"] = mask.copy()
        info["diverged"] = _DIVERGED_ARRAY[self._native.diverged]
        info["_diverged"] = mask.copy()
        return info

    def _episode_metrics(self, ended: NDArray[np.bool_]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        arrays = {name: np.zeros((self.num_envs, 2)) for name in METRIC_NAMES}
        for i in np.flatnonzero(ended):
            metrics = self._native.episode_metrics(int(i))
            for name in METRIC_NAMES:
                arrays[name][i] = metrics[name]
        for name in METRIC_NAMES:
            out[name], out[f"_{name}"] = arrays[name], ended.copy()
        return out

    def render_frames(self, indices: Sequence[int] | None = None) -> tuple[NDArray[np.uint8], ...]:
        """One ``H × W × 3`` uint8 frame per environment of ``indices`` (all by default),
        whatever the render mode."""
        chosen = range(self.num_envs) if indices is None else indices
        states = self._native.render_state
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


def _autoreset_mode(mode: AutoresetMode | str | None, native: Any) -> AutoresetMode:
    """The autoreset mode from the ``autoreset_mode`` kwarg and the native ``autoreset`` field."""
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
    if native is not None:
        from_native = {v: m for m, v in _AUTORESET_NATIVE.items()}.get(native)
        if from_native is None:
            raise ConfigError(
                f"invalid config `autoreset` = {native!r}: must be 'next_step', 'same_step' "
                "or 'disabled'"
            )
        if parsed is not None and parsed != from_native:
            raise ConfigError(
                f"invalid config `autoreset` = {native!r}: disagrees with autoreset_mode={mode!r}"
            )
        parsed = from_native
    return parsed or AutoresetMode.NEXT_STEP
