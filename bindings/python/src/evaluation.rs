//! The paired evaluation class.

use cranegym_env::EpisodeMetrics;
use cranegym_env::Mlp;
use cranegym_env::limits::MAX_EPISODES;
use cranegym_env::observation_size;
use cranegym_env::planning::PlanKind;
use cranegym_env::shaping::ShaperSpec;
use cranegym_env::{Controller, Lqr, LqrGains, Mpc, Operator, Playback, PolicyController, TimeOptimal};
use cranegym_env::{Evaluation as CoreEvaluation, TRACE_FIELDS};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::CHUNK;
use crate::convert::{self, Threads, count, matrix, slice};
use crate::errors::{Result, ShapeError, exclusive, guard};

/// A paired evaluation: scenarios seeded `seed + i`, run by Rust controllers
/// or stepped with external actions, with the episode metrics of each.
#[pyclass(module = "cranegym._native")]
pub(crate) struct Evaluation {
    inner: CoreEvaluation,
}

#[pymethods]
impl Evaluation {
    #[new]
    #[pyo3(signature = (config = "polar_crane", episodes = None, seed = None, num_threads = None, traced = None, overrides = None))]
    fn new(
        py: Python<'_>,
        config: &str,
        episodes: Option<&Bound<'_, PyAny>>,
        seed: Option<&Bound<'_, PyAny>>,
        num_threads: Option<Threads>,
        traced: Option<&Bound<'_, PyAny>>,
        overrides: Option<&Bound<'_, PyDict>>,
    ) -> Result<Self> {
        let episodes = episodes.map_or(Ok(100), |n| count(n, "episodes", 1, MAX_EPISODES))?;
        let seed = seed.map_or(Ok(0), |s| convert::seed(s, "seed", episodes - 1))?;
        let num_threads = num_threads.map(|Threads(n)| n);
        let traced = traced.map_or(Ok(1), |n| count(n, "traced", 0, MAX_EPISODES))?;
        let config = crate::config::load(config, overrides)?;
        // Samples every scenario and starts the threads: without the GIL.
        Ok(Self { inner: py.detach(|| guard(|| CoreEvaluation::new(config, episodes, seed, num_threads, traced)))? })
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
    /// shaped by `shaper` (`None` or a name of `SHAPERS`: `"zv"`, …,
    /// `"zv_2mode"`, …) designed from the rope length the controllers are
    /// told.
    #[pyo3(signature = (shaper))]
    fn run_operator(slf: &Bound<'_, Self>, py: Python<'_>, shaper: Option<&str>) -> Result<()> {
        let mut this = exclusive(slf, "evaluation")?;
        let kind = shaper.map(ShaperSpec::parse).transpose()?;
        let config = this.inner.config().clone();
        // Checks the config once, before any scenario runs.
        let controller = Operator::new(&config, kind)?;
        this.run_chunked(py, |_| Ok(Box::new(controller.clone())))
    }

    /// Runs every scenario to its end under the gain-scheduled LQR:
    /// `ropes` (increasing, shape `(k,)`) and `gains` (shape `(k, 2, 4)`:
    /// slew and trolley axis, gains on position, speed, swing angle and
    /// swing rate; or `(k, 2, 6)`, with the gains on the payload's swing
    /// below a hook block and its rate after them).
    fn run_lqr(slf: &Bound<'_, Self>, py: Python<'_>, ropes: PyReadonlyArray1<'_, f64>, gains: PyReadonlyArray3<'_, f64>) -> Result<()> {
        let mut this = exclusive(slf, "evaluation")?;
        let ropes = slice("ropes", &ropes)?;
        let k = ropes.len();
        let shape = gains.shape();
        if shape[..2] != [k, 2] || !matches!(shape[2], 4 | 6) {
            let expected = format!("({k}, 2, 4) or ({k}, 2, 6)");
            return Err(ShapeError::new_err(format!("wrong shape for `gains`: expected {expected}, got {shape:?}")).into());
        }
        let width = shape[2];
        let flat = gains.as_slice().map_err(|_| ShapeError::new_err("`gains` must be C-contiguous"))?;
        // Four gains per axis leave the payload's two at 0.
        let axis = |g: &[f64]| std::array::from_fn(|i| g.get(i).copied().unwrap_or(0.0));
        let schedule = ropes
            .iter()
            .zip(flat.chunks_exact(2 * width))
            .map(|(rope, g)| LqrGains { rope: *rope, gains: [axis(&g[..width]), axis(&g[width..])] })
            .collect::<Vec<_>>();
        let config = this.inner.config().clone();
        let controller = Lqr::new(&config, schedule)?;
        this.run_chunked(py, |_| Ok(Box::new(controller.clone())))
    }

    /// Runs every scenario to its end under the time-optimal plan of its
    /// start (`robust`: over the band of rope lengths), planned when the
    /// scenario starts; a scenario without a plan moves as ZV does and its
    /// report names the cause (`reports()`).
    fn run_time_optimal(slf: &Bound<'_, Self>, py: Python<'_>, robust: bool) -> Result<()> {
        let mut this = exclusive(slf, "evaluation")?;
        let config = this.inner.config().clone();
        let kind = if robust { PlanKind::Robust } else { PlanKind::Nominal };
        // Checks the config once, before any scenario runs.
        let controller = TimeOptimal::new(&config, kind)?;
        this.run_chunked(py, |_| Ok(Box::new(controller.clone())))
    }

    /// Runs every scenario to its end under the MPC (`docs/planning.md`,
    /// "MPC"): its reports count the decisions, the QPs solved and the
    /// fallbacks (`reports()`). `rebuild`: build each QP anew instead of
    /// updating it in place (the same decisions within the solver's
    /// tolerance; for tests).
    #[pyo3(signature = (rebuild = false))]
    fn run_mpc(slf: &Bound<'_, Self>, py: Python<'_>, rebuild: bool) -> Result<()> {
        let mut this = exclusive(slf, "evaluation")?;
        let config = this.inner.config().clone();
        let controller = Mpc::new(&config)?;
        let controller = if rebuild { controller.rebuilding() } else { controller };
        this.run_chunked(py, |_| Ok(Box::new(controller.clone())))
    }

    /// The time-optimal plan of scenario `index` from its start (`robust`:
    /// over the band of rope lengths): its speed references, shape
    /// `(horizon, 2)` (fractions of each axis' `max_speed`), its horizon
    /// [control periods] and its linear settle time [s]. A scenario without a
    /// plan raises `ConfigError` naming the cause (`horizon_cap`,
    /// `limit_too_tight`, `unsupported_model`).
    fn plan<'py>(&self, py: Python<'py>, index: usize, robust: bool) -> Result<(Bound<'py, PyArray2<f32>>, usize, f64)> {
        let kind = if robust { PlanKind::Robust } else { PlanKind::Nominal };
        let inner = &self.inner;
        let plan = py.detach(|| guard(|| inner.plan(index, kind)))?;
        let horizon = plan.horizon;
        Ok((matrix(py, horizon, 2, plan.table)?, horizon, plan.bound))
    }

    /// What the planners and the MPC reported of each scenario, by name,
    /// shape `(episodes,)` each: `horizon` (the plan's, control periods; 0
    /// without one), `bound` (its linear settle time [s]; NaN without one),
    /// `solves` (LPs or QPs), `seconds` (planning when the episode
    /// started), `decision_seconds` (deciding, summed; the MPC) and
    /// `slowest_decision`, `fallbacks`
    /// (decisions that fell back), `decisions`, and `fallback` (a list: the
    /// cause's name, or None). Empty for controllers that report nothing.
    fn reports<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyDict>> {
        let reports = self.inner.reports();
        let out = PyDict::new(py);
        if reports.iter().all(Option::is_none) {
            return Ok(out);
        }
        let all: Vec<_> = reports.iter().map(|r| r.unwrap_or_default()).collect();
        let column = |f: &dyn Fn(&cranegym_env::ControllerReport) -> f64| all.iter().map(f).collect::<Vec<_>>().into_pyarray(py);
        out.set_item("horizon", column(&|r| f64::from(r.horizon)))?;
        out.set_item("bound", column(&|r| r.bound))?;
        out.set_item("solves", column(&|r| f64::from(r.solves)))?;
        out.set_item("seconds", column(&|r| r.seconds))?;
        out.set_item("decision_seconds", column(&|r| r.decision_seconds))?;
        out.set_item("slowest_decision", column(&|r| r.slowest_decision))?;
        out.set_item("fallbacks", column(&|r| f64::from(r.fallbacks)))?;
        out.set_item("decisions", column(&|r| f64::from(r.decisions)))?;
        out.set_item("fallback", all.iter().map(|r| r.fallback).collect::<Vec<_>>())?;
        Ok(out)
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

    /// Runs every scenario to its end under its own precomputed speed
    /// references: `tables` of shape `(episodes, steps, action_size)`,
    /// fractions of each axis' `max_speed` in `[-1, 1]`, row `k` commanding
    /// control period `k`; after the table the references are zero.
    fn run_playback(slf: &Bound<'_, Self>, py: Python<'_>, tables: PyReadonlyArray3<'_, f32>) -> Result<()> {
        let mut this = exclusive(slf, "evaluation")?;
        let (n, axes) = (this.inner.len(), this.inner.config().task.axes.count());
        let shape = tables.shape();
        if shape[0] != n || shape[2] != axes {
            return Err(ShapeError::new_err(format!("wrong shape for `tables`: expected ({n}, steps, {axes}), got {shape:?}")).into());
        }
        let flat = slice("tables", &tables)?;
        let rows = shape[1] * axes;
        let config = this.inner.config().clone();
        // Checks every table before any scenario runs.
        let tables =
            (0..n).map(|i| Playback::new(&config, flat[i * rows..(i + 1) * rows].to_vec())).collect::<std::result::Result<Vec<_>, _>>()?;
        this.run_chunked(py, |i| Ok(Box::new(tables[i].clone())))
    }

    /// What an offline planner needs of each scenario before the run, by
    /// name: `target` `(episodes, 3)` (slew angle, trolley radius, rope
    /// length), `rope_estimate_error` `(episodes,)` (the told rope is
    /// `l (1 + e)`), `suspended_mass` `(episodes,)` [kg] and the PI gains
    /// `kp`, `ki` `(episodes, 3)` of the force drives.
    fn plan_inputs<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyDict>> {
        let episodes = self.inner.episodes();
        let n = episodes.len();
        let column = |f: &dyn Fn(&cranegym_env::Episode) -> f64| episodes.iter().map(f).collect::<Vec<_>>().into_pyarray(py);
        let out = PyDict::new(py);
        let target = episodes.iter().flat_map(|e| [e.target.slew, e.target.trolley, e.target.rope]).collect();
        out.set_item("target", matrix(py, n, 3, target)?)?;
        out.set_item("rope_estimate_error", column(&|e| e.rope_estimate_error))?;
        out.set_item("suspended_mass", column(&|e| e.params.suspended_mass()))?;
        out.set_item("kp", matrix(py, n, 3, episodes.iter().flat_map(|e| e.gains.kp).collect())?)?;
        out.set_item("ki", matrix(py, n, 3, episodes.iter().flat_map(|e| e.gains.ki).collect())?)?;
        Ok(out)
    }

    /// Current observations, shape `(episodes, obs_size)`.
    fn observations<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyArray2<f32>>> {
        let size = observation_size(self.inner.config());
        let mut out = vec![0.0f32; self.inner.len() * size];
        self.inner.observations(&mut out)?;
        matrix(py, self.inner.len(), size, out)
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
        Ok((matrix(py, rows.len(), EpisodeMetrics::NAMES.len(), flat)?, causes))
    }

    /// The trace of scenario `index` (`TRACE_FIELDS` columns), or `None`.
    fn trace<'py>(&self, py: Python<'py>, index: usize) -> Result<Option<Bound<'py, PyArray2<f64>>>> {
        let Some(rows) = self.inner.trace(index) else { return Ok(None) };
        Ok(Some(matrix(py, rows.len(), TRACE_FIELDS.len(), rows.iter().flatten().copied().collect())?))
    }

    /// Initial mechanical states and sampled payload masses of the scenarios
    /// (identical for every controller of the same config and seed).
    fn scenarios<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyArray2<f64>>> {
        let flat: Vec<f64> = self.inner.scenarios().into_iter().flatten().collect();
        matrix(py, self.inner.len(), 11, flat)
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
