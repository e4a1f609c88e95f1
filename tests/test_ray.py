"""agents/ on Ray: tune.py sweeps and gains, rllib_train.py, locally and on a simulated
two-node cluster (``ray.cluster_utils.Cluster``, two nodes of one CPU each).

The commands run as subprocesses, as a user runs them, against a local Ray
instance they start themselves or against the cluster's address.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from agents import evaluate as agents_evaluate  # noqa: E402
from agents import tune as agents_tune  # noqa: E402
from agents.ray_setup import AddressError, check_address  # noqa: E402

# The simulated cluster and every command run here report no usage statistics.
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
ray = pytest.importorskip("ray")

# A tiny SAC residual run: 0.3 s episodes, two environments, no gradient step
# before 1000 transitions, a two-episode evaluation at the end.
TINY_BASE: dict[str, Any] = {
    "algo": "sac",
    "env_id": "hydroarm/ResidualTracking-v0",
    "n_envs": 2,
    "n_timesteps": 64,
    "seed": 0,
    "policy": "MlpPolicy",
    "normalize": False,
    "env_kwargs": {"duration": 0.3},
    "eval_freq": 100_000,  # only the final evaluation
    "eval_episodes": 2,
    "checkpoint_freq": 0,
    "learning_starts": 1000,
    "buffer_size": 1000,
    "batch_size": 16,
    "policy_kwargs": {"net_arch": [8]},
}


def _write_sweep(folder: Path, **spec: Any) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "base.yml").write_text(yaml.safe_dump(TINY_BASE))
    sweep = {"base": "base.yml", "trial": {"timesteps": 64, "cpus": 1}, **spec}
    path = folder / "sweep.yml"
    path.write_text(yaml.safe_dump(sweep))
    return path


def _tune(*args: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(ROOT / "agents" / "tune.py"), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
        env={**os.environ, "RAY_ADDRESS": ""},
    )


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# ---------------------------------------------------------------------------
# Sweep files are checked before any trial starts


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ({"spaec": {}}, "unknown key 'spaec'"),
        ({"space": {"env_kwargs.residual_scale": {"grdi": [1]}}}, "unknown domain 'grdi'"),
        ({"space": {"learning_rate": {"loguniform": [0, 1]}}}, "bounds must be positive"),
        ({"space": {"learning_rate": {"uniform": [2, 1]}}}, "lo < hi"),
        ({"space": {"learning_rat": {"grid": [1e-3]}}}, "unknown key 'learning_rat'"),
        ({"space": {"env_kwargs.residual_scale": {"grid": [-1.0]}}}, "residual_scale"),
        ({"trial": {"timesteps": 10, "gpus": 1}}, "unknown key 'gpus'"),
        ({"seeds": []}, "seeds"),
        ({"scheduler": {"type": "pbt"}}, "only 'asha'"),
        ({"scheduler": {"type": "asha"}, "space": {"eval_freq": {"grid": [0]}}}, "needs evaluat"),
    ],
)
def test_a_bad_sweep_file_is_refused_naming_the_key(
    tmp_path: Path, spec: dict[str, Any], message: str
) -> None:
    path = _write_sweep(tmp_path, **spec)
    with pytest.raises(agents_tune.SweepError, match=message):
        agents_tune.load_sweep(path)


def test_a_missing_base_config_is_refused_and_no_trial_starts(tmp_path: Path) -> None:
    path = tmp_path / "sweep.yml"
    path.write_text(yaml.safe_dump({"base": "nowhere.yml", "space": {}}))
    res = _tune("sweep", str(path), "--out", str(tmp_path / "out"))
    assert res.returncode == 2
    assert "base config 'nowhere.yml' not found" in res.stderr
    assert not (tmp_path / "out").exists()


def test_an_unreachable_address_fails_fast_naming_it(tmp_path: Path) -> None:
    with pytest.raises(AddressError, match="127.0.0.1:1"):
        check_address("127.0.0.1:1", timeout=2.0)
    path = _write_sweep(tmp_path)
    start = time.perf_counter()
    res = _tune("sweep", str(path), "--out", str(tmp_path / "out"), "--address", "127.0.0.1:1")
    assert res.returncode == 2, res.stderr
    assert "cannot reach the Ray cluster at '127.0.0.1:1'" in res.stderr
    assert time.perf_counter() - start < 60


def test_trial_config_layers_base_variant_searched_keys_and_seed(tmp_path: Path) -> None:
    path = _write_sweep(
        tmp_path,
        space={
            "variant": {"grid": [{"name": "a", "env_kwargs.reward.w_u": 0.5, "n_timesteps": 7}]},
            "env_kwargs.residual_scale": {"grid": [2.0]},
        },
        seeds=[4, 5],
    )
    sweep = agents_tune.load_sweep(path)
    c = agents_tune.trial_config(
        sweep, {"variant": "a", "env_kwargs.residual_scale": 2.0, "seed": 5}
    )
    assert c["seed"] == 5
    assert c["n_timesteps"] == 7  # the variant's budget over the trial's
    assert c["env_kwargs"] == {"duration": 0.3, "reward": {"w_u": 0.5}, "residual_scale": 2.0}
    assert c["eval_seed"] == 1_000_000  # train.py's defaults fill the rest


# ---------------------------------------------------------------------------
# A local sweep: failures recorded, summary over seeds, resume after a kill


def test_a_failing_trial_is_recorded_and_the_sweep_goes_on(tmp_path: Path) -> None:
    # learning_rate "bogus" passes the key check but fails in SB3's constructor.
    path = _write_sweep(tmp_path, space={"learning_rate": {"grid": [3e-4, "bogus"]}}, seeds=[0, 1])
    out = tmp_path / "out"
    res = _tune("sweep", str(path), "--out", str(out))
    assert res.returncode == 0, res.stderr[-3000:]
    rows = _rows(out / "trials.csv")
    assert len(rows) == 4
    ok = [r for r in rows if r["learning_rate"] == "0.0003"]
    bad = [r for r in rows if r["learning_rate"] == "bogus"]
    assert {r["status"] for r in ok} == {"TERMINATED"}
    assert {r["status"] for r in bad} == {"ERROR"}
    assert all(r["error"] for r in bad) and not any(r["error"] for r in ok)
    assert sorted(int(r["seed"]) for r in ok) == [0, 1]
    for r in ok:
        info = json.loads((Path(r["run_folder"]) / "train_info.json").read_text())
        assert float(r["mean_abs_error"]) == info["best_eval_tracking_mean_abs"]
        assert int(r["steps"]) == info["timesteps"] == 64
        assert float(r["energy"]) > 0 and float(r["wall_s"]) > 0
        # The run folder is a train.py run folder: evaluate.py loads it.
        run = agents_evaluate.load_run(r["run_folder"])
        assert run.control == "residual"
    summary = (out / "summary.md").read_text()
    line = next(x for x in summary.splitlines() if x.startswith("| 0.0003"))
    values = [float(r["mean_abs_error"]) for r in ok]
    assert f"{np.mean(values):.4g} ±" in line
    assert "2/2 (0, 1)" in line
    assert "0/2 ()" in next(x for x in summary.splitlines() if x.startswith("| bogus"))


def test_resume_after_a_kill_keeps_every_finished_trial(tmp_path: Path) -> None:
    path = _write_sweep(
        tmp_path,
        space={"env_kwargs.residual_scale": {"grid": [1.0, 2.0, 3.0]}},
        seeds=[0, 1],
    )
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "agents" / "tune.py"), "sweep", str(path), "--out", str(out)],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
        env={**os.environ, "RAY_ADDRESS": ""},
    )
    finished: dict[str, tuple[float, str]] = {}
    deadline = time.monotonic() + 180
    try:
        while time.monotonic() < deadline and len(finished) < 2:
            for rec in (out / "runs").glob("*/trial.json") if (out / "runs").exists() else []:
                text = rec.read_text()
                if '"TERMINATED"' in text:
                    info = rec.parent / "train_info.json"
                    finished[rec.parent.name] = (info.stat().st_mtime_ns, text)
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert len(finished) >= 2, "no trial finished before the deadline"
    assert proc.returncode != 0
    res = _tune("sweep", str(path), "--out", str(out), "--resume")
    assert res.returncode == 0, res.stderr[-3000:]
    rows = _rows(out / "trials.csv")
    assert len(rows) == 6
    assert {r["status"] for r in rows} == {"TERMINATED"}, rows
    for trial_id, (mtime, text) in finished.items():
        folder = out / "runs" / trial_id
        assert (folder / "train_info.json").stat().st_mtime_ns == mtime, trial_id
        assert (folder / "trial.json").read_text() == text
    # Without --resume an existing sweep is not overwritten.
    again = _tune("sweep", str(path), "--out", str(out))
    assert again.returncode == 2 and "--resume" in again.stderr


def test_asha_stops_trials_early_and_samples_stay_in_their_bounds(tmp_path: Path) -> None:
    # Six seeds give six different initial policies, so the evaluations differ
    # and ASHA (keeping the best quarter at each rung) stops some trials.
    path = _write_sweep(
        tmp_path,
        space={"learning_rate": {"loguniform": [1e-4, 1e-3]}},
        seeds=[0, 1, 2, 3, 4, 5],
        trial={"timesteps": 128, "cpus": 1},
        scheduler={"type": "asha", "grace_period": 32, "reduction_factor": 4},
    )
    base = yaml.safe_load((tmp_path / "base.yml").read_text())
    (tmp_path / "base.yml").write_text(yaml.safe_dump({**base, "eval_freq": 32}))
    out = tmp_path / "out"
    res = _tune("sweep", str(path), "--out", str(out))
    assert res.returncode == 0, res.stderr[-3000:]
    rows = _rows(out / "trials.csv")
    assert len(rows) == 6 and {r["status"] for r in rows} == {"TERMINATED"}
    lrs = [float(r["learning_rate"]) for r in rows]
    assert all(1e-4 <= lr <= 1e-3 for lr in lrs) and len(set(lrs)) == 6
    steps = [int(r["steps"]) for r in rows]
    assert max(steps) == 128
    assert min(steps) < 128, steps  # at least one was stopped at a rung


# ---------------------------------------------------------------------------
# Gains tuning


def test_gains_tuning_writes_best_trials_and_the_pareto_plot(tmp_path: Path) -> None:
    out = tmp_path / "gains"
    res = _tune(
        "gains", "--set", "paper", "--baseline", "fteso-gftsmc", "--trials", "6",
        "--episodes", "2", "--objective", "constrained", "--out", str(out),
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    rows = _rows(out / "trials.csv")
    assert len(rows) == 6
    assert {r["status"] for r in rows} == {"TERMINATED"}
    assert all(r["node_id"] for r in rows)
    best = yaml.safe_load((out / "best.yml").read_text())
    assert best["baseline"] == "fteso-gftsmc" and best["objective"] == "constrained"
    # The constrained best is feasible and at least as good as the paper's gains
    # (the first trial evaluates them).
    assert best["metrics"]["energy"] <= best["untuned"]["energy"]
    assert best["metrics"]["mean_abs_error"] <= best["untuned"]["mean_abs_error"]
    paper = [r for r in rows if float(r["law.varpi"]) == 80.0 and float(r["observer.k1"]) == 180.0]
    assert len(paper) == 1
    assert float(paper[0]["mean_abs_error"]) == pytest.approx(
        best["untuned"]["mean_abs_error"], rel=1e-12
    )
    assert best["tuning_seeds"] == [agents_tune.TUNING_SEED, agents_tune.TUNING_SEED + 1]
    assert (out / "pareto.png").stat().st_size > 10_000
    # The tuned controller is a row of evaluate.py; its seeds must not overlap.
    tuned = agents_evaluate.load_tuned(out / "best.yml")
    results = agents_evaluate.evaluate_all(
        [], ["paper"], 1, 10_000, baselines=[], tuned=[tuned], overrides={"duration": 0.5}
    )
    assert list(results["sets"]["paper"]["rows"]) == [best["name"]]
    with pytest.raises(ValueError, match="overlap"):
        agents_evaluate.check_disjoint([tuned], agents_tune.TUNING_SEED - 1, 5)


def test_gains_tuning_merges_its_env_kwargs_into_the_sets(tmp_path: Path) -> None:
    params = agents_tune._controller_defaults()
    seeds = [agents_tune.TUNING_SEED, agents_tune.TUNING_SEED + 1]

    def figures(**overrides: Any) -> dict[str, Any]:
        return agents_tune.episode_figures(
            "hard", "fteso-gftsmc", params, seeds, {"duration": 0.3, **overrides}
        )

    base = figures()
    assert figures() == base
    assert figures(ou_generator="chacha8")["mean_abs_error"] != base["mean_abs_error"]
    assert figures(ou_generator="splitmix") == base
    # A tuned parameter cannot be fixed from the command line: refused before Ray starts.
    with pytest.raises(agents_tune.SweepError, match="law_params"):
        agents_tune.run_gains(
            "hard", "fteso-gftsmc", 1, 1, tmp_path / "refused", env_kwargs={"law_params": {"p": 7}}
        )
    assert not (tmp_path / "refused").exists()
    res = _tune("gains", "--set", "hard", "--out", str(tmp_path), "--env-kwargs", "ou_generator")
    assert res.returncode == 2 and "--env-kwargs" in res.stderr


def test_pareto_front_keeps_only_undominated_points() -> None:
    pts = [(1.0, 5.0), (2.0, 2.0), (3.0, 3.0), (0.5, 9.0), (2.0, 2.5), (4.0, 1.0)]
    assert agents_tune.pareto_front(pts) == [3, 0, 1, 5]


def test_the_constrained_objective_penalises_energy_above_the_limit() -> None:
    fig = {"mean_abs_error": 1e-3, "energy": 110.0, "diverged": 0, "episodes": 4}
    assert agents_tune.objective_value("constrained", fig, 120.0) == (1e-3, True)
    over = {**fig, "energy": 132.0}
    value, feasible = agents_tune.objective_value("constrained", over, 120.0)
    assert value == pytest.approx(1e-3 * 2.0) and not feasible
    diverged = {**fig, "diverged": 2}
    value, feasible = agents_tune.objective_value("error", diverged, 120.0)
    assert value == pytest.approx(0.501) and not feasible


# ---------------------------------------------------------------------------
# The simulated two-node cluster


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    from ray.cluster_utils import Cluster

    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    c.add_node(num_cpus=1)
    c.wait_for_nodes()
    try:
        yield str(c.address)
    finally:
        c.shutdown()


def test_a_sweep_on_two_nodes_runs_trials_on_both(cluster: str, tmp_path: Path) -> None:
    path = _write_sweep(
        tmp_path, space={"env_kwargs.residual_scale": {"grid": [1.0, 2.0]}}, seeds=[0, 1]
    )
    out = tmp_path / "out"
    res = _tune("sweep", str(path), "--out", str(out), "--address", cluster)
    assert res.returncode == 0, res.stderr[-3000:]
    rows = _rows(out / "trials.csv")
    assert len(rows) == 4 and {r["status"] for r in rows} == {"TERMINATED"}
    assert len({r["node_id"] for r in rows}) == 2


def test_rllib_with_two_env_runners_uses_both_nodes_and_its_checkpoint_evaluates(
    cluster: str, tmp_path: Path
) -> None:
    out = tmp_path / "rllib"
    res = subprocess.run(
        [
            sys.executable, str(ROOT / "agents" / "rllib_train.py"),
            "--env", "hydroarm/ResidualTracking-v0",
            "--num-env-runners", "2", "--envs-per-runner", "4", "--iterations", "1",
            "--env-kwargs", "duration=0.3",
            "--ppo", "train_batch_size_per_learner=256", "minibatch_size=64", "num_epochs=1",
            "--out", str(out), "--address", cluster,
        ],
        capture_output=True, text=True, timeout=240, cwd=ROOT,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    info = json.loads((out / "train_info.json").read_text())
    assert len(info["env_runner_nodes"]) == 2
    assert len(set(info["env_runner_nodes"])) == 2
    assert info["env_steps"] >= 256
    run = agents_evaluate.load_run(out)
    assert run.control == "residual"
    eps = agents_evaluate.run_set(
        "paper", run.policy, 2, 10_000, control=run.control, overrides={"duration": 0.3}
    )
    assert len(eps) == 2 and all(np.isfinite(e.metrics["tracking_mean_abs"]).all() for e in eps)


def test_rllib_in_the_local_env_runner_trains_and_evaluates(tmp_path: Path) -> None:
    out = tmp_path / "rllib_local"
    res = subprocess.run(
        [
            sys.executable, str(ROOT / "agents" / "rllib_train.py"),
            "--env", "hydroarm/Tracking-v0",
            "--num-env-runners", "0", "--envs-per-runner", "4", "--iterations", "2",
            "--env-kwargs", "duration=0.3",
            "--ppo", "train_batch_size_per_learner=128", "minibatch_size=64", "num_epochs=1",
            "--out", str(out),
        ],
        capture_output=True, text=True, timeout=240, cwd=ROOT,
        env={**os.environ, "RAY_ADDRESS": ""},
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    with open(out / "progress.csv", newline="") as f:
        progress = list(csv.DictReader(f))
    steps = [int(r["env_steps"]) for r in progress]
    assert len(steps) == 2 and 128 <= steps[0] and steps[0] + 128 <= steps[1]
    run = agents_evaluate.load_run(out)
    assert run.control == "direct"
    obs = np.zeros((3, 22), dtype=np.float32)
    a = run.policy(obs)
    assert a.shape == (3, 2) and np.all(np.abs(a) <= 1.0)


def test_a_one_cpu_task_on_the_cluster_steps_on_one_thread(cluster: str) -> None:
    # Ray sets OMP_NUM_THREADS to a task's CPU share, which the automatic
    # thread count of a batch respects; a two-CPU task may use two.
    code = f"""
import json, ray
ray.init(address={cluster!r}, log_to_driver=False)

@ray.remote(num_cpus=1)
def threads():
    from hydroarm import _native
    return _native.VecEnv(4096, "{{}}").num_threads

print(json.dumps(ray.get([threads.remote() for _ in range(2)])))
"""
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "RAYON_NUM_THREADS")}
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=240
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads(done.stdout.strip().splitlines()[-1]) == [1, 1]
