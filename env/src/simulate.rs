//! Open-loop simulation with inputs held over each control interval
//! (`docs/model.md`, "Open-loop simulation"): the system-identification and validation entry point,
//! running the same dynamics and integrator as the environment.

use crate::dynamics::{BETA, BETA_LIMIT, CraneState, L, R};
use crate::error::{CraneError, Result, check_finite};
use crate::integrator::advance_mechanics;
use crate::limits::{MAX_DT, MAX_SUBSTEPS, MIN_SUBSTEPS_PER_SWING, check_count, try_vec};
use crate::params::{CraneParams, DriveKind};

/// Default substeps per control interval of `simulate` and of the polar
/// crane presets: at `dt = 0.1 s` one RK4 step keeps the swing error below
/// 1e-4 rad over 120 s (`tests/convergence.rs`; the tower crane needs 2).
pub const DEFAULT_SUBSTEPS: usize = 1;

/// Simulates `inputs.len()` control intervals from `initial` and returns the
/// `inputs.len() + 1` states at the control instants, each
/// `(φ, r, l, α, β, φ̇, ṙ, l̇, α̇, β̇)`.
///
/// `inputs[k] = (slew, trolley, hoist)`: accelerations for kinematic axes,
/// generalised forces for force axes (see [`crate::physics::accelerations`]).
pub fn simulate(
    params: &CraneParams,
    kinds: [DriveKind; 3],
    initial: CraneState,
    inputs: &[[f64; 3]],
    dt: f64,
    substeps: usize,
) -> Result<Vec<[f64; 10]>> {
    let mut simulation = Simulation::new(params, kinds, initial, dt, substeps)?;
    let mut out = try_vec("inputs", inputs.len() + 1)?;
    out.push(initial.to_array());
    simulation.run(inputs, &mut out)?;
    Ok(out)
}

/// An open-loop simulation that can be advanced in pieces (the bindings run
/// long input sequences in chunks and check for Ctrl-C in between).
#[derive(Debug, Clone)]
pub struct Simulation {
    params: CraneParams,
    kinds: [DriveKind; 3],
    state: CraneState,
    dt: f64,
    substeps: usize,
    steps: usize,
}

impl Simulation {
    /// Validates the arguments as [`simulate`] does; starts at `initial`.
    pub fn new(params: &CraneParams, kinds: [DriveKind; 3], initial: CraneState, dt: f64, substeps: usize) -> Result<Self> {
        params.validate()?;
        validate_step(dt, substeps)?;
        validate_resolution(dt, substeps, params.rope_min, params.gravity)?;
        validate_initial(params, &initial)?;
        Ok(Self { params: *params, kinds, state: initial, dt, substeps, steps: 0 })
    }

    /// Simulates `inputs.len()` more control intervals, appending the state
    /// after each to `out`.
    pub fn run(&mut self, inputs: &[[f64; 3]], out: &mut Vec<[f64; 10]>) -> Result<()> {
        check_finite("inputs", inputs.iter().flatten().copied())?;
        out.try_reserve(inputs.len())
            .map_err(|e| CraneError::invalid("inputs", inputs.len(), format!("a length whose states this machine can allocate ({e})")))?;
        for u in inputs {
            advance_mechanics(&self.params, self.kinds, &mut self.state, self.dt, self.substeps, |_| *u)
                .map_err(|fault| CraneError::Simulation { time: self.steps as f64 * self.dt, fault })?;
            self.steps += 1;
            out.push(self.state.to_array());
        }
        Ok(())
    }
}

/// Checks a control period and substep count against [`crate::limits`].
pub(crate) fn validate_step(dt: f64, substeps: usize) -> Result<()> {
    if !(dt > 0.0 && dt <= MAX_DT) {
        return Err(CraneError::invalid(
            "dt",
            dt,
            format!("a control period in (0, {MAX_DT}] s (limits::MAX_DT: longer periods do not resolve the swing and drive dynamics)"),
        ));
    }
    check_count("substeps", substeps, 1, MAX_SUBSTEPS, "an integer number of RK4 substeps")
}

/// Checks that the RK4 substep resolves the swing of the shortest rope
/// `rope_min` at gravity `gravity` ([`MIN_SUBSTEPS_PER_SWING`] substeps per
/// period); the error blames `dt`, the value to change.
pub(crate) fn validate_resolution(dt: f64, substeps: usize, rope_min: f64, gravity: f64) -> Result<()> {
    let period = 2.0 * std::f64::consts::PI * (rope_min / gravity).sqrt();
    let longest = period / MIN_SUBSTEPS_PER_SWING * substeps as f64;
    if dt > longest {
        return Err(CraneError::invalid(
            "dt",
            dt,
            format!(
                "a control period <= {longest:.4} s at {substeps} substep(s): RK4 needs {MIN_SUBSTEPS_PER_SWING} substeps per swing period \
                 ({period:.3} s at rope_min = {rope_min} m); raise substeps or lower dt"
            ),
        ));
    }
    Ok(())
}

/// Checks that an initial state is finite, within the travel and rope limits
/// and inside the model's domain.
pub(crate) fn validate_initial(params: &CraneParams, state: &CraneState) -> Result<()> {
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
