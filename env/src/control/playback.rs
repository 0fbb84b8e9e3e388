//! Open-loop playback of a precomputed command: the speed references an
//! offline planner (the time-optimal LP of `cranegym.evaluation.time_optimal`,
//! `docs/baselines.md`, "Time-optimal") computed for one scenario, played
//! one row per control period and zero after the table ends.

use crate::config::EnvConfig;
use crate::control::Controller;
use crate::control::operator::require_speed_mode;
use crate::env::CraneEnv;
use crate::error::{CraneError, Result};

/// A controller that plays a table of speed references (fractions of each
/// commanded axis' `max_speed`, one row per control period), then holds
/// the drives at rest (zero references).
#[derive(Debug, Clone, PartialEq)]
pub struct Playback {
    table: Vec<f32>,
    axes: usize,
    row: usize,
}

impl Playback {
    /// A playback of `table` (row-major, `axes` = the config's action size
    /// entries per row, each finite and in `[−1, 1]`) for a speed-mode
    /// `config`.
    pub fn new(config: &EnvConfig, table: Vec<f32>) -> Result<Self> {
        require_speed_mode(config, "a speed-reference playback")?;
        let axes = config.task.axes.count();
        if table.len() % axes != 0 {
            return Err(CraneError::Shape {
                what: "playback table",
                expected: format!("rows of {axes} speed references (the action size)"),
                got: format!("{} entries", table.len()),
            });
        }
        if let Some((index, value)) = table.iter().enumerate().find(|(_, v)| !(v.is_finite() && v.abs() <= 1.0)) {
            return Err(CraneError::invalid(
                "playback table",
                format!("{value} at row {}, axis {}", index / axes, index % axes),
                "finite speed references in [-1, 1] (fractions of max_speed)",
            ));
        }
        Ok(Self { table, axes, row: 0 })
    }

    /// Number of rows (control periods) the table commands.
    pub fn len(&self) -> usize {
        self.table.len() / self.axes
    }

    /// Whether the table has no rows (the drives stay at rest).
    pub fn is_empty(&self) -> bool {
        self.table.is_empty()
    }
}

impl Controller for Playback {
    fn reset(&mut self, _env: &CraneEnv) {
        self.row = 0;
    }

    fn act(&mut self, _env: &CraneEnv, _observation: &[f32], action: &mut [f32]) {
        let start = self.row * self.axes;
        match self.table.get(start..start + self.axes) {
            Some(row) => action.copy_from_slice(row),
            None => action.fill(0.0),
        }
        self.row += 1;
    }
}
