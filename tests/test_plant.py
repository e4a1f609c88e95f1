"""The Python API of the plant: PlantParams, Plant and the exception hierarchy."""

from __future__ import annotations

import copy
import json
import math
import pickle
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import hydroarm
from hydroarm import ConfigError, HydroarmError, Plant, PlantParams

GOLDEN = Path(__file__).resolve().parents[1] / "crates/hydroarm-plant/tests/data/plant.json"

DEFAULTS = {
    "l1": 0.14,
    "l2": 0.26,
    "m1": 1.0,
    "m2": 2.0,
    "d1": 0.06,
    "d2": 0.10,
    "rho": 1000.0,
    "rho_m": 1680.0,
    "g": 9.8,
    "cd": 1.2,
    "cm": 1.0,
    "payload_mass": 0.0,
    "added_mass": "paper",
}

STATE = np.array([0.3, -0.4, 1.2, -0.7])
TAU = np.array([0.5, -0.25])
D = np.array([0.1, 0.2])


@pytest.fixture
def plant() -> Plant:
    return Plant()


# --- the module -------------------------------------------------------------


def test_public_names() -> None:
    plant_api = ["ConfigError", "HydroarmError", "Plant", "PlantParams", "__version__"]
    assert set(plant_api) <= set(hydroarm.__all__)
    assert len(set(hydroarm.__all__)) == len(hydroarm.__all__)
    for name in hydroarm.__all__:
        assert hasattr(hydroarm, name), name
    for name in plant_api:
        assert getattr(hydroarm, name) is getattr(hydroarm._native, name)


def test_version_is_the_package_version() -> None:
    assert hydroarm.__version__ == version("hydroarm")


def test_exception_hierarchy() -> None:
    assert issubclass(HydroarmError, Exception)
    assert issubclass(ConfigError, HydroarmError)
    assert issubclass(ConfigError, ValueError)
    assert ConfigError.__module__ == "hydroarm._native"


# --- PlantParams ------------------------------------------------------------


def test_defaults_are_table_1() -> None:
    params = PlantParams()
    assert params.to_dict() == DEFAULTS
    for name, value in DEFAULTS.items():
        assert getattr(params, name) == value


def test_fields_override_defaults() -> None:
    params = PlantParams(cd=0.8, payload_mass=0.5, added_mass="none")
    assert (params.cd, params.payload_mass, params.added_mass) == (0.8, 0.5, "none")
    assert params.l2 == DEFAULTS["l2"]


def test_integers_are_accepted_as_floats() -> None:
    params = PlantParams(m1=3)
    assert params.m1 == 3.0 and isinstance(params.m1, float)


def test_to_dict_round_trip() -> None:
    params = PlantParams(l1=0.2, rho_m=2000.0, cm=0.7, added_mass="lagrangian")
    assert PlantParams(**params.to_dict()) == params


def test_equality_and_hash() -> None:
    assert PlantParams() == PlantParams()
    assert hash(PlantParams(cd=0.8)) == hash(PlantParams(cd=0.8))
    assert PlantParams(cd=0.8) != PlantParams(cd=0.9)
    assert PlantParams() != DEFAULTS
    assert len({PlantParams(), PlantParams(), PlantParams(g=0.0)}) == 2


def test_params_are_immutable() -> None:
    params = PlantParams()
    with pytest.raises(AttributeError):
        params.l1 = 1.0  # type: ignore[misc]


def test_repr_names_every_field() -> None:
    text = repr(PlantParams(cd=0.8))
    assert text.startswith("PlantParams(") and "cd=0.8" in text and "added_mass='paper'" in text
    for name in DEFAULTS:
        assert f"{name}=" in text


@pytest.mark.parametrize("protocol", range(2, pickle.HIGHEST_PROTOCOL + 1))
def test_params_pickle_round_trip(protocol: int) -> None:
    params = PlantParams(m2=2.5, payload_mass=0.1, added_mass="none")
    assert pickle.loads(pickle.dumps(params, protocol=protocol)) == params


def test_params_copy() -> None:
    params = PlantParams(d2=0.12)
    assert copy.copy(params) == params
    assert copy.deepcopy(params) == params


def test_unknown_field_raises_config_error_naming_it() -> None:
    with pytest.raises(ConfigError, match="mass"):
        PlantParams(mass=1.0)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("l1", 0.0),
        ("m2", -1.0),
        ("d1", math.nan),
        ("rho_m", math.inf),
        ("cd", -0.1),
        ("payload_mass", -2.0),
        ("rho", 2000.0),
        ("g", -math.inf),
    ],
)
def test_invalid_value_raises_config_error_naming_field(field: str, value: float) -> None:
    with pytest.raises(ConfigError, match=f"`{field}`") as info:
        PlantParams(**{field: value})
    assert isinstance(info.value, ValueError)


def test_invalid_message_names_the_value() -> None:
    with pytest.raises(ConfigError, match=r"`m1` = -3\.5"):
        PlantParams(m1=-3.5)


@pytest.mark.parametrize("value", ["Paper", "full", 1, None])
def test_invalid_added_mass_lists_the_options(value: Any) -> None:
    with pytest.raises(ConfigError, match="added_mass.*'paper', 'lagrangian', 'none'"):
        PlantParams(added_mass=value)


def test_non_number_raises_config_error_naming_field() -> None:
    with pytest.raises(ConfigError, match="`l2`.*real number"):
        PlantParams(l2="long")


def test_config_error_caught_as_value_error() -> None:
    with pytest.raises(ValueError):
        PlantParams(m1=0.0)


# --- Plant ------------------------------------------------------------------


def test_plant_defaults_and_params(plant: Plant) -> None:
    assert plant.params == PlantParams()
    assert Plant(PlantParams(cd=0.5)).params.cd == 0.5
    assert Plant(params=None).params == PlantParams()


def test_plant_rejects_non_params() -> None:
    with pytest.raises(TypeError):
        Plant({"cd": 0.5})  # type: ignore[arg-type]


def test_plant_pickle_round_trip(plant: Plant) -> None:
    other = pickle.loads(pickle.dumps(Plant(PlantParams(payload_mass=0.3))))
    assert other.params == PlantParams(payload_mass=0.3)
    np.testing.assert_array_equal(
        other.derivative(STATE, TAU, D),
        Plant(PlantParams(payload_mass=0.3)).derivative(STATE, TAU, D),
    )
    assert "PlantParams(" in repr(plant)


def test_output_shapes_and_dtypes(plant: Plant) -> None:
    outputs = [
        ((2, 2), plant.mass_matrix(STATE[:2])),
        ((2,), plant.bias_torque(STATE[:2], STATE[2:])),
        ((4,), plant.derivative(STATE, TAU, D)),
        ((4,), plant.rk4_step(STATE, TAU, D, 1e-3)),
        ((2,), plant.lumped_disturbance(STATE, D)),
    ]
    for shape, out in outputs:
        assert isinstance(out, np.ndarray)
        assert out.dtype == np.float64
        assert out.shape == shape
        assert np.all(np.isfinite(out))


def test_accepts_array_likes(plant: Plant) -> None:
    want = plant.derivative(STATE, TAU, D)
    np.testing.assert_array_equal(plant.derivative(list(STATE), tuple(TAU), list(D)), want)
    strided = np.repeat(STATE, 2)[::2]
    assert not strided.flags.c_contiguous
    np.testing.assert_array_equal(plant.derivative(strided, TAU, D), want)
    np.testing.assert_array_equal(plant.derivative(STATE.astype(">f8"), TAU, D), want)
    # Other dtypes are converted to float64 (these values are exact in each).
    exact = np.array([0.5, -0.25, 1.5, -2.0])
    want = plant.derivative(exact, TAU, D)
    for dtype in (np.float32, np.float16):
        np.testing.assert_array_equal(plant.derivative(exact.astype(dtype), TAU, D), want)
    np.testing.assert_array_equal(
        plant.derivative(np.array([1, 0, -2, 3]), [0, 0], [0, 0]),
        plant.derivative(np.array([1.0, 0.0, -2.0, 3.0]), np.zeros(2), np.zeros(2)),
    )


def test_inputs_are_not_modified(plant: Plant) -> None:
    state = STATE.copy()
    plant.rk4_step(state, TAU, D, 1e-3)
    np.testing.assert_array_equal(state, STATE)


@pytest.mark.parametrize(
    ("call", "argument", "expected", "got"),
    [
        (lambda p, x: p.mass_matrix(x), "theta", "(2,)", np.zeros(3)),
        (lambda p, x: p.bias_torque(x, np.zeros(2)), "theta", "(2,)", np.zeros((2, 1))),
        (lambda p, x: p.bias_torque(np.zeros(2), x), "theta_dot", "(2,)", 0.0),
        (lambda p, x: p.derivative(x, TAU, D), "state", "(4,)", np.zeros((2, 2))),
        (lambda p, x: p.derivative(STATE, x, D), "tau", "(2,)", [1.0, 2.0, 3.0]),
        (lambda p, x: p.rk4_step(STATE, TAU, x, 1e-3), "d", "(2,)", np.zeros(0)),
        (lambda p, x: p.lumped_disturbance(x, D), "state", "(4,)", np.zeros(5)),
    ],
)
def test_wrong_shape_names_argument_and_shapes(
    plant: Plant, call: Any, argument: str, expected: str, got: Any
) -> None:
    got_shape = str(np.shape(got))
    with pytest.raises(ValueError, match="shape") as info:
        call(plant, got)
    message = str(info.value)
    assert message.startswith(argument + " ")
    assert f"must have shape {expected}" in message
    assert f"got shape {got_shape}" in message
    assert not isinstance(info.value, ConfigError)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_inputs_raise_value_error(plant: Plant, bad: float) -> None:
    state = STATE.copy()
    state[2] = bad
    with pytest.raises(ValueError, match=rf"state must be finite, got state\[2\] = {bad}"):
        plant.derivative(state, TAU, D)
    with pytest.raises(ValueError, match=r"tau must be finite, got tau\[1\]"):
        plant.rk4_step(STATE, [0.0, bad], D, 1e-3)
    with pytest.raises(ValueError, match=r"theta must be finite, got theta\[0\]"):
        plant.mass_matrix([bad, 0.0])


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan, math.inf])
def test_dt_must_be_finite_and_positive(plant: Plant, dt: float) -> None:
    with pytest.raises(ValueError, match="dt must be finite and > 0"):
        plant.rk4_step(STATE, TAU, D, dt)


def test_unconvertible_input_raises_naming_argument(plant: Plant) -> None:
    with pytest.raises(ValueError, match="state must be an array-like of numbers"):
        plant.derivative(["a", "b", "c", "d"], TAU, D)
    with pytest.raises(TypeError, match="d must be an array-like of numbers"):
        plant.derivative(STATE, TAU, {"x": 1})


def test_mass_matrix_symmetric_positive_definite(plant: Plant) -> None:
    rng = np.random.default_rng(7)
    for theta in rng.uniform(-math.pi, math.pi, size=(50, 2)):
        m = plant.mass_matrix(theta)
        assert m[0, 1] == m[1, 0]
        assert np.all(np.linalg.eigvalsh(m) > 0.0)


def test_mass_matrix_depends_on_theta2_only(plant: Plant) -> None:
    np.testing.assert_array_equal(plant.mass_matrix([0.0, 0.7]), plant.mass_matrix([2.5, 0.7]))


def test_derivative_is_the_rk4_step_to_first_order(plant: Plant) -> None:
    f = plant.derivative(STATE, TAU, D)
    errors = []
    for dt in (1e-3, 1e-4, 1e-5):
        slope = (plant.rk4_step(STATE, TAU, D, dt) - STATE) / dt
        errors.append(np.max(np.abs(slope - f)))
    # The error of the forward difference is O(dt): a tenth of dt, a tenth of the error.
    assert errors[-1] < 1e-3 * np.max(np.abs(f))
    assert errors[1] < 0.2 * errors[0] and errors[2] < 0.2 * errors[1]


def test_derivative_velocity_half_is_the_rates(plant: Plant) -> None:
    np.testing.assert_array_equal(plant.derivative(STATE, TAU, D)[:2], STATE[2:])


def test_equation_of_motion(plant: Plant) -> None:
    """Mw θ̈ + bias = τ + d, and the lumped disturbance is θ̈ with τ = 0."""
    theta, theta_dot = STATE[:2], STATE[2:]
    accel = plant.derivative(STATE, TAU, D)[2:]
    lhs = plant.mass_matrix(theta) @ accel + plant.bias_torque(theta, theta_dot)
    np.testing.assert_allclose(lhs, TAU + D, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        plant.lumped_disturbance(STATE, D), plant.derivative(STATE, np.zeros(2), D)[2:], rtol=1e-14
    )


def test_arm_sinks_from_rest(plant: Plant) -> None:
    x = plant.rk4_step(np.zeros(4), np.zeros(2), np.zeros(2), 1e-3)
    assert x[2] < 0.0


# --- golden values from the plant crate's reference file --------------------


def _golden_cases() -> list[dict[str, Any]]:
    cases: list[dict[str, Any]] = json.loads(GOLDEN.read_text())["cases"]
    return cases


@pytest.mark.parametrize("index", [1, 11])
def test_golden_values(index: int) -> None:
    case = _golden_cases()[index]
    plant = Plant(PlantParams(**case["params"]))
    theta, theta_dot = np.array(case["theta"]), np.array(case["theta_dot"])
    state = np.concatenate([theta, theta_dot])
    tau, d = np.array(case["tau"]), np.array(case["d"])

    def close(got: np.ndarray, want: Any) -> None:
        want = np.asarray(want)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.max(np.abs(want)))

    close(plant.mass_matrix(theta), case["mass_matrix"])
    close(plant.bias_torque(theta, theta_dot), case["bias_torque"])
    close(plant.derivative(state, tau, d), case["derivative"])
    close(plant.rk4_step(state, tau, d, 1e-3), case["rk4_step_dt_1e_3"])


def test_golden_cases_cover_changed_parameters() -> None:
    cases = _golden_cases()
    assert set(cases[1]["params"]) >= {"cd", "cm"}
    assert cases[11]["params"]["added_mass"] == "none" and "payload_mass" in cases[11]["params"]


# --- currents and Jacobians ---------------------------------------------------

CURRENT = {"velocity": [0.6, -0.3], "acceleration": [1.5, 2.0]}


def _central(f: Any, z: np.ndarray, h: float) -> np.ndarray:
    """Central differences of ``f`` at ``z`` with step ``h · max(1, |z_j|)``."""
    columns = []
    for j in range(z.size):
        step = np.zeros_like(z)
        step[j] = h * max(1.0, abs(z[j]))
        columns.append((f(z + step) - f(z - step)) / (2.0 * step[j]))
    return np.stack(columns, axis=1)


def test_current_changes_the_water_terms_and_still_water_is_none(plant: Plant) -> None:
    theta, rates = STATE[:2], STATE[2:]
    still = plant.bias_torque(theta, rates)
    np.testing.assert_array_equal(plant.bias_torque(theta, rates, current=None), still)
    np.testing.assert_allclose(plant.bias_torque(theta, rates, [0.0, 0.0]), still, rtol=1e-13)
    assert np.max(np.abs(plant.bias_torque(theta, rates, CURRENT) - still)) > 1e-2
    for out in (
        plant.derivative(STATE, TAU, D, current=CURRENT),
        plant.rk4_step(STATE, TAU, D, 1e-3, current=CURRENT),
        plant.lumped_disturbance(STATE, D, current=CURRENT),
    ):
        assert out.dtype == np.float64 and np.all(np.isfinite(out))


def test_steady_current_is_a_velocity(plant: Plant) -> None:
    steady = {"velocity": [0.6, -0.3]}
    np.testing.assert_array_equal(
        plant.derivative(STATE, TAU, D, current=[0.6, -0.3]),
        plant.derivative(STATE, TAU, D, current=steady),
    )
    np.testing.assert_array_equal(
        plant.derivative(STATE, TAU, D, current=steady),
        plant.derivative(STATE, TAU, D, current={**steady, "acceleration": [0.0, 0.0]}),
    )


def test_equation_of_motion_in_a_current(plant: Plant) -> None:
    theta, theta_dot = STATE[:2], STATE[2:]
    accel = plant.derivative(STATE, TAU, D, current=CURRENT)[2:]
    lhs = plant.mass_matrix(theta) @ accel + plant.bias_torque(theta, theta_dot, current=CURRENT)
    np.testing.assert_allclose(lhs, TAU + D, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    ("current", "match"),
    [
        ([math.nan, 0.0], r"invalid current `velocity` = \[nan, 0\.0\]: must be finite"),
        ({"acceleration": [0.0, math.inf]}, r"`acceleration` = \[0\.0, inf\]: must be finite"),
        ([2.0, 0.5], r"`velocity` = \[2\.0, 0\.5\]: its speed 2\.06\d* m/s is above .* 2\.0 m/s"),
        ({"speed": 1.0}, r"unknown current field `speed`; the fields are velocity, acceleration"),
    ],
)
def test_invalid_current_raises_config_error(plant: Plant, current: Any, match: str) -> None:
    for call in (
        lambda: plant.derivative(STATE, TAU, D, current=current),
        lambda: plant.bias_torque(STATE[:2], STATE[2:], current=current),
        lambda: plant.jacobian(STATE, TAU, current=current),
    ):
        with pytest.raises(ConfigError, match=match):
            call()


def test_current_of_wrong_shape_names_the_field(plant: Plant) -> None:
    with pytest.raises(ValueError, match=r"current velocity must have shape \(2,\)"):
        plant.derivative(STATE, TAU, D, current=[1.0, 0.0, 0.0])


def test_jacobian_shapes_and_blocks(plant: Plant) -> None:
    for a, b in (
        plant.jacobian(STATE, TAU, D, CURRENT),
        plant.step_jacobian(STATE, TAU, D, CURRENT, dt=1e-2),
    ):
        assert a.shape == (4, 4) and b.shape == (4, 2)
        assert a.dtype == np.float64 and b.dtype == np.float64
    a, b = plant.jacobian(STATE, TAU)
    np.testing.assert_array_equal(a[:2, 2:], np.eye(2))
    np.testing.assert_array_equal(a[:2, :2], np.zeros((2, 2)))
    np.testing.assert_array_equal(b[:2], np.zeros((2, 2)))
    np.testing.assert_allclose(b[2:], np.linalg.inv(plant.mass_matrix(STATE[:2])), rtol=1e-13)
    # d defaults to zero.
    np.testing.assert_array_equal(
        plant.jacobian(STATE, TAU)[0], plant.jacobian(STATE, TAU, D * 0)[0]
    )


def test_jacobian_matches_finite_differences(plant: Plant) -> None:
    z = np.concatenate([STATE, TAU])
    f = lambda z: plant.derivative(z[:4], z[4:], D, current=CURRENT)  # noqa: E731
    want = _central(f, z, 1e-6)
    a, b = plant.jacobian(STATE, TAU, D, CURRENT)
    got = np.concatenate([a, b], axis=1)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6 * np.max(np.abs(want)))


def test_step_jacobian_matches_finite_differences(plant: Plant) -> None:
    dt = 1e-2
    z = np.concatenate([STATE, TAU])
    f = lambda z: plant.rk4_step(z[:4], z[4:], D, dt, current=CURRENT)  # noqa: E731
    want = _central(f, z, 1e-5)
    a, b = plant.step_jacobian(STATE, TAU, D, CURRENT, dt=dt)
    np.testing.assert_allclose(a, want[:, :4], rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(b, want[:, 4:], rtol=1e-5, atol=1e-9)


def test_step_jacobian_needs_a_positive_dt(plant: Plant) -> None:
    with pytest.raises(ValueError, match="dt must be finite and > 0"):
        plant.step_jacobian(STATE, TAU, dt=0.0)
    with pytest.raises(TypeError):
        plant.step_jacobian(STATE, TAU)  # type: ignore[call-arg]
