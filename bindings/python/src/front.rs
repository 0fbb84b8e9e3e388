//! What every batch class (in process, remote) does the same way: its
//! `reset` and `step` arguments are converted and checked here once, and
//! each class only says how it resets and steps.

use cranegym_env::StepOutput;
use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyReadwriteArray1, PyReadwriteArray2};
use pyo3::prelude::*;

use crate::convert::{Seeds, seeds, slice, slice_mut, step_output};
use crate::errors::{Result, exclusive};

/// A batch of envs as the Python classes drive it.
pub trait Front: pyo3::PyClass<Frozen = pyo3::pyclass::boolean_struct::False> {
    /// What a second thread is told it competes for ("environment").
    const WHAT: &'static str;

    /// Number of envs (an error once closed).
    fn len(&self) -> Result<usize>;

    /// Resets the envs where `mask` is true (all without one); env `i` gets
    /// `seed + i` if a seed is given.
    fn reset_base(&mut self, py: Python<'_>, seed: Option<u64>, mask: Option<&[bool]>, observations: &mut [f32]) -> Result<()>;

    /// Resets env `i` with exactly `seeds[i]` (`None`: its stream goes on),
    /// where `mask` is true.
    fn reset_each(&mut self, py: Python<'_>, seeds: &[Option<u64>], mask: Option<&[bool]>, observations: &mut [f32]) -> Result<()>;

    /// Steps every env.
    fn step_with(&mut self, py: Python<'_>, actions: &[f32], out: StepOutput<'_>) -> Result<()>;
}

/// `reset(observations, seed=None, mask=None)` of a batch class.
pub fn reset<T: Front>(
    slf: &Bound<'_, T>,
    py: Python<'_>,
    mut observations: PyReadwriteArray2<'_, f32>,
    seed: Option<&Bound<'_, PyAny>>,
    mask: Option<PyReadonlyArray1<'_, bool>>,
) -> Result<()> {
    let mut this = exclusive(slf, T::WHAT)?;
    let seeds = seeds(seed, this.len()?)?;
    let obs = slice_mut("observations", &mut observations)?;
    let mask = mask.as_ref().map(|m| slice("mask", m)).transpose()?;
    match &seeds {
        Seeds::Stream => this.reset_base(py, None, mask, obs),
        Seeds::Base(seed) => this.reset_base(py, Some(*seed), mask, obs),
        Seeds::Each(each) => this.reset_each(py, each, mask, obs),
    }
}

/// `step(actions, observations, rewards, terminated, truncated,
/// final_observations, infos)` of a batch class.
#[allow(clippy::too_many_arguments)]
pub fn step<T: Front>(
    slf: &Bound<'_, T>,
    py: Python<'_>,
    actions: PyReadonlyArray2<'_, f32>,
    mut observations: PyReadwriteArray2<'_, f32>,
    mut rewards: PyReadwriteArray1<'_, f32>,
    mut terminated: PyReadwriteArray1<'_, u8>,
    mut truncated: PyReadwriteArray1<'_, u8>,
    mut final_observations: PyReadwriteArray2<'_, f32>,
    mut infos: PyReadwriteArray2<'_, f64>,
) -> Result<()> {
    let mut this = exclusive(slf, T::WHAT)?;
    let actions = slice("actions", &actions)?;
    let out = step_output(&mut observations, &mut rewards, &mut terminated, &mut truncated, &mut final_observations, &mut infos)?;
    this.step_with(py, actions, out)
}
