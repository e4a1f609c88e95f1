"""Types of the native module ``hydroarm._native`` (crates/hydroarm-py)."""

from collections.abc import Sequence
from typing import Any, Literal, final

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "__version__",
    "HydroarmError",
    "ConfigError",
    "ActionError",
    "LengthError",
    "ResetNeeded",
    "BusyError",
    "StateError",
    "ThreadPoolError",
    "PlantParams",
    "Plant",
    "VecEnv",
    "Evaluation",
    "evaluate",
    "list_baselines",
    "baseline_config",
    "default_env_config",
    "observation_features",
    "REWARD_TERM_NAMES",
    "DIVERGENCE_NAMES",
]

__version__: str
REWARD_TERM_NAMES: list[str]
DIVERGENCE_NAMES: list[str]

_AddedMass = Literal["paper", "lagrangian", "none"]
# A uniform current: {"velocity": [ux, uy], "acceleration": [ax, ay]} (m/s,
# m/s²; either key may be left out) or the velocity of a steady current.
_Current = dict[str, ArrayLike] | ArrayLike

class HydroarmError(Exception):
    """Base class of the errors hydroarm raises."""

class ConfigError(HydroarmError, ValueError):
    """A parameter or option is invalid; the message names it and its value."""

class ActionError(HydroarmError, ValueError):
    """An action of the wrong shape, or with a NaN or infinite value."""

class LengthError(HydroarmError, ValueError):
    """A per-environment argument (seeds, mask) has the wrong number of entries."""

class ResetNeeded(HydroarmError, RuntimeError):
    """A step before the first reset(), or of an ended episode with autoreset disabled."""

class BusyError(HydroarmError, RuntimeError):
    """Another thread is using this environment."""

class StateError(HydroarmError, ValueError):
    """A state snapshot that cannot be restored into this environment."""

class ThreadPoolError(HydroarmError, RuntimeError):
    """The worker threads could not be started."""

@final
class PlantParams:
    """Physical parameters of the arm and the water, SI units (paper Table 1)."""

    def __new__(
        cls,
        *,
        l1: float = ...,
        l2: float = ...,
        m1: float = ...,
        m2: float = ...,
        d1: float = ...,
        d2: float = ...,
        rho: float = ...,
        rho_m: float = ...,
        g: float = ...,
        cd: float = ...,
        cm: float = ...,
        payload_mass: float = ...,
        added_mass: _AddedMass = ...,
    ) -> PlantParams: ...
    @property
    def l1(self) -> float: ...
    @property
    def l2(self) -> float: ...
    @property
    def m1(self) -> float: ...
    @property
    def m2(self) -> float: ...
    @property
    def d1(self) -> float: ...
    @property
    def d2(self) -> float: ...
    @property
    def rho(self) -> float: ...
    @property
    def rho_m(self) -> float: ...
    @property
    def g(self) -> float: ...
    @property
    def cd(self) -> float: ...
    @property
    def cm(self) -> float: ...
    @property
    def payload_mass(self) -> float: ...
    @property
    def added_mass(self) -> _AddedMass: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...
    def __hash__(self) -> int: ...
    def __getnewargs_ex__(self) -> tuple[tuple[()], dict[str, Any]]: ...

@final
class Plant:
    """The arm in water; the state is ``[theta1, theta2, theta_dot1, theta_dot2]``."""

    def __new__(cls, params: PlantParams | None = None) -> Plant: ...
    @property
    def params(self) -> PlantParams: ...
    def mass_matrix(self, theta: ArrayLike) -> NDArray[np.float64]: ...
    def bias_torque(
        self, theta: ArrayLike, theta_dot: ArrayLike, current: _Current | None = None
    ) -> NDArray[np.float64]: ...
    def derivative(
        self, state: ArrayLike, tau: ArrayLike, d: ArrayLike, current: _Current | None = None
    ) -> NDArray[np.float64]: ...
    def rk4_step(
        self,
        state: ArrayLike,
        tau: ArrayLike,
        d: ArrayLike,
        dt: float,
        current: _Current | None = None,
    ) -> NDArray[np.float64]: ...
    def lumped_disturbance(
        self, state: ArrayLike, d: ArrayLike, current: _Current | None = None
    ) -> NDArray[np.float64]: ...
    def jacobian(
        self,
        state: ArrayLike,
        tau: ArrayLike,
        d: ArrayLike | None = None,
        current: _Current | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    def step_jacobian(
        self,
        state: ArrayLike,
        tau: ArrayLike,
        d: ArrayLike | None = None,
        current: _Current | None = None,
        *,
        dt: float,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    def __getnewargs__(self) -> tuple[PlantParams]: ...

@final
class Evaluation:
    """Traces and metrics of one closed-loop run."""

    def traces(self) -> dict[str, NDArray[np.float64]]: ...
    def metrics(self, t0: float = 0.0) -> dict[str, Any]: ...
    @property
    def diverged(self) -> bool: ...
    @property
    def elapsed(self) -> float: ...
    @property
    def config(self) -> str: ...

def evaluate(baseline: str, patch_json: str = "{}") -> Evaluation: ...
def list_baselines() -> list[str]: ...
def baseline_config(name: str) -> str: ...
def default_env_config(task: str = "tracking", control: str = "direct") -> str: ...
def observation_features(
    privileged: bool, channels: int = 1, mean_error: bool = False
) -> list[str]: ...

@final
class VecEnv:
    """A batch of environments stepped together in native code."""

    def __new__(cls, num_envs: int, patch_json: str = "{}", task: str = "tracking") -> VecEnv: ...
    def reset(
        self,
        seed: int | None = None,
        seeds: list[int] | None = None,
        mask: list[bool] | None = None,
    ) -> None: ...
    def step(self, actions: ArrayLike) -> None: ...
    def step_single(
        self, action: ArrayLike
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]: ...
    def step_vector(
        self, actions: ArrayLike
    ) -> tuple[
        NDArray[np.float32],
        NDArray[np.float64],
        NDArray[np.bool_],
        NDArray[np.bool_],
        dict[str, Any],
    ]: ...
    def episode_metrics_arrays(self, mask: NDArray[np.bool_]) -> dict[str, NDArray[Any]]: ...
    def awaiting_reset(self, index: int) -> bool: ...
    def episode_metrics(self, index: int) -> dict[str, Any]: ...
    def plant_params(self, index: int) -> str: ...
    def state(self, index: int) -> tuple[float, float, float, float]: ...
    def controller(self, index: int) -> list[tuple[str, tuple[float, float]]]: ...
    def episode_controller(self, index: int) -> list[tuple[str, tuple[float, float]]]: ...
    def set_controllers(
        self, entries: Sequence[tuple[int, Sequence[tuple[str, tuple[float, float]]]]]
    ) -> None: ...
    @property
    def schedule(self) -> list[str]: ...
    @property
    def action_dim(self) -> int: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def num_threads(self) -> int: ...
    @property
    def episode_steps(self) -> int: ...
    @property
    def config(self) -> str: ...
    def buffers(self) -> dict[str, NDArray[Any]]: ...
    def get_state(self, index: int) -> bytes: ...
    def set_state(self, index: int, state: bytes) -> None: ...
