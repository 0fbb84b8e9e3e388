//! The operator: the time-optimal rest-to-rest move of each commanded axis
//! from the start to the target, optionally input-shaped
//! (`docs/baselines.md`, "The operator"). A controller on its own
//! (`crate::control`), and the base command under a residual agent, which
//! the env state embeds.

use serde::{Deserialize, Serialize};

use crate::config::{ActionMode, EnvConfig};
use crate::control::Controller;
use crate::control::profile::Trapezoid;
use crate::control::shaper::{DEFAULT_V_TOL, Shaper, ShaperFilter, ShaperSpec, swing_frequencies};
use crate::env::CraneEnv;
use crate::error::{CraneError, Result};
use crate::model::dynamics::{CraneState, L, PHI, R, wrap_angle};
use crate::model::params::CraneParams;
use crate::task::episode::Episode;

/// The operator: a time-optimal trapezoidal speed profile per commanded axis
/// from the start to the target (`docs/baselines.md`, "The operator"),
/// optionally input-shaped.
///
/// The shaper is designed every step for the undamped swing frequencies of
/// the rope length the controllers are told, `l̂ = l (1 + e)` with the
/// episode's `rope_estimate_error` `e` (0 unless a suite studies a
/// mis-estimated length): the pendulum's `√(g / l̂)`, or with a hook block
/// the double pendulum's slow mode (and its fast one for a two-mode design)
/// for the episode's hook mass, payload mass and rigging length; impulse
/// times thus follow the rope while hoisting.
/// Shaping delays the move by the shaper's duration and leaves the distance
/// unchanged (the amplitudes sum to one).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Operator {
    shaper: Option<ShaperSpec>,
    plans: [Option<Trapezoid>; 3],
    filters: [ShaperFilter; 3],
    steps: u32,
}

impl Operator {
    /// An operator controller for `config`, shaped by `shaper` (`None`:
    /// unshaped); its actions are speed references, so the config's
    /// `action_mode` must be `speed`.
    pub fn new(config: &EnvConfig, shaper: Option<ShaperSpec>) -> Result<Self> {
        require_speed_mode(config, "the operator profiles")?;
        Ok(Self::embedded(config, shaper))
    }

    /// The operator inside a residual env (no check of the action mode).
    pub(crate) fn embedded(config: &EnvConfig, shaper: Option<ShaperSpec>) -> Self {
        let dt = config.sim.dt;
        Self { shaper, plans: [None; 3], filters: std::array::from_fn(|_| ShaperFilter::new(dt)), steps: 0 }
    }

    /// The shaper for the estimated rope length `rope_estimate` and the
    /// episode's `params`, as designed now.
    pub fn design(&self, params: &CraneParams, rope_estimate: f64) -> Option<Shaper> {
        let spec = self.shaper?;
        let p = params;
        spec.design(swing_frequencies(p.gravity, rope_estimate, p.rigging_length, p.hook_mass, p.payload_mass), DEFAULT_V_TOL).ok()
    }

    /// Plans the moves of an episode starting in `crane`.
    pub(crate) fn start(&mut self, config: &EnvConfig, episode: &Episode, crane: &CraneState) {
        self.plans = plans(config, episode, crane);
        self.filters = std::array::from_fn(|_| ShaperFilter::new(config.sim.dt));
        self.steps = 0;
    }

    /// Writes the speed references of the next step (fractions of
    /// `max_speed`, one per commanded axis) into `action`.
    pub(crate) fn command(&mut self, config: &EnvConfig, episode: &Episode, crane: &CraneState, action: &mut [f32]) {
        let dt = config.sim.dt;
        let t = f64::from(self.steps) * dt;
        self.steps += 1;
        let shaper = self.design(&episode.params, episode.estimated_rope(crane));
        let max_speed = max_speeds(config);
        for (axis, slot) in action.iter_mut().enumerate() {
            let reference = self.plans[axis].map_or(0.0, |p| p.mean_speed(t, dt) / max_speed[axis]);
            let shaped = match &shaper {
                Some(s) => self.filters[axis].apply(s, reference),
                None => reference,
            };
            *slot = shaped as f32;
        }
    }
}

/// Controllers that write speed references need a config whose actions are
/// speed references.
pub(crate) fn require_speed_mode(config: &EnvConfig, who: &str) -> Result<()> {
    if config.task.action_mode == ActionMode::Speed {
        return Ok(());
    }
    Err(CraneError::invalid(
        "task.action_mode",
        format!("{:?}", config.task.action_mode).to_lowercase(),
        format!("speed references for {who} (\"speed\")"),
    ))
}

/// The drives' top speeds in axis order.
pub(crate) fn max_speeds(config: &EnvConfig) -> [f64; 3] {
    let d = &config.drives;
    [d.slew.max_speed, d.trolley.max_speed, d.hoist.max_speed]
}

/// The time-optimal moves of the commanded axes from `crane` to the target.
pub(crate) fn plans(config: &EnvConfig, episode: &Episode, crane: &CraneState) -> [Option<Trapezoid>; 3] {
    let q = &crane.q;
    let target = &episode.target;
    let d = &config.drives;
    let distances = [wrap_angle(target.slew - q[PHI]), target.trolley - q[R], target.rope - q[L]];
    let drives = [&d.slew, &d.trolley, &d.hoist];
    let axes = config.task.axes.count();
    std::array::from_fn(|i| (i < axes).then(|| Trapezoid::plan(distances[i], drives[i].max_speed, drives[i].max_accel)))
}

impl Controller for Operator {
    fn reset(&mut self, env: &CraneEnv) {
        self.start(env.config(), env.episode(), &env.state().crane);
    }

    fn act(&mut self, env: &CraneEnv, _observation: &[f32], action: &mut [f32]) {
        self.command(env.config(), env.episode(), &env.state().crane, action);
    }
}
