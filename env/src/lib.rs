//! # cranegym-env
//!
//! The pure-Rust core of cranegym: exact nonlinear dynamics of a polar
//! (circular) crane — a bridge slewing about the building axis, a trolley on
//! the bridge, a payload swinging on a hoisted rope — with speed-reference
//! drives, fixed-step RK4, randomization, the transfer-without-sway task, and
//! a vectorized batch. No Python, no IPC: the bindings in `bindings/` are thin
//! adapters over this crate.
//!
//! The physics is described in the repository's `docs/model.md` and follows
//! the study of Li, Zhang, Zhang and Lin, *Nonlinear Dynamic Modeling and
//! Simulation of Circular Crane Anti-sway Payload* (a Lagrangian model of a
//! nuclear plant's circular crane); the task in `docs/task.md`.
//!
//! The crate root holds the environment API: configurations ([`EnvConfig`],
//! checked once into a [`ValidConfig`]), one env ([`CraneEnv`], or the
//! functional [`sample_episode`] / [`step`]), the batch ([`Batch`], with its
//! snapshots: [`Batch::snapshot`], [`Batch::restore`]), the paired
//! evaluation ([`Evaluation`]) with its controllers ([`Operator`], [`Lqr`],
//! [`PolicyController`]) and the open-loop [`simulate`]. Three namespaces hold the rest: [`physics`] (the
//! equations of motion and their invariants), [`shaping`] (input shapers and
//! trapezoidal moves) and [`limits`] (the bounds every size is checked
//! against).

#![warn(unreachable_pub, unnameable_types)]

mod batch;
mod coded;
mod config;
mod control;
mod env;
mod error;
mod evaluation;
mod model;
mod task;

pub mod limits;

pub use batch::{
    AutoReset, Batch, CheckedActions, Column, Dtype, INFO_FIELDS, MIN_ENVS_PER_THREAD, STEP_FIELDS, STEP_OUTPUTS, StepBuffers, StepElement,
    StepField, StepOutput, Width, check_actions, check_seed,
};
pub use config::dist::Dist;
pub use config::{
    ActionAxes, ActionMode, AnemometerConfig, DEFAULT_PRESET, DEFAULT_SUBSTEPS, EnvConfig, ErrorFilterConfig, PRESETS, ResidualBase,
    ResidualConfig, RewardConfig, SimConfig, StartConfig, TASK_SECTIONS, TargetConfig, TaskConfig, ValidConfig, merge_overrides,
    preset_names, preset_text,
};
pub use config::{DisturbanceConfig, PushConfig, Spectrum, WindConfig};
pub use control::mpc::Mpc;
pub use control::operator::Operator;
pub use control::plan::TimeOptimal;
pub use control::plan::base::PlanBase;
pub use control::playback::Playback;
pub use control::policy::Mlp;
pub use control::{Controller, ControllerReport, Lqr, LqrGains, PolicyController};
pub use env::{CraneEnv, PLAN_POOL_STREAM_JUMP, Transition, sample_episode, step, step_disturbed};
pub use error::{CraneError, Fault, Result};
pub use evaluation::{Evaluation, TRACE_FIELDS};
pub use model::drive::{DriveGains, DriveState};
pub use model::dynamics::hook::{BodyForces, HookState, Rigging, Vec7};
pub use model::dynamics::{CraneState, Vec5};
pub use model::params::{Axis, CraneParams, DriveKind, DriveParams, DriveSet, MAX_RIGGING_LENGTH};
pub use model::simulate::{Initial, Simulation, simulate};
pub use task::episode::{Episode, Target};
pub use task::metrics::{EpisodeMetrics, Recorder, Sample};
pub use task::state::EnvState;
pub use task::{AT_REST, Cause, observation_names, observation_size};

/// The equations of motion of `docs/model.md` and their invariants, for
/// validation against analytic results and independent derivations.
pub mod physics {
    pub use crate::model::dynamics::{
        ALPHA, BETA, BETA_LIMIT, L, Mat5, PHI, R, accelerations, damping_forces, energy, jacobi_integral, kinematic_swing,
        mass_matrix_and_bias, momentum, solve_partitioned,
    };
    pub use crate::model::dynamics::{accelerations_under, hook};
    pub use crate::model::integrator::{Mechanics, StopEvents, apply_stops};
}

/// Wind and pushes (`docs/model.md`, "Disturbances"): the seeded
/// generators, the drag, the jump of a push and the anemometer's reading.
pub mod disturbances {
    pub use crate::model::disturbance::{
        ANEMOMETER_STREAM_JUMP, AnemometerReading, Disturbances, KAIMAL_TIME_CONSTANTS, KAIMAL_WEIGHTS, PUSH_STREAM_JUMP, Period,
        PeriodPushes, WIND_STREAM_JUMP, apply_hook_push, apply_push, drag_force, drag_forces, generalised_force, hook_push_velocity_jump,
        hook_wind_forces, push_velocity_jump, target_spectrum, to_bridge, wind_forces,
    };
}

/// Minimum-time swing-free plans and receding-horizon control
/// (`docs/planning.md`): the planner behind [`TimeOptimal`], its settings
/// and its causes of failure, and the settings of [`Mpc`].
pub mod planning {
    pub use crate::control::mpc::{BLOCKS, HEADROOM, HORIZON};
    pub use crate::control::plan::{CENTRIFUGAL_SHARE, Plan, PlanFailure, PlanKind, ROBUST_BAND, SCP_ITERATIONS, plan, plan_from};
}

/// Input shapers and the operator's trapezoidal moves (`docs/baselines.md`).
pub mod shaping {
    pub use crate::control::profile::Trapezoid;
    pub use crate::control::shaper::{DEFAULT_V_TOL, Shaper, ShaperFilter, ShaperKind, ShaperSpec, swing_frequencies};
}
