//! Operator profiles: the time-optimal rest-to-rest move of one axis under a
//! speed and an acceleration limit — a trapezoid in speed, or a triangle
//! when the move is too short to reach full speed.

use serde::{Deserialize, Serialize};

/// A rest-to-rest move of one axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Trapezoid {
    /// Signed distance [m or rad].
    pub distance: f64,
    /// Peak speed reached (≤ the limit) [m/s or rad/s].
    pub peak_speed: f64,
    /// Acceleration (and deceleration) [m/s² or rad/s²].
    pub accel: f64,
    /// Duration of the acceleration phase [s].
    pub accel_time: f64,
    /// Duration of the constant-speed phase [s].
    pub cruise_time: f64,
}

impl Trapezoid {
    /// The time-optimal move over `distance` with speed limit `max_speed` and
    /// acceleration limit `max_accel` (both > 0).
    pub fn plan(distance: f64, max_speed: f64, max_accel: f64) -> Self {
        let length = distance.abs();
        let (peak_speed, accel_time, cruise_time) = if length * max_accel >= max_speed * max_speed {
            let ta = max_speed / max_accel;
            (max_speed, ta, length / max_speed - ta)
        } else {
            let ta = (length / max_accel).sqrt();
            (max_accel * ta, ta, 0.0)
        };
        Self { distance, peak_speed, accel: max_accel, accel_time, cruise_time }
    }

    /// Total duration [s].
    pub fn duration(&self) -> f64 {
        2.0 * self.accel_time + self.cruise_time
    }

    /// Distance covered by time `t` (0 before the start, `distance` after
    /// the end).
    pub fn position(&self, t: f64) -> f64 {
        let (ta, tc) = (self.accel_time, self.cruise_time);
        let covered = if t <= 0.0 {
            0.0
        } else if t <= ta {
            0.5 * self.accel * t * t
        } else if t <= ta + tc {
            0.5 * self.accel * ta * ta + self.peak_speed * (t - ta)
        } else if t < 2.0 * ta + tc {
            let left = 2.0 * ta + tc - t;
            self.distance.abs() - 0.5 * self.accel * left * left
        } else {
            self.distance.abs()
        };
        covered * self.distance.signum()
    }

    /// The mean speed over `[t, t + dt]`: the reference that, held over the
    /// interval, moves the axis exactly as far as the profile does.
    pub fn mean_speed(&self, t: f64, dt: f64) -> f64 {
        (self.position(t + dt) - self.position(t)) / dt
    }
}
