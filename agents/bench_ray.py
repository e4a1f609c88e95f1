"""Measures what Ray costs and gives hydroarm's experiments (a benchmark, not a test).

1. Tune's overhead per trial: a sweep of ``--trials`` zero-step trials (no
   training, no evaluation) on a local instance, its wall time per trial, next
   to the time the trial function itself takes (building the SB3 model and the
   environments).
2. A sweep of ``--trials`` tiny trials on a simulated cluster of one node
   (one CPU) against two nodes (one CPU each): the wall times and their ratio.
3. RLlib PPO sampling with one env runner against two (``--envs-per-runner``
   environments each), on a local instance: env steps per second of sampling
   and of whole iterations, learner included.

Each measurement runs the user's commands (``agents/tune.py``,
``agents/rllib_train.py``) as subprocesses::

    python agents/bench_ray.py --trials 8 --out runs/bench_ray
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml  # type: ignore[import-untyped]

ROOT = Path(__file__).resolve().parent.parent

BASE: dict[str, Any] = {
    "algo": "sac",
    "env_id": "hydroarm/ResidualTracking-v0",
    "n_envs": 2,
    "seed": 0,
    "policy": "MlpPolicy",
    "normalize": False,
    "env_kwargs": {"duration": 1.0},
    "eval_freq": 100_000,
    "eval_episodes": 4,
    "checkpoint_freq": 0,
    "learning_starts": 100,
    "buffer_size": 10_000,
    "batch_size": 64,
    "policy_kwargs": {"net_arch": [32, 32]},
}


def _sweep_file(folder: Path, trials: int, timesteps: int, evaluate: bool) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    base = dict(BASE, eval_freq=BASE["eval_freq"] if evaluate else 0)
    (folder / "base.yml").write_text(yaml.safe_dump(base))
    sweep = {
        "base": "base.yml",
        "space": {"env_kwargs.residual_scale": {"grid": [1.0]}},
        "seeds": list(range(trials)),
        "trial": {"timesteps": timesteps, "cpus": 1},
    }
    path = folder / "sweep.yml"
    path.write_text(yaml.safe_dump(sweep))
    return path


def _run(argv: Sequence[str]) -> float:
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, *argv],
        check=True,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "RAY_ADDRESS": ""},
    )
    return time.perf_counter() - start


def _trial_walls(out: Path) -> list[float]:
    with open(out / "trials.csv", newline="") as f:
        return [float(r["wall_s"]) for r in csv.DictReader(f)]


def tune_overhead(folder: Path, trials: int) -> dict[str, float]:
    path = _sweep_file(folder / "zero", trials, 0, evaluate=False)
    wall = _run(["agents/tune.py", "sweep", str(path), "--out", str(folder / "zero_out")])
    inner = _trial_walls(folder / "zero_out")
    return {
        "sweep_wall_s": wall,
        "per_trial_s": wall / trials,
        "trial_function_s": sum(inner) / len(inner),
    }


def cluster_ratio(folder: Path, trials: int, timesteps: int) -> dict[str, float]:
    from ray.cluster_utils import Cluster

    out: dict[str, float] = {}
    for nodes in (1, 2):
        c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
        for _ in range(nodes - 1):
            c.add_node(num_cpus=1)
        c.wait_for_nodes()
        try:
            path = _sweep_file(folder / f"nodes{nodes}", trials, timesteps, evaluate=True)
            dest = folder / f"nodes{nodes}_out"
            out[f"{nodes}_node_s"] = _run(
                ["agents/tune.py", "sweep", str(path), "--out", str(dest), "--address", c.address]
            )
            with open(dest / "trials.csv", newline="") as f:
                out[f"{nodes}_node_ids"] = len({r["node_id"] for r in csv.DictReader(f)})
        finally:
            c.shutdown()  # type: ignore[no-untyped-call]
    out["ratio"] = out["1_node_s"] / out["2_node_s"]
    return out


def rllib_rates(folder: Path, envs: int, iterations: int) -> dict[str, float]:
    out: dict[str, float] = {}
    for runners in (1, 2):
        dest = folder / f"rllib{runners}"
        _run(
            [
                "agents/rllib_train.py",
                "--env",
                "hydroarm/ResidualTracking-v0",
                "--num-env-runners",
                str(runners),
                "--envs-per-runner",
                str(envs),
                "--iterations",
                str(iterations),
                "--checkpoint-every",
                str(iterations),
                "--out",
                str(dest),
            ]  # fmt: skip
        )
        with open(dest / "progress.csv", newline="") as f:
            rows = list(csv.DictReader(f))[1:]  # the first iteration warms up
        out[f"{runners}_runner_sampling_per_s"] = sum(
            float(r["sampled_per_s"]) for r in rows
        ) / len(rows)
        out[f"{runners}_runner_iteration_per_s"] = sum(float(r["steps_per_s"]) for r in rows) / len(
            rows
        )
    out["sampling_ratio"] = out["2_runner_sampling_per_s"] / out["1_runner_sampling_per_s"]
    return out


def main(argv: Sequence[str] | None = None) -> int:
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--trials", type=int, default=8)
    p.add_argument("--timesteps", type=int, default=2000, help="steps of each tiny trial")
    p.add_argument("--envs-per-runner", type=int, default=64)
    p.add_argument("--iterations", type=int, default=4)
    p.add_argument("--out", type=Path, default=Path("runs/bench_ray"))
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    results = {
        "tune_overhead": tune_overhead(args.out, args.trials),
        "cluster": cluster_ratio(args.out, args.trials, args.timesteps),
        "rllib": rllib_rates(args.out, args.envs_per_runner, args.iterations),
        "cpus": os.cpu_count(),
    }
    (args.out / "bench_ray.json").write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
