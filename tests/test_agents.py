"""agents/: train.py and evaluate.py with tiny budgets (in-process, a few seconds each)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import yaml

import hydroarm

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from agents import evaluate as agents_evaluate  # noqa: E402
from agents import train as agents_train  # noqa: E402
from agents.common import (  # noqa: E402
    ConfigKeyError,
    check_keys,
    deep_merge,
    parse_kwargs,
    run_episodes,
)

DURATION = 0.2  # 20 agent steps per episode
EVAL_KWARGS = [f"duration={DURATION}"]

# Tiny networks and budgets: each run takes a second or two.
TINY = {
    "sac": [
        "learning_starts=64",
        "batch_size=32",
        "buffer_size=2000",
        "policy_kwargs={net_arch: [16, 16]}",
    ],
    "ppo": ["n_steps=32", "batch_size=32", "n_epochs=1", "policy_kwargs={net_arch: [16, 16]}"],
}

RUNS = {
    "ppo_direct": ("ppo", "hydroarm/Tracking-v0"),
    "sac_direct": ("sac", "hydroarm/Tracking-v0"),
    "ppo_residual": ("ppo", "hydroarm/ResidualTracking-v0"),
    "sac_residual": ("sac", "hydroarm/ResidualTracking-v0"),
    "sac_gains": ("sac", "hydroarm/GainScheduling-v0"),
}


def _train(out: Path, algo: str, env_id: str, timesteps: int = 256) -> int:
    argv = [
        "--algo", algo,
        "--env", env_id,
        "--timesteps", str(timesteps),
        "--n-envs", "2",
        "--seed", "3",
        "--env-kwargs", f"duration={DURATION}", "reward.w_u=0.02",
        "--eval-freq", "128",
        "--eval-episodes", "2",
        "--hyperparams", *TINY[algo],
        "--out", str(out),
        "--no-progress",
    ]  # fmt: skip
    return agents_train.main(argv)


@pytest.fixture(scope="module")
def run_folders(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("runs")
    folders = {}
    for name, (algo, env_id) in RUNS.items():
        assert _train(root / name, algo, env_id) == 0
        folders[name] = root / name
    return folders


@pytest.mark.parametrize("name", list(RUNS))
def test_train_writes_a_reproducible_run_folder(run_folders: dict[str, Path], name: str) -> None:
    folder = run_folders[name]
    algo, env_id = RUNS[name]
    for f in ("model.zip", "config.yml", "vecnormalize.pkl", "env_config.json", "train_info.json"):
        assert (folder / f).is_file(), f
    assert list((folder / "tb").iterdir()), "TensorBoard logs"
    config = yaml.safe_load((folder / "config.yml").read_text())
    assert config["algo"] == algo and config["env_id"] == env_id
    assert config["seed"] == 3 and config["n_timesteps"] == 256 and config["n_envs"] == 2
    assert config["env_kwargs"]["duration"] == DURATION
    assert config["env_kwargs"]["reward"]["w_u"] == 0.02
    assert config["versions"]["hydroarm"] == hydroarm.__version__
    env_config = json.loads((folder / "env_config.json").read_text())
    assert env_config["reward"]["w_u"] == 0.02
    assert env_config["control"] == gym.spec(env_id).kwargs["control"]
    info = json.loads((folder / "train_info.json").read_text())
    assert info["timesteps"] >= 256
    final = info["final_eval"]
    assert final["tracking_mean_abs"] > 0 and final["baseline_tracking_mean_abs"] > 0
    # The folder's config.yml resolves to the same run configuration.
    args = agents_train.parse_args(["--config", str(folder / "config.yml")])
    resolved = agents_train.resolve_config(args)
    assert resolved == {k: v for k, v in config.items() if k != "versions"}


def test_evaluate_prints_the_table_and_baselines_match_hydroarm_evaluate(
    run_folders: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "results.json"
    folders = [str(run_folders[name]) for name in ("sac_residual", "ppo_direct", "sac_gains")]
    argv = [*folders, "--sets", "paper", "tracking", "hard", "--episodes", "2"]
    argv += ["--env-kwargs", *EVAL_KWARGS, "--json", str(out), "--verify"]
    argv += ["--policy", "agents.examples:proportional_residual"]
    argv += ["--markdown", str(tmp_path / "t.md"), "--plots", str(tmp_path / "plots")]
    assert agents_evaluate.main(argv) == 0
    text = capsys.readouterr().out
    assert "verify: ok" in text
    for label in (*hydroarm.PAPER_BASELINES, "sac_residual", "sac_gains", "mean|e| j1", "±"):
        assert label in text
    assert "| sac_residual |" in (tmp_path / "t.md").read_text()
    assert (tmp_path / "plots" / "hard_error.png").is_file()
    assert (tmp_path / "plots" / "paper_bars.png").is_file()
    results = json.loads(out.read_text())
    assert set(results["sets"]) == {"paper", "tracking", "hard"}
    rows = results["sets"]["tracking"]["rows"]
    labels = {*hydroarm.PAPER_BASELINES, "sac_residual", "ppo_direct", "sac_gains"}
    assert set(rows) == {*labels, "agents.examples:proportional_residual"}
    # The fteso-gftsmc row against hydroarm.evaluate's own metrics over [0, T],
    # which include the sample t = T that the episode (ticks [0, T)) does not.
    paper = results["sets"]["paper"]["per_episode"]["fteso-gftsmc"]
    n = round(DURATION / 1e-4)
    for ep in paper:
        ref = hydroarm.evaluate("fteso-gftsmc", "paper", duration=DURATION, seed=ep["seed"])
        m = ref.metrics()
        tr = ref.traces
        e_last = np.abs(tr["theta_d"][-1] - tr["theta"][-1])
        tau_last = np.abs(tr["tau"][-1])
        got = ep["metrics"]
        np.testing.assert_allclose(
            np.array(got["tracking_mean_abs"]) * n + e_last,
            np.array(m["tracking_mean_abs"]) * (n + 1),
            rtol=1e-10,
        )
        np.testing.assert_allclose(np.maximum(got["peak_torque"], tau_last), m["peak_torque"])
        np.testing.assert_allclose(
            np.array(got["energy"]) + tau_last * np.abs(tr["theta_dot"][-1]) * 1e-4,
            m["energy"],
            rtol=1e-10,
        )


@pytest.mark.parametrize("scenario_set", ["paper", "tracking", "current"])
def test_baseline_rows_equal_evaluate_for_the_same_seeds(scenario_set: str) -> None:
    overrides = {"duration": DURATION}
    diverged = 0
    for baseline in hydroarm.PAPER_BASELINES:
        episodes = agents_evaluate.run_set(
            scenario_set,
            agents_evaluate.zero_policy,
            2,
            7,
            control="residual",
            agent_kwargs={"baseline": baseline},
            overrides=overrides,
        )
        for ep in episodes:
            ref = agents_evaluate.evaluate_reference(
                scenario_set, baseline, ep.seed, overrides, ep.samples
            )
            for metric, want in ref.items():
                np.testing.assert_allclose(ep.metrics[metric], want, rtol=1e-12, err_msg=metric)
            diverged += ep.diverged
    if scenario_set == "tracking":
        assert diverged > 0, "an early-terminated episode is compared too"


def test_a_baseline_row_equals_evaluate_with_either_noises_generator() -> None:
    # The reference run takes the environment's generator of the
    # Ornstein–Uhlenbeck terms.
    metrics = {}
    for generator in ("chacha8", "splitmix"):
        overrides = {"duration": DURATION, "ou_generator": generator}
        (ep,) = agents_evaluate.run_set(
            "tracking",
            agents_evaluate.zero_policy,
            1,
            11,
            control="residual",
            agent_kwargs={"baseline": "fteso-gftsmc"},
            overrides=overrides,
        )
        ref = agents_evaluate.evaluate_reference(
            "tracking", "fteso-gftsmc", ep.seed, overrides, ep.samples
        )
        for metric, want in ref.items():
            np.testing.assert_allclose(ep.metrics[metric], want, rtol=1e-12, err_msg=metric)
        metrics[generator] = ep.metrics["tracking_mean_abs"]
    assert metrics["chacha8"] != metrics["splitmix"]


def test_evaluate_policy_runs_any_callable() -> None:
    def zero(obs: Any) -> Any:
        assert obs.shape == (22,)
        return np.zeros(2)

    res = agents_evaluate.evaluate_policy(
        zero, "hard", episodes=3, seed=5, control="residual", env_kwargs={"duration": DURATION}
    )
    base = agents_evaluate.run_set(
        "hard", agents_evaluate.zero_policy, 3, 5, control="residual", overrides={"duration": 0.2}
    )
    # assert_equal: NaN (no impulse, recovery_*) equals NaN.
    np.testing.assert_equal([e["metrics"] for e in res["episodes"]], [e.metrics for e in base])
    assert res["summary"]["episodes"] == 3
    assert res["summary"]["tracking_mean_abs"][0]["ci95"] > 0


def test_gymnasium_backend_gives_the_same_numbers() -> None:
    def policy(obs: Any) -> Any:
        return np.clip(obs[:2] * 0.1, -1, 1)

    kw = {"duration": DURATION}
    native = agents_evaluate.evaluate_policy(policy, "tracking", 2, 11, env_kwargs=kw)
    gym = agents_evaluate.evaluate_policy(
        policy, "tracking", 2, 11, env_kwargs=kw, backend="gymnasium"
    )
    for a, b in zip(native["episodes"], gym["episodes"], strict=True):
        for metric in ("tracking_mean_abs", "energy", "peak_torque"):
            np.testing.assert_allclose(a["metrics"][metric], b["metrics"][metric], rtol=1e-12)


def test_unknown_config_key_is_rejected(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "bad.yml"
    cfg.write_text(
        "algo: sac\nenv_id: hydroarm/ResidualTracking-v0\nlearning_rat: 1.0e-3\n",
        encoding="utf-8",
    )
    assert agents_train.main(["--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "unknown key 'learning_rat'" in err
    assert not (tmp_path / "o").exists()
    with pytest.raises(ConfigKeyError, match="'n_step'"):
        check_keys({"algo": "ppo", "env_id": "hydroarm/Tracking-v0", "n_step": 128})
    # A hyperparameter of another algorithm is unknown too.
    with pytest.raises(ConfigKeyError, match="'ent_coef'"):
        check_keys({"algo": "td3", "env_id": "hydroarm/Tracking-v0", "ent_coef": "auto"})


def test_every_shipped_config_is_valid() -> None:
    paths = sorted((ROOT / "agents" / "configs").glob("*.yml"))
    assert len(paths) >= 9
    for path in paths:
        args = agents_train.parse_args(["--config", str(path)])
        config = agents_train.resolve_config(args)
        agents_train.algo_kwargs(config, 2)


def test_env_kwargs_parsing() -> None:
    assert parse_kwargs(["reward.w_u=0.1", "control=residual", "reward.e_scale=1e-4"]) == {
        "reward": {"w_u": 0.1, "e_scale": 1e-4},
        "control": "residual",
    }
    assert parse_kwargs(['randomize={"cd": [1, 2]}', "observation.privileged=true"]) == {
        "randomize": {"cd": [1, 2]},
        "observation": {"privileged": True},
    }
    with pytest.raises(ValueError, match="key=value"):
        parse_kwargs(["duration"])
    merged = deep_merge({"reference": {"kind": "paper"}, "a": {"x": 1}}, {"a": {"y": 2}})
    assert merged == {"reference": {"kind": "paper"}, "a": {"x": 1, "y": 2}}


def test_run_episodes_uses_one_seed_per_episode() -> None:
    kw = {"duration": DURATION, "control": "residual"}
    zero = agents_evaluate.zero_policy
    a = run_episodes("hydroarm/Tracking-v0", kw, zero, [1, 2, 3], batch=2)
    b = run_episodes("hydroarm/Tracking-v0", kw, zero, [3, 2, 1], batch=3)
    # assert_equal: NaN (the recovery time without an impulse) equals NaN.
    np.testing.assert_equal([e.metrics for e in a], [e.metrics for e in reversed(b)])
    assert a[0].metrics != a[1].metrics


def _episode(seed: int, e1: float, energy: float) -> Any:
    from agents.common import TABLE_METRICS, Episode

    metrics = {name: [1.0, 1.0] for name in TABLE_METRICS}
    metrics["tracking_mean_abs"] = [e1, 3 * e1]
    metrics["energy"] = [energy, 0.0]
    return Episode(seed=seed, metrics=metrics, diverged=False, steps=10)


def test_rows_of_several_seeds_pool_seeds_and_episodes() -> None:
    from agents.common import mean_ci, mean_ci_seeds

    x = np.array([[1.0, 2.0, 4.0, 3.0], [2.0, 2.5, 5.0, 2.5], [0.5, 1.0, 3.0, 4.5]])
    m, h = mean_ci_seeds(x)
    assert m == pytest.approx(x.mean())
    _, hs = mean_ci(x.mean(axis=1))
    _, he = mean_ci(x.mean(axis=0))
    assert h == pytest.approx(np.hypot(hs, he)) and h > max(hs, he)
    # One seed is the plain interval over episodes.
    assert mean_ci_seeds(x[:1]) == mean_ci(x[0])
    runs = [[_episode(10 + k, float(v), 2 * float(v)) for k, v in enumerate(row)] for row in x]
    labelled = [("learned", r) for r in runs] + [("baseline", runs[0])]
    result = agents_evaluate.set_result(labelled)
    row = result["rows"]["learned"]
    assert row["seeds"] == 3 and row["episodes"] == 4
    assert row["tracking_mean_abs"][0]["mean"] == pytest.approx(m)
    assert row["tracking_mean_abs"][0]["ci95"] == pytest.approx(h)
    assert row["tracking_mean_abs"][1]["mean"] == pytest.approx(3 * m)
    assert row["tracking_mean_abs_joints"]["mean"] == pytest.approx(2 * m)
    assert row["energy_total"]["ci95"] == pytest.approx(2 * h)
    assert len(result["per_episode"]["learned"]) == 12
    assert {e["run"] for e in result["per_episode"]["learned"]} == {0, 1, 2}
    assert "seeds" not in result["rows"]["baseline"]
    with pytest.raises(ValueError, match="episode counts"):
        agents_evaluate.set_result([("a", runs[0]), ("a", runs[1][:2])])


def test_paired_ratios_compare_episode_by_episode() -> None:
    ref = [_episode(10 + k, v, 10.0) for k, v in enumerate([1.0, 2.0, 4.0])]
    half = [_episode(10 + k, v / 2, 12.0) for k, v in enumerate([1.0, 2.0, 4.0])]
    mixed = [_episode(10 + k, v, 10.0) for k, v in enumerate([0.5, 4.0, 4.0])]
    result = agents_evaluate.set_result([("ref", ref), ("half", half), ("mixed", mixed)])
    ratios = agents_evaluate.paired_ratios(result["per_episode"], "ref")
    m, h, lower, n = ratios["half"]["error"]
    assert (m, h, lower, n) == (pytest.approx(0.5), pytest.approx(0.0, abs=1e-12), 3, 3)
    assert ratios["half"]["energy"][:3] == (pytest.approx(1.2), pytest.approx(0, abs=1e-12), 0)
    m, _, lower, _ = ratios["mixed"]["error"]
    assert m == pytest.approx((0.5 + 2.0 + 1.0) / 3) and lower == 1
    assert ratios["ref"]["error"][:3] == (1.0, 0.0, 0)
    text = agents_evaluate.format_paired("hard", "ref", ratios)
    assert "| half | 0.500 ± 0 (3/3) | 1.200 ± 0 (0/3) |" in text


def test_recovery_columns_skip_episodes_without_impulses() -> None:
    from agents.common import Episode, summarize

    nan = math.nan
    base = {name: [1.0, 2.0] for name in ("tracking_mean_abs", "tracking_rms", "peak_torque")}
    base |= {"energy": [1.0, 1.0], "chattering": [1.0, 1.0]}

    def episode(seed: int, mean: float, impulses: float, unrecovered: float) -> Episode:
        metrics = base | {
            "recovery_mean": [mean, 2 * mean],
            "recovery_max": [mean, 2 * mean],
            "recovery_unrecovered": [unrecovered, 0.0],
            "recovery_impulses": [impulses, impulses],
        }
        return Episode(seed=seed, metrics=metrics, diverged=False, steps=1)

    eps = [episode(0, 0.1, 1, 0), episode(1, nan, 0, 0), episode(2, 0.3, 2, 1)]
    s = summarize(eps)
    assert s["recovery_mean"][0]["mean"] == pytest.approx(0.2)
    assert s["recovery_mean"][1]["mean"] == pytest.approx(0.4)
    assert s["recovery_mean"][0]["episodes"] == 2
    assert (s["recovery_unrecovered"], s["recovery_impulses"]) == ([1, 0], [3, 3])
    table = agents_evaluate.format_markdown("tracking", {"x": s}, 3)
    assert "recovery j1 / j2 (s)" in table and "1 / 0 of 3" in table
    assert "unrecovered j1/j2" in agents_evaluate.format_table("tracking", {"x": s}, 3)
    # No impulse in any episode: a dash, not a NaN mean that breaks the row.
    none = summarize([episode(1, nan, 0, 0)])
    assert "| – |" in agents_evaluate.format_markdown("paper", {"x": none}, 1)
