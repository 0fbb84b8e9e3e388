//! Fixed-step RK4 and the guards applied after every substep.
//!
//! The step is fixed (not adaptive) so that every controller sees the same
//! discretisation (`docs/model.md`, "Integration and guards"). End stops and rope limits are applied after
//! each substep as perfectly inelastic stops of the driven axis; the impulse
//! acts on that axis only, so the generalised momentum of every free
//! coordinate (the swing, and force-driven axes) is conserved through the
//! impact: `M_UU Δq̇_U = −M_UK Δq̇_K`.

use nalgebra::SVector;

use crate::dynamics::{self, BETA, BETA_LIMIT, CraneState, L, R, Vec5};
use crate::error::Fault;
use crate::params::{CraneParams, DriveKind};

/// One classical fourth-order Runge–Kutta step of `ẏ = f(y)` with step `h`.
#[inline(always)]
pub(crate) fn rk4<const N: usize>(y: &SVector<f64, N>, h: f64, f: impl Fn(&SVector<f64, N>) -> SVector<f64, N>) -> SVector<f64, N> {
    let k1 = f(y);
    let k2 = f(&(y + k1 * (0.5 * h)));
    let k3 = f(&(y + k2 * (0.5 * h)));
    let k4 = f(&(y + k3 * h));
    y + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
}

/// Integrates one control period `dt` in `substeps` RK4 substeps of
/// `ẏ = rates(y)` and applies the stops and the domain check after each
/// substep: the one substep loop of the open-loop simulation, the kinematic
/// env step and the closed loop of force drives.
///
/// `y` holds the mechanical state `(q, q̇)` in its first 10 entries; any
/// entries after them (drive states) are integrated alongside and left to
/// `rates`. Returns the stops hit in any substep; on a fault `y` holds the
/// substep that left the domain.
#[inline]
pub(crate) fn advance<const N: usize>(
    params: &CraneParams,
    kinds: [DriveKind; 3],
    y: &mut SVector<f64, N>,
    dt: f64,
    substeps: usize,
    rates: impl Fn(&SVector<f64, N>) -> SVector<f64, N>,
) -> Result<StopEvents, Fault> {
    let h = dt / substeps as f64;
    let mut events = StopEvents::default();
    for _ in 0..substeps {
        *y = rk4(y, h, &rates);
        let mut crane = mechanics(y);
        let stops = apply_stops(params, kinds, &mut crane);
        set_mechanics(y, &crane);
        events.trolley |= stops.trolley;
        events.hoist |= stops.hoist;
        check_domain(&crane)?;
    }
    Ok(events)
}

/// [`advance`] of the mechanics alone, under axis inputs that may depend on
/// the state (a kinematic drive's acceleration depends on the axis speed).
#[inline]
pub(crate) fn advance_mechanics(
    params: &CraneParams,
    kinds: [DriveKind; 3],
    state: &mut CraneState,
    dt: f64,
    substeps: usize,
    inputs: impl Fn(&CraneState) -> [f64; 3],
) -> Result<StopEvents, Fault> {
    let mut y = SVector::<f64, 10>::zeros();
    set_mechanics(&mut y, state);
    let stepped = advance(params, kinds, &mut y, dt, substeps, |y| {
        let s = mechanics(y);
        let qdd = dynamics::accelerations(params, kinds, &s, inputs(&s));
        let mut rates = SVector::<f64, 10>::zeros();
        set_mechanics(&mut rates, &CraneState { q: s.qd, qd: qdd });
        rates
    });
    *state = mechanics(&y);
    stepped
}

/// The mechanical state `(q, q̇)` in the first 10 entries of `y`.
#[inline(always)]
pub(crate) fn mechanics<const N: usize>(y: &SVector<f64, N>) -> CraneState {
    CraneState { q: y.fixed_rows::<5>(0).into_owned(), qd: y.fixed_rows::<5>(5).into_owned() }
}

/// Writes `crane` into the first 10 entries of `y`.
#[inline(always)]
pub(crate) fn set_mechanics<const N: usize>(y: &mut SVector<f64, N>, crane: &CraneState) {
    y.fixed_rows_mut::<5>(0).copy_from(&crane.q);
    y.fixed_rows_mut::<5>(5).copy_from(&crane.qd);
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
pub(crate) fn check_domain(state: &CraneState) -> Result<(), Fault> {
    if !state.q.iter().chain(state.qd.iter()).all(|v| v.is_finite()) {
        return Err(Fault::NonFinite);
    }
    if state.q[BETA].abs() >= BETA_LIMIT {
        return Err(Fault::SwingDomain);
    }
    Ok(())
}
