//! Paired evaluation: every controller runs on the same seeded scenarios.
//!
//! Scenario `i` of an evaluation seeded `s` is the episode an env seeded
//! `s + i` draws first (the batch's convention), so two evaluations with the
//! same config and seed pose identical problems to whatever controls them.
//! Rust controllers run each scenario to its end in parallel; external
//! policies (Python) step all unfinished scenarios together.

use std::sync::Arc;

use rayon::prelude::*;

use crate::batch::check_seed;
use crate::config::{EnvConfig, ValidConfig};
use crate::control::plan::{Plan, PlanKind, plan};
use crate::control::{Controller, ControllerReport};
use crate::env::{CraneEnv, SharedConfig, Transition};
use crate::error::{CraneError, Result};
use crate::limits::{MAX_EPISODES, MAX_THREADS, MAX_TRACE_ROWS, check_count, try_vec};
use crate::model::dynamics::{ALPHA, BETA, L, PHI, R};
use crate::task::Cause;
use crate::task::episode::Episode;
use crate::task::metrics::{EpisodeMetrics, Recorder, Sample};

/// Columns of a trace row.
pub const TRACE_FIELDS: [&str; 11] = [
    "time",
    "slew",
    "trolley",
    "rope",
    "swing_radial",
    "swing_tangential",
    "position_error",
    "swing_amplitude",
    "action_slew",
    "action_trolley",
    "action_hoist",
];

/// One scenario being run.
struct Run {
    env: CraneEnv,
    /// The scenario as drawn: initial `(q, q̇)` and payload mass.
    initial: [f64; 11],
    recorder: Recorder,
    observation: Vec<f32>,
    action: Vec<f32>,
    outcome: Option<EpisodeMetrics>,
    /// What the controller reported of the episode (planners and MPC).
    report: Option<ControllerReport>,
    trace: Option<Vec<[f64; 11]>>,
}

impl Run {
    fn new(shared: &SharedConfig, seed: u64, trace_rows: usize) -> Result<Self> {
        let config = shared.config();
        let mut env = CraneEnv::sharing(shared.clone(), seed);
        let d = &config.drives;
        let recorder_scale =
            [d.slew.max_speed / d.slew.max_accel, d.trolley.max_speed / d.trolley.max_accel, d.hoist.max_speed / d.hoist.max_accel];
        let mut recorder = Recorder::new(config.sim.dt, recorder_scale);
        recorder.start(crate::task::swing_angle(&env.state().crane, env.state().rigging.as_ref()));
        let mut observation = vec![0.0; crate::task::observation_size(config)];
        env.observe(&mut observation);
        let mut initial = [0.0; 11];
        initial[..10].copy_from_slice(&env.state().crane.to_array());
        initial[10] = env.episode().params.payload_mass;
        let mut run = Self {
            env,
            initial,
            recorder,
            observation,
            action: vec![0.0; config.task.axes.count()],
            outcome: None,
            report: None,
            trace: if trace_rows > 0 { Some(try_vec("traced", trace_rows)?) } else { None },
        };
        run.push_trace(f64::NAN, f64::NAN);
        Ok(run)
    }

    fn push_trace(&mut self, position_error: f64, swing_amplitude: f64) {
        if let Some(trace) = &mut self.trace {
            let s = self.env.state();
            let q = s.crane.q;
            let a = s.previous_action;
            trace.push([s.time, q[PHI], q[R], q[L], q[ALPHA], q[BETA], position_error, swing_amplitude, a[0], a[1], a[2]]);
        }
    }

    /// Steps with `self.action`, records, and finishes the episode if it ended.
    fn advance(&mut self) {
        // One control period, so that the record is per period whatever
        // the config's action repeat (a policy controller holds instead).
        let t: Transition = self.env.step_period(&self.action);
        let config = self.env.config();
        let state = self.env.state();
        let (q, qd) = (&state.crane.q, &state.crane.qd);
        let d = &config.drives;
        let sample = Sample {
            time: state.time,
            position_error: t.position_error,
            swing_amplitude: t.swing_amplitude,
            swing_angle: crate::task::swing_angle(&state.crane, state.rigging.as_ref()),
            // The payload's distance below the trolley (with rigging, the
            // hook's rope and the rigging).
            rope: q[L] + if state.rigging.is_some() { self.env.episode().params.rigging_length } else { 0.0 },
            speeds: [qd[PHI] / d.slew.max_speed, qd[R] / d.trolley.max_speed, qd[L] / d.hoist.max_speed],
            action: state.previous_action,
            in_tolerance: t.in_tolerance,
        };
        self.recorder.record(&sample);
        self.push_trace(t.position_error, t.swing_amplitude);
        self.env.observe(&mut self.observation);
        if t.cause != Cause::Running {
            self.outcome = Some(self.recorder.finish(t.cause));
        }
    }

    /// Runs scenario `scenario` to its end; a non-finite action is an error
    /// naming the scenario and step (stepping it would end the episode as a
    /// silent `invalid_state`).
    fn run_to_end(&mut self, scenario: usize, controller: &mut dyn Controller) -> Result<()> {
        controller.reset(&self.env);
        while self.outcome.is_none() {
            controller.act(&self.env, &self.observation, &mut self.action);
            if let Some((index, value)) = self.action.iter().enumerate().find(|(_, a)| !a.is_finite()) {
                let step = self.env.state().steps;
                return Err(CraneError::ControllerOutput { scenario, step, index, value: f64::from(*value) });
            }
            self.advance();
        }
        self.report = controller.report();
        Ok(())
    }
}

/// A set of scenarios for one configuration and seed.
pub struct Evaluation {
    config: Arc<EnvConfig>,
    seed: u64,
    runs: Vec<Run>,
    pool: rayon::ThreadPool,
}

impl std::fmt::Debug for Evaluation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Evaluation").field("config", &self.config.name).field("episodes", &self.runs.len()).finish()
    }
}

impl Evaluation {
    /// `episodes` scenarios, scenario `i` seeded `seed + i`; the first
    /// `traced` keep a trace of every step ([`TRACE_FIELDS`]).
    pub fn new(config: ValidConfig, episodes: usize, seed: u64, num_threads: Option<usize>, traced: usize) -> Result<Self> {
        check_count("episodes", episodes, 1, MAX_EPISODES, "a number of episodes")?;
        let traced = traced.min(episodes);
        if let Some(n) = num_threads {
            check_count("num_threads", n, 1, MAX_THREADS, "a number of threads")?;
        }
        check_seed("seed", seed.into(), episodes - 1)?;
        // A trace holds the first row and one per step of the longest episode.
        let trace_rows = (config.task.time_limit / config.sim.dt).ceil() as usize + 2;
        if traced.saturating_mul(trace_rows) > MAX_TRACE_ROWS {
            return Err(CraneError::invalid(
                "traced",
                traced,
                format!("at most {MAX_TRACE_ROWS} trace rows in all ({trace_rows} per traced episode of this config)"),
            ));
        }
        if config.task.residual.plan_pool > 0 {
            return Err(CraneError::invalid(
                "task.residual.plan_pool",
                config.task.residual.plan_pool,
                "0: a pool is for training, and an evaluation draws scenario i from seed + i",
            ));
        }
        let shared = SharedConfig::new(Arc::new(config.into_inner()));
        let mut runs = try_vec("episodes", episodes)?;
        for i in 0..episodes {
            runs.push(Run::new(&shared, seed + i as u64, if i < traced { trace_rows } else { 0 })?);
        }
        let available = std::thread::available_parallelism().map_or(1, |n| n.get());
        let threads = num_threads.unwrap_or(available).min(episodes);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| CraneError::State(format!("cannot start {threads} threads: {e}")))?;
        Ok(Self { config: shared.config().clone(), seed, runs, pool })
    }

    /// Number of scenarios.
    pub fn len(&self) -> usize {
        self.runs.len()
    }

    /// Whether there are no scenarios (never: `new` requires one).
    pub fn is_empty(&self) -> bool {
        self.runs.is_empty()
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    /// The scenarios as drawn, `(φ, r, l, α, β, φ̇, ṙ, l̇, α̇, β̇, m2)` each:
    /// identical for every evaluation of the same config and seed.
    pub fn scenarios(&self) -> Vec<[f64; 11]> {
        self.runs.iter().map(|r| r.initial).collect()
    }

    /// The episodes of the scenarios (drawn parameters, drive gains,
    /// targets): what an offline planner plans from before the run.
    pub fn episodes(&self) -> Vec<Episode> {
        self.runs.iter().map(|r| *r.env.episode()).collect()
    }

    /// Runs every unfinished scenario to its end under its own controller
    /// (`controllers[i]` for scenario `i`), in parallel.
    pub fn run(&mut self, controllers: &mut [Box<dyn Controller>]) -> Result<()> {
        self.run_range(0, controllers)
    }

    /// Runs the unfinished scenarios `first..first + controllers.len()` to
    /// their ends, `controllers[j]` for scenario `first + j`: callers run a
    /// large evaluation in chunks to stay interruptible.
    pub fn run_range(&mut self, first: usize, controllers: &mut [Box<dyn Controller>]) -> Result<()> {
        let n = self.runs.len();
        let Some(runs) = first.checked_add(controllers.len()).filter(|end| *end <= n).map(|end| &mut self.runs[first..end]) else {
            return Err(CraneError::Shape {
                what: "controllers",
                expected: format!("at most {} controllers from scenario {first}", n.saturating_sub(first)),
                got: format!("{}", controllers.len()),
            });
        };
        self.pool.install(|| {
            runs.par_iter_mut().zip(controllers.par_iter_mut()).enumerate().try_for_each(|(j, (run, controller))| {
                if run.outcome.is_none() { run.run_to_end(first + j, controller.as_mut()) } else { Ok(()) }
            })
        })
    }

    /// Observations of all scenarios into `out` (`n × obs_size`); finished
    /// scenarios keep their last.
    pub fn observations(&self, out: &mut [f32]) -> Result<()> {
        let size = crate::task::observation_size(&self.config);
        if out.len() != self.runs.len() * size {
            return Err(CraneError::Shape {
                what: "observations",
                expected: format!("({}, {size})", self.runs.len()),
                got: format!("{} elements", out.len()),
            });
        }
        for (run, slot) in self.runs.iter().zip(out.chunks_mut(size)) {
            slot.copy_from_slice(&run.observation);
        }
        Ok(())
    }

    /// Steps every unfinished scenario with its row of `actions` (`n ×
    /// action_size`); rows of finished scenarios are ignored.
    pub fn step(&mut self, actions: &[f32]) -> Result<()> {
        let size = self.config.task.axes.count();
        if actions.len() != self.runs.len() * size {
            return Err(CraneError::Shape {
                what: "actions",
                expected: format!("({}, {size})", self.runs.len()),
                got: format!("{} elements", actions.len()),
            });
        }
        if let Some(i) = actions.iter().position(|a| !a.is_finite()) {
            let scenario = i / size;
            let step = self.runs[scenario].env.state().steps;
            return Err(CraneError::ControllerOutput { scenario, step, index: i % size, value: f64::from(actions[i]) });
        }
        let runs = &mut self.runs;
        self.pool.install(|| {
            runs.par_iter_mut().zip(actions.par_chunks(size)).for_each(|(run, action)| {
                if run.outcome.is_none() {
                    run.action.copy_from_slice(action);
                    run.advance();
                }
            });
        });
        Ok(())
    }

    /// Which scenarios have ended.
    pub fn done(&self) -> Vec<bool> {
        self.runs.iter().map(|r| r.outcome.is_some()).collect()
    }

    /// Metrics of each scenario (`None` while it runs).
    pub fn metrics(&self) -> Vec<Option<EpisodeMetrics>> {
        self.runs.iter().map(|r| r.outcome).collect()
    }

    /// The time-optimal plan of scenario `index` from its start
    /// (`docs/planning.md`), or the cause it has none.
    pub fn plan(&self, index: usize, kind: PlanKind) -> Result<Plan> {
        if index >= self.runs.len() {
            return Err(CraneError::invalid("index", index, format!("a scenario index below {}", self.runs.len())));
        }
        let env = CraneEnv::new(self.config.clone(), self.seed + index as u64);
        Ok(plan(&env, kind)?)
    }

    /// What each scenario's controller reported of its episode (`None`
    /// where it reports nothing or the scenario was stepped from outside).
    pub fn reports(&self) -> Vec<Option<ControllerReport>> {
        self.runs.iter().map(|r| r.report).collect()
    }

    /// The trace of scenario `index`, if it was traced.
    pub fn trace(&self, index: usize) -> Option<&[[f64; 11]]> {
        self.runs.get(index).and_then(|r| r.trace.as_deref())
    }
}
