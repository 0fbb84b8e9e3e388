//! What one control step advances ([`EnvState`]), apart from the
//! per-episode constants of [`crate::task::episode::Episode`]: the step is a
//! function of `(config, episode, state, action)` alone
//! ([`crate::env::step`]).

use serde::{Deserialize, Serialize};

use crate::control::operator::Operator;
use crate::control::plan::base::PlanBase;
use crate::model::drive::DriveState;
use crate::model::dynamics::hook::Rigging;
use crate::model::dynamics::{CraneState, KnownTrig};

/// Everything a step advances.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvState {
    /// Mechanical state; with rigging (`crane.rigging_length > 0`) its swing
    /// angles are the hook's.
    pub crane: CraneState,
    /// The payload's swing below the hook (`docs/model.md`, "Hook block and
    /// rigging"); `None` without rigging.
    pub rigging: Option<Rigging>,
    /// Drive states.
    pub drives: DriveState,
    /// Time since the episode started [s].
    pub time: f64,
    /// Steps taken in this episode.
    pub steps: u32,
    /// The action applied at the last step (after delay), per axis; zero for
    /// uncommanded axes.
    pub previous_action: [f64; 3],
    /// Actions waiting out the configured delay, oldest first.
    pub delayed: Vec<[f64; 3]>,
    /// Time the success tolerances have been held [s].
    pub hold: f64,
    /// Sum of rewards so far.
    pub episode_return: f64,
    /// Largest swing angle `max(|α|, |β|)` so far [rad].
    pub peak_swing: f64,
    /// Target minus payload in bridge components `(e_r, e_t)` [m], as of the
    /// last step (computed once for reward and observation).
    pub payload_error: (f64, f64),
    /// The low-passed fine payload errors `tanh(ê / fine_scale)` of the
    /// observation (`task.error_filter`; zero when it is off).
    #[serde(default)]
    pub error_filter: [f64; 2],
    /// The shaped operator whose command a residual action corrects
    /// (`action_mode = "residual"`; `None` otherwise). Boxed: only residual
    /// episodes have one, and held inline its 272 bytes were a fifth of
    /// every env of a batch, residual or not.
    pub operator: Option<Box<Operator>>,
    /// The plan a residual action corrects (`task.residual.base` a plan and
    /// the scenario planned; `None` otherwise, the operator then the base).
    #[serde(default)]
    pub plan: Option<Box<PlanBase>>,
    /// The swing trigonometry of `crane` as the last step scored it, for
    /// the next step's first RK4 stage (not serialised: a restored state
    /// computes its own).
    #[serde(skip)]
    pub(crate) trig: KnownTrig,
}
