//! Control: everything that computes a crane's commands. The [`Controller`]
//! trait the evaluation and the batch drive, and its implementations: the
//! operator's trapezoidal moves ([`operator`], over [`profile`]), unshaped
//! or input-shaped ([`shaper`]), the gain-scheduled LQR ([`lqr`]), the
//! playback of a precomputed table ([`playback`]) and exported policy MLPs
//! ([`policy`]).

pub(crate) mod lqr;
pub(crate) mod mpc;
pub(crate) mod operator;
pub(crate) mod plan;
pub(crate) mod playback;
pub(crate) mod policy;
pub(crate) mod profile;
pub(crate) mod shaper;

use crate::env::CraneEnv;

pub use lqr::{Lqr, LqrGains};
pub use policy::PolicyController;

/// Produces an action from an environment's state and observation.
pub trait Controller: Send {
    /// Called when `env` starts an episode.
    fn reset(&mut self, env: &CraneEnv);
    /// Writes the action for the current step into `action` (length: the
    /// env's action size).
    fn act(&mut self, env: &CraneEnv, observation: &[f32], action: &mut [f32]);
    /// What the controller reports of its last episode (planners and MPC);
    /// `None` for the others.
    fn report(&self) -> Option<ControllerReport> {
        None
    }
}

/// Statistics of a planner or MPC's episode, for the evaluation's report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerReport {
    /// The plan's horizon [control periods] (0 without a plan).
    pub horizon: u32,
    /// The plan's linear settle time [s] (NaN without a plan).
    pub bound: f64,
    /// LPs or QPs solved.
    pub solves: u32,
    /// Wall time planning when the episode started [s].
    pub seconds: f64,
    /// Wall time deciding, summed over the episode's decisions (the MPC) [s].
    pub decision_seconds: f64,
    /// The slowest decision's wall time [s].
    pub slowest_decision: f64,
    /// Why the controller fell back (the plan's failure, or an MPC's solve).
    pub fallback: Option<&'static str>,
    /// Decisions that fell back.
    pub fallbacks: u32,
    /// Decisions taken.
    pub decisions: u32,
}

impl Default for ControllerReport {
    fn default() -> Self {
        Self {
            horizon: 0,
            bound: f64::NAN,
            solves: 0,
            seconds: 0.0,
            decision_seconds: 0.0,
            slowest_decision: 0.0,
            fallback: None,
            fallbacks: 0,
            decisions: 0,
        }
    }
}
