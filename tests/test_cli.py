"""The ``hydroarm`` command line."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from hydroarm import Plant, PlantParams, __version__
from hydroarm.cli import main, paper_disturbance, simulate_open_loop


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
