//! Control: everything that computes a crane's commands. The [`Controller`]
//! trait the evaluation and the batch drive, and its implementations: the
//! operator's trapezoidal moves ([`operator`], over [`profile`]), unshaped
//! or input-shaped ([`shaper`]), the gain-scheduled LQR ([`lqr`]), the
//! playback of a precomputed table ([`playback`]) and exported policy MLPs
//! ([`policy`]).

pub(crate) mod lqr;
pub(crate) mod operator;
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
}
