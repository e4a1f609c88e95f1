"""The ``hydroarm`` command line."""

from __future__ import annotations

import contextlib
import io
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import hydroarm
from hydroarm import PAPER_BASELINES, Plant, PlantParams, __version__
from hydroarm.bench import ENDLESS, TARGETS, BenchCell, BenchResult, grid, target_checks
from hydroarm.cli import main, paper_disturbance, simulate_open_loop
from hydroarm.envs import native_batch
from hydroarm.plots import FIGURE_FILES
from hydroarm.report import PAPER_TABLE4, _finite, largest_metric_difference


def test_simulate_prints_final_state_peak_rates_and_time(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["simulate", "--duration", "0.05", "--dt", "1e-3"]) == 0
    out = capsys.readouterr().out
    assert "(50 RK4 steps)" in out
    for label in ("final theta ", "final theta_dot", "peak |theta_dot|", "elapsed"):
        assert label in out


def test_simulate_open_loop_matches_stepping_by_hand() -> None:
    plant = Plant(PlantParams())
    run = simulate_open_loop(plant, duration=0.01, dt=1e-3)
    x = np.zeros(4)
    peak = np.zeros(2)
    for k in range(10):
        t = k * 1e-3
        d = [math.sin(0.2 * math.pi * t), math.sin(0.4 * math.pi * t)]
        x = plant.rk4_step(x, [0.0, 0.0], d, 1e-3)
        peak = np.maximum(peak, np.abs(x[2:]))
    assert run.steps == 10
    np.testing.assert_array_equal(run.final_state, x)
    np.testing.assert_array_equal(run.peak_rate, peak)


def test_paper_disturbance() -> None:
    np.testing.assert_allclose(paper_disturbance(2.5), [1.0, 0.0], atol=1e-15)


@pytest.mark.parametrize("argv", [["simulate", "--dt", "0"], ["simulate", "--duration", "-1"], []])
def test_bad_arguments_exit_with_usage(argv: list[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"hydroarm {__version__}"


def test_python_dash_m_runs_the_cli() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "hydroarm", "simulate", "--duration", "0.01", "--dt", "1e-3"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "(10 RK4 steps)" in result.stdout


# ------------------------------------------------------------------ evaluate


@pytest.fixture(scope="module")
def evaluate_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, dict[str, Any]]:
    """``hydroarm evaluate --json FILE`` with the defaults (5 x 20 s), once for the module."""
    path = tmp_path_factory.mktemp("evaluate") / "metrics.json"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["evaluate", "--json", str(path)]) == 0
    data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return out.getvalue(), data


def test_evaluate_prints_the_five_rows_with_the_papers_values(
    evaluate_run: tuple[str, dict[str, Any]],
) -> None:
    text, _ = evaluate_run
    lines = text.splitlines()
    for name in PAPER_BASELINES:
        rows = [line for line in lines if line.startswith(name + " ")]
        # Table 4, steady state and torque; the improvement table lists the other three.
        in_improvements = name not in ("fteso-gftsmc", "fteso-gftsmc-unlimited")
        assert len(rows) == 3 + in_improvements, name
    for paper in ("7.98e-04", "2.70e-03*", "2.18e-04", "1.74e-04", "1.87e-04", "2.31e-04"):
        assert paper in text
    assert "misprinted by a factor of 10" in " ".join(text.split())
    assert "98.4581" in text
    assert "20 s at dt_ctrl = 1e-4 s" in text


def test_evaluate_json_holds_the_metrics_of_evaluate(
    evaluate_run: tuple[str, dict[str, Any]],
) -> None:
    _, data = evaluate_run
    assert list(data["configs"]) == list(PAPER_BASELINES)
    assert (data["duration"], data["dt_ctrl"], data["t0_steady"]) == (20.0, 1e-4, 2.0)
    for name in PAPER_BASELINES:
        result = hydroarm.evaluate(name)
        entry = data["configs"][name]
        # Strict JSON: NaN (the recovery time without an impulse) is null.
        assert entry["metrics"]["t0=0"] == _finite(result.metrics())
        assert entry["metrics"]["t0=2"] == _finite(result.metrics(2.0))
        assert entry["elapsed"] > 0.0
        assert entry["paper_table4"] == list(PAPER_TABLE4[name])
    assert data["paper"]["improvement_percent"] == {
        "eso-gftsmc": 76.57,
        "fteso-smc": 30.74,
        "fteso-ftsmc": 14.22,
    }


def test_evaluate_traces_equal_evaluates(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    configs = ["fteso-gftsmc", "eso-gftsmc"]
    argv = ["evaluate", "--duration", "0.3", "--configs", *configs, "--traces", str(tmp_path)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["eso-gftsmc.npz", "fteso-gftsmc.npz"]
    for name in configs:
        assert f"wrote {tmp_path / (name + '.npz')}" in out
        expected = hydroarm.evaluate(name, duration=0.3).traces
        with np.load(tmp_path / f"{name}.npz") as saved:
            assert sorted(saved.files) == sorted(expected)
            for key, value in expected.items():
                np.testing.assert_array_equal(saved[key], value, err_msg=f"{name} {key}")


def test_largest_metric_difference_finds_the_metric_that_moved(
    evaluate_run: tuple[str, dict[str, Any]],
) -> None:
    _, data = evaluate_run
    assert largest_metric_difference(data, data) == (0.0, None)
    moved = json.loads(json.dumps(data))
    metrics = moved["configs"]["fteso-smc"]["metrics"]["t0=2"]
    metrics["tracking_rms"][1] *= 1.0 + 3e-7
    metrics["tracking_max"][0] *= 1.0 - 1e-9
    moved["configs"]["fteso-smc"]["elapsed"] *= 2.0  # a wall time: not a metric
    worst, where = largest_metric_difference(data, moved)
    assert worst == pytest.approx(3e-7, rel=1e-6)
    assert where == "fteso-smc/t0=2/tracking_rms[1]"
    # A metric the other lacks, or a configuration only one holds.
    del moved["configs"]["eso-gftsmc"]["metrics"]["t0=0"]["tracking_max"]
    assert largest_metric_difference(data, moved) == (
        math.inf,
        "eso-gftsmc/t0=0/tracking_max[0]",
    )
    del moved["configs"]["eso-gftsmc"]
    assert largest_metric_difference(data, moved)[1] == "fteso-smc/t0=2/tracking_rms[1]"


def test_evaluate_compare_prints_the_difference_from_an_earlier_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    earlier = tmp_path / "earlier.json"
    short = ["evaluate", "--configs", "fteso-gftsmc", "--duration", "0.3"]
    assert main([*short, "--json", str(earlier)]) == 0
    assert main([*short, "--compare", str(earlier)]) == 0
    assert f"largest relative difference of the metrics from {earlier}: 0\n" in (
        capsys.readouterr().out
    )
    data = json.loads(earlier.read_text(encoding="utf-8"))
    data["configs"]["fteso-gftsmc"]["metrics"]["t0=0"]["peak_torque"][0] *= 1.5
    earlier.write_text(json.dumps(data), encoding="utf-8")
    assert main([*short, "--compare", str(earlier)]) == 0
    assert f"from {earlier}: 0.333 (fteso-gftsmc/t0=0/peak_torque[0])" in (capsys.readouterr().out)
    # A file that is missing, or not an evaluate output, is refused before the run.
    missing = tmp_path / "missing.json"
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"configs": {"fteso-gftsmc": {"elapsed": 1.0}}}), encoding="utf-8")
    for path, reason in [(missing, "cannot read"), (other, "is not a `hydroarm evaluate --json`")]:
        with pytest.raises(SystemExit) as exit_:
            main([*short, "--compare", str(path)])
        assert exit_.value.code == 2
        out, err = capsys.readouterr()
        assert "argument --compare" in err and str(path) in err and reason in err, err
        assert "largest relative difference" not in out and "FTESO" not in out.upper(), out


def test_evaluate_plots_writes_the_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["evaluate", "--duration", "2", "--plots", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(FIGURE_FILES)
    for name in FIGURE_FILES:
        data = (tmp_path / name).read_bytes()
        assert data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) > 10_000, name
        assert f"wrote {tmp_path / name}" in out
    # fteso-ref29-gftsmc is run for Figs 5 and 6 only, not listed in the table.
    assert "fteso-ref29-gftsmc" not in out


def test_evaluate_options_reach_the_run(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["evaluate", "--duration", "1.5", "--dt-ctrl", "2e-4", "--t0-steady", "1"]
    assert main([*argv, "--configs", "fteso-smc"]) == 0
    out = capsys.readouterr().out
    assert "1.5 s at dt_ctrl = 2e-4 s" in out
    assert "t ≥ 1 s" in out
    result = hydroarm.evaluate("fteso-smc", duration=1.5, dt_ctrl=2e-4)
    assert f"{result.metrics(1.0)['tracking_rms'][0]:.2e}" in out
    assert [line.split()[0] for line in out.splitlines() if line.startswith("fteso")] == [
        "fteso-smc"
    ] * 3


@pytest.mark.parametrize(
    "argv",
    [
        ["evaluate", "--configs", "no-such-config"],
        ["evaluate", "--dt-ctrl", "0"],
        ["evaluate", "--t0-steady", "-1"],
        ["bench", "--seconds", "0"],
    ],
)
def test_bad_evaluate_and_bench_arguments_exit_with_usage(argv: list[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2


def test_console_script_runs_evaluate() -> None:
    script = Path(sys.executable).with_name("hydroarm")
    command = [str(script)] if script.exists() else [sys.executable, "-m", "hydroarm"]
    result = subprocess.run(
        [*command, "evaluate", "--duration", "0.2", "--configs", "fteso-gftsmc"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "fteso-gftsmc " in result.stdout
    assert "0.2 s at dt_ctrl = 1e-4 s" in result.stdout


# --------------------------------------------------------------------- bench


def test_bench_quick_prints_every_cell(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--seconds", "0.05", "--json", str(path)]) == 0
    out = capsys.readouterr().out
    data = json.loads(path.read_text(encoding="utf-8"))
    rows = [line.split() for line in out.splitlines() if line.startswith("hydroarm VecEnv")]
    # With envpool installed, hydroarm's N = 256 cell it is compared with comes last.
    compared = [(256, "direct", 1, 1)] if data["machine"]["envpool"] else []
    assert [(int(r[2]), r[3], int(r[4]), int(r[5])) for r in rows] == grid(quick=True) + compared
    assert sum(line.startswith("Acrobot-v1 ") for line in out.splitlines()) == 2
    surfaces = [line for line in out.splitlines() if line.startswith("hydroarm gymnasium.make")]
    assert len(surfaces) == 2
    assert "gymnasium.make(...).unwrapped µs/step / native N=1 fs=1 µs/step" in out
    assert "Ratios (measured in this run):" in out
    assert "Targets:" in out
    # Acrobot single and vector, the two Gymnasium surfaces; with envpool, its
    # cell and hydroarm's N = 256 cell it is compared with.
    peers = 2 if data["machine"]["envpool"] else 0
    assert len(data["cells"]) == len(grid(quick=True)) + 2 + 2 + peers
    for cell in data["cells"]:
        assert cell["calls"] > 0 and cell["seconds"] > 0.0
    assert {t["target"] for t in data["targets"]} == set(TARGETS.values())
    # The per-call targets read their best-loop figures, not the cells.
    assert set(data["per_call_us"]) == {"overhead", "make", "make_vec"}
    assert all(us > 0.0 for us in data["per_call_us"].values())
    measured = {t["target"]: t["measured"] for t in data["targets"]}
    for key, us in data["per_call_us"].items():
        assert measured[TARGETS[key]] == f"{us:.2f} µs (best loop)"


def test_soak_samples_memory_counts_episodes_and_finds_no_non_finite_output(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from hydroarm.soak import run_soak

    result = run_soak(16 * 200, 16, interval=16 * 50)
    assert result.env_steps == 16 * 200
    # 10-step episodes and the next-step autoreset: an episode every 11 calls.
    assert result.episodes == 16 * (200 // 11)
    assert result.non_finite == 0
    assert [s[0] for s in result.samples] == [800, 1600, 2400, 3200]
    assert all(s[2] > 1.0 for s in result.samples)
    assert main(["soak", "--steps", "3200", "--num-envs", "16", "--interval", "1600"]) == 0
    out = capsys.readouterr().out
    assert "3,200 env-steps, 288 episodes" in out and "non-finite outputs: 0" in out


def test_bench_targets_compare_each_cell_with_its_bound() -> None:
    def cell(
        backend: str, n: int, control: str, fs: int, us: float, calls: int = 1000
    ) -> BenchCell:
        return BenchCell(backend, n, control, fs, 1, calls, us * 1e-6 * calls)

    cells = [
        cell("hydroarm", 1, "direct", 1, 1.5),  # on the bound: met
        cell("gymnasium-make", 1, "residual", 1, 2.9),
        cell("gymnasium-make-vec", 1, "residual", 1, 3.1),  # over: not met
        cell("hydroarm", 256, "direct", 1, 100.0),
        cell("acrobot", 256, "sync-vector", 1, 10_000.0),
    ]
    checks = {
        text: (measured, met) for text, measured, met in target_checks(BenchResult(cells, 1.0))
    }
    assert checks[TARGETS["overhead"]] == ("1.50 µs", True)
    assert checks[TARGETS["make"]] == ("2.90 µs", True)
    assert checks[TARGETS["make_vec"]] == ("3.10 µs", False)
    assert checks[TARGETS["vs_acrobot"]] == ("100.0x", True)
    assert checks[TARGETS["vs_envpool"]][1] is None  # envpool not measured
    assert checks[TARGETS["throughput"]][1] is None
    # envpool at 256 steps in 0.0001 s per call: hydroarm's 100 µs is 1x, not 10x.
    peer = cell("envpool", 256, "acrobot", 1, 100.0)
    checks = {t: (m, ok) for t, m, ok in target_checks(BenchResult([*cells, peer], 1.0))}
    assert checks[TARGETS["vs_envpool"]] == ("1.0x", False)
    # A best-loop figure stands for its target in place of the cell's mean.
    best = {"overhead": 1.6, "make_vec": 2.5}
    checks = {t: (m, ok) for t, m, ok in target_checks(BenchResult(cells, 1.0, per_call=best))}
    assert checks[TARGETS["overhead"]] == ("1.60 µs (best loop)", False)
    assert checks[TARGETS["make"]] == ("2.90 µs", True)
    assert checks[TARGETS["make_vec"]] == ("2.50 µs (best loop)", True)


def test_bench_per_call_prints_one_positive_figure_per_call(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["bench", "--per-call", "--calls", "20", "--repeats", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    labels = [line.rsplit(maxsplit=1)[0] for line in lines]
    assert labels == [
        "native VecEnv.step N=1 direct (µs)",
        "native VecEnv.step N=1 residual (µs)",
        "gymnasium-make step (µs)",
        "gymnasium-make-vec step (µs)",
        "native VecEnv.step N=256 residual (ns per env-step)",
    ]
    assert all(float(line.split()[-1]) > 0.0 for line in lines)


def _steps_to_end(env: Any, limit: int) -> int | None:
    """Zero-action steps of a reset batch of one until its episode ends, or None."""
    env.reset(seed=0)
    buffers, zero = env.buffers(), np.zeros((1, 2))
    for k in range(1, limit + 1):
        env.step(zero)
        if buffers["terminated"][0] or buffers["truncated"][0]:
            return k
    return None


@pytest.mark.parametrize("control", ["direct", "residual"])
def test_the_per_call_episode_outlasts_the_loop(control: str) -> None:
    endless = native_batch(1, "tracking", control=control, frame_skip=1, **ENDLESS)
    assert _steps_to_end(endless, 20_000) is None  # 2 s of 1e-4 s ticks
    # Without the loose max_error, the zero-torque arm of the direct mode
    # ends its episode within a second (0.57 s for seed 0): the loop would
    # time its resets.
    if control == "direct":
        loose = {k: v for k, v in ENDLESS.items() if k != "max_error"}
        default = native_batch(1, "tracking", control=control, frame_skip=1, **loose)
        assert _steps_to_end(default, 20_000) is not None
