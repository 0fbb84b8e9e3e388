//! Open-loop simulation with inputs held over each control interval
//! (DESIGN §2.4): the system-identification and validation entry point,
//! running the same dynamics and integrator as the environment.

use nalgebra::SVector;

use crate::dynamics::{self, BETA, BETA_LIMIT, CraneState, L, R};
use crate::error::{CraneError, Result, check_finite};
use crate::integrator::{StopEvents, apply_stops, check_domain, rk4};
use crate::params::{CraneParams, DriveKind};

/// Default substeps per control interval of `simulate` and of the polar
/// crane presets: at `dt = 0.1 s` one RK4 step keeps the swing error below
/// 1e-4 rad over 120 s (`tests/convergence.rs`; the tower crane needs 2).
pub const DEFAULT_SUBSTEPS: usize = 1;

/// Integrates one control interval `dt` in `substeps` RK4 substeps with the
/// axis inputs `u` held, applying stops and domain checks after each substep.
pub fn advance(
    params: &CraneParams,
    kinds: [DriveKind; 3],
    state: &mut CraneState,
    u: [f64; 3],
    dt: f64,
    substeps: usize,
) -> std::result::Result<StopEvents, dynamics::Fault> {
    advance_with(params, kinds, state, dt, substeps, |_| u)
}

/// [`advance`] with axis inputs that depend on the state (a kinematic
/// drive's acceleration depends on the axis speed). Returns the stops hit in
/// any substep.
#[inline]
pub fn advance_with(
    params: &CraneParams,
    kinds: [DriveKind; 3],
    state: &mut CraneState,
    dt: f64,
    substeps: usize,
    inputs: impl Fn(&CraneState) -> [f64; 3],
) -> std::result::Result<StopEvents, dynamics::Fault> {
    let h = dt / substeps as f64;
    let mut events = StopEvents::default();
    for _ in 0..substeps {
        let y = pack(state);
        let next = rk4(&y, h, |y| {
            let s = unpack(y);
            let qdd = dynamics::accelerations(params, kinds, &s, inputs(&s));
            pack(&CraneState { q: s.qd, qd: qdd })
        });
        *state = unpack(&next);
        let stops = apply_stops(params, kinds, state);
        events.trolley |= stops.trolley;
        events.hoist |= stops.hoist;
        check_domain(state)?;
    }
    Ok(events)
}

#[inline(always)]
fn pack(state: &CraneState) -> SVector<f64, 10> {
    let (q, qd) = (&state.q, &state.qd);
    SVector::<f64, 10>::from([q[0], q[1], q[2], q[3], q[4], qd[0], qd[1], qd[2], qd[3], qd[4]])
}

#[inline(always)]
fn unpack(y: &SVector<f64, 10>) -> CraneState {
    CraneState { q: y.fixed_rows::<5>(0).into_owned(), qd: y.fixed_rows::<5>(5).into_owned() }
}

/// Simulates `inputs.len()` control intervals from `initial` and returns the
/// `inputs.len() + 1` states at the control instants, each
/// `(φ, r, l, α, β, φ̇, ṙ, l̇, α̇, β̇)`.
///
/// `inputs[k] = (slew, trolley, hoist)`: accelerations for kinematic axes,
/// generalised forces for force axes (see [`dynamics::accelerations`]).
pub fn simulate(
    params: &CraneParams,
    kinds: [DriveKind; 3],
    initial: CraneState,
    inputs: &[[f64; 3]],
    dt: f64,
    substeps: usize,
) -> Result<Vec<[f64; 10]>> {
    params.validate()?;
    validate_step(dt, substeps)?;
    validate_initial(params, &initial)?;
    check_finite("inputs", inputs.iter().flatten().copied())?;

    let mut state = initial;
    let mut out = Vec::with_capacity(inputs.len() + 1);
    out.push(state.to_array());
    for (k, u) in inputs.iter().enumerate() {
        advance(params, kinds, &mut state, *u, dt, substeps)
            .map_err(|fault| CraneError::Simulation { time: k as f64 * dt, fault })?;
        out.push(state.to_array());
    }
    Ok(out)
}

/// Checks a control period and substep count.
pub fn validate_step(dt: f64, substeps: usize) -> Result<()> {
    if !(dt > 0.0 && dt.is_finite()) {
        return Err(CraneError::invalid("dt", dt, "a finite time step > 0 s"));
    }
    if substeps == 0 {
        return Err(CraneError::invalid("substeps", substeps, "an integer >= 1"));
    }
    Ok(())
}

/// Checks that an initial state is finite, within the travel and rope limits
/// and inside the model's domain.
pub fn validate_initial(params: &CraneParams, state: &CraneState) -> Result<()> {
    check_finite("q0", state.q.iter().copied())?;
    check_finite("qd0", state.qd.iter().copied())?;
    let (r, l, beta) = (state.q[R], state.q[L], state.q[BETA]);
    if !(params.trolley_min..=params.trolley_max).contains(&r) {
        return Err(CraneError::invalid(
            "q0[1] (trolley radius r)",
            r,
            format!("a radius within [trolley_min, trolley_max] = [{}, {}] m", params.trolley_min, params.trolley_max),
        ));
    }
    if !(params.rope_min..=params.rope_max).contains(&l) {
        return Err(CraneError::invalid(
            "q0[2] (rope length l)",
            l,
            format!("a length within [rope_min, rope_max] = [{}, {}] m", params.rope_min, params.rope_max),
        ));
    }
    if beta.abs() >= BETA_LIMIT {
        return Err(CraneError::invalid("q0[4] (tangential swing beta)", beta, format!("|beta| < {BETA_LIMIT} rad")));
    }
    Ok(())
}
