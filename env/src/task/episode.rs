//! What is fixed for an episode: the crane drawn for it, its drive gains and
//! its target. The env samples it ([`crate::env`]), the task scores against
//! it ([`crate::task`]) and the controllers plan from it.

use serde::{Deserialize, Serialize};

use crate::model::drive::DriveGains;
use crate::model::dynamics::{CraneState, L};
use crate::model::params::CraneParams;

/// The target of an episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Target {
    /// Slew angle φ* [rad].
    pub slew: f64,
    /// Trolley radius r* [m].
    pub trolley: f64,
    /// Rope length l* [m].
    pub rope: f64,
}

/// Everything fixed for the duration of an episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// The crane parameters drawn for this episode.
    pub params: CraneParams,
    /// PI gains designed for this episode's payload.
    pub gains: DriveGains,
    /// The target.
    pub target: Target,
    /// Relative error `e` of the rope length the controllers are told,
    /// `l̂ = l (1 + e)` (`task.rope_estimate_error`).
    pub rope_estimate_error: f64,
}

impl Episode {
    /// The rope length the controllers are told, `l̂ = l (1 + e)` [m]
    /// (`docs/task.md`, "The rope length the controllers are told").
    #[inline]
    pub fn estimated_rope(&self, crane: &CraneState) -> f64 {
        crane.q[L] * (1.0 + self.rope_estimate_error)
    }
}
