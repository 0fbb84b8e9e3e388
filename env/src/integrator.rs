//! Fixed-step RK4 and the guards applied after every substep.
//!
//! The step is fixed (not adaptive) so that every controller sees the same
//! discretisation (DESIGN §2.2). End stops and rope limits are applied after
//! each substep as perfectly inelastic stops of the driven axis; the impulse
//! acts on that axis only, so the generalised momentum of every free
//! coordinate (the swing, and force-driven axes) is conserved through the
//! impact: `M_UU Δq̇_U = −M_UK Δq̇_K`.

use nalgebra::SVector;

use crate::dynamics::{self, BETA, BETA_LIMIT, CraneState, Fault, L, R, Vec5};
use crate::params::{CraneParams, DriveKind};

/// One classical fourth-order Runge–Kutta step of `ẏ = f(y)` with step `h`.
#[inline(always)]
pub fn rk4<const N: usize>(y: &SVector<f64, N>, h: f64, f: impl Fn(&SVector<f64, N>) -> SVector<f64, N>) -> SVector<f64, N> {
    let k1 = f(y);
    let k2 = f(&(y + k1 * (0.5 * h)));
    let k3 = f(&(y + k2 * (0.5 * h)));
    let k4 = f(&(y + k3 * h));
    y + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
}

/// Which stops were hit during a substep.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StopEvents {
    /// The trolley reached an end stop.
    pub trolley: bool,
    /// The rope reached a hoist limit.
    pub hoist: bool,
}

/// Clamps the trolley to its end stops and the rope to its limits, stopping
/// the axis inelastically if it moves outward.
pub fn apply_stops(params: &CraneParams, kinds: [DriveKind; 3], state: &mut CraneState) -> StopEvents {
    let trolley = clamp_axis(params, kinds, state, R, params.trolley_min, params.trolley_max);
    let hoist = clamp_axis(params, kinds, state, L, params.rope_min, params.rope_max);
    StopEvents { trolley, hoist }
}

fn clamp_axis(params: &CraneParams, kinds: [DriveKind; 3], state: &mut CraneState, axis: usize, low: f64, high: f64) -> bool {
    let position = state.q[axis];
    let bound = if position < low {
        low
    } else if position > high {
        high
    } else {
        return false;
    };
    state.q[axis] = bound;
    let rate = state.qd[axis];
    if (bound == low && rate < 0.0) || (bound == high && rate > 0.0) {
        let (mass, _) = dynamics::mass_matrix_and_bias(params, state);
        let mut prescribed = [None; 5];
        for (other, kind) in kinds.iter().enumerate() {
            if *kind == DriveKind::Kinematic {
                prescribed[other] = Some(0.0);
            }
        }
        prescribed[axis] = Some(-rate);
        let jump = dynamics::solve_partitioned(&mass, &Vec5::zeros(), prescribed);
        state.qd += jump;
        state.qd[axis] = 0.0;
    }
    true
}

/// Checks that the state is finite and inside the model's domain.
pub fn check_domain(state: &CraneState) -> Result<(), Fault> {
    if !state.q.iter().chain(state.qd.iter()).all(|v| v.is_finite()) {
        return Err(Fault::NonFinite);
    }
    if state.q[BETA].abs() >= BETA_LIMIT {
        return Err(Fault::SwingDomain);
    }
    Ok(())
}
