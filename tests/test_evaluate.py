"""hydroarm.evaluate: the closed-loop simulation of the paper's controllers."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import hydroarm
from hydroarm.evaluate import METRIC_NAMES

TRACE_NAMES = (
    "theta",
    "theta_dot",
    "theta_d",
    "theta_d_dot",
    "theta_d_ddot",
    "xhat1",
    "xhat2",
    "xhat3",
    "x3",
    "d",
    "tau_w",
    "tau",
    "current",
)


def test_traces_have_one_row_per_tick_including_the_end() -> None:
    r = hydroarm.evaluate("fteso-gftsmc", duration=0.5)
    assert set(r.traces) == {"t", *TRACE_NAMES}
    n = 5001
    assert r.traces["t"].shape == (n,)
    assert r.traces["t"][-1] == pytest.approx(0.5)
    for name in TRACE_NAMES:
        assert r.traces[name].shape == (n, 2), name
        assert r.traces[name].dtype == np.float64
    # The paper reference and disturbance, exactly.
    t = r.traces["t"]
    np.testing.assert_array_equal(r.traces["theta_d"][:, 0], np.sin(t))
    np.testing.assert_allclose(r.traces["d"][:, 1], np.sin(0.4 * math.pi * t), atol=1e-15)
    assert not r.diverged and r.elapsed > 0.0


def test_metrics_have_every_key_per_joint_and_follow_t0() -> None:
    r = hydroarm.evaluate("fteso-gftsmc", duration=3.0)
    m = r.metrics()
    assert set(m) == set(METRIC_NAMES)
    for name, value in m.items():
        # The paper's scenario has no impulse: its recovery times are NaN.
        finite = not name.startswith("recovery_m")
        assert len(value) == 2 and all(math.isfinite(v) == finite for v in value), name
    e = r.traces["theta_d"] - r.traces["theta"]
    np.testing.assert_allclose(m["tracking_mean_abs"], np.abs(e).mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(m["tracking_rms"], np.sqrt((e**2).mean(axis=0)), rtol=1e-12)
    late = r.metrics(t0=2.0)
    keep = r.traces["t"] >= 2.0 - 1e-12
    np.testing.assert_allclose(late["tracking_max"], np.abs(e[keep]).max(axis=0), rtol=1e-12)
    tau = r.traces["tau"][keep]
    np.testing.assert_allclose(late["peak_torque"], np.abs(tau).max(axis=0), rtol=1e-12)
    with pytest.raises(ValueError, match="t0"):
        r.metrics(t0=-1.0)


def test_unlimited_peak_torque_is_the_analytic_t0_value() -> None:
    r = hydroarm.evaluate("fteso-gftsmc-unlimited", duration=0.2)
    mw = hydroarm.Plant().mass_matrix([0.0, 0.0])
    want = (60.0 + 10.0 * math.tanh(5.0) + 80.0) * (mw[0, 0] + mw[0, 1])
    assert r.metrics()["peak_torque"][0] == pytest.approx(want, rel=1e-12)
    limited = hydroarm.evaluate("fteso-gftsmc", duration=0.2)
    assert max(limited.metrics()["peak_torque"]) <= 50.0


def test_same_seed_is_bit_identical_and_seeds_differ_with_noise() -> None:
    a = hydroarm.evaluate(duration=0.3, sensor_noise=1e-4, seed=3)
    b = hydroarm.evaluate(duration=0.3, sensor_noise=1e-4, seed=3)
    c = hydroarm.evaluate(duration=0.3, sensor_noise=1e-4, seed=4)
    for name in TRACE_NAMES:
        np.testing.assert_array_equal(a.traces[name], b.traces[name])
    assert not np.array_equal(a.traces["theta"], c.traces["theta"])


def test_the_sensor_noise_generator_gives_its_own_reproducible_noise() -> None:
    def theta(generator: str, noise: float = 1e-4) -> np.ndarray:
        run = hydroarm.evaluate(
            duration=0.3, sensor_noise=noise, sensor_noise_generator=generator, seed=3
        )
        return np.asarray(run.traces["theta"])

    splitmix = theta("splitmix")
    np.testing.assert_array_equal(splitmix, theta("splitmix"))
    assert not np.array_equal(splitmix, theta("chacha8"))
    # Without sensor noise the generator draws nothing.
    np.testing.assert_array_equal(theta("splitmix", 0.0), theta("chacha8", 0.0))


def test_ou_generator_sets_every_ornstein_uhlenbeck_terms_generator() -> None:
    def run(disturbance_generator: str, **kwargs: Any) -> np.ndarray:
        noise = {"kind": "ornstein_uhlenbeck", "generator": disturbance_generator}
        gust = {"kind": "ornstein_uhlenbeck", "sigma": [0.2, 0.2], "generator": "chacha8"}
        scenario = {"disturbance": {"kind": "sum", "terms": [{"kind": "sines"}, noise]}}
        current = {"kind": "sum", "terms": [{"kind": "constant", "speed": [0.5, 0.5]}, gust]}
        result = hydroarm.evaluate(
            scenario=scenario, current=current, duration=0.3, seed=4, **kwargs
        )
        return np.concatenate([result.traces["d"], result.traces["current"]], axis=1)

    chacha = run("chacha8")
    # Unset, each term keeps its own; set, it overrides the disturbance's
    # term and the current's.
    np.testing.assert_array_equal(run("chacha8", ou_generator="chacha8"), chacha)
    np.testing.assert_array_equal(run("splitmix", ou_generator="chacha8"), chacha)
    splitmix = run("chacha8", ou_generator="splitmix")
    assert not np.array_equal(splitmix, chacha)
    np.testing.assert_array_equal(run("splitmix", ou_generator="splitmix"), splitmix)
    # The current's gusts are the override's too, not only the disturbance's.
    only_disturbance = run("splitmix")
    assert not np.array_equal(only_disturbance, splitmix)


def test_options_model_mismatch_and_scenarios_change_the_run() -> None:
    base = hydroarm.evaluate(duration=0.5).traces["theta"]
    variants = [
        hydroarm.evaluate(duration=0.5, velocity="xhat2"),
        hydroarm.evaluate(duration=0.5, nominal={"cm": 1.3}),
        hydroarm.evaluate(duration=0.5, plant=hydroarm.PlantParams(payload_mass=0.3)),
        hydroarm.evaluate(duration=0.5, law_params={"k1": [30.0, 30.0]}),
        hydroarm.evaluate(duration=0.5, limiter={"phi_max": 20.0}),
        hydroarm.evaluate(
            duration=0.5,
            scenario={"reference": {"kind": "multi_sine"}, "disturbance": {"kind": "none"}},
            seed=1,
        ),
    ]
    for v in variants:
        assert not np.array_equal(v.traces["theta"], base), v.config
    assert max(variants[4].metrics()["peak_torque"]) <= 20.0


@pytest.mark.parametrize(
    ("call", "needle"),
    [
        (lambda: hydroarm.evaluate("fteso-pi"), "fteso-pi"),
        (lambda: hydroarm.evaluate(gain=3.0), "gain"),
        (lambda: hydroarm.evaluate(dt_ctrl=-1e-4), "dt_ctrl"),
        (lambda: hydroarm.evaluate(duration=float("nan")), "duration"),
        (lambda: hydroarm.evaluate(plant={"m1": -1.0}), "m1"),
        (lambda: hydroarm.evaluate(nominal={"rho": 5000.0}), "rho"),
        (lambda: hydroarm.evaluate(law_params={"p": 6}), "p"),
        (lambda: hydroarm.evaluate(observer_params={"k9": 1.0}), "k9"),
        (lambda: hydroarm.evaluate(scenario="storm"), "scenario"),
        (lambda: hydroarm.evaluate(sensor_noise_generator="pcg64"), "pcg64"),
        (lambda: hydroarm.evaluate(ou_generator="pcg64"), "ou_generator"),
        (
            lambda: hydroarm.evaluate(scenario={"reference": {"kind": "zigzag"}}),
            "zigzag",
        ),
    ],
)
def test_bad_configuration_raises_config_error_naming_it(call: object, needle: str) -> None:
    with pytest.raises(hydroarm.ConfigError, match=needle):
        call()  # type: ignore[operator]


def test_list_baselines_starts_with_the_paper_five() -> None:
    names = hydroarm.list_baselines()
    assert tuple(names[:5]) == hydroarm.PAPER_BASELINES
    # Observers eso, fteso-ref29, fteso, none × laws gftsmc, smc, ftsmc, pd,
    # pid, ctc × limited or not.
    assert len(names) == len(set(names)) == 4 * 6 * 2
    assert "fteso-ref29-gftsmc" in names
    assert set(hydroarm.CLASSICAL_BASELINES) <= set(names)
    assert "none-gftsmc-unlimited" in names


@pytest.mark.parametrize("name", hydroarm.CLASSICAL_BASELINES)
def test_classical_baselines_track_the_paper_scenario(name: str) -> None:
    r = hydroarm.evaluate(name, duration=2.0)
    assert not r.diverged
    e = r.metrics(t0=1.0)["tracking_mean_abs"]
    # Loose bounds, justified in crates/hydroarm-env/tests/paper.rs.
    assert max(e) < (1e-3 if name.startswith("fteso-") else 5e-2), e
    if name.startswith("none-"):
        np.testing.assert_array_equal(r.traces["xhat3"], 0.0)


def test_classical_params_reach_the_law_and_bad_gains_are_refused() -> None:
    base = hydroarm.evaluate("fteso-pd", duration=0.05)
    softer = hydroarm.evaluate(
        "fteso-pd", duration=0.05, classical_params={"pd": {"kp": [100.0, 30.0]}}
    )
    assert not np.array_equal(base.traces["tau"], softer.traces["tau"])
    gains, default = (r.config["baseline"]["classical_params"] for r in (softer, base))
    assert gains["pd"]["kp"] == [100.0, 30.0]
    # Only the PD gains were given: the defaults fill the rest.
    assert gains["pd"]["kd"] == default["pd"]["kd"] and gains["pid"] == default["pid"]
    with pytest.raises(hydroarm.ConfigError, match=r"pid.integral_limit\[1\]` = -1"):
        hydroarm.evaluate(
            "none-pid", duration=0.05, classical_params={"pid": {"integral_limit": [1.0, -1.0]}}
        )
    with pytest.raises(hydroarm.ConfigError, match=r"ctc.kd\[0\]` = -3"):
        hydroarm.evaluate("none-ctc", duration=0.05, classical_params={"ctc": {"kd": [-3.0, 1]}})


def test_continuous_disturbance_changes_the_run_and_needs_a_smooth_one() -> None:
    held = hydroarm.evaluate(duration=0.1).traces["theta"]
    continuous = hydroarm.evaluate(duration=0.1, continuous_disturbance=True).traces["theta"]
    assert not np.array_equal(held, continuous)
    np.testing.assert_allclose(held, continuous, atol=1e-5)  # the same run, to within O(dt)
    noisy = {"reference": {"kind": "paper"}, "disturbance": {"kind": "ornstein_uhlenbeck"}}
    with pytest.raises(hydroarm.ConfigError, match="continuous_disturbance"):
        hydroarm.evaluate(duration=0.1, continuous_disturbance=True, scenario=noisy)


def test_floats_cross_the_json_boundary_exactly() -> None:
    x = [0.1, 0.30000000000000004, 2.0 / 3.0, -1e-300]
    r = hydroarm.evaluate(duration=0.01, initial_state=x)
    assert r.traces["theta"][0].tolist() + r.traces["theta_dot"][0].tolist() == x
