"""The paper reproduction table: our metrics of the five configurations beside
the paper's Table 4.

:func:`run_reproduction` runs the configurations and :func:`build_reproduction`
turns their results into a :class:`Reproduction` (plain data); :func:`format_reproduction`
prints it as fixed-width text (the ``hydroarm evaluate`` table, also what the
README quotes) and :func:`reproduction_to_json` gives every metric as JSON-ready data;
:func:`largest_metric_difference` compares two such outputs (two builds of the kernel, say).

>>> from hydroarm.report import run_reproduction, format_reproduction
>>> rep, results = run_reproduction(["fteso-gftsmc"], duration=0.5)
>>> rep.rows[0].name
'fteso-gftsmc'
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hydroarm._native import Plant, PlantParams
from hydroarm.evaluate import PAPER_BASELINES, EvaluationResult, evaluate

__all__ = [
    "MISPRINT_NOTE",
    "PAPER_IMPROVEMENT_PERCENT",
    "PAPER_LABELS",
    "PAPER_PEAK_TORQUE_UNLIMITED",
    "PAPER_TABLE4",
    "PROPOSED",
    "ConfigRow",
    "Improvement",
    "Reproduction",
    "build_reproduction",
    "format_table",
    "format_reproduction",
    "improvement_percent",
    "largest_metric_difference",
    "paper_initial_torque",
    "reproduction_to_json",
    "run_reproduction",
]

PROPOSED = "fteso-gftsmc"
"""The paper's proposed configuration, the reference of the improvement percentages."""

PAPER_LABELS: dict[str, str] = {
    "eso-gftsmc": "ESO-GFTSMC",
    "fteso-smc": "FTESO-SMC",
    "fteso-ftsmc": "FTESO-FTSMC",
    "fteso-gftsmc-unlimited": "Unlimited FTESO-GFTSMC",
    "fteso-gftsmc": "FTESO-GFTSMC",
    "fteso-ref29-gftsmc": "FTESO[29]-GFTSMC",
}
"""The paper's name of each configuration."""

PAPER_TABLE4: dict[str, tuple[float, float]] = {
    "eso-gftsmc": (7.98e-4, 1.6e-3),
    "fteso-smc": (2.7e-3, 3e-3),
    "fteso-ftsmc": (2.18e-4, 2.67e-4),
    "fteso-gftsmc-unlimited": (1.74e-4, 2.25e-4),
    "fteso-gftsmc": (1.87e-4, 2.31e-4),
}
"""The paper's Table 4, "tracking error" (rad) of joints 1 and 2, as printed
(the FTESO-SMC row is misprinted, see :data:`MISPRINT_NOTE`)."""

PAPER_MISPRINTED = frozenset({"fteso-smc"})
"""The rows of :data:`PAPER_TABLE4` the note flags."""

PAPER_IMPROVEMENT_PERCENT: dict[str, float] = {
    "eso-gftsmc": 76.57,
    "fteso-smc": 30.74,
    "fteso-ftsmc": 14.22,
}
"""The improvements of FTESO-GFTSMC the paper's conclusion states (%)."""

PAPER_PEAK_TORQUE_UNLIMITED = 98.4581
"""The paper's initial torque peak of the unlimited FTESO-GFTSMC (N m, joint 1)."""

MISPRINT_NOTE = (
    "The paper's conclusion states improvements of 76.57 %, 30.74 % and 14.22 % of "
    "FTESO-GFTSMC over ESO-GFTSMC, FTESO-SMC and FTESO-FTSMC; these hold for joint 1 "
    "only if FTESO-SMC is 2.7e-4, so the FTESO-SMC row of Table 4 (2.7e-3 / 3e-3) "
    "is misprinted by a factor of 10."
)
"""docs/model.md §13's note on the FTESO-SMC row of Table 4."""

_MEASURE_NOTE = (
    "Table 4 does not define its 'tracking error'; the measure that matches its "
    "magnitudes is the mean |θd − θ| over the whole run (t0 = 0) at dt_ctrl = 1e-4 s."
)

# Plant variations that docs/model.md §13 names as reaching the paper's peak torque.
_PEAK_VARIATIONS: tuple[tuple[str, dict[str, float]], ...] = (
    ("Cm = 1.66", {"cm": 1.66}),
    ("a 0.6 kg payload", {"payload_mass": 0.6}),
)


def improvement_percent(other: float, proposed: float) -> float:
    """The paper's improvement measure ``100 (other − proposed) / other`` (%)."""
    return 100.0 * (other - proposed) / other


def paper_initial_torque(
    law_params: Mapping[str, Any], nominal: PlantParams | Mapping[str, Any]
) -> NDArray[np.float64]:
    """The GFTSMC (or SMC) torque ``τw`` at ``t = 0`` of the paper scenario (N m).

    From rest with ``θd = sin t``: ``e = 0``, ``ė = θ̇d(0) = 1`` (every observer
    estimate starts at 0, so ``x̂̇1 = 0``), hence ``S = 1`` and docs/model.md §10.1
    gives ``τw = Mw(0) (K1 + ε tanh ψ + ϖ)``; without the limiter this is the
    run's torque peak.
    """
    params = nominal if isinstance(nominal, PlantParams) else PlantParams(**nominal)
    k1 = np.asarray(law_params["k1"], dtype=np.float64)
    gain = k1 + law_params["epsilon"] * math.tanh(law_params["psi"]) + law_params["varpi"]
    out: NDArray[np.float64] = Plant(params).mass_matrix([0.0, 0.0]) @ gain
    return out


@dataclass(frozen=True)
class ConfigRow:
    """One configuration's figures in the reproduction table (each pair is joints 1, 2)."""

    name: str
    label: str
    mean_abs: tuple[float, float]
    """Mean ``|θd − θ|`` over the whole run (t0 = 0), Table 4's measure (rad)."""
    paper: tuple[float, float] | None
    """The paper's Table 4 value, if the paper has this configuration."""
    steady_rms: tuple[float, float]
    """RMS of ``θd − θ`` for ``t ≥ t0_steady`` (rad)."""
    observer_rms: dict[str, tuple[float, float]]
    """RMS for ``t ≥ t0_steady`` of ``x̂1 − θ`` (rad), ``x̂2 − θ̇`` (rad/s) and
    ``x̂3 − x3`` (rad/s²), keyed ``angle``, ``velocity``, ``disturbance``."""
    peak_torque: tuple[float, float]
    """Peak ``|τ|`` of the applied torque (N m)."""
    rms_torque: tuple[float, float]
    """RMS of the applied torque (N m)."""
    phi_max: float | None
    """The limiter's bound φ (N m), or ``None`` if the limiter is off."""
    elapsed: float
    """Wall time of the native simulation (s)."""
    diverged: bool
    metrics: dict[str, list[float]]
    """Every metric for t0 = 0."""
    metrics_steady: dict[str, list[float]]
    """Every metric for t0 = t0_steady."""

    @property
    def ratio(self) -> tuple[float, float] | None:
        """Ours / paper of the mean ``|e|``, per joint."""
        if self.paper is None:
            return None
        return (self.mean_abs[0] / self.paper[0], self.mean_abs[1] / self.paper[1])


@dataclass(frozen=True)
class Improvement:
    """The improvement (%) of the proposed configuration over ``other``."""

    other: str
    ours: tuple[float, float]
    paper_stated: float | None
    """The paper conclusion's figure (joint 1)."""
    paper_table: tuple[float, float] | None
    """The same measure computed from Table 4 as printed."""


@dataclass(frozen=True)
class Reproduction:
    """The reproduction table's data."""

    rows: list[ConfigRow]
    duration: float
    dt_ctrl: float
    t0_steady: float
    improvements: list[Improvement] = field(default_factory=list)
    initial_torque: tuple[float, float] | None = None
    """Closed form of the unlimited GFTSMC's t = 0 torque (:func:`paper_initial_torque`)."""
    initial_torque_variations: dict[str, tuple[float, float]] = field(default_factory=dict)
    """The same with the plant variations that docs/model.md §13 names."""

    def row(self, name: str) -> ConfigRow:
        """The row of configuration ``name``."""
        for row in self.rows:
            if row.name == name:
                return row
        raise KeyError(name)

    @property
    def has_steady(self) -> bool:
        """Whether the run reaches ``t0_steady`` (else the steady figures are empty)."""
        return self.duration >= self.t0_steady


def _pair(values: Sequence[float] | NDArray[np.float64]) -> tuple[float, float]:
    return (float(values[0]), float(values[1]))


def _row(name: str, result: EvaluationResult, t0_steady: float) -> ConfigRow:
    m0 = result.metrics(0.0)
    ms = result.metrics(t0_steady)
    baseline = result.config["baseline"]
    phi = float(baseline["limiter"]["phi_max"]) if baseline["limited"] else None
    paper = PAPER_TABLE4.get(name)
    return ConfigRow(
        name=name,
        label=PAPER_LABELS.get(name, name),
        mean_abs=_pair(m0["tracking_mean_abs"]),
        paper=paper,
        steady_rms=_pair(ms["tracking_rms"]),
        observer_rms={
            "angle": _pair(ms["observer_angle_rms"]),
            "velocity": _pair(ms["observer_velocity_rms"]),
            "disturbance": _pair(ms["observer_disturbance_rms"]),
        },
        peak_torque=_pair(m0["peak_torque"]),
        rms_torque=_pair(m0["rms_torque"]),
        phi_max=phi,
        elapsed=result.elapsed,
        diverged=result.diverged,
        metrics=m0,
        metrics_steady=ms,
    )


def build_reproduction(
    results: Mapping[str, EvaluationResult],
    t0_steady: float = 2.0,
) -> Reproduction:
    """The reproduction table of ``results`` (name → its evaluation), in their order."""
    if not results:
        raise ValueError("build_reproduction needs at least one result")
    rows = [_row(name, result, t0_steady) for name, result in results.items()]
    first = next(iter(results.values())).config
    names = [row.name for row in rows]
    improvements: list[Improvement] = []
    if PROPOSED in names:
        proposed = rows[names.index(PROPOSED)]
        for row in rows:
            if row.name == PROPOSED or row.name == f"{PROPOSED}-unlimited":
                continue
            table: tuple[float, float] | None = None
            if row.paper is not None and proposed.paper is not None:
                table = (
                    improvement_percent(row.paper[0], proposed.paper[0]),
                    improvement_percent(row.paper[1], proposed.paper[1]),
                )
            improvements.append(
                Improvement(
                    other=row.name,
                    ours=(
                        improvement_percent(row.mean_abs[0], proposed.mean_abs[0]),
                        improvement_percent(row.mean_abs[1], proposed.mean_abs[1]),
                    ),
                    paper_stated=PAPER_IMPROVEMENT_PERCENT.get(row.name),
                    paper_table=table,
                )
            )
    initial: tuple[float, float] | None = None
    variations: dict[str, tuple[float, float]] = {}
    unlimited = f"{PROPOSED}-unlimited"
    if unlimited in results:
        baseline = results[unlimited].config["baseline"]
        nominal = dict(baseline["nominal"])
        initial = _pair(paper_initial_torque(baseline["law_params"], nominal))
        for label, patch in _PEAK_VARIATIONS:
            torque = paper_initial_torque(baseline["law_params"], {**nominal, **patch})
            variations[label] = _pair(torque)
    return Reproduction(
        rows=rows,
        duration=float(first["duration"]),
        dt_ctrl=float(first["dt_ctrl"]),
        t0_steady=t0_steady,
        improvements=improvements,
        initial_torque=initial,
        initial_torque_variations=variations,
    )


def run_reproduction(
    configs: Sequence[str] = PAPER_BASELINES,
    *,
    duration: float = 20.0,
    dt_ctrl: float = 1e-4,
    t0_steady: float = 2.0,
    extra: Sequence[str] = (),
) -> tuple[Reproduction, dict[str, EvaluationResult]]:
    """Runs ``configs`` on the paper scenario and builds their table.

    ``extra`` names configurations run as well (e.g. for the figures) but left
    out of the table. Returns the table and every run's result.
    """
    results: dict[str, EvaluationResult] = {}
    for name in [*configs, *extra]:
        if name not in results:
            results[name] = evaluate(name, duration=duration, dt_ctrl=dt_ctrl)
    table = {name: results[name] for name in configs}
    return build_reproduction(table, t0_steady), results


# ---------------------------------------------------------------- formatting


def _sci(value: float) -> str:
    """``1e-4`` rather than ``0.0001``; plain ``%g`` from 1e-3 up."""
    if value == 0.0 or abs(value) >= 1e-3:
        return f"{value:g}"
    mantissa, exponent = f"{value:e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"


def _e(value: float) -> str:
    return f"{value:.2e}" if math.isfinite(value) else str(value)


def format_table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """Fixed-width columns: the first left-aligned, the others right-aligned."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]

    def line(cells: Sequence[str]) -> str:
        parts = [cells[0].ljust(widths[0])]
        parts += [c.rjust(w) for c, w in zip(cells[1:], widths[1:], strict=True)]
        return "  ".join(parts).rstrip()

    return [line(headers), line(["-" * w for w in widths]), *(line(r) for r in rows)]


def _wrap(text: str, width: int = 88, indent: str = "") -> list[str]:
    lines: list[str] = []
    current = indent
    for word in text.split():
        if len(current) + len(word) + 1 > width and current.strip():
            lines.append(current.rstrip())
            current = indent
        current += word + " "
    if current.strip():
        lines.append(current.rstrip())
    return lines


def format_reproduction(rep: Reproduction) -> str:
    """The reproduction table as fixed-width plain text."""
    out: list[str] = [
        f"Paper scenario: θd = [sin t, sin t] rad, d = [sin 0.2πt, sin 0.4πt] N·m, from rest; "
        f"{rep.duration:g} s at dt_ctrl = {_sci(rep.dt_ctrl)} s.",
        "",
        "1. Tracking error, mean |θd − θ| over the whole run (t0 = 0), rad, vs the paper's Table 4",
        "",
    ]
    rows = []
    for row in rep.rows:
        mark = "*" if row.name in PAPER_MISPRINTED else ""
        ratio = row.ratio
        paper = row.paper
        rows.append(
            [
                row.name + (" (diverged)" if row.diverged else ""),
                _e(row.mean_abs[0]),
                _e(paper[0]) + mark if paper else "-",
                f"{ratio[0]:.2f}" if ratio else "-",
                _e(row.mean_abs[1]),
                _e(paper[1]) + mark if paper else "-",
                f"{ratio[1]:.2f}" if ratio else "-",
            ]
        )
    out += format_table(
        [
            "configuration",
            "ours j1",
            "paper j1",
            "ours/paper",
            "ours j2",
            "paper j2",
            "ours/paper",
        ],
        rows,
    )
    out.append("")
    out += _wrap(_MEASURE_NOTE)
    if any(row.name in PAPER_MISPRINTED for row in rep.rows):
        out += _wrap("* " + MISPRINT_NOTE)
        if "fteso-smc" in [row.name for row in rep.rows]:
            ours = rep.row("fteso-smc").mean_abs[0]
            implied = PAPER_TABLE4["fteso-smc"][0] / 10
            out += _wrap(
                f"Against the implied {_sci(implied)}, ours/paper for fteso-smc joint 1 "
                f"is {ours / implied:.2f}.",
                indent="  ",
            )

    if rep.improvements:
        out += [
            "",
            f"2. Improvement of {PROPOSED} in mean |e|, 100 (other − proposed) / other, %",
            "",
        ]
        rows = []
        for imp in rep.improvements:
            table = imp.paper_table
            rows.append(
                [
                    imp.other,
                    f"{imp.ours[0]:.2f}",
                    f"{imp.ours[1]:.2f}",
                    f"{imp.paper_stated:.2f}" if imp.paper_stated is not None else "-",
                    f"{table[0]:.2f}" if table else "-",
                    f"{table[1]:.2f}" if table else "-",
                ]
            )
        out += format_table(
            [
                "over",
                "ours j1",
                "ours j2",
                "paper stated",
                "paper Table 4 j1",
                "paper Table 4 j2",
            ],
            rows,
        )
        out.append("")
        out += _wrap(
            "'paper stated' is the conclusion's figure; 'paper Table 4' is the same measure "
            "computed from Table 4 as printed."
        )

    t0 = f"t ≥ {rep.t0_steady:g} s"
    out += ["", f"3. Steady state ({t0}): RMS of the tracking and observer errors", ""]
    if rep.has_steady:
        rows = []
        for row in rep.rows:
            obs = row.observer_rms
            rows.append(
                [
                    row.name,
                    _e(row.steady_rms[0]),
                    _e(row.steady_rms[1]),
                    _e(obs["angle"][0]),
                    _e(obs["angle"][1]),
                    _e(obs["velocity"][0]),
                    _e(obs["velocity"][1]),
                    _e(obs["disturbance"][0]),
                    _e(obs["disturbance"][1]),
                ]
            )
        out += format_table(
            [
                "configuration",
                "e j1",
                "e j2",
                "angle j1",
                "angle j2",
                "vel. j1",
                "vel. j2",
                "dist. j1",
                "dist. j2",
            ],
            rows,
        )
        out.append("")
        out += _wrap(
            "e = θd − θ (rad); observer errors: angle x̂1 − θ (rad), vel. x̂2 − θ̇ "
            "(rad/s), dist. x̂3 − x3 (rad/s²)."
        )
    else:
        out.append(f"(not available: the run ends at {rep.duration:g} s)")

    out += ["", "4. Torque (applied, after the limiter) and run time", ""]
    rows = []
    for row in rep.rows:
        paper_peak = "-"
        if row.name == f"{PROPOSED}-unlimited":
            paper_peak = f"{PAPER_PEAK_TORQUE_UNLIMITED:.4f}"
        rows.append(
            [
                row.name,
                "off" if row.phi_max is None else f"φ = {row.phi_max:g}",
                f"{row.peak_torque[0]:.2f}",
                f"{row.peak_torque[1]:.2f}",
                paper_peak,
                f"{row.rms_torque[0]:.2f}",
                f"{row.rms_torque[1]:.2f}",
                f"{row.elapsed:.3f}",
            ]
        )
    out += format_table(
        [
            "configuration",
            "limiter",
            "peak |τ| j1",
            "peak |τ| j2",
            "paper peak",
            "RMS τ j1",
            "RMS τ j2",
            "sim time s",
        ],
        rows,
    )
    out.append("")
    out += _wrap(
        f"Torques in N·m; 'sim time' is the wall time of the native run "
        f"({rep.duration / rep.dt_ctrl:,.0f} control ticks)."
    )
    if rep.initial_torque is not None:
        tau = rep.initial_torque
        variations = ", ".join(
            f"{label} gives {torque[0]:.2f}"
            for label, torque in rep.initial_torque_variations.items()
        )
        out.append("")
        out += _wrap(
            f"Unlimited peak: at t = 0 (θ = θd = 0, θ̇d = 1, x̂ = 0) S = 1, so "
            f"τw = Mw(0) (K1 + ε tanh ψ + ϖ) = [{tau[0]:.2f}, {tau[1]:.2f}] N·m with the "
            f"defaults: the analytic t = 0 peak. The paper's {PAPER_PEAK_TORQUE_UNLIMITED} N·m "
            f"would need a heavier effective arm ({variations} N·m on joint 1): its unstated "
            "coefficients differ from these defaults, which are not tuned to hit it."
        )
    return "\n".join(out)


# ---------------------------------------------------------------------- JSON


def _finite(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None`` (strict JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def reproduction_to_json(rep: Reproduction) -> dict[str, Any]:
    """Every metric of every configuration (t0 = 0 and t0 = t0_steady), the
    timings, the derived table figures and the paper's values, JSON-ready."""
    configs: dict[str, Any] = {}
    for row in rep.rows:
        configs[row.name] = {
            "label": row.label,
            "elapsed": row.elapsed,
            "diverged": row.diverged,
            "phi_max": row.phi_max,
            "metrics": {f"t0={0.0:g}": row.metrics, f"t0={rep.t0_steady:g}": row.metrics_steady},
            "paper_table4": list(row.paper) if row.paper else None,
            "ratio_to_paper": list(row.ratio) if row.ratio else None,
        }
    out: dict[str, Any] = _finite(
        {
            "scenario": "paper",
            "duration": rep.duration,
            "dt_ctrl": rep.dt_ctrl,
            "t0_steady": rep.t0_steady,
            "configs": configs,
            "improvements": {
                imp.other: {
                    "ours": list(imp.ours),
                    "paper_stated": imp.paper_stated,
                    "paper_table4": list(imp.paper_table) if imp.paper_table else None,
                }
                for imp in rep.improvements
            },
            "initial_torque_unlimited": (
                list(rep.initial_torque) if rep.initial_torque is not None else None
            ),
            "initial_torque_variations": {
                k: list(v) for k, v in rep.initial_torque_variations.items()
            },
            "paper": {
                "table4": {k: list(v) for k, v in PAPER_TABLE4.items()},
                "improvement_percent": PAPER_IMPROVEMENT_PERCENT,
                "peak_torque_unlimited": PAPER_PEAK_TORQUE_UNLIMITED,
                "misprint_note": MISPRINT_NOTE,
            },
        }
    )
    return out


def _numbers(value: Any, path: str) -> dict[str, float]:
    """Every number under ``value``, by its path (``a/b[0]``)."""
    if isinstance(value, Mapping):
        out: dict[str, float] = {}
        for key, item in value.items():
            out.update(_numbers(item, f"{path}/{key}" if path else str(key)))
        return out
    if isinstance(value, list):
        out = {}
        for k, item in enumerate(value):
            out.update(_numbers(item, f"{path}[{k}]"))
        return out
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return {path: float(value)}
    return {}


def largest_metric_difference(
    old: Mapping[str, Any], new: Mapping[str, Any]
) -> tuple[float, str | None]:
    """The largest relative difference ``|new - old| / |old|`` between the
    metrics of two :func:`reproduction_to_json` outputs, and the metric's path
    (``None`` if all agree exactly); over the configurations both hold, wall
    times left out. A metric one of them lacks, or that is 0 in ``old`` only,
    counts as infinitely different."""
    shared = [name for name in old["configs"] if name in new["configs"]]
    a = _numbers({name: old["configs"][name]["metrics"] for name in shared}, "")
    b = _numbers({name: new["configs"][name]["metrics"] for name in shared}, "")
    worst, where = 0.0, None
    for path in sorted(a.keys() | b.keys()):
        x, y = a.get(path), b.get(path)
        if x == y:
            continue
        if x is None or y is None or x == 0.0:
            difference = math.inf
        else:
            difference = abs(y - x) / abs(x)
        if difference > worst:
            worst, where = difference, path
    return worst, where
