"""Throughput of the native vector environment, beside Gymnasium's Acrobot-v1
and envpool's.

:func:`run_bench` measures every cell of the grid (number of environments N,
control mode, frame skip, threads) by stepping ``hydroarm._native.VecEnv`` with
a preallocated zero action for a fixed wall-time budget; the per-call cost of
the two Gymnasium surfaces users call (``gymnasium.make(...).unwrapped`` and
``gymnasium.make_vec(..., num_envs=1)``) beside the native layer's; Gymnasium's
pure-Python two-link arm ``Acrobot-v1`` (single env and ``SyncVectorEnv``) with
pre-sampled random actions; and, when ``envpool`` is installed, its C++
``Acrobot-v1`` at N = 256 on one thread, alternated three times with hydroarm's
N = 256, ``frame_skip = 1`` cell (best of each). The per-call targets are
measured as they are defined, the best of five loops of 20,000 calls
(:func:`per_call_targets`), not from the cells' means. :func:`format_bench`
prints the table, the ratios and the targets. The numbers depend on the machine; tests
never assert them.
"""

from __future__ import annotations

import math
import os
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from hydroarm import _native
from hydroarm.envs import to_native_json
from hydroarm.report import format_table

__all__ = [
    "TARGETS",
    "BenchCell",
    "BenchResult",
    "best_us_per_call",
    "format_bench",
    "per_call",
    "per_call_targets",
    "grid",
    "measure",
    "run_bench",
]

NUM_ENVS: tuple[int, ...] = (1, 16, 256, 1024)
CONTROLS: tuple[str, ...] = ("direct", "residual")
FRAME_SKIPS: tuple[int, ...] = (100, 1)
ACROBOT_NUM_ENVS: tuple[int, ...] = (16, 256)
MULTI_THREAD_MIN_ENVS = 256
"""Cells with at least this many environments are also run with 2 threads."""

QUICK_NUM_ENVS: tuple[int, ...] = (1, 16)
QUICK_ACROBOT_NUM_ENVS: tuple[int, ...] = (16,)

TARGETS: dict[str, str] = {
    "overhead": "native step at N = 1, frame_skip = 1: <= 1.5 µs per call",
    "make": "gymnasium.make(...).unwrapped step at frame_skip = 1: <= 3 µs per call",
    "make_vec": "gymnasium.make_vec(..., num_envs=1) step at frame_skip = 1: <= 3 µs per call",
    "throughput": "N = 1024 at the defaults (frame_skip = 100): >= 80,000 agent steps/s",
    "vs_acrobot": "N = 256, frame_skip = 1: >= 10x Acrobot SyncVectorEnv(256) steps/s",
    "vs_envpool": "N = 256, frame_skip = 1: >= 10x envpool Acrobot-v1(256), one thread each",
}
OVERHEAD_US = 1.5
"""The native per-call target (µs) at N = 1, ``frame_skip = 1``."""
SURFACE_US = 3.0
"""The per-call target (µs) of each Gymnasium surface at N = 1, ``frame_skip = 1``."""


@dataclass(frozen=True)
class BenchCell:
    """One measured configuration."""

    backend: str
    """``hydroarm`` (the native ``VecEnv``), ``gymnasium-make`` or
    ``gymnasium-make-vec`` (the Gymnasium surfaces over it), ``acrobot``
    (Gymnasium's ``Acrobot-v1``) or ``envpool`` (envpool's ``Acrobot-v1``)."""
    num_envs: int
    control: str
    """``direct``/``residual`` for hydroarm and its surfaces; ``single``/``sync-vector``
    for Acrobot; ``acrobot`` for envpool."""
    frame_skip: int
    num_threads: int
    calls: int
    """Number of ``step`` calls timed."""
    seconds: float
    """Wall time of those calls (s)."""

    @property
    def coords(self) -> tuple[str, int, str, int, int]:
        """``(backend, num_envs, control, frame_skip, num_threads)``."""
        return (self.backend, self.num_envs, self.control, self.frame_skip, self.num_threads)

    @property
    def agent_steps_per_s(self) -> float:
        """Environment steps per second, summed over the batch."""
        return self.calls * self.num_envs / self.seconds

    @property
    def ticks_per_s(self) -> float:
        """Inner control ticks (plant steps) per second, summed over the batch."""
        return self.agent_steps_per_s * self.frame_skip

    @property
    def us_per_call(self) -> float:
        """Wall time of one ``step`` call (µs)."""
        return 1e6 * self.seconds / self.calls


@dataclass
class BenchResult:
    """Every cell of one benchmark run and where it ran."""

    cells: list[BenchCell]
    seconds_per_cell: float
    machine: dict[str, Any] = field(default_factory=dict)
    per_call: dict[str, float] = field(default_factory=dict)
    """The per-call targets' figures as the targets define them (µs, the best
    of :data:`PER_CALL_REPEATS` loops of :data:`PER_CALL_CALLS` calls), by
    :data:`TARGETS` key (``overhead``, ``make``, ``make_vec``); where one is
    missing, its target reads the cell's mean over the run's wall time."""

    def find(
        self,
        backend: str,
        num_envs: int,
        control: str,
        frame_skip: int = 1,
        num_threads: int = 1,
    ) -> BenchCell | None:
        """The cell with these coordinates, if it was measured."""
        for cell in self.cells:
            if cell.coords == (backend, num_envs, control, frame_skip, num_threads):
                return cell
        return None

    def to_json(self) -> dict[str, Any]:
        """JSON-ready data: the machine, every cell with its rates, ratios and targets."""
        cells = [
            {
                **asdict(cell),
                "agent_steps_per_s": cell.agent_steps_per_s,
                "ticks_per_s": cell.ticks_per_s,
                "us_per_call": cell.us_per_call,
            }
            for cell in self.cells
        ]
        return {
            "machine": self.machine,
            "seconds_per_cell": self.seconds_per_cell,
            "cells": cells,
            "per_call_us": self.per_call,
            "ratios": [{"label": label, "value": value} for label, value in ratios(self)],
            "targets": [
                {"target": text, "measured": measured, "met": met}
                for text, measured, met in target_checks(self)
            ],
        }


def measure(step: Callable[[], object], budget: float) -> tuple[int, float]:
    """Calls ``step`` repeatedly for about ``budget`` seconds of wall time.

    The clock is read once per chunk of calls, the chunk doubling until it
    takes about a twentieth of the budget, so that reading it costs nothing
    beside a microsecond step. Returns the calls made and their wall time.
    """
    for _ in range(3):  # warm up caches and lazy initialisation
        step()
    calls = 0
    chunk = 1
    start = time.perf_counter()
    elapsed = 0.0
    while elapsed < budget:
        chunk_start = time.perf_counter()
        for _ in range(chunk):
            step()
        calls += chunk
        now = time.perf_counter()
        if now - chunk_start < budget / 20:
            chunk *= 2
        elapsed = now - start
    return calls, elapsed


ENDLESS: dict[str, Any] = {"duration": 1e4, "max_error": 100.0}
"""The per-call rows' episode: it outlasts any loop, so that no reset is timed.
A reset builds the episode's random reference, which for 1e4 s costs far more
than a step; the loosest ``max_error`` keeps the free arm of the direct mode
(zero torque) from ending its episode by tracking error."""


def _native_stepper(
    num_envs: int, control: str, frame_skip: int, num_threads: int, endless: bool = False
) -> Callable[[], object]:
    """A reset native batch's ``step`` with zero float64 actions; ``endless``
    with the episode of :data:`ENDLESS`."""
    patch: dict[str, Any] = {
        "control": control,
        "frame_skip": frame_skip,
        "num_threads": num_threads,
    }
    if endless:
        patch.update(ENDLESS)
    env = _native.VecEnv(num_envs, to_native_json(patch))
    env.reset(seed=0)
    actions = np.zeros((num_envs, 2), dtype=np.float64)
    return lambda: env.step(actions)


def _bench_hydroarm(
    num_envs: int, control: str, frame_skip: int, num_threads: int, budget: float
) -> BenchCell:
    step = _native_stepper(num_envs, control, frame_skip, num_threads)
    calls, seconds = measure(step, budget)
    return BenchCell("hydroarm", num_envs, control, frame_skip, num_threads, calls, seconds)


def _bench_acrobot(num_envs: int | None, budget: float) -> BenchCell:
    """``Acrobot-v1`` alone (``num_envs = None``) or in a ``SyncVectorEnv``."""
    import gymnasium

    rng = np.random.default_rng(0)
    n_actions = 4096
    if num_envs is None:
        env = gymnasium.make("Acrobot-v1")
        env.reset(seed=0)
        sampled = [int(a) for a in rng.integers(0, 3, size=n_actions)]
        k = 0

        def step_single() -> None:
            nonlocal k
            _, _, terminated, truncated, _ = env.step(sampled[k % n_actions])
            k += 1
            if terminated or truncated:
                env.reset()

        calls, seconds = measure(step_single, budget)
        env.close()  # type: ignore[no-untyped-call, unused-ignore]
        return BenchCell("acrobot", 1, "single", 1, 1, calls, seconds)

    vec = gymnasium.vector.SyncVectorEnv(
        [lambda: gymnasium.make("Acrobot-v1") for _ in range(num_envs)]
    )
    vec.reset(seed=0)
    batches = rng.integers(0, 3, size=(256, num_envs))
    j = 0

    def step_vector() -> None:
        nonlocal j
        vec.step(batches[j % len(batches)])  # autoreset is the vector env's
        j += 1

    calls, seconds = measure(step_vector, budget)
    vec.close()
    return BenchCell("acrobot", num_envs, "sync-vector", 1, 1, calls, seconds)


SURFACE_KWARGS: dict[str, Any] = {"frame_skip": 1, "control": "residual", **ENDLESS}
"""The Gymnasium surfaces' configuration in the benchmarks: N = 1, one tick per
step, residual control, an episode that outlasts any budget (no reset is timed)."""


def _surface_steppers() -> list[tuple[str, Callable[[], object], Callable[[], None]]]:
    """``(backend, step, close)`` of ``gymnasium.make(...).unwrapped`` and of
    ``gymnasium.make_vec(..., num_envs=1)``, reset, with zero float32 actions."""
    import gymnasium

    single = gymnasium.make("hydroarm/Tracking-v0", **SURFACE_KWARGS).unwrapped
    single.reset(seed=0)
    action = np.zeros(2, dtype=np.float32)
    vec = gymnasium.make_vec(
        "hydroarm/Tracking-v0",
        num_envs=1,
        vectorization_mode="vector_entry_point",
        **SURFACE_KWARGS,
    )
    vec.reset(seed=0)
    actions = np.zeros((1, 2), dtype=np.float32)
    return [
        ("gymnasium-make", lambda: single.step(action), lambda: None),
        ("gymnasium-make-vec", lambda: vec.step(actions), vec.close),
    ]


def _bench_surfaces(budget: float) -> list[BenchCell]:
    """One ``step`` call of each Gymnasium surface (:func:`_surface_steppers`)."""
    cells = []
    for backend, step, close in _surface_steppers():
        calls, seconds = measure(step, budget)
        cells.append(BenchCell(backend, 1, "residual", 1, 1, calls, seconds))
        close()
    return cells


def best_us_per_call(step: Callable[[], object], calls: int, repeats: int) -> float:
    """µs per call of ``step``: the best of ``repeats`` loops of ``calls`` calls."""
    step()
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            step()
        best = min(best, (time.perf_counter() - start) / calls)
    return best * 1e6


def _best_surface_us(calls: int, repeats: int) -> list[tuple[str, float]]:
    """``(backend, µs)`` per ``step`` of each Gymnasium surface
    (:func:`_surface_steppers`): :func:`best_us_per_call`."""
    out = []
    for backend, step, close in _surface_steppers():
        out.append((backend, best_us_per_call(step, calls, repeats)))
        close()
    return out


PER_CALL_NUM_ENVS = 256
"""The batch of the per-call table's ``frame_skip = 1`` row (µs per env-step)."""


PER_CALL_CALLS = 20_000
PER_CALL_REPEATS = 5
"""The per-call targets' measure: the best of this many loops of
:data:`PER_CALL_CALLS` calls each."""


def per_call_targets(
    calls: int = PER_CALL_CALLS, repeats: int = PER_CALL_REPEATS
) -> dict[str, float]:
    """The per-call targets' figures (µs per ``step`` call at N = 1,
    ``frame_skip = 1``, residual control, an episode of :data:`ENDLESS`): the
    native batch's, ``gymnasium.make(...).unwrapped``'s and
    ``gymnasium.make_vec(..., num_envs=1)``'s, by :data:`TARGETS` key."""
    native = _native_stepper(1, "residual", 1, 1, endless=True)
    out = {"overhead": best_us_per_call(native, calls, repeats)}
    keys = {"gymnasium-make": "make", "gymnasium-make-vec": "make_vec"}
    for backend, us in _best_surface_us(calls, repeats):
        out[keys[backend]] = us
    return out


def per_call(
    calls: int = PER_CALL_CALLS, repeats: int = PER_CALL_REPEATS
) -> list[tuple[str, float]]:
    """The per-call table: µs per ``step`` call at ``frame_skip = 1`` of the native
    batch of one (residual and direct control), of the two Gymnasium surfaces,
    and ns per env-step of a native batch of :data:`PER_CALL_NUM_ENVS` (residual,
    one thread), each the best of ``repeats`` loops of ``calls`` calls (a tenth of
    them for the batch). Run it under two builds alternately to compare them."""
    rows = []
    for control in CONTROLS:
        step = _native_stepper(1, control, 1, 1, endless=True)
        rows.append(
            (f"native VecEnv.step N=1 {control} (µs)", best_us_per_call(step, calls, repeats))
        )
    for backend, us in _best_surface_us(calls, repeats):
        rows.append((f"{backend} step (µs)", us))
    n = PER_CALL_NUM_ENVS
    step = _native_stepper(n, "residual", 1, 1, endless=True)
    us = best_us_per_call(step, max(calls // 10, 1), repeats)
    rows.append((f"native VecEnv.step N={n} residual (ns per env-step)", us * 1e3 / n))
    return rows


def envpool_version() -> str | None:
    """envpool's version when it can be imported, else ``None``."""
    try:
        import envpool  # type: ignore[import-not-found, unused-ignore]
    except ImportError:
        return None
    return str(envpool.__version__)


def _bench_envpool(num_envs: int, budget: float) -> BenchCell:
    """envpool's C++ ``Acrobot-v1``, ``num_envs`` in one synchronous batch on one thread."""
    import warnings

    import envpool

    with warnings.catch_warnings():
        # Its Box precision warning, at make and again whenever it builds its spaces.
        warnings.simplefilter("ignore")
        env = envpool.make_gymnasium(
            "Acrobot-v1", num_envs=num_envs, batch_size=num_envs, num_threads=1, seed=0
        )
        env.reset()
        actions = np.random.default_rng(0).integers(0, 3, size=num_envs)
        calls, seconds = measure(lambda: env.step(actions), budget)
        env.close()
    return BenchCell("envpool", num_envs, "acrobot", 1, 1, calls, seconds)


def _best(cells: Sequence[BenchCell]) -> BenchCell:
    return max(cells, key=lambda c: c.agent_steps_per_s)


ENVPOOL_NUM_ENVS = 256
"""The batch of the envpool comparison (hydroarm at frame_skip = 1 against Acrobot-v1)."""
ALTERNATIONS = 3
"""Each side of the envpool comparison is measured this many times, alternately."""


def grid(quick: bool = False) -> list[tuple[int, str, int, int]]:
    """The hydroarm cells ``(num_envs, control, frame_skip, num_threads)`` to measure."""
    cells = []
    for n in QUICK_NUM_ENVS if quick else NUM_ENVS:
        threads = [1, 2] if n >= MULTI_THREAD_MIN_ENVS else [1]
        for control in CONTROLS:
            for frame_skip in FRAME_SKIPS:
                for t in threads:
                    cells.append((n, control, frame_skip, t))
    return cells


def run_bench(
    seconds: float = 0.5,
    quick: bool = False,
    progress: Callable[[str], None] | None = None,
) -> BenchResult:
    """Measures every cell of :func:`grid` and the Acrobot comparison,
    ``seconds`` of wall time each."""
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    cells: list[BenchCell] = []
    for n, control, frame_skip, threads in grid(quick):
        if progress is not None:
            progress(f"hydroarm N={n} {control} frame_skip={frame_skip} threads={threads}")
        cells.append(_bench_hydroarm(n, control, frame_skip, threads, seconds))
    acrobot: Sequence[int | None] = [
        None,
        *(QUICK_ACROBOT_NUM_ENVS if quick else ACROBOT_NUM_ENVS),
    ]
    for n_acro in acrobot:
        if progress is not None:
            progress(f"Acrobot-v1 {'single' if n_acro is None else f'SyncVectorEnv N={n_acro}'}")
        cells.append(_bench_acrobot(n_acro, seconds))
    if progress is not None:
        progress("gymnasium.make / make_vec surfaces, N=1 frame_skip=1")
    cells += _bench_surfaces(seconds)
    if progress is not None:
        progress("per-call targets: native, gymnasium.make, make_vec, N=1 frame_skip=1")
    # The quick run's loops are a tenth as long.
    calls = PER_CALL_CALLS // 10 if quick else PER_CALL_CALLS
    targets = per_call_targets(calls, PER_CALL_REPEATS)
    peer = envpool_version()
    if peer is not None:
        n = ENVPOOL_NUM_ENVS
        ours: list[BenchCell] = []
        theirs: list[BenchCell] = []
        for k in range(ALTERNATIONS):
            if progress is not None:
                progress(
                    f"envpool Acrobot-v1 N={n} against hydroarm N={n} ({k + 1}/{ALTERNATIONS})"
                )
            ours.append(_bench_hydroarm(n, "direct", 1, 1, seconds))
            theirs.append(_bench_envpool(n, seconds))
        # The best of hydroarm's alternations (and its grid cell) stands for it.
        coords = ("hydroarm", n, "direct", 1, 1)
        ours += [c for c in cells if c.coords == coords]
        cells = [c for c in cells if c.coords != coords] + [_best(ours), _best(theirs)]
    import gymnasium

    machine = {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "load_average_1min_before": load,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "gymnasium": gymnasium.__version__,
        "hydroarm": _native.__version__,
        "envpool": peer,
    }
    return BenchResult(cells=cells, seconds_per_cell=seconds, machine=machine, per_call=targets)


def ratios(result: BenchResult) -> list[tuple[str, float]]:
    """The hydroarm / peer ratios and the per-call costs of the Gymnasium
    surfaces over the native layer, where both sides were measured."""
    out: list[tuple[str, float]] = []
    native = result.find("hydroarm", 1, "direct", 1, 1)
    for backend, label in (
        ("gymnasium-make", "gymnasium.make(...).unwrapped"),
        ("gymnasium-make-vec", "gymnasium.make_vec(..., num_envs=1)"),
    ):
        surface = result.find(backend, 1, "residual")
        if surface is not None and native is not None:
            out.append(
                (
                    f"{label} µs/step / native N=1 fs=1 µs/step",
                    surface.us_per_call / native.us_per_call,
                )
            )
    peer = result.find("envpool", ENVPOOL_NUM_ENVS, "acrobot")
    ours_256 = result.find("hydroarm", ENVPOOL_NUM_ENVS, "direct", 1, 1)
    if peer is not None and ours_256 is not None:
        out.append(
            (
                f"hydroarm N={ENVPOOL_NUM_ENVS} fs=1 steps/s / envpool Acrobot-v1 "
                f"N={ENVPOOL_NUM_ENVS} (one thread each, best of {ALTERNATIONS})",
                ours_256.agent_steps_per_s / peer.agent_steps_per_s,
            )
        )
    single = result.find("acrobot", 1, "single")
    ours = result.find("hydroarm", 1, "direct", 1, 1)
    if single is not None and ours is not None:
        out.append(
            (
                "Acrobot single µs/step / hydroarm N=1 fs=1 µs/step",
                single.us_per_call / ours.us_per_call,
            )
        )
    for cell in result.cells:
        if cell.backend != "acrobot" or cell.control != "sync-vector":
            continue
        n = cell.num_envs
        for frame_skip in FRAME_SKIPS:
            ours = result.find("hydroarm", n, "direct", frame_skip, 1)
            if ours is not None:
                out.append(
                    (
                        f"hydroarm N={n} fs={frame_skip} steps/s / Acrobot SyncVectorEnv N={n}",
                        ours.agent_steps_per_s / cell.agent_steps_per_s,
                    )
                )
    return out


def target_checks(result: BenchResult) -> list[tuple[str, str, bool | None]]:
    """Each target's text, the measured figure and whether it is met (``None``:
    not measured in this run)."""
    checks: list[tuple[str, str, bool | None]] = []
    for target, found, bound in (
        ("overhead", result.find("hydroarm", 1, "direct", 1, 1), OVERHEAD_US),
        ("make", result.find("gymnasium-make", 1, "residual"), SURFACE_US),
        ("make_vec", result.find("gymnasium-make-vec", 1, "residual"), SURFACE_US),
    ):
        if target in result.per_call:
            us = result.per_call[target]
            checks.append((TARGETS[target], f"{us:.2f} µs (best loop)", us <= bound))
        elif found is None:
            checks.append((TARGETS[target], "not measured", None))
        else:
            us = found.us_per_call
            checks.append((TARGETS[target], f"{us:.2f} µs", us <= bound))
    best = [
        c
        for c in (result.find("hydroarm", 1024, "direct", 100, t) for t in (1, 2))
        if c is not None
    ]
    if not best:
        checks.append((TARGETS["throughput"], "not measured", None))
    else:
        text = ", ".join(
            f"{c.agent_steps_per_s:,.0f} ({c.num_threads} thread{'s' if c.num_threads > 1 else ''})"
            for c in best
        )
        checks.append(
            (TARGETS["throughput"], text, max(c.agent_steps_per_s for c in best) >= 80_000)
        )
    ours = result.find("hydroarm", 256, "direct", 1, 1)
    acro = result.find("acrobot", 256, "sync-vector")
    if ours is None or acro is None:
        checks.append((TARGETS["vs_acrobot"], "not measured", None))
    else:
        ratio = ours.agent_steps_per_s / acro.agent_steps_per_s
        checks.append((TARGETS["vs_acrobot"], f"{ratio:.1f}x", ratio >= 10.0))
    peer = result.find("envpool", ENVPOOL_NUM_ENVS, "acrobot")
    ours = result.find("hydroarm", ENVPOOL_NUM_ENVS, "direct", 1, 1)
    if ours is None or peer is None:
        checks.append((TARGETS["vs_envpool"], "not measured (envpool not installed)", None))
    else:
        ratio = ours.agent_steps_per_s / peer.agent_steps_per_s
        checks.append((TARGETS["vs_envpool"], f"{ratio:.1f}x", ratio >= 10.0))
    return checks


def _load(value: object) -> str:
    return f"{value:.2f}" if isinstance(value, float) else "unknown"


def _rate(value: float) -> str:
    return f"{value:,.0f}"


def format_bench(result: BenchResult) -> str:
    """The benchmark as fixed-width plain text: the cells, the ratios, the targets."""
    m = result.machine
    out = [
        f"{m.get('processor', '?')}, {m.get('cpu_count', '?')} CPUs, Python {m.get('python')}, "
        f"gymnasium {m.get('gymnasium')}, hydroarm {m.get('hydroarm')}; "
        f"{result.seconds_per_cell:g} s per cell",
        f"1-min load average before the run: {_load(m.get('load_average_1min_before'))} "
        f"on {m.get('cpu_count', '?')} CPUs (other processes' load depresses every rate)",
        "",
    ]
    names = {
        "hydroarm": "hydroarm VecEnv",
        "gymnasium-make": "hydroarm gymnasium.make",
        "gymnasium-make-vec": "hydroarm gymnasium.make_vec",
        "acrobot": "Acrobot-v1",
        "envpool": "envpool Acrobot-v1",
    }
    ours = ("hydroarm", "gymnasium-make", "gymnasium-make-vec")
    rows = []
    for c in result.cells:
        rows.append(
            [
                names[c.backend],
                str(c.num_envs),
                c.control,
                str(c.frame_skip) if c.backend in ours else "-",
                str(c.num_threads) if c.backend in ours + ("envpool",) else "-",
                _rate(c.agent_steps_per_s),
                _rate(c.ticks_per_s) if c.backend in ours else "-",
                f"{c.us_per_call:,.2f}",
            ]
        )
    out += format_table(
        [
            "env",
            "N",
            "control",
            "frame_skip",
            "threads",
            "agent steps/s",
            "inner ticks/s",
            "µs/step call",
        ],
        rows,
    )
    out += [
        "",
        "hydroarm: zero actions, reset(seed=0), autoreset inside the native loop; Acrobot:",
        "pre-sampled random actions, gymnasium.make wrappers, SyncVectorEnv autoreset;",
        "envpool: pre-sampled random actions, one thread, synchronous batch"
        + ("." if m.get("envpool") else " (not installed: pip install envpool)."),
        "",
        "Ratios (measured in this run):",
    ]
    for label, value in ratios(result):
        out.append(f"  {label}: {value:,.1f}x")
    out += ["", "Targets:"]
    for text, measured, met in target_checks(result):
        verdict = "n/a" if met is None else ("met" if met else "NOT met")
        out.append(f"  {text}: {measured} -> {verdict}")
    return "\n".join(out)
