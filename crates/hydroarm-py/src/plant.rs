//! `PlantParams` and `Plant`: thin wrappers of `hydroarm_plant`.
//!
//! Arrays in and out are float64; the state is `[θ1, θ2, θ̇1, θ̇2]`, torques
//! and disturbances are `[joint 1, joint 2]` in N·m.

use hydroarm_plant::{
    AddedMass, Current, Jacobians, Matrix2, Plant, PlantParams, State, Vector2, MAX_CURRENT_SPEED,
};
use numpy::ndarray::{arr2, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::convert::{as_f64_array, check_positive, check_shape, py_float, read_vector};
use crate::errors::{config_error, NativeError};

/// The `added_mass` options, in the order the docs list them.
const ADDED_MASS: [(&str, AddedMass); 3] = [
    ("paper", AddedMass::Paper),
    ("lagrangian", AddedMass::Lagrangian),
    ("none", AddedMass::None),
];

fn added_mass_name(value: AddedMass) -> &'static str {
    ADDED_MASS
        .iter()
        .find(|(_, v)| *v == value)
        .map_or("?", |(name, _)| name)
}

fn parse_added_mass(obj: &Bound<'_, PyAny>) -> PyResult<AddedMass> {
    let allowed = || {
        ADDED_MASS
            .iter()
            .map(|(n, _)| format!("'{n}'"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let text: String = obj.extract().map_err(|_| {
        config_error(format!(
            "invalid plant parameter `added_mass` = {}: must be one of {}",
            repr(obj),
            allowed()
        ))
    })?;
    ADDED_MASS
        .iter()
        .find(|(name, _)| *name == text)
        .map(|(_, value)| *value)
        .ok_or_else(|| {
            config_error(format!(
                "invalid plant parameter `added_mass` = {}: must be one of {}",
                repr(obj),
                allowed()
            ))
        })
}

fn repr(obj: &Bound<'_, PyAny>) -> String {
    obj.repr()
        .map_or_else(|_| "<unprintable>".to_owned(), |r| r.to_string())
}

type FloatField = (&'static str, fn(&mut PlantParams) -> &mut f64);

/// The float fields, in declaration order (`added_mass` comes last).
const FLOAT_FIELDS: [FloatField; 12] = [
    ("l1", |p| &mut p.l1),
    ("l2", |p| &mut p.l2),
    ("m1", |p| &mut p.m1),
    ("m2", |p| &mut p.m2),
    ("d1", |p| &mut p.d1),
    ("d2", |p| &mut p.d2),
    ("rho", |p| &mut p.rho),
    ("rho_m", |p| &mut p.rho_m),
    ("g", |p| &mut p.g),
    ("cd", |p| &mut p.cd),
    ("cm", |p| &mut p.cm),
    ("payload_mass", |p| &mut p.payload_mass),
];

/// Applies `fields` (name → value) on top of `base` and validates the result.
fn params_from_fields(
    base: PlantParams,
    fields: Option<&Bound<'_, PyDict>>,
) -> PyResult<PlantParams> {
    let mut params = base;
    for (key, value) in fields.into_iter().flat_map(|d| d.iter()) {
        let key: String = key.extract()?;
        if key == "added_mass" {
            params.added_mass = parse_added_mass(&value)?;
            continue;
        }
        let Some((_, field)) = FLOAT_FIELDS.iter().find(|(name, _)| *name == key) else {
            let known: Vec<&str> = FLOAT_FIELDS
                .iter()
                .map(|(n, _)| *n)
                .chain(["added_mass"])
                .collect();
            return Err(config_error(format!(
                "unknown plant parameter `{key}`; the parameters are {}",
                known.join(", ")
            )));
        };
        *field(&mut params) = value.extract::<f64>().map_err(|_| {
            config_error(format!(
                "invalid plant parameter `{key}` = {}: must be a real number",
                repr(&value)
            ))
        })?;
    }
    params.validate().map_err(NativeError::from)?;
    Ok(params)
}

/// Physical parameters of the arm and the water, SI units; see `PlantParams` in
/// `hydroarm-plant` and the paper's Table 1. Immutable, comparable, hashable, picklable.
#[pyclass(
    name = "PlantParams",
    module = "hydroarm._native",
    frozen,
    eq,
    hash,
    from_py_object
)]
#[derive(Debug, Clone)]
pub struct PyPlantParams(pub PlantParams);

impl PartialEq for PyPlantParams {
    fn eq(&self, other: &Self) -> bool {
        self.0 == other.0
    }
}

impl std::hash::Hash for PyPlantParams {
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        let mut p = self.0;
        for (_, field) in FLOAT_FIELDS {
            // `+ 0.0` maps -0.0 to 0.0, so equal values hash equally.
            (*field(&mut p) + 0.0).to_bits().hash(state);
        }
        added_mass_name(p.added_mass).hash(state);
    }
}

#[pymethods]
impl PyPlantParams {
    /// `PlantParams(**fields)`: the defaults with `fields` replaced. Unknown
    /// names and invalid values raise `ConfigError` naming the field.
    #[new]
    #[pyo3(signature = (**fields))]
    fn new(fields: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        params_from_fields(PlantParams::default(), fields).map(Self)
    }

    /// Length of link 1 `L1` (m).
    #[getter]
    fn l1(&self) -> f64 {
        self.0.l1
    }
    /// Length of link 2 `L2` (m).
    #[getter]
    fn l2(&self) -> f64 {
        self.0.l2
    }
    /// Mass of link 1 `m1` (kg).
    #[getter]
    fn m1(&self) -> f64 {
        self.0.m1
    }
    /// Mass of link 2 `m2` (kg).
    #[getter]
    fn m2(&self) -> f64 {
        self.0.m2
    }
    /// Diameter of link 1 `D1` (m).
    #[getter]
    fn d1(&self) -> f64 {
        self.0.d1
    }
    /// Diameter of link 2 `D2` (m).
    #[getter]
    fn d2(&self) -> f64 {
        self.0.d2
    }
    /// Density of the water `rho` (kg/m³).
    #[getter]
    fn rho(&self) -> f64 {
        self.0.rho
    }
    /// Density of the link material `rho_m` (kg/m³).
    #[getter]
    fn rho_m(&self) -> f64 {
        self.0.rho_m
    }
    /// Gravitational acceleration `g` (m/s²).
    #[getter]
    fn g(&self) -> f64 {
        self.0.g
    }
    /// Drag coefficient `Cd`.
    #[getter]
    fn cd(&self) -> f64 {
        self.0.cd
    }
    /// Added-mass coefficient `Cm`.
    #[getter]
    fn cm(&self) -> f64 {
        self.0.cm
    }
    /// Point mass at the tip of link 2 (kg).
    #[getter]
    fn payload_mass(&self) -> f64 {
        self.0.payload_mass
    }
    /// Added-mass model: `"paper"`, `"lagrangian"` or `"none"`.
    #[getter]
    fn added_mass(&self) -> &'static str {
        added_mass_name(self.0.added_mass)
    }

    /// Every field by name; `PlantParams(**p.to_dict()) == p`.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let dict = PyDict::new(py);
        let mut p = self.0;
        for (name, field) in FLOAT_FIELDS {
            dict.set_item(name, *field(&mut p))?;
        }
        dict.set_item("added_mass", added_mass_name(p.added_mass))?;
        Ok(dict)
    }

    fn __repr__(&self) -> String {
        let mut p = self.0;
        let mut parts: Vec<String> = FLOAT_FIELDS
            .iter()
            .map(|(name, field)| format!("{name}={}", py_float(*field(&mut p))))
            .collect();
        parts.push(format!("added_mass='{}'", added_mass_name(p.added_mass)));
        format!("PlantParams({})", parts.join(", "))
    }

    /// Pickle and `copy` support: rebuilt as `PlantParams(**self.to_dict())`.
    fn __getnewargs_ex__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyTuple>, Bound<'py, PyDict>)> {
        Ok((PyTuple::empty(py), self.to_dict(py)?))
    }
}

/// Reads a `(2,)` vector argument.
fn vector2(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vector2<f64>> {
    read_vector::<2>(obj, name).map(Vector2::from)
}

/// Reads a `(4,)` state argument `[θ1, θ2, θ̇1, θ̇2]`.
fn state4(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<State> {
    read_vector::<4>(obj, name).map(State::from_array)
}

fn matrix<'py>(py: Python<'py>, m: &Matrix2<f64>) -> Bound<'py, PyArray2<f64>> {
    arr2(&[[m[(0, 0)], m[(0, 1)]], [m[(1, 0)], m[(1, 1)]]]).into_pyarray(py)
}

fn vector<'py, const N: usize>(py: Python<'py>, v: [f64; N]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, &v)
}

/// Reads one `[x, y]` field of a current: shape `(2,)` (else `ValueError`),
/// finite (else `ConfigError` naming the field and the value).
fn current_field(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<[f64; 2]> {
    let name = format!("current {field}");
    let array = as_f64_array(obj, &name)?;
    check_shape(&name, array.shape(), &[2])?;
    let view = array.as_array();
    let v = [view[0], view[1]];
    if v.iter().any(|x| !x.is_finite()) {
        return Err(config_error(format!(
            "invalid current `{field}` = [{}, {}]: must be finite",
            py_float(v[0]),
            py_float(v[1])
        )));
    }
    Ok(v)
}

/// Reads the `current` argument: `None` is still water, a 2-sequence is a
/// steady current of that velocity (m/s), a dict has the keys `velocity`
/// (m/s) and `acceleration` (m/s²), each `[x, y]` and zero if left out.
/// Speeds above `MAX_CURRENT_SPEED` are refused.
fn read_current(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Current>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(None);
    };
    let mut current = Current::default();
    if let Ok(dict) = obj.cast::<PyDict>() {
        for (key, value) in dict.iter() {
            let key: String = key.extract().map_err(|_| {
                config_error(format!("current keys must be strings, got {}", repr(&key)))
            })?;
            match key.as_str() {
                "velocity" => current.velocity = current_field(&value, "velocity")?,
                "acceleration" => current.acceleration = current_field(&value, "acceleration")?,
                _ => {
                    return Err(config_error(format!(
                        "unknown current field `{key}`; the fields are velocity, acceleration"
                    )))
                }
            }
        }
    } else {
        current.velocity = current_field(obj, "velocity")?;
    }
    let [ux, uy] = current.velocity;
    let speed = ux.hypot(uy);
    if speed > MAX_CURRENT_SPEED {
        return Err(config_error(format!(
            "invalid current `velocity` = [{}, {}]: its speed {} m/s is above the maximum {} m/s",
            py_float(ux),
            py_float(uy),
            py_float(speed),
            py_float(MAX_CURRENT_SPEED)
        )));
    }
    Ok(Some(current))
}

/// Reads an optional `(2,)` disturbance, zero if `None`.
fn disturbance(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Vector2<f64>> {
    obj.filter(|o| !o.is_none())
        .map_or_else(|| Ok(Vector2::zeros()), |o| vector2(o, "d"))
}

type JacobianArrays<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

fn jacobian_arrays<'py>(py: Python<'py>, j: &Jacobians) -> JacobianArrays<'py> {
    (
        Array2::from_shape_fn((4, 4), |(r, c)| j.a[(r, c)]).into_pyarray(py),
        Array2::from_shape_fn((4, 2), |(r, c)| j.b[(r, c)]).into_pyarray(py),
    )
}

/// The arm in water, with its parameters validated. Methods take and return
/// float64 arrays; the state is `[θ1, θ2, θ̇1, θ̇2]` (rad, rad/s).
#[pyclass(name = "Plant", module = "hydroarm._native", frozen)]
#[derive(Debug, Clone, Copy)]
pub struct PyPlant(pub Plant);

#[pymethods]
impl PyPlant {
    /// `Plant(params=None)`: the plant of `params`, or of `PlantParams()`.
    #[new]
    #[pyo3(signature = (params = None))]
    fn new(params: Option<PyPlantParams>) -> PyResult<Self> {
        let params = params.map_or_else(PlantParams::default, |p| p.0);
        Plant::new(params)
            .map(Self)
            .map_err(|e| NativeError::from(e).into())
    }

    /// The parameters this plant was built from.
    #[getter]
    fn params(&self) -> PyPlantParams {
        PyPlantParams(*self.0.params())
    }

    /// The inertia matrix `Mw(θ) = M + Mm` (eq. 18), shape `(2, 2)`.
    fn mass_matrix<'py>(
        &self,
        py: Python<'py>,
        theta: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let theta = vector2(theta, "theta")?;
        Ok(matrix(py, &self.0.mass_matrix(&theta)))
    }

    /// `C(θ,θ̇) θ̇ + cm(θ,θ̇) + τd(θ,θ̇) + G(θ)`, shape `(2,)`; in a `current`
    /// the drag acts on the relative velocity and `τf` is added.
    #[pyo3(signature = (theta, theta_dot, current = None))]
    fn bias_torque<'py>(
        &self,
        py: Python<'py>,
        theta: &Bound<'py, PyAny>,
        theta_dot: &Bound<'py, PyAny>,
        current: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let theta = vector2(theta, "theta")?;
        let theta_dot = vector2(theta_dot, "theta_dot")?;
        let b = match read_current(current)? {
            None => self.0.bias_torque(&theta, &theta_dot),
            Some(c) => self.0.bias_torque_in(&theta, &theta_dot, &c),
        };
        Ok(vector(py, [b[0], b[1]]))
    }

    /// `ẋ = [θ̇, Mw⁻¹ (τ + d − bias)]`, shape `(4,)`, in still water or `current`.
    #[pyo3(signature = (state, tau, d, current = None))]
    fn derivative<'py>(
        &self,
        py: Python<'py>,
        state: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
        d: &Bound<'py, PyAny>,
        current: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let state = state4(state, "state")?;
        let (tau, d) = (vector2(tau, "tau")?, vector2(d, "d")?);
        let dx = match read_current(current)? {
            None => self.0.derivative(&state, &tau, &d),
            Some(c) => self.0.derivative_in(&state, &tau, &d, &c),
        };
        Ok(vector(py, dx.to_array()))
    }

    /// One classical RK4 step of length `dt` (s) with `tau`, `d` and the
    /// `current` held, shape `(4,)`.
    #[pyo3(signature = (state, tau, d, dt, current = None))]
    fn rk4_step<'py>(
        &self,
        py: Python<'py>,
        state: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
        d: &Bound<'py, PyAny>,
        dt: f64,
        current: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let state = state4(state, "state")?;
        let (tau, d) = (vector2(tau, "tau")?, vector2(d, "d")?);
        let dt = check_positive("dt", dt)?;
        let next = match read_current(current)? {
            None => self.0.rk4_step(&state, &tau, &d, dt),
            Some(c) => self.0.rk4_step_in(&state, &tau, &d, &c, dt),
        };
        Ok(vector(py, next.to_array()))
    }

    /// The lumped disturbance `x3 = Mw⁻¹ (d − C θ̇ − cm − τd − G)`, shape
    /// `(2,)`; in a `current` it includes the current's forces.
    #[pyo3(signature = (state, d, current = None))]
    fn lumped_disturbance<'py>(
        &self,
        py: Python<'py>,
        state: &Bound<'py, PyAny>,
        d: &Bound<'py, PyAny>,
        current: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let state = state4(state, "state")?;
        let d = vector2(d, "d")?;
        let x3 = match read_current(current)? {
            None => self.0.lumped_disturbance(&state, &d),
            Some(c) => self.0.lumped_disturbance_in(&state, &d, &c),
        };
        Ok(vector(py, [x3[0], x3[1]]))
    }

    /// `(A, B) = (∂ẋ/∂x, ∂ẋ/∂τ)` of `derivative` (docs/model.md §6.2),
    /// shapes `(4, 4)` and `(4, 2)`; `d` defaults to zero, `current` to still water.
    #[pyo3(signature = (state, tau, d = None, current = None))]
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        state: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
        d: Option<&Bound<'py, PyAny>>,
        current: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<JacobianArrays<'py>> {
        let state = state4(state, "state")?;
        let tau = vector2(tau, "tau")?;
        let d = disturbance(d)?;
        let current = read_current(current)?.unwrap_or_default();
        let j = self.0.derivative_jacobian(&state, &tau, &d, &current);
        Ok(jacobian_arrays(py, &j))
    }

    /// `(A, B) = (∂x⁺/∂x, ∂x⁺/∂τ)` of one RK4 step of length `dt` (s) with
    /// `tau`, `d` and the `current` held (docs/model.md §6.2), shapes `(4, 4)`
    /// and `(4, 2)`.
    #[pyo3(signature = (state, tau, d = None, current = None, *, dt))]
    fn step_jacobian<'py>(
        &self,
        py: Python<'py>,
        state: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
        d: Option<&Bound<'py, PyAny>>,
        current: Option<&Bound<'py, PyAny>>,
        dt: f64,
    ) -> PyResult<JacobianArrays<'py>> {
        let state = state4(state, "state")?;
        let tau = vector2(tau, "tau")?;
        let d = disturbance(d)?;
        let current = read_current(current)?.unwrap_or_default();
        let dt = check_positive("dt", dt)?;
        let (_, j) = self.0.step_jacobian(&state, &tau, &d, &current, dt);
        Ok(jacobian_arrays(py, &j))
    }

    fn __repr__(&self) -> String {
        format!("Plant({})", PyPlantParams(*self.0.params()).__repr__())
    }

    /// Pickle and `copy` support: rebuilt as `Plant(self.params)`.
    fn __getnewargs__(&self) -> (PyPlantParams,) {
        (self.params(),)
    }
}

/// Adds `PlantParams` and `Plant` to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPlantParams>()?;
    m.add_class::<PyPlant>()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn added_mass_names_are_the_serde_names() {
        for (name, value) in ADDED_MASS {
            assert_eq!(
                serde_json::to_value(value).unwrap(),
                serde_json::Value::String(name.to_owned())
            );
            assert_eq!(added_mass_name(value), name);
        }
    }

    #[test]
    fn float_fields_cover_every_serde_field() {
        let value = serde_json::to_value(PlantParams::default()).unwrap();
        let mut serde_names: Vec<&str> = value
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        let mut ours: Vec<&str> = FLOAT_FIELDS
            .iter()
            .map(|(n, _)| *n)
            .chain(["added_mass"])
            .collect();
        serde_names.sort_unstable();
        ours.sort_unstable();
        assert_eq!(serde_names, ours);
    }

    #[test]
    fn float_fields_point_at_their_own_field() {
        let mut p = PlantParams::default();
        for (i, (_, field)) in FLOAT_FIELDS.iter().enumerate() {
            *field(&mut p) = 100.0 + i as f64;
        }
        let value = serde_json::to_value(p).unwrap();
        for (i, (name, _)) in FLOAT_FIELDS.iter().enumerate() {
            assert_eq!(value[*name].as_f64(), Some(100.0 + i as f64), "{name}");
        }
    }
}
