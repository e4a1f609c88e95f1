"""Trains a stable-baselines3 agent on a hydroarm environment.

The hyperparameters come from a YAML file (``agents/configs/<algo>_<task>.yml``,
rl-baselines3-zoo style); command-line flags override it. The run folder gets
``model.zip``, ``vecnormalize.pkl`` (when the config normalises),
``config.yml`` (everything needed to train it again:
``python agents/train.py --config OUT/config.yml``), ``env_config.json`` (the
environment's full resolved configuration), ``train_info.json`` (wall time,
steps per second, last evaluation), TensorBoard logs in ``tb/``, checkpoints
in ``checkpoints/`` and the best evaluated model in ``best/``.

Examples::

    python agents/train.py --algo sac --env hydroarm/ResidualTracking-v0 --timesteps 100000
    python agents/train.py --config agents/configs/sac_residual_tracking.yml \\
        --env-kwargs residual_scale=1.0 reward.e_scale=1e-4 --out runs/sac_res
"""

from __future__ import annotations

import argparse
import copy
import json
import platform
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
import yaml  # type: ignore[import-untyped]
from numpy.typing import NDArray
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.noise import (
    ActionNoise,
    NormalActionNoise,
    OrnsteinUhlenbeckActionNoise,
)
from stable_baselines3.common.vec_env import (
    VecEnv,
    VecMonitor,
    VecNormalize,
    unwrap_vec_normalize,
)

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import hydroarm
from agents.common import (
    ALGOS,
    CONFIG_DIR,
    ConfigKeyError,
    add_key_value_option,
    check_keys,
    deep_merge,
    default_config_path,
    load_yaml,
    make_vec_env,
    native_patch,
    parse_kwargs,
    task_and_control,
)
from hydroarm.envs import native_batch

DEFAULTS: dict[str, Any] = {
    "algo": "sac",
    "env_id": "hydroarm/ResidualTracking-v0",
    "n_envs": 4,
    "n_timesteps": 100_000,
    "seed": 0,
    "policy": "MlpPolicy",
    "normalize": False,
    "env_kwargs": {},
    "eval_freq": 20_000,
    "eval_episodes": 8,
    "eval_seed": 1_000_000,
    "checkpoint_freq": 100_000,
    "max_wall_time": None,
}

_ACTIVATIONS: dict[str, type[torch.nn.Module]] = {
    "relu": torch.nn.ReLU,
    "tanh": torch.nn.Tanh,
    "elu": torch.nn.ELU,
    "leaky_relu": torch.nn.LeakyReLU,
    "gelu": torch.nn.GELU,
}


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--algo", choices=sorted(ALGOS), help="algorithm (default: the config's)")
    p.add_argument("--env", dest="env_id", help="environment id, e.g. hydroarm/Tracking-v0")
    p.add_argument("--config", type=Path, help="YAML run configuration")
    p.add_argument("--timesteps", dest="n_timesteps", type=int, help="total agent steps")
    p.add_argument("--n-envs", dest="n_envs", type=int, help="training environments")
    p.add_argument("--seed", type=int, help="seed of the algorithm and the environments")
    add_key_value_option(
        p,
        "--env-kwargs",
        "environment keyword arguments (YAML/JSON values, dotted keys: reward.w_u=0.1)",
    )
    add_key_value_option(
        p, "--hyperparams", "algorithm hyperparameters overriding the config's (learning_rate=1e-3)"
    )
    p.add_argument("--out", type=Path, help="run folder (default runs/<algo>_<task>_<seed>)")
    p.add_argument("--eval-freq", dest="eval_freq", type=int, help="agent steps between evals")
    p.add_argument("--eval-episodes", dest="eval_episodes", type=int, help="episodes per eval")
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=sys.stderr.isatty(),
        help="show SB3's progress bar",
    )
    p.add_argument(
        "--max-wall-time",
        dest="max_wall_time",
        type=float,
        help="stop training after this many seconds (the step budget stays the upper limit)",
    )
    p.add_argument("--verbose", type=int, default=0, help="SB3 verbosity")
    return p.parse_args(argv)


def resolve_config(args: argparse.Namespace) -> dict[str, Any]:
    """The run configuration: defaults ← config file ← command-line flags."""
    if args.config is not None:
        source = str(args.config)
        file_config = load_yaml(args.config)
    else:
        algo = args.algo or DEFAULTS["algo"]
        env_id = args.env_id or DEFAULTS["env_id"]
        try:
            path = default_config_path(algo, env_id)
        except KeyError as exc:
            raise ConfigKeyError(f"unknown env id {env_id!r}") from exc
        if not path.exists():
            have = ", ".join(sorted(q.name for q in CONFIG_DIR.glob("*.yml")))
            raise ConfigKeyError(f"no config {path.name} for {algo} on {env_id}; have: {have}")
        source = str(path)
        file_config = load_yaml(path)
    config = deep_merge(DEFAULTS, file_config)
    flags = ("algo", "env_id", "n_timesteps", "n_envs", "seed", "eval_freq", "eval_episodes")
    for key in (*flags, "max_wall_time"):
        value = getattr(args, key)
        if value is not None:
            config[key] = value
    if args.env_kwargs:
        config["env_kwargs"] = deep_merge(config["env_kwargs"] or {}, parse_kwargs(args.env_kwargs))
    for key, value in parse_kwargs(args.hyperparams).items():
        old = config.get(key)
        config[key] = (
            deep_merge(old, value) if isinstance(old, dict) and isinstance(value, dict) else value
        )
    config.pop("versions", None)
    check_keys(config, source)
    return config


def _schedule(value: Any) -> Any:
    """``"lin_3e-4"`` → a linear schedule from 3e-4 to 0; anything else as it is."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])

        def linear(progress_remaining: float) -> float:
            return progress_remaining * start

        return linear
    return value


def _action_noise(spec: Any, dim: int) -> ActionNoise | None:
    if spec is None or spec is False:
        return None
    if not isinstance(spec, Mapping):
        raise ConfigKeyError(f"action_noise must be a mapping {{type, sigma}}, got {spec!r}")
    extra = set(spec) - {"type", "sigma", "theta"}
    if extra:
        raise ConfigKeyError(f"unknown key {sorted(extra)[0]!r} in action_noise")
    kind = spec.get("type", "normal")
    sigma = float(spec.get("sigma", 0.1)) * np.ones(dim)
    if kind == "normal":
        return NormalActionNoise(np.zeros(dim), sigma)
    if kind == "ornstein_uhlenbeck":
        return OrnsteinUhlenbeckActionNoise(
            np.zeros(dim), sigma, theta=float(spec.get("theta", 0.15))
        )
    raise ConfigKeyError(f"action_noise.type = {kind!r}: expected normal or ornstein_uhlenbeck")


def algo_kwargs(config: Mapping[str, Any], action_dim: int) -> dict[str, Any]:
    """The algorithm's constructor arguments from the run configuration."""
    from agents.common import META_KEYS

    out: dict[str, Any] = {}
    for key, value in config.items():
        if key in META_KEYS:
            continue
        if key == "policy_kwargs":
            value = dict(value)
            act = value.get("activation_fn")
            if isinstance(act, str):
                if act not in _ACTIVATIONS:
                    raise ConfigKeyError(
                        f"policy_kwargs.activation_fn = {act!r}: expected one of "
                        + ", ".join(_ACTIVATIONS)
                    )
                value["activation_fn"] = _ACTIVATIONS[act]
        elif key == "action_noise":
            value = _action_noise(value, action_dim)
        elif key in ("learning_rate", "clip_range"):
            value = _schedule(value)
        elif key == "train_freq" and isinstance(value, list):
            value = (int(value[0]), str(value[1]))
        out[key] = value
    return out


def normalize_kwargs(config: Mapping[str, Any]) -> dict[str, Any] | None:
    spec = config["normalize"]
    if spec is False or spec is None:
        return None
    if spec is True:
        return {}
    if not isinstance(spec, Mapping):
        raise ConfigKeyError(f"normalize must be false, true or a mapping, got {spec!r}")
    return dict(spec)


def versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3

    return {
        "hydroarm": hydroarm.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": str(torch.__version__),
        "gymnasium": gymnasium.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


def vec_episode_metrics(
    venv: VecEnv,
    act: Callable[[NDArray[Any]], NDArray[Any]],
    seed: int,
) -> list[dict[str, list[float]]]:
    """One episode per environment of ``venv``, environment ``i`` seeded ``seed + i``;
    returns each one's ``info["episode_metrics"]``."""
    venv.seed(seed)
    obs = venv.reset()
    got: list[dict[str, list[float]] | None] = [None] * venv.num_envs
    while any(g is None for g in got):
        obs, _, dones, infos = venv.step(act(cast(NDArray[Any], obs)))
        for i in np.flatnonzero(dones):
            if got[i] is None:
                got[i] = infos[i]["episode_metrics"]
    return [g for g in got if g is not None]


def _mean_abs(metrics: Sequence[Mapping[str, list[float]]]) -> float:
    return float(np.mean([np.mean(m["tracking_mean_abs"]) for m in metrics]))


def _energy(metrics: Sequence[Mapping[str, list[float]]]) -> float:
    return float(np.mean([np.sum(m["energy"]) for m in metrics]))


class WallTimeLimit(BaseCallback):
    """Stops training once ``seconds`` of wall time have passed since it started."""

    def __init__(self, seconds: float) -> None:
        super().__init__(verbose=0)
        self.seconds = seconds
        self.start = 0.0

    def _on_training_start(self) -> None:
        self.start = time.perf_counter()

    def _on_step(self) -> bool:
        if time.perf_counter() - self.start < self.seconds:
            return True
        print(f"[train] wall-time limit {self.seconds:.0f} s reached", flush=True)
        return False


class TrackingEvalCallback(BaseCallback):
    """Every ``eval_freq`` agent steps: the policy's mean |e| and energy on fixed
    seeds next to the baseline's (a residual env with zero action, the same seeds),
    logged to TensorBoard (``eval/*``) and stdout; keeps the best model in ``best/``."""

    def __init__(
        self,
        eval_env: VecEnv,
        baseline_env: VecEnv,
        eval_freq: int,
        eval_seed: int,
        best_dir: Path,
        report: Callable[[Mapping[str, float]], None] | None = None,
    ) -> None:
        super().__init__(verbose=0)
        self.report = report
        self.best_energy = np.nan
        self.eval_env = eval_env
        self.baseline_env = baseline_env
        self.eval_freq = eval_freq
        self.eval_seed = eval_seed
        self.best_dir = best_dir
        self.baseline: dict[str, float] = {}
        self.last: dict[str, float] = {}
        self.best = np.inf
        self._next = eval_freq

    def _on_training_start(self) -> None:
        zeros = np.zeros((self.baseline_env.num_envs, 2), dtype=np.float32)
        m = vec_episode_metrics(self.baseline_env, lambda obs: zeros, self.eval_seed)
        self.baseline = {"tracking_mean_abs": _mean_abs(m), "energy": _energy(m)}
        print(
            f"[eval] baseline (zero residual): mean|e| = {self.baseline['tracking_mean_abs']:.4e}"
            f" rad, energy = {self.baseline['energy']:.3f} J",
            flush=True,
        )

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.eval_freq
            self.evaluate()
        return True

    def evaluate(self) -> dict[str, float]:
        train_env = self.model.get_env()
        train_norm = None if train_env is None else unwrap_vec_normalize(train_env)
        if train_norm is not None and isinstance(self.eval_env, VecNormalize):
            # The statistics of the training env, frozen (eval env: training=False).
            self.eval_env.obs_rms = copy.deepcopy(train_norm.obs_rms)
        model = self.model

        def act(obs: NDArray[Any]) -> NDArray[Any]:
            return model.predict(obs, deterministic=True)[0]

        m = vec_episode_metrics(self.eval_env, act, self.eval_seed)
        e, energy = _mean_abs(m), _energy(m)
        b = self.baseline
        self.last = {
            "timesteps": float(self.num_timesteps),
            "tracking_mean_abs": e,
            "energy": energy,
            "baseline_tracking_mean_abs": b["tracking_mean_abs"],
            "baseline_energy": b["energy"],
        }
        for key, value in self.last.items():
            if key != "timesteps":
                self.logger.record(f"eval/{key}", value)
        self.logger.record("eval/tracking_ratio", e / b["tracking_mean_abs"])
        self.logger.dump(self.num_timesteps)
        print(
            f"[eval] {self.num_timesteps:>9} steps: mean|e| = {e:.4e} rad"
            f" (baseline {b['tracking_mean_abs']:.4e}, ratio {e / b['tracking_mean_abs']:.3f}),"
            f" energy = {energy:.3f} J (baseline {b['energy']:.3f})",
            flush=True,
        )
        if e < self.best:
            self.best = e
            self.best_energy = energy
            self.best_dir.mkdir(parents=True, exist_ok=True)
            self.model.save(self.best_dir / "model.zip")
            if train_norm is not None:
                train_norm.save(str(self.best_dir / "vecnormalize.pkl"))
        if self.report is not None:
            self.report(
                {**self.last, "best_tracking_mean_abs": self.best, "best_energy": self.best_energy}
            )
        return self.last


def build_env(config: Mapping[str, Any], n_envs: int, seed: int | None, **extra: Any) -> VecEnv:
    kwargs = deep_merge(config["env_kwargs"] or {}, extra)
    return make_vec_env(config["env_id"], n_envs, seed=seed, **kwargs)


def train(
    config: dict[str, Any],
    out: Path,
    progress: bool,
    verbose: int = 0,
    report: Callable[[Mapping[str, float]], None] | None = None,
) -> BaseAlgorithm:
    """Trains with the resolved ``config`` and writes the run folder ``out``.

    ``report``, if given, is called after every evaluation with its figures
    (``timesteps``, ``tracking_mean_abs``, ``energy``, the baseline's, and
    ``best_tracking_mean_abs`` with its ``best_energy``); ``agents/tune.py``
    reports them to Ray Tune.
    """
    torch.set_num_threads(1)
    out.mkdir(parents=True, exist_ok=True)
    algo, seed, n_envs = config["algo"], int(config["seed"]), int(config["n_envs"])
    norm = normalize_kwargs(config)
    env: VecEnv = VecMonitor(build_env(config, n_envs, seed))
    if norm is not None:
        env = VecNormalize(env, **norm)
    with open(out / "config.yml", "w", encoding="utf-8") as f:
        yaml.safe_dump({**config, "versions": versions()}, f, sort_keys=False)
    task, patch = native_patch(config["env_id"], config["env_kwargs"] or {})
    resolved = json.loads(native_batch(1, task, **patch).config)
    (out / "env_config.json").write_text(json.dumps(resolved, indent=2) + "\n")

    callbacks: list[BaseCallback] = []
    eval_cb: TrackingEvalCallback | None = None
    eval_freq, eval_episodes = int(config["eval_freq"]), int(config["eval_episodes"])
    if eval_freq > 0 and eval_episodes > 0:
        eval_env: VecEnv = build_env(config, eval_episodes, None)
        if norm is not None:
            eval_env = VecNormalize(
                eval_env,
                training=False,
                norm_obs=bool(norm.get("norm_obs", True)),
                norm_reward=False,
                clip_obs=float(norm.get("clip_obs", 10.0)),
            )
        baseline_env = build_env(config, eval_episodes, None, control="residual")
        eval_cb = TrackingEvalCallback(
            eval_env, baseline_env, eval_freq, int(config["eval_seed"]), out / "best", report
        )
        callbacks.append(eval_cb)
    if int(config["checkpoint_freq"]) > 0:
        callbacks.append(
            CheckpointCallback(
                save_freq=max(int(config["checkpoint_freq"]) // n_envs, 1),
                save_path=str(out / "checkpoints"),
                save_vecnormalize=norm is not None,
            )
        )
    if config["max_wall_time"] is not None:
        callbacks.append(WallTimeLimit(float(config["max_wall_time"])))
    action_dim = int(np.prod(env.action_space.shape or (2,)))
    model = ALGOS[algo](
        config["policy"],
        env,
        seed=seed,
        verbose=verbose,
        tensorboard_log=str(out / "tb"),
        **algo_kwargs(config, action_dim),
    )
    start = time.perf_counter()
    model.learn(
        total_timesteps=int(config["n_timesteps"]),
        callback=CallbackList(callbacks),
        progress_bar=progress,
        tb_log_name=algo,
    )
    wall = time.perf_counter() - start
    model.save(out / "model.zip")
    if isinstance(env, VecNormalize):
        env.save(str(out / "vecnormalize.pkl"))
    if eval_cb is not None:
        final = eval_cb.evaluate()
    else:
        final = {}
    info = {
        "wall_time_s": wall,
        "timesteps": int(model.num_timesteps),
        "steps_per_s": model.num_timesteps / wall if wall > 0 else None,
        "final_eval": final,
        "best_eval_tracking_mean_abs": None if eval_cb is None else eval_cb.best,
        "best_eval_energy": None if eval_cb is None else eval_cb.best_energy,
        "torch_threads": torch.get_num_threads(),
    }
    (out / "train_info.json").write_text(json.dumps(info, indent=2) + "\n")
    print(f"[train] {model.num_timesteps} steps in {wall:.1f} s; run folder {out}", flush=True)
    env.close()
    return model


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        config = resolve_config(args)
    except (ConfigKeyError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    task, control = task_and_control(config["env_id"], config["env_kwargs"] or {})
    out = args.out or Path("runs") / f"{config['algo']}_{task}_{control}_{config['seed']}"
    train(config, out, args.progress, args.verbose)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
