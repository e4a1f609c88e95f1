"""The paper's Figs 5–10 from our runs, drawn with matplotlib (Agg, no pyplot state).

:func:`write_figures` takes the evaluation results by configuration name and
writes one PNG per figure; a figure whose configurations are missing is
skipped. The observer figures need :data:`OBSERVER_CONFIGS`, the others the
paper's five (:data:`hydroarm.PAPER_BASELINES`).

==============================  ==================================================
file                            content (paper figure)
==============================  ==================================================
``fig5_observer_angle.png``     x̂1 of ESO, FTESO [29], FTESO against θ (Fig. 5)
``fig6_observer_velocity.png``  x̂2 against θ̇ (Fig. 6)
``fig7_tracking.png``           θ of the five configurations and θd (Fig. 7)
``fig8_tracking_error.png``     θd − θ of the five (Fig. 8)
``fig9_precision.png``          mean |θd − θ| of the five, ours and the paper's (Fig. 9)
``fig10_torque.png``            applied torque, unlimited vs limited (Fig. 10)
==============================  ==================================================
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray

from hydroarm.evaluate import PAPER_BASELINES, EvaluationResult
from hydroarm.report import (
    PAPER_LABELS,
    PAPER_PEAK_TORQUE_UNLIMITED,
    PAPER_TABLE4,
    PROPOSED,
)

__all__ = ["FIGURE_FILES", "OBSERVER_CONFIGS", "write_figures"]

OBSERVER_CONFIGS: tuple[str, ...] = ("eso-gftsmc", "fteso-ref29-gftsmc", "fteso-gftsmc")
"""The runs whose observers Figs 5 and 6 compare (the same GFTSMC law, each observer)."""

FIGURE_FILES: tuple[str, ...] = (
    "fig5_observer_angle.png",
    "fig6_observer_velocity.png",
    "fig7_tracking.png",
    "fig8_tracking_error.png",
    "fig9_precision.png",
    "fig10_torque.png",
)
"""Every file :func:`write_figures` writes when all configurations are given."""

DPI = 120

_OBSERVER_LABELS = {
    "eso-gftsmc": "ESO [28]",
    "fteso-ref29-gftsmc": "FTESO [29]",
    "fteso-gftsmc": "FTESO (proposed)",
}
_COLORS = {
    "eso-gftsmc": "tab:orange",
    "fteso-smc": "tab:green",
    "fteso-ftsmc": "tab:purple",
    "fteso-gftsmc-unlimited": "tab:red",
    "fteso-gftsmc": "tab:blue",
    "fteso-ref29-gftsmc": "tab:brown",
}
_MAX_POINTS = 20_000
_ENVELOPE_WINDOW = 0.01  # s


def _label(name: str) -> str:
    label = PAPER_LABELS.get(name, name)
    return f"{label} (proposed)" if name == PROPOSED else label


def _color(name: str) -> str:
    return _COLORS.get(name, "tab:gray")


@dataclass(frozen=True)
class _Style:
    color: str
    ls: str = "-"
    lw: float = 1.0


_Curve = tuple[NDArray[np.float64], NDArray[np.float64], _Style]


def _draw(
    ax: Axes,
    t: NDArray[np.float64],
    y: NDArray[np.float64],
    style: _Style,
    label: str | None = None,
) -> None:
    ax.plot(t, y, color=style.color, ls=style.ls, lw=style.lw, label=label)


def _decimate(
    t: NDArray[np.float64], y: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    step = max(1, len(t) // _MAX_POINTS)
    return t[::step], y[::step]


def _envelope(
    t: NDArray[np.float64], y: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``max |y|`` over consecutive windows of :data:`_ENVELOPE_WINDOW`, at the
    window starts (readable on a log axis, where |y| itself touches zero)."""
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    block = max(1, round(_ENVELOPE_WINDOW / dt))
    n = len(t) // block * block
    if n == 0:
        return t, np.abs(y)
    env = np.abs(y[:n]).reshape(-1, block).max(axis=1)
    # A window exactly at zero (the first sample) cannot be drawn on a log axis.
    tiny = np.finfo(np.float64).tiny
    return t[:n:block], np.maximum(env, tiny)


def _zoom_window(t: NDArray[np.float64]) -> tuple[float, float]:
    """A short window around the first peak of θd = sin t (t = π/2), inside the run."""
    end = float(t[-1])
    centre = math.pi / 2 if end > math.pi / 2 + 0.1 else end / 2
    half = min(0.06, end / 4)
    return centre - half, centre + half


def _inset(
    ax: Axes,
    curves: Sequence[_Curve],
    window: tuple[float, float],
) -> None:
    """A zoomed inset of ``curves`` (t, y, style) over ``window``."""
    inset = ax.inset_axes((0.58, 0.08, 0.38, 0.38))
    lo = math.inf
    hi = -math.inf
    for t, y, style in curves:
        mask = (t >= window[0]) & (t <= window[1])
        if not mask.any():
            continue
        _draw(inset, t[mask], y[mask], style)
        lo = min(lo, float(y[mask].min()))
        hi = max(hi, float(y[mask].max()))
    if not math.isfinite(lo):
        inset.remove()
        return
    pad = max(0.05 * (hi - lo), 1e-12)
    inset.set_xlim(*window)
    inset.set_ylim(lo - pad, hi + pad)
    inset.tick_params(labelsize=7)
    inset.set_title("zoom", fontsize=7)
    ax.indicate_inset_zoom(inset, edgecolor="0.4")


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    return path


def _observer_figure(results: Mapping[str, EvaluationResult], quantity: str, path: Path) -> Path:
    """Fig. 5 (``quantity = "angle"``) or Fig. 6 (``"velocity"``)."""
    est_key, true_key = ("xhat1", "theta") if quantity == "angle" else ("xhat2", "theta_dot")
    unit = "rad" if quantity == "angle" else "rad/s"
    sym = "θ" if quantity == "angle" else "θ̇"
    hat = "x̂1" if quantity == "angle" else "x̂2"
    fig = Figure(figsize=(12, 7.5), layout="constrained")
    axes = fig.subplots(2, 2, sharex="col")
    truth_run = results[OBSERVER_CONFIGS[-1]]
    t = truth_run.traces["t"]
    window = _zoom_window(t)
    for j in range(2):
        top: Axes = axes[0, j]
        bottom: Axes = axes[1, j]
        curves: list[_Curve] = []
        for name in OBSERVER_CONFIGS:
            tr = results[name].traces
            style = _Style(_color(name))
            _draw(top, *_decimate(tr["t"], tr[est_key][:, j]), style, _OBSERVER_LABELS[name])
            curves.append((tr["t"], tr[est_key][:, j], style))
            err = tr[est_key][:, j] - tr[true_key][:, j]
            _draw(bottom, *_envelope(tr["t"], err), style, _OBSERVER_LABELS[name])
        truth_style = _Style("k", "--")
        truth = truth_run.traces[true_key][:, j]
        _draw(top, *_decimate(t, truth), truth_style, f"true {sym}{j + 1} (FTESO run)")
        curves.append((t, truth, truth_style))
        _inset(top, curves, window)
        top.set_title(f"Joint {j + 1} {quantity} observation")
        top.set_ylabel(f"{sym}{j + 1}, {hat} ({unit})")
        top.legend(loc="upper left", fontsize=8)
        top.grid(alpha=0.3)
        bottom.set_yscale("log")
        bottom.set_title(f"Joint {j + 1} {quantity} estimation error")
        bottom.set_ylabel(f"|{hat} − {sym}| ({unit}), max per {_ENVELOPE_WINDOW * 1e3:g} ms")
        bottom.set_xlabel("time t (s)")
        bottom.legend(loc="upper right", fontsize=8)
        bottom.grid(alpha=0.3, which="both")
    fig.suptitle(
        f"{quantity.capitalize()} estimates of the three observers with the GFTSMC law "
        f"(paper Fig. {5 if quantity == 'angle' else 6})"
    )
    return _save(fig, path)


def _tracking_figure(
    results: Mapping[str, EvaluationResult], names: Sequence[str], path: Path
) -> Path:
    """Fig. 7: θ of every configuration and θd."""
    fig = Figure(figsize=(12, 4.8), layout="constrained")
    axes = fig.subplots(1, 2)
    ref = results[names[-1]].traces
    window = _zoom_window(ref["t"])
    for j in range(2):
        ax: Axes = axes[j]
        curves: list[_Curve] = []
        for name in names:
            tr = results[name].traces
            style = _Style(_color(name))
            _draw(ax, *_decimate(tr["t"], tr["theta"][:, j]), style, _label(name))
            curves.append((tr["t"], tr["theta"][:, j], style))
        ref_style = _Style("k", "--")
        _draw(ax, *_decimate(ref["t"], ref["theta_d"][:, j]), ref_style, "θd = sin t")
        curves.append((ref["t"], ref["theta_d"][:, j], ref_style))
        _inset(ax, curves, window)
        ax.set_title(f"Joint {j + 1} angle tracking")
        ax.set_xlabel("time t (s)")
        ax.set_ylabel(f"θ{j + 1} (rad)")
        ax.grid(alpha=0.3)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=6)
    fig.suptitle("Joint angle tracking of θd = sin t (paper Fig. 7)")
    return _save(fig, path)


def _error_figure(
    results: Mapping[str, EvaluationResult], names: Sequence[str], path: Path
) -> Path:
    """Fig. 8: θd − θ, the transient (linear) and the whole run (log envelope)."""
    fig = Figure(figsize=(12, 7.5), layout="constrained")
    axes = fig.subplots(2, 2)
    for j in range(2):
        left: Axes = axes[j, 0]
        right: Axes = axes[j, 1]
        for name in names:
            tr = results[name].traces
            t = tr["t"]
            err = tr["theta_d"][:, j] - tr["theta"][:, j]
            style = _Style(_color(name))
            mask = t <= min(0.5, float(t[-1]))
            _draw(left, t[mask], err[mask], style, _label(name))
            _draw(right, *_envelope(t, err), style, _label(name))
        left.set_title(f"Joint {j + 1} tracking error, first 0.5 s")
        left.set_ylabel(f"e{j + 1} = θd{j + 1} − θ{j + 1} (rad)")
        right.set_yscale("log")
        right.set_title(f"Joint {j + 1} tracking error, whole run")
        right.set_ylabel(f"|e{j + 1}| (rad), max per {_ENVELOPE_WINDOW * 1e3:g} ms")
        for ax in (left, right):
            ax.set_xlabel("time t (s)")
            ax.grid(alpha=0.3, which="both")
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncols=5)
    fig.suptitle("Tracking errors of the five configurations (paper Fig. 8)")
    return _save(fig, path)


def _precision_figure(
    results: Mapping[str, EvaluationResult], names: Sequence[str], path: Path
) -> Path:
    """Fig. 9: mean |θd − θ| (t0 = 0) of each configuration, ours beside the paper's."""
    fig = Figure(figsize=(12, 4.8), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    x = np.arange(len(names))
    width = 0.38
    for j in range(2):
        ax: Axes = axes[j]
        ours = [results[n].metrics(0.0)["tracking_mean_abs"][j] for n in names]
        paper = [PAPER_TABLE4[n][j] if n in PAPER_TABLE4 else math.nan for n in names]
        bars = ax.bar(x - width / 2, ours, width, label="ours", color="tab:blue")
        ax.bar_label(bars, fmt="%.2e", fontsize=7, rotation=90, padding=2)
        pbars = ax.bar(x + width / 2, paper, width, label="paper Table 4", color="tab:gray")
        ax.bar_label(pbars, fmt="%.2e", fontsize=7, rotation=90, padding=2)
        if "fteso-smc" in names:
            k = list(names).index("fteso-smc")
            pbars[k].set_hatch("//")
            pbars[k].set_edgecolor("k")
            if j == 0:
                ax.plot(
                    [k + width / 2],
                    [2.7e-4],
                    marker="v",
                    color="tab:red",
                    ls="none",
                    label="implied by the paper's improvements (2.7e-4)",
                )
        ax.set_yscale("log")
        ax.set_xticks(x, [_label(n).replace(" ", "\n", 1) for n in names])
        ax.tick_params(axis="x", labelsize=7)
        ax.set_title(f"Joint {j + 1}")
        ax.set_xlabel("configuration")
        ax.set_ylabel("mean |θd − θ| over the run (rad)")
        ax.grid(alpha=0.3, axis="y", which="both")
        ax.legend(loc="upper right", fontsize=7)
        ax.margins(y=0.25)
    fig.suptitle(
        "Control precision of the five controllers (paper Fig. 9; hatched: misprinted row)"
    )
    return _save(fig, path)


def _torque_figure(results: Mapping[str, EvaluationResult], path: Path) -> Path:
    """Fig. 10: applied torque with and without the output limiter."""
    limited = results[PROPOSED]
    unlimited = results[f"{PROPOSED}-unlimited"]
    baseline = limited.config["baseline"]
    phi = float(baseline["limiter"]["phi_max"])
    fig = Figure(figsize=(12, 7.5), layout="constrained")
    axes = fig.subplots(2, 2)
    for j in range(2):
        for col, span in enumerate((0.1, None)):
            ax: Axes = axes[j, col]
            for name, run in ((f"{PROPOSED}-unlimited", unlimited), (PROPOSED, limited)):
                t = run.traces["t"]
                tau = run.traces["tau"][:, j]
                style = _Style(_color(name))
                if span is None:
                    _draw(ax, *_decimate(t, tau), style, _label(name))
                else:
                    mask = t <= span
                    _draw(ax, t[mask], tau[mask], style, _label(name))
            if span is not None:  # the whole-run panels are zoomed well inside ±φ
                ax.axhline(phi, color="k", ls=":", lw=1.0, label=f"±φ = {phi:g} N·m")
                ax.axhline(-phi, color="k", ls=":", lw=1.0)
            if j == 0 and span is not None:
                ax.axhline(
                    PAPER_PEAK_TORQUE_UNLIMITED,
                    color="tab:gray",
                    ls="--",
                    lw=1.0,
                    label=f"paper's unlimited peak {PAPER_PEAK_TORQUE_UNLIMITED} N·m",
                )
            if span is None:
                steady = np.abs(limited.traces["tau"][:, j][limited.traces["t"] >= 0.1])
                top = 1.3 * float(steady.max()) if steady.size else phi
                ax.set_ylim(-top, top)
                ax.set_title(f"Joint {j + 1} control input, whole run (clipped at ±{top:.1f})")
            else:
                ax.set_title(f"Joint {j + 1} control input, first {span:g} s")
            ax.set_xlabel("time t (s)")
            ax.set_ylabel(f"τ{j + 1} (N·m)")
            ax.grid(alpha=0.3)
            ax.legend(loc="upper right", fontsize=7)
    fig.suptitle("Applied torque with and without the output limiter (paper Fig. 10)")
    return _save(fig, path)


def write_figures(results: Mapping[str, EvaluationResult], directory: str | Path) -> list[Path]:
    """Writes the PNG figures of :data:`FIGURE_FILES` whose runs are in ``results``
    into ``directory`` (created if needed); returns the paths written."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    if all(n in results for n in OBSERVER_CONFIGS):
        written.append(_observer_figure(results, "angle", out / FIGURE_FILES[0]))
        written.append(_observer_figure(results, "velocity", out / FIGURE_FILES[1]))
    names = [n for n in PAPER_BASELINES if n in results]
    if names:
        written.append(_tracking_figure(results, names, out / FIGURE_FILES[2]))
        written.append(_error_figure(results, names, out / FIGURE_FILES[3]))
        written.append(_precision_figure(results, names, out / FIGURE_FILES[4]))
    if PROPOSED in results and f"{PROPOSED}-unlimited" in results:
        written.append(_torque_figure(results, out / FIGURE_FILES[5]))
    return written
