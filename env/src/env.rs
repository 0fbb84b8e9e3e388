//! One environment: episode sampling and the control step.
//!
//! Following gymnax/brax, the per-episode constants
//! ([`crate::task::episode::Episode`]: sampled parameters, drive gains, target)
//! are separate from the state that a step advances
//! ([`crate::task::state::EnvState`]), and [`step`] is a function of `(config,
//! episode, state, action)` alone ([`step_disturbed`] also of the period's wind and
//! pushes). [`CraneEnv`] adds the episode's RNG stream, the disturbances'
//! streams and the bookkeeping that resets need; the batch in [`crate::batch`] owns many of
//! them and never touches the physics.

use std::sync::{Arc, OnceLock};

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64;

use crate::batch::snapshot::{EnvRecord, TaskRecord, task_text};
use crate::config::{ActionAxes, ActionMode, EnvConfig};
use crate::control::operator::Operator;
use crate::control::plan::base::PlanBase;
use crate::error::Fault;
use crate::model::disturbance::{Disturbances, Disturbed, Period, stream};
use crate::model::drive::{DriveGains, DriveState, axis_output, shaped_rate};
use crate::model::dynamics::hook::{BodyForces, HookState, Rigging};
use crate::model::dynamics::{CraneState, KnownTrig, L, Vec5};
use crate::model::integrator::{Advance, StopEvents, advance_driven, advance_mechanics};
use crate::model::params::{Axis, DriveKind, DriveParams};
use crate::task::episode::{Episode, Target};
use crate::task::state::EnvState;
use crate::task::{self, Assessment, Cause, ObservationScales};

/// Outcome of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// Reward.
    pub reward: f64,
    /// Why the episode ended, or [`Cause::Running`].
    pub cause: Cause,
    /// Payload's horizontal distance to the target after the step [m].
    pub position_error: f64,
    /// Equivalent swing amplitude after the step [rad].
    pub swing_amplitude: f64,
    /// Whether the success conditions held after the step.
    pub in_tolerance: bool,
    /// The wind velocity held over the step's (last) control period, the
    /// one its drag used, building frame [m/s] (zero without wind): the
    /// wind is uniform in space, so this is the wind at the payload.
    pub wind: Vector3<f64>,
}

impl Transition {
    /// Terminated (success or fault).
    pub fn terminated(&self) -> bool {
        self.cause.is_terminal()
    }

    /// Truncated by the time limit.
    pub fn truncated(&self) -> bool {
        self.cause == Cause::TimeLimit
    }
}

/// Draws an episode and its initial state from `rng`.
pub fn sample_episode(config: &EnvConfig, rng: &mut Pcg64) -> (Episode, EnvState) {
    let mut params = config.crane;
    for (name, dist) in &config.randomize {
        if let Some(slot) = params.field_mut(name) {
            *slot = dist.sample(rng);
        }
    }
    let start = &config.task.start;
    let slew = start.slew.sample(rng);
    let radius = start.trolley.sample(rng);
    let rope = start.rope.sample(rng);
    let alpha = start.swing_radial.sample(rng);
    let beta = start.swing_tangential.sample(rng);
    let target_config = &config.task.target;
    let target = Target {
        slew: slew + target_config.slew_offset.sample(rng),
        trolley: target_config.trolley.sample(rng),
        rope: rope + target_config.rope_offset.sample(rng),
    };
    // Drawn last, so that the scenarios of a config do not depend on it.
    let rope_estimate_error = config.task.rope_estimate_error.sample(rng);
    let episode = Episode { params, gains: DriveGains::design(&config.drives, &params, radius), target, rope_estimate_error };
    let crane = CraneState { q: Vec5::new(slew, radius, rope, alpha, beta), qd: Vec5::zeros() };
    // The payload starts in line with the hoist rope, at rest.
    let rigging = params.has_rigging().then_some(Rigging { angles: [alpha, beta], rates: [0.0; 2] });
    let trig = crane.swing_trig();
    let sling_trig = rigging.as_ref().map(Rigging::swing_trig);
    let mut state = EnvState {
        crane,
        rigging,
        drives: DriveState::at_rest(&params),
        time: 0.0,
        steps: 0,
        previous_action: [0.0; 3],
        delayed: vec![[0.0; 3]; config.task.action_delay],
        hold: 0.0,
        episode_return: 0.0,
        peak_swing: task::swing_angle(&crane, rigging.as_ref()),
        payload_error: task::payload_error(&params, &crane, sling_trig.as_ref(), &episode.target, &trig),
        error_filter: [0.0; 2],
        operator: residual_operator(config, &episode, &crane),
        plan: None,
        trig: KnownTrig::of(&crane, trig, rigging.as_ref().zip(sling_trig)),
    };
    if config.task.action_mode == ActionMode::Residual {
        state.plan = PlanBase::start(config, &episode, &state).map(Box::new);
    }
    if config.task.error_filter.enabled {
        state.error_filter = task::fine_payload_error(config, &episode, &state);
    }
    (episode, state)
}

/// The shaped operator of a residual config, planned for the episode.
fn residual_operator(config: &EnvConfig, episode: &Episode, crane: &CraneState) -> Option<Box<Operator>> {
    if config.task.action_mode != ActionMode::Residual {
        return None;
    }
    // The shaper name was checked by `EnvConfig::validate`.
    let mut operator = Operator::embedded(config, config.task.residual.shaper_spec().unwrap_or(None));
    operator.start(config, episode, crane);
    Some(Box::new(operator))
}

/// The speed references of a residual step: the base's command (the plan's,
/// else the operator's) plus `scale` times the (clipped) correction,
/// clipped to `[−1, 1]`. The base's command passes through `f32` as a
/// controller's action does, so that a zero correction reproduces the base
/// bit for bit.
fn add_residual(config: &EnvConfig, episode: &Episode, state: &mut EnvState, correction: &mut [f64; 3]) {
    let axes = config.task.axes.count();
    let mut command = [0.0f32; 3];
    match (state.plan.as_mut(), state.operator.as_mut()) {
        (Some(plan), _) => plan.command(&mut command[..axes]),
        (None, Some(operator)) => operator.command(config, episode, &state.crane, &mut command[..axes]),
        (None, None) => return,
    }
    let scale = config.task.residual.scale;
    for (slot, base) in correction.iter_mut().zip(command).take(axes) {
        *slot = (f64::from(base) + scale * *slot).clamp(-1.0, 1.0);
    }
}

/// The speed reference of a hoist that runs on its own (`task.axes =
/// "slew_trolley"`) with `error` = target − rope [m]: the time-optimal
/// approach speed `sign(e) min(v_max, √(2 a_max |e|))` towards the target
/// length, ending on a proportional approach `|e| / (2τ)` that brings the
/// lagging drive to rest without chatter (closed-loop damping ratio `1/√2`
/// with the drive's lag `τ`). The planners predict the rope with it.
pub(crate) fn hoist_speed(hoist: &DriveParams, error: f64) -> f64 {
    let speed = hoist.max_speed.min((2.0 * hoist.max_accel * error.abs()).sqrt()).min(error.abs() / (2.0 * hoist.time_constant));
    error.signum() * speed
}

/// Per-axis commands (speed or acceleration references in SI units) and
/// their modes for an action already clipped to `[−1, 1]`.
fn commands(config: &EnvConfig, episode: &Episode, state: &EnvState, action: &[f64; 3]) -> ([f64; 3], [ActionMode; 3]) {
    let d = &config.drives;
    let mode = match config.task.action_mode {
        ActionMode::Acceleration => ActionMode::Acceleration,
        ActionMode::Speed | ActionMode::Residual => ActionMode::Speed,
    };
    let scale = |drive: &DriveParams| match mode {
        ActionMode::Acceleration => drive.max_accel,
        ActionMode::Speed | ActionMode::Residual => drive.max_speed,
    };
    let mut command = [action[0] * scale(&d.slew), action[1] * scale(&d.trolley), 0.0];
    let mut modes = [mode; 3];
    match config.task.axes {
        ActionAxes::All => command[2] = action[2] * scale(&d.hoist),
        ActionAxes::SlewTrolley => {
            command[2] = hoist_speed(&d.hoist, episode.target.rope - state.crane.q[L]);
            modes[2] = ActionMode::Speed;
        }
    }
    (command, modes)
}

/// Advances `state` by one control period under `action` (any length up to
/// 3; entries are clipped to `[−1, 1]`, missing axes are zero) and scores it
/// (`docs/task.md`): the action goes through the delay line, the crane is
/// integrated, the outcome classified and the step rewarded. Noise for the
/// observation is not drawn here: the step is deterministic.
pub fn step(config: &EnvConfig, episode: &Episode, state: &mut EnvState, action: &[f32]) -> Transition {
    step_disturbed(config, episode, state, &Period::default(), action)
}

/// [`step`] under the disturbances of the period (`docs/model.md`,
/// "Disturbances"): its pushes jump the velocities at its start, its wind
/// drags the bodies throughout. [`CraneEnv`] draws them from its own
/// streams; a zero period is [`step`] bit for bit.
pub fn step_disturbed(config: &EnvConfig, episode: &Episode, state: &mut EnvState, period: &Period, action: &[f32]) -> Transition {
    let applied = delay(config, episode, state, action);
    let (ex, ey) = state.payload_error;
    let previous_distance = (ex * ex + ey * ey).sqrt();
    let cause = integrate(config, episode, state, &applied, period);
    state.steps += 1;
    state.time = f64::from(state.steps) * config.sim.dt;

    let axes = config.task.axes.count();
    let mut change = [0.0; 3];
    for i in 0..axes {
        change[i] = applied[i] - state.previous_action[i];
    }
    state.previous_action = applied;
    let assessment = (cause != Cause::InvalidState).then(|| {
        task::assess(config, episode, &state.crane, state.rigging.as_ref(), &period.mean_wind, &change[..axes], previous_distance)
    });

    let cause = classify(config, state, cause, assessment.as_ref());
    let reward = reward(config, state, cause, assessment.as_ref());
    state.episode_return += reward;
    state.payload_error = assessment.map_or((f64::NAN, f64::NAN), |a| a.payload_error);
    task::filter_errors(config, episode, state);
    state.trig =
        assessment.map_or_else(KnownTrig::default, |a| KnownTrig::of(&state.crane, a.trig, state.rigging.as_ref().zip(a.sling_trig)));
    Transition {
        reward,
        cause,
        position_error: assessment.map_or(f64::NAN, |a| a.position_error),
        swing_amplitude: assessment.map_or(f64::NAN, |a| a.swing_amplitude),
        in_tolerance: assessment.is_some_and(|a| a.in_tolerance),
        wind: period.wind,
    }
}

/// The action this step applies: `action` clipped to `[−1, 1]`, added to
/// the operator's command in residual mode, and the one that has waited out
/// `task.action_delay` periods in the delay line.
fn delay(config: &EnvConfig, episode: &Episode, state: &mut EnvState, action: &[f32]) -> [f64; 3] {
    let mut applied = [0.0; 3];
    for (slot, a) in applied.iter_mut().zip(action) {
        *slot = f64::from(*a).clamp(-1.0, 1.0);
    }
    add_residual(config, episode, state, &mut applied);
    if !state.delayed.is_empty() {
        state.delayed.push(applied);
        applied = state.delayed.remove(0);
    }
    applied
}

/// Integrates one control period under the applied action
/// (`docs/model.md`, "Integration and guards"): the mechanics alone when
/// every drive is kinematic (no drive states), the mechanics and the force
/// drives' states together otherwise. Returns [`Cause::InvalidState`] on a
/// fault, [`Cause::EndStop`] if the trolley hit a stop, else
/// [`Cause::Running`].
fn integrate(config: &EnvConfig, episode: &Episode, state: &mut EnvState, applied: &[f64; 3], period: &Period) -> Cause {
    let (command, modes) = commands(config, episode, state, applied);
    let stepped = match state.rigging {
        None => {
            let start = state.trig.get(&state.crane);
            integrate_mechanics(config, episode, &mut state.crane, &mut state.drives, (&command, &modes), period, Some(&start))
        }
        Some(rigging) => {
            let mut hook = HookState::new(&state.crane, &rigging);
            let start = state.trig.get_hook(&hook);
            let stepped = integrate_mechanics(config, episode, &mut hook, &mut state.drives, (&command, &modes), period, Some(&start));
            let (crane, rigging) = hook.split();
            (state.crane, state.rigging) = (crane, Some(rigging));
            stepped
        }
    };
    match stepped {
        Err(_) => Cause::InvalidState,
        Ok(stops) if stops.trolley => Cause::EndStop,
        Ok(_) => Cause::Running,
    }
}

/// [`integrate`] of one mechanical model: the single pendulum or the hook
/// model, with the period's pushes applied at its start and its wind's drag
/// evaluated at every RK4 stage (none without wind, so that the step is
/// then the undisturbed one bit for bit). `start` is the start state's
/// trigonometry, if known; a push changes velocities only, so it holds
/// after the push too.
#[inline]
fn integrate_mechanics<M: Advance + Disturbed>(
    config: &EnvConfig,
    episode: &Episode,
    crane: &mut M,
    drive_states: &mut DriveState,
    drive: (&[f64; 3], &[ActionMode; 3]),
    period: &Period,
    start: Option<&M::Trig>,
) -> Result<StopEvents, Fault> {
    let params = &episode.params;
    if period.pushes.count > 0 {
        crane.push(params, config.drives.kinds(), period.pushes.impulse);
    }
    let (wind, air) = (&config.disturbance.wind, period.wind);
    if air == Vector3::zeros() {
        // Without wind the stages get no drag at all: a path of its own,
        // so that the drag's test and code leave the RK4 stages.
        integrate_under(config, episode, crane, drive_states, drive, start, |_: &M, _: &M::Trig| None)
    } else {
        let drag = |crane: &M, trig: &M::Trig| Some(crane.drag(params, trig, wind, air));
        integrate_under(config, episode, crane, drive_states, drive, start, drag)
    }
}

/// [`integrate_mechanics`] under the external forces `forces` at a state:
/// the mechanics alone when every drive is kinematic, with the force
/// drives' states otherwise.
#[inline(always)]
fn integrate_under<M: Advance>(
    config: &EnvConfig,
    episode: &Episode,
    crane: &mut M,
    drive_states: &mut DriveState,
    (command, modes): (&[f64; 3], &[ActionMode; 3]),
    start: Option<&M::Trig>,
    forces: impl Fn(&M, &M::Trig) -> Option<BodyForces>,
) -> Result<StopEvents, Fault> {
    let params = &episode.params;
    let kinds = config.drives.kinds();
    let drives = &config.drives;
    let step = (config.sim.dt, config.sim.substeps);
    if kinds == [DriveKind::Kinematic; 3] {
        // The drives' accelerations follow the axis speeds, each along its
        // lag (whose reciprocal is computed once for the step's stages).
        let inverse_lags = Axis::ALL.map(|axis| drives[axis].time_constant.recip());
        let inputs = |crane: &M| {
            Axis::ALL.map(|axis| {
                let i = axis.index();
                shaped_rate(&drives[axis], inverse_lags[i], modes[i], command[i], crane.axis_rate(i))
            })
        };
        advance_mechanics(params, kinds, crane, step, start, inputs, forces)
    } else {
        let outputs = |crane: &M, drive_state: &DriveState| {
            Axis::ALL.map(|axis| {
                let i = axis.index();
                axis_output(&drives[axis], modes[i], &episode.gains, axis, command[i], crane.axis_rate(i), drive_state)
            })
        };
        advance_driven(crane, drive_states, params, kinds, step, start, outputs, forces)
    }
}

/// How the step ended (`docs/task.md`, "Episode end"): a fault from the
/// integration stands; otherwise the swing limit, a success once the
/// tolerances have held for `hold_time`, or the time limit. Updates the peak
/// swing and the hold time on the way.
fn classify(config: &EnvConfig, state: &mut EnvState, cause: Cause, assessment: Option<&Assessment>) -> Cause {
    let swing = task::swing_angle(&state.crane, state.rigging.as_ref());
    if swing.is_finite() {
        state.peak_swing = state.peak_swing.max(swing);
    }
    if cause != Cause::Running {
        return cause;
    }
    if swing > config.task.swing_limit {
        return Cause::SwingLimit;
    }
    if let Some(a) = assessment {
        state.hold = if a.in_tolerance { state.hold + config.sim.dt } else { 0.0 };
        // Compare with half a step of slack: `hold` is a sum of dt.
        if state.hold >= config.task.hold_time - 0.5 * config.sim.dt {
            return Cause::Success;
        }
    }
    if steps_left(config, state) <= 0.0 { Cause::TimeLimit } else { Cause::Running }
}

/// The step's reward (`docs/task.md`, "Reward"): the assessed reward (−1
/// for a state outside the model's domain), plus the bonus on success, minus
/// the steps left on a fault, so that ending an episode by a fault never
/// pays.
fn reward(config: &EnvConfig, state: &EnvState, cause: Cause, assessment: Option<&Assessment>) -> f64 {
    let reward = assessment.map_or(-1.0, |a| a.reward);
    match cause {
        Cause::Success => reward + config.task.reward.settle_bonus,
        Cause::EndStop | Cause::SwingLimit | Cause::InvalidState => reward - steps_left(config, state).max(0.0),
        Cause::Running | Cause::TimeLimit => reward,
    }
}

/// Control steps left in the episode after this one.
fn steps_left(config: &EnvConfig, state: &EnvState) -> f64 {
    task::episode_steps(config) - f64::from(state.steps)
}

/// Where the scenarios of a plan pool (`task.residual.plan_pool`) draw from:
/// scenario `j` of pool seed `s` is the stream of seed `s` advanced by this
/// and `j · 2⁶⁴`, apart from every env's own stream and its disturbances'.
pub const PLAN_POOL_STREAM_JUMP: u128 = 1 << 98;

/// A config as the envs drawn from it hold it: shared, with its observation
/// scales derived once for all of them (a copy in each env was a quarter
/// of its size, and a batch's envs pass through the caches every step),
/// and its plan pool.
#[derive(Debug, Clone)]
pub(crate) struct SharedConfig {
    config: Arc<EnvConfig>,
    scales: Arc<ObservationScales>,
    pool: Option<Arc<ScenarioPool>>,
}

impl SharedConfig {
    /// `config` with its scales and an empty pool.
    pub(crate) fn new(config: Arc<EnvConfig>) -> Self {
        let scales = Arc::new(ObservationScales::new(&config));
        let size = config.task.residual.plan_pool;
        let pool = (size > 0).then(|| Arc::new(ScenarioPool { slots: (0..size).map(|_| OnceLock::new()).collect() }));
        Self { config, scales, pool }
    }

    /// The config.
    pub(crate) fn config(&self) -> &Arc<EnvConfig> {
        &self.config
    }

    /// The next episode of an env drawing from `rng`: a fresh one, or with
    /// a pool one of its scenarios, drawn and planned the first time an env
    /// of the config picks it. Each scenario is a function of the config
    /// and its index alone, so the envs' draws do not depend on which of
    /// them, on which thread, planned it first.
    fn draw(&self, rng: &mut Pcg64) -> (Episode, EnvState) {
        let config = &self.config;
        let Some(pool) = &self.pool else { return sample_episode(config, rng) };
        let j = rng.random_range(0..pool.slots.len());
        let (episode, state) = pool.slots[j].get_or_init(|| {
            let seed = config.task.residual.plan_pool_seed;
            sample_episode(config, &mut stream(seed, PLAN_POOL_STREAM_JUMP + ((j as u128) << 64)))
        });
        (*episode, state.clone())
    }
}

/// A training config's scenarios, each planned once (`task.residual.plan_pool`).
#[derive(Debug)]
struct ScenarioPool {
    slots: Vec<OnceLock<(Episode, EnvState)>>,
}

/// One environment with its own RNG stream.
#[derive(Debug, Clone)]
pub struct CraneEnv {
    shared: SharedConfig,
    rng: Pcg64,
    disturbances: Disturbances,
    episode: Episode,
    state: EnvState,
    /// How many task changes the config of this episode has had
    /// ([`crate::Batch::set_task`]; 0: the batch's own config).
    task_version: u32,
    /// A task change waiting for the next reset, with its version: the
    /// running episode keeps the config it was drawn from, since its steps
    /// read the config (the wind's strength, the pushes' rate).
    pending: Option<(SharedConfig, u32)>,
}

impl CraneEnv {
    /// An environment seeded with `seed`, already reset.
    pub fn new(config: Arc<EnvConfig>, seed: u64) -> Self {
        Self::sharing(SharedConfig::new(config), seed)
    }

    /// [`CraneEnv::new`] of a config shared with other envs.
    pub(crate) fn sharing(shared: SharedConfig, seed: u64) -> Self {
        let config = &shared.config;
        let mut rng = Pcg64::seed_from_u64(seed);
        let (episode, state) = shared.draw(&mut rng);
        let mut disturbances = Disturbances::new(seed);
        disturbances.start_episode(&config.disturbance, config.sim.dt);
        disturbances.start_anemometer(&config.task.anemometer, config.sim.dt);
        Self { shared, rng, disturbances, episode, state, task_version: 0, pending: None }
    }

    /// The env of a snapshot's record, with its derived caches recomputed:
    /// the running episode's config and version, and the pending change
    /// (the record's [`crate::batch::snapshot::TaskRecord`], resolved by the batch).
    pub(crate) fn from_record(
        record: EnvRecord,
        (shared, task_version): (SharedConfig, u32),
        pending: Option<(SharedConfig, u32)>,
    ) -> Self {
        let EnvRecord { rng, disturbances, episode, state, task: _ } = record;
        Self { shared, rng, disturbances, episode, state, task_version, pending }
    }

    /// What a snapshot stores of this env.
    pub(crate) fn record(&self) -> EnvRecord {
        let task = TaskRecord {
            current: (self.task_version > 0).then(|| (task_text(&self.shared.config), self.task_version)),
            pending: self.pending.as_ref().map(|(shared, version)| (task_text(&shared.config), *version)),
        };
        EnvRecord { rng: self.rng.clone(), disturbances: self.disturbances.clone(), episode: self.episode, state: self.state.clone(), task }
    }

    /// Starts a new episode, reseeding the stream first if `seed` is given,
    /// under the pending task change if there is one.
    pub fn reset(&mut self, seed: Option<u64>) {
        if let Some(seed) = seed {
            self.rng = Pcg64::seed_from_u64(seed);
            self.disturbances = Disturbances::new(seed);
        }
        if let Some((shared, version)) = self.pending.take() {
            (self.shared, self.task_version) = (shared, version);
        }
        let config = &self.shared.config;
        self.disturbances.start_episode(&config.disturbance, config.sim.dt);
        self.disturbances.start_anemometer(&config.task.anemometer, config.sim.dt);
        let (episode, state) = self.shared.draw(&mut self.rng);
        self.episode = episode;
        self.state = state;
    }

    /// Advances `task.action_repeat` control periods under `action` (or
    /// fewer, where the episode ends); the reward is the periods' sum.
    pub fn step(&mut self, action: &[f32]) -> Transition {
        let mut transition = self.step_period(action);
        let mut reward = transition.reward;
        for _ in 1..self.shared.config.task.action_repeat {
            if transition.cause != Cause::Running {
                break;
            }
            transition = self.step_period(action);
            reward += transition.reward;
        }
        Transition { reward, ..transition }
    }

    /// Advances one control period.
    pub fn step_period(&mut self, action: &[f32]) -> Transition {
        let config = &self.shared.config;
        let period = self.disturbances.period(&config.disturbance, config.sim.dt);
        self.disturbances.read_anemometer(&config.task.anemometer);
        step_disturbed(config, &self.episode, &mut self.state, &period, action)
    }

    /// Writes the current observation (with the configured noise).
    pub fn observe(&mut self, out: &mut [f32]) {
        let SharedConfig { config, scales, .. } = &self.shared;
        task::observe(config, scales, &self.episode, &self.state, self.disturbances.anemometer(), out);
        let noise = config.task.observation_noise;
        if noise > 0.0 {
            for value in out.iter_mut() {
                let z: f64 = StandardNormal.sample(&mut self.rng);
                *value = task::bounded(f64::from(*value) + noise * z);
            }
        }
    }

    /// The configuration of the running episode.
    pub fn config(&self) -> &EnvConfig {
        &self.shared.config
    }

    /// How many task changes the running episode's config has had.
    pub fn task_version(&self) -> u32 {
        self.task_version
    }

    /// The config the next episode will be drawn from, and its version:
    /// the pending task change's, else the running episode's.
    pub(crate) fn next_task(&self) -> (&SharedConfig, u32) {
        self.pending.as_ref().map_or((&self.shared, self.task_version), |(shared, version)| (shared, *version))
    }

    /// Queues a task change for the next reset (replacing a queued one).
    pub(crate) fn queue_task(&mut self, shared: SharedConfig, version: u32) {
        self.pending = Some((shared, version));
    }

    /// This episode's constants.
    pub fn episode(&self) -> &Episode {
        &self.episode
    }

    /// The current state.
    pub fn state(&self) -> &EnvState {
        &self.state
    }
}
