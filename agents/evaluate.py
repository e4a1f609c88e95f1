"""Evaluates trained runs against the paper's five baselines on named scenario sets.

Scenario sets (``SCENARIO_SETS``):

- ``paper``: the paper's scenario (``hydroarm/PaperTracking-v0``: θd = sin t,
  the paper's disturbance, zero initial state, 20 s);
- ``tracking``: random references and disturbances (``hydroarm/Tracking-v0``
  defaults, 10 s);
- ``hard``: ``tracking`` with model mismatch (true ``cd`` in 1.2 ± 30 %,
  ``cm`` in 1.0 ± 30 %, payload 0–0.5 kg, drawn per episode; the baseline's
  nominal model stays at the defaults) and sensor noise σ = 1e-4 rad.

Every row runs through the same environment, on the same seeds: episode ``k``
is ``reset(seed=seed + k)``, so the scenario (reference, disturbance, plant
draw, initial state, noise stream) of an episode is the same for every row.
A baseline row is the residual environment with ``baseline=<name>`` and a zero
action, which is ``hydroarm.evaluate`` tick for tick; its metrics are over the
episode's control ticks ``[0, T)`` (``evaluate`` also records ``t = T``).
:func:`evaluate_reference` recomputes a baseline episode with
``hydroarm.evaluate`` (same scenario, plant, initial state and seed) and
``--verify`` checks every baseline row of ``paper`` and ``tracking`` against
it (rtol 1e-10: the same ticks, summed in another order; see
:func:`verify_baselines`); ``hard`` cannot be, since the
env draws the plant before the first noise sample and ``evaluate`` has no
randomisation.

Besides the tracking, torque, energy and chattering figures, every table has the
disturbance recovery time (docs/model.md §13) per joint: its mean and max over
the episodes that had an impulse (``–`` where none had; ``paper`` has none), and
the impulses not recovered from within their episode out of all impulses.

Examples::

    python agents/evaluate.py runs/sac_residual --sets paper tracking hard --episodes 20 \\
        --json results.json --plots plots/
    python agents/evaluate.py --sets tracking --episodes 10     # baselines only
    python agents/evaluate.py --sets paper tracking --classical  # + PD, PID, CTC rows

``--classical`` adds the classical rows of ``hydroarm.CLASSICAL_BASELINES``
(PD, PID and computed torque, with and without the FTESO, docs/model.md §10.5–§10.9);
``--baselines`` takes any names of ``hydroarm.list_baselines()``.
"""

from __future__ import annotations

import argparse
import json
import math
import pickle
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import hydroarm
from agents.common import (
    ALGOS,
    RECOVERY_METRICS,
    TABLE_METRICS,
    Episode,
    add_key_value_option,
    deep_merge,
    load_yaml,
    native_patch,
    parse_kwargs,
    run_episodes,
    summarize,
    summarize_seeds,
    task_and_control,
    zero_policy,
)
from hydroarm.envs import native_batch

CURRENT: dict[str, Any] = {
    "kind": "sum",
    "terms": [
        {
            "kind": "constant",
            "speed": [0.0, 1.0],
            "direction": [-3.141592653589793, 3.141592653589793],
        },
        {"kind": "sines", "count": 1, "amplitude": [0.05, 0.2], "frequency": [0.05, 0.3]},
        {"kind": "ornstein_uhlenbeck", "sigma": [0.1, 0.1], "tau_c": 2.0},
    ],
}
"""The ``current`` set's water: a steady current of 0–1 m/s from any direction,
a slow wave-like oscillation of 0.05–0.2 m/s per component and gusts of
σ = 0.1 m/s with a 2 s correlation time (docs/model.md §4.3); at most
1 + 0.2 + 0.3 = 1.5 m/s."""

SCENARIO_SETS: dict[str, tuple[str, dict[str, Any]]] = {
    "paper": ("hydroarm/PaperTracking-v0", {}),
    "tracking": ("hydroarm/Tracking-v0", {}),
    "hard": (
        "hydroarm/Tracking-v0",
        {
            "sensor_noise": 1e-4,
            "randomize": {"cd": [0.84, 1.56], "cm": [0.7, 1.3], "payload_mass": [0.0, 0.5]},
        },
    ),
    "current": ("hydroarm/Tracking-v0", {"current": CURRENT}),
}
"""name → (environment id, keyword arguments) of each scenario set. ``current`` is
``tracking`` in an ocean current, kept apart from ``hard`` so that the
``paper``/``tracking``/``hard`` tables stay comparable across versions."""

# Environment keywords that define the scenario, not the agent: a trained run's
# values of these are replaced by the scenario set's.
SCENARIO_KEYS = frozenset(
    {
        "reference",
        "disturbance",
        "current",
        "ou_generator",
        "sensor_noise",
        "sensor_noise_generator",
        "plant",
        "nominal",
        "randomize",
        "initial_state",
        "duration",
        "max_error",
    }
)

DEFAULT_SEED = 10_000
"""First evaluation seed; training resets use seeds ``seed + i`` for small ``i``."""


def set_kwargs(name: str, overrides: Mapping[str, Any] | None = None) -> tuple[str, dict[str, Any]]:
    """The environment id and keyword arguments of scenario set ``name``."""
    if name not in SCENARIO_SETS:
        raise ValueError(
            f"unknown scenario set {name!r}; expected one of {', '.join(SCENARIO_SETS)}"
        )
    env_id, kwargs = SCENARIO_SETS[name]
    return env_id, deep_merge(kwargs, overrides or {})


class SB3Policy:
    """A trained SB3 model as a batched policy on raw observations."""

    batched = True

    def __init__(self, model: BaseAlgorithm, vecnormalize: VecNormalize | None) -> None:
        self.model = model
        self.vecnormalize = vecnormalize

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        x: NDArray[Any] = obs
        if self.vecnormalize is not None:
            x = np.asarray(self.vecnormalize.normalize_obs(obs), dtype=np.float32)
        action, _ = self.model.predict(x, deterministic=True)
        return np.asarray(action, dtype=np.float64)


@dataclass
class Run:
    """A trained run folder: its policy, control mode and agent-side env keywords."""

    label: str
    folder: Path
    config: dict[str, Any]
    policy: Callable[[NDArray[np.float32]], Any]

    @property
    def control(self) -> str:
        return task_and_control(self.config["env_id"], self.config.get("env_kwargs") or {})[1]

    @property
    def agent_kwargs(self) -> dict[str, Any]:
        kwargs = self.config.get("env_kwargs") or {}
        return {k: v for k, v in kwargs.items() if k not in SCENARIO_KEYS}


def load_run(folder: str | Path, which: str = "final", label: str | None = None) -> Run:
    """Loads ``folder/model.zip`` (``which="best"``: ``folder/best/``) and its
    statistics, or an RLlib run's checkpointed module (``agents/rllib_train.py``)."""
    folder = Path(folder)
    config = load_yaml(folder / "config.yml")
    if config.get("algo") == "rllib_ppo":
        from agents.rllib_train import RLlibPolicy

        return Run(label or folder.name, folder, config, RLlibPolicy(folder))
    base = folder if which == "final" else folder / "best"
    model = ALGOS[config["algo"]].load(base / "model.zip", device="cpu")
    vecnormalize: VecNormalize | None = None
    stats = base / "vecnormalize.pkl"
    if stats.exists():
        with open(stats, "rb") as f:
            vecnormalize = pickle.load(f)
        assert vecnormalize is not None
        vecnormalize.training = False
    return Run(label or folder.name, folder, config, SB3Policy(model, vecnormalize))


@dataclass
class Tuned:
    """A tuned baseline (``agents/tune.py gains``' ``best.yml``): a row of the tables."""

    label: str
    baseline: str
    params: dict[str, Any]
    tuning_seeds: tuple[int, int]

    @property
    def agent_kwargs(self) -> dict[str, Any]:
        return {"baseline": self.baseline, **self.params}


TUNED_PARAMS = ("observer_params", "law_params", "limiter", "velocity")


def load_tuned(path: str | Path) -> Tuned:
    """Reads a ``best.yml``; refuses a file without a baseline or with other parameters."""
    data = load_yaml(path)
    for key in ("name", "baseline", "params", "tuning_seeds"):
        if key not in data:
            raise ValueError(f"{path}: missing key {key!r} (is it a best.yml of tune.py gains?)")
    params = dict(data["params"])
    unknown = sorted(set(params) - set(TUNED_PARAMS))
    if unknown:
        raise ValueError(f"{path}: params.{unknown[0]}: expected only {', '.join(TUNED_PARAMS)}")
    lo, hi = (int(s) for s in data["tuning_seeds"])
    return Tuned(str(data["name"]), str(data["baseline"]), params, (lo, hi))


def check_disjoint(tuned: Sequence[Tuned], seed: int, episodes: int) -> None:
    """Raises if an evaluation seed was also a tuning seed of one of ``tuned``."""
    for t in tuned:
        lo, hi = t.tuning_seeds
        if seed <= hi and lo <= seed + episodes - 1:
            raise ValueError(
                f"{t.label}: tuned on seeds {lo}–{hi}, which overlap the evaluation seeds "
                f"{seed}–{seed + episodes - 1}; choose another --seed"
            )


def run_set(
    name: str,
    policy: Callable[[NDArray[np.float32]], Any],
    episodes: int,
    seed: int,
    *,
    control: str = "direct",
    agent_kwargs: Mapping[str, Any] | None = None,
    overrides: Mapping[str, Any] | None = None,
    backend: str = "native",
) -> list[Episode]:
    """``episodes`` episodes of scenario set ``name`` on seeds ``seed, seed + 1, …``."""
    env_id, kwargs = set_kwargs(name, overrides)
    kwargs = deep_merge(dict(agent_kwargs or {}), kwargs)
    kwargs["control"] = control
    seeds = [seed + k for k in range(episodes)]
    if backend == "native":
        return run_episodes(env_id, kwargs, policy, seeds, trace_seed=seeds[0])
    if backend == "gymnasium":
        return _run_gymnasium(env_id, kwargs, policy, seeds)
    raise ValueError(f"unknown backend {backend!r}; expected native or gymnasium")


def _run_gymnasium(
    env_id: str,
    kwargs: Mapping[str, Any],
    policy: Callable[[NDArray[np.float32]], Any],
    seeds: Sequence[int],
) -> list[Episode]:
    import gymnasium

    env = gymnasium.make(env_id, **kwargs)
    out = []
    batched = getattr(policy, "batched", False)
    for s in seeds:
        obs, info = env.reset(seed=s)
        steps, terminated, truncated = 0, False, False
        while not (terminated or truncated):
            if batched:
                action = np.asarray(policy(np.asarray(obs)[None]))[0]
            else:
                action = np.asarray(policy(np.asarray(obs)))
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
        metrics = {k: list(v) for k, v in info["episode_metrics"].items() if k != "samples"}
        samples = int(info["episode_metrics"].get("samples", 0))
        out.append(
            Episode(
                seed=s, metrics=metrics, diverged=bool(terminated), steps=steps, samples=samples
            )
        )
    env.close()  # type: ignore[no-untyped-call, unused-ignore]
    return out


def evaluate_policy(
    policy: Callable[[NDArray[np.float32]], Any],
    scenario_set: str,
    episodes: int = 10,
    seed: int = DEFAULT_SEED,
    *,
    control: str = "direct",
    env_kwargs: Mapping[str, Any] | None = None,
    backend: str = "native",
) -> dict[str, Any]:
    """Evaluates any policy (a callable obs → action) on a scenario set.

    Args:
        policy: maps one observation (float32, shape ``(22,)``) to an action in
            ``[-1, 1]²``; with an attribute ``batched = True`` it maps a batch
            ``(n, 22)`` to ``(n, 2)`` instead.
        scenario_set: ``"paper"``, ``"tracking"`` or ``"hard"``.
        episodes: number of episodes, on seeds ``seed … seed + episodes − 1``.
        seed: the first seed.
        control: ``"direct"`` (the action is the torque / φ) or ``"residual"``
            (added to FTESO-GFTSMC's torque, times ``residual_scale``).
        env_kwargs: further environment keywords (observation scaling,
            ``residual_scale``, ``baseline``, ``duration``, …); they override the set's.
        backend: ``"native"`` (one native batch) or ``"gymnasium"``
            (``gymnasium.make`` and one ``reset(seed=s)`` per episode); same numbers.

    Returns:
        ``{"summary": {metric: [per joint {"mean", "ci95", "values"}], …},
        "episodes": [{"seed", "metrics", "diverged", "steps"}, …]}``.
    """
    eps = run_set(
        scenario_set,
        policy,
        episodes,
        seed,
        control=control,
        overrides=env_kwargs,
        backend=backend,
    )
    return {
        "summary": summarize(eps),
        "episodes": [
            {"seed": e.seed, "metrics": e.metrics, "diverged": e.diverged, "steps": e.steps}
            for e in eps
        ],
    }


def evaluate_reference(
    scenario_set: str,
    baseline: str,
    seed: int,
    overrides: Mapping[str, Any] | None = None,
    samples: int | None = None,
) -> dict[str, list[float]]:
    """``hydroarm.evaluate``'s figures for the episode of ``seed`` of a baseline row.

    The scenario, true plant, initial state, noise and controller settings are
    the environment's for ``reset(seed=seed)``; the metrics are over ``[0, T)``
    (``evaluate``'s samples without its last one, ``t = T``), the samples the
    environment's episode metrics cover, or over the first ``samples`` ticks
    (an episode that terminated early, ``|e| > max_error``).
    """
    env_id, kwargs = set_kwargs(scenario_set, overrides)
    kwargs = {**kwargs, "control": "residual", "baseline": baseline}
    task, patch = native_patch(env_id, kwargs)
    env = native_batch(1, task, **patch)
    env.reset(seeds=[seed])
    cfg = json.loads(env.config)
    result = hydroarm.evaluate(
        baseline,
        scenario={
            "reference": cfg["reference"],
            "disturbance": cfg["disturbance"],
            "current": cfg["current"],
        },
        dt_ctrl=cfg["dt_ctrl"],
        duration=env.episode_steps * cfg["frame_skip"] * cfg["dt_ctrl"],
        seed=seed,
        plant=json.loads(env.plant_params(0)),
        nominal=cfg["nominal"],
        ou_generator=cfg["ou_generator"],
        sensor_noise=cfg["sensor_noise"],
        sensor_noise_generator=cfg["sensor_noise_generator"],
        n_sub=cfg["n_sub"],
        initial_state=list(env.state(0)),
        limiter=cfg["limiter"],
        velocity=cfg["velocity"],
        classical_params=cfg["classical_params"],
    )
    n = len(result.traces["t"]) - 1 if samples is None else samples
    return trace_metrics(result.traces, cfg["dt_ctrl"], n)


def trace_metrics(
    traces: Mapping[str, NDArray[np.float64]], dt: float, n: int
) -> dict[str, list[float]]:
    """The table's metrics of ``evaluate``'s first ``n`` samples (docs/model.md §13).

    A test oracle of the native accumulator, bound to it by the baseline
    parity check; only the table's metrics.
    """
    e = np.abs(traces["theta_d"][:n] - traces["theta"][:n])
    tau = traces["tau"][:n]
    rate = np.diff(tau, axis=0) / dt
    return {
        "tracking_mean_abs": list(e.mean(axis=0)),
        "tracking_rms": list(np.sqrt((e * e).mean(axis=0))),
        "peak_torque": list(np.abs(tau).max(axis=0)),
        "energy": list(np.abs(tau * traces["theta_dot"][:n]).sum(axis=0) * dt),
        "chattering": list(np.sqrt((rate * rate).mean(axis=0))),
    }


def _fmt(m: float, h: float) -> str:
    if math.isnan(m):
        return "nan"
    return f"{m:.3e}±{h:.1e}"


METRIC_LABELS = {
    "tracking_mean_abs": "mean|e|",
    "tracking_rms": "RMS e",
    "peak_torque": "peak τ",
    "energy": "energy",
    "chattering": "chattering",
    "recovery_mean": "recovery",
    "recovery_max": "recovery max",
}


def _recovery_cells(s: Mapping[str, Any]) -> list[str]:
    """The recovery columns of a row: mean and max per joint (s), unrecovered / impulses."""
    cells = [_fmt(s[m][j]["mean"], s[m][j]["ci95"]) for m in RECOVERY_METRICS for j in range(2)]
    unrecovered, impulses = s["recovery_unrecovered"], s["recovery_impulses"][0]
    cells.append(f"{unrecovered[0]}/{unrecovered[1]} of {impulses}")
    return cells


def format_table(name: str, rows: Mapping[str, Mapping[str, Any]], episodes: int) -> str:
    """One scenario set's table: a row per controller, mean ± 95 % CI per metric and joint."""
    width = max(len(k) for k in rows) + 2
    metrics = (*TABLE_METRICS, *RECOVERY_METRICS)
    cols = [f"{METRIC_LABELS[m]} j{j + 1}" for m in metrics for j in range(2)]
    cols.append("unrecovered j1/j2")
    lines = [
        f"== {name}: {episodes} episodes, mean ± 95 % CI (t), rad / N·m / J / N·m/s / s ==",
        "controller".ljust(width) + "  ".join(c.ljust(17) for c in cols) + "  diverged",
    ]
    for label, s in rows.items():
        cells = [_fmt(s[m][j]["mean"], s[m][j]["ci95"]) for m in TABLE_METRICS for j in range(2)]
        cells += _recovery_cells(s)
        lines.append(
            label.ljust(width)
            + "  ".join(c.ljust(17) for c in cells)
            + f"  {s['diverged']}/{s['episodes'] * s.get('seeds', 1)}"
        )
    return "\n".join(lines)


def format_markdown(name: str, rows: Mapping[str, Mapping[str, Any]], episodes: int) -> str:
    """One scenario set as a Markdown table (joints side by side, mean ± 95 % CI)."""

    def joints(metric: str, scale: float = 1.0, fmt: str = ".3g") -> Callable[[Any], str]:
        def cell(s: Mapping[str, Any]) -> str:
            return " / ".join(
                f"{scale * s[metric][j]['mean']:{fmt}} ± {scale * s[metric][j]['ci95']:.2g}"
                for j in range(2)
            )

        return cell

    def recovery(metric: str) -> Callable[[Any], str]:
        def cell(s: Mapping[str, Any]) -> str:
            if s[metric][0]["episodes"] == 0:
                return "–"
            return " / ".join(
                f"{s[metric][j]['mean']:.3g} ± {s[metric][j]['ci95']:.2g}" for j in range(2)
            )

        return cell

    def unrecovered(s: Mapping[str, Any]) -> str:
        u = s["recovery_unrecovered"]
        return f"{u[0]} / {u[1]} of {s['recovery_impulses'][0]}"

    def energy(s: Mapping[str, Any]) -> str:
        return f"{s['energy_total']['mean']:.2f} ± {s['energy_total']['ci95']:.2g}"

    columns: list[tuple[str, Callable[[Any], str]]] = [
        ("mean \\|e\\| j1 / j2 (mrad)", joints("tracking_mean_abs", 1e3, ".3f")),
        ("RMS e j1 / j2 (mrad)", joints("tracking_rms", 1e3, ".3f")),
        ("peak τ j1 / j2 (N·m)", joints("peak_torque")),
        ("energy j1+j2 (J)", energy),
        ("chattering j1 / j2 (N·m/s)", joints("chattering")),
        ("recovery j1 / j2 (s)", recovery("recovery_mean")),
        ("recovery max j1 / j2 (s)", recovery("recovery_max")),
        ("unrecovered j1 / j2", unrecovered),
        ("diverged", lambda s: f"{s['diverged']}/{s['episodes'] * s.get('seeds', 1)}"),
    ]
    lines = [
        f"**{name}** ({episodes} episodes, mean ± 95 % CI)",
        "",
        "| controller | " + " | ".join(c for c, _ in columns) + " |",
        "|---" * (len(columns) + 1) + "|",
    ]
    for label, s in rows.items():
        lines.append(f"| {label} | " + " | ".join(f(s) for _, f in columns) + " |")
    return "\n".join(lines)


def plot_set(
    name: str,
    rows: Mapping[str, Mapping[str, Any]],
    traces: Mapping[str, Mapping[str, list[float]]],
    folder: Path,
) -> list[Path]:
    """``<set>_error.png`` (error over time, one episode) and ``<set>_bars.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    window = 10  # agent steps: 0.1 s at the default 100 Hz
    kernel = np.ones(window) / window
    for label, tr in traces.items():
        if not tr:
            continue
        for j, ax in enumerate(axes):
            e = np.abs(np.asarray(tr[f"e{j + 1}"]))
            smooth = np.convolve(e, kernel, mode="valid") if len(e) >= window else e
            ax.plot(np.asarray(tr["t"])[len(e) - len(smooth) :], smooth, label=label, lw=0.9)
    for j, ax in enumerate(axes):
        ax.set_ylabel(f"|e{j + 1}| (rad), {window}-step mean")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
    axes[-1].set_xlabel("t (s), sampled at the agent's rate")
    axes[0].legend(fontsize=7, ncol=2)
    fig.suptitle(f"{name}: tracking error, first evaluation seed")
    fig.tight_layout()
    p = folder / f"{name}_error.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)

    labels = list(rows)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, key, title in (
        (axes[0], "tracking_mean_abs_joints", "mean |e| over both joints (rad)"),
        (axes[1], "energy_total", "energy, both joints (J)"),
    ):
        means = [rows[k][key]["mean"] for k in labels]
        cis = [rows[k][key]["ci95"] for k in labels]
        ax.bar(range(len(labels)), means, yerr=cis, capsize=3, color="tab:blue")
        ax.set_xticks(range(len(labels)))
        ax.set_xticklabels(labels, rotation=35, ha="right", fontsize=7)
        ax.set_title(title, fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"{name}: mean ± 95 % CI")
    fig.tight_layout()
    p = folder / f"{name}_bars.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)
    return paths


def set_result(labelled: Sequence[tuple[str, list[Episode]]]) -> dict[str, Any]:
    """The rows, the first-seed traces and the per-episode metrics of one scenario set.

    Entries that share a label are the training seeds of one configuration:
    one row, its intervals over seeds and episodes (:func:`summarize_seeds`).
    """
    groups: dict[str, list[list[Episode]]] = {}
    for label, eps in labelled:
        groups.setdefault(label, []).append(eps)
    return {
        "rows": {label: summarize_seeds(runs) for label, runs in groups.items()},
        "traces": {
            label: next((e.trace for e in runs[0] if e.trace), {}) for label, runs in groups.items()
        },
        "per_episode": {
            label: [
                {
                    "seed": e.seed,
                    "run": k,
                    "samples": e.samples,
                    "diverged": e.diverged,
                    "metrics": e.metrics,
                }
                for k, eps in enumerate(runs)
                for e in eps
            ]
            for label, runs in groups.items()
        },
    }


# Environment keywords that change the controller under a zero residual.
_CONTROLLER_KEYS = frozenset(
    {
        "baseline",
        "observer_params",
        "law_params",
        "classical_params",
        "limiter",
        "velocity",
        "dt_ctrl",
        "n_sub",
    }
)


def evaluate_all(
    runs: Sequence[Run],
    sets: Sequence[str],
    episodes: int,
    seed: int,
    *,
    baselines: Sequence[str] = hydroarm.PAPER_BASELINES,
    overrides: Mapping[str, Any] | None = None,
    policies: Mapping[str, Callable[[NDArray[np.float32]], Any]] | None = None,
    policy_control: str = "residual",
    tuned: Sequence[Tuned] = (),
) -> dict[str, Any]:
    """Every row on every set: the baselines, the tuned baselines, each run, a
    run's zero residual where it is not already a baseline row (the run changed
    the controller's settings), and each of ``policies`` (label → callable) in
    ``policy_control`` mode."""
    check_disjoint(tuned, seed, episodes)
    results: dict[str, Any] = {"episodes": episodes, "seed": seed, "sets": {}}
    for name in sets:
        labelled: list[tuple[str, list[Episode]]] = []

        def rows_of(policy: Callable[[NDArray[np.float32]], Any], control: str, kw: Any) -> Any:
            return run_set(
                name,  # noqa: B023 (called within this iteration only)
                policy,
                episodes,
                seed,
                control=control,
                agent_kwargs=kw,
                overrides=overrides,
            )

        for b in baselines:
            labelled.append((b, rows_of(zero_policy, "residual", {"baseline": b})))
        for t in tuned:
            labelled.append((t.label, rows_of(zero_policy, "residual", t.agent_kwargs)))
        zero_done: set[str] = set()
        for run in runs:
            kw = run.agent_kwargs
            key = json.dumps(kw, sort_keys=True)
            changed = bool(_CONTROLLER_KEYS & set(kw)) or kw.get("baseline") not in (
                None,
                *baselines,
            )
            if run.control != "direct" and changed and key not in zero_done:
                zero_done.add(key)
                labelled.append(
                    (f"zero residual ({run.label})", rows_of(zero_policy, "residual", kw))
                )
            labelled.append((run.label, rows_of(run.policy, run.control, kw)))
        for label, policy in (policies or {}).items():
            labelled.append((label, rows_of(policy, policy_control, {})))
        results["sets"][name] = set_result(labelled)
    return results


def verify_baselines(
    results: Mapping[str, Any],
    overrides: Mapping[str, Any] | None = None,
    rtol: float = 1e-10,
) -> list[str]:
    """Mismatches between baseline rows and ``hydroarm.evaluate`` (paper and tracking).

    Not bit-exact on ``tracking``: the initial state reaches ``evaluate`` as
    JSON, and serde_json's default float parsing is not correctly rounded, so
    it can start one ulp away; over a 10 s episode the closed loop spreads
    that to ~1e-8 relative in mean |e|. ``paper`` starts at zero and is exact.
    """
    problems = []
    for name, data in results["sets"].items():
        if name == "hard":
            continue
        for label, eps in data["per_episode"].items():
            if label not in hydroarm.list_baselines():
                continue
            for ep in eps:
                ref = evaluate_reference(name, label, ep["seed"], overrides, ep["samples"])
                for metric, want in ref.items():
                    got = ep["metrics"][metric]
                    if not np.allclose(got, want, rtol=rtol, atol=0.0):
                        problems.append(
                            f"{name}/{label}/seed {ep['seed']}: {metric} {got} != {want}"
                        )
    return problems


def _per_episode_means(entries: Sequence[Mapping[str, Any]], key: str) -> dict[int, float]:
    """Episode seed → the figure ``key`` (both joints) averaged over a row's runs."""
    acc: dict[int, list[float]] = {}
    for e in entries:
        value = e["metrics"][key]
        acc.setdefault(int(e["seed"]), []).append(
            sum(value) / 2 if key == "tracking_mean_abs" else sum(value)
        )
    return {seed: float(np.mean(v)) for seed, v in acc.items()}


def paired_ratios(
    per_episode: Mapping[str, Sequence[Mapping[str, Any]]], reference: str
) -> dict[str, dict[str, tuple[float, float, int, int]]]:
    """Per row: the per-episode ratio to ``reference``'s of mean |e| (both joints)
    and of energy: (mean, 95 % CI half-width, episodes where the row is lower, episodes)."""
    from agents.common import mean_ci

    out: dict[str, dict[str, tuple[float, float, int, int]]] = {}
    for label, entries in per_episode.items():
        row: dict[str, tuple[float, float, int, int]] = {}
        for key, name in (("tracking_mean_abs", "error"), ("energy", "energy")):
            ref = _per_episode_means(per_episode[reference], key)
            got = _per_episode_means(entries, key)
            ratios = [got[s] / ref[s] for s in sorted(ref) if s in got and ref[s] > 0]
            m, h = mean_ci(ratios)
            row[name] = (m, h, sum(r < 1 for r in ratios), len(ratios))
        out[label] = row
    return out


def format_paired(
    name: str, reference: str, ratios: Mapping[str, Mapping[str, tuple[float, float, int, int]]]
) -> str:
    """The paired ratios as a Markdown table."""
    lines = [
        f"**{name}**: per-episode ratio to {reference} (mean ± 95 % CI, episodes lower)",
        "",
        "| controller | mean \\|e\\| ratio | energy ratio |",
        "|---|---|---|",
    ]
    for label, r in ratios.items():
        cells = [f"{m:.3f} ± {h:.2g} ({k}/{n})" for m, h, k, n in (r["error"], r["energy"])]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def load_callable(spec: str) -> Callable[[NDArray[np.float32]], Any]:
    """``"package.module:name"`` → that attribute (a policy callable); a class
    (a stateful policy such as ``agents.examples:ILQRPolicy``) is instantiated
    with its defaults."""
    import importlib

    module, sep, name = spec.partition(":")
    if not sep:
        raise ValueError(f"--policy expects MODULE:NAME, got {spec!r}")
    obj = getattr(importlib.import_module(module), name)
    if not callable(obj):
        raise ValueError(f"{spec} is not callable")
    if isinstance(obj, type):
        obj = obj()
    policy: Callable[[NDArray[np.float32]], Any] = obj
    return policy


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="*", type=Path, help="run folders written by agents/train.py")
    p.add_argument("--labels", nargs="+", help="row labels of the runs (default: folder names)")
    p.add_argument(
        "--policy",
        action="append",
        default=[],
        metavar="MODULE:NAME",
        help="also evaluate a callable obs -> action, e.g. agents.examples:proportional_residual",
    )
    p.add_argument(
        "--policy-control",
        choices=["direct", "residual"],
        default="residual",
        help="control mode of the --policy callables",
    )
    p.add_argument(
        "--tuned",
        nargs="+",
        default=[],
        type=Path,
        metavar="BEST_YML",
        help="tuned baselines (tune.py gains' best.yml) as rows",
    )
    p.add_argument("--which", choices=["final", "best"], default="final", help="model to load")
    p.add_argument("--sets", nargs="+", default=list(SCENARIO_SETS), choices=list(SCENARIO_SETS))
    p.add_argument("--episodes", type=int, default=10, help="episodes per scenario set")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help="first episode seed")
    p.add_argument(
        "--baselines",
        nargs="*",
        default=list(hydroarm.PAPER_BASELINES),
        help="baseline rows (default: the paper's five); any of hydroarm.list_baselines()",
    )
    p.add_argument(
        "--classical",
        action="store_true",
        help="add the classical PD/PID/CTC rows (hydroarm.CLASSICAL_BASELINES) to --baselines",
    )
    add_key_value_option(
        p, "--env-kwargs", "override every set's environment keywords (e.g. duration=2)"
    )
    p.add_argument("--json", type=Path, help="write the results here")
    p.add_argument("--plots", type=Path, help="write plots into this folder")
    p.add_argument("--markdown", type=Path, help="write the tables as Markdown here")
    p.add_argument(
        "--verify", action="store_true", help="check baseline rows against hydroarm.evaluate"
    )
    p.add_argument(
        "--paired",
        nargs="+",
        default=[],
        metavar="LABEL",
        help="per-episode ratios of every row's mean |e| and energy to these rows'",
    )
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    import torch

    torch.set_num_threads(1)
    labels = args.labels or [None] * len(args.runs)
    if len(labels) != len(args.runs):
        print("error: --labels needs one label per run", file=sys.stderr)
        return 2
    runs = [load_run(f, args.which, lab) for f, lab in zip(args.runs, labels, strict=True)]
    policies = {spec: load_callable(spec) for spec in args.policy}
    overrides = parse_kwargs(args.env_kwargs)
    try:
        tuned = [load_tuned(p) for p in args.tuned]
        check_disjoint(tuned, args.seed, args.episodes)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    baselines = list(args.baselines)
    if args.classical:
        baselines += [b for b in hydroarm.CLASSICAL_BASELINES if b not in baselines]
    results = evaluate_all(
        runs,
        args.sets,
        args.episodes,
        args.seed,
        baselines=baselines,
        overrides=overrides,
        policies=policies,
        policy_control=args.policy_control,
        tuned=tuned,
    )
    for name, data in results["sets"].items():
        print(format_table(name, data["rows"], args.episodes))
        print()
    status = 0
    if args.verify:
        problems = verify_baselines(results, overrides)
        for line in problems:
            print(f"MISMATCH {line}")
        print(f"verify: {'ok' if not problems else f'{len(problems)} mismatches'}")
        status = 1 if problems else 0
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        results["runs"] = [{"label": r.label, "folder": str(r.folder)} for r in runs]
        results["overrides"] = overrides
        args.json.write_text(json.dumps(results, indent=1) + "\n")
    paired = []
    for reference in args.paired:
        for name, data in results["sets"].items():
            if reference not in data["per_episode"]:
                print(f"error: --paired {reference!r} is not a row", file=sys.stderr)
                return 2
            text = format_paired(name, reference, paired_ratios(data["per_episode"], reference))
            print(text + "\n")
            paired.append(text)
    if args.markdown is not None:
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        tables = [format_markdown(n, d["rows"], args.episodes) for n, d in results["sets"].items()]
        args.markdown.write_text("\n\n".join(tables + paired) + "\n")
    if args.plots is not None:
        for name, data in results["sets"].items():
            plot_set(name, data["rows"], data["traces"], args.plots)
    return status


if __name__ == "__main__":
    raise SystemExit(main())
