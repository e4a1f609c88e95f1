"""The paper reproduction table (hydroarm.report)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import hydroarm
from hydroarm import PAPER_BASELINES, EvaluationResult
from hydroarm.report import (
    MISPRINT_NOTE,
    PAPER_IMPROVEMENT_PERCENT,
    PAPER_PEAK_TORQUE_UNLIMITED,
    PAPER_TABLE4,
    PROPOSED,
    Reproduction,
    _finite,
    build_reproduction,
    format_reproduction,
    format_table,
    improvement_percent,
    paper_initial_torque,
    reproduction_to_json,
    run_reproduction,
)


@pytest.fixture(scope="module")
def paper_run() -> tuple[Reproduction, dict[str, EvaluationResult]]:
    """The full paper scenario (5 x 20 s at dt_ctrl = 1e-4), once for the module."""
    return run_reproduction()


def test_rows_are_the_five_configurations_in_the_papers_order(
    paper_run: tuple[Reproduction, dict[str, EvaluationResult]],
) -> None:
    rep, results = paper_run
    assert [row.name for row in rep.rows] == list(PAPER_BASELINES)
    assert list(results) == list(PAPER_BASELINES)
    assert (rep.duration, rep.dt_ctrl, rep.t0_steady) == (20.0, 1e-4, 2.0)
    assert not any(row.diverged for row in rep.rows)


def test_rows_hold_the_runs_metrics_and_the_papers_values(
    paper_run: tuple[Reproduction, dict[str, EvaluationResult]],
) -> None:
    rep, results = paper_run
    for row in rep.rows:
        m0 = results[row.name].metrics(0.0)
        m2 = results[row.name].metrics(2.0)
        # assert_equal: NaN (the recovery time without an impulse) equals NaN.
        np.testing.assert_equal(row.metrics, m0)
        np.testing.assert_equal(row.metrics_steady, m2)
        assert list(row.mean_abs) == m0["tracking_mean_abs"]
        assert list(row.steady_rms) == m2["tracking_rms"]
        assert list(row.observer_rms["velocity"]) == m2["observer_velocity_rms"]
        assert list(row.peak_torque) == m0["peak_torque"]
        assert row.elapsed == results[row.name].elapsed
        assert row.paper == PAPER_TABLE4[row.name]
        ratio = row.ratio
        assert ratio is not None
        np.testing.assert_allclose(ratio, np.divide(row.mean_abs, row.paper), rtol=1e-15)


def test_limiter_bounds_the_torque_and_the_unlimited_peak_is_the_closed_form(
    paper_run: tuple[Reproduction, dict[str, EvaluationResult]],
) -> None:
    rep, results = paper_run
    for row in rep.rows:
        if row.phi_max is not None:
            assert max(row.peak_torque) <= row.phi_max
    unlimited = rep.row(f"{PROPOSED}-unlimited")
    assert unlimited.phi_max is None
    assert rep.initial_torque is not None
    # The closed form of docs/model.md §13 is the run's peak, reached at t = 0.
    np.testing.assert_allclose(rep.initial_torque, unlimited.peak_torque, rtol=1e-9)
    tau0 = results[f"{PROPOSED}-unlimited"].traces["tau"][0]
    np.testing.assert_allclose(tau0, rep.initial_torque, rtol=1e-9)
    assert rep.initial_torque[0] == pytest.approx(74.1, abs=0.05)
    # docs/model.md §13: the paper's peak would need Cm ≈ 1.66 or a 0.6 kg payload.
    for torque in rep.initial_torque_variations.values():
        assert torque[0] == pytest.approx(PAPER_PEAK_TORQUE_UNLIMITED, rel=0.01)


def test_paper_initial_torque_scales_with_the_gains() -> None:
    law = {"k1": [60.0, 60.0], "epsilon": 0.0, "psi": 5.0, "varpi": 0.0}
    mw = hydroarm.Plant().mass_matrix([0.0, 0.0])
    np.testing.assert_allclose(
        paper_initial_torque(law, hydroarm.PlantParams()), mw @ [60.0, 60.0], rtol=1e-15
    )


def test_improvements_and_the_misprint(
    paper_run: tuple[Reproduction, dict[str, EvaluationResult]],
) -> None:
    rep, _ = paper_run
    proposed = rep.row(PROPOSED)
    assert [imp.other for imp in rep.improvements] == ["eso-gftsmc", "fteso-smc", "fteso-ftsmc"]
    for imp in rep.improvements:
        other = rep.row(imp.other)
        for j in range(2):
            expected = 100.0 * (other.mean_abs[j] - proposed.mean_abs[j]) / other.mean_abs[j]
            assert imp.ours[j] == pytest.approx(expected, rel=1e-12)
        assert imp.paper_stated == PAPER_IMPROVEMENT_PERCENT[imp.other]
        assert imp.paper_table is not None
        # The stated figures follow from Table 4's joint 1, except the misprinted row.
        agrees = round(imp.paper_table[0], 2) == imp.paper_stated
        assert agrees == (imp.other != "fteso-smc")
    # ... which agrees once its joint-1 value is 2.7e-4 (the note).
    fixed = improvement_percent(2.7e-4, PAPER_TABLE4[PROPOSED][0])
    assert round(fixed, 2) == PAPER_IMPROVEMENT_PERCENT["fteso-smc"]


def test_formatted_table_has_the_rows_the_paper_values_and_the_notes(
    paper_run: tuple[Reproduction, dict[str, EvaluationResult]],
) -> None:
    rep, _ = paper_run
    text = format_reproduction(rep)
    lines = text.splitlines()
    for name in PAPER_BASELINES:
        assert any(line.startswith(name + " ") for line in lines), name
    for paper in ("7.98e-04", "1.60e-03", "2.70e-03*", "3.00e-03*", "2.18e-04", "2.67e-04"):
        assert paper in text
    for paper in ("1.74e-04", "2.25e-04", "1.87e-04", "2.31e-04"):
        assert paper in text
    for stated in ("76.57", "30.74", "14.22"):
        assert stated in text
    assert f"{PAPER_PEAK_TORQUE_UNLIMITED}" in text
    assert " ".join(MISPRINT_NOTE.split()[:8]) in " ".join(text.split())
    assert "t ≥ 2 s" in text
    row = rep.row("eso-gftsmc")
    assert f"{row.mean_abs[0]:.2e}" in text
    assert f"{row.elapsed:.3f}" in text


def test_a_run_shorter_than_the_steady_window_says_so() -> None:
    rep, _ = run_reproduction([PROPOSED], duration=0.5)
    assert not rep.has_steady
    assert rep.improvements == []
    assert rep.initial_torque is None
    text = format_reproduction(rep)
    assert "not available: the run ends at 0.5 s" in text
    assert "misprinted" not in text


def test_json_is_strict_and_holds_every_metric(
    paper_run: tuple[Reproduction, dict[str, EvaluationResult]],
) -> None:
    rep, results = paper_run
    data = json.loads(json.dumps(reproduction_to_json(rep), allow_nan=False))
    assert list(data["configs"]) == list(PAPER_BASELINES)
    for name, result in results.items():
        entry = data["configs"][name]
        # Strict JSON: NaN (the recovery time without an impulse) is null.
        assert entry["metrics"]["t0=0"] == _finite(result.metrics(0.0))
        assert entry["metrics"]["t0=2"] == _finite(result.metrics(2.0))
        assert entry["elapsed"] == result.elapsed
    assert data["paper"]["table4"]["fteso-smc"] == [2.7e-3, 3e-3]
    assert data["paper"]["peak_torque_unlimited"] == PAPER_PEAK_TORQUE_UNLIMITED


def test_build_reproduction_needs_a_result() -> None:
    with pytest.raises(ValueError, match="at least one"):
        build_reproduction({})


def test_format_table_aligns_columns() -> None:
    lines = format_table(["name", "value"], [["a", "1.0"], ["longer", "22.50"]])
    assert lines == [
        "name    value",
        "------  -----",
        "a         1.0",
        "longer  22.50",
    ]
