//! Episode metrics of crane moves, accumulated step by step.
//!
//! | metric | definition |
//! |---|---|
//! | `success` | the episode ended in [`Cause::Success`] |
//! | `settle_time` | start of the final stretch in which the payload stays within the position tolerance with the swing below its threshold, to the episode's end [s]; NaN if the episode does not end settled |
//! | `move_time` | end of the last step in which a driven axis moved faster than 5 % of its `max_speed` ([`AT_REST`]) [s] |
//! | `peak_swing_deg` | largest swing angle `max(|α|, |β|)` [°] (with rigging, over the hook's and the payload's angles) |
//! | `residual_swing_deg` | equivalent swing amplitude at the end of the episode [°]: after a success the drives have been at rest for the hold time, and the amplitude of a free swing is constant, so this is the swing the move left behind |
//! | `residual_swing_mm` | the same as a horizontal amplitude at the payload, `l sin θ` [mm] (with rigging `(l + d) sin θ`) |
//! | `final_pos_error_m` | payload's horizontal distance to the target at the end [m] |
//! | `ise` | integral of the squared position error, `Σ d² dt` [m²·s] |
//! | `effort` | integral of the squared axis accelerations relative to their limits, `Σ_axes Σ (q̈ / max_accel)² dt` [s] |
//! | `ctv` | command total variation, `Σ_axes Σ |a_k − a_{k−1}|` (action units) |

use crate::task::{AT_REST, Cause};

/// What the recorder needs of one control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time at the end of the step [s].
    pub time: f64,
    /// Payload's horizontal distance to the target [m].
    pub position_error: f64,
    /// Equivalent swing amplitude [rad].
    pub swing_amplitude: f64,
    /// Largest swing angle `max(|α|, |β|)` [rad].
    pub swing_angle: f64,
    /// Rope length [m]; with rigging, rope and rigging (the payload's
    /// distance below the trolley).
    pub rope: f64,
    /// Axis speeds relative to their `max_speed` (slew, trolley, hoist).
    pub speeds: [f64; 3],
    /// Action applied in the step (zero for uncommanded axes).
    pub action: [f64; 3],
    /// Whether the success tolerances were met after the step.
    pub in_tolerance: bool,
}

/// Metrics of one episode (see the module table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeMetrics {
    /// The episode ended in success.
    pub success: bool,
    /// Why the episode ended.
    pub cause: Cause,
    /// [s]; NaN if not settled at the end.
    pub settle_time: f64,
    /// [s].
    pub move_time: f64,
    /// [°].
    pub peak_swing_deg: f64,
    /// [°].
    pub residual_swing_deg: f64,
    /// [mm].
    pub residual_swing_mm: f64,
    /// [m].
    pub final_pos_error_m: f64,
    /// [m²·s].
    pub ise: f64,
    /// [s].
    pub effort: f64,
    /// Action units.
    pub ctv: f64,
    /// Steps in the episode.
    pub steps: u32,
}

impl EpisodeMetrics {
    /// Metric names in report order (the numeric fields of [`EpisodeMetrics::values`]).
    pub const NAMES: [&'static str; 10] = [
        "success_rate",
        "settle_time",
        "move_time",
        "peak_swing_deg",
        "residual_swing_deg",
        "residual_swing_mm",
        "final_pos_error_m",
        "ise",
        "effort",
        "ctv",
    ];

    /// The metrics in [`EpisodeMetrics::NAMES`] order (`success` as 0 or 1).
    pub fn values(&self) -> [f64; 10] {
        [
            f64::from(u8::from(self.success)),
            self.settle_time,
            self.move_time,
            self.peak_swing_deg,
            self.residual_swing_deg,
            self.residual_swing_mm,
            self.final_pos_error_m,
            self.ise,
            self.effort,
            self.ctv,
        ]
    }
}

/// Accumulates [`EpisodeMetrics`] from [`Sample`]s.
#[derive(Debug, Clone)]
pub struct Recorder {
    dt: f64,
    accel_scale: [f64; 3],
    previous_speeds: [f64; 3],
    previous_action: [f64; 3],
    settled_since: Option<f64>,
    move_time: f64,
    peak: f64,
    ise: f64,
    effort: f64,
    ctv: f64,
    last: Option<Sample>,
    steps: u32,
}

impl Recorder {
    /// A recorder for control period `dt`; `speed_to_accel[i]` converts a
    /// change of relative speed per second into acceleration relative to the
    /// limit (`max_speed / max_accel` of each axis).
    pub fn new(dt: f64, speed_to_accel: [f64; 3]) -> Self {
        Self {
            dt,
            accel_scale: speed_to_accel,
            previous_speeds: [0.0; 3],
            previous_action: [0.0; 3],
            settled_since: None,
            move_time: 0.0,
            peak: 0.0,
            ise: 0.0,
            effort: 0.0,
            ctv: 0.0,
            last: None,
            steps: 0,
        }
    }

    /// Starts from the initial swing angle of the episode.
    pub fn start(&mut self, swing_angle: f64) {
        self.peak = swing_angle;
    }

    /// Adds one control step.
    pub fn record(&mut self, s: &Sample) {
        let dt = self.dt;
        self.steps += 1;
        self.peak = self.peak.max(s.swing_angle);
        self.ise += s.position_error * s.position_error * dt;
        for axis in 0..3 {
            let accel = (s.speeds[axis] - self.previous_speeds[axis]) / dt * self.accel_scale[axis];
            self.effort += accel * accel * dt;
            self.ctv += (s.action[axis] - self.previous_action[axis]).abs();
        }
        self.previous_speeds = s.speeds;
        self.previous_action = s.action;
        if s.speeds.iter().any(|v| v.abs() > AT_REST) {
            self.move_time = s.time;
        }
        self.settled_since = match (s.in_tolerance, self.settled_since) {
            (true, Some(since)) => Some(since),
            (true, None) => Some(s.time - dt),
            (false, _) => None,
        };
        self.last = Some(*s);
    }

    /// The metrics, once the episode ended with `cause`.
    pub fn finish(&self, cause: Cause) -> EpisodeMetrics {
        let last = self.last;
        let residual = last.map_or(f64::NAN, |s| s.swing_amplitude);
        let residual_mm = last.map_or(f64::NAN, |s| s.rope * libm::sin(s.swing_amplitude));
        EpisodeMetrics {
            success: cause == Cause::Success,
            cause,
            settle_time: self.settled_since.unwrap_or(f64::NAN),
            move_time: self.move_time,
            peak_swing_deg: self.peak.to_degrees(),
            residual_swing_deg: residual.to_degrees(),
            residual_swing_mm: residual_mm * 1000.0,
            final_pos_error_m: last.map_or(f64::NAN, |s| s.position_error),
            ise: self.ise,
            effort: self.effort,
            ctv: self.ctv,
            steps: self.steps,
        }
    }
}
