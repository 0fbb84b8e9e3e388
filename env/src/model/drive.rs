//! Speed-reference drives (`docs/model.md`, "Drives").
//!
//! Both kinds start with the same reference shaping: the commanded speed is
//! approached along a first-order lag of time constant `τ`, with the rate
//! limited to `max_accel` (a drive's ramp-function generator).
//!
//! - **Kinematic**: the axis speed itself follows that law; the resulting
//!   acceleration is the axis input of [`crate::model::dynamics::accelerations`].
//! - **Force**: the shaped reference is a *setpoint* `w` tracked by a PI speed
//!   loop, `u = kp (w − v) + z`, whose output saturates at `max_force`; the
//!   integrator `z` uses back-calculation anti-windup,
//!   `ż = ki (w − v) + (F − u) / T_t` with tracking time `T_t = kp / ki`
//!   (Åström & Hägglund, *Advanced PID Control*, §3.5). The gains place both
//!   closed-loop poles at `−bandwidth` for the axis' rigid inertia
//!   `m_eff`: `kp = 2 ω m_eff`, `ki = ω² m_eff`, since the loop
//!   `m_eff s² + kp s + ki = 0` is then `(s + ω)²`.
//!
//! Drive states are integrated with the mechanics in the same RK4 step.

use serde::{Deserialize, Serialize};

use crate::config::ActionMode;
use crate::model::params::{Axis, CraneParams, DriveKind, DriveParams, DriveSet};

/// PI gains of the three axes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct DriveGains {
    /// Proportional gains [N·s/m or N·m·s/rad].
    pub kp: [f64; 3],
    /// Integral gains [N/m or N·m/rad].
    pub ki: [f64; 3],
}

impl DriveGains {
    /// Gains for the rigid inertia of each axis with the payload attached, at
    /// trolley radius `radius`: slew `J + (m1 + m2) r²`, trolley `m1 + m2`,
    /// hoist `m2 + m_h`, with `m2` the suspended mass (payload and hook block).
    pub fn design(drives: &DriveSet, params: &CraneParams, radius: f64) -> Self {
        let m2 = params.suspended_mass();
        let m12 = params.trolley_mass + m2;
        let inertia = [params.bridge_inertia + m12 * radius * radius, m12, m2 + params.hoist_mass];
        let mut gains = Self::default();
        for axis in Axis::ALL {
            let (w, i) = (drives[axis].bandwidth, axis.index());
            gains.kp[i] = 2.0 * w * inertia[i];
            gains.ki[i] = w * w * inertia[i];
        }
        gains
    }
}

/// Internal states of the drives.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct DriveState {
    /// Shaped speed setpoint `w` of each force drive [m/s or rad/s].
    pub setpoint: [f64; 3],
    /// PI integrator `z` of each force drive [N or N·m].
    pub integral: [f64; 3],
}

impl DriveState {
    /// Drives at rest, with the hoist integrator preloaded to the force that
    /// holds the payload and the hook block (`Q_l = −m2 g`), as a drive does
    /// when it releases its brake under load.
    pub fn at_rest(params: &CraneParams) -> Self {
        Self { setpoint: [0.0; 3], integral: [0.0, 0.0, -params.suspended_mass() * params.gravity] }
    }
}

/// The rate at which a shaped speed `x` moves towards the command.
///
/// `Speed`: `clamp((v_ref − x) / τ, ±max_accel)` with `command = v_ref`
/// already limited to `±max_speed`. `Acceleration`: the command is an
/// acceleration in `±max_accel`, limited so that `x` approaches `±max_speed`
/// along the same first-order lag instead of crossing it. `rate` is
/// `1 / τ`, which the callers keep out of the RK4 stages (the kinematic
/// step computes it once per step): a product with it costs far less than
/// a division in every stage.
#[inline]
pub(crate) fn shaped_rate(drive: &DriveParams, rate: f64, mode: ActionMode, command: f64, x: f64) -> f64 {
    match mode {
        ActionMode::Speed | ActionMode::Residual => ((command - x) * rate).clamp(-drive.max_accel, drive.max_accel),
        ActionMode::Acceleration => command.clamp((-drive.max_speed - x) * rate, (drive.max_speed - x) * rate),
    }
}

/// Axis input and drive-state rates for one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct AxisOutput {
    /// Acceleration (kinematic) or generalised force (force) on the axis.
    pub input: f64,
    /// `ẇ`.
    pub setpoint_rate: f64,
    /// `ż`.
    pub integral_rate: f64,
}

/// Evaluates the drive of axis `axis` at axis speed `speed`. Always
/// inlined into the integrator's stage, which calls it for each axis, so
/// that the lag's reciprocal is hoisted out of the stages.
#[inline(always)]
pub(crate) fn axis_output(
    drive: &DriveParams,
    mode: ActionMode,
    gains: &DriveGains,
    axis: Axis,
    command: f64,
    speed: f64,
    state: &DriveState,
) -> AxisOutput {
    let rate = drive.time_constant.recip();
    match drive.kind {
        DriveKind::Kinematic => {
            AxisOutput { input: shaped_rate(drive, rate, mode, command, speed), setpoint_rate: 0.0, integral_rate: 0.0 }
        }
        DriveKind::Force => {
            let i = axis.index();
            let (kp, ki) = (gains.kp[i], gains.ki[i]);
            let setpoint = state.setpoint[i];
            let error = setpoint - speed;
            let demand = kp * error + state.integral[i];
            let force = demand.clamp(-drive.max_force, drive.max_force);
            AxisOutput {
                input: force,
                setpoint_rate: shaped_rate(drive, rate, mode, command, setpoint),
                integral_rate: ki * error + (force - demand) * (ki / kp),
            }
        }
    }
}
