//! Minimum-time swing-free plans: the physical limit of a move
//! (`docs/planning.md`).
//!
//! Per scenario and horizontal axis — the slew as an arc at the mean of the
//! start and target trolley radii with the tangential swing, the trolley
//! with the radial swing — the linearised crane under its drive
//! ([`plant`]) must reach the axis' share of the task's success set and
//! stay there through the hold. The shortest such horizon is bisected over
//! feasibility LPs ([`lp`], solved by Clarabel) that are built once per
//! scenario and axis. Along a hoist the model is time-varying (the rope of
//! every period, predicted from the hoist's own profile); below a hook
//! block it is the double pendulum with end conditions on both modes; where
//! the slew is fast (the tower crane) the nonlinear crane's departure from
//! the linear model is fed back as an offset of every period and the plan
//! solved again until it holds on the nonlinear model. The robust plan
//! imposes the end conditions at the told rope and across a band around it.

pub(crate) mod base;
pub(crate) mod lp;
pub(crate) mod plant;

use std::time::Instant;

use nalgebra::DVector;

use crate::config::{ActionAxes, ActionMode, EnvConfig};
use crate::control::operator::Operator;
use crate::control::profile::Trapezoid;
use crate::control::shaper::ShaperSpec;
use crate::control::{Controller, ControllerReport};
use crate::env::{CraneEnv, hoist_speed};
use crate::error::CraneError;
use crate::limits::{MAX_PLAN_HOLD, MAX_PLAN_PERIODS};
use crate::model::drive::shaped_rate;
use crate::model::dynamics::{ALPHA, BETA, L, PHI, R, wrap_angle};
use crate::task::episode::Episode;
use crate::task::state::EnvState;
use lp::{HorizonLp, RopeModel};
use plant::{AxisPlant, Hook, Share};

/// Relative half-width of the band of rope lengths the robust plan holds
/// its end conditions over, about the told length (`docs/planning.md`,
/// "The robust plan": chosen by measurement on `length_error`).
pub const ROBUST_BAND: f64 = 0.2;
/// Rope lengths of the robust plan: the told one and the band's two ends.
const ROBUST_ROPES: [f64; 2] = [-ROBUST_BAND, ROBUST_BAND];
/// The largest slew centrifugal acceleration at top slew speed and the
/// largest radius, as a share of the trolley's acceleration limit, that the
/// plan leaves to its margin; above it the plan is corrected along the
/// nonlinear crane's trajectory ([`SCP_ITERATIONS`]).
pub const CENTRIFUGAL_SHARE: f64 = 0.1;
/// Plans solved again with the nonlinear crane's offsets before the best is kept.
pub const SCP_ITERATIONS: usize = 6;

/// Why a scenario has no plan.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanFailure {
    /// No horizon up to the cap (the time limit less the hold) reaches the
    /// success set.
    HorizonCap {
        /// `"slew"` or `"trolley"`.
        axis: &'static str,
        /// The cap [control periods].
        cap: usize,
    },
    /// The success set is out of reach within the cap because of a drive
    /// limit: with the limit lifted the axis would plan.
    LimitTooTight {
        /// `"slew"` or `"trolley"`.
        axis: &'static str,
        /// The limit's config field, e.g. `drives.trolley.max_force`.
        limit: String,
    },
    /// The config is not one the planner models.
    Unsupported {
        /// The config field.
        field: &'static str,
        /// Its value.
        value: String,
        /// What the planner plans.
        expected: &'static str,
    },
}

impl PlanFailure {
    /// The cause's name: `horizon_cap`, `limit_too_tight` or `unsupported_model`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::HorizonCap { .. } => "horizon_cap",
            Self::LimitTooTight { .. } => "limit_too_tight",
            Self::Unsupported { .. } => "unsupported_model",
        }
    }
}

impl std::fmt::Display for PlanFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::HorizonCap { axis, cap } => {
                write!(f, "horizon cap reached: no {axis} plan of at most {cap} control periods (the time limit less the hold) settles")
            }
            Self::LimitTooTight { axis, limit } => {
                write!(f, "limit too tight: `{limit}` keeps the {axis} from settling within the horizon cap")
            }
            Self::Unsupported { field, value, expected } => {
                write!(f, "unsupported model: `{field}` = {value}; the planner plans {expected}")
            }
        }
    }
}

impl From<PlanFailure> for CraneError {
    fn from(failure: PlanFailure) -> Self {
        CraneError::Plan(failure)
    }
}

/// A scenario's plan.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Speed references, one row of the commanded axes per control period,
    /// fractions of each axis' `max_speed`.
    pub table: Vec<f32>,
    /// Periods until both axes are in their success sets.
    pub horizon: usize,
    /// The linear model's settle time, `(horizon − 1) dt` [s] (the
    /// evaluation's settle time starts with the period that led into the set).
    pub bound: f64,
    /// LPs solved.
    pub solves: usize,
    /// LPs the solver did not finish (numerical trouble), counted as
    /// infeasible horizons.
    pub solver_failures: usize,
    /// Solves corrected along the nonlinear crane (0 where none was needed).
    pub corrections: usize,
    /// Whether the plan settled the nonlinear crane where it was simulated
    /// (`None`: not simulated, the linearisation being exact enough).
    pub holds: Option<bool>,
    /// Each axis' offsets of the linear model along the nonlinear crane's
    /// trajectory that the plan was solved with (empty: none).
    pub(crate) offsets: [Vec<DVector<f64>>; 2],
}

/// What the planner is asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanKind {
    /// At the told rope (`time_optimal`).
    Nominal,
    /// Over the band of [`ROBUST_BAND`] around it (`time_optimal_robust`).
    Robust,
}

/// Plans the episode of `env` from its current state.
pub fn plan(env: &CraneEnv, kind: PlanKind) -> Result<Plan, PlanFailure> {
    plan_from(env.config(), env.episode(), env.state(), kind)
}

/// Plans `episode` of `config` from `state`.
pub fn plan_from(config: &EnvConfig, episode: &Episode, state: &EnvState, kind: PlanKind) -> Result<Plan, PlanFailure> {
    check_plannable(config)?;
    plan_scenario(config, episode, state, &Scenario::new(config, episode, state, kind))
}

/// [`plan_from`] with the linear model's planned trajectory: at the start
/// and after every period of the table and the hold after it, each axis'
/// position along the axis [m] and swing `θ1` [rad], as
/// `[x_slew, θ_slew, x_trolley, θ_trolley]`.
pub(crate) fn plan_with_path(
    config: &EnvConfig,
    episode: &Episode,
    state: &EnvState,
    kind: PlanKind,
) -> Result<(Plan, PlannedPath), PlanFailure> {
    check_plannable(config)?;
    let scenario = Scenario::new(config, episode, state, kind);
    let plan = plan_scenario(config, episode, state, &scenario)?;
    let path = PlannedPath { points: scenario.path(&plan), arc: scenario.axes.arc, start: scenario.axes.start };
    Ok((plan, path))
}

/// A plan's trajectory in the axes' coordinates ([`plan_with_path`]).
pub(crate) struct PlannedPath {
    /// `[x_slew, θ_slew, x_trolley, θ_trolley]` at the start and after every period.
    pub points: Vec<[f32; 4]>,
    /// The slew's arc radius [m].
    pub arc: f64,
    /// The slew angle [rad] and trolley radius [m] the positions count from.
    pub start: [f64; 2],
}

fn plan_scenario(config: &EnvConfig, episode: &Episode, state: &EnvState, scenario: &Scenario) -> Result<Plan, PlanFailure> {
    if !scenario.needs_correction(config) {
        return scenario.solve(&[vec![], vec![]], None);
    }
    // The fast slew: correct the linear model along the nonlinear crane's
    // trajectory until the plan holds on it (or keep the last).
    let mut offsets = [vec![], vec![]];
    let (mut solves, mut failures) = (0, 0);
    let mut best: Option<Plan> = None;
    for iteration in 0..SCP_ITERATIONS {
        let mut plan = scenario.solve(&offsets, best.as_ref().map(|p: &Plan| p.horizon))?;
        solves += plan.solves;
        failures += plan.solver_failures;
        let (holds, next) = scenario.simulate(config, episode, state, &plan);
        plan.solves = solves;
        plan.solver_failures = failures;
        plan.corrections = iteration;
        plan.holds = Some(holds);
        if holds {
            return Ok(plan);
        }
        offsets = next;
        best = Some(plan);
    }
    best.ok_or(PlanFailure::HorizonCap { axis: "slew", cap: scenario.cap })
}

/// Refuses what the planner does not model: it plans speed references,
/// which a speed-mode controller plays and a residual env's base commands.
pub(crate) fn check_plannable(config: &EnvConfig) -> Result<(), PlanFailure> {
    if config.task.action_mode == ActionMode::Acceleration {
        return Err(PlanFailure::Unsupported {
            field: "task.action_mode",
            value: format!("{:?}", config.task.action_mode).to_lowercase(),
            expected: "speed references (\"speed\")",
        });
    }
    if config.task.axes != ActionAxes::SlewTrolley {
        return Err(PlanFailure::Unsupported {
            field: "task.axes",
            value: "\"all\"".into(),
            expected: "the slew and the trolley, the hoist running its own profile (\"slew_trolley\")",
        });
    }
    Ok(())
}

const AXES: [&str; 2] = ["slew", "trolley"];

/// One scenario's two axes, their rope profiles and tolerances.
struct Scenario {
    plants: [AxisPlant; 2],
    shares: [Share; 2],
    /// The told rope per sample, and the band's factors.
    ropes: Vec<f64>,
    band: Vec<f64>,
    hold: usize,
    cap: usize,
    dt: f64,
    axes: Axes,
}

impl Scenario {
    fn new(config: &EnvConfig, episode: &Episode, state: &EnvState, kind: PlanKind) -> Self {
        let axes = Axes::of(config, episode, state);
        let plants = axes.plants.clone();
        let task = &config.task;
        let shares = [0, 1].map(|i| Share::of(task.position_tolerance, task.swing_tolerance, plants[i].max_speed));
        let dt = config.sim.dt;
        let hold = (task.hold_time / dt - 1e-9).ceil() as usize;
        let cap = ((task.time_limit / dt + 1e-9).floor() as usize).saturating_sub(hold).min(MAX_PLAN_PERIODS);
        let hold = hold.min(MAX_PLAN_HOLD);
        let band = match kind {
            PlanKind::Nominal => vec![],
            PlanKind::Robust => ROBUST_ROPES.to_vec(),
        };
        let ropes = rope_profile(config, episode, state, cap + hold + 1);
        Self { plants, shares, ropes, band, hold, cap, dt, axes }
    }

    /// Whether the slew is fast enough for its centrifugal acceleration to
    /// need correcting along the nonlinear trajectory.
    fn needs_correction(&self, config: &EnvConfig) -> bool {
        let c = &config.crane;
        let radius = c.trolley_min.abs().max(c.trolley_max.abs());
        let d = &config.drives;
        radius * d.slew.max_speed * d.slew.max_speed > CENTRIFUGAL_SHARE * d.trolley.max_accel
    }

    /// The rope models of axis `i` for `periods` periods: the told rope and
    /// each band factor, with the per-period offsets `offsets`.
    fn models(&self, i: usize, periods: usize, offsets: &[DVector<f64>]) -> Vec<RopeModel> {
        let plant = &self.plants[i];
        let n = plant.states();
        std::iter::once(1.0)
            .chain(self.band.iter().map(|b| 1.0 + b))
            .map(|factor| {
                let ropes: Vec<f64> = (0..=periods).map(|k| self.ropes[k.min(self.ropes.len() - 1)] * factor).collect();
                let steps = plant
                    .along(&ropes, self.dt, periods)
                    .into_iter()
                    .enumerate()
                    .map(|(k, m)| (m.a, m.b, offsets.get(k).cloned().unwrap_or_else(|| DVector::zeros(n))))
                    .collect();
                RopeModel { steps, ropes, start: plant.start.clone() }
            })
            .collect()
    }

    fn lp(&self, i: usize, max_horizon: usize, offsets: &[DVector<f64>]) -> HorizonLp {
        let models = self.models(i, max_horizon + self.hold + 1, offsets);
        HorizonLp::new(self.plants[i].clone(), self.shares[i], models, max_horizon, self.hold, self.dt)
    }

    /// Horizons that usually bracket axis `i`'s shortest: below, the rigid
    /// trapezoid over the distance less the tolerance; above, the whole
    /// trapezoid, half a swing period (ZV's delay) and twice the lag.
    fn bracket(&self, i: usize) -> (i64, usize) {
        let p = &self.plants[i];
        let rope = self.ropes[0];
        let low = Trapezoid::plan((p.distance.abs() - self.shares[i].position).max(0.0), p.max_speed, p.max_accel).duration();
        let high = Trapezoid::plan(p.distance.abs(), p.max_speed, p.max_accel).duration()
            + std::f64::consts::PI * (rope / p.gravity).sqrt()
            + 2.0 * p.lag;
        ((low / self.dt).floor() as i64 - 1, ((high / self.dt).ceil() as usize).clamp(1, self.cap.max(1)))
    }

    /// Plans both axes with `offsets` (per axis, per period; empty: none),
    /// starting the search at `hint` (a previous plan's horizon) if given.
    fn solve(&self, offsets: &[Vec<DVector<f64>>; 2], hint: Option<usize>) -> Result<Plan, PlanFailure> {
        let brackets = [self.bracket(0), self.bracket(1)];
        // A rigid move alone longer than the cap needs no LP to fail.
        if let Some(i) = (0..2).find(|&i| brackets[i].0 >= self.cap as i64) {
            return Err(PlanFailure::HorizonCap { axis: AXES[i], cap: self.cap });
        }
        // The slower axis first: the other is then usually feasible at its horizon.
        let order = if brackets[1].1 > brackets[0].1 { [1, 0] } else { [0, 1] };
        // The first axis' LP spans the part of its bracket the shortest lies
        // in (the lowest 55 %: at most 51 % on 100 nominal scenarios), the
        // other's the first's horizon; a longer horizon rebuilds an LP.
        let mut searches: [Search; 2] = [0, 1].map(|_| Search { lp: None, solves: 0, failures: 0, found: None });
        let first = order[0];
        let (low, high) = brackets[first];
        let mut probes = Probes::default();
        let (span, guess) = match hint {
            // The previous correction's horizon: the shortest is usually there
            // or a period or two away.
            Some(h) => (h + h / 10, h),
            None => {
                let base = low.max(0) as usize;
                // From the bracket's low end, the first probe is 30 % into it
                // (the mean of the shortest's place in it on 100 nominal
                // scenarios).
                (base + (11 * (high - base.min(high))).div_ceil(20), base + (3 * (high - base.min(high))).div_ceil(10))
            }
        };
        searches[first].lp = Some(self.lp(first, span.clamp(1, self.cap.max(1)), &offsets[first]));
        let opening = match hint {
            Some(h) => vec![h.clamp(1, self.cap.max(1)), h.saturating_sub(1)],
            None => usize::try_from(low).ok().into_iter().collect(),
        };
        for n in opening.into_iter().filter(|&n| n >= 1 && n < self.cap) {
            let outcome = self.at(first, &mut searches[first], n, &offsets[first]);
            probes.record(n, outcome.sigma, outcome.references.is_some());
        }
        let mut horizon = self.shortest(first, &mut searches[first], probes, guess, high.max(guess), &offsets[first])?;
        'combine: loop {
            for &i in &order {
                if searches[i].found.as_ref().is_some_and(|(h, _)| *h == horizon) {
                    continue;
                }
                let outcome = self.at(i, &mut searches[i], horizon, &offsets[i]);
                if outcome.references.is_none() {
                    let high = brackets[i].1.max(horizon + 1);
                    let guess = (horizon + high).div_ceil(2);
                    let mut probes = Probes::default();
                    probes.record(horizon, outcome.sigma, false);
                    horizon = self.shortest(i, &mut searches[i], probes, guess, high, &offsets[i])?;
                    continue 'combine;
                }
            }
            break;
        }
        let solves = searches.iter().map(|s| s.solves + s.lp.as_ref().map_or(0, |lp| lp.solves)).sum();
        let solver_failures = searches.iter().map(|s| s.failures + s.lp.as_ref().map_or(0, |lp| lp.failures)).sum();
        let mut table = vec![0.0f32; 2 * horizon];
        for (i, search) in searches.iter().enumerate() {
            let (_, u) = search.found.as_ref().unwrap_or_else(|| unreachable!("both axes were solved at the horizon"));
            for (k, value) in u.iter().enumerate() {
                table[2 * k + i] = (value / self.plants[i].max_speed).clamp(-1.0, 1.0) as f32;
            }
        }
        let bound = horizon.saturating_sub(1) as f64 * self.dt;
        Ok(Plan { table, horizon, bound, solves, solver_failures, corrections: 0, holds: None, offsets: offsets.clone() })
    }

    /// Axis `i` at `horizon`, building its LP where it has none or the
    /// horizon is beyond it (to a tenth more than the horizon, up to the
    /// cap); a feasible horizon's references become the search's.
    fn at(&self, i: usize, search: &mut Search, horizon: usize, offsets: &[DVector<f64>]) -> lp::Outcome {
        let span = search.lp.as_ref().map(HorizonLp::max_horizon);
        if span.is_none_or(|m| horizon > m) {
            search.solves += search.lp.as_ref().map_or(0, |lp| lp.solves);
            search.failures += search.lp.as_ref().map_or(0, |lp| lp.failures);
            let span = if span.is_none() { horizon } else { (horizon + horizon / 10).min(self.cap.max(horizon)) };
            search.lp = Some(self.lp(i, span, offsets));
        }
        let lp = search.lp.as_mut().unwrap_or_else(|| unreachable!("built above"));
        let outcome = lp.solve(horizon);
        if let Some(u) = &outcome.references {
            search.found = Some((horizon, u.clone()));
        }
        outcome
    }

    /// Axis `i`'s shortest feasible horizon, from the horizons `probes`
    /// holds (and `guess`, where they leave the boundary open).
    ///
    /// The LP's `σ(N)` is continuous in the horizon: positive (the
    /// violation) below the shortest, negative (the margin) above it, down
    /// to −1 (the payload at rest on the target), so the search is a regula
    /// falsi on it ([`next_probe`]) rather than a bisection. From rest `σ`
    /// decreases with the horizon (a longer one can wait a period at the
    /// start), so this is the shortest; with an initial swing waiting
    /// shifts its phase, and the horizon found is feasible with the one
    /// before it infeasible, but may exceed the shortest by a few periods.
    fn shortest(
        &self,
        i: usize,
        search: &mut Search,
        mut probes: Probes,
        guess: usize,
        high: usize,
        offsets: &[DVector<f64>],
    ) -> Result<usize, PlanFailure> {
        let cap = self.cap.max(1);
        let high = high.clamp(1, cap);
        loop {
            let a = probes.infeasible.last().map_or(0, |p| p.0);
            match probes.feasible {
                Some((b, _)) if b - a <= 1 => return Ok(b),
                None if a >= cap => return Err(self.failure(i, offsets)),
                _ => {}
            }
            let c = probes.next(guess, high, cap);
            let outcome = self.at(i, search, c, offsets);
            probes.record(c, outcome.sigma, outcome.references.is_some());
        }
    }

    /// Why axis `i` does not plan within the cap: a force drive that plans
    /// with its force limit lifted is held back by that limit.
    fn failure(&self, i: usize, offsets: &[DVector<f64>]) -> PlanFailure {
        let plant = &self.plants[i];
        if plant.force {
            let lifted = AxisPlant { max_force: f64::INFINITY, ..plant.clone() };
            let models = self.models(i, self.cap + self.hold + 1, offsets);
            let mut lp = HorizonLp::new(lifted, self.shares[i], models, self.cap, self.hold, self.dt);
            if lp.solve(self.cap).references.is_some() {
                return PlanFailure::LimitTooTight { axis: AXES[i], limit: format!("drives.{}.max_force", AXES[i]) };
            }
        }
        PlanFailure::HorizonCap { axis: AXES[i], cap: self.cap }
    }

    /// Runs `plan` on the nonlinear crane from `state` (no disturbances)
    /// until the episode ends: whether it succeeded, and each axis' offsets
    /// `s_{k+1} − (A s_k + B u_k)` of the linear model along the trajectory.
    fn simulate(&self, config: &EnvConfig, episode: &Episode, state: &EnvState, plan: &Plan) -> (bool, [Vec<DVector<f64>>; 2]) {
        // Without a base a residual env steps the references as they are.
        let mut state = EnvState { operator: None, plan: None, ..state.clone() };
        let mut trajectory = vec![self.axes.measure(&state)];
        let mut inputs = vec![];
        let success = loop {
            let k = trajectory.len() - 1;
            let row = plan.table.get(2 * k..2 * k + 2).map_or([0.0, 0.0], |r| [r[0], r[1]]);
            let transition = crate::env::step(config, episode, &mut state, &row);
            inputs.push(row);
            trajectory.push(self.axes.measure(&state));
            if transition.cause != crate::task::Cause::Running {
                break transition.cause == crate::task::Cause::Success;
            }
        };
        let offsets = [0, 1].map(|i| {
            let plant = &self.plants[i];
            let models = plant.along(&self.ropes, self.dt, inputs.len());
            (0..inputs.len())
                .map(|k| {
                    let u = f64::from(inputs[k][i]) * plant.max_speed;
                    &trajectory[k + 1][i] - (&models[k].a * &trajectory[k][i] + &models[k].b * u)
                })
                .collect()
        });
        (success, offsets)
    }

    /// The linear model's trajectory under `plan` (see [`plan_with_path`]),
    /// with the offsets it was solved with: the start, then the state after
    /// each period.
    fn path(&self, plan: &Plan) -> Vec<[f32; 4]> {
        let rows = plan.table.len() / 2;
        let periods = rows + self.hold;
        let mut path = vec![[0.0f32; 4]; periods + 1];
        for (i, plant) in self.plants.iter().enumerate() {
            let steps = &self.models(i, periods, &plan.offsets[i])[0].steps;
            let swing = plant.swing();
            let mut s = plant.start.clone();
            path[0][2 * i] = s[0] as f32;
            path[0][2 * i + 1] = s[swing] as f32;
            for (k, (a, b, offset)) in steps.iter().enumerate().take(periods) {
                let u = plan.table.get(2 * k + i).map_or(0.0, |&r| f64::from(r)) * plant.max_speed;
                s = a * &s + b * u + offset;
                path[k + 1][2 * i] = s[0] as f32;
                path[k + 1][2 * i + 1] = s[swing] as f32;
            }
        }
        path
    }
}

/// A scenario's two horizontal axes as the planners model them: the slew
/// (as an arc at the mean of the start and target trolley radii, with the
/// tangential swing) and the trolley (with the radial swing), from the
/// state they start in.
#[derive(Debug, Clone)]
pub(crate) struct Axes {
    /// Slew and trolley.
    pub plants: [AxisPlant; 2],
    /// The slew's arc radius [m].
    pub arc: f64,
    /// The slew angle [rad] and trolley radius [m] the axes' positions count from.
    pub start: [f64; 2],
}

impl Axes {
    pub(crate) fn of(config: &EnvConfig, episode: &Episode, state: &EnvState) -> Self {
        let (p, crane, target) = (&episode.params, &state.crane, &episode.target);
        let (q, qd) = (&crane.q, &crane.qd);
        let d = &config.drives;
        let arc = 0.5 * (q[R] + target.trolley);
        let hook = p.has_rigging().then_some(Hook { hook_mass: p.hook_mass, payload_mass: p.payload_mass, rigging: p.rigging_length });
        let rigging = state.rigging.unwrap_or_default();
        let axis = |i: usize| {
            let (drive, scale) = if i == 0 { (&d.slew, arc) } else { (&d.trolley, 1.0) };
            let (swing, rate, swing2, rate2) = if i == 0 {
                (q[BETA], qd[BETA], rigging.angles[1], rigging.rates[1])
            } else {
                (q[ALPHA], qd[ALPHA], rigging.angles[0], rigging.rates[0])
            };
            let force = drive.kind == crate::model::params::DriveKind::Force;
            // The PI gains were designed for the rigid inertias at the start
            // radius; along the axis they act on m1 (the slew: J / arc² + m1).
            let (gain, base_mass) =
                if i == 0 { (1.0 / (arc * arc), p.bridge_inertia / (arc * arc) + p.trolley_mass) } else { (1.0, p.trolley_mass) };
            let plant = AxisPlant {
                force,
                lag: drive.time_constant,
                max_speed: drive.max_speed * scale,
                max_accel: drive.max_accel * scale,
                max_force: drive.max_force / scale,
                kp: episode.gains.kp[i] * gain,
                ki: episode.gains.ki[i] * gain,
                base_mass,
                load: p.suspended_mass(),
                gravity: p.gravity,
                distance: if i == 0 { arc * wrap_angle(target.slew - q[PHI]) } else { target.trolley - q[R] },
                hook,
                start: DVector::zeros(0),
            };
            let mut start = DVector::zeros(plant.states());
            let setpoint = if force { state.drives.setpoint[i] } else { qd[i] };
            start[1] = qd[i] * scale;
            start[plant.setpoint()] = setpoint * scale;
            let t1 = plant.swing();
            start[t1] = swing;
            start[t1 + 1] = rate;
            if hook.is_some() {
                start[t1 + 2] = swing2;
                start[t1 + 3] = rate2;
            }
            if force {
                start[3] = state.drives.integral[i] / scale / base_mass;
            }
            AxisPlant { start, ..plant }
        };
        Self { plants: [axis(0), axis(1)], arc, start: [q[PHI], q[R]] }
    }

    /// Each axis' state vector of the linear model, read off the crane.
    pub(crate) fn measure(&self, state: &EnvState) -> [DVector<f64>; 2] {
        let (q, qd) = (&state.crane.q, &state.crane.qd);
        let rigging = state.rigging.unwrap_or_default();
        [0, 1].map(|i| {
            let plant = &self.plants[i];
            let scale = if i == 0 { self.arc } else { 1.0 };
            let mut s = DVector::zeros(plant.states());
            s[0] = if i == 0 { self.arc * wrap_angle(q[PHI] - self.start[0]) } else { q[R] - self.start[1] };
            s[1] = qd[i] * scale;
            if plant.force {
                s[2] = state.drives.setpoint[i] * scale;
                s[3] = state.drives.integral[i] / scale / plant.base_mass;
            }
            let t1 = plant.swing();
            let (swing, rate) = if i == 0 { (BETA, BETA) } else { (ALPHA, ALPHA) };
            s[t1] = q[swing];
            s[t1 + 1] = qd[rate];
            if plant.hook.is_some() {
                let j = if i == 0 { 1 } else { 0 };
                s[t1 + 2] = rigging.angles[j];
                s[t1 + 3] = rigging.rates[j];
            }
            s
        })
    }
}

/// One axis' LP, the LPs its earlier ones solved (and failed), and its
/// last feasible horizon and references.
struct Search {
    lp: Option<HorizonLp>,
    solves: usize,
    failures: usize,
    found: Option<(usize, Vec<f64>)>,
}

/// `σ` below which the margin is saturated: near −1 the payload rests on
/// the target and a longer horizon adds nothing, so the value says little
/// of where the boundary lies.
const SATURATED: f64 = -0.9;

/// The horizons a search probed: the infeasible ones (increasing) and the
/// shortest feasible one, each with `σ`, and the Illinois bookkeeping.
#[derive(Debug)]
struct Probes {
    infeasible: Vec<(usize, f64)>,
    feasible: Option<(usize, f64)>,
    /// Which side the last probe moved: −1 the infeasible, 1 the feasible.
    kept: i8,
    /// The Illinois factors on the two sides' `σ`.
    scale: [f64; 2],
}

impl Default for Probes {
    fn default() -> Self {
        Self { infeasible: vec![], feasible: None, kept: 0, scale: [1.0; 2] }
    }
}

impl Probes {
    /// The next horizon to probe (`docs/planning.md`, "The horizon search"):
    /// between the two sides, the regula falsi root of `σ` (the Illinois
    /// variant, halving the value of a side kept twice), or the
    /// extrapolation of the last two infeasible probes where the feasible
    /// one is saturated, or the midpoint; with no feasible probe yet, the
    /// extrapolation (a quarter beyond), or `guess`, up to `high` (usually
    /// feasible) until a probe there was not, then doubling to the cap.
    fn next(&self, guess: usize, high: usize, cap: usize) -> usize {
        let (a, sa) = self.infeasible.last().copied().unwrap_or((0, f64::INFINITY));
        let extrapolated = match self.infeasible.len() {
            n if n >= 2 => {
                let (p, sp) = self.infeasible[n - 2];
                (sp > sa).then(|| a as f64 + sa * (a - p) as f64 / (sp - sa))
            }
            _ => None,
        };
        match self.feasible {
            Some((b, sb)) => {
                let c = if sa.is_finite() && sb > SATURATED {
                    let (sa, sb) = (sa * self.scale[0], sb * self.scale[1]);
                    a as f64 + sa * (b - a) as f64 / (sa - sb)
                } else {
                    extrapolated.map_or((a + b) as f64 / 2.0, f64::ceil)
                };
                (c.round() as usize).clamp(a + 1, b - 1)
            }
            None if a >= high => (2 * a).clamp(a + 1, cap),
            None => {
                let c = extrapolated.map_or(guess, |root| (a as f64 + 1.25 * (root - a as f64)).ceil() as usize);
                c.clamp(a + 1, high)
            }
        }
    }

    fn record(&mut self, horizon: usize, sigma: f64, feasible: bool) {
        let side: i8 = if feasible { 1 } else { -1 };
        // The side not moved twice in a row has its value halved.
        if self.kept == side {
            self.scale[if feasible { 0 } else { 1 }] *= 0.5;
        } else {
            self.scale = [1.0; 2];
        }
        self.kept = side;
        // Only what narrows the boundary: a shorter feasible horizon, a
        // longer infeasible one.
        if feasible && self.feasible.is_none_or(|(b, _)| horizon < b) {
            self.feasible = Some((horizon, sigma));
        } else if !feasible && self.infeasible.last().is_none_or(|(a, _)| horizon > *a) {
            self.infeasible.push((horizon, sigma));
        }
    }
}

/// The rope length the controllers are told at each of `samples` control
/// instants (at most the planners' longest horizon and hold; fewer where
/// the hoist comes to rest on its target: the length holds after them):
/// the hoist's own profile towards the target length (`crate::env::hoist_speed` shaped by its drive's lag), integrated
/// by RK4 with the config's substeps. A kinematic hoist tracks it whatever
/// the load does, so the profile is known before the move.
pub(crate) fn rope_profile(config: &EnvConfig, episode: &Episode, state: &EnvState, samples: usize) -> Vec<f64> {
    let hoist = &config.drives.hoist;
    let told = 1.0 + episode.rope_estimate_error;
    let (mut l, mut v) = (state.crane.q[L], state.crane.qd[L]);
    let substeps = config.sim.substeps.max(1);
    let h = config.sim.dt / substeps as f64;
    let rate = hoist.time_constant.recip();
    let samples = samples.min(MAX_PLAN_PERIODS + MAX_PLAN_HOLD + 1);
    let mut out = Vec::with_capacity(samples);
    for _ in 0..samples {
        out.push(l * told);
        let command = hoist_speed(hoist, episode.target.rope - l);
        // At rest on its target (to a micrometre) the hoist stays there:
        // the callers hold the last length.
        if (episode.target.rope - l).abs() < 1e-6 && v.abs() < 1e-6 {
            break;
        }
        let accel = |v: f64| shaped_rate(hoist, rate, ActionMode::Speed, command, v);
        for _ in 0..substeps {
            let (k1v, k1a) = (v, accel(v));
            let (k2v, k2a) = (v + 0.5 * h * k1a, accel(v + 0.5 * h * k1a));
            let (k3v, k3a) = (v + 0.5 * h * k2a, accel(v + 0.5 * h * k2a));
            let (k4v, k4a) = (v + h * k3a, accel(v + h * k3a));
            l += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
            v += h / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a);
        }
    }
    out
}

/// `time_optimal` and `time_optimal_robust`: plans when the episode
/// starts and plays the plan's references; where no plan exists it says
/// why ([`ControllerReport::fallback`]) and moves as ZV does instead.
#[derive(Debug, Clone)]
pub struct TimeOptimal {
    kind: PlanKind,
    table: Vec<f32>,
    row: usize,
    fallback: Option<Operator>,
    report: ControllerReport,
}

impl TimeOptimal {
    /// A planner of `kind` for `config` (checked here, once).
    pub fn new(config: &EnvConfig, kind: PlanKind) -> crate::error::Result<Self> {
        check_plannable(config)?;
        Ok(Self { kind, table: vec![], row: 0, fallback: None, report: ControllerReport::default() })
    }
}

impl Controller for TimeOptimal {
    fn reset(&mut self, env: &CraneEnv) {
        let start = Instant::now();
        self.row = 0;
        self.report = ControllerReport::default();
        match plan(env, self.kind) {
            Ok(plan) => {
                self.report.horizon = u32::try_from(plan.horizon).unwrap_or(u32::MAX);
                self.report.bound = plan.bound;
                self.report.solves = u32::try_from(plan.solves).unwrap_or(u32::MAX);
                self.table = plan.table;
                self.fallback = None;
            }
            Err(failure) => {
                self.table.clear();
                self.report.fallback = Some(failure.name());
                self.report.fallbacks = 1;
                let spec = ShaperSpec::parse("zv").ok();
                let mut operator = Operator::embedded(env.config(), spec);
                operator.start(env.config(), env.episode(), &env.state().crane);
                self.fallback = Some(operator);
            }
        }
        self.report.seconds = start.elapsed().as_secs_f64();
    }

    fn act(&mut self, env: &CraneEnv, _observation: &[f32], action: &mut [f32]) {
        if let Some(operator) = &mut self.fallback {
            operator.command(env.config(), env.episode(), &env.state().crane, action);
            return;
        }
        let start = 2 * self.row;
        match self.table.get(start..start + 2) {
            Some(row) => action[..2].copy_from_slice(row),
            None => action.fill(0.0),
        }
        self.row += 1;
    }

    fn report(&self) -> Option<ControllerReport> {
        Some(self.report)
    }
}
