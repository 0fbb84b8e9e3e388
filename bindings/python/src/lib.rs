//! `cranegym._native`: the thin pyo3 layer over `cranegym-env`.
//!
//! It converts and validates; the physics lives in the core crate. Heavy
//! calls release the GIL (`py.detach`). The Python package `cranegym` wraps
//! these classes in gymnasium and stable-baselines3 interfaces.
//!
//! - [`batch`]: the in-process batch; [`remote`]: a batch served by another
//!   process; [`front`]: what both do the same way;
//! - [`evaluation`]: paired evaluations of controllers;
//! - [`simulation`]: open-loop simulation and input shapers;
//! - [`disturbance`]: records of a config's wind and pushes;
//! - [`config`]: configs, presets and the shared argument rules;
//! - [`convert`]: Python values to core types; [`errors`]: core errors to
//!   Python exceptions.

mod batch;
mod config;
mod convert;
mod disturbance;
mod errors;
mod evaluation;
mod front;
mod remote;
mod simulation;

use pyo3::prelude::*;

/// Steps of `simulate` and scenarios of an evaluation run per native call
/// between two checks for Ctrl-C (a chunk takes about a second or less at
/// the default settings; 0.4 s of `simulate` at 1000 substeps).
const CHUNK: usize = 4096;

#[pymodule(name = "_native")]
mod native {
    #[pymodule_export]
    use super::batch::Batch;
    #[pymodule_export]
    use super::config::{cause_names, check_count, check_seed, load_config, merge_overrides, parameter_names, preset_text, presets};
    #[pymodule_export]
    use super::disturbance::disturbance_series;
    #[pymodule_export]
    use super::evaluation::Evaluation;
    #[pymodule_export]
    use super::front::step_arrays;
    #[pymodule_export]
    use super::remote::{RemoteBatch, serve, server_status};
    #[pymodule_export]
    use super::simulation::{design_shaper, residual_vibration, simulate};

    #[pymodule_init]
    fn init(m: &Bound<'_, PyModule>) -> PyResult<()> {
        crate::errors::register(m)?;
        m.add("INFO_FIELDS", INFO_FIELDS.to_vec())?;
        m.add("STEP_FIELDS", STEP_FIELDS.map(|f| f.name).to_vec())?;
        m.add("DEFAULT_SUBSTEPS", DEFAULT_SUBSTEPS)?;
        m.add("METRIC_NAMES", EpisodeMetrics::NAMES.to_vec())?;
        m.add("TRACE_FIELDS", TRACE_FIELDS.to_vec())?;
        m.add("SHAPERS", ShaperKind::ALL.map(ShaperKind::name).to_vec())?;
        m.add("TWO_MODE_SHAPERS", ShaperKind::ALL.map(|kind| ShaperSpec { kind, two_mode: true }.name()).to_vec())?;
        m.add("ROBUST_BAND", cranegym_env::planning::ROBUST_BAND)?;
        m.add("MAX_ENVS", MAX_ENVS)?;
        m.add("MAX_EPISODES", MAX_EPISODES)?;
        m.add("MAX_THREADS", MAX_THREADS)?;
        m.add("MAX_SUBSTEPS", MAX_SUBSTEPS)?;
        m.add("MAX_SESSIONS", MAX_SESSIONS)?;
        m.add("MAX_SPIN_US", MAX_SPIN_US)?;
        m.add("SERVER_DEFAULTS", crate::remote::server_defaults(m.py())?)?;
        m.add("__version__", env!("CARGO_PKG_VERSION"))?;
        Ok(())
    }

    use cranegym_env::DEFAULT_SUBSTEPS;
    use cranegym_env::EpisodeMetrics;
    use cranegym_env::TRACE_FIELDS;
    use cranegym_env::limits::{MAX_ENVS, MAX_EPISODES, MAX_SUBSTEPS, MAX_THREADS};
    use cranegym_env::shaping::{ShaperKind, ShaperSpec};
    use cranegym_env::{INFO_FIELDS, STEP_FIELDS};
    use cranegym_shm::server::{MAX_SESSIONS, MAX_SPIN_US};
    use pyo3::prelude::*;
}
