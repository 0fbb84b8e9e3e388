//! # cranegym-env
//!
//! The pure-Rust core of cranegym: exact nonlinear dynamics of a polar
//! (circular) crane — a bridge slewing about the building axis, a trolley on
//! the bridge, a payload swinging on a hoisted rope — with speed-reference
//! drives, fixed-step RK4, randomization, the transfer-without-sway task, and
//! a vectorized batch. No Python, no IPC: the bindings in `bindings/` are thin
//! adapters over this crate.
//!
//! The physics follows DESIGN §2 and the study in
//! `references/circular-crane-antisway-study.md` (Li et al., a Lagrangian
//! model of a nuclear plant's circular crane).

pub mod batch;
pub mod config;
pub mod controller;
pub mod dist;
pub mod drive;
pub mod dynamics;
pub mod env;
pub mod error;
pub mod evaluation;
pub mod integrator;
pub mod limits;
pub mod metrics;
pub mod params;
pub mod policy;
pub mod profile;
pub mod shaper;
pub mod simulate;
pub mod task;

pub use batch::{AutoReset, Batch, StepOutput, check_actions};
pub use config::EnvConfig;
pub use dist::Dist;
pub use dynamics::{CraneState, Fault};
pub use env::CraneEnv;
pub use error::{CraneError, Result};
pub use params::{Axis, CraneParams, DriveKind, DriveParams, DriveSet};
pub use simulate::simulate;
