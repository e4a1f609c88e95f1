"""hydroarm: a two-link underwater manipulator as a Gymnasium environment.

The arm's dynamics (rigid body, Morison drag and added mass, buoyancy) are
computed in Rust; this package re-exports the native module ``hydroarm._native``.

>>> import hydroarm
>>> plant = hydroarm.Plant(hydroarm.PlantParams(payload_mass=0.5))
>>> plant.rk4_step([0.0, 0.0, 0.0, 0.0], tau=[0.0, 0.0], d=[0.0, 0.0], dt=1e-3).shape
(4,)
"""

# Importing the package registers the Gymnasium environments:
from hydroarm import envs  # noqa: F401
from hydroarm._native import (
    ActionError,
    BusyError,
    ConfigError,
    HydroarmError,
    LengthError,
    Plant,
    PlantParams,
    ResetNeeded,
    StateError,
    ThreadPoolError,
    __version__,
)
from hydroarm.envs import EnvState, TrackingEnv, TrackingVectorEnv
from hydroarm.evaluate import (
    CLASSICAL_BASELINES,
    PAPER_BASELINES,
    EvaluationResult,
    evaluate,
    list_baselines,
)

__all__ = [
    "CLASSICAL_BASELINES",
    "PAPER_BASELINES",
    "ActionError",
    "BusyError",
    "ConfigError",
    "EnvState",
    "EvaluationResult",
    "HydroarmError",
    "LengthError",
    "Plant",
    "PlantParams",
    "ResetNeeded",
    "StateError",
    "ThreadPoolError",
    "TrackingEnv",
    "TrackingVectorEnv",
    "__version__",
    "evaluate",
    "list_baselines",
]
