"""Closed-loop evaluation of the paper's controllers: :func:`evaluate`.

The simulation runs in native code (the same control tick every environment
runs); this module only assembles the configuration and wraps the result.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from hydroarm import _native
from hydroarm._native import PlantParams
from hydroarm.envs.common import METRIC_NAMES
from hydroarm.envs.config import to_native_json

__all__ = [
    "CLASSICAL_BASELINES",
    "METRIC_NAMES",
    "PAPER_BASELINES",
    "EvaluationResult",
    "evaluate",
    "list_baselines",
    "scenario_config",
    "to_json",
]

PAPER_BASELINES: tuple[str, ...] = (
    "eso-gftsmc",
    "fteso-smc",
    "fteso-ftsmc",
    "fteso-gftsmc-unlimited",
    "fteso-gftsmc",
)
"""The five configurations compared in the paper, in its order."""

CLASSICAL_BASELINES: tuple[str, ...] = (
    "fteso-pd",
    "fteso-pid",
    "fteso-ctc",
    "none-pd",
    "none-pid",
    "none-ctc",
)
"""The classical PD, PID and computed-torque baselines, with the FTESO's
disturbance compensation and without a disturbance observer (docs/model.md
§10.5–§10.9)."""

# The keyword options that configure the baseline itself.
_BASELINE_OPTIONS = ("observer_params", "law_params", "classical_params", "limiter", "velocity")


def list_baselines() -> list[str]:
    """Every baseline name: the paper's five, then every other
    ``<observer>-<law>[-unlimited]`` combination (observers ``eso``,
    ``fteso-ref29``, ``fteso``, ``none``; laws ``gftsmc``, ``smc``, ``ftsmc``,
    ``pd``, ``pid``, ``ctc``)."""
    return _native.list_baselines()


def scenario_config(scenario: str | Mapping[str, Any]) -> dict[str, Any]:
    """The scenario (reference + disturbance + current) as the scenario crate
    serialises it.

    ``"paper"`` is ``θd = sin t`` with the paper's disturbance in still water;
    a mapping is taken as it is (``{"reference": {"kind": ...},
    "disturbance": {...}, "current": {...}}``, each part optional).
    """
    if isinstance(scenario, str):
        if scenario != "paper":
            raise _native.ConfigError(
                f"invalid config `scenario` = {scenario!r}: must be 'paper' or a mapping"
            )
        return {"reference": {"kind": "paper"}, "disturbance": {"kind": "paper"}}
    return dict(scenario)


def _params_dict(params: PlantParams | Mapping[str, Any] | None) -> dict[str, Any] | None:
    if params is None:
        return None
    if isinstance(params, PlantParams):
        return params.to_dict()
    # Validate a mapping by building PlantParams from it (names the bad field).
    return PlantParams(**params).to_dict()


class EvaluationResult:
    """The traces and metrics of one closed-loop run.

    ``traces`` maps ``t`` (shape ``(n,)``) and ``theta, theta_dot, theta_d,
    theta_d_dot, theta_d_ddot, xhat1, xhat2, xhat3, x3, d, tau_w, tau,
    current`` (shape ``(n, 2)``; ``current`` is the water's velocity ``[u_x,
    u_y]`` in m/s) to float64 arrays, one row per control tick, ``t = T``
    included.
    """

    def __init__(self, baseline: str, native: _native.Evaluation) -> None:
        self.baseline = baseline
        self._native = native
        self.traces: dict[str, NDArray[np.float64]] = native.traces()

    def metrics(self, t0: float = 0.0) -> dict[str, list[float]]:
        """The metrics over ``t >= t0``: each value a list ``[joint 1, joint 2]``
        (:data:`METRIC_NAMES`); the recovery time covers the impulses with onset
        at ``t >= t0``."""
        out: dict[str, Any] = self._native.metrics(t0)
        out.pop("samples")
        return out

    @property
    def diverged(self) -> bool:
        """Whether the run stopped early because its state stopped being finite."""
        return self._native.diverged

    @property
    def elapsed(self) -> float:
        """Wall time of the native simulation (s)."""
        return self._native.elapsed

    @property
    def config(self) -> dict[str, Any]:
        """The resolved configuration of the run."""
        out: dict[str, Any] = json.loads(self._native.config)
        return out

    def __repr__(self) -> str:
        n = len(self.traces["t"])
        return f"EvaluationResult({self.baseline!r}, {n} samples, diverged={self.diverged})"


def evaluate(
    config: str = "fteso-gftsmc",
    scenario: str | Mapping[str, Any] = "paper",
    dt_ctrl: float = 1e-4,
    duration: float = 20.0,
    seed: int = 0,
    plant: PlantParams | Mapping[str, Any] | None = None,
    nominal: PlantParams | Mapping[str, Any] | None = None,
    *,
    ou_generator: Literal["chacha8", "splitmix"] | None = None,
    sensor_noise: float = 0.0,
    sensor_noise_generator: Literal["chacha8", "splitmix"] | None = None,
    n_sub: int = 1,
    initial_state: Sequence[float] | None = None,
    continuous_disturbance: bool = False,
    current: Mapping[str, Any] | None = None,
    recovery: Mapping[str, Any] | None = None,
    controller: Mapping[str, Any] | None = None,
    **options: Any,
) -> EvaluationResult:
    """Runs the baseline ``config`` closed loop and records every control tick.

    Args:
        config: a name from :func:`list_baselines`, e.g. ``"fteso-gftsmc"``.
        scenario: ``"paper"`` or a scenario mapping (see :func:`scenario_config`).
        ou_generator: the generator of every Ornstein–Uhlenbeck term of the
            scenario's disturbance and current, ``"splitmix"`` or
            ``"chacha8"`` (docs/model.md §8); default: each term's own
            ``generator``.
        dt_ctrl: control period (s); the paper's rate is 1e-4.
        duration: length of the run (s).
        seed: seed of the scenario's random draws and of the sensor noise.
        plant: the true plant (default: the paper's).
        nominal: the controller's model (default: the paper's plant); a
            different one is model mismatch.
        sensor_noise: standard deviation of the noise on the measured angles (rad).
        sensor_noise_generator: the generator of its Gaussian draws,
            ``"splitmix"`` (a splitmix64 state seeded from the seed's
            stream) or ``"chacha8"`` (from that stream); default: the native
            configuration's, ``"splitmix"`` (docs/model.md §8).
        n_sub: RK4 steps of the plant per control period.
        initial_state: ``[θ1, θ2, θ̇1, θ̇2]`` at ``t = 0`` (default zeros).
        continuous_disturbance: evaluate the disturbance at the RK4 stage times
            instead of holding it over each control period (smooth
            disturbances only: none, paper, sines, bias).
        current: the ocean current, a generator tagged by ``"kind"``
            (``"none"``, ``"constant"``, ``"sines"``, ``"ornstein_uhlenbeck"``,
            ``"sum"``; docs/model.md §4.3), drawn from ``seed``; it replaces the
            scenario mapping's ``"current"``. Default: the scenario's (still
            water for ``"paper"``).
        recovery: when an impulse of the disturbance counts as recovered from,
            ``{"tolerance": rad, "hold": s}`` (default 2e-3 rad for 0.5 s; see
            docs/model.md §13); missing fields keep their defaults.
        controller: per-joint values of the baseline's parameters by key
            (``"law.k1"``, ``"observer.k3"``, ``"limiter.mu"``, ...;
            docs/model.md §12.1), each a number or a pair (joint 1, joint 2),
            over those of the options: what an environment's
            ``reset(options={"controller": ...})`` sets, so that the run
            steps as an environment with these values does.
        **options: baseline options: ``velocity`` (``"xhat1_dot"`` or
            ``"xhat2"``), ``observer_params``, ``law_params`` (the sliding-mode
            laws'), ``classical_params`` (``{"pd": {"kp", "kd"}, "pid": {"kp",
            "ki", "kd", "integral_limit"}, "ctc": {"kp", "kd"}}``, each a pair
            per joint), ``limiter`` (mappings of their fields, merged into the
            defaults).

    Raises:
        ConfigError: an unknown name or option, or an invalid value; the
            message names it.
    """
    unknown = sorted(set(options) - set(_BASELINE_OPTIONS))
    if unknown:
        raise _native.ConfigError(
            f"unknown option {unknown[0]!r}; expected one of {', '.join(_BASELINE_OPTIONS)}"
        )
    scenario_patch = scenario_config(scenario)
    if current is not None:
        scenario_patch["current"] = dict(current)
    patch: dict[str, Any] = {
        "scenario": scenario_patch,
        "dt_ctrl": dt_ctrl,
        "duration": duration,
        "seed": seed,
        "sensor_noise": sensor_noise,
        "n_sub": n_sub,
        "continuous_disturbance": continuous_disturbance,
    }
    if ou_generator is not None:
        patch["ou_generator"] = ou_generator
    if sensor_noise_generator is not None:
        patch["sensor_noise_generator"] = sensor_noise_generator
    if initial_state is not None:
        patch["initial_state"] = [float(v) for v in initial_state]
    if recovery is not None:
        patch["recovery"] = dict(recovery)
    if controller is not None:
        patch["controller"] = {
            str(key): [float(x) for x in np.broadcast_to(np.asarray(v, dtype=np.float64), (2,))]
            for key, v in controller.items()
        }
    baseline: dict[str, Any] = dict(options)
    if (p := _params_dict(plant)) is not None:
        patch["plant"] = p
    if (n := _params_dict(nominal)) is not None:
        baseline["nominal"] = n
    if baseline:
        patch["baseline"] = baseline
    return EvaluationResult(config, _native.evaluate(config, to_native_json(patch)))


to_json = to_native_json
"""``config`` as JSON for the native layer: :func:`hydroarm.envs.to_native_json`."""
