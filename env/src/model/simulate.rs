//! Open-loop simulation with inputs held over each control interval
//! (`docs/model.md`, "Open-loop simulation"): the system-identification and validation entry point,
//! running the same dynamics and integrator as the environment.

use crate::error::{CraneError, Result, check_finite};
use crate::limits::{try_vec, validate_resolution, validate_step};
use crate::model::dynamics::hook::{BETA2, HookState};
use crate::model::dynamics::{BETA, BETA_LIMIT, CraneState, L, R};
use crate::model::integrator::{Advance, Mechanics, advance_mechanics};
use crate::model::params::{CraneParams, DriveKind};

/// Simulates `inputs.len()` control intervals from `initial` and returns the
/// `inputs.len() + 1` states at the control instants: each
/// `(φ, r, l, α, β, φ̇, ṙ, l̇, α̇, β̇)` from a [`CraneState`] (the single
/// pendulum, `rigging_length = 0`), or the 14 numbers
/// `(φ, r, l, α1, β1, α2, β2, φ̇, …, β̇2)` from a [`HookState`] (the hook
/// model, `rigging_length > 0`). The state type must match the parameters.
///
/// `inputs[k] = (slew, trolley, hoist)`: accelerations for kinematic axes,
/// generalised forces for force axes (see [`crate::physics::accelerations`]).
pub fn simulate<M: Initial>(
    params: &CraneParams,
    kinds: [DriveKind; 3],
    initial: M,
    inputs: &[[f64; 3]],
    dt: f64,
    substeps: usize,
) -> Result<Vec<M::Row>> {
    let mut simulation = Simulation::new(params, kinds, initial, dt, substeps)?;
    let mut out = try_vec("inputs", inputs.len() + 1)?;
    out.push(initial.row());
    simulation.run(inputs, &mut out)?;
    Ok(out)
}

/// An open-loop simulation that can be advanced in pieces (the bindings run
/// long input sequences in chunks and check for Ctrl-C in between).
#[derive(Debug, Clone)]
pub struct Simulation<M: Initial = CraneState> {
    params: CraneParams,
    kinds: [DriveKind; 3],
    state: M,
    dt: f64,
    substeps: usize,
    steps: usize,
}

impl<M: Initial> Simulation<M> {
    /// Validates the arguments as [`simulate`] does; starts at `initial`.
    pub fn new(params: &CraneParams, kinds: [DriveKind; 3], initial: M, dt: f64, substeps: usize) -> Result<Self> {
        params.validate()?;
        validate_step(dt, substeps)?;
        validate_resolution(dt, substeps, params.rope_min, params.gravity)?;
        params.validate_hook_resolution(dt)?;
        initial.validate(params)?;
        Ok(Self { params: *params, kinds, state: initial, dt, substeps, steps: 0 })
    }

    /// Simulates `inputs.len()` more control intervals, appending the state
    /// after each to `out`.
    pub fn run(&mut self, inputs: &[[f64; 3]], out: &mut Vec<M::Row>) -> Result<()> {
        check_finite("inputs", inputs.iter().flatten().copied())?;
        out.try_reserve(inputs.len())
            .map_err(|e| CraneError::invalid("inputs", inputs.len(), format!("a length whose states this machine can allocate ({e})")))?;
        for u in inputs {
            advance_mechanics(&self.params, self.kinds, &mut self.state, (self.dt, self.substeps), None, |_| *u, |_, _| None)
                .map_err(|fault| CraneError::Simulation { time: self.steps as f64 * self.dt, fault })?;
            self.steps += 1;
            out.push(self.state.row());
        }
        Ok(())
    }
}

/// An initial state of [`simulate`]: a [`CraneState`] or a [`HookState`],
/// checked against the parameters (the state type must match
/// `rigging_length`).
#[allow(private_bounds)] // sealed: the integration loops stay in the crate
pub trait Initial: Mechanics + Advance {
    /// Checks that the state is finite, within the travel and rope limits,
    /// inside the model's domain, and of the model `params` describe.
    fn validate(&self, params: &CraneParams) -> Result<()>;
}

impl Initial for CraneState {
    fn validate(&self, params: &CraneParams) -> Result<()> {
        if params.has_rigging() {
            return Err(CraneError::invalid(
                "q0",
                "the 5 coordinates (phi, r, l, alpha, beta)",
                format!(
                    "the 7 coordinates (phi, r, l, alpha1, beta1, alpha2, beta2) of the hook model (crane.rigging_length = {} m > 0)",
                    params.rigging_length
                ),
            ));
        }
        validate_initial(params, self)
    }
}

impl Initial for HookState {
    fn validate(&self, params: &CraneParams) -> Result<()> {
        if !params.has_rigging() {
            return Err(CraneError::invalid(
                "q0",
                "the 7 coordinates of the hook model",
                "the 5 coordinates (phi, r, l, alpha, beta) of the single pendulum (crane.rigging_length = 0)",
            ));
        }
        let (crane, rigging) = self.split();
        validate_initial(params, &crane)?;
        check_finite("q0", rigging.angles.iter().copied())?;
        check_finite("qd0", rigging.rates.iter().copied())?;
        if self.q[BETA2].abs() >= BETA_LIMIT {
            return Err(CraneError::invalid(
                "q0[6] (payload's tangential swing beta2)",
                self.q[BETA2],
                format!("|beta2| < {BETA_LIMIT} rad"),
            ));
        }
        Ok(())
    }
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
