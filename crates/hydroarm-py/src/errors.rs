//! The Python exception hierarchy and the mapping of every crate's errors onto it.
//!
//! ```text
//! Exception
//!  └── HydroarmError              anything hydroarm raises on purpose
//!       └── ConfigError           (also a ValueError) a parameter or option is invalid
//! ```
//!
//! Each Rust error variant maps to one class here (as polars'
//! `polars-python/src/error.rs` does), never to one stringified catch-all.
//! To surface another crate's errors: add a variant to [`NativeError`], a
//! `From` impl for it, and an arm in `From<NativeError> for PyErr` that picks
//! the class per variant.

use hydroarm_control::ControlError;
use hydroarm_env::EnvError;
use hydroarm_plant::PlantError;
use hydroarm_scenario::ScenarioError;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyType};

pyo3::create_exception!(
    hydroarm._native,
    HydroarmError,
    PyException,
    "Base class of the errors hydroarm raises."
);

const CONFIG_ERROR_DOC: &str =
    "A parameter or option is invalid; the message names it and its value.\n\n\
     Also a ValueError, so ``except ValueError`` catches it.";

static CONFIG_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// The `ConfigError(HydroarmError, ValueError)` class.
///
/// `create_exception!` takes a single base, so the class is made by calling
/// `type(name, bases, namespace)` once and kept for the interpreter's life.
pub fn config_error_type(py: Python<'_>) -> PyResult<&Bound<'_, PyType>> {
    CONFIG_ERROR
        .get_or_try_init(py, || {
            let bases = (
                py.get_type::<HydroarmError>(),
                py.get_type::<PyValueError>(),
            );
            let namespace = PyDict::new(py);
            namespace.set_item("__module__", "hydroarm._native")?;
            namespace.set_item("__qualname__", "ConfigError")?;
            namespace.set_item("__doc__", CONFIG_ERROR_DOC)?;
            let class = py
                .get_type::<PyType>()
                .call1(("ConfigError", bases, namespace))?
                .cast_into::<PyType>()?;
            Ok::<_, PyErr>(class.unbind())
        })
        .map(|class| class.bind(py))
}

/// A `ConfigError` carrying `message`.
pub fn config_error(message: impl Into<String>) -> PyErr {
    let message = message.into();
    Python::attach(|py| match config_error_type(py) {
        Ok(class) => PyErr::from_type(class.clone(), message),
        Err(err) => err,
    })
}

/// An error of one of the Rust crates, on its way to Python.
///
/// Bindings return `PyResult` and convert with `.map_err(NativeError::from)?`
/// (the orphan rule forbids `From<PlantError> for PyErr` here).
#[derive(Debug)]
#[non_exhaustive]
pub enum NativeError {
    /// From `hydroarm-plant`.
    Plant(PlantError),
    /// From `hydroarm-control`.
    Control(ControlError),
    /// From `hydroarm-scenario`.
    Scenario(ScenarioError),
    /// From `hydroarm-env`.
    Env(EnvError),
}

impl From<ControlError> for NativeError {
    fn from(err: ControlError) -> Self {
        Self::Control(err)
    }
}

impl From<ScenarioError> for NativeError {
    fn from(err: ScenarioError) -> Self {
        Self::Scenario(err)
    }
}

impl From<EnvError> for NativeError {
    fn from(err: EnvError) -> Self {
        match err {
            EnvError::Plant(e) => Self::Plant(e),
            EnvError::Control(e) => Self::Control(e),
            EnvError::Scenario(e) => Self::Scenario(e),
            other => Self::Env(other),
        }
    }
}

impl From<PlantError> for NativeError {
    fn from(err: PlantError) -> Self {
        Self::Plant(err)
    }
}

impl From<NativeError> for PyErr {
    fn from(err: NativeError) -> PyErr {
        match err {
            NativeError::Plant(err) => match err {
                PlantError::InvalidParameter { .. } => config_error(err.to_string()),
                other => PyErr::new::<HydroarmError, _>(other.to_string()),
            },
            // Every control and scenario error is about a parameter or a name.
            NativeError::Control(err) => config_error(err.to_string()),
            NativeError::Scenario(err) => config_error(err.to_string()),
            NativeError::Env(err) => match err {
                EnvError::InvalidConfig { .. } => config_error(err.to_string()),
                EnvError::InvalidAction(_) => PyValueError::new_err(err.to_string()),
                other => PyErr::new::<HydroarmError, _>(other.to_string()),
            },
        }
    }
}

/// Adds the exception classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("HydroarmError", py.get_type::<HydroarmError>())?;
    m.add("ConfigError", config_error_type(py)?)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use hydroarm_plant::PlantParams;

    #[test]
    fn plant_errors_become_config_errors_that_are_value_errors() {
        Python::initialize();
        Python::attach(|py| {
            let class = config_error_type(py).unwrap();
            assert!(class.is_subclass_of::<HydroarmError>().unwrap());
            assert!(class.is_subclass_of::<PyValueError>().unwrap());

            let bad = PlantParams {
                m1: -3.5,
                ..Default::default()
            };
            let err: PyErr = NativeError::from(bad.validate().unwrap_err()).into();
            assert!(err.get_type(py).is(class));
            assert!(err.is_instance_of::<PyValueError>(py));
            let message = err.value(py).to_string();
            assert!(
                message.contains("m1") && message.contains("-3.5"),
                "{message}"
            );
        });
    }
}
