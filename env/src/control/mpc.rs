//! `mpc`: receding-horizon control of each horizontal axis from the
//! estimated state (`docs/planning.md`, "MPC").
//!
//! When an episode starts the MPC plans its move with the time-optimal
//! planner under [`HEADROOM`] of the drives' speed and acceleration limits
//! (the reference, whose last share of the limits the corrections may use;
//! the robust plan where `task.rope_estimate_error` declares the told rope
//! uncertain),
//! and at every control period it solves, per axis, a QP over the next
//! [`HORIZON`] periods on the planner's linear model (time-varying along
//! the hoist, the double pendulum below a hook block, corrected along the
//! planned trajectory where the slew is fast): the deviation from the
//! reference, in [`BLOCKS`] of held corrections, that minimises the
//! payload's position error and swing about the disturbed equilibrium and
//! the correction's size, with a terminal cost (the discrete Riccati
//! equation's solution at the final rope) for stability. The drives' speed,
//! acceleration and force limits are hard constraints, a swing limit a soft
//! one. A Kalman filter estimates what is not measured: the drive's shaped
//! setpoint, its PI integrator and a horizontal acceleration of the payload
//! (a steady wind's drag, a push's after-effect, a model error), so that a
//! steady disturbance leaves no offset.
//!
//! Each QP is condensed (the corrections are its variables) and is solved
//! only where its unconstrained minimiser breaks a constraint; Clarabel's
//! problem is built once per axis and episode and updated in place, since
//! an interior-point method does not warm-start. A failed solve holds the
//! previous solution's next correction; each use is counted.

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector};

use crate::config::EnvConfig;
use crate::control::plan::plant::{AxisPlant, Discrete};
use crate::control::plan::{Axes, PlanKind, check_plannable, plan_from, rope_profile};
use crate::control::{Controller, ControllerReport};
use crate::env::CraneEnv;
use crate::error::Result;
use crate::limits::{MAX_PLAN_HOLD, MAX_PLAN_PERIODS};

/// Control periods the MPC predicts over (4 s at the default 0.1 s).
pub const HORIZON: usize = 40;
/// The periods each of the held corrections spans, summing to [`HORIZON`].
pub const BLOCKS: [usize; 5] = [2, 4, 8, 12, 14];
/// The share of the drives' speed and acceleration limits the reference
/// plan uses; the rest is the corrections'.
pub const HEADROOM: f64 = 0.95;
/// The share of the task's swing limit the soft swing constraint holds.
const SWING_SHARE: f64 = 0.8;
/// Periods of the prediction where the constraints are checked: the first
/// two and the start of every block after them (the env clamps the rest).
const CHECKS: [usize; 6] = [0, 1, 2, 6, 14, 26];
/// Weight of the soft swing constraint's slack, per unit of the swing
/// limit (linear and quadratic).
const SLACK_WEIGHT: f64 = 1e3;
/// Weight of the drive limits' slack beyond the first period, per unit of
/// each limit: an exact penalty, so that the limits hold wherever they can
/// and the QP is feasible wherever they cannot (after a push, say).
const LIMIT_WEIGHT: f64 = 1e5;
/// Riccati iterations of the terminal cost before it counts as converged.
const RICCATI_ITERATIONS: usize = 5000;

/// The MPC controller (`docs/planning.md`, "MPC").
#[derive(Debug)]
pub struct Mpc {
    rebuild: bool,
    /// The episode's axes (the frame its measurements are read in).
    frame: Option<Axes>,
    axes: Vec<AxisMpc>,
    period: usize,
    report: ControllerReport,
}

impl Clone for Mpc {
    /// A fresh controller with the same settings (an episode's state, the
    /// solvers among it, starts again at the next reset).
    fn clone(&self) -> Self {
        Self { rebuild: self.rebuild, frame: None, axes: vec![], period: 0, report: ControllerReport::default() }
    }
}

impl Mpc {
    /// An MPC for `config` (checked here, once: speed references of the
    /// slew and the trolley).
    pub fn new(config: &EnvConfig) -> Result<Self> {
        check_plannable(config)?;
        Ok(Self { rebuild: false, frame: None, axes: vec![], period: 0, report: ControllerReport::default() })
    }

    /// The same controller building its QPs anew every period instead of
    /// updating them in place: the decisions are the same within the
    /// solver's tolerance (a test checks it).
    pub fn rebuilding(mut self) -> Self {
        self.rebuild = true;
        self
    }
}

impl Controller for Mpc {
    fn reset(&mut self, env: &CraneEnv) {
        let start = Instant::now();
        let (config, episode, state) = (env.config(), env.episode(), env.state());
        self.report = ControllerReport::default();
        self.period = 0;
        // The reference: the time-optimal plan under HEADROOM of the limits,
        // robust over the planner's band where the config declares the told
        // rope uncertain (the nominal plan of a wrong rope leaves the
        // feedback more to correct than it can; where the rope is known the
        // robust plan only costs seconds, and on the tower four times the
        // planning).
        let mut reference = config.clone();
        for drive in [&mut reference.drives.slew, &mut reference.drives.trolley] {
            drive.max_speed *= HEADROOM;
            drive.max_accel *= HEADROOM;
        }
        let kind = if config.task.rope_estimate_error.support() == (0.0, 0.0) { PlanKind::Nominal } else { PlanKind::Robust };
        let plan = plan_from(&reference, episode, state, kind);
        let axes = Axes::of(config, episode, state);
        let dt = config.sim.dt;
        // The reference spans the planners' longest horizon and hold and a
        // prediction beyond; later periods hold its last state and model.
        let hold = ((config.task.hold_time / dt).ceil() as usize).min(MAX_PLAN_HOLD);
        let periods = ((config.task.time_limit / dt).ceil() as usize).min(MAX_PLAN_PERIODS) + hold + HORIZON + 1;
        let ropes = rope_profile(config, episode, state, periods + 1);
        let (table, offsets) = match &plan {
            Ok(plan) => {
                self.report.horizon = u32::try_from(plan.horizon).unwrap_or(u32::MAX);
                self.report.bound = plan.bound;
                self.report.solves = u32::try_from(plan.solves).unwrap_or(u32::MAX);
                (plan.table.clone(), plan.offsets.clone())
            }
            // Without a plan the MPC regulates to the target from where it is.
            Err(failure) => {
                self.report.fallback = Some(failure.name());
                (vec![], [vec![], vec![]])
            }
        };
        let swing_limit = SWING_SHARE * config.task.swing_limit;
        let planned = plan.is_ok();
        self.axes = (0..2)
            .map(|i| {
                // The plan's table is in fractions of the reference's top speeds.
                let top = HEADROOM * axes.plants[i].max_speed;
                let inputs = (0..periods).map(|k| table.get(2 * k + i).map_or(0.0, |u| f64::from(*u) * top)).collect();
                let reference = Reference { inputs, offsets: &offsets[i], planned };
                AxisMpc::new(&axes.plants[i], &ropes, dt, periods, reference, config, swing_limit)
            })
            .collect();
        self.frame = Some(axes);
        self.report.seconds += start.elapsed().as_secs_f64();
    }

    fn act(&mut self, env: &CraneEnv, _observation: &[f32], action: &mut [f32]) {
        let start = Instant::now();
        let state = env.state();
        let Some(frame) = &self.frame else { return action.fill(0.0) };
        let measured = frame.measure(state);
        for (i, axis) in self.axes.iter_mut().enumerate() {
            // The command the drive applied last period (after any delay).
            let applied = state.previous_action[i] * axis.plant.max_speed;
            if self.period > 0 {
                let k = self.period - 1;
                let offset = &axis.offsets[k.min(axis.offsets.len() - 1)];
                axis.observer.predict(&axis.models[k.min(axis.models.len() - 1)], applied, offset);
            }
            axis.observer.update(&measured[i]);
            let (command, solved, fell_back) = axis.decide(self.period, self.rebuild);
            self.report.solves += u32::from(solved);
            self.report.fallbacks += u32::from(fell_back);
            if fell_back {
                self.report.fallback = Some("qp_failed");
            }
            action[i] = (command / axis.plant.max_speed).clamp(-1.0, 1.0) as f32;
        }
        self.period += 1;
        self.report.decisions += 1;
        let seconds = start.elapsed().as_secs_f64();
        self.report.decision_seconds += seconds;
        self.report.slowest_decision = self.report.slowest_decision.max(seconds);
    }

    fn report(&self) -> Option<ControllerReport> {
        Some(self.report)
    }
}

/// One axis' MPC for an episode.
#[derive(Debug)]
struct AxisMpc {
    plant: AxisPlant,
    /// Every period's model, and the reference's offsets (the plan's
    /// corrections along the nonlinear trajectory).
    models: Vec<Discrete>,
    offsets: Vec<DVector<f64>>,
    /// The reference's states (period boundaries) and references.
    reference: Vec<DVector<f64>>,
    inputs: Vec<f64>,
    /// Stage and terminal weights on the state, weight of a correction.
    weight: DMatrix<f64>,
    terminal: DMatrix<f64>,
    input_weight: f64,
    /// The state's deviation at the steady rest under a unit payload
    /// acceleration (the trolley under the payload's deflection).
    equilibrium: DVector<f64>,
    swing_limit: f64,
    observer: Observer,
    qp: Option<Qp>,
    workspace: Workspace,
    /// The last decision's corrections (the fallback's).
    previous: Vec<f64>,
}

/// The condensing's buffers, allocated once per episode.
#[derive(Debug)]
struct Workspace {
    phi: DVector<f64>,
    next_phi: DVector<f64>,
    error: DVector<f64>,
    gamma: DMatrix<f64>,
    next_gamma: DMatrix<f64>,
    weighted: DMatrix<f64>,
    hessian: DMatrix<f64>,
    gradient: DVector<f64>,
}

impl Workspace {
    fn new(states: usize) -> Self {
        let blocks = BLOCKS.len();
        Self {
            phi: DVector::zeros(states),
            next_phi: DVector::zeros(states),
            error: DVector::zeros(states),
            gamma: DMatrix::zeros(states, blocks),
            next_gamma: DMatrix::zeros(states, blocks),
            weighted: DMatrix::zeros(states, blocks),
            hessian: DMatrix::zeros(blocks, blocks),
            gradient: DVector::zeros(blocks),
        }
    }
}

impl AxisMpc {
    fn new(plant: &AxisPlant, ropes: &[f64], dt: f64, periods: usize, plan: Reference<'_>, config: &EnvConfig, swing_limit: f64) -> Self {
        let n = plant.states();
        let models = plant.along(ropes, dt, periods);
        let offsets: Vec<DVector<f64>> = (0..periods).map(|k| plan.offsets.get(k).cloned().unwrap_or_else(|| DVector::zeros(n))).collect();
        let inputs = plan.inputs;
        let reference = if plan.planned {
            // The plan's states on the linear model (with its offsets, the
            // nonlinear crane's trajectory).
            let mut states = Vec::with_capacity(periods + 1);
            states.push(plant.start.clone());
            for k in 0..periods {
                let next = &models[k].a * &states[k] + &models[k].b * inputs[k] + &offsets[k];
                states.push(next);
            }
            states
        } else {
            // No plan: the target at rest.
            let mut target = DVector::zeros(n);
            target[0] = plant.distance;
            vec![target; periods + 1]
        };
        let rope = ropes[ropes.len() - 1];
        let weight = stage_weight(plant, rope, config);
        // Bryson's on the correction, per period: an eighth of the top
        // speed. Bolder corrections, fed by a mis-told rope's model, keep
        // the payload in a small swing the drives chase (length_error);
        // gentler ones answer a push a little later.
        let input_weight = 64.0 / (plant.max_speed * plant.max_speed);
        let last = &models[periods - 1];
        let terminal = riccati(&last.a, &last.b, &weight, input_weight);
        Self {
            equilibrium: equilibrium(plant, rope),
            observer: Observer::new(plant, rope),
            plant: plant.clone(),
            models,
            offsets,
            reference,
            inputs,
            weight,
            terminal,
            input_weight,
            swing_limit,
            qp: None,
            workspace: Workspace::new(n),
            previous: vec![0.0; BLOCKS.len()],
        }
    }

    /// The command of period `k` [m/s], whether a QP was solved, and whether
    /// it failed (the previous solution's next correction held instead).
    fn decide(&mut self, k: usize, rebuild: bool) -> (f64, bool, bool) {
        let last = self.models.len() - 1;
        let d = self.observer.disturbance();
        let deviation = self.observer.state() - &self.reference[k.min(last)];
        // The condensed prediction δs_j = Φ_j δs_0 + Γ_j δU + c_j, in the
        // workspace's buffers (no allocation but the checked periods').
        let ws = &mut self.workspace;
        ws.phi.copy_from(&deviation);
        ws.gamma.fill(0.0);
        ws.hessian.fill(0.0);
        ws.gradient.fill(0.0);
        let mut checks: Vec<(usize, DVector<f64>, DMatrix<f64>)> = Vec::with_capacity(CHECKS.len());
        let mut block = 0;
        let mut end = BLOCKS[0];
        for j in 0..HORIZON {
            if CHECKS.contains(&j) {
                checks.push((j, ws.phi.clone(), ws.gamma.clone()));
            }
            if j == end {
                block += 1;
                end += BLOCKS[block];
            }
            let m = &self.models[(k + j).min(last)];
            m.a.mul_to(&ws.phi, &mut ws.next_phi);
            ws.next_phi.axpy(d, &m.e, 1.0);
            std::mem::swap(&mut ws.phi, &mut ws.next_phi);
            m.a.mul_to(&ws.gamma, &mut ws.next_gamma);
            ws.next_gamma.column_mut(block).axpy(1.0, &m.b, 1.0);
            std::mem::swap(&mut ws.gamma, &mut ws.next_gamma);
            let q = if j + 1 == HORIZON { &self.terminal } else { &self.weight };
            ws.error.copy_from(&ws.phi);
            ws.error.axpy(-d, &self.equilibrium, 1.0);
            q.mul_to(&ws.gamma, &mut ws.weighted);
            ws.hessian.gemm_tr(1.0, &ws.gamma, &ws.weighted, 1.0);
            ws.gradient.gemv_tr(1.0, &ws.weighted, &ws.error, 1.0);
        }
        let mut hessian = ws.hessian.clone();
        let gradient = ws.gradient.clone();
        for (b, length) in BLOCKS.iter().enumerate() {
            hessian[(b, b)] += self.input_weight * *length as f64;
        }
        let constraints = self.constraints(k, &checks);
        let unconstrained = hessian.clone().cholesky().map(|c| -c.solve(&gradient));
        if let Some(u) = unconstrained.as_ref().filter(|u| constraints.hold(u)) {
            self.previous = u.iter().copied().collect();
            return (self.command(k, u[0]), false, false);
        }
        let solution = self.solve(&hessian, &gradient, &constraints, rebuild);
        match solution {
            Some(u) => {
                self.previous = u.clone();
                (self.command(k, u[0]), true, false)
            }
            None => {
                // The previous solution's correction for this period.
                let held = self.previous[if BLOCKS[0] > 1 { 0 } else { 1 }];
                (self.command(k, held), true, true)
            }
        }
    }

    /// The reference plus the correction, within the drive's limits.
    fn command(&self, k: usize, correction: f64) -> f64 {
        let u = self.inputs[k.min(self.inputs.len() - 1)] + correction;
        let w = self.observer.state()[self.plant.setpoint()];
        let rate = self.plant.lag * self.plant.max_accel;
        u.clamp(w - rate, w + rate).clamp(-self.plant.max_speed, self.plant.max_speed)
    }

    /// The QP's inequality rows `G δU ≤ h` at the checked periods, each per
    /// unit of its limit: speed and rate (hard at the period the command
    /// applies to, which can always meet them; beyond it, with the force,
    /// held by an exact penalty), and the swing (soft).
    fn constraints(&self, k: usize, checks: &[(usize, DVector<f64>, DMatrix<f64>)]) -> Constraints {
        let blocks = BLOCKS.len();
        let last = self.reference.len() - 1;
        let plant = &self.plant;
        let (w, t1) = (plant.setpoint(), plant.swing());
        let rate = plant.lag * plant.max_accel;
        let force = plant.force_row();
        let mut rows = Constraints { g: vec![], h: vec![], slack: vec![] };
        for (j, phi, gamma) in checks {
            let s = &self.reference[(k + j).min(last)];
            let u = self.inputs[(k + j).min(self.inputs.len() - 1)];
            let block = block_of(*j);
            let limit = if *j == 0 { Slack::None } else { Slack::Limit };
            for sign in [1.0, -1.0] {
                let mut pick = vec![0.0; blocks];
                pick[block] = sign;
                let v = plant.max_speed;
                rows.push(pick.iter().map(|p| p / v).collect(), 1.0 - sign * u / v, limit);
                // ±(u + δu_b − w − δw_j) ≤ τ a, in the first block (later the
                // blocks' steps would break it where the drive does not).
                if *j < BLOCKS[0] + 1 {
                    let row: Vec<f64> = (0..blocks).map(|b| (pick[b] - sign * gamma[(w, b)]) / rate).collect();
                    rows.push(row, 1.0 - sign * (u - s[w] - phi[w]) / rate, limit);
                }
                if *j >= 1 {
                    if let Some(f) = &force {
                        let f_limit = plant.max_force / plant.base_mass;
                        let fg = gamma.transpose() * f;
                        rows.push(fg.iter().map(|v| sign * v / f_limit).collect(), 1.0 - sign * f.dot(&(s + phi)) / f_limit, limit);
                    }
                    let row: Vec<f64> = (0..blocks).map(|b| sign * gamma[(t1, b)] / self.swing_limit).collect();
                    rows.push(row, 1.0 - sign * (s[t1] + phi[t1]) / self.swing_limit, Slack::Swing);
                }
            }
        }
        rows
    }

    /// The constrained QP by Clarabel: `min ½ xᵀ H x + gᵀ x` over
    /// `x = (δU, ε_limit, ε_swing)`, the slacks `≥ 0`.
    fn solve(&mut self, hessian: &DMatrix<f64>, gradient: &DVector<f64>, constraints: &Constraints, rebuild: bool) -> Option<Vec<f64>> {
        let blocks = BLOCKS.len();
        let vars = blocks + 2;
        let mut p = DMatrix::zeros(vars, vars);
        p.view_mut((0, 0), (blocks, blocks)).copy_from(hessian);
        p[(blocks, blocks)] = LIMIT_WEIGHT;
        p[(blocks + 1, blocks + 1)] = SLACK_WEIGHT;
        let mut q: Vec<f64> = gradient.iter().copied().collect();
        q.extend([LIMIT_WEIGHT, SLACK_WEIGHT]);
        let rows = constraints.h.len() + 2;
        let mut a = DMatrix::zeros(rows, vars);
        let mut b = constraints.h.clone();
        for (r, (row, slack)) in constraints.g.iter().zip(&constraints.slack).enumerate() {
            for (c, v) in row.iter().enumerate() {
                a[(r, c)] = *v;
            }
            match slack {
                Slack::None => {}
                Slack::Limit => a[(r, blocks)] = -1.0,
                Slack::Swing => a[(r, blocks + 1)] = -1.0,
            }
        }
        a[(rows - 2, blocks)] = -1.0;
        a[(rows - 1, blocks + 1)] = -1.0;
        b.extend([0.0, 0.0]);
        let p_upper = dense_upper(&p);
        let a_csc = dense(&a);
        let reuse = !rebuild && self.qp.as_ref().is_some_and(|qp| qp.rows == rows);
        if reuse {
            let qp = self.qp.as_mut()?;
            let updated = qp.solver.update_P(&p_upper.nzval).is_ok()
                && qp.solver.update_q(&q).is_ok()
                && qp.solver.update_A(&a_csc.nzval).is_ok()
                && qp.solver.update_b(&b).is_ok();
            if !updated {
                self.qp = None;
            }
        }
        if !reuse || self.qp.is_none() {
            let cones = [SupportedConeT::NonnegativeConeT(rows)];
            let solver = DefaultSolver::new(&p_upper, &q, &a_csc, &b, &cones, settings()).ok()?;
            self.qp = Some(Qp { solver, rows });
        }
        let qp = self.qp.as_mut()?;
        qp.solver.solve();
        let solution = &qp.solver.solution;
        matches!(solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved).then(|| solution.x[..blocks].to_vec())
    }
}

/// The reference an axis tracks: the plan's references (zero after it),
/// its offsets, and whether there is a plan (else the target at rest).
struct Reference<'a> {
    inputs: Vec<f64>,
    offsets: &'a [DVector<f64>],
    planned: bool,
}

/// Which block holds period `j` of the prediction.
fn block_of(j: usize) -> usize {
    let mut end = 0;
    for (b, length) in BLOCKS.iter().enumerate() {
        end += length;
        if j < end {
            return b;
        }
    }
    BLOCKS.len() - 1
}

/// Inequality rows on the corrections: `g · δU ≤ h`, some softened by a slack.
#[derive(Debug)]
struct Constraints {
    g: Vec<Vec<f64>>,
    h: Vec<f64>,
    slack: Vec<Slack>,
}

/// Which slack a row may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Slack {
    /// None: a hard row.
    None,
    /// The drive limits' (exact penalty).
    Limit,
    /// The swing limit's.
    Swing,
}

impl Constraints {
    fn push(&mut self, row: Vec<f64>, bound: f64, slack: Slack) {
        self.g.push(row);
        self.h.push(bound);
        self.slack.push(slack);
    }

    /// Whether `u` meets every row with no slack (rows are per unit of their
    /// limits, so 1e-9 over is rounding).
    fn hold(&self, u: &DVector<f64>) -> bool {
        self.g.iter().zip(&self.h).all(|(row, h)| row.iter().zip(u.iter()).map(|(a, b)| a * b).sum::<f64>() <= h + 1e-9)
    }
}

/// Clarabel's problem of one axis, updated in place between periods.
struct Qp {
    solver: DefaultSolver<f64>,
    rows: usize,
}

impl std::fmt::Debug for Qp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Qp").field("rows", &self.rows).finish()
    }
}

/// Stage weights on the state deviation, Bryson's as the LQR's
/// (`docs/baselines.md`, "LQR"): the suspension point per the position
/// tolerance, its speed per the top speed, each swing angle per the swing
/// tolerance and its rate per that swing at the pendulum's frequency.
fn stage_weight(plant: &AxisPlant, rope: f64, config: &EnvConfig) -> DMatrix<f64> {
    let n = plant.states();
    let t1 = plant.swing();
    let task = &config.task;
    let omega = (plant.gravity / rope).sqrt();
    let swing = 1.0 / (task.swing_tolerance * task.swing_tolerance);
    let mut weight = DMatrix::zeros(n, n);
    weight[(0, 0)] = 1.0 / (task.position_tolerance * task.position_tolerance);
    weight[(1, 1)] = 1.0 / (plant.max_speed * plant.max_speed);
    let swings = if plant.hook.is_some() { 2 } else { 1 };
    for k in 0..swings {
        weight[(t1 + 2 * k, t1 + 2 * k)] = swing;
        weight[(t1 + 2 * k + 1, t1 + 2 * k + 1)] = swing / (omega * omega);
    }
    weight
}

/// The state deviation at rest under a unit horizontal acceleration of the
/// payload: the rope deflected by `1/g`, the suspension point `l/g` back so
/// that the payload is on target, and a force drive's integrator holding
/// the rope's pull.
fn equilibrium(plant: &AxisPlant, rope: f64) -> DVector<f64> {
    let n = plant.states();
    let t1 = plant.swing();
    let g = plant.gravity;
    let mut e = DVector::zeros(n);
    e[t1] = 1.0 / g;
    let mut reach = rope / g;
    if let Some(hook) = plant.hook {
        e[t1 + 2] = 1.0 / g;
        reach += hook.rigging / g;
    }
    e[0] = -reach;
    if plant.force {
        e[3] = -plant.load / plant.base_mass;
    }
    e
}

/// The discrete Riccati equation's solution by iteration from `Q`: the
/// infinite-horizon cost-to-go of `(A, B)` under weights `Q` and `r`.
fn riccati(a: &DMatrix<f64>, b: &DVector<f64>, q: &DMatrix<f64>, r: f64) -> DMatrix<f64> {
    let mut p = q.clone();
    for _ in 0..RICCATI_ITERATIONS {
        let pb = &p * b;
        let gain = a.transpose() * &pb / (r + b.dot(&pb));
        let next = q + a.transpose() * &p * a - &gain * (pb.transpose() * a);
        let change = (&next - &p).abs().max();
        p = (&next + next.transpose()) * 0.5;
        if change <= 1e-10 * p.abs().max() {
            break;
        }
    }
    p
}

/// A Kalman filter on the axis' model augmented with the payload's
/// horizontal acceleration (a random walk): the measured states are the
/// position, the speed and the swing angles and rates; the drive's setpoint
/// and integrator and the acceleration are estimated.
#[derive(Debug, Clone)]
struct Observer {
    estimate: DVector<f64>,
    covariance: DMatrix<f64>,
    process: DMatrix<f64>,
    measured: Vec<usize>,
    noise: DMatrix<f64>,
    /// The augmented transition `[[A, E], [0, 1]]` and the update's buffers.
    transition: DMatrix<f64>,
    transposed: DMatrix<f64>,
    product: DMatrix<f64>,
    scratch: DVector<f64>,
}

impl Observer {
    fn new(plant: &AxisPlant, rope: f64) -> Self {
        let n = plant.states();
        let mut estimate = DVector::zeros(n + 1);
        estimate.rows_mut(0, n).copy_from(&plant.start);
        let t1 = plant.swing();
        let mut measured = vec![0, 1, t1, t1 + 1];
        if plant.hook.is_some() {
            measured.extend([t1 + 2, t1 + 3]);
        }
        // Process noise per period: the swing rates take pushes, the
        // acceleration wanders slowly (a gusting wind); the rest is the model.
        let mut process = DMatrix::from_diagonal_element(n + 1, n + 1, 1e-10);
        process[(1, 1)] = 1e-6;
        process[(t1 + 1, t1 + 1)] = 1e-6;
        // The swing angle too: the model of a mis-told rope drifts from it.
        process[(t1, t1)] = 1e-7;
        process[(n, n)] = (0.01 * plant.gravity / rope.max(1.0)).powi(2);
        // Measurement noise: millimetres, millimetres a second, 0.1 mrad.
        let mut noise = DMatrix::zeros(measured.len(), measured.len());
        for (i, &state) in measured.iter().enumerate() {
            noise[(i, i)] = if state < 2 { 1e-6 } else { 1e-8 };
        }
        let mut covariance = DMatrix::from_diagonal_element(n + 1, n + 1, 1e-8);
        covariance[(n, n)] = 1e-4;
        let size = n + 1;
        Self {
            estimate,
            covariance,
            process,
            measured,
            noise,
            transition: DMatrix::identity(size, size),
            transposed: DMatrix::zeros(size, size),
            product: DMatrix::zeros(size, size),
            scratch: DVector::zeros(size),
        }
    }

    fn state(&self) -> DVector<f64> {
        let n = self.estimate.len() - 1;
        self.estimate.rows(0, n).into_owned()
    }

    fn disturbance(&self) -> f64 {
        self.estimate[self.estimate.len() - 1]
    }

    /// One period ahead under the applied command `u` and the model's offset.
    fn predict(&mut self, model: &Discrete, u: f64, offset: &DVector<f64>) {
        let n = model.a.nrows();
        self.transition.view_mut((0, 0), (n, n)).copy_from(&model.a);
        self.transition.view_mut((0, n), (n, 1)).copy_from(&model.e);
        self.transition.mul_to(&self.estimate, &mut self.scratch);
        for i in 0..n {
            self.scratch[i] += model.b[i] * u + offset[i];
        }
        std::mem::swap(&mut self.estimate, &mut self.scratch);
        // P ← F P Fᵀ + W.
        self.transition.mul_to(&self.covariance, &mut self.product);
        self.transition.transpose_to(&mut self.transposed);
        self.product.mul_to(&self.transposed, &mut self.covariance);
        self.covariance += &self.process;
    }

    /// The measurement update with the axis' state read off the crane
    /// (its measured entries).
    fn update(&mut self, state: &DVector<f64>) {
        let m = self.measured.len();
        let size = self.estimate.len();
        let mut c = DMatrix::zeros(m, size);
        for (i, &s) in self.measured.iter().enumerate() {
            c[(i, s)] = 1.0;
        }
        let innovation = DVector::from_iterator(m, self.measured.iter().map(|&s| state[s] - self.estimate[s]));
        let pct = &self.covariance * c.transpose();
        let s = &c * &pct + &self.noise;
        let Some(inverse) = s.try_inverse() else { return };
        let gain = &pct * inverse;
        self.estimate += &gain * innovation;
        self.covariance = (DMatrix::identity(size, size) - &gain * &c) * &self.covariance;
    }
}

/// A dense matrix in Clarabel's column-compressed form, zeros kept (the
/// pattern every period shares).
fn dense(m: &DMatrix<f64>) -> CscMatrix<f64> {
    let (rows, cols) = m.shape();
    let colptr = (0..=cols).map(|c| c * rows).collect();
    let rowval = (0..cols).flat_map(|_| 0..rows).collect();
    let nzval = (0..cols).flat_map(|c| (0..rows).map(move |r| m[(r, c)])).collect();
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

/// The upper triangle of a symmetric dense matrix, zeros kept.
fn dense_upper(m: &DMatrix<f64>) -> CscMatrix<f64> {
    let n = m.nrows();
    let mut colptr = vec![0];
    let (mut rowval, mut nzval) = (vec![], vec![]);
    for c in 0..n {
        for r in 0..=c {
            rowval.push(r);
            nzval.push(m[(r, c)]);
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(n, n, colptr, rowval, nzval)
}

/// Clarabel's settings for the MPC's QPs: data updates allowed, quiet.
fn settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default().verbose(false).presolve_enable(false).input_sparse_dropzeros(false).build().unwrap_or_default()
}
