"""Trains RLlib PPO (new API stack) on a hydroarm environment, locally or on a Ray cluster.

Each env runner holds one native batch of ``--envs-per-runner`` environments
(``gymnasium.make_vec`` through the id's ``vector_entry_point``). The plain
ids work on remote env runners: the runtime environment's worker set-up hook
(``hydroarm.envs.register_envs``) registers them in every worker process.

The run folder (``--out``) gets ``config.yml`` (``algo: rllib_ppo``, the id,
its keyword arguments and the PPO settings), ``checkpoint/`` (RLlib's
checkpoint of the algorithm, written every ``--checkpoint-every`` iterations
and at the end), ``progress.csv`` (one row per iteration: steps, sampling
rate, episode return) and ``train_info.json`` (totals and the node of each env
runner). ``agents/evaluate.py OUT`` evaluates it like an SB3 run folder.

Examples::

    python agents/rllib_train.py --env hydroarm/ResidualTracking-v0 --num-env-runners 2 \\
        --envs-per-runner 64 --iterations 20 --out runs/rllib_ppo
    python agents/rllib_train.py --env hydroarm/Tracking-v0 --address 10.0.0.1:6379 ...
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml  # type: ignore[import-untyped]

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.common import (
    ENV_TASKS,
    ConfigKeyError,
    add_key_value_option,
    parse_kwargs,
    parse_value,
)

ALGO = "rllib_ppo"
"""The ``algo`` of an RLlib run's ``config.yml``."""

CHECKPOINT = "checkpoint"
MODULE_PATH = ("learner_group", "learner", "rl_module", "default_policy")
"""Where the policy's RLModule sits inside an algorithm checkpoint."""

# PPO settings and their defaults (``--ppo key=value`` overrides them).
PPO_DEFAULTS: dict[str, Any] = {
    "lr": 3e-4,
    "gamma": 0.98,
    "lambda_": 0.95,
    "clip_param": 0.2,
    "entropy_coeff": 0.0,
    "num_epochs": 10,
    "minibatch_size": 512,
    "train_batch_size_per_learner": 4096,
    "fcnet_hiddens": [64, 64],
    "vf_share_layers": False,
}


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", dest="env_id", required=True, help="a hydroarm id")
    p.add_argument("--num-env-runners", type=int, default=1, help="remote env runners (0: local)")
    p.add_argument("--envs-per-runner", type=int, default=64, help="environments per env runner")
    p.add_argument("--iterations", type=int, default=10, help="training iterations")
    p.add_argument("--out", type=Path, required=True, help="run folder")
    p.add_argument("--address", help="Ray cluster address (default: RAY_ADDRESS or local)")
    p.add_argument("--seed", type=int, default=0, help="seed of RLlib and the environments")
    p.add_argument("--checkpoint-every", type=int, default=5, help="iterations between checkpoints")
    add_key_value_option(p, "--env-kwargs", "environment keyword arguments (YAML, dotted keys)")
    add_key_value_option(p, "--ppo", f"PPO settings: {', '.join(PPO_DEFAULTS)}")
    return p.parse_args(argv)


def ppo_settings(items: Sequence[str]) -> dict[str, Any]:
    """``PPO_DEFAULTS`` with the ``--ppo key=value`` overrides; unknown keys are refused."""
    out = dict(PPO_DEFAULTS)
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or key not in PPO_DEFAULTS:
            raise ConfigKeyError(
                f"--ppo {item!r}: expected KEY=VALUE with KEY one of {', '.join(PPO_DEFAULTS)}"
            )
        out[key] = parse_value(text)
    return out


def build_config(
    env_id: str,
    env_kwargs: Mapping[str, Any],
    num_env_runners: int,
    envs_per_runner: int,
    seed: int,
    ppo: Mapping[str, Any],
) -> Any:
    """The ``PPOConfig``: one native batch per env runner, one CPU each, a local learner."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    settings = dict(ppo)
    model = DefaultModelConfig(
        fcnet_hiddens=list(settings.pop("fcnet_hiddens")),
        vf_share_layers=bool(settings.pop("vf_share_layers")),
    )
    return (
        PPOConfig()  # type: ignore[no-untyped-call]
        .environment(env=env_id, env_config=dict(env_kwargs))
        .env_runners(
            num_env_runners=num_env_runners,
            num_envs_per_env_runner=envs_per_runner,
            num_cpus_per_env_runner=1,
            gym_env_vectorize_mode="vector_entry_point",
            rollout_fragment_length="auto",
        )
        .learners(num_learners=0)
        .training(**settings)
        .rl_module(model_config=model)
        .debugging(seed=seed)
    )


def env_runner_nodes(algo: Any) -> list[str]:
    """The Ray node of each remote env runner (the local one if there are none)."""
    import ray

    def node(_: Any) -> str:
        return str(ray.get_runtime_context().get_node_id())

    group = algo.env_runner_group
    if group.num_remote_env_runners() == 0:
        return [node(None)]
    return [str(n) for n in group.foreach_env_runner(node, local_env_runner=False)]


def _versions() -> dict[str, str]:
    import ray

    from agents.train import versions

    return {**versions(), "ray": ray.__version__}


def train(args: argparse.Namespace) -> dict[str, Any]:
    """Trains and writes the run folder; returns ``train_info``."""
    from ray.rllib.utils.metrics import (
        ENV_RUNNER_RESULTS,
        ENV_RUNNER_SAMPLING_TIMER,
        EPISODE_RETURN_MEAN,
        NUM_ENV_STEPS_SAMPLED_LIFETIME,
        TIMERS,
    )

    from agents import ray_setup

    if args.env_id not in ENV_TASKS:
        raise ConfigKeyError(f"--env {args.env_id!r}: expected one of {', '.join(ENV_TASKS)}")
    for name in ("num_env_runners", "envs_per_runner", "iterations"):
        if getattr(args, name) < (0 if name == "num_env_runners" else 1):
            raise ConfigKeyError(f"--{name.replace('_', '-')} = {getattr(args, name)} too small")
    env_kwargs = parse_kwargs(args.env_kwargs)
    ppo = ppo_settings(args.ppo)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    ray_setup.init(args.address)
    config = build_config(
        args.env_id, env_kwargs, args.num_env_runners, args.envs_per_runner, args.seed, ppo
    )
    meta = {
        "algo": ALGO,
        "env_id": args.env_id,
        "env_kwargs": env_kwargs,
        "num_env_runners": args.num_env_runners,
        "envs_per_runner": args.envs_per_runner,
        "iterations": args.iterations,
        "seed": args.seed,
        "ppo": ppo,
        "versions": _versions(),
    }
    with open(out / "config.yml", "w", encoding="utf-8") as f:
        yaml.safe_dump(meta, f, sort_keys=False)
    algo = config.build_algo()
    nodes = env_runner_nodes(algo)
    print(f"[rllib] env runners on nodes {nodes}", flush=True)
    rows: list[dict[str, Any]] = []
    start = time.perf_counter()
    for it in range(1, args.iterations + 1):
        result = algo.train()
        runners = result.get(ENV_RUNNER_RESULTS, {})
        sampling = float(result.get(TIMERS, {}).get(ENV_RUNNER_SAMPLING_TIMER, np.nan))
        steps = int(runners.get(NUM_ENV_STEPS_SAMPLED_LIFETIME, 0))
        prev = rows[-1]["env_steps"] if rows else 0
        row = {
            "iteration": it,
            "env_steps": steps,
            "iter_s": float(result.get("time_this_iter_s", np.nan)),
            "sampling_s": sampling,
            "sampled_per_s": (steps - prev) / sampling if sampling > 0 else np.nan,
            "steps_per_s": (steps - prev) / float(result.get("time_this_iter_s", np.nan)),
            "episode_return_mean": float(runners.get(EPISODE_RETURN_MEAN, np.nan)),
        }
        rows.append(row)
        print(
            f"[rllib] iter {it}: {steps} env steps, {row['steps_per_s']:.0f} steps/s "
            f"(sampling {row['sampled_per_s']:.0f}/s), return {row['episode_return_mean']:.3g}",
            flush=True,
        )
        if it % max(args.checkpoint_every, 1) == 0 or it == args.iterations:
            algo.save_to_path(str((out / CHECKPOINT).resolve()))
    wall = time.perf_counter() - start
    with open(out / "progress.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    info = {
        "wall_time_s": wall,
        "env_steps": rows[-1]["env_steps"],
        "steps_per_s": rows[-1]["env_steps"] / wall if wall > 0 else None,
        "env_runner_nodes": nodes,
        "checkpoint": str((out / CHECKPOINT).resolve()),
    }
    (out / "train_info.json").write_text(json.dumps(info, indent=2) + "\n")
    algo.stop()
    return info


class RLlibPolicy:
    """The deterministic action (the Gaussian's mean, clipped to [-1, 1]) of an
    RLlib run's checkpointed RLModule, as a batched policy on raw observations."""

    batched = True

    def __init__(self, folder: Path) -> None:
        from ray.rllib.core.rl_module.rl_module import RLModule

        path = Path(folder, CHECKPOINT, *MODULE_PATH)
        if not path.exists():
            raise FileNotFoundError(f"{folder}: no RLModule checkpoint at {path}")
        self.module = RLModule.from_checkpoint(str(path.resolve()))

    def __call__(self, obs: Any) -> Any:
        import torch

        with torch.no_grad():
            out = self.module.forward_inference({"obs": torch.as_tensor(np.asarray(obs))})
        dist = out["action_dist_inputs"].numpy()
        mean = dist[:, : dist.shape[1] // 2]
        return np.clip(mean.astype(np.float64), -1.0, 1.0)


def main(argv: Sequence[str] | None = None) -> int:
    from agents.ray_setup import AddressError

    args = parse_args(argv)
    try:
        info = train(args)
    except (ConfigKeyError, AddressError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"[rllib] {info['env_steps']} env steps in {info['wall_time_s']:.1f} s; {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
