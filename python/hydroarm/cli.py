"""The ``hydroarm`` command line.

Each subcommand is declared by one ``_add_<name>(subparsers)`` function that
builds its parser and sets ``run`` to the function executing it
(``run(args) -> exit code``); listing that function in ``_COMMANDS`` is all a
new subcommand needs.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hydroarm import HydroarmError, Plant, PlantParams, __version__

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


_COMMANDS: list[Callable[[_Subparsers], None]] = [_add_simulate]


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
