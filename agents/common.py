"""Shared pieces of ``agents/train.py`` and ``agents/evaluate.py``.

- the registered ids and the native task / control mode each one stands for;
- ``--env-kwargs key=value`` parsing (YAML scalars or JSON, dotted keys);
- run configuration files: loading, defaults, validation (unknown keys are
  rejected with the key's name);
- :func:`make_vec_env`: ``hydroarm.sb3.make_vec_env`` (an SB3 ``VecEnv`` over
  one native batch);
- :func:`run_episodes`: closed-loop episodes on fixed seeds over the native
  batch, returning each episode's ``episode_metrics`` (the metric keys of
  ``hydroarm.EvaluationResult.metrics``) and optionally the error trace.
"""

from __future__ import annotations

import argparse
import copy
import inspect
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, cast

import gymnasium as gym
import numpy as np
import yaml  # type: ignore[import-untyped]
from numpy.typing import NDArray
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

import hydroarm.envs  # noqa: F401 (registers the ids)
import hydroarm.sb3
from hydroarm.envs import NativeOutputs, RenderState, native_batch

AGENTS_DIR = Path(__file__).resolve().parent
CONFIG_DIR = AGENTS_DIR / "configs"

ALGOS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC, "td3": TD3}

# id -> (native task, default control mode), from the registration.
ENV_TASKS: dict[str, tuple[str, str]] = {
    spec.id: (str(spec.kwargs["task"]), str(spec.kwargs["control"]))
    for spec in gym.registry.values()
    if spec.id.startswith("hydroarm/") and "task" in spec.kwargs
}

# The short task names of the configuration files: agents/configs/<algo>_<task>.yml.
CONFIG_TASKS: dict[str, str] = {
    "hydroarm/Tracking-v0": "tracking",
    "hydroarm/ResidualTracking-v0": "residual_tracking",
    "hydroarm/PaperTracking-v0": "paper_tracking",
    "hydroarm/GainScheduling-v0": "gains_tracking",
    "hydroarm/ResidualGainScheduling-v0": "gains_residual_tracking",
}

# The metrics the tables report, per joint.
TABLE_METRICS: tuple[str, ...] = (
    "tracking_mean_abs",
    "tracking_rms",
    "peak_torque",
    "energy",
    "chattering",
)

RECOVERY_METRICS: tuple[str, ...] = ("recovery_mean", "recovery_max")
"""The disturbance recovery times (s, per joint; docs/model.md §13). An episode
without an impulse reports NaN; the summaries average over the episodes with one."""

# Keys of a run configuration besides the algorithm's own hyperparameters.
META_KEYS: dict[str, str] = {
    "algo": "ppo, sac or td3",
    "env_id": "a registered hydroarm id",
    "n_envs": "environments of the training batch",
    "n_timesteps": "total agent steps of training",
    "seed": "seed of the algorithm and the training environments",
    "policy": "SB3 policy name, e.g. MlpPolicy",
    "normalize": "VecNormalize keyword arguments, true, or false",
    "env_kwargs": "keyword arguments of the environment (its config fields)",
    "eval_freq": "agent steps between evaluations (0: none)",
    "eval_episodes": "episodes per evaluation, on fixed seeds",
    "eval_seed": "first seed of the evaluation episodes",
    "checkpoint_freq": "agent steps between checkpoints (0: none)",
    "max_wall_time": "seconds of training after which it stops (null: no limit)",
    "versions": "package versions of the run that wrote this file (informative)",
}

# Constructor arguments the script sets itself, not hyperparameters.
_RESERVED = {"self", "policy", "env", "tensorboard_log", "seed", "verbose", "_init_setup_model"}


class ConfigKeyError(ValueError):
    """A run configuration has a key that is neither a meta key nor a hyperparameter."""


def hyperparameter_names(algo: str) -> set[str]:
    """The constructor arguments of ``algo`` a configuration may set."""
    cls = ALGOS[algo]
    return set(inspect.signature(cls.__init__).parameters) - _RESERVED


def parse_value(text: str) -> Any:
    """A command-line value as YAML (which covers JSON): ``1e-4``, ``true``, ``[0, 1]``."""
    value = yaml.safe_load(text)
    # YAML 1.1 reads `1e-4` as a string; accept it as a number.
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def set_dotted(target: dict[str, Any], key: str, value: Any) -> None:
    """``target["a"]["b"] = value`` for ``key = "a.b"``, creating dicts on the way."""
    parts = key.split(".")
    node = target
    for part in parts[:-1]:
        child = node.get(part)
        if not isinstance(child, dict):
            child = {}
            node[part] = child
        node = child
    node[parts[-1]] = value


def add_key_value_option(parser: argparse.ArgumentParser, flag: str, help: str) -> None:
    """A ``--flag KEY=VALUE ...`` option (repeatable; parse it with :func:`parse_kwargs`)."""
    parser.add_argument(
        flag, nargs="+", default=[], action="extend", metavar="KEY=VALUE", help=help
    )


def parse_kwargs(items: Iterable[str]) -> dict[str, Any]:
    """``["reward.w_u=0.1", "control=residual"]`` → a nested dict."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ValueError(f"expected key=value, got {item!r}")
        set_dotted(out, key.strip(), parse_value(text))
    return out


def deep_merge(base: Mapping[str, Any], patch: Mapping[str, Any]) -> dict[str, Any]:
    """``patch`` merged into a copy of ``base``, mappings key by key.

    A mapping with a ``kind`` that differs from the base's replaces it whole
    (the native configuration merges tagged objects the same way).
    """
    out = copy.deepcopy(dict(base))
    for key, value in patch.items():
        old = out.get(key)
        if (
            isinstance(old, Mapping)
            and isinstance(value, Mapping)
            and old.get("kind", value.get("kind")) == value.get("kind", old.get("kind"))
        ):
            out[key] = deep_merge(old, value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def load_yaml(path: str | Path) -> dict[str, Any]:
    """A YAML mapping from ``path``."""
    with open(path, encoding="utf-8") as f:
        data = yaml.safe_load(f)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigKeyError(f"{path}: expected a mapping at the top level")
    return cast(dict[str, Any], data)


def check_keys(config: Mapping[str, Any], source: str = "config") -> None:
    """Rejects any key that is neither a meta key nor a hyperparameter of the algorithm."""
    algo = config.get("algo")
    if algo not in ALGOS:
        raise ConfigKeyError(f"{source}: `algo` = {algo!r}: expected one of {', '.join(ALGOS)}")
    allowed = set(META_KEYS) | hyperparameter_names(str(algo))
    for key in config:
        if key not in allowed:
            raise ConfigKeyError(
                f"{source}: unknown key {key!r} for algo {algo!r}; expected one of: "
                + ", ".join(sorted(allowed))
            )
    env_id = config.get("env_id")
    if env_id not in ENV_TASKS:
        raise ConfigKeyError(
            f"{source}: `env_id` = {env_id!r}: expected one of {', '.join(ENV_TASKS)}"
        )


def default_config_path(algo: str, env_id: str) -> Path:
    """``agents/configs/<algo>_<task>.yml``."""
    return CONFIG_DIR / f"{algo}_{CONFIG_TASKS[env_id]}.yml"


def task_and_control(env_id: str, env_kwargs: Mapping[str, Any]) -> tuple[str, str]:
    """The native task and the control mode of ``env_id`` with ``env_kwargs``."""
    if env_id not in ENV_TASKS:
        raise ValueError(f"unknown env id {env_id!r}; expected one of {', '.join(ENV_TASKS)}")
    task, control = ENV_TASKS[env_id]
    return task, str(env_kwargs.get("control", control))


def native_patch(env_id: str, env_kwargs: Mapping[str, Any]) -> tuple[str, dict[str, Any]]:
    """The native task and JSON patch that ``gymnasium.make(env_id, **env_kwargs)`` builds."""
    task, control = task_and_control(env_id, env_kwargs)
    patch = {k: v for k, v in env_kwargs.items() if k not in ("render_mode",)}
    patch["control"] = control
    return task, patch


def make_vec_env(env_id: str, n_envs: int, seed: int | None = None, **env_kwargs: Any) -> VecEnv:
    """``hydroarm.sb3.make_vec_env``: an SB3 ``VecEnv`` over one native batch."""
    return hydroarm.sb3.make_vec_env(env_id, n_envs, seed=seed, **env_kwargs)


class Policy(Protocol):
    """Maps one observation to one action (both 1-D float arrays)."""

    def __call__(self, obs: NDArray[np.float32], /) -> Any: ...


class BatchPolicy(Protocol):
    """Maps a batch of observations ``(n, obs_dim)`` to actions ``(n, action_dim)``."""

    batched: bool

    def __call__(self, obs: NDArray[np.float32], /) -> Any: ...


def zero_policy(obs: NDArray[np.float32]) -> NDArray[np.float64]:
    """The zero action: in residual mode, the baseline alone."""
    return np.zeros(2)


def _actions(
    policy: Callable[[NDArray[np.float32]], Any], obs: NDArray[np.float32], dim: int = 2
) -> Any:
    """``policy``'s actions ``(n, dim)`` for the observations ``obs``."""
    if getattr(policy, "batched", False):
        return np.asarray(policy(obs), dtype=np.float64).reshape(len(obs), dim)
    return np.stack([np.asarray(policy(o), dtype=np.float64).reshape(dim) for o in obs])


@dataclass
class Episode:
    """One finished episode: its seed, metrics, and (optionally) the error trace."""

    seed: int
    metrics: dict[str, list[float]]
    diverged: bool
    steps: int
    samples: int = 0
    trace: dict[str, list[float]] = field(default_factory=dict)


def run_episodes(
    env_id: str,
    env_kwargs: Mapping[str, Any],
    policy: Callable[[NDArray[np.float32]], Any],
    seeds: Sequence[int],
    *,
    batch: int = 16,
    trace_seed: int | None = None,
) -> list[Episode]:
    """Runs one episode per seed, ``batch`` environments at a time, on the native batch.

    Environment ``i`` of a batch is reset with its own seed (``reset(seeds=...)``,
    the stream ``gymnasium.make(env_id).reset(seed=s)`` uses). ``policy`` sees
    the raw observation; it is called per row unless it has ``batched = True``.
    The episode of ``trace_seed`` records ``t, e1, e2, tau1, tau2`` per agent step.
    """
    task, patch = native_patch(env_id, env_kwargs)
    patch["autoreset"] = "next_step"
    out: list[Episode] = []
    for start in range(0, len(seeds), batch):
        chunk = [int(s) for s in seeds[start : start + batch]]
        env = native_batch(len(chunk), task, **patch)
        env.reset(seeds=chunk)
        outputs = NativeOutputs.of(env)
        done = np.zeros(len(chunk), dtype=bool)
        steps = np.zeros(len(chunk), dtype=np.int64)
        diverged = np.zeros(len(chunk), dtype=bool)
        tr = chunk.index(trace_seed) if trace_seed in chunk else None
        trace: dict[str, list[float]] = {k: [] for k in ("t", "e1", "e2", "tau1", "tau2")}
        metrics: list[dict[str, list[float]]] = [{} for _ in chunk]
        samples = [0 for _ in chunk]
        limit = env.episode_steps
        while not done.all():
            a = _actions(policy, outputs.obs.copy(), env.action_dim)
            env.step(a)
            steps[~done] += 1
            if tr is not None and not done[tr]:
                r = RenderState.from_row(outputs.render_state[tr])
                trace["e1"].append(r.theta_d[0] - r.theta[0])
                trace["e2"].append(r.theta_d[1] - r.theta[1])
                trace["tau1"].append(r.tau[0])
                trace["tau2"].append(r.tau[1])
                trace["t"].append(r.t)
            ended = (outputs.terminated | outputs.truncated) & ~done
            for i in np.flatnonzero(ended):
                m = dict(env.episode_metrics(int(i)))
                samples[i] = int(m.pop("samples"))
                metrics[i] = m
                diverged[i] = bool(outputs.terminated[i])
            done |= ended
            if steps.max() > limit + 1:
                raise RuntimeError("episodes did not end within episode_steps")
        for idx, s in enumerate(chunk):
            out.append(
                Episode(
                    seed=s,
                    metrics=metrics[idx],
                    diverged=bool(diverged[idx]),
                    steps=int(steps[idx]),
                    samples=samples[idx],
                    trace=trace if idx == tr else {},
                )
            )
    return out


# Two-sided 97.5 % quantiles of Student's t for 1..30 degrees of freedom.
_T975 = (
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
    2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
)  # fmt: skip


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % confidence interval (Student's t; 0 for n = 1)."""
    x = np.asarray(values, dtype=np.float64)
    n = len(x)
    if n == 0:
        return math.nan, math.nan
    if n == 1:
        return float(x[0]), 0.0
    t = _T975[n - 2] if n - 1 <= len(_T975) else 1.96
    return float(x.mean()), float(t * x.std(ddof=1) / math.sqrt(n))


def summarize(episodes: Sequence[Episode]) -> dict[str, Any]:
    """Per metric and joint: mean, 95 % CI half-width and the per-episode values."""
    out: dict[str, Any] = {"episodes": len(episodes)}
    out["diverged"] = sum(e.diverged for e in episodes)
    for name in TABLE_METRICS:
        per_joint = []
        for j in range(2):
            values = [e.metrics[name][j] for e in episodes]
            m, h = mean_ci(values)
            per_joint.append({"mean": m, "ci95": h, "values": values})
        out[name] = per_joint
    both = [sum(e.metrics["tracking_mean_abs"]) / 2 for e in episodes]
    m, h = mean_ci(both)
    out["tracking_mean_abs_joints"] = {"mean": m, "ci95": h}
    energy = [sum(e.metrics["energy"]) for e in episodes]
    m, h = mean_ci(energy)
    out["energy_total"] = {"mean": m, "ci95": h}
    out.update(summarize_recovery(episodes))
    return out


def summarize_recovery(episodes: Sequence[Episode]) -> dict[str, Any]:
    """The recovery times per joint over the episodes that had an impulse (NaN
    values skipped; ``"episodes"`` counts those used), and the total impulses
    and unrecovered impulses. Episodes without the keys count as without impulses."""
    out: dict[str, Any] = {}
    for name in RECOVERY_METRICS:
        per_joint = []
        for j in range(2):
            values = [e.metrics.get(name, [math.nan] * 2)[j] for e in episodes]
            finite = [v for v in values if math.isfinite(v)]
            m, h = mean_ci(finite)
            per_joint.append({"mean": m, "ci95": h, "values": values, "episodes": len(finite)})
        out[name] = per_joint
    for name in ("recovery_unrecovered", "recovery_impulses"):
        out[name] = [int(sum(e.metrics.get(name, [0, 0])[j] for e in episodes)) for j in range(2)]
    return out


def mean_ci_seeds(values: NDArray[np.float64]) -> tuple[float, float]:
    """Mean and 95 % CI half-width of ``values[seed, episode]`` (the same episodes
    for every seed): the training seeds' and the episodes' intervals combined,
    ``h = sqrt(h_seeds² + h_episodes²)``, where ``h_seeds`` is the t-interval of
    the per-seed means and ``h_episodes`` that of the per-episode means."""
    x = np.asarray(values, dtype=np.float64)
    if x.shape[0] == 1:
        return mean_ci(x[0])
    _, h_seeds = mean_ci(x.mean(axis=1))
    _, h_episodes = mean_ci(x.mean(axis=0))
    return float(x.mean()), math.hypot(h_seeds, h_episodes)


def summarize_seeds(runs: Sequence[Sequence[Episode]]) -> dict[str, Any]:
    """:func:`summarize` of one configuration trained on several seeds, each run
    on the same episodes: means over seeds and episodes, intervals from
    :func:`mean_ci_seeds`; ``values`` are the per-episode means over seeds."""
    if len(runs) == 1:
        return summarize(runs[0])
    n = {len(r) for r in runs}
    if len(n) != 1:
        raise ValueError(f"the seeds of one row ran different episode counts: {sorted(n)}")
    out: dict[str, Any] = {"episodes": n.pop(), "seeds": len(runs)}
    out["diverged"] = sum(e.diverged for r in runs for e in r)

    def grid(f: Callable[[Episode], float]) -> NDArray[np.float64]:
        return np.array([[f(e) for e in r] for r in runs], dtype=np.float64)

    for name in TABLE_METRICS:
        per_joint = []
        for j in range(2):
            x = grid(lambda e, name=name, j=j: e.metrics[name][j])  # type: ignore[misc]
            m, h = mean_ci_seeds(x)
            per_joint.append({"mean": m, "ci95": h, "values": list(x.mean(axis=0))})
        out[name] = per_joint
    m, h = mean_ci_seeds(grid(lambda e: sum(e.metrics["tracking_mean_abs"]) / 2))
    out["tracking_mean_abs_joints"] = {"mean": m, "ci95": h}
    m, h = mean_ci_seeds(grid(lambda e: sum(e.metrics["energy"])))
    out["energy_total"] = {"mean": m, "ci95": h}
    # Recovery times: pooled over seeds and episodes (not every episode has one).
    out.update(summarize_recovery([e for r in runs for e in r]))
    return out
