//! A plan as the base command of a residual env (`task.residual.base`,
//! `docs/task.md`, "Plan bases"): the minimum-time table played one row a
//! control period, as the `time_optimal` controller plays it, and what the
//! agent observes of it: the time left of the planned horizon and the
//! crane's departure from the trajectory the plan predicts.

use serde::{Deserialize, Serialize};

use crate::config::{EnvConfig, ResidualBase};
use crate::model::dynamics::{ALPHA, BETA, PHI, R, wrap_angle};
use crate::task::episode::Episode;
use crate::task::state::EnvState;
use crate::task::{bounded, fine_tanh};

use super::{PlanKind, plan_with_path};

/// Names of the observation entries of a plan base.
pub(crate) const PLAN_NAMES: [&str; 5] =
    ["plan_time_left", "plan_position_error_slew", "plan_position_error_trolley", "plan_swing_error_slew", "plan_swing_error_trolley"];

/// A scenario's plan under a residual agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanBase {
    /// Speed references, two per period (slew, trolley), fractions of `max_speed`.
    table: Vec<f32>,
    /// The planned `[x_slew, θ_slew, x_trolley, θ_trolley]` at the start and
    /// after every period of the table and the hold.
    path: Vec<[f32; 4]>,
    /// Periods until the plan's linear model is in the success set.
    horizon: u32,
    /// The slew's arc radius [m] and the positions' origins (slew angle
    /// [rad], trolley radius [m]).
    arc: f64,
    origin: [f64; 2],
    /// Rows played.
    row: u32,
}

impl PlanBase {
    /// The plan of a residual config's base for the episode starting in
    /// `state`; `None` for the operator base or where the scenario has no
    /// plan (the operator then stands in).
    pub(crate) fn start(config: &EnvConfig, episode: &Episode, state: &EnvState) -> Option<Self> {
        let kind = match config.task.residual.base {
            ResidualBase::Operator => return None,
            ResidualBase::TimeOptimal => PlanKind::Nominal,
            ResidualBase::TimeOptimalRobust => PlanKind::Robust,
        };
        let (plan, path) = plan_with_path(config, episode, state, kind).ok()?;
        Some(Self {
            table: plan.table,
            path: path.points,
            horizon: u32::try_from(plan.horizon).unwrap_or(u32::MAX),
            arc: path.arc,
            origin: path.start,
            row: 0,
        })
    }

    /// Writes the next period's speed references (slew, trolley) into
    /// `action`; zero once the table has ended.
    pub(crate) fn command(&mut self, action: &mut [f32]) {
        let start = 2 * self.row as usize;
        match self.table.get(start..start + 2) {
            Some(row) => action[..2].copy_from_slice(row),
            None => action[..2].fill(0.0),
        }
        self.row = self.row.saturating_add(1);
    }

    /// The observation entries ([`PLAN_NAMES`]): the planned horizon's time
    /// left over the time limit, then the planned minus the measured
    /// position along each axis, `tanh(·/fine_scale)`, and swing `θ1`,
    /// `/ swing_limit`.
    pub(crate) fn observe(&self, config: &EnvConfig, state: &EnvState, out: &mut [f32]) {
        let t = &config.task;
        let left = (f64::from(self.horizon) - f64::from(self.row)) * config.sim.dt / t.time_limit;
        let planned = self.path[(self.row as usize).min(self.path.len() - 1)];
        let q = &state.crane.q;
        let measured = [self.arc * wrap_angle(q[PHI] - self.origin[0]), q[BETA], q[R] - self.origin[1], q[ALPHA]];
        let error = |j: usize| f64::from(planned[j]) - measured[j];
        out[0] = bounded(left);
        out[1] = fine_tanh(error(0) / t.fine_scale) as f32;
        out[2] = fine_tanh(error(2) / t.fine_scale) as f32;
        out[3] = bounded(error(1) / t.swing_limit);
        out[4] = bounded(error(3) / t.swing_limit);
    }
}
