"""The ``hydroarm`` command line.

Each subcommand is declared by one ``_add_<name>(subparsers)`` function that
builds its parser and sets ``run`` to the function executing it
(``run(args) -> exit code``); listing that function in ``_COMMANDS`` is all a
new subcommand needs.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hydroarm import PAPER_BASELINES, HydroarmError, Plant, PlantParams, __version__, list_baselines

_Subparsers = Any  # argparse's private _SubParsersAction


@dataclass(frozen=True)
class OpenLoopRun:
    """Outcome of :func:`simulate_open_loop`."""

    final_state: NDArray[np.float64]
    """``[theta1, theta2, theta_dot1, theta_dot2]`` at the end (rad, rad/s)."""
    peak_rate: NDArray[np.float64]
    """``max |theta_dot_i|`` over the run, per joint (rad/s)."""
    steps: int
    """Number of RK4 steps taken."""


def paper_disturbance(t: float) -> NDArray[np.float64]:
    """The paper scenario's disturbance ``d_w(t) = [sin(0.2 pi t), sin(0.4 pi t)]`` (N m)."""
    return np.array([math.sin(0.2 * math.pi * t), math.sin(0.4 * math.pi * t)])


def simulate_open_loop(plant: Plant, duration: float, dt: float) -> OpenLoopRun:
    """Integrates ``plant`` from the zero state with ``tau = 0`` and the paper
    disturbance held over each step, for ``round(duration / dt)`` RK4 steps."""
    steps = round(duration / dt)
    state = np.zeros(4)
    tau = np.zeros(2)
    peak = np.zeros(2)
    for k in range(steps):
        state = plant.rk4_step(state, tau, paper_disturbance(k * dt), dt)
        np.maximum(peak, np.abs(state[2:]), out=peak)
    return OpenLoopRun(final_state=state, peak_rate=peak, steps=steps)


def _positive_float(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text}")
    return value


def _non_negative_float(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"must be finite and >= 0, got {text}")
    return value


def _evaluate_json(text: str) -> tuple[Path, dict[str, Any]]:
    """An earlier ``hydroarm evaluate --json`` output, read and checked when
    the arguments are parsed, so that a bad file is refused before the run."""
    path = Path(text)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise argparse.ArgumentTypeError(f"cannot read {path}: {err}") from err
    configs = data.get("configs") if isinstance(data, dict) else None
    if not isinstance(configs, dict) or not all(
        isinstance(c, dict) and isinstance(c.get("metrics"), dict) for c in configs.values()
    ):
        raise argparse.ArgumentTypeError(
            f"{path} is not a `hydroarm evaluate --json` output "
            "(a 'configs' mapping of configurations with their 'metrics')"
        )
    return path, data


def _vector(values: NDArray[np.float64]) -> str:
    return "[" + ", ".join(f"{v:+.6f}" for v in values) + "]"


def _add_simulate(subparsers: _Subparsers) -> None:
    parser = subparsers.add_parser(
        "simulate",
        help="integrate the paper scenario open loop",
        description=(
            "Integrates the plant open loop (tau = 0) under the paper scenario's disturbance "
            "d = [sin(0.2 pi t), sin(0.4 pi t)] N m, held over each step, from the zero state "
            "with RK4, and prints the final state, the peak joint rates and the elapsed time."
        ),
    )
    parser.add_argument(
        "--duration", type=_positive_float, default=20.0, help="simulated time in s (20)"
    )
    parser.add_argument("--dt", type=_positive_float, default=1e-4, help="RK4 step in s (1e-4)")
    parser.add_argument(
        "--added-mass",
        choices=["paper", "lagrangian", "none"],
        default="paper",
        help="added-mass model (paper)",
    )
    parser.set_defaults(run=_run_simulate)


def _run_simulate(args: argparse.Namespace) -> int:
    plant = Plant(PlantParams(added_mass=args.added_mass))
    start = time.perf_counter()
    run = simulate_open_loop(plant, args.duration, args.dt)
    elapsed = time.perf_counter() - start
    print(
        f"open-loop paper scenario: {args.duration:g} s at dt = {args.dt:g} s "
        f"({run.steps} RK4 steps), tau = 0, added mass '{args.added_mass}'"
    )
    print(f"final theta      {_vector(run.final_state[:2])} rad")
    print(f"final theta_dot  {_vector(run.final_state[2:])} rad/s")
    print(f"peak |theta_dot| {_vector(run.peak_rate)} rad/s")
    rate = run.steps / elapsed if elapsed > 0 else math.inf
    print(f"elapsed          {elapsed:.3f} s ({rate:,.0f} steps/s, one Python call per step)")
    return 0


def _add_evaluate(subparsers: _Subparsers) -> None:
    parser = subparsers.add_parser(
        "evaluate",
        help="reproduce the paper's comparison of its five controllers (Table 4, Figs 5-10)",
        description=(
            "Runs the paper scenario (theta_d = sin t, d = [sin(0.2 pi t), sin(0.4 pi t)] N m, "
            "from rest) closed loop for each configuration and prints our tracking error next "
            "to the paper's Table 4, the improvements of fteso-gftsmc, the steady-state and "
            "observer errors, the torque peaks and the run times."
        ),
    )
    parser.add_argument(
        "--configs",
        nargs="+",
        choices=list_baselines(),
        default=list(PAPER_BASELINES),
        metavar="NAME",
        help=(
            "configurations to run, any name of hydroarm.list_baselines() "
            f"(default: the paper's five, {' '.join(PAPER_BASELINES)})"
        ),
    )
    parser.add_argument(
        "--duration", type=_positive_float, default=20.0, help="simulated time in s (20)"
    )
    parser.add_argument(
        "--dt-ctrl", type=_positive_float, default=1e-4, help="control period in s (1e-4)"
    )
    parser.add_argument(
        "--t0-steady",
        type=_non_negative_float,
        default=2.0,
        help="start of the steady-state window in s (2)",
    )
    parser.add_argument(
        "--json", type=Path, metavar="FILE", help="write every metric (t0 = 0 and t0-steady)"
    )
    parser.add_argument(
        "--compare",
        type=_evaluate_json,
        metavar="FILE",
        help=(
            "print the largest relative difference of the metrics from those of FILE, "
            "an earlier --json output (of another build, say)"
        ),
    )
    parser.add_argument(
        "--traces",
        type=Path,
        metavar="DIR",
        help="write each configuration's traces as DIR/NAME.npz",
    )
    parser.add_argument(
        "--plots", type=Path, metavar="DIR", help="write the figures of the paper's Figs 5-10 (PNG)"
    )
    parser.set_defaults(run=_run_evaluate)


def _run_evaluate(args: argparse.Namespace) -> int:
    from hydroarm.report import (
        format_reproduction,
        largest_metric_difference,
        reproduction_to_json,
        run_reproduction,
    )

    configs = list(dict.fromkeys(args.configs))
    extra: tuple[str, ...] = ()
    if args.plots is not None:
        from hydroarm.plots import OBSERVER_CONFIGS

        extra = OBSERVER_CONFIGS
    rep, results = run_reproduction(
        configs,
        duration=args.duration,
        dt_ctrl=args.dt_ctrl,
        t0_steady=args.t0_steady,
        extra=extra,
    )
    print(format_reproduction(rep))
    if args.compare is not None:
        earlier_path, earlier = args.compare
        worst, where = largest_metric_difference(earlier, reproduction_to_json(rep))
        print()
        print(
            f"largest relative difference of the metrics from {earlier_path}: {worst:.3g}"
            + (f" ({where})" if where is not None else "")
        )
    written: list[Path] = []
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        with args.json.open("w", encoding="utf-8") as f:
            json.dump(reproduction_to_json(rep), f, indent=2, allow_nan=False)
            f.write("\n")
        written.append(args.json)
    if args.traces is not None:
        args.traces.mkdir(parents=True, exist_ok=True)
        for name in configs:
            path = args.traces / f"{name}.npz"
            arrays: dict[str, Any] = dict(results[name].traces)
            np.savez(path, **arrays)
            written.append(path)
    if args.plots is not None:
        from hydroarm.plots import write_figures

        written += write_figures(results, args.plots)
    if written:
        print()
        for path in written:
            print(f"wrote {path}")
    return 0


def _add_bench(subparsers: _Subparsers) -> None:
    parser = subparsers.add_parser(
        "bench",
        help="throughput of the native vector env, beside Gymnasium's Acrobot-v1",
        description=(
            "Steps hydroarm's native VecEnv (N in 1, 16, 256, 1024; direct and residual "
            "control; frame_skip 100 and 1; 1 thread, and 2 from N = 256) with zero actions "
            "for a fixed wall time per cell, and Gymnasium's Acrobot-v1 (single and "
            "SyncVectorEnv at N = 16, 256) with random actions; prints agent steps/s, inner "
            "ticks/s, us per step call, the ratios and the targets."
        ),
    )
    parser.add_argument(
        "--seconds", type=_positive_float, default=0.5, help="wall time per cell in s (0.5)"
    )
    parser.add_argument("--json", type=Path, metavar="FILE", help="write every cell as JSON")
    parser.add_argument(
        "--quick", action="store_true", help="fewer cells (N = 1, 16; Acrobot N = 16)"
    )
    parser.add_argument(
        "--per-call",
        action="store_true",
        help="instead, µs per step call at frame_skip = 1 (native N = 1, the Gymnasium "
        "surfaces, native N = 256 per env-step), best of --repeats loops of --calls calls",
    )
    parser.add_argument(
        "--calls", type=_positive_int, default=20_000, help="calls per loop (20000)"
    )
    parser.add_argument("--repeats", type=_positive_int, default=5, help="loops (5)")
    parser.set_defaults(run=_run_bench)


def _run_bench(args: argparse.Namespace) -> int:
    from hydroarm.bench import format_bench, per_call, run_bench

    if args.per_call:
        for label, value in per_call(calls=args.calls, repeats=args.repeats):
            print(f"{label:52s} {value:9.2f}")
        return 0
    result = run_bench(seconds=args.seconds, quick=args.quick)
    print(format_bench(result))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        with args.json.open("w", encoding="utf-8") as f:
            json.dump(result.to_json(), f, indent=2)
            f.write("\n")
        print(f"\nwrote {args.json}")
    return 0


def _positive_int(text: str) -> int:
    value = int(float(text))
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text}")
    return value


def _add_soak(subparsers: _Subparsers) -> None:
    parser = subparsers.add_parser(
        "soak",
        help="a long run with frequent resets, reporting memory (RSS) at intervals",
        description=(
            "Steps gymnasium.make_vec('hydroarm/ResidualTracking-v0') with 10 ms episodes "
            "(a reset every 11 calls), the hard set's plant randomisation and sensor noise "
            "and random actions, and prints the resident set size every --interval "
            "env-steps, the RSS growth after the first interval, and the count of "
            "non-finite outputs."
        ),
    )
    parser.add_argument(
        "--steps", type=_positive_int, default=100_000_000, help="env-steps in all (1e8)"
    )
    parser.add_argument("--num-envs", type=_positive_int, default=1024, help="batch size (1024)")
    parser.add_argument("--threads", type=_positive_int, default=1, help="num_threads (1)")
    parser.add_argument(
        "--interval", type=_positive_int, default=10_000_000, help="env-steps between samples"
    )
    parser.set_defaults(run=_run_soak)


def _run_soak(args: argparse.Namespace) -> int:
    from hydroarm.soak import format_soak, run_soak

    def progress(sample: tuple[int, float, float]) -> None:
        print(f"{sample[0]:>14,} env-steps  {sample[1]:>8.1f} s  RSS {sample[2]:8.1f} MiB")

    result = run_soak(
        args.steps,
        args.num_envs,
        num_threads=args.threads,
        interval=args.interval,
        progress=progress,
    )
    print(format_soak(result))
    return 1 if result.non_finite else 0


_COMMANDS: list[Callable[[_Subparsers], None]] = [
    _add_simulate,
    _add_evaluate,
    _add_bench,
    _add_soak,
]


def build_parser() -> argparse.ArgumentParser:
    """The ``hydroarm`` parser with every subcommand of ``_COMMANDS``."""
    parser = argparse.ArgumentParser(
        prog="hydroarm",
        description="Two-link underwater manipulator: simulation and control.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add_command in _COMMANDS:
        add_command(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hydroarm`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    run: Callable[[argparse.Namespace], int] = args.run
    try:
        return run(args)
    except HydroarmError as err:
        print(f"hydroarm {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
