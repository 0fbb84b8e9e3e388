//! Controllers that run inside Rust batches: the operator's time-optimal
//! moves, unshaped or input-shaped, and exported policy MLPs.

use crate::config::{ActionMode, EnvConfig};
use crate::dynamics::{L, PHI, R};
use crate::env::CraneEnv;
use crate::error::{CraneError, Result};
use crate::policy::Mlp;
use crate::profile::Trapezoid;
use crate::shaper::{DEFAULT_V_TOL, Shaper, ShaperFilter, ShaperKind};
use crate::task::wrap_angle;

/// Produces an action from an environment's state and observation.
pub trait Controller: Send {
    /// Called when `env` starts an episode.
    fn reset(&mut self, env: &CraneEnv);
    /// Writes the action for the current step into `action` (length: the
    /// env's action size).
    fn act(&mut self, env: &CraneEnv, observation: &[f32], action: &mut [f32]);
}

/// The operator: a time-optimal trapezoidal speed profile per commanded axis
/// from the start to the target (DESIGN §6), optionally input-shaped.
///
/// The shaper is designed every step for the undamped pendulum frequency
/// `√(g / l_design)` of the rope length the hoist reports, scaled by
/// `1 + design_error` to study a mis-estimated length (`l_design = l (1 +
/// design_error)`); impulse times thus follow the rope while hoisting.
/// Shaping delays the move by the shaper's duration and leaves the distance
/// unchanged (the amplitudes sum to one).
#[derive(Debug, Clone)]
pub struct Operator {
    shaper: Option<ShaperKind>,
    design_error: f64,
    plans: [Option<Trapezoid>; 3],
    filters: [ShaperFilter; 3],
    steps: u32,
}

impl Operator {
    /// An operator for `config`, shaped by `shaper` (`None`: unshaped).
    pub fn new(config: &EnvConfig, shaper: Option<ShaperKind>, design_error: f64) -> Result<Self> {
        if config.task.action_mode != ActionMode::Speed {
            return Err(CraneError::invalid(
                "task.action_mode",
                "acceleration",
                "speed references for the operator profiles (\"speed\")",
            ));
        }
        if !(design_error > -1.0 && design_error.is_finite()) {
            return Err(CraneError::invalid("design_error", design_error, "a relative rope-length error > -1"));
        }
        let dt = config.sim.dt;
        Ok(Self {
            shaper,
            design_error,
            plans: [None; 3],
            filters: [ShaperFilter::new(dt), ShaperFilter::new(dt), ShaperFilter::new(dt)],
            steps: 0,
        })
    }

    /// The shaper for rope length `rope` and gravity `g`, as designed now.
    pub fn design(&self, rope: f64, gravity: f64) -> Option<Shaper> {
        let kind = self.shaper?;
        let omega = (gravity / (rope * (1.0 + self.design_error))).sqrt();
        Shaper::design(kind, omega, 0.0, DEFAULT_V_TOL).ok()
    }
}

impl Controller for Operator {
    fn reset(&mut self, env: &CraneEnv) {
        let config = env.config();
        let q = &env.state().crane.q;
        let target = &env.episode().target;
        let d = &config.drives;
        let distances = [wrap_angle(target.slew - q[PHI]), target.trolley - q[R], target.rope - q[L]];
        let drives = [&d.slew, &d.trolley, &d.hoist];
        let axes = config.task.axes.count();
        self.plans = std::array::from_fn(|i| (i < axes).then(|| Trapezoid::plan(distances[i], drives[i].max_speed, drives[i].max_accel)));
        self.filters = std::array::from_fn(|_| ShaperFilter::new(config.sim.dt));
        self.steps = 0;
    }

    fn act(&mut self, env: &CraneEnv, _observation: &[f32], action: &mut [f32]) {
        let config = env.config();
        let dt = config.sim.dt;
        let t = f64::from(self.steps) * dt;
        self.steps += 1;
        let shaper = self.design(env.state().crane.q[L], env.episode().params.gravity);
        let d = &config.drives;
        let max_speed = [d.slew.max_speed, d.trolley.max_speed, d.hoist.max_speed];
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

/// An exported policy MLP as a controller.
#[derive(Debug, Clone)]
pub struct PolicyController {
    network: Mlp,
}

impl PolicyController {
    /// Checks that `network` fits `config`'s observation and action sizes.
    pub fn new(config: &EnvConfig, network: Mlp) -> Result<Self> {
        let inputs = crate::task::observation_size(config);
        let outputs = config.task.axes.count();
        if network.input_size() != inputs || network.output_size() != outputs {
            return Err(CraneError::Shape {
                what: "policy network",
                expected: format!("{inputs} inputs and {outputs} outputs"),
                got: format!("{} inputs and {} outputs", network.input_size(), network.output_size()),
            });
        }
        Ok(Self { network })
    }
}

impl Controller for PolicyController {
    fn reset(&mut self, _env: &CraneEnv) {}

    fn act(&mut self, _env: &CraneEnv, observation: &[f32], action: &mut [f32]) {
        self.network.act(observation, action);
    }
}
