//! The Python exception hierarchy and the mapping of every crate's errors onto it.
//!
//! ```text
//! Exception
//!  └── HydroarmError              anything hydroarm raises on purpose
//!       ├── ConfigError           (also ValueError) a parameter or option is invalid
//!       ├── ActionError           (also ValueError) an action of the wrong shape, NaN or inf
//!       ├── LengthError           (also ValueError) a per-environment argument of the wrong length
//!       ├── ResetNeeded           (also RuntimeError) a step before reset, or of an ended episode
//!       ├── BusyError             (also RuntimeError) another thread is using the environment
//!       ├── StateError            (also ValueError) a snapshot that does not fit the environment
//!       └── ThreadPoolError       (also RuntimeError) worker threads could not start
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
use pyo3::exceptions::{PyException, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyType};

pyo3::create_exception!(
    hydroarm._native,
    HydroarmError,
    PyException,
    "Base class of the errors hydroarm raises."
);

/// The subclasses of `HydroarmError`, each also a builtin class.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `ConfigError(HydroarmError, ValueError)`.
    Config,
    /// `ActionError(HydroarmError, ValueError)`.
    Action,
    /// `LengthError(HydroarmError, ValueError)`.
    Length,
    /// `ResetNeeded(HydroarmError, RuntimeError)`.
    ResetNeeded,
    /// `BusyError(HydroarmError, RuntimeError)`.
    Busy,
    /// `StateError(HydroarmError, ValueError)`.
    State,
    /// `ThreadPoolError(HydroarmError, RuntimeError)`.
    ThreadPool,
}

const KINDS: [Kind; 7] = [
    Kind::Config,
    Kind::Action,
    Kind::Length,
    Kind::ResetNeeded,
    Kind::Busy,
    Kind::State,
    Kind::ThreadPool,
];

impl Kind {
    /// Class name, whether its builtin base is `ValueError` (else
    /// `RuntimeError`), and docstring.
    fn spec(self) -> (&'static str, bool, &'static str) {
        match self {
            Kind::Config => (
                "ConfigError",
                true,
                "A parameter or option is invalid; the message names it (as a dotted path) \
                 and its value.\n\nAlso a ValueError, so ``except ValueError`` catches it.",
            ),
            Kind::Action => (
                "ActionError",
                true,
                "An action of the wrong shape, or with a NaN or infinite value; the \
                 environments are left untouched.\n\nAlso a ValueError.",
            ),
            Kind::Length => (
                "LengthError",
                true,
                "A per-environment argument (seeds, mask) has the wrong number of \
                 entries.\n\nAlso a ValueError.",
            ),
            Kind::ResetNeeded => (
                "ResetNeeded",
                false,
                "A step before the first reset(), or of an environment whose episode \
                 ended while autoreset is disabled.\n\nAlso a RuntimeError.",
            ),
            Kind::Busy => (
                "BusyError",
                false,
                "Another thread is using this environment; an environment is stepped \
                 by one thread at a time (use one per thread).\n\nAlso a RuntimeError.",
            ),
            Kind::State => (
                "StateError",
                true,
                "A state snapshot that cannot be restored into this environment (another \
                 configuration, or not a snapshot).\n\nAlso a ValueError.",
            ),
            Kind::ThreadPool => (
                "ThreadPoolError",
                false,
                "The worker threads could not be started; the cause says why.\n\n\
                 Also a RuntimeError.",
            ),
        }
    }

    fn slot(self) -> &'static PyOnceLock<Py<PyType>> {
        static SLOTS: [PyOnceLock<Py<PyType>>; 7] = [const { PyOnceLock::new() }; 7];
        &SLOTS[KINDS
            .iter()
            .position(|&k| k == self)
            .expect("every kind is listed")]
    }

    /// The class, made on first use by calling `type(name, bases, namespace)`
    /// (`create_exception!` takes a single base) and kept for the interpreter's life.
    pub fn class(self, py: Python<'_>) -> PyResult<&Bound<'_, PyType>> {
        self.slot()
            .get_or_try_init(py, || {
                let (name, value_error, doc) = self.spec();
                let builtin = if value_error {
                    py.get_type::<PyValueError>()
                } else {
                    py.get_type::<PyRuntimeError>()
                };
                let bases = (py.get_type::<HydroarmError>(), builtin);
                let namespace = PyDict::new(py);
                namespace.set_item("__module__", "hydroarm._native")?;
                namespace.set_item("__qualname__", name)?;
                namespace.set_item("__doc__", doc)?;
                let class = py
                    .get_type::<PyType>()
                    .call1((name, bases, namespace))?
                    .cast_into::<PyType>()?;
                Ok::<_, PyErr>(class.unbind())
            })
            .map(|class| class.bind(py))
    }

    /// An error of this class carrying `message`.
    pub fn err(self, message: impl Into<String>) -> PyErr {
        let message = message.into();
        Python::attach(|py| match self.class(py) {
            Ok(class) => PyErr::from_type(class.clone(), message),
            Err(err) => err,
        })
    }
}

/// The `ConfigError` class.
pub fn config_error_type(py: Python<'_>) -> PyResult<&Bound<'_, PyType>> {
    Kind::Config.class(py)
}

/// A `ConfigError` carrying `message`.
pub fn config_error(message: impl Into<String>) -> PyErr {
    Kind::Config.err(message)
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
            NativeError::Env(err) => {
                let message = err.to_string();
                let (kind, cause) = match &err {
                    EnvError::InvalidConfig { .. } => (Kind::Config, None),
                    EnvError::InvalidAction { .. } => (Kind::Action, None),
                    EnvError::WrongLength { what, .. } if what.starts_with("actions") => {
                        (Kind::Action, None)
                    }
                    EnvError::WrongLength { .. } => (Kind::Length, None),
                    EnvError::NotReset { .. } => (Kind::ResetNeeded, None),
                    EnvError::Snapshot(_) => (Kind::State, None),
                    // The source becomes the Python exception's __cause__.
                    EnvError::ThreadPool { source, .. } => {
                        (Kind::ThreadPool, Some(source.to_string()))
                    }
                    EnvError::IndexOutOfRange { .. } => {
                        return pyo3::exceptions::PyIndexError::new_err(message)
                    }
                    _ => return PyErr::new::<HydroarmError, _>(message),
                };
                let py_err = kind.err(message);
                if let Some(cause) = cause {
                    Python::attach(|py| {
                        py_err.set_cause(py, Some(PyRuntimeError::new_err(cause)));
                    });
                }
                py_err
            }
        }
    }
}

/// Adds the exception classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("HydroarmError", py.get_type::<HydroarmError>())?;
    for kind in KINDS {
        let class = kind.class(py)?;
        m.add(kind.spec().0, class)?;
    }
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

    #[test]
    fn each_env_error_becomes_its_own_class_with_its_message() {
        Python::initialize();
        Python::attach(|py| {
            let cases = [
                (
                    EnvError::InvalidAction {
                        env: 0,
                        component: 1,
                        value: f64::NAN,
                    },
                    Kind::Action,
                ),
                (
                    EnvError::WrongLength {
                        what: "actions (action_dim per environment)",
                        got: 3,
                        expected: 4,
                    },
                    Kind::Action,
                ),
                (
                    EnvError::WrongLength {
                        what: "seeds",
                        got: 3,
                        expected: 4,
                    },
                    Kind::Length,
                ),
                (EnvError::NotReset { env: Some(2) }, Kind::ResetNeeded),
                (EnvError::Snapshot("not one".to_owned()), Kind::State),
            ];
            for (error, kind) in cases {
                let message = error.to_string();
                let err: PyErr = NativeError::from(error).into();
                assert!(err.get_type(py).is(kind.class(py).unwrap()), "{message}");
                assert_eq!(err.value(py).to_string(), message);
            }
            let err: PyErr =
                NativeError::from(EnvError::IndexOutOfRange { index: 3, len: 2 }).into();
            assert!(err.is_instance_of::<pyo3::exceptions::PyIndexError>(py));
        });
    }
}
