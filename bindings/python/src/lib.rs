//! `cranegym._native`: the thin pyo3 layer over `cranegym-env`.
//!
//! It converts and validates; the physics lives in the core crate. Heavy
//! calls release the GIL (`py.detach`). The Python package `cranegym` wraps
//! these classes in gymnasium and stable-baselines3 interfaces.

mod convert;
mod errors;
mod remote;

use cranegym_env::shaping::{DEFAULT_V_TOL, Shaper, ShaperKind};
use cranegym_env::{
    AutoReset, Batch as CoreBatch, Cause, Controller, CraneParams, CraneState, DEFAULT_SUBSTEPS, EnvConfig, EpisodeMetrics,
    Evaluation as CoreEvaluation, INFO_FIELDS, Lqr, LqrGains, Mlp, Operator, PolicyController, TRACE_FIELDS, Vec5, observation_names,
    observation_size,
};
use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyReadwriteArray1, PyReadwriteArray2,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use cranegym_env::limits::{MAX_ENVS, MAX_EPISODES, MAX_SUBSTEPS, MAX_THREADS};

use crate::convert::{Seeds, count, crane_params, dict_to_toml, drive_kinds, seeds, slice, slice_mut, step_output};
use crate::errors::{Result, ShapeError, StateError, exclusive, guard};

/// Steps of `simulate` and scenarios of an evaluation run per native call
/// between two checks for Ctrl-C (a chunk takes about a second or less at
/// the default settings; 0.4 s of `simulate` at 1000 substeps).
const CHUNK: usize = 4096;

fn load(config: &str, overrides: Option<&Bound<'_, PyDict>>) -> Result<EnvConfig> {
    let overrides = overrides.map(dict_to_toml).transpose()?;
    Ok(EnvConfig::load(config, overrides)?)
}

/// Loads, merges and validates a configuration; returns it as TOML text.
#[pyfunction]
#[pyo3(signature = (config = "polar_crane", overrides = None))]
fn load_config(config: &str, overrides: Option<&Bound<'_, PyDict>>) -> Result<String> {
    Ok(load(config, overrides)?.to_toml_string())
}

/// Merges override dicts in order (later ones win) by the config's merge
/// rule; returns the merged overrides as TOML text.
#[pyfunction]
#[pyo3(signature = (*layers))]
fn merge_overrides(layers: Vec<Bound<'_, PyDict>>) -> Result<String> {
    let tables = layers.iter().map(dict_to_toml).collect::<PyResult<Vec<_>>>()?;
    toml::to_string(&cranegym_env::merge_overrides(tables))
        .map_err(|e| cranegym_env::CraneError::invalid("overrides", e, "TOML-representable values").into())
}

/// Names of the compiled-in presets.
#[pyfunction]
fn presets() -> Vec<&'static str> {
    cranegym_env::preset_names()
}

/// The TOML text of a compiled-in preset.
#[pyfunction]
fn preset_text(name: &str) -> Result<&'static str> {
    cranegym_env::preset_text(name).ok_or_else(|| {
        cranegym_env::CraneError::UnknownName { kind: "preset", name: name.to_owned(), expected: cranegym_env::preset_names().join(", ") }
            .into()
    })
}

/// Names of the crane parameters, in the order of `CraneParams`.
#[pyfunction]
fn parameter_names() -> Vec<&'static str> {
    CraneParams::NAMES.to_vec()
}

/// Open-loop simulation (`cranegym.simulate` validates and calls this).
#[pyfunction]
#[pyo3(signature = (params, q0, qd0, inputs, dt, drive, substeps = None))]
#[allow(clippy::too_many_arguments)]
fn simulate<'py>(
    py: Python<'py>,
    params: Option<&Bound<'py, PyAny>>,
    q0: PyReadonlyArray1<'py, f64>,
    qd0: PyReadonlyArray1<'py, f64>,
    inputs: PyReadonlyArray2<'py, f64>,
    dt: f64,
    drive: &Bound<'py, PyAny>,
    substeps: Option<&Bound<'py, PyAny>>,
) -> Result<Bound<'py, PyArray2<f64>>> {
    let substeps = substeps.map_or(Ok(DEFAULT_SUBSTEPS), |s| count(s, "substeps", 1, MAX_SUBSTEPS))?;
    let params = crane_params(params)?;
    let kinds = drive_kinds(drive)?;
    let q0 = five("q0", slice("q0", &q0)?)?;
    let qd0 = five("qd0", slice("qd0", &qd0)?)?;
    let shape = inputs.shape();
    if shape[1] != 3 {
        return Err(ShapeError::new_err(format!(
            "wrong shape for `inputs`: expected (T, 3) for (slew, trolley, hoist), got ({}, {})",
            shape[0], shape[1]
        ))
        .into());
    }
    let flat = slice("inputs", &inputs)?;
    let rows: Vec<[f64; 3]> = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let initial = CraneState { q: Vec5::from(q0), qd: Vec5::from(qd0) };
    let mut simulation = cranegym_env::Simulation::new(&params, kinds, initial, dt, substeps)?;
    let mut states = cranegym_env::limits::try_vec("inputs", rows.len() + 1)?;
    states.push(initial.to_array());
    // In chunks, so that Ctrl-C interrupts a long simulation.
    for chunk in rows.chunks(CHUNK) {
        py.detach(|| guard(|| simulation.run(chunk, &mut states)))?;
        py.check_signals()?;
    }
    let n = states.len();
    let array = Array2::from_shape_vec((n, 10), states.into_iter().flatten().collect())
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    Ok(array.into_pyarray(py))
}

fn five(what: &'static str, values: &[f64]) -> Result<[f64; 5]> {
    values.try_into().map_err(|_| {
        ShapeError::new_err(format!("wrong shape for `{what}`: expected (5,) for (phi, r, l, alpha, beta), got ({},)", values.len())).into()
    })
}

fn autoreset_mode(name: &str) -> Result<AutoReset> {
    match name {
        "next_step" => Ok(AutoReset::NextStep),
        "same_step" => Ok(AutoReset::SameStep),
        "disabled" => Ok(AutoReset::Disabled),
        other => Err(cranegym_env::CraneError::UnknownName {
            kind: "autoreset mode",
            name: other.to_owned(),
            expected: "next_step, same_step, disabled".to_owned(),
        }
        .into()),
    }
}

/// A batch of crane environments stepped in one call.
///
/// Buffers are allocated by the caller (the Python wrappers) and written in
/// place; `step` and `reset` release the GIL.
#[pyclass(module = "cranegym._native")]
struct Batch {
    inner: Option<CoreBatch>,
}

impl Batch {
    fn get(&self) -> Result<&CoreBatch> {
        self.inner.as_ref().ok_or_else(|| StateError::new_err("the environment is closed").into())
    }

    fn get_mut(&mut self) -> Result<&mut CoreBatch> {
        self.inner.as_mut().ok_or_else(|| StateError::new_err("the environment is closed").into())
    }
}

#[pymethods]
impl Batch {
    #[new]
    #[pyo3(signature = (config = "polar_crane", num_envs = None, seed = None, num_threads = None, autoreset = "same_step", overrides = None))]
    fn new(
        config: &str,
        num_envs: Option<&Bound<'_, PyAny>>,
        seed: Option<&Bound<'_, PyAny>>,
        num_threads: Option<&Bound<'_, PyAny>>,
        autoreset: &str,
        overrides: Option<&Bound<'_, PyDict>>,
    ) -> Result<Self> {
        let num_envs = num_envs.map_or(Ok(1), |n| count(n, "num_envs", 1, MAX_ENVS))?;
        let seed = seed.map_or(Ok(0), |s| convert::seed(s, "seed", num_envs - 1))?;
        let num_threads = threads(num_threads)?;
        let config = load(config, overrides)?;
        let mode = autoreset_mode(autoreset)?;
        let batch = guard(|| CoreBatch::new(config, num_envs, seed, num_threads, mode))?;
        Ok(Self { inner: Some(batch) })
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> Result<usize> {
        Ok(self.get()?.len())
    }

    /// Threads stepping the batch.
    #[getter]
    fn num_threads(&self) -> Result<usize> {
        Ok(self.get()?.num_threads())
    }

    /// Length of one observation.
    #[getter]
    fn observation_size(&self) -> Result<usize> {
        Ok(self.get()?.observation_size())
    }

    /// Length of one action.
    #[getter]
    fn action_size(&self) -> Result<usize> {
        Ok(self.get()?.action_size())
    }

    /// Names of the observation entries.
    #[getter]
    fn observation_names(&self) -> Result<Vec<String>> {
        Ok(observation_names(self.get()?.config()))
    }

    /// The configuration as TOML text.
    #[getter]
    fn config_toml(&self) -> Result<String> {
        Ok(self.get()?.config().to_toml_string())
    }

    /// Control period [s].
    #[getter]
    fn dt(&self) -> Result<f64> {
        Ok(self.get()?.config().sim.dt)
    }

    /// Whether `close` was called.
    #[getter]
    fn closed(&self) -> bool {
        self.inner.is_none()
    }

    /// Resets all envs (or those where `mask` is true) and writes their
    /// observations; env `i` is reseeded `seed + i` when a seed is given, or
    /// `seed[i]` when a list of seeds (or `None`s) is.
    #[pyo3(signature = (observations, seed = None, mask = None))]
    fn reset(
        slf: &Bound<'_, Self>,
        py: Python<'_>,
        mut observations: PyReadwriteArray2<'_, f32>,
        seed: Option<&Bound<'_, PyAny>>,
        mask: Option<PyReadonlyArray1<'_, bool>>,
    ) -> Result<()> {
        let mut this = exclusive(slf, "environment")?;
        let batch = this.get_mut()?;
        let seeds = seeds(seed, batch.len())?;
        let obs = slice_mut("observations", &mut observations)?;
        let mask = mask.as_ref().map(|m| slice("mask", m)).transpose()?;
        py.detach(|| {
            guard(|| match &seeds {
                Seeds::Stream => batch.reset(None, mask, obs),
                Seeds::Base(seed) => batch.reset(Some(*seed), mask, obs),
                Seeds::Each(each) => batch.reset_each(each, mask, obs),
            })
        })
    }

    /// Steps every env; see `cranegym_env::StepOutput` for the
    /// buffers.
    #[allow(clippy::too_many_arguments)]
    fn step(
        slf: &Bound<'_, Self>,
        py: Python<'_>,
        actions: PyReadonlyArray2<'_, f32>,
        mut observations: PyReadwriteArray2<'_, f32>,
        mut rewards: PyReadwriteArray1<'_, f32>,
        mut terminated: PyReadwriteArray1<'_, u8>,
        mut truncated: PyReadwriteArray1<'_, u8>,
        mut final_observations: PyReadwriteArray2<'_, f32>,
        mut infos: PyReadwriteArray2<'_, f64>,
    ) -> Result<()> {
        let mut this = exclusive(slf, "environment")?;
        let batch = this.get_mut()?;
        let actions = slice("actions", &actions)?;
        let out = step_output(&mut observations, &mut rewards, &mut terminated, &mut truncated, &mut final_observations, &mut infos)?;
        py.detach(|| guard(|| batch.step(actions, out)))
    }

    /// Mechanical states `(φ, r, l, α, β, φ̇, ṙ, l̇, α̇, β̇)`, shape `(n, 10)`.
    fn states<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyArray2<f64>>> {
        let batch = self.get()?;
        let flat: Vec<f64> = batch.envs().iter().flat_map(|e| e.state().crane.to_array()).collect();
        let array =
            Array2::from_shape_vec((batch.len(), 10), flat).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        Ok(array.into_pyarray(py))
    }

    /// Targets `(φ*, r*, l*)`, shape `(n, 3)`.
    fn targets<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyArray2<f64>>> {
        let batch = self.get()?;
        let flat: Vec<f64> = batch
            .envs()
            .iter()
            .flat_map(|e| {
                let t = e.episode().target;
                [t.slew, t.trolley, t.rope]
            })
            .collect();
        let array = Array2::from_shape_vec((batch.len(), 3), flat).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        Ok(array.into_pyarray(py))
    }

    /// Env `index`'s episode: its sampled crane parameters, target, time and
    /// step count.
    fn episode<'py>(&self, py: Python<'py>, index: &Bound<'py, PyAny>) -> Result<Bound<'py, PyDict>> {
        let batch = self.get()?;
        let n = batch.len();
        let out_of_range =
            || pyo3::exceptions::PyIndexError::new_err(format!("env index {index}: expected an integer in [0, {}] for {n} envs", n - 1));
        let index = match count(index, "index", 0, n - 1) {
            Err(errors::Error::Py(e)) if e.is_instance_of::<errors::ConfigError>(py) => return Err(out_of_range().into()),
            other => other?,
        };
        let env = batch.envs().get(index).ok_or_else(out_of_range)?;
        let episode = env.episode();
        let out = PyDict::new(py);
        let params = PyDict::new(py);
        for name in CraneParams::NAMES {
            params.set_item(*name, episode.params.field(name))?;
        }
        out.set_item("params", params)?;
        let t = episode.target;
        out.set_item("target", (t.slew, t.trolley, t.rope))?;
        out.set_item("time", env.state().time)?;
        out.set_item("steps", env.state().steps)?;
        Ok(out)
    }

    /// Releases the envs and threads; later calls raise `StateError`.
    fn close(slf: &Bound<'_, Self>) -> Result<()> {
        exclusive(slf, "environment")?.inner = None;
        Ok(())
    }

    fn __repr__(&self) -> String {
        match &self.inner {
            Some(b) => format!(
                "Batch(config={:?}, num_envs={}, num_threads={}, autoreset={:?})",
                b.config().name,
                b.len(),
                b.num_threads(),
                b.autoreset()
            ),
            None => "Batch(closed)".to_owned(),
        }
    }
}

/// A paired evaluation: scenarios seeded `seed + i`, run by Rust controllers
/// or stepped with external actions, with the episode metrics of each.
#[pyclass(module = "cranegym._native")]
struct Evaluation {
    inner: CoreEvaluation,
}

#[pymethods]
impl Evaluation {
    #[new]
    #[pyo3(signature = (config = "polar_crane", episodes = None, seed = None, num_threads = None, traced = None, overrides = None))]
    fn new(
        config: &str,
        episodes: Option<&Bound<'_, PyAny>>,
        seed: Option<&Bound<'_, PyAny>>,
        num_threads: Option<&Bound<'_, PyAny>>,
        traced: Option<&Bound<'_, PyAny>>,
        overrides: Option<&Bound<'_, PyDict>>,
    ) -> Result<Self> {
        let episodes = episodes.map_or(Ok(100), |n| count(n, "episodes", 1, MAX_EPISODES))?;
        let seed = seed.map_or(Ok(0), |s| convert::seed(s, "seed", episodes - 1))?;
        let num_threads = threads(num_threads)?;
        let traced = traced.map_or(Ok(1), |n| count(n, "traced", 0, MAX_EPISODES))?;
        let config = load(config, overrides)?;
        Ok(Self { inner: guard(|| CoreEvaluation::new(config, episodes, seed, num_threads, traced))? })
    }

    /// Number of scenarios.
    #[getter]
    fn episodes(&self) -> usize {
        self.inner.len()
    }

    /// Length of one action.
    #[getter]
    fn action_size(&self) -> usize {
        self.inner.config().task.axes.count()
    }

    /// Runs every scenario to its end under the operator's trapezoid moves,
    /// shaped by `shaper` (`None`, `"zv"`, `"zvd"`, `"zvdd"`, `"ei"`,
    /// `"ei2"`) designed from the rope length the controllers are told.
    #[pyo3(signature = (shaper))]
    fn run_operator(slf: &Bound<'_, Self>, py: Python<'_>, shaper: Option<&str>) -> Result<()> {
        let mut this = exclusive(slf, "evaluation")?;
        let kind = shaper.map(ShaperKind::parse).transpose()?;
        let config = this.inner.config().clone();
        // Checks the config once, before any scenario runs.
        let controller = Operator::new(&config, kind)?;
        this.run_chunked(py, |_| Ok(Box::new(controller.clone())))
    }

    /// Runs every scenario to its end under the gain-scheduled LQR:
    /// `ropes` (increasing, shape `(k,)`) and `gains` (shape `(k, 2, 4)`:
    /// slew and trolley axis, gains on position, speed, swing angle and
    /// swing rate).
    fn run_lqr(slf: &Bound<'_, Self>, py: Python<'_>, ropes: PyReadonlyArray1<'_, f64>, gains: PyReadonlyArray3<'_, f64>) -> Result<()> {
        let mut this = exclusive(slf, "evaluation")?;
        let ropes = slice("ropes", &ropes)?;
        let k = ropes.len();
        if gains.shape() != [k, 2, 4] {
            return Err(ShapeError::new_err(format!("wrong shape for `gains`: expected ({k}, 2, 4), got {:?}", gains.shape())).into());
        }
        let flat = gains.as_slice().map_err(|_| ShapeError::new_err("`gains` must be C-contiguous"))?;
        let schedule = ropes
            .iter()
            .zip(flat.chunks_exact(8))
            .map(|(rope, g)| LqrGains { rope: *rope, gains: [[g[0], g[1], g[2], g[3]], [g[4], g[5], g[6], g[7]]] })
            .collect::<Vec<_>>();
        let config = this.inner.config().clone();
        let controller = Lqr::new(&config, schedule)?;
        this.run_chunked(py, |_| Ok(Box::new(controller.clone())))
    }

    /// Runs every scenario to its end under an exported policy MLP (the JSON
    /// text `agents/train.py` writes).
    fn run_policy(slf: &Bound<'_, Self>, py: Python<'_>, policy_json: &str) -> Result<()> {
        let mut this = exclusive(slf, "evaluation")?;
        let network = Mlp::from_json(policy_json)?;
        let config = this.inner.config().clone();
        // Checks the sizes once, before any scenario runs.
        let controller = PolicyController::new(&config, network)?;
        this.run_chunked(py, |_| Ok(Box::new(controller.clone())))
    }

    /// Current observations, shape `(episodes, obs_size)`.
    fn observations<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyArray2<f32>>> {
        let size = observation_size(self.inner.config());
        let mut out = vec![0.0f32; self.inner.len() * size];
        self.inner.observations(&mut out)?;
        let array =
            Array2::from_shape_vec((self.inner.len(), size), out).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        Ok(array.into_pyarray(py))
    }

    /// Steps every unfinished scenario with its row of `actions`.
    fn step(slf: &Bound<'_, Self>, py: Python<'_>, actions: PyReadonlyArray2<'_, f32>) -> Result<()> {
        let mut this = exclusive(slf, "evaluation")?;
        let actions = slice("actions", &actions)?;
        let inner = &mut this.inner;
        py.detach(|| guard(|| inner.step(actions)))
    }

    /// Which scenarios have ended, shape `(episodes,)`.
    fn done<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        self.inner.done().into_pyarray(py)
    }

    /// Metrics, shape `(episodes, len(METRIC_NAMES))` (NaN rows for
    /// scenarios still running), and the causes of the episode ends.
    fn metrics<'py>(&self, py: Python<'py>) -> Result<(Bound<'py, PyArray2<f64>>, Vec<&'static str>)> {
        let rows = self.inner.metrics();
        let flat: Vec<f64> = rows.iter().flat_map(|m| m.map_or([f64::NAN; 10], |m| m.values())).collect();
        let causes = rows.iter().map(|m| m.map_or("running", |m| m.cause.name())).collect();
        let array = Array2::from_shape_vec((rows.len(), EpisodeMetrics::NAMES.len()), flat)
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        Ok((array.into_pyarray(py), causes))
    }

    /// The trace of scenario `index` (`TRACE_FIELDS` columns), or `None`.
    fn trace<'py>(&self, py: Python<'py>, index: usize) -> Result<Option<Bound<'py, PyArray2<f64>>>> {
        let Some(rows) = self.inner.trace(index) else { return Ok(None) };
        let array = Array2::from_shape_vec((rows.len(), TRACE_FIELDS.len()), rows.iter().flatten().copied().collect())
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        Ok(Some(array.into_pyarray(py)))
    }

    /// Initial mechanical states and sampled payload masses of the scenarios
    /// (identical for every controller of the same config and seed).
    fn scenarios<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyArray2<f64>>> {
        let flat: Vec<f64> = self.inner.scenarios().into_iter().flatten().collect();
        let array =
            Array2::from_shape_vec((self.inner.len(), 11), flat).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        Ok(array.into_pyarray(py))
    }
}

impl Evaluation {
    /// Runs the scenarios in chunks of [`CHUNK`] with the controllers
    /// `make(i)` builds for scenario `i`, checking for Ctrl-C between chunks.
    fn run_chunked(&mut self, py: Python<'_>, make: impl Fn(usize) -> Result<Box<dyn Controller>>) -> Result<()> {
        let n = self.inner.len();
        for first in (0..n).step_by(CHUNK) {
            let mut controllers = (first..(first + CHUNK).min(n)).map(&make).collect::<Result<Vec<_>>>()?;
            let inner = &mut self.inner;
            py.detach(|| guard(|| inner.run_range(first, &mut controllers)))?;
            py.check_signals()?;
        }
        Ok(())
    }
}

/// Whether `num_threads` is `None` (all cores) or a thread count.
fn threads(num_threads: Option<&Bound<'_, PyAny>>) -> Result<Option<usize>> {
    num_threads.filter(|n| !n.is_none()).map(|n| count(n, "num_threads", 1, MAX_THREADS)).transpose()
}

/// Checks a seed by the rule of every front end (gymnasium's: a
/// non-negative integer, here below 2**64 - offset); returns it.
#[pyfunction]
#[pyo3(signature = (value, offset = 0))]
fn check_seed(value: &Bound<'_, PyAny>, offset: usize) -> Result<u64> {
    convert::seed(value, "seed", offset)
}

/// Checks an integer argument `name` against `[min, max]` with the message
/// of every native front end; returns it.
#[pyfunction]
fn check_count(value: &Bound<'_, PyAny>, name: &str, min: usize, max: usize) -> Result<usize> {
    count(value, name, min, max)
}

/// The shaper's impulse amplitudes and times [s] for natural frequency
/// `omega` [rad/s] and damping `zeta`.
#[pyfunction]
#[pyo3(signature = (kind, omega, zeta = 0.0, v_tol = DEFAULT_V_TOL))]
fn design_shaper(kind: &str, omega: f64, zeta: f64, v_tol: f64) -> Result<(Vec<f64>, Vec<f64>)> {
    let shaper = Shaper::design(ShaperKind::parse(kind)?, omega, zeta, v_tol)?;
    Ok((shaper.amplitudes, shaper.times))
}

/// Residual vibration `V` of shaper `kind` designed for `omega_design`, at
/// each frequency of `omegas`.
#[pyfunction]
#[pyo3(signature = (kind, omega_design, omegas, zeta = 0.0, v_tol = DEFAULT_V_TOL))]
fn residual_vibration(kind: &str, omega_design: f64, omegas: Vec<f64>, zeta: f64, v_tol: f64) -> Result<Vec<f64>> {
    let shaper = Shaper::design(ShaperKind::parse(kind)?, omega_design, zeta, v_tol)?;
    Ok(omegas.iter().map(|w| shaper.residual_vibration(*w, zeta)).collect())
}

/// The names of the episode-end causes, indexed by their code in `infos`.
#[pyfunction]
fn cause_names() -> Vec<&'static str> {
    Cause::ALL.iter().map(|c| c.name()).collect()
}

#[pymodule(name = "_native")]
mod native {
    #[pymodule_export]
    use super::remote::{RemoteBatch, serve, server_status};
    #[pymodule_export]
    use super::{
        Batch, Evaluation, cause_names, check_count, check_seed, design_shaper, load_config, merge_overrides, parameter_names, preset_text,
        presets, residual_vibration, simulate,
    };

    #[pymodule_init]
    fn init(m: &Bound<'_, PyModule>) -> PyResult<()> {
        crate::errors::register(m)?;
        m.add("INFO_FIELDS", super::INFO_FIELDS.to_vec())?;
        m.add("DEFAULT_SUBSTEPS", super::DEFAULT_SUBSTEPS)?;
        m.add("METRIC_NAMES", super::EpisodeMetrics::NAMES.to_vec())?;
        m.add("TRACE_FIELDS", super::TRACE_FIELDS.to_vec())?;
        m.add("SHAPERS", super::ShaperKind::ALL.map(super::ShaperKind::name).to_vec())?;
        m.add("MAX_ENVS", super::MAX_ENVS)?;
        m.add("MAX_EPISODES", super::MAX_EPISODES)?;
        m.add("MAX_THREADS", super::MAX_THREADS)?;
        m.add("MAX_SUBSTEPS", super::MAX_SUBSTEPS)?;
        m.add("__version__", env!("CARGO_PKG_VERSION"))?;
        Ok(())
    }

    use pyo3::prelude::*;
}
