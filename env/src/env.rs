//! One environment: episode sampling and the control step.
//!
//! Following gymnax/brax, the per-episode constants ([`Episode`]: sampled
//! parameters, drive gains, target) are separate from the state that a step
//! advances ([`EnvState`]), and [`step`] is a function of `(config, episode,
//! state, action)` alone. [`CraneEnv`] adds the episode's RNG stream and the
//! bookkeeping that resets need; the batch in [`crate::batch`] owns many of
//! them and never touches the physics.

use std::sync::Arc;

use nalgebra::SVector;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64;

use crate::config::{ActionAxes, ActionMode, EnvConfig};
use crate::controller::Operator;
use crate::drive::{DriveGains, DriveState, axis_output, shaped_rate};
use crate::dynamics::{self, CraneState, Fault, L, Vec5};
use crate::integrator::{StopEvents, apply_stops, check_domain, rk4};
use crate::params::CraneParams;
use crate::params::DriveKind;
use crate::simulate;
use crate::task::{self, Cause, ObservationScales, Target};

/// Everything fixed for the duration of an episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Episode {
    /// The crane parameters drawn for this episode.
    pub params: CraneParams,
    /// PI gains designed for this episode's payload.
    pub gains: DriveGains,
    /// The target.
    pub target: Target,
    /// Relative error `e` of the rope length the controllers are told,
    /// `l̂ = l (1 + e)` (`task.rope_estimate_error`).
    pub rope_estimate_error: f64,
}

/// Everything a step advances.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvState {
    /// Mechanical state.
    pub crane: CraneState,
    /// Drive states.
    pub drives: DriveState,
    /// Time since the episode started [s].
    pub time: f64,
    /// Steps taken in this episode.
    pub steps: u32,
    /// The action applied at the last step (after delay), per axis; zero for
    /// uncommanded axes.
    pub previous_action: [f64; 3],
    /// Actions waiting out the configured delay, oldest first.
    pub delayed: Vec<[f64; 3]>,
    /// Time the success tolerances have been held [s].
    pub hold: f64,
    /// Sum of rewards so far.
    pub episode_return: f64,
    /// Largest swing angle `max(|α|, |β|)` so far [rad].
    pub peak_swing: f64,
    /// Target minus payload in bridge components `(e_r, e_t)` [m], as of the
    /// last step (computed once for reward and observation).
    pub payload_error: (f64, f64),
    /// The shaped operator whose command a residual action corrects
    /// (`action_mode = "residual"`; `None` otherwise).
    pub operator: Option<Operator>,
}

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
    let state = EnvState {
        crane,
        drives: DriveState::at_rest(&params),
        time: 0.0,
        steps: 0,
        previous_action: [0.0; 3],
        delayed: vec![[0.0; 3]; config.task.action_delay],
        hold: 0.0,
        episode_return: 0.0,
        peak_swing: alpha.abs().max(beta.abs()),
        payload_error: task::payload_error(&crane, &episode.target, &crane.swing_trig()),
        operator: residual_operator(config, &episode, &crane),
    };
    (episode, state)
}

/// The shaped operator of a residual config, planned for the episode.
fn residual_operator(config: &EnvConfig, episode: &Episode, crane: &CraneState) -> Option<Operator> {
    if config.task.action_mode != ActionMode::Residual {
        return None;
    }
    // The shaper name was checked by `EnvConfig::validate`.
    let mut operator = Operator::embedded(config, config.task.residual.shaper_kind().unwrap_or(None));
    operator.start(config, episode, crane);
    Some(operator)
}

/// The speed references of a residual step: the operator's command plus
/// `scale` times the (clipped) correction, clipped to `[−1, 1]`. The
/// operator's command passes through `f32` as a controller's action does,
/// so that a zero correction reproduces the operator bit for bit.
fn add_residual(config: &EnvConfig, episode: &Episode, state: &mut EnvState, correction: &mut [f64; 3]) {
    let Some(operator) = state.operator.as_mut() else { return };
    let axes = config.task.axes.count();
    let mut command = [0.0f32; 3];
    operator.command(config, episode, &state.crane, &mut command[..axes]);
    let scale = config.task.residual.scale;
    for (slot, base) in correction.iter_mut().zip(command).take(axes) {
        *slot = (f64::from(base) + scale * *slot).clamp(-1.0, 1.0);
    }
}

/// Per-axis commands (speed or acceleration references in SI units) and
/// their modes for an action already clipped to `[−1, 1]`.
fn commands(config: &EnvConfig, episode: &Episode, state: &EnvState, action: &[f64; 3]) -> ([f64; 3], [ActionMode; 3]) {
    let d = &config.drives;
    let mode = match config.task.action_mode {
        ActionMode::Acceleration => ActionMode::Acceleration,
        ActionMode::Speed | ActionMode::Residual => ActionMode::Speed,
    };
    let scale = |drive: &crate::params::DriveParams| match mode {
        ActionMode::Acceleration => drive.max_accel,
        ActionMode::Speed | ActionMode::Residual => drive.max_speed,
    };
    let mut command = [action[0] * scale(&d.slew), action[1] * scale(&d.trolley), 0.0];
    let mut modes = [mode; 3];
    match config.task.axes {
        ActionAxes::All => command[2] = action[2] * scale(&d.hoist),
        ActionAxes::SlewTrolley => {
            // The hoist runs on its own: the time-optimal approach speed
            // sign(e) min(v_max, √(2 a_max |e|)) towards the target length,
            // ending on a proportional approach |e| / (2τ) that brings the
            // lagging drive to rest without chatter (closed-loop damping
            // ratio 1/√2 with the drive's lag τ).
            let error = episode.target.rope - state.crane.q[L];
            let hoist = &d.hoist;
            let speed = hoist.max_speed.min((2.0 * hoist.max_accel * error.abs()).sqrt()).min(error.abs() / (2.0 * hoist.time_constant));
            command[2] = error.signum() * speed;
            modes[2] = ActionMode::Speed;
        }
    }
    (command, modes)
}

/// State vector of the closed loop: `(q, q̇, w, z)`.
type LoopState = SVector<f64, 16>;

fn pack(crane: &CraneState, drives: &DriveState) -> LoopState {
    let mut y = LoopState::zeros();
    y.fixed_rows_mut::<5>(0).copy_from(&crane.q);
    y.fixed_rows_mut::<5>(5).copy_from(&crane.qd);
    for axis in 0..3 {
        y[10 + axis] = drives.setpoint[axis];
        y[13 + axis] = drives.integral[axis];
    }
    y
}

fn unpack(y: &LoopState) -> (CraneState, DriveState) {
    let crane = CraneState { q: y.fixed_rows::<5>(0).into_owned(), qd: y.fixed_rows::<5>(5).into_owned() };
    let drives = DriveState { setpoint: [y[10], y[11], y[12]], integral: [y[13], y[14], y[15]] };
    (crane, drives)
}

/// One control period of the mechanics and the force drives' states
/// `(q, q̇, w, z)`, integrated together.
fn advance_closed_loop(
    config: &EnvConfig,
    episode: &Episode,
    state: &mut EnvState,
    command: &[f64; 3],
    modes: &[ActionMode; 3],
) -> Result<StopEvents, Fault> {
    let params = &episode.params;
    let kinds = config.drives.kinds();
    let drives = config.drives.axes();
    let h = config.sim.substep();
    let mut events = StopEvents::default();
    for _ in 0..config.sim.substeps {
        let y = pack(&state.crane, &state.drives);
        let next = rk4(&y, h, |y| {
            let (crane, drive_state) = unpack(y);
            let mut u = [0.0; 3];
            let mut rates = [0.0; 6];
            for axis in 0..3 {
                let out = axis_output(drives[axis], modes[axis], &episode.gains, axis, command[axis], crane.qd[axis], &drive_state);
                u[axis] = out.input;
                rates[axis] = out.setpoint_rate;
                rates[3 + axis] = out.integral_rate;
            }
            let qdd = dynamics::accelerations(params, kinds, &crane, u);
            let mut dy = LoopState::zeros();
            dy.fixed_rows_mut::<5>(0).copy_from(&crane.qd);
            dy.fixed_rows_mut::<5>(5).copy_from(&qdd);
            dy.fixed_rows_mut::<6>(10).copy_from_slice(&rates);
            dy
        });
        let (crane, drive_state) = unpack(&next);
        state.crane = crane;
        state.drives = drive_state;
        let stops = apply_stops(params, kinds, &mut state.crane);
        events.trolley |= stops.trolley;
        events.hoist |= stops.hoist;
        check_domain(&state.crane)?;
    }
    Ok(events)
}

/// Advances `state` by one control period under `action` (any length up to
/// 3; entries are clipped to `[−1, 1]`, missing axes are zero) and scores it.
/// Noise for the observation is not drawn here: the step is deterministic.
pub fn step(config: &EnvConfig, episode: &Episode, state: &mut EnvState, action: &[f32]) -> Transition {
    let mut applied = [0.0; 3];
    for (slot, a) in applied.iter_mut().zip(action) {
        *slot = f64::from(*a).clamp(-1.0, 1.0);
    }
    add_residual(config, episode, state, &mut applied);
    if !state.delayed.is_empty() {
        state.delayed.push(applied);
        applied = state.delayed.remove(0);
    }
    let (command, modes) = commands(config, episode, state, &applied);
    let (ex, ey) = state.payload_error;
    let previous_distance = (ex * ex + ey * ey).sqrt();
    let params = &episode.params;
    let kinds = config.drives.kinds();
    let drives = config.drives.axes();

    let stepped = if kinds == [DriveKind::Kinematic; 3] {
        // No drive states: integrate the mechanics alone, the drives'
        // accelerations following the axis speeds.
        simulate::advance_with(params, kinds, &mut state.crane, config.sim.dt, config.sim.substeps, |crane| {
            std::array::from_fn(|axis| shaped_rate(drives[axis], modes[axis], command[axis], crane.qd[axis]))
        })
    } else {
        advance_closed_loop(config, episode, state, &command, &modes)
    };
    let mut cause = match stepped {
        Err(_) => Cause::InvalidState,
        Ok(stops) if stops.trolley => Cause::EndStop,
        Ok(_) => Cause::Running,
    };
    state.steps += 1;
    state.time = f64::from(state.steps) * config.sim.dt;

    let axes = config.task.axes.count();
    let mut change = [0.0; 3];
    for i in 0..axes {
        change[i] = applied[i] - state.previous_action[i];
    }
    state.previous_action = applied;

    let assessment = if cause == Cause::InvalidState {
        None
    } else {
        Some(task::assess(config, params, &state.crane, &episode.target, &change[..axes], previous_distance))
    };
    let mut reward = assessment.map_or(-1.0, |a| a.reward);
    let swing = state.crane.q[dynamics::ALPHA].abs().max(state.crane.q[dynamics::BETA].abs());
    if swing.is_finite() {
        state.peak_swing = state.peak_swing.max(swing);
    }
    if cause == Cause::Running {
        if swing > config.task.swing_limit {
            cause = Cause::SwingLimit;
        } else if let Some(a) = assessment {
            state.hold = if a.in_tolerance { state.hold + config.sim.dt } else { 0.0 };
            // Compare with half a step of slack: `hold` is a sum of dt.
            if state.hold >= config.task.hold_time - 0.5 * config.sim.dt {
                cause = Cause::Success;
            }
        }
    }
    let steps_left = task::episode_steps(config) - f64::from(state.steps);
    match cause {
        Cause::Success => reward += config.task.reward.settle_bonus,
        Cause::EndStop | Cause::SwingLimit | Cause::InvalidState => reward -= steps_left.max(0.0),
        Cause::Running if steps_left <= 0.0 => cause = Cause::TimeLimit,
        _ => {}
    }
    state.episode_return += reward;
    state.payload_error = assessment.map_or((f64::NAN, f64::NAN), |a| a.payload_error);
    Transition {
        reward,
        cause,
        position_error: assessment.map_or(f64::NAN, |a| a.position_error),
        swing_amplitude: assessment.map_or(f64::NAN, |a| a.swing_amplitude),
        in_tolerance: assessment.is_some_and(|a| a.in_tolerance),
    }
}

/// One environment with its own RNG stream.
#[derive(Debug, Clone)]
pub struct CraneEnv {
    config: Arc<EnvConfig>,
    scales: ObservationScales,
    rng: Pcg64,
    episode: Episode,
    state: EnvState,
}

impl CraneEnv {
    /// An environment seeded with `seed`, already reset.
    pub fn new(config: Arc<EnvConfig>, seed: u64) -> Self {
        let mut rng = Pcg64::seed_from_u64(seed);
        let (episode, state) = sample_episode(&config, &mut rng);
        let scales = ObservationScales::new(&config);
        Self { config, scales, rng, episode, state }
    }

    /// Starts a new episode, reseeding the stream first if `seed` is given.
    pub fn reset(&mut self, seed: Option<u64>) {
        if let Some(seed) = seed {
            self.rng = Pcg64::seed_from_u64(seed);
        }
        let (episode, state) = sample_episode(&self.config, &mut self.rng);
        self.episode = episode;
        self.state = state;
    }

    /// Advances `task.action_repeat` control periods under `action` (or
    /// fewer, where the episode ends); the reward is the periods' sum.
    pub fn step(&mut self, action: &[f32]) -> Transition {
        let mut transition = self.step_period(action);
        let mut reward = transition.reward;
        for _ in 1..self.config.task.action_repeat {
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
        step(&self.config, &self.episode, &mut self.state, action)
    }

    /// Writes the current observation (with the configured noise).
    pub fn observe(&mut self, out: &mut [f32]) {
        task::observe(&self.config, &self.scales, &self.episode, &self.state, out);
        let noise = self.config.task.observation_noise;
        if noise > 0.0 {
            for value in out.iter_mut() {
                let z: f64 = StandardNormal.sample(&mut self.rng);
                *value = task::bounded(f64::from(*value) + noise * z);
            }
        }
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.config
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
