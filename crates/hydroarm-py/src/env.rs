//! `VecEnv`, `evaluate` and the configuration helpers: thin wrappers of
//! `hydroarm_env` and `hydroarm_control`.
//!
//! Configuration crosses the boundary as JSON. A user's keyword arguments
//! are merged into the defaults ([`merge`]) and deserialised by serde with
//! unknown fields rejected; `serde_path_to_error` gives the dotted path of
//! the field that failed (`reward.w_uu`), so every error names its field.
//!
//! The native `VecEnv` owns numpy output arrays allocated once; `step` copies
//! the actions into its own buffer (float32 widened exactly), releases the
//! GIL, and writes into those arrays, which Python sees as they are.
//! `step_single` and `step_vector`, behind `TrackingEnv.step` and
//! `TrackingVectorEnv.step`, also return the step's outcome as new objects in
//! Gymnasium's form, the infos (and the vector infos' masks) included, so
//! that the Gymnasium layers do no numpy work of their own per call.

use std::time::Instant;

use hydroarm_control::{list_baselines, BaselineConfig};
use hydroarm_env::{
    evaluate as run_evaluate, Control, Divergence, EnvConfig, EnvSnapshot, EvaluateConfig,
    Evaluation, Metrics, NamedValues, Outputs, VecEnv, MEAN_ERROR_FEATURE, OBSERVATION_FEATURES,
    PRIVILEGED_FEATURES, REWARD_TERMS,
};
use numpy::ndarray::{Dimension, IntoDimension};
use numpy::{
    PyArray, PyArray1, PyArray2, PyArrayDescr, PyArrayDyn, PyArrayMethods, PyFixedUnicode,
    PyReadonlyArray1, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyString};
use serde_json::Value;

use crate::convert::{as_f64_array, check_finite, check_shape};
use crate::errors::{config_error, Kind, NativeError};

/// Merges `patch` into `base`: objects key by key, recursively; a tagged
/// object (`"kind"`) whose kind changes is replaced whole; anything else is
/// replaced.
pub fn merge(base: &mut Value, patch: Value) {
    match (base, patch) {
        (Value::Object(b), Value::Object(p)) => {
            let same_kind = match (b.get("kind"), p.get("kind")) {
                (Some(x), Some(y)) => x == y,
                _ => true,
            };
            if !same_kind {
                *b = p;
                return;
            }
            for (k, v) in p {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, p) => *slot = p,
    }
}

fn parse_patch(patch_json: &str) -> PyResult<Value> {
    serde_json::from_str(patch_json)
        .map_err(|e| config_error(format!("config is not valid JSON: {e}")))
}

/// Deserialises `T` from `base` with `patch` merged in.
fn merged<T: serde::de::DeserializeOwned>(mut base: Value, patch_json: &str) -> PyResult<T> {
    merge(&mut base, parse_patch(patch_json)?);
    serde_path_to_error::deserialize(base).map_err(|e| {
        let path = e.path().to_string();
        config_error(format!("invalid config `{path}`: {}", e.into_inner()))
    })
}

fn to_json<T: serde::Serialize>(value: &T) -> Value {
    serde_json::to_value(value).expect("configs serialise")
}

/// The default environment configuration of a task, as JSON:
/// `tracking` (random references and disturbances) or `paper`.
#[pyfunction]
#[pyo3(signature = (task = "tracking", control = "direct"))]
fn default_env_config(task: &str, control: &str) -> PyResult<String> {
    let control = match control {
        "direct" => Control::Direct,
        "residual" => Control::Residual,
        "gains" => Control::Gains,
        "gains+residual" => Control::GainsResidual,
        other => {
            return Err(config_error(format!(
                "invalid config `control` = {other:?}: must be 'direct', 'residual', 'gains' \
                 or 'gains+residual'"
            )))
        }
    };
    let config = match task {
        "tracking" => EnvConfig {
            control,
            ..EnvConfig::default()
        },
        "paper" => EnvConfig::paper(control),
        other => {
            return Err(config_error(format!(
                "unknown task {other:?}: expected 'tracking' or 'paper'"
            )))
        }
    };
    Ok(to_json(&config).to_string())
}

/// The configuration of the baseline called `name`, as JSON.
#[pyfunction]
fn baseline_config(name: &str) -> PyResult<String> {
    let config = BaselineConfig::from_name(name).map_err(NativeError::from)?;
    Ok(to_json(&config).to_string())
}

/// Every baseline name: the paper's five first.
#[pyfunction(name = "list_baselines")]
fn py_list_baselines() -> Vec<String> {
    list_baselines()
}

fn metrics_dict<'py>(py: Python<'py>, m: &Metrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, v) in m.entries() {
        d.set_item(name, vec![v[0], v[1]])?;
    }
    d.set_item("samples", m.samples)?;
    Ok(d)
}

/// The outcome of `evaluate`: traces and metrics of one closed-loop run.
#[pyclass(module = "hydroarm._native", name = "Evaluation", frozen)]
struct PyEvaluation {
    inner: Evaluation,
    config: String,
    elapsed: f64,
}

#[pymethods]
impl PyEvaluation {
    /// The traces as a dict of float64 arrays: `t` of shape `(n,)`, the others `(n, 2)`.
    fn traces<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let tr = &self.inner.traces;
        let d = PyDict::new(py);
        d.set_item("t", PyArray1::from_slice(py, &tr.t))?;
        for (name, column) in tr.columns() {
            d.set_item(
                name,
                PyArray1::from_slice(py, column).reshape([tr.len(), 2])?,
            )?;
        }
        Ok(d)
    }

    /// The metrics over `t ≥ t0`, each a list of two values (joint 1, joint 2).
    #[pyo3(signature = (t0 = 0.0))]
    fn metrics<'py>(&self, py: Python<'py>, t0: f64) -> PyResult<Bound<'py, PyDict>> {
        if !t0.is_finite() || t0 < 0.0 {
            return Err(PyValueError::new_err(format!(
                "t0 must be finite and >= 0, got {t0}"
            )));
        }
        metrics_dict(py, &self.inner.traces.metrics(t0))
    }

    /// Whether the run stopped early with a non-finite state.
    #[getter]
    fn diverged(&self) -> bool {
        self.inner.diverged
    }

    /// Wall time of the simulation (s).
    #[getter]
    fn elapsed(&self) -> f64 {
        self.elapsed
    }

    /// The resolved configuration, as JSON.
    #[getter]
    fn config(&self) -> &str {
        &self.config
    }
}

/// Runs the baseline `baseline` closed loop; `patch_json` overrides fields of
/// the evaluation config (`scenario`, `ou_generator`, `plant`, `dt_ctrl`,
/// `duration`, `seed`, `sensor_noise`, `sensor_noise_generator`, `n_sub`,
/// `initial_state`, and
/// `baseline` fields).
#[pyfunction]
#[pyo3(signature = (baseline, patch_json = "{}"))]
fn evaluate(py: Python<'_>, baseline: &str, patch_json: &str) -> PyResult<PyEvaluation> {
    let named = BaselineConfig::from_name(baseline).map_err(NativeError::from)?;
    let config: EvaluateConfig = merged(
        to_json(&EvaluateConfig {
            baseline: named,
            ..Default::default()
        }),
        patch_json,
    )?;
    let resolved = to_json(&config).to_string();
    let (inner, elapsed) = py.detach(|| {
        let start = Instant::now();
        let out = run_evaluate(&config);
        (out, start.elapsed().as_secs_f64())
    });
    Ok(PyEvaluation {
        inner: inner.map_err(NativeError::from)?,
        config: resolved,
        elapsed,
    })
}

/// Declares `PyVecEnv` with one numpy array per output buffer of
/// [`hydroarm_env::output_buffers!`], the one list of them.
macro_rules! py_vec_env {
    ($($(#[$doc:meta])* $name:ident : $ty:ty, $width:expr, $matrix:literal;)*) => {
        /// A batch of environments stepped together in native code.
        #[pyclass(module = "hydroarm._native", name = "VecEnv")]
        struct PyVecEnv {
            env: VecEnv,
            config: String,
            /// The actions of the step being taken, read from the caller's array.
            actions: Vec<f64>,
            /// The keys of `step_vector`'s infos, made once.
            info_keys: InfoKeys,
            /// numpy's float32 and float64 descriptors, which the actions'
            /// arrays usually have.
            action_dtypes: [Py<PyArrayDescr>; 2],
            $($(#[$doc])* $name: Py<PyArrayDyn<$ty>>,)*
        }

        impl PyVecEnv {
            /// Wraps `env`, allocating its output arrays once.
            fn wrap(py: Python<'_>, env: VecEnv, config: String) -> PyResult<Self> {
                let (n, d) = (env.num_envs(), env.obs_dim());
                let shape = |width: usize, matrix: bool| if matrix { vec![n, width] } else { vec![n] };
                Ok(Self {
                    $($name: PyArrayDyn::<$ty>::zeros(py, shape(($width)(d), $matrix), false).unbind(),)*
                    actions: Vec::with_capacity(n * env.action_dim()),
                    info_keys: InfoKeys::new(py, n)?,
                    action_dtypes: [numpy::dtype::<f32>(py).unbind(), numpy::dtype::<f64>(py).unbind()],
                    env,
                    config,
                })
            }

            /// Every output array by name.
            fn buffer_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                let dict = PyDict::new(py);
                $(dict.set_item(stringify!($name), self.$name.bind(py))?;)*
                Ok(dict)
            }

            /// Runs `f` with every output array as a mutable slice and `self.actions`,
            /// the GIL released unless the call is short ([`HOLD_GIL_TICKS`]).
            ///
            /// The arrays are not borrowed through numpy's borrow tracking, which
            /// costs more than a small step (nine acquisitions and releases): they
            /// are this object's own, created by it and handed to no other Rust
            /// code, the caller's actions were copied out before, and the
            /// exclusive borrow of `self` keeps every other method of this object
            /// out until `f` returns. Python code reading them from another thread
            /// meanwhile sees a step half written, as for any array rewritten in place.
            fn with_outputs<R: Send>(
                &mut self,
                py: Python<'_>,
                f: impl FnOnce(&mut VecEnv, &[f64], Outputs<'_>) -> R + Send,
            ) -> PyResult<R> {
                $(let $name = self.$name.bind(py);)*
                // SAFETY: as above, nothing else reads or writes these arrays'
                // memory through Rust while the slices live.
                let out = unsafe {
                    Outputs { $($name: $name.as_slice_mut().map_err(|e| buffer_error(stringify!($name), e))?,)* }
                };
                let ticks = self.env.num_envs() * self.env.config().frame_skip as usize;
                let (env, actions) = (&mut self.env, &self.actions[..]);
                if ticks <= HOLD_GIL_TICKS {
                    return Ok(f(env, actions, out));
                }
                Ok(py.detach(move || f(env, actions, out)))
            }
        }
    };
}

hydroarm_env::output_buffers!(py_vec_env);

/// A call on a batch of at most this many env-ticks per step (`num_envs ·
/// frame_skip`) keeps the GIL: releasing and taking it back costs about as
/// much as such a step, and other threads would gain a few microseconds.
const HOLD_GIL_TICKS: usize = 16;

/// Appends the elements of `array`, which must have `shape`, to `out` in C
/// order, each through `widen`.
fn copy_actions<T: numpy::Element + Copy>(
    out: &mut Vec<f64>,
    array: &Bound<'_, PyArrayDyn<T>>,
    shape: &[usize],
    widen: fn(T) -> f64,
) -> PyResult<()> {
    check_shape("actions", array.shape(), shape).map_err(action_error)?;
    // SAFETY: the elements are copied out here, under the GIL, before this
    // call runs anything else. The only arrays this module writes through
    // Rust are the batch's output buffers, and only afterwards (in
    // `PyVecEnv::with_outputs`): one passed as the actions is read as it was.
    // numpy's borrow tracking would cost a global lookup per call for no
    // protection beyond this. A C-contiguous array is read as one slice,
    // any other through its strides.
    if array.is_c_contiguous() {
        if let Ok(slice) = unsafe { array.as_slice() } {
            out.extend(slice.iter().map(|&x| widen(x)));
            return Ok(());
        }
    }
    let view = unsafe { array.as_array() };
    out.extend(view.iter().map(|&x| widen(x)));
    Ok(())
}

/// A new C-ordered array of shape `dims` whose elements `fill` writes.
fn new_array<'py, T: numpy::Element, D: Dimension>(
    py: Python<'py>,
    dims: impl IntoDimension<Dim = D>,
    fill: impl FnOnce(&mut [T]),
) -> PyResult<Bound<'py, PyArray<T, D>>> {
    // SAFETY: the new array is filled before it is returned.
    let array = unsafe { PyArray::<T, D>::new(py, dims, false) };
    // SAFETY: nothing else refers to the array yet.
    fill(unsafe { array.as_slice_mut() }.map_err(|e| buffer_error("a new array", e))?);
    Ok(array)
}

/// What `step_single` returns: Gymnasium's `step` tuple.
type SingleStep<'py> = (
    Bound<'py, PyArray1<f32>>,
    f64,
    bool,
    bool,
    Bound<'py, PyDict>,
);

/// What `step_vector` returns.
type VectorStep<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyDict>,
);

/// The info keys of the unweighted reward terms, in the order of the
/// `reward_terms` buffer.
const REWARD_TERM_NAMES: [&str; REWARD_TERMS] = [
    "tracking_error",
    "torque_penalty",
    "action_rate_penalty",
    "power",
];

/// The keys of the vector infos, as Python strings, the `diverged` entries
/// by code, and the read-only arrays of the common step, made once per batch.
struct InfoKeys {
    terms: [Py<PyString>; REWARD_TERMS],
    term_masks: [Py<PyString>; REWARD_TERMS],
    diverged: Py<PyString>,
    diverged_mask: Py<PyString>,
    divergence_names: [DivergenceName; DIVERGENCE_NAMES.len()],
    /// `info["diverged"]` of `step_single` by code.
    divergence_strings: [Py<PyString>; DIVERGENCE_NAMES.len()],
    /// The infos of a step in which every environment stepped and none
    /// diverged, with `None` for the reward terms: a step copies it. Its
    /// masks are one read-only array, `true` everywhere, and `diverged` a
    /// read-only array of `""`.
    common: Py<PyDict>,
    /// The keys of the episode metrics' arrays and of their masks.
    metrics: [(Py<PyString>, Py<PyString>); Metrics::ENTRIES],
    episode_metrics: Py<PyString>,
    episode_metrics_mask: Py<PyString>,
}

/// Makes `array` read-only, as `ndarray.setflags(write=False)` does.
fn read_only<'py, T: numpy::Element>(array: Bound<'py, PyArray1<T>>) -> Bound<'py, PyArray1<T>> {
    // SAFETY: `array` is a valid array object; clearing its WRITEABLE flag is
    // numpy's `PyArray_CLEARFLAGS`, and later writes through numpy (or
    // `readwrite`) are then refused instead of aliasing the shared array.
    unsafe { (*array.as_array_ptr()).fields.flags &= !numpy::npyffi::NPY_ARRAY_WRITEABLE };
    array
}

impl InfoKeys {
    fn new(py: Python<'_>, num_envs: usize) -> PyResult<Self> {
        let key = |name: &str| PyString::intern(py, name).unbind();
        let none = divergence_name(DIVERGENCE_NAMES[0]);
        let all_stepped = read_only(PyArray1::from_vec(py, vec![true; num_envs]));
        let none_diverged = read_only(PyArray1::from_vec(py, vec![none; num_envs]));
        let terms = REWARD_TERM_NAMES.map(key);
        let term_masks = REWARD_TERM_NAMES.map(|name| key(&format!("_{name}")));
        let (diverged, diverged_mask) = (key("diverged"), key("_diverged"));
        let common = PyDict::new(py);
        for (name, mask) in terms.iter().zip(&term_masks) {
            common.set_item(name.bind(py), py.None())?;
            common.set_item(mask.bind(py), &all_stepped)?;
        }
        common.set_item(diverged.bind(py), &none_diverged)?;
        common.set_item(diverged_mask.bind(py), &all_stepped)?;
        Ok(Self {
            common: common.unbind(),
            terms,
            term_masks,
            diverged,
            diverged_mask,
            divergence_names: DIVERGENCE_NAMES.map(divergence_name),
            divergence_strings: DIVERGENCE_NAMES.map(key),
            metrics: Metrics::default()
                .entries()
                .map(|(name, _)| (key(name), key(&format!("_{name}")))),
            episode_metrics: key("episode_metrics"),
            episode_metrics_mask: key("_episode_metrics"),
        })
    }
}

/// An episode's metrics by name, as [`Metrics::entries`] gives them.
type MetricEntries = [(&'static str, [f64; 2]); Metrics::ENTRIES];

/// The last finished episode's metrics of the environments of `mask` in
/// Gymnasium's vector form (see `PyVecEnv::episode_metrics_arrays`).
fn episode_metrics_arrays<'py>(
    py: Python<'py>,
    env: &VecEnv,
    keys: &InfoKeys,
    mask: &[bool],
) -> PyResult<Bound<'py, PyDict>> {
    let n = mask.len();
    let finished: Vec<(usize, MetricEntries)> = (0..n)
        .filter(|&i| mask[i])
        .map(|i| (i, env.episode_metrics(i).entries()))
        .collect();
    let out = PyDict::new(py);
    for (k, (name, mask_name)) in keys.metrics.iter().enumerate() {
        let values = new_array(py, [n, 2], |v| {
            v.fill(0.0);
            for (i, entries) in &finished {
                v[2 * i..2 * i + 2].copy_from_slice(&entries[k].1);
            }
        })?;
        out.set_item(name.bind(py), values)?;
        out.set_item(
            mask_name.bind(py),
            new_array(py, n, |m| m.copy_from_slice(mask))?,
        )?;
    }
    Ok(out)
}

/// `name` as an entry of the `diverged` info array.
fn divergence_name(name: &str) -> DivergenceName {
    let mut out = [0; DIVERGENCE_NAME_LEN];
    for (slot, c) in out.iter_mut().zip(name.chars()) {
        *slot = u32::from(c);
    }
    PyFixedUnicode(out)
}

/// `info["diverged"]` by [`Divergence`] code.
const DIVERGENCE_NAMES: [&str; 3] = ["", "max_error", "non_finite"];

const _: () = assert!(DIVERGENCE_NAMES.len() == Divergence::NonFinite as usize + 1);

/// The longest of [`DIVERGENCE_NAMES`]: the entries are numpy `<U10` strings.
const DIVERGENCE_NAME_LEN: usize = {
    let mut longest = 0;
    let mut i = 0;
    while i < DIVERGENCE_NAMES.len() {
        if DIVERGENCE_NAMES[i].len() > longest {
            longest = DIVERGENCE_NAMES[i].len();
        }
        i += 1;
    }
    longest
};

/// One entry of the `diverged` info array.
type DivergenceName = PyFixedUnicode<DIVERGENCE_NAME_LEN>;

/// `ValueError`: an output array was reshaped or resized from Python.
fn buffer_error(name: &str, cause: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!(
        "the output array `{name}` was changed in place ({cause}); \
         read the arrays of buffers(), do not reshape or resize them"
    ))
}

/// The values of an output array of the batch, read under the GIL.
fn output<'a, T: numpy::Element>(
    array: &'a Py<PyArrayDyn<T>>,
    py: Python<'a>,
    name: &str,
) -> PyResult<&'a [T]> {
    // SAFETY: the batch's output arrays are written only inside
    // `PyVecEnv::with_outputs`, which holds the object's exclusive borrow; the
    // caller holds a borrow of the object for as long as the slice lives.
    unsafe { array.bind(py).as_slice() }.map_err(|e| buffer_error(name, e))
}

/// A `BusyError`: another thread holds the environment.
fn busy() -> PyErr {
    Kind::Busy.err(
        "another thread is using this environment (stepping, resetting or reading it); \
         an environment is used by one thread at a time: give each thread its own",
    )
}

/// The environment for reading, or `BusyError`.
fn read<'py>(slf: &Bound<'py, PyVecEnv>) -> PyResult<PyRef<'py, PyVecEnv>> {
    slf.try_borrow().map_err(|_| busy())
}

/// The environment for writing, or `BusyError`.
fn write<'py>(slf: &Bound<'py, PyVecEnv>) -> PyResult<PyRefMut<'py, PyVecEnv>> {
    slf.try_borrow_mut().map_err(|_| busy())
}

/// A `ValueError` about an action as an `ActionError` (a `TypeError` stays one).
fn action_error(err: PyErr) -> PyErr {
    Python::attach(|py| {
        if err.is_instance_of::<PyValueError>(py) {
            let action = Kind::Action.err(err.value(py).to_string());
            action.set_cause(py, err.cause(py));
            action
        } else {
            err
        }
    })
}

#[pymethods]
impl PyVecEnv {
    /// Builds `num_envs` environments from the tracking defaults with
    /// `patch_json` merged in; invalid configuration raises `ConfigError`.
    #[new]
    #[pyo3(signature = (num_envs, patch_json = "{}", task = "tracking"))]
    fn new(py: Python<'_>, num_envs: usize, patch_json: &str, task: &str) -> PyResult<Self> {
        let base: Value =
            serde_json::from_str(&default_env_config(task, "direct")?).expect("defaults are JSON");
        let config: EnvConfig = merged(base, patch_json)?;
        let resolved = to_json(&config).to_string();
        let env = VecEnv::new(config, num_envs).map_err(NativeError::from)?;
        Self::wrap(py, env, resolved)
    }

    /// Resets the environments selected by `mask` (all if None); see the
    /// seeding rules of `TrackingVectorEnv.reset`.
    #[pyo3(signature = (seed = None, seeds = None, mask = None))]
    fn reset(
        slf: &Bound<'_, Self>,
        seed: Option<u64>,
        seeds: Option<Vec<u64>>,
        mask: Option<Vec<bool>>,
    ) -> PyResult<()> {
        let py = slf.py();
        write(slf)?
            .with_outputs(py, |env, _, out| {
                env.reset(seed, seeds.as_deref(), mask.as_deref(), out)
            })?
            .map_err(NativeError::from)?;
        Ok(())
    }

    /// Steps every environment with `actions` of shape `(num_envs, action_dim)`.
    fn step(slf: &Bound<'_, Self>, actions: &Bound<'_, PyAny>) -> PyResult<()> {
        let py = slf.py();
        let mut this = write(slf)?;
        let shape = [this.env.num_envs(), this.env.action_dim()];
        this.step_with(py, actions, &shape)?;
        Ok(())
    }

    /// Steps a batch of one environment with `action` of shape `(action_dim,)`
    /// and returns Gymnasium's `(obs, reward, terminated, truncated, info)` as
    /// new objects: `obs` a float32 array, `info` a dict of the reward terms
    /// (`REWARD_TERM_NAMES`) and `diverged` (its `DIVERGENCE_NAMES` entry).
    /// The output arrays are written as by `step`.
    fn step_single<'py>(
        slf: &Bound<'py, Self>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<SingleStep<'py>> {
        let py = slf.py();
        let mut this = write(slf)?;
        if this.env.num_envs() != 1 {
            return Err(PyValueError::new_err(format!(
                "step_single steps a batch of one environment; this one has {}",
                this.env.num_envs()
            )));
        }
        let shape = [this.env.action_dim()];
        this.step_with(py, action, &shape)?;
        let keys = &this.info_keys;
        let info = PyDict::new(py);
        let terms = output(&this.reward_terms, py, "reward_terms")?;
        for (name, &value) in keys.terms.iter().zip(terms) {
            info.set_item(name.bind(py), value)?;
        }
        let code = output(&this.diverged, py, "diverged")?[0];
        info.set_item(
            keys.diverged.bind(py),
            keys.divergence_strings[usize::from(code)].bind(py),
        )?;
        let obs = output(&this.obs, py, "obs")?;
        Ok((
            new_array(py, obs.len(), |a| a.copy_from_slice(obs))?,
            output(&this.rewards, py, "rewards")?[0],
            output(&this.terminated, py, "terminated")?[0],
            output(&this.truncated, py, "truncated")?[0],
            info,
        ))
    }

    /// Steps every environment with `actions` of shape `(num_envs,
    /// action_dim)` and returns the outcome as new arrays in Gymnasium's
    /// vector form: `(obs, rewards, terminated, truncated, infos)`. `infos`
    /// holds every reward term and `diverged` (its `DIVERGENCE_NAMES` entry),
    /// each with its `_` mask: the environments stepped, i.e. not only reset
    /// by this call. The masks are one read-only array, the batch's own while
    /// every environment steps; so is `diverged` while none diverges. When an
    /// episode ended, `infos["episode_metrics"]` is `episode_metrics_arrays`
    /// of the ended environments, with `infos["_episode_metrics"]` their mask.
    /// The output arrays are written as by `step`.
    fn step_vector<'py>(
        slf: &Bound<'py, Self>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<VectorStep<'py>> {
        let py = slf.py();
        let mut this = write(slf)?;
        let n = this.env.num_envs();
        let shape = [n, this.env.action_dim()];
        // One read-only mask for every key: the shared one when every
        // environment steps (the common case), else this step's.
        let partial = if (0..n).all(|i| !this.env.awaiting_reset(i)) {
            None
        } else {
            let env = &this.env;
            Some(read_only(new_array(py, n, |m| {
                for (i, stepped) in m.iter_mut().enumerate() {
                    *stepped = !env.awaiting_reset(i);
                }
            })?))
        };
        this.step_with(py, actions, &shape)?;
        let keys = &this.info_keys;
        // The common step's infos, copied: only the values that differ are set.
        let infos = keys.common.bind(py).copy()?;
        let terms = output(&this.reward_terms, py, "reward_terms")?;
        for (k, name) in keys.terms.iter().enumerate() {
            let column = new_array(py, n, |c| {
                for (c, &t) in c.iter_mut().zip(terms.iter().skip(k).step_by(REWARD_TERMS)) {
                    *c = t;
                }
            })?;
            infos.set_item(name.bind(py), column)?;
        }
        if let Some(mask) = &partial {
            for name in keys.term_masks.iter().chain([&keys.diverged_mask]) {
                infos.set_item(name.bind(py), mask)?;
            }
        }
        let codes = output(&this.diverged, py, "diverged")?;
        if codes.iter().any(|&code| code != 0) {
            let names = new_array(py, n, |names| {
                for (name, &code) in names.iter_mut().zip(codes) {
                    *name = keys.divergence_names[usize::from(code)];
                }
            })?;
            infos.set_item(keys.diverged.bind(py), names)?;
        }
        let terminated = output(&this.terminated, py, "terminated")?;
        let truncated = output(&this.truncated, py, "truncated")?;
        if terminated.iter().zip(truncated).any(|(&a, &b)| a | b) {
            let ended: Vec<bool> = terminated
                .iter()
                .zip(truncated)
                .map(|(&a, &b)| a | b)
                .collect();
            let metrics = episode_metrics_arrays(py, &this.env, keys, &ended)?;
            infos.set_item(keys.episode_metrics.bind(py), metrics)?;
            infos.set_item(
                keys.episode_metrics_mask.bind(py),
                new_array(py, n, |m| m.copy_from_slice(&ended))?,
            )?;
        }
        let obs = output(&this.obs, py, "obs")?;
        let rewards = output(&this.rewards, py, "rewards")?;
        Ok((
            new_array(py, [n, this.env.obs_dim()], |o| o.copy_from_slice(obs))?,
            new_array(py, n, |r| r.copy_from_slice(rewards))?,
            new_array(py, n, |t| t.copy_from_slice(terminated))?,
            new_array(py, n, |t| t.copy_from_slice(truncated))?,
            infos,
        ))
    }

    /// The last finished episode's metrics of the environments of `mask`
    /// (a bool array of shape `(num_envs,)`) in Gymnasium's vector form: a
    /// dict of one `(num_envs, 2)` float64 array per metric, zero in the rows
    /// outside `mask`, each with its own `_` mask, a copy of `mask`.
    fn episode_metrics_arrays<'py>(
        slf: &Bound<'py, Self>,
        mask: PyReadonlyArray1<'py, bool>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let this = read(slf)?;
        let mask = mask.as_slice()?;
        check_shape("mask", &[mask.len()], &[this.env.num_envs()])?;
        episode_metrics_arrays(slf.py(), &this.env, &this.info_keys, mask)
    }

    /// Whether environment `index`'s episode ended and its next step resets
    /// it (`autoreset = "next_step"`) or refuses to run (`"disabled"`).
    fn awaiting_reset(slf: &Bound<'_, Self>, index: usize) -> PyResult<bool> {
        let this = read(slf)?;
        this.check_index(index)?;
        Ok(this.env.awaiting_reset(index))
    }

    /// The metrics of environment `index`'s last finished episode.
    fn episode_metrics<'py>(slf: &Bound<'py, Self>, index: usize) -> PyResult<Bound<'py, PyDict>> {
        let this = read(slf)?;
        this.check_index(index)?;
        metrics_dict(slf.py(), &this.env.episode_metrics(index))
    }

    /// The true plant parameters of environment `index`'s episode, as JSON.
    fn plant_params(slf: &Bound<'_, Self>, index: usize) -> PyResult<String> {
        let this = read(slf)?;
        this.check_index(index)?;
        Ok(to_json(&this.env.plant_params(index)).to_string())
    }

    /// The true state `[θ1, θ2, θ̇1, θ̇2]` of environment `index`.
    fn state(slf: &Bound<'_, Self>, index: usize) -> PyResult<[f64; 4]> {
        let this = read(slf)?;
        this.check_index(index)?;
        Ok(this.env.state(index).to_array())
    }

    /// The complete state of environment `index` as bytes: plant, observer,
    /// pending measurement, scenario cursors and random streams, counters
    /// and metric sums. `set_state` continues from it bit for bit.
    fn get_state<'py>(slf: &Bound<'py, Self>, index: usize) -> PyResult<Bound<'py, PyBytes>> {
        let snapshot = read(slf)?.env.snapshot(index).map_err(NativeError::from)?;
        Ok(PyBytes::new(slf.py(), &snapshot.to_bytes()))
    }

    /// Puts environment `index` in the state `state` (from `get_state` of an
    /// environment of the same configuration) and rewrites its outputs: the
    /// observation of that state, zero reward and flags. Anything else raises
    /// `StateError` and leaves the environment untouched.
    fn set_state(slf: &Bound<'_, Self>, index: usize, state: &[u8]) -> PyResult<()> {
        let snapshot = EnvSnapshot::from_bytes(state).map_err(NativeError::from)?;
        let py = slf.py();
        write(slf)?
            .with_outputs(py, |env, _, out| env.restore(index, &snapshot, out))?
            .map_err(NativeError::from)?;
        Ok(())
    }

    /// The controller parameters environment `index` runs with now (the
    /// episode's, scaled by the last action's factors in the gains modes):
    /// `{key: (joint 1, joint 2)}` for every parameter the baseline uses.
    fn controller(slf: &Bound<'_, Self>, index: usize) -> PyResult<NamedValues> {
        let this = read(slf)?;
        this.check_index(index)?;
        Ok(this.env.named_values(&this.env.controller(index)))
    }

    /// Environment `index`'s controller parameters for its episode, before
    /// any scheduling.
    fn episode_controller(slf: &Bound<'_, Self>, index: usize) -> PyResult<NamedValues> {
        let this = read(slf)?;
        this.check_index(index)?;
        Ok(this.env.named_values(&this.env.episode_controller(index)))
    }

    /// Sets named controller parameters of environments (from their next
    /// reset on): `entries` is `[(index, [(key, (joint 1, joint 2)), ...]), ...]`.
    /// A bad index, key or value raises and changes nothing.
    fn set_controllers(slf: &Bound<'_, Self>, entries: Vec<(usize, NamedValues)>) -> PyResult<()> {
        write(slf)?
            .env
            .set_controllers(&entries)
            .map_err(NativeError::from)?;
        Ok(())
    }

    /// The scheduled parameters' keys in action order (empty unless `control`
    /// is `gains` or `gains+residual`).
    #[getter]
    fn schedule(slf: &Bound<'_, Self>) -> PyResult<Vec<String>> {
        Ok(read(slf)?.env.schedule().keys())
    }

    /// Action components per environment.
    #[getter]
    fn action_dim(slf: &Bound<'_, Self>) -> PyResult<usize> {
        Ok(read(slf)?.env.action_dim())
    }

    /// Number of environments.
    #[getter]
    fn num_envs(slf: &Bound<'_, Self>) -> PyResult<usize> {
        Ok(read(slf)?.env.num_envs())
    }

    /// Length of one observation.
    #[getter]
    fn obs_dim(slf: &Bound<'_, Self>) -> PyResult<usize> {
        Ok(read(slf)?.env.obs_dim())
    }

    /// The threads stepping the batch: `num_threads`, or the automatic choice when it is 0.
    #[getter]
    fn num_threads(slf: &Bound<'_, Self>) -> PyResult<usize> {
        Ok(read(slf)?.env.num_threads())
    }

    /// Agent steps per episode.
    #[getter]
    fn episode_steps(slf: &Bound<'_, Self>) -> PyResult<u64> {
        Ok(read(slf)?.env.episode_steps())
    }

    /// The resolved configuration, as JSON.
    #[getter]
    fn config(slf: &Bound<'_, Self>) -> PyResult<String> {
        Ok(read(slf)?.config.clone())
    }

    /// The output arrays by name, each with one entry (or row) per
    /// environment, rewritten in place by `reset` and `step`: `obs` and
    /// `final_obs` `(num_envs, obs_dim)` float32; `rewards` float64;
    /// `terminated`, `truncated`, `has_final` bool; `reward_terms`
    /// `(num_envs, 4)` float64 (tracking, torque, action rate, power); `diverged`
    /// uint8 (0 none, 1 max_error, 2 non_finite); `render_state`
    /// `(num_envs, 9)` float64 (θ1, θ2, θ̇1, θ̇2, θd1, θd2, τ1, τ2, t).
    fn buffers<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyDict>> {
        read(slf)?.buffer_dict(slf.py())
    }
}

impl PyVecEnv {
    /// Copies `actions`, which must have exactly `shape`, into `self.actions`
    /// as float64 (float32, the action space's dtype, widened exactly; other
    /// real dtypes and array-likes through numpy's conversion). A wrong shape
    /// or a non-finite value raises `ActionError` naming the element.
    fn read_actions(&mut self, actions: &Bound<'_, PyAny>, shape: &[usize]) -> PyResult<()> {
        self.actions.clear();
        // numpy's own float32 and float64 descriptors are known by identity:
        // its equivalence test (a cast lookup in a dict when the first guess
        // fails) costs as much as reading the actions.
        let dtype = actions.cast::<PyUntypedArray>().ok().map(|a| a.dtype());
        let is = |known: &Py<PyArrayDescr>| dtype.as_ref().is_some_and(|d| d.is(known));
        if is(&self.action_dtypes[0]) {
            // SAFETY: the object is an array whose dtype is numpy's float32.
            let single = unsafe { actions.cast_unchecked::<PyArrayDyn<f32>>() };
            copy_actions(&mut self.actions, single, shape, f64::from)?;
        } else if is(&self.action_dtypes[1]) {
            // SAFETY: the object is an array whose dtype is numpy's float64.
            let double = unsafe { actions.cast_unchecked::<PyArrayDyn<f64>>() };
            copy_actions(&mut self.actions, double, shape, |x| x)?;
        } else if let Ok(single) = actions.cast::<PyArrayDyn<f32>>() {
            copy_actions(&mut self.actions, single, shape, f64::from)?;
        } else if let Ok(double) = actions.cast::<PyArrayDyn<f64>>() {
            copy_actions(&mut self.actions, double, shape, |x| x)?;
        } else {
            let array = as_f64_array(actions, "actions").map_err(action_error)?;
            check_shape("actions", array.shape(), shape).map_err(action_error)?;
            self.actions.extend(array.as_array().iter().copied());
        }
        check_finite("actions", &self.actions, shape).map_err(action_error)
    }

    /// Steps every environment with `actions`, which must have `shape`.
    fn step_with(
        &mut self,
        py: Python<'_>,
        actions: &Bound<'_, PyAny>,
        shape: &[usize],
    ) -> PyResult<()> {
        self.read_actions(actions, shape)?;
        self.with_outputs(py, |env, a, out| env.step(a, out))?
            .map_err(NativeError::from)?;
        Ok(())
    }

    /// `IndexError` unless `index` is an environment of the batch.
    fn check_index(&self, index: usize) -> PyResult<()> {
        Ok(self.env.check_index(index).map_err(NativeError::from)?)
    }
}

/// Observation feature names, per joint, in order: `previous_action` once
/// per action channel of two (`channels`, the action's length / 2), then
/// the privileged features, then the step-averaged error.
#[pyfunction]
#[pyo3(signature = (privileged, channels = 1, mean_error = false))]
fn observation_features(privileged: bool, channels: usize, mean_error: bool) -> Vec<&'static str> {
    let (head, previous) = OBSERVATION_FEATURES.split_at(OBSERVATION_FEATURES.len() - 1);
    let mut out = head.to_vec();
    out.extend(std::iter::repeat_n(previous[0], channels));
    if privileged {
        out.extend(PRIVILEGED_FEATURES);
    }
    if mean_error {
        out.push(MEAN_ERROR_FEATURE);
    }
    out
}

/// Adds the classes and functions to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyVecEnv>()?;
    m.add_class::<PyEvaluation>()?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(py_list_baselines, m)?)?;
    m.add_function(wrap_pyfunction!(baseline_config, m)?)?;
    m.add_function(wrap_pyfunction!(default_env_config, m)?)?;
    m.add_function(wrap_pyfunction!(observation_features, m)?)?;
    m.add("REWARD_TERM_NAMES", REWARD_TERM_NAMES)?;
    m.add("DIVERGENCE_NAMES", DIVERGENCE_NAMES)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merge_is_recursive_and_replaces_changed_kinds() {
        let mut base = serde_json::json!({"a": 1, "o": {"x": 1, "y": 2}, "r": {"kind": "paper"}, "s": {"kind": "sines", "count": 3}});
        merge(
            &mut base,
            serde_json::json!({"o": {"y": 5}, "r": {"kind": "random_spline", "max_angle": 1.0}, "s": {"count": 1}}),
        );
        assert_eq!(
            base,
            serde_json::json!({"a": 1, "o": {"x": 1, "y": 5}, "r": {"kind": "random_spline", "max_angle": 1.0}, "s": {"kind": "sines", "count": 1}})
        );
    }
}
