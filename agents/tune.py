"""Experiments on Ray Tune: sweeps of ``train.py`` runs over seeds, and baseline-gain tuning.

``sweep SWEEP.yml --out DIR``: every point of the sweep file's search space,
each seed, is one Tune trial that trains like ``train.py`` and writes a run
folder ``DIR/runs/<trial_id>/`` (``evaluate.py`` reads it as it reads any run
folder). ``DIR/trials.csv`` has a row per trial and ``DIR/summary.md`` the
mean ± 95 % CI over seeds of each configuration.

``gains --set SET --baseline NAME``: Optuna's TPE (through Tune's
``OptunaSearch``) over the baseline's observer gains, law gains, the limiter's
ramp μ and the velocity signal; each trial runs ``--episodes`` fixed-seed
episodes of the scenario set on the native batch. ``DIR/best.yml`` holds the
best controller (``evaluate.py --tuned DIR/best.yml`` adds it as a row),
``DIR/trials.csv`` every trial, ``DIR/pareto.png`` error against energy with
the Pareto front.

Both run on a local Ray instance started on the spot, or on a cluster given
by ``--address`` (or ``RAY_ADDRESS``); see ``agents/README.md``.

Examples::

    python agents/tune.py sweep agents/sweeps/residual_hard.yml --out runs/sweep
    python agents/tune.py sweep agents/sweeps/residual_hard.yml --out runs/sweep --resume
    python agents/tune.py gains --set hard --baseline fteso-gftsmc --trials 200 \\
        --episodes 16 --objective constrained --out runs/gains_hard
"""

from __future__ import annotations

import argparse
import copy
import csv
import itertools
import json
import math
import os
import sys
import time
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.common import (
    ConfigKeyError,
    add_key_value_option,
    check_keys,
    deep_merge,
    load_yaml,
    mean_ci,
    native_patch,
    parse_kwargs,
    run_episodes,
    set_dotted,
    zero_policy,
)

# ---------------------------------------------------------------------------
# Search spaces


DOMAINS = ("grid", "choice", "uniform", "loguniform")
SWEEP_KEYS = {
    "base": "a train.py config file (relative to the sweep file)",
    "space": "config keys (dotted for nested ones) mapped to {grid|choice|uniform|loguniform: ...}",
    "seeds": "a list of seeds, run as a grid axis",
    "trial": "timesteps, max_wall_time and cpus per trial",
    "scheduler": "optional: {type: asha, grace_period, reduction_factor}",
    "num_samples": "optional: samples of the non-grid domains per grid point (default 1)",
}
TRIAL_KEYS = {"timesteps", "max_wall_time", "cpus"}
SCHEDULER_KEYS = {"type", "grace_period", "reduction_factor"}
VARIANT = "variant"
"""The space key whose grid or choice entries are named patches of the whole
config: ``{name: ..., base: other.yml (optional), <dotted key>: value, ...}``."""


class SweepError(ValueError):
    """A sweep file or a gains-tuning request that cannot run; names the key."""


@dataclass(frozen=True)
class Domain:
    """One search axis: ``kind`` in :data:`DOMAINS` and its values or bounds."""

    kind: str
    values: tuple[Any, ...]

    @classmethod
    def parse(cls, key: str, spec: Any) -> Domain:
        if not isinstance(spec, Mapping) or len(spec) != 1:
            raise SweepError(
                f"space.{key}: expected one of {{grid: [...]}}, {{choice: [...]}}, "
                f"{{uniform: [lo, hi]}}, {{loguniform: [lo, hi]}}; got {spec!r}"
            )
        kind, values = next(iter(spec.items()))
        if kind not in DOMAINS:
            raise SweepError(
                f"space.{key}: unknown domain {kind!r}; expected one of {', '.join(DOMAINS)}"
            )
        if not isinstance(values, list) or not values:
            raise SweepError(f"space.{key}.{kind}: expected a non-empty list, got {values!r}")
        if kind in ("uniform", "loguniform"):
            ok = len(values) == 2 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                for v in values
            )
            if not ok or not values[0] < values[1]:
                raise SweepError(
                    f"space.{key}.{kind}: expected [lo, hi] with lo < hi, got {values}"
                )
            if kind == "loguniform" and values[0] <= 0:
                raise SweepError(f"space.{key}.loguniform: bounds must be positive, got {values}")
        return cls(kind, tuple(values))

    def tune(self) -> Any:
        from ray import tune

        if self.kind == "grid":
            return tune.grid_search(list(self.values))
        if self.kind == "choice":
            return tune.choice(list(self.values))
        if self.kind == "uniform":
            return tune.uniform(*self.values)
        return tune.loguniform(*self.values)


@dataclass
class Sweep:
    """A validated sweep file."""

    path: Path
    base: Path
    base_config: dict[str, Any]
    space: dict[str, Domain]
    seeds: list[int]
    timesteps: int
    max_wall_time: float | None
    cpus: float
    scheduler: dict[str, Any] | None
    num_samples: int
    variants: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def searched(self) -> list[str]:
        """The searched keys, in file order (``variant`` stands for its names)."""
        return list(self.space)


def _resolve_base(sweep_path: Path, base: Any, where: str) -> Path:
    if not isinstance(base, str):
        raise SweepError(f"{where}: expected a path to a train.py config, got {base!r}")
    path = (sweep_path.parent / base).resolve()
    if not path.exists():
        raise SweepError(f"{where}: base config {base!r} not found (looked for {path})")
    return path


def load_sweep(path: str | Path) -> Sweep:
    """Reads and validates a sweep file; every trial's config is checked (keys,
    environment config) before any trial starts."""
    path = Path(path)
    if not path.exists():
        raise SweepError(f"sweep file {str(path)!r} not found")
    raw = load_yaml(path)
    unknown = sorted(set(raw) - set(SWEEP_KEYS))
    if unknown:
        raise SweepError(
            f"{path}: unknown key {unknown[0]!r}; expected: "
            + "; ".join(f"{k} ({v})" for k, v in SWEEP_KEYS.items())
        )
    if "base" not in raw:
        raise SweepError(f"{path}: missing key 'base' ({SWEEP_KEYS['base']})")
    base = _resolve_base(path, raw["base"], f"{path}: base")
    space_raw = raw.get("space") or {}
    if not isinstance(space_raw, Mapping):
        raise SweepError(f"{path}: space: expected a mapping, got {space_raw!r}")
    space = {str(k): Domain.parse(str(k), v) for k, v in space_raw.items()}
    for key in space:
        if key in ("seed", "n_timesteps", "max_wall_time"):
            raise SweepError(f"space.{key}: set it with `seeds` or `trial`, not in the space")
    variants: dict[str, dict[str, Any]] = {}
    if VARIANT in space:
        dom = space[VARIANT]
        if dom.kind not in ("grid", "choice"):
            raise SweepError(f"space.{VARIANT}: must be a grid or choice of named patches")
        for i, entry in enumerate(dom.values):
            if not isinstance(entry, Mapping) or "name" not in entry:
                raise SweepError(f"space.{VARIANT}[{i}]: expected a mapping with a 'name'")
            name = str(entry["name"])
            if name in variants:
                raise SweepError(f"space.{VARIANT}[{i}]: duplicate name {name!r}")
            patch = {k: v for k, v in entry.items() if k != "name"}
            if "base" in patch:
                # Read here, so that the trials (on any node) need no file of it.
                patch["base"] = load_yaml(
                    _resolve_base(path, patch["base"], f"space.{VARIANT}[{i}].base")
                )
            variants[name] = patch
        space[VARIANT] = Domain(dom.kind, tuple(variants))
    seeds = raw.get("seeds", [0])
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
    ):
        raise SweepError(f"{path}: seeds: expected a non-empty list of integers, got {seeds!r}")
    trial = raw.get("trial") or {}
    if not isinstance(trial, Mapping):
        raise SweepError(f"{path}: trial: expected a mapping, got {trial!r}")
    extra = sorted(set(trial) - TRIAL_KEYS)
    if extra:
        raise SweepError(
            f"{path}: trial: unknown key {extra[0]!r}; expected {', '.join(sorted(TRIAL_KEYS))}"
        )
    base_config = load_yaml(base)
    timesteps = trial.get("timesteps", base_config.get("n_timesteps", 100_000))
    if not isinstance(timesteps, int) or timesteps < 0:
        raise SweepError(f"trial.timesteps: expected an integer >= 0, got {timesteps!r}")
    wall = trial.get("max_wall_time")
    if wall is not None and (not isinstance(wall, (int, float)) or wall <= 0):
        raise SweepError(f"trial.max_wall_time: expected seconds > 0 or null, got {wall!r}")
    cpus = trial.get("cpus", 1)
    if not isinstance(cpus, (int, float)) or cpus <= 0:
        raise SweepError(f"trial.cpus: expected a number > 0, got {cpus!r}")
    scheduler = raw.get("scheduler")
    if scheduler is not None:
        if not isinstance(scheduler, Mapping):
            raise SweepError(f"scheduler: expected a mapping, got {scheduler!r}")
        extra = sorted(set(scheduler) - SCHEDULER_KEYS)
        if extra:
            raise SweepError(
                f"scheduler: unknown key {extra[0]!r}; expected "
                + ", ".join(sorted(SCHEDULER_KEYS))
            )
        if scheduler.get("type", "asha") != "asha":
            raise SweepError(f"scheduler.type: {scheduler['type']!r}; only 'asha' is supported")
        scheduler = dict(scheduler)
    num_samples = raw.get("num_samples", 1)
    if not isinstance(num_samples, int) or num_samples < 1:
        raise SweepError(f"num_samples: expected an integer >= 1, got {num_samples!r}")
    sweep = Sweep(
        path=path,
        base=base,
        base_config=base_config,
        space=space,
        seeds=list(seeds),
        timesteps=timesteps,
        max_wall_time=None if wall is None else float(wall),
        cpus=float(cpus),
        scheduler=scheduler,
        num_samples=num_samples,
        variants=variants,
    )
    validate_points(sweep)
    return sweep


def trial_config(sweep: Sweep, params: Mapping[str, Any]) -> dict[str, Any]:
    """The ``train.py`` config of one trial: ``train.py``'s defaults ← base ←
    variant ← searched keys ← seed and budget."""
    from agents.train import DEFAULTS

    base_config = sweep.base_config
    patches: list[tuple[str, Any]] = []
    for key, value in params.items():
        if key == VARIANT:
            patch = dict(sweep.variants[str(value)])
            if "base" in patch:
                base_config = patch.pop("base")
            patches = [*patch.items(), *patches]
        elif key != "seed":
            patches.append((key, value))
    config = deep_merge(DEFAULTS, base_config)
    config["n_timesteps"] = sweep.timesteps
    config["max_wall_time"] = sweep.max_wall_time
    for key, value in patches:
        tree: dict[str, Any] = {}
        set_dotted(tree, key, value)
        config = deep_merge(config, tree)
    config["seed"] = int(params["seed"])
    config.pop("versions", None)
    return config


def validate_points(sweep: Sweep) -> None:
    """Checks the config of every grid point and of each domain's listed values or
    bounds, and builds each distinct environment config once."""
    from hydroarm.envs import native_batch

    keys = list(sweep.space)
    # Every listed value of a grid or choice, and both bounds of a range.
    axes = [list(sweep.space[k].values) for k in keys]
    checked_env: set[str] = set()
    for combo in itertools.product(*axes):
        params = dict(zip(keys, combo, strict=True))
        params["seed"] = sweep.seeds[0]
        config = trial_config(sweep, params)
        where = f"{sweep.path} at {json.dumps(params, default=str)}"
        try:
            check_keys(config, where)
        except ConfigKeyError as exc:
            raise SweepError(str(exc)) from exc
        if sweep.scheduler is not None and not (
            int(config["eval_freq"]) > 0 and int(config["eval_episodes"]) > 0
        ):
            raise SweepError(
                f"{where}: scheduler: ASHA needs evaluations, but eval_freq = "
                f"{config['eval_freq']} and eval_episodes = {config['eval_episodes']}"
            )
        task, patch = native_patch(config["env_id"], config.get("env_kwargs") or {})
        text = json.dumps(patch, sort_keys=True, default=repr)
        if text in checked_env:
            continue
        checked_env.add(text)
        try:
            native_batch(1, task, **patch)
        except Exception as exc:
            raise SweepError(f"{where}: env_kwargs: {exc}") from exc


# ---------------------------------------------------------------------------
# Trials (run on the Ray workers)


def _node_id() -> str:
    import ray

    return str(ray.get_runtime_context().get_node_id())


def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str) + "\n")
    os.replace(tmp, path)


def _finished_record(folder: Path, params: Mapping[str, Any]) -> dict[str, Any] | None:
    """The trial record of ``folder`` if that trial finished with these parameters."""
    path = folder / "trial.json"
    if not path.exists():
        return None
    record: dict[str, Any] = json.loads(path.read_text())
    if record.get("status") != "TERMINATED" or record.get("params") != json.loads(
        json.dumps(params, default=str)
    ):
        return None
    if record.get("mean_abs_error") is None:
        return None
    return record


def sweep_trial(params: dict[str, Any], *, sweep: Sweep, out: str) -> None:
    """One sweep trial: trains ``trial_config`` into ``out/runs/<trial_id>/``."""
    from ray import tune

    from agents.train import train  # it trains on one torch thread

    trial_id = tune.get_context().get_trial_id()
    folder = Path(out) / "runs" / trial_id
    folder.mkdir(parents=True, exist_ok=True)
    done = _finished_record(folder, params)
    if done is not None:
        # A resumed sweep whose state was saved before this trial's end was:
        # the run folder is complete, so its figures are reported, not redone.
        tune.report({k: done[k] for k in ("mean_abs_error", "energy", "steps", "node_id")})
        return
    record: dict[str, Any] = {
        "trial_id": trial_id,
        "node_id": _node_id(),
        "status": "RUNNING",
        "params": params,
    }
    _write_json(folder / "trial.json", record)
    start = time.perf_counter()

    def report(last: Mapping[str, float]) -> None:
        tune.report(
            {
                "mean_abs_error": float(last["best_tracking_mean_abs"]),
                "last_mean_abs_error": float(last["tracking_mean_abs"]),
                "energy": float(last["best_energy"]),
                "last_energy": float(last["energy"]),
                "steps": int(last["timesteps"]),
                "node_id": record["node_id"],
            }
        )

    try:
        config = trial_config(sweep, params)
        train(config, folder, progress=False, report=report)
        info = json.loads((folder / "train_info.json").read_text())
    except Exception as exc:
        record.update(
            status="ERROR",
            error=f"{type(exc).__name__}: {exc}",
            traceback=traceback.format_exc(),
            wall_s=time.perf_counter() - start,
        )
        _write_json(folder / "trial.json", record)
        raise
    best = info.get("best_eval_tracking_mean_abs")
    record.update(
        status="TERMINATED",
        mean_abs_error=best,
        energy=info.get("best_eval_energy"),
        steps=info["timesteps"],
        wall_s=time.perf_counter() - start,
        train_wall_s=info["wall_time_s"],
    )
    _write_json(folder / "trial.json", record)
    if best is None:
        # No evaluation ran (eval_freq 0): report the budget spent only.
        tune.report({"steps": int(info["timesteps"]), "node_id": record["node_id"]})


# ---------------------------------------------------------------------------
# Tables


def _flat(value: Any) -> Any:
    if isinstance(value, (dict, list)):
        return json.dumps(value, sort_keys=True)
    return value


def write_csv(path: Path, rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> None:
    """Rows as CSV with ``columns`` first, then any other key in first-seen order."""
    cols = list(columns)
    for row in rows:
        cols.extend(k for k in row if k not in cols)
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow({k: _flat(row.get(k, "")) for k in cols})


def read_csv(path: Path) -> list[dict[str, str]]:
    """``trials.csv`` as a list of rows (strings)."""
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def summary_rows(
    rows: Sequence[Mapping[str, Any]], keys: Sequence[str], metrics: Sequence[str]
) -> list[dict[str, Any]]:
    """Per configuration (the values of ``keys``): trials, finished seeds, and each
    metric's mean and 95 % CI half-width over the finished trials' seeds."""
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(json.dumps([_flat(row.get(k)) for k in keys]), []).append(row)
    out = []
    for rs in groups.values():
        done = [r for r in rs if r.get("status") == "TERMINATED" and _num(r.get(metrics[0]))]
        entry: dict[str, Any] = {k: rs[0].get(k) for k in keys}
        entry["trials"] = len(rs)
        entry["seeds"] = sorted(int(r["seed"]) for r in done)
        for m in metrics:
            vals = [float(r[m]) for r in done if _num(r.get(m))]
            entry[m] = mean_ci(vals) if vals else (math.nan, math.nan)
        out.append(entry)
    return out


def _num(value: Any) -> bool:
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def format_summary(
    title: str, entries: Sequence[Mapping[str, Any]], keys: Sequence[str], metrics: Sequence[str]
) -> str:
    """The summary as Markdown: a row per configuration, mean ± 95 % CI over seeds."""
    head = [*keys, "seeds", *[f"{m} (mean ± 95 % CI)" for m in metrics]]
    lines = [f"# {title}", "", "| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for e in entries:
        cells = [str(_flat(e[k])) for k in keys]
        cells.append(f"{len(e['seeds'])}/{e['trials']} ({', '.join(map(str, e['seeds']))})")
        for m in metrics:
            mean, ci = e[m]
            cells.append("–" if math.isnan(mean) else f"{mean:.4g} ± {ci:.2g}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------
# The sweep driver


SWEEP_COLUMNS = ("trial_id", "status", "node_id", "seed")
SWEEP_METRICS = ("mean_abs_error", "energy", "steps", "wall_s")


def _experiment_dir(out: Path, name: str) -> Path:
    return out.resolve() / "tune" / name


def _trial_rows(results: Any, out: Path, searched: Sequence[str]) -> list[dict[str, Any]]:
    """A row per Tune trial: status and config from Tune, figures from the trial's
    own ``trial.json`` (its last report where the trial was stopped early)."""
    from ray.tune import ExperimentAnalysis

    analysis = ExperimentAnalysis(results.experiment_path)
    rows = []
    for trial in analysis.trials:
        record_path = out / "runs" / trial.trial_id / "trial.json"
        record = json.loads(record_path.read_text()) if record_path.exists() else {}
        last = trial.last_result or {}
        row: dict[str, Any] = {
            "trial_id": trial.trial_id,
            "status": trial.status,
            "node_id": record.get("node_id", last.get("node_id", "")),
            "seed": trial.config.get("seed"),
        }
        for key in searched:
            row[key] = trial.config.get(key)
        for m in ("mean_abs_error", "energy", "steps"):
            row[m] = record.get(m, last.get(m, ""))
        row["wall_s"] = record.get("wall_s", last.get("time_total_s", ""))
        error = record.get("error", "")
        if trial.status == "ERROR" and not error:
            error = _error_text(trial)
        row["error"] = error
        row["run_folder"] = str(out / "runs" / trial.trial_id)
        rows.append(row)
    rows.sort(key=lambda r: str(r["trial_id"]))
    return rows


def _error_text(trial: Any) -> str:
    err = trial.get_error()
    text = str(err) if err is not None else "trial failed"
    return text.strip().splitlines()[-1] if text.strip() else "trial failed"


def run_sweep(
    sweep_file: Path, out: Path, address: str | None = None, resume: bool = False
) -> list[dict[str, Any]]:
    """Runs the sweep (or resumes it) and writes ``out/trials.csv`` and ``out/summary.md``."""
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler

    from agents import ray_setup

    sweep = load_sweep(sweep_file)
    out = out.resolve()
    exp = _experiment_dir(out, "sweep")
    if exp.exists() and not resume:
        raise SweepError(f"{out} already holds a sweep; pass --resume to continue it")
    if resume and not exp.exists():
        raise SweepError(f"--resume: {out} holds no sweep to resume")
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.yml").write_text(Path(sweep_file).read_text())
    ray_setup.init(address)
    import agents.tune as module  # by reference, so workers import it from py_modules

    sweep = module.load_sweep(sweep_file)
    trainable = tune.with_resources(
        tune.with_parameters(module.sweep_trial, sweep=sweep, out=str(out)),
        {"cpu": sweep.cpus},
    )
    if resume:
        tuner = tune.Tuner.restore(
            str(exp), trainable, resume_unfinished=True, resume_errored=False
        )
    else:
        param_space: dict[str, Any] = {k: d.tune() for k, d in sweep.space.items()}
        param_space["seed"] = tune.grid_search(sweep.seeds)
        scheduler = None
        if sweep.scheduler is not None:
            scheduler = ASHAScheduler(
                time_attr="steps",
                max_t=max(sweep.timesteps, 1),
                grace_period=int(sweep.scheduler.get("grace_period", sweep.timesteps // 4 or 1)),
                reduction_factor=float(sweep.scheduler.get("reduction_factor", 2)),
            )
        tuner = tune.Tuner(
            trainable,
            param_space=param_space,
            tune_config=tune.TuneConfig(
                metric="mean_abs_error" if scheduler is not None else None,
                mode="min" if scheduler is not None else None,
                scheduler=scheduler,
                num_samples=sweep.num_samples,
            ),
            run_config=tune.RunConfig(
                name="sweep",
                storage_path=str(out / "tune"),
                failure_config=tune.FailureConfig(max_failures=0),
                verbose=1,
            ),
        )
    results = tuner.fit()
    searched = sweep.searched
    rows = _trial_rows(results, out, searched)
    write_csv(out / "trials.csv", rows, [*SWEEP_COLUMNS, *searched, *SWEEP_METRICS, "error"])
    entries = summary_rows(rows, searched, SWEEP_METRICS)
    (out / "summary.md").write_text(
        format_summary(
            f"Sweep {sweep.path.name}: mean ± 95 % CI over seeds", entries, searched, SWEEP_METRICS
        )
    )
    return rows


# ---------------------------------------------------------------------------
# Gains tuning


TUNING_SEED = 20_000
"""First seed of the tuning episodes: disjoint from ``evaluate.py``'s (10 000 + k,
k < 10 000) and from the training evaluations' (1 000 000 + i)."""

OBJECTIVES = ("error", "energy", "constrained")

# name -> (section, field, joint or None, bounds, log scale). The bounds are
# a factor of 10 either way of the paper's values (its Table 3; docs/model.md
# §9–§10), within each parameter's domain.
GAIN_SPACE: dict[str, tuple[str, str, int | None, tuple[float, float], bool]] = {
    "observer.k1": ("observer_params", "k1", None, (18.0, 1800.0), True),
    "observer.k2": ("observer_params", "k2", None, (1688.0, 168_800.0), True),
    "observer.k3": ("observer_params", "k3", None, (3000.0, 300_000.0), True),
    "law.k1_1": ("law_params", "k1", 0, (6.0, 600.0), True),
    "law.k1_2": ("law_params", "k1", 1, (6.0, 600.0), True),
    "law.k2_1": ("law_params", "k2", 0, (6.0, 600.0), True),
    "law.k2_2": ("law_params", "k2", 1, (6.0, 600.0), True),
    "law.epsilon": ("law_params", "epsilon", None, (0.1, 100.0), True),
    "law.psi": ("law_params", "psi", None, (0.5, 50.0), True),
    "law.varpi": ("law_params", "varpi", None, (8.0, 800.0), True),
    "limiter.mu": ("limiter", "mu", None, (500.0, 50_000.0), True),
}
VELOCITIES = ("xhat1_dot", "xhat2")


def gain_params(sample: Mapping[str, Any], defaults: Mapping[str, Any]) -> dict[str, Any]:
    """A search sample as environment keywords ``observer_params``, ``law_params``,
    ``limiter``, ``velocity`` (the defaults' other fields kept)."""
    out: dict[str, Any] = {
        "observer_params": dict(defaults["observer_params"]),
        "law_params": copy.deepcopy(dict(defaults["law_params"])),
        "limiter": dict(defaults["limiter"]),
        "velocity": str(sample.get("velocity", defaults["velocity"])),
    }
    for name, (section, key, joint, _, _) in GAIN_SPACE.items():
        if name not in sample:
            continue
        value = float(sample[name])
        if joint is None:
            out[section][key] = value
        else:
            out[section][key][joint] = value
    return out


def _controller_defaults() -> dict[str, Any]:
    from agents.evaluate import TUNED_PARAMS
    from hydroarm.envs import default_config

    cfg = default_config("tracking", "residual")
    return {k: cfg[k] for k in TUNED_PARAMS}


def paper_sample() -> dict[str, Any]:
    """The paper's parameters as a search sample (TPE's first point)."""
    d = _controller_defaults()
    sample: dict[str, Any] = {"velocity": d["velocity"]}
    for name, (section, key, joint, _, _) in GAIN_SPACE.items():
        value = d[section][key]
        sample[name] = float(value if joint is None else value[joint])
    return sample


def episode_figures(
    scenario_set: str,
    baseline: str,
    params: Mapping[str, Any],
    seeds: Sequence[int],
    overrides: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Mean |e| (both joints), energy (both joints) and divergences of ``baseline``
    with ``params`` on ``seeds`` of ``scenario_set`` (its keywords merged with
    ``overrides``), each a native-batch episode."""
    from agents.evaluate import set_kwargs

    env_id, kwargs = set_kwargs(scenario_set, overrides)
    kwargs = {**kwargs, **params, "control": "residual", "baseline": baseline}
    eps = run_episodes(env_id, kwargs, zero_policy, seeds, batch=max(len(seeds), 1))
    errors = [float(np.mean(e.metrics["tracking_mean_abs"])) for e in eps]
    energies = [float(np.sum(e.metrics["energy"])) for e in eps]
    return {
        "mean_abs_error": float(np.mean(errors)),
        "energy": float(np.mean(energies)),
        "diverged": int(sum(e.diverged for e in eps)),
        "episodes": len(eps),
    }


def objective_value(
    objective: str, figures: Mapping[str, Any], energy_limit: float
) -> tuple[float, bool]:
    """The value to minimise and whether the trial is feasible.

    ``error``: mean |e|; ``energy``: energy; ``constrained``: mean |e|, with
    the relative excess over ``energy_limit`` (the untuned baseline's energy)
    as a penalty factor ``1 + 10 · excess`` and the trial infeasible. A
    diverged episode adds 1 rad per diverged fraction.
    """
    e = float(figures["mean_abs_error"])
    energy = float(figures["energy"])
    penalty = figures["diverged"] / max(figures["episodes"], 1)
    feasible = figures["diverged"] == 0
    if objective == "error":
        return e + penalty, feasible
    if objective == "energy":
        return energy * (1 + penalty), feasible
    excess = max(0.0, energy / energy_limit - 1.0)
    return e * (1.0 + 10.0 * excess) + penalty, feasible and excess == 0.0


def gains_trial(
    sample: dict[str, Any],
    *,
    scenario_set: str,
    baseline: str,
    seeds: list[int],
    objective: str,
    energy_limit: float,
    overrides: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """One gains trial: ``episode_figures`` of the sampled parameters, and the objective."""
    start = time.perf_counter()
    params = gain_params(sample, _controller_defaults())
    try:
        figures = episode_figures(scenario_set, baseline, params, seeds, overrides)
    except Exception as exc:  # an invalid combination: refused, not a crash
        figures = {
            "mean_abs_error": math.nan,
            "energy": math.nan,
            "diverged": len(seeds),
            "episodes": len(seeds),
            "error": f"{type(exc).__name__}: {exc}",
        }
        value, feasible = 1e9, False
    else:
        value, feasible = objective_value(objective, figures, energy_limit)
    return {
        **figures,
        "objective": value,
        "feasible": feasible,
        "node_id": _node_id(),
        "wall_s": time.perf_counter() - start,
    }


def pareto_front(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the points no other point beats in both coordinates (both minimised)."""
    front = []
    for i, (a, b) in enumerate(points):
        dominated = any(
            (c <= a and d <= b) and (c < a or d < b) for j, (c, d) in enumerate(points) if j != i
        )
        if not dominated:
            front.append(i)
    return sorted(front, key=lambda i: points[i][0])


def plot_pareto(
    path: Path,
    rows: Sequence[Mapping[str, Any]],
    untuned: Mapping[str, Any],
    best: Mapping[str, Any] | None,
    title: str,
) -> None:
    """Error against energy of every finished trial, the Pareto front, the untuned
    baseline and the chosen controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = [
        (float(r["mean_abs_error"]), float(r["energy"]))
        for r in rows
        if _num(r.get("mean_abs_error")) and _num(r.get("energy")) and not int(r["diverged"])
    ]
    fig, ax = plt.subplots(figsize=(7, 5))
    if pts:
        x, y = np.array(pts).T
        ax.scatter(x * 1e3, y, s=12, alpha=0.5, label="trials")
        front = pareto_front(pts)
        ax.plot(x[front] * 1e3, y[front], "r.-", label="Pareto front")
    ax.scatter(
        [untuned["mean_abs_error"] * 1e3],
        [untuned["energy"]],
        marker="*",
        s=150,
        c="k",
        label="paper gains",
        zorder=5,
    )
    ax.axhline(untuned["energy"], color="k", lw=0.7, ls="--")
    if best is not None:
        ax.scatter(
            [best["mean_abs_error"] * 1e3],
            [best["energy"]],
            marker="D",
            s=60,
            c="tab:green",
            label="best",
            zorder=6,
        )
    ax.set_xscale("log")
    ax.set_xlabel("mean |e| over both joints (mrad)")
    ax.set_ylabel("energy, both joints (J)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_gains(
    scenario_set: str,
    baseline: str,
    trials: int,
    episodes: int,
    out: Path,
    *,
    objective: str = "constrained",
    address: str | None = None,
    seed: int = 0,
    concurrency: int | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Tunes ``baseline``'s parameters on ``scenario_set`` (its keywords merged
    with ``env_kwargs``); writes ``best.yml``, ``trials.csv`` and ``pareto.png``
    in ``out``; returns the best entry."""
    import yaml  # type: ignore[import-untyped]
    from ray import tune
    from ray.tune.search import ConcurrencyLimiter
    from ray.tune.search.optuna import OptunaSearch

    import hydroarm
    from agents import ray_setup
    from agents.evaluate import SCENARIO_SETS

    if scenario_set not in SCENARIO_SETS:
        raise SweepError(f"--set {scenario_set!r}: expected one of {', '.join(SCENARIO_SETS)}")
    if baseline not in hydroarm.list_baselines():
        raise SweepError(f"--baseline {baseline!r}: expected one of hydroarm.list_baselines()")
    if objective not in OBJECTIVES:
        raise SweepError(f"--objective {objective!r}: expected one of {', '.join(OBJECTIVES)}")
    if trials < 1 or episodes < 1:
        raise SweepError(f"--trials and --episodes must be >= 1, got {trials} and {episodes}")
    overrides = dict(env_kwargs or {})
    tuned_keys = sorted(set(overrides) & set(_controller_defaults()))
    if tuned_keys:
        raise SweepError(f"--env-kwargs {tuned_keys[0]}: a tuned parameter, not a scenario keyword")
    out = out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    seeds = [TUNING_SEED + k for k in range(episodes)]
    untuned = episode_figures(scenario_set, baseline, _controller_defaults(), seeds, overrides)
    ray_setup.init(address)
    import agents.tune as module  # by reference, so workers import it from py_modules

    space: dict[str, Any] = {
        name: (tune.loguniform(*b) if log else tune.uniform(*b))
        for name, (_, _, _, b, log) in GAIN_SPACE.items()
    }
    space["velocity"] = tune.choice(list(VELOCITIES))
    searcher = OptunaSearch(
        metric="objective", mode="min", seed=seed, points_to_evaluate=[paper_sample()]
    )
    import ray

    cpus = int(ray.cluster_resources().get("CPU", 1))
    search = ConcurrencyLimiter(searcher, max_concurrent=concurrency or max(cpus, 1))
    trainable = tune.with_resources(
        tune.with_parameters(
            module.gains_trial,
            scenario_set=scenario_set,
            baseline=baseline,
            seeds=seeds,
            objective=objective,
            energy_limit=untuned["energy"],
            overrides=overrides,
        ),
        {"cpu": 1},
    )
    tuner = tune.Tuner(
        trainable,
        param_space=space,
        tune_config=tune.TuneConfig(search_alg=search, num_samples=trials),
        run_config=tune.RunConfig(
            name="gains",
            storage_path=str(out / "tune"),
            verbose=1,
            failure_config=tune.FailureConfig(max_failures=0),
        ),
    )
    results = tuner.fit()
    rows = []
    for r in (results[i] for i in range(len(results))):
        m = r.metrics or {}
        row: dict[str, Any] = {
            "trial_id": m.get("trial_id", ""),
            "status": "ERROR" if r.error is not None else "TERMINATED",
            "node_id": m.get("node_id", ""),
            "seed": seeds[0],
        }
        row.update({k: (r.config or {}).get(k) for k in [*GAIN_SPACE, "velocity"]})
        for k in ("mean_abs_error", "energy", "diverged", "objective", "feasible", "wall_s"):
            row[k] = m.get(k, "")
        row["error"] = m.get("error", "" if r.error is None else str(r.error).splitlines()[-1])
        rows.append(row)
    rows.sort(key=lambda r: str(r["trial_id"]))
    write_csv(
        out / "trials.csv",
        rows,
        [
            *SWEEP_COLUMNS,
            *GAIN_SPACE,
            "velocity",
            "mean_abs_error",
            "energy",
            "diverged",
            "objective",
            "feasible",
            "wall_s",
            "error",
        ],
    )
    ok = [r for r in rows if r["feasible"] is True and _num(r["objective"])]
    pool = ok or [r for r in rows if _num(r["objective"])]
    best_row = min(pool, key=lambda r: float(r["objective"])) if pool else None
    best: dict[str, Any] | None = None
    if best_row is not None:
        sample = {k: best_row[k] for k in [*GAIN_SPACE, "velocity"]}
        best = {
            "name": f"tuned-{baseline}",
            "baseline": baseline,
            "set": scenario_set,
            **({"env_kwargs": overrides} if overrides else {}),
            "objective": objective,
            "feasible": bool(best_row["feasible"]),
            "tuning_seeds": [seeds[0], seeds[-1]],
            "trials": len(rows),
            "params": gain_params(sample, _controller_defaults()),
            "metrics": {
                "mean_abs_error": float(best_row["mean_abs_error"]),
                "energy": float(best_row["energy"]),
            },
            "untuned": {
                "mean_abs_error": untuned["mean_abs_error"],
                "energy": untuned["energy"],
            },
        }
        with open(out / "best.yml", "w", encoding="utf-8") as f:
            yaml.safe_dump(best, f, sort_keys=False)
    plot_pareto(
        out / "pareto.png",
        rows,
        untuned,
        None if best is None else best["metrics"],
        f"{baseline} on {scenario_set}: {len(rows)} trials, {episodes} episodes each "
        f"(seeds {seeds[0]}–{seeds[-1]}), objective {objective}",
    )
    return best or {}


# ---------------------------------------------------------------------------
# Command line


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("sweep", help="a Ray Tune sweep of train.py runs")
    s.add_argument("sweep_file", type=Path, help="the sweep file (YAML)")
    s.add_argument("--out", type=Path, required=True, help="output folder")
    s.add_argument("--address", help="Ray cluster address (default: RAY_ADDRESS or local)")
    s.add_argument("--resume", action="store_true", help="continue an interrupted sweep")
    g = sub.add_parser("gains", help="tune a baseline's parameters on a scenario set")
    g.add_argument("--set", dest="scenario_set", required=True, help="paper, tracking or hard")
    g.add_argument("--baseline", default="fteso-gftsmc", help="baseline name")
    g.add_argument("--trials", type=int, default=100, help="number of trials")
    g.add_argument("--episodes", type=int, default=16, help="episodes per trial")
    g.add_argument("--objective", choices=OBJECTIVES, default="constrained")
    g.add_argument("--out", type=Path, required=True, help="output folder")
    g.add_argument("--address", help="Ray cluster address (default: RAY_ADDRESS or local)")
    g.add_argument("--seed", type=int, default=0, help="seed of the TPE sampler")
    g.add_argument("--concurrency", type=int, help="trials at a time (default: the CPUs)")
    add_key_value_option(
        g, "--env-kwargs", "override the set's environment keywords (e.g. ou_generator=chacha8)"
    )
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    from agents.ray_setup import AddressError

    args = parse_args(argv)
    try:
        if args.command == "sweep":
            rows = run_sweep(args.sweep_file, args.out, args.address, args.resume)
            failed = sum(r["status"] == "ERROR" for r in rows)
            print(
                f"[tune] {len(rows)} trials ({failed} failed); "
                f"{args.out / 'trials.csv'}, {args.out / 'summary.md'}",
                flush=True,
            )
        else:
            try:
                env_kwargs = parse_kwargs(args.env_kwargs)
            except ValueError as exc:
                raise SweepError(f"--env-kwargs: {exc}") from exc
            best = run_gains(
                args.scenario_set,
                args.baseline,
                args.trials,
                args.episodes,
                args.out,
                objective=args.objective,
                address=args.address,
                seed=args.seed,
                concurrency=args.concurrency,
                env_kwargs=env_kwargs,
            )
            print(f"[tune] best: {json.dumps(best.get('metrics'))}; {args.out / 'best.yml'}")
    except (SweepError, AddressError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    # Run as agents.tune, so that what the trials receive pickles by reference
    # to a module the workers import (the agents package reaches them through
    # the runtime environment's py_modules).
    from agents.tune import main as _main

    raise SystemExit(_main())
