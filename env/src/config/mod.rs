//! Environment configuration: the TOML schema of the presets
//! (`env/presets/*.toml`) and of config files, their loading and merging,
//! and their validation.
//!
//! A config has six sections: `[crane]` ([`CraneParams`], concrete values),
//! `[drives.*]` ([`DriveSet`]), `[sim]` ([`SimConfig`]), `[task]`
//! ([`TaskConfig`]), `[disturbance.wind|push]` ([`DisturbanceConfig`]) and
//! `[randomize]` (crane parameters drawn per episode).
//! Every table rejects unknown keys. A file may start from another preset
//! with `base = "<preset>"`; overrides (nested tables or dotted keys such as
//! `"task.time_limit"`) are merged last.
//!
//! Each layer — a preset, a file, the overrides — is checked against the
//! schema on its own when it is read, so a wrong key or type is reported in
//! the user's own input: the file with its line and key, or the overrides'
//! key path. The merged document is then validated once as a whole
//! ([`EnvConfig::validate`]), and those errors name the field, the value and
//! the allowed range.
//!
//! Explicit values against randomization (`merge_layer`): a `[crane]` value
//! that a layer (overrides, or a file over its base) sets explicitly wins,
//! and the `[randomize]` entry it inherits for that parameter is dropped; a
//! layer that sets both keeps both.
//!
//! [`CraneParams`]: crate::CraneParams
//! [`DriveSet`]: crate::DriveSet

pub(crate) mod dist;
mod load;
mod schema;
mod validate;

pub use load::{PRESETS, TASK_SECTIONS, merge_overrides, preset_names, preset_text};
pub use schema::{
    ActionAxes, ActionMode, AnemometerConfig, DEFAULT_PRESET, DEFAULT_SUBSTEPS, DisturbanceConfig, EnvConfig, ErrorFilterConfig,
    PushConfig, ResidualBase, ResidualConfig, RewardConfig, SimConfig, Spectrum, StartConfig, TargetConfig, TaskConfig, WindConfig,
};
pub use validate::ValidConfig;
