//! Explicit limits on sizes and work that callers choose, each with its
//! reason. They are checked before anything is allocated or started, so an
//! oversized request is an error naming the argument, never an abort
//! ("memory allocation failed"), a thread storm or a step that runs for
//! hours.

use crate::error::{CraneError, Result};

/// Most environments in one batch or server session: 2^20, about 1 GB of
/// env state and step buffers, already far beyond what one process steps
/// usefully (4096 envs saturate both cores of the reference machine).
pub const MAX_ENVS: usize = 1 << 20;

/// Most scenarios of one evaluation (the same memory as [`MAX_ENVS`]).
pub const MAX_EPISODES: usize = 1 << 20;

/// Most threads stepping one batch or evaluation: more threads than cores
/// only add switching, and a batch never uses more than one per
/// [`crate::batch::MIN_ENVS_PER_THREAD`] envs.
pub const MAX_THREADS: usize = 1024;

/// Most RK4 substeps per control period: at the default `dt = 0.1 s` this is
/// a 0.1 ms substep, 1000 times finer than the drives' 0.5 s time constant;
/// finer substeps add rounding and run time, not accuracy (the swing error
/// is already 3.6e-5 rad at one substep, `env/tests/suite/convergence.rs`).
pub const MAX_SUBSTEPS: usize = 1000;

/// Longest control period [s]: beyond 1 s a held action spans more than a
/// third of the shortest default swing period (2.8 s at the 2 m rope) and
/// two drive time constants (0.5 s), so the step no longer resolves the
/// dynamics the agent is meant to control.
pub const MAX_DT: f64 = 1.0;

/// Fewest RK4 substeps per period of the fastest swing (the pendulum's at
/// the shortest rope; the hook block's fast swing at the step's rope). At
/// 10, RK4 loses 7e-3 rad of phase and 0.4 % of amplitude per period of
/// that swing (`arg R(iθ) − θ` and `1 − |R(iθ)|` of its stability function
/// `R` over a period, `θ = 2π/10`), growing as `θ⁴` and `θ⁵` below: finite
/// but wrong states. On the presets' full-speed moves, with and without a
/// hook block, the swing the task reads stays within 1e-4 rad of a
/// converged solution (`env/tests/suite/convergence.rs`).
pub const MIN_SUBSTEPS_PER_SWING: f64 = 10.0;

/// Most control steps of one episode (`task.time_limit / sim.dt`): 10^7
/// steps are 11.6 days of crane time at 10 Hz, and the step counter is 32
/// bits.
pub const MAX_EPISODE_STEPS: f64 = 1.0e7;

/// The longest horizon the planners plan and the MPC predicts its
/// reference over [control periods]: 400 s at the default 0.1 s. An LP
/// grows with its horizon (about five rows a period), so a longer one would
/// take seconds a plan; a scenario that needs more is a horizon-cap failure.
pub const MAX_PLAN_PERIODS: usize = 4000;

/// The longest part of the hold the planners impose the success set over
/// [control periods]: 20 s at 0.1 s. Once the drive has come to rest (within
/// about `2τ` of the last reference) the set is invariant under the free
/// swing, so a longer hold adds no condition.
pub const MAX_PLAN_HOLD: usize = 200;

/// Most scenarios of a plan pool (`task.residual.plan_pool`): 65 536
/// plans of about 20 ms each are 20 minutes of planning and a few hundred
/// MB of tables, more than any training here draws distinct scenarios.
pub const MAX_PLAN_POOL: usize = 1 << 16;

/// Most rows kept by the traces of one evaluation: 2^24 rows of 11 `f64`,
/// 1.5 GB (the default keeps one trace of at most 600 rows).
pub const MAX_TRACE_ROWS: usize = 1 << 24;

/// Checks an integer argument against `[min, max]`.
pub fn check_count(name: &str, value: usize, min: usize, max: usize, what: &str) -> Result<()> {
    if (min..=max).contains(&value) { Ok(()) } else { Err(CraneError::invalid(name, value, format!("{what} in [{min}, {max}]"))) }
}

/// A vector of `len` copies of `value`, or an error naming `what` if the
/// allocation fails (instead of aborting the process).
pub fn try_filled<T: Clone>(what: &str, len: usize, value: T) -> Result<Vec<T>> {
    let mut out = try_vec(what, len)?;
    out.resize(len, value);
    Ok(out)
}

/// An empty vector with room for `len` elements, or an error naming `what`.
pub fn try_vec<T>(what: &str, len: usize) -> Result<Vec<T>> {
    let mut out = Vec::new();
    out.try_reserve_exact(len).map_err(|e| {
        CraneError::invalid(what, len, format!("a size this machine can allocate ({} bytes: {e})", len.saturating_mul(size_of::<T>())))
    })?;
    Ok(out)
}

/// Checks a control period against [`MAX_DT`] and a substep count against
/// [`MAX_SUBSTEPS`].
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
    check_resolves(dt, substeps, period, "raise substeps or lower dt", || {
        format!("swing period ({period:.3} s at rope_min = {rope_min} m)")
    })
}

/// Checks that `substeps` RK4 substeps per control period `dt` resolve a
/// motion of period `period` [s] ([`MIN_SUBSTEPS_PER_SWING`] substeps per
/// period); `motion()` names it and its period in the error, which blames
/// `dt` and ends with `remedy`. Shared by the single pendulum's swing and
/// the hook model's fast mode.
pub(crate) fn check_resolves(dt: f64, substeps: usize, period: f64, remedy: &str, motion: impl FnOnce() -> String) -> Result<()> {
    let longest = period / MIN_SUBSTEPS_PER_SWING * substeps as f64;
    if dt > longest {
        return Err(CraneError::invalid(
            "dt",
            dt,
            format!(
                "a control period <= {longest:.4} s at {substeps} substep(s): RK4 needs {MIN_SUBSTEPS_PER_SWING} substeps per {}; {remedy}",
                motion()
            ),
        ));
    }
    Ok(())
}
