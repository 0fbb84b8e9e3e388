//! A gain-scheduled LQR on the linearised pendulum of each horizontal axis
//! (`docs/baselines.md`, "LQR"): the gains come from the bindings (SciPy's
//! Riccati solver), the feedback runs here.

use crate::config::EnvConfig;
use crate::control::Controller;
use crate::control::operator::{max_speeds, plans, require_speed_mode};
use crate::control::profile::Trapezoid;
use crate::env::CraneEnv;
use crate::error::{CraneError, Result, check_finite};
use crate::model::dynamics::{ALPHA, BETA, L, PHI, R, wrap_angle};

/// LQR gains of the two horizontal axes at one rope length: the speed
/// reference is `v_ff − K · (x − x_ref, v − v_ff, θ1, θ̇1, θ2, θ̇2)`, in
/// metres along the axis (the slew's arc at the trolley radius); `axis 0`
/// is the slew with the tangential swings `β1, β2`, `axis 1` the trolley
/// with the radial swings `α1, α2` (see `docs/baselines.md`, "LQR"). `θ1`
/// is the swing at the rope's end (the payload's, or with a hook block the
/// hook's), `θ2` the payload's below a hook block (0 without rigging, where
/// its gains multiply nothing).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LqrGains {
    /// Rope length the gains are designed for [m].
    pub rope: f64,
    /// `K` per axis: position [1/s], speed [1], rope swing angle [m/s/rad]
    /// and rate [m/rad], payload swing below the hook angle [m/s/rad] and
    /// rate [m/rad].
    pub gains: [[f64; 6]; 2],
}

/// A gain-scheduled LQR tracking the operator's unshaped trapezoid: the
/// trapezoid gives the feedforward speed and the reference position, the
/// gains (interpolated linearly in the estimated rope length) feed back the
/// deviation from it and the swing.
#[derive(Debug, Clone, PartialEq)]
pub struct Lqr {
    schedule: Vec<LqrGains>,
    plans: [Option<Trapezoid>; 3],
    start: [f64; 3],
    steps: u32,
}

impl Lqr {
    /// An LQR controller with `schedule` (at least one entry, rope lengths
    /// increasing, finite gains) for a speed-mode `config`.
    pub fn new(config: &EnvConfig, schedule: Vec<LqrGains>) -> Result<Self> {
        require_speed_mode(config, "the LQR")?;
        if schedule.is_empty() {
            return Err(CraneError::invalid("lqr schedule", "[]", "at least one rope length"));
        }
        check_finite("lqr schedule", schedule.iter().flat_map(|g| std::iter::once(g.rope).chain(g.gains.iter().flatten().copied())))?;
        if schedule.windows(2).any(|w| w[1].rope <= w[0].rope) {
            return Err(CraneError::invalid("lqr schedule", "unsorted rope lengths", "strictly increasing rope lengths"));
        }
        Ok(Self { schedule, plans: [None; 3], start: [0.0; 3], steps: 0 })
    }

    /// The gains at rope length `rope`, interpolated linearly (held beyond
    /// the ends of the schedule).
    pub fn gains(&self, rope: f64) -> [[f64; 6]; 2] {
        let s = &self.schedule;
        let upper = s.partition_point(|g| g.rope < rope);
        if upper == 0 {
            return s[0].gains;
        }
        if upper == s.len() {
            return s[s.len() - 1].gains;
        }
        let (a, b) = (&s[upper - 1], &s[upper]);
        let w = (rope - a.rope) / (b.rope - a.rope);
        std::array::from_fn(|axis| std::array::from_fn(|k| a.gains[axis][k] + w * (b.gains[axis][k] - a.gains[axis][k])))
    }
}

impl Controller for Lqr {
    fn reset(&mut self, env: &CraneEnv) {
        let crane = &env.state().crane;
        self.plans = plans(env.config(), env.episode(), crane);
        self.start = [crane.q[PHI], crane.q[R], crane.q[L]];
        self.steps = 0;
    }

    fn act(&mut self, env: &CraneEnv, _observation: &[f32], action: &mut [f32]) {
        let config = env.config();
        let dt = config.sim.dt;
        let t = f64::from(self.steps) * dt;
        self.steps += 1;
        let crane = &env.state().crane;
        let (q, qd) = (&crane.q, &crane.qd);
        let gains = self.gains(env.episode().estimated_rope(crane));
        let max_speed = max_speeds(config);
        // The slew works in arc length at the trolley radius, so that both
        // axes share one pendulum model; the radius is kept away from the
        // axis, where an arc says nothing of the angle.
        let radius = q[R].abs().max(1.0);
        let plan = |axis: usize| self.plans[axis].map_or((0.0, 0.0), |p| (p.position(t), p.mean_speed(t, dt)));
        let (slew_position, slew_speed) = plan(PHI);
        let (trolley_position, trolley_speed) = plan(R);
        // The payload's swing below a hook block (the camera's measurement,
        // `docs/baselines.md`, "With a hook block"); zero without rigging.
        let payload = env.state().rigging.unwrap_or_default();
        let states = [
            (
                [radius * wrap_angle(q[PHI] - self.start[PHI] - slew_position), radius * (qd[PHI] - slew_speed)],
                [q[BETA], qd[BETA], payload.angles[1], payload.rates[1]],
                radius * slew_speed,
            ),
            (
                [q[R] - self.start[R] - trolley_position, qd[R] - trolley_speed],
                [q[ALPHA], qd[ALPHA], payload.angles[0], payload.rates[0]],
                trolley_speed,
            ),
        ];
        for (axis, slot) in action.iter_mut().take(2).enumerate() {
            let ([e, v], [theta, rate, theta2, rate2], feedforward) = states[axis];
            let k = gains[axis];
            // Without rigging the last two terms are ±0 and leave the sum as
            // the four-state LQR's, bit for bit.
            let speed = feedforward - (k[0] * e + k[1] * v + k[2] * theta + k[3] * rate + k[4] * theta2 + k[5] * rate2);
            let scale = if axis == PHI { radius * max_speed[PHI] } else { max_speed[R] };
            *slot = (speed / scale).clamp(-1.0, 1.0) as f32;
        }
    }
}
