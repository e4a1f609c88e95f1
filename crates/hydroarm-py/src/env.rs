//! `VecEnv`, `evaluate` and the configuration helpers: thin wrappers of
//! `hydroarm_env` and `hydroarm_control`.
//!
//! Configuration crosses the boundary as JSON. A user's keyword arguments
//! are merged into the defaults ([`merge`]) and deserialised by serde with
//! unknown fields rejected, so every error names its field.
//!
//! The native `VecEnv` owns numpy output arrays allocated once; `step` reads
//! the action array without copying when it is C-contiguous float64, releases
//! the GIL, and writes into those arrays, which Python sees as they are.

use std::time::Instant;

use hydroarm_control::{list_baselines, BaselineConfig};
use hydroarm_env::{
    evaluate as run_evaluate, Control, EnvConfig, EvaluateConfig, Evaluation, Metrics, Outputs,
    VecEnv, OBSERVATION_FEATURES, PRIVILEGED_FEATURES, RENDER_WIDTH, REWARD_TERMS,
};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde_json::Value;

use crate::convert::{as_f64_array, check_finite, check_shape};
use crate::errors::{config_error, NativeError};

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
    serde_json::from_value(base).map_err(|e| config_error(format!("invalid config: {e}")))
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
        other => {
            return Err(config_error(format!(
                "invalid config `control` = {other:?}: must be 'direct' or 'residual'"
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
        for (name, column) in &tr.columns {
            d.set_item(
                *name,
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
/// the evaluation config (`scenario`, `plant`, `dt_ctrl`, `duration`, `seed`,
/// `sensor_noise`, `n_sub`, `initial_state`, and `baseline` fields).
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

/// A batch of environments stepped together in native code.
#[pyclass(module = "hydroarm._native", name = "VecEnv")]
struct PyVecEnv {
    env: VecEnv,
    config: String,
    obs: Py<PyArray2<f32>>,
    rewards: Py<PyArray1<f64>>,
    terminated: Py<PyArray1<bool>>,
    truncated: Py<PyArray1<bool>>,
    final_obs: Py<PyArray2<f32>>,
    has_final: Py<PyArray1<bool>>,
    reward_terms: Py<PyArray2<f64>>,
    diverged: Py<PyArray1<u8>>,
    render: Py<PyArray2<f64>>,
}

/// Runs `f` with every output buffer borrowed mutably, the GIL released.
macro_rules! with_outputs {
    ($self:ident, $py:ident, |$env:ident, $out:ident| $body:expr) => {{
        let mut obs = $self.obs.bind($py).readwrite();
        let mut rewards = $self.rewards.bind($py).readwrite();
        let mut terminated = $self.terminated.bind($py).readwrite();
        let mut truncated = $self.truncated.bind($py).readwrite();
        let mut final_obs = $self.final_obs.bind($py).readwrite();
        let mut has_final = $self.has_final.bind($py).readwrite();
        let mut reward_terms = $self.reward_terms.bind($py).readwrite();
        let mut diverged = $self.diverged.bind($py).readwrite();
        let mut render = $self.render.bind($py).readwrite();
        let contiguous = "output buffers are C-contiguous";
        let $out = Outputs {
            obs: obs.as_slice_mut().expect(contiguous),
            rewards: rewards.as_slice_mut().expect(contiguous),
            terminated: terminated.as_slice_mut().expect(contiguous),
            truncated: truncated.as_slice_mut().expect(contiguous),
            final_obs: final_obs.as_slice_mut().expect(contiguous),
            has_final: has_final.as_slice_mut().expect(contiguous),
            reward_terms: reward_terms.as_slice_mut().expect(contiguous),
            diverged: diverged.as_slice_mut().expect(contiguous),
            render: render.as_slice_mut().expect(contiguous),
        };
        let $env = &mut $self.env;
        $py.detach(move || $body)
    }};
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
        let (n, d) = (num_envs, env.obs_dim());
        Ok(Self {
            config: resolved,
            obs: PyArray2::zeros(py, [n, d], false).unbind(),
            rewards: PyArray1::zeros(py, n, false).unbind(),
            terminated: PyArray1::from_vec(py, vec![false; n]).unbind(),
            truncated: PyArray1::from_vec(py, vec![false; n]).unbind(),
            final_obs: PyArray2::zeros(py, [n, d], false).unbind(),
            has_final: PyArray1::from_vec(py, vec![false; n]).unbind(),
            reward_terms: PyArray2::zeros(py, [n, REWARD_TERMS], false).unbind(),
            diverged: PyArray1::zeros(py, n, false).unbind(),
            render: PyArray2::zeros(py, [n, RENDER_WIDTH], false).unbind(),
            env,
        })
    }

    /// Resets the environments selected by `mask` (all if None); see the
    /// seeding rules of `TrackingVectorEnv.reset`.
    #[pyo3(signature = (seed = None, seeds = None, mask = None))]
    fn reset(
        &mut self,
        py: Python<'_>,
        seed: Option<u64>,
        seeds: Option<Vec<u64>>,
        mask: Option<Vec<bool>>,
    ) -> PyResult<()> {
        with_outputs!(self, py, |env, out| env.reset(
            seed,
            seeds.as_deref(),
            mask.as_deref(),
            out
        ))
        .map_err(NativeError::from)?;
        Ok(())
    }

    /// Steps every environment with `actions` of shape `(num_envs, 2)`.
    fn step(&mut self, py: Python<'_>, actions: &Bound<'_, PyAny>) -> PyResult<()> {
        let n = self.env.num_envs();
        let array = as_f64_array(actions, "actions")?;
        check_shape("actions", array.shape(), &[n, 2])?;
        let copied;
        let values: &[f64] = match array.as_slice() {
            Ok(slice) => slice,
            Err(_) => {
                copied = array.as_array().iter().copied().collect::<Vec<f64>>();
                &copied
            }
        };
        check_finite("actions", values, &[n, 2])?;
        with_outputs!(self, py, |env, out| env.step(values, out)).map_err(NativeError::from)?;
        Ok(())
    }

    /// The metrics of environment `index`'s last finished episode.
    fn episode_metrics<'py>(&self, py: Python<'py>, index: usize) -> PyResult<Bound<'py, PyDict>> {
        self.check_index(index)?;
        metrics_dict(py, &self.env.episode_metrics(index))
    }

    /// The true plant parameters of environment `index`'s episode, as JSON.
    fn plant_params(&self, index: usize) -> PyResult<String> {
        self.check_index(index)?;
        Ok(to_json(&self.env.plant_params(index)).to_string())
    }

    /// The true state `[θ1, θ2, θ̇1, θ̇2]` of environment `index`.
    fn state(&self, index: usize) -> PyResult<[f64; 4]> {
        self.check_index(index)?;
        Ok(self.env.state(index).to_array())
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.env.num_envs()
    }

    /// Length of one observation.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.env.obs_dim()
    }

    /// Agent steps per episode.
    #[getter]
    fn episode_steps(&self) -> u64 {
        self.env.episode_steps()
    }

    /// The resolved configuration, as JSON.
    #[getter]
    fn config(&self) -> &str {
        &self.config
    }

    /// Observations, `(num_envs, obs_dim)` float32; rewritten in place by `reset` and `step`.
    #[getter]
    fn obs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        self.obs.bind(py).clone()
    }

    /// Rewards, `(num_envs,)` float64.
    #[getter]
    fn rewards<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.rewards.bind(py).clone()
    }

    /// Terminated flags, `(num_envs,)` bool.
    #[getter]
    fn terminated<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        self.terminated.bind(py).clone()
    }

    /// Truncated flags, `(num_envs,)` bool.
    #[getter]
    fn truncated<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        self.truncated.bind(py).clone()
    }

    /// Final observations of episodes reset in the same step (same-step autoreset).
    #[getter]
    fn final_obs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        self.final_obs.bind(py).clone()
    }

    /// Whether `final_obs` holds a final observation, `(num_envs,)` bool.
    #[getter]
    fn has_final<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        self.has_final.bind(py).clone()
    }

    /// Unweighted reward terms `(num_envs, 3)`: tracking, torque, action rate.
    #[getter]
    fn reward_terms<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.reward_terms.bind(py).clone()
    }

    /// Divergence codes `(num_envs,)` uint8: 0 none, 1 max_error, 2 non_finite.
    #[getter]
    fn diverged<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u8>> {
        self.diverged.bind(py).clone()
    }

    /// Render state `(num_envs, 9)`: θ1, θ2, θ̇1, θ̇2, θd1, θd2, τ1, τ2, t.
    #[getter]
    fn render_state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.render.bind(py).clone()
    }
}

impl PyVecEnv {
    fn check_index(&self, index: usize) -> PyResult<()> {
        let n = self.env.num_envs();
        if index < n {
            Ok(())
        } else {
            Err(pyo3::exceptions::PyIndexError::new_err(format!(
                "environment index {index} out of range for {n} environments"
            )))
        }
    }
}

/// Observation feature names, per joint, in order (privileged ones last).
#[pyfunction]
fn observation_features(privileged: bool) -> Vec<&'static str> {
    let mut out = OBSERVATION_FEATURES.to_vec();
    if privileged {
        out.extend(PRIVILEGED_FEATURES);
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
