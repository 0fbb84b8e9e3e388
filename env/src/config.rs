//! Environment configuration: the TOML schema of the presets
//! (`env/presets/*.toml`) and of config files, presets,
//! overrides and validation.
//!
//! A config has five sections: `[crane]` ([`CraneParams`], concrete values),
//! `[drives.*]` ([`DriveSet`]), `[sim]` ([`SimConfig`]), `[task]`
//! ([`TaskConfig`]) and `[randomize]` (crane parameters drawn per episode).
//! Every table rejects unknown keys. A file may start from another preset
//! with `base = "<preset>"`; overrides (nested tables or dotted keys such as
//! `"task.time_limit"`) are merged last. The merged document is validated as
//! a whole, and errors name the field, the value and the allowed range.
//!
//! Explicit values against randomization ([`merge_layer`]): a `[crane]`
//! value that a layer (overrides, or a file over its base) sets explicitly
//! wins, and the `[randomize]` entry it inherits for that parameter is
//! dropped; a layer that sets both keeps both.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::dist::Dist;
use crate::dynamics::BETA_LIMIT;
use crate::error::{CraneError, Result};
use crate::limits::MAX_EPISODE_STEPS;
use crate::params::{Axis, CraneParams, DriveSet};
use crate::shaper::ShaperKind;
use crate::simulate::{DEFAULT_SUBSTEPS, validate_resolution, validate_step};

/// The presets compiled into the library (`env/presets/`), by name.
pub const PRESETS: &[(&str, &str)] = &[
    ("polar_crane", include_str!("../presets/polar_crane.toml")),
    ("polar_crane_kinematic", include_str!("../presets/polar_crane_kinematic.toml")),
    ("tower_crane", include_str!("../presets/tower_crane.toml")),
];

/// Name of the default preset.
pub const DEFAULT_PRESET: &str = "polar_crane";

/// Integration settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Control period: actions are held for `dt` [s]. Default `0.1` (10 Hz,
    /// a crane PLC's usual cycle; 20+ samples per swing period of the
    /// shortest default rope).
    pub dt: f64,
    /// RK4 substeps per control period. Default [`DEFAULT_SUBSTEPS`] (1):
    /// the swing error stays below 1e-4 rad over 120 s on the polar crane
    /// (3.6e-5 rad measured by `tests/convergence.rs`).
    pub substeps: usize,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self { dt: 0.1, substeps: DEFAULT_SUBSTEPS }
    }
}

impl SimConfig {
    /// The RK4 step `dt / substeps` [s].
    pub fn substep(&self) -> f64 {
        self.dt / self.substeps as f64
    }
}

/// Which axes the agent commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionAxes {
    /// Slew and trolley; the hoist follows its own time-optimal profile to
    /// the target rope length.
    SlewTrolley,
    /// Slew, trolley and hoist.
    All,
}

impl ActionAxes {
    /// Number of action components.
    pub fn count(self) -> usize {
        match self {
            ActionAxes::SlewTrolley => 2,
            ActionAxes::All => 3,
        }
    }
}

/// What an action component means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionMode {
    /// Speed reference as a fraction of the drive's `max_speed`.
    Speed,
    /// Acceleration reference as a fraction of the drive's `max_accel`; the
    /// drive still keeps the speed within `max_speed`.
    Acceleration,
    /// Speed reference added to the command of the shaped operator of
    /// `[task.residual]`: the action, times `residual.scale`, corrects the
    /// operator's trapezoid move after its input shaper, and the sum is
    /// clipped to `[−1, 1]`. A zero action reproduces the shaped operator
    /// exactly (see `docs/task.md`, "Residual actions").
    Residual,
}

/// The shaped operator under a residual agent (`action_mode = "residual"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ResidualConfig {
    /// Input shaper of the operator's trapezoid: `"zv"`, `"zvd"`, `"zvdd"`,
    /// `"ei"`, `"ei2"` or `"unshaped"`. Default `"zv"`.
    pub shaper: String,
    /// Largest correction as a fraction of each drive's `max_speed`: action
    /// `a` adds `scale · a`. Default `1.0` (the agent can command any
    /// speed).
    pub scale: f64,
}

impl Default for ResidualConfig {
    fn default() -> Self {
        Self { shaper: "zv".to_owned(), scale: 1.0 }
    }
}

impl ResidualConfig {
    /// The shaper kind (`None`: unshaped); the name is checked by
    /// [`EnvConfig::validate`].
    pub fn shaper_kind(&self) -> Result<Option<ShaperKind>> {
        if self.shaper == "unshaped" {
            return Ok(None);
        }
        ShaperKind::parse(&self.shaper)
            .map(Some)
            .map_err(|_| CraneError::invalid("task.residual.shaper", &self.shaper, "one of zv, zvd, zvdd, ei, ei2, unshaped"))
    }
}

/// Start of an episode: where the payload hangs and how it swings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StartConfig {
    /// Bridge slew angle φ0 [rad]. Default `U(−π, π)`.
    pub slew: Dist,
    /// Trolley radius r0 [m]. Default `U(8, 14)`.
    pub trolley: Dist,
    /// Rope length l0 [m]. Default `U(5, 30)`.
    pub rope: Dist,
    /// Initial radial swing α0 [rad]. Default `0`.
    pub swing_radial: Dist,
    /// Initial tangential swing β0 [rad]. Default `0`.
    pub swing_tangential: Dist,
}

impl Default for StartConfig {
    fn default() -> Self {
        Self {
            slew: Dist::Uniform { low: -std::f64::consts::PI, high: std::f64::consts::PI },
            trolley: Dist::Uniform { low: 8.0, high: 14.0 },
            rope: Dist::Uniform { low: 5.0, high: 30.0 },
            swing_radial: Dist::Fixed(0.0),
            swing_tangential: Dist::Fixed(0.0),
        }
    }
}

/// Target of an episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TargetConfig {
    /// Target slew angle relative to the start, φ* − φ0 [rad]. Default
    /// `U(−0.3, 0.3)` (±17°, up to 19 s of slewing at full speed).
    pub slew_offset: Dist,
    /// Target trolley radius r* [m]. Default `U(8, 14)` (moves of up to 6 m,
    /// 36 s at full speed).
    pub trolley: Dist,
    /// Target rope length relative to the start, l* − l0 [m]. Default `0`
    /// (no hoisting).
    pub rope_offset: Dist,
}

impl Default for TargetConfig {
    fn default() -> Self {
        Self {
            slew_offset: Dist::Uniform { low: -0.3, high: 0.3 },
            trolley: Dist::Uniform { low: 8.0, high: 14.0 },
            rope_offset: Dist::Fixed(0.0),
        }
    }
}

/// Reward weights and scales (`docs/task.md`, "Reward", for the formula).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardConfig {
    /// Weight of the time cost: every step before success costs it, so the
    /// return counts the time to settle, the evaluation's own measure.
    /// Default `0.0`.
    pub time_weight: f64,
    /// Weight of the payload's position error. Default `1.0`.
    pub position_weight: f64,
    /// Weight of the progress term, the change of the position error per
    /// step (potential-based shaping, Ng et al. 1999: it rewards each step's
    /// approach and leaves the optimal policy unchanged). Default `1.0`.
    pub progress_weight: f64,
    /// Weight of the swing energy. Default `1.0`.
    pub swing_weight: f64,
    /// Weight of the action rate. Default `0.2`.
    pub action_rate_weight: f64,
    /// Bonus on success [reward units]. Default `50.0`.
    pub settle_bonus: f64,
    /// Position error at which the position term saturates [m]. Default `10.0`.
    pub position_scale: f64,
    /// Swing amplitude at which the swing term saturates [rad]. Default
    /// `0.02` (1.15°).
    pub swing_scale: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            time_weight: 0.0,
            position_weight: 1.0,
            progress_weight: 1.0,
            swing_weight: 1.0,
            action_rate_weight: 0.2,
            settle_bonus: 50.0,
            position_scale: 10.0,
            swing_scale: 0.02,
        }
    }
}

/// The transfer task (`docs/task.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TaskConfig {
    /// Episode time limit [s]; reaching it truncates. Default `60.0` (600
    /// control steps): the longest default move (6 m of trolley travel at
    /// 10 m/min, 36 s) plus margin for settling and the hold time.
    pub time_limit: f64,
    /// Commanded axes. Default `slew_trolley`.
    pub axes: ActionAxes,
    /// Meaning of an action. Default `speed`.
    pub action_mode: ActionMode,
    /// Control periods between an action and its effect. Default `0`.
    pub action_delay: usize,
    /// Control periods an action is held for: one env step advances this
    /// many periods (summing their rewards, ending early where the episode
    /// ends), so an agent decides at `1 / (action_repeat · dt)`. The
    /// evaluation keeps its per-period record and holds a policy's action
    /// instead. Default `1`.
    pub action_repeat: usize,
    /// Success: payload within this horizontal distance of the target [m].
    /// Default `0.2`: the automatic approach of a heavy crane, after which
    /// operators set down at creep speed.
    pub position_tolerance: f64,
    /// Success: equivalent swing amplitude below this [rad]. Default `0.01`
    /// (0.57°, 10 cm at 10 m of rope, as much as the position tolerance).
    pub swing_tolerance: f64,
    /// Success: both tolerances held this long [s]. Default `3.0`.
    pub hold_time: f64,
    /// Fault: a swing angle beyond this ends the episode [rad]. Default `0.1`
    /// (5.7°). Also the observation scale of the swing angles.
    pub swing_limit: f64,
    /// Standard deviation of Gaussian noise added to each normalised
    /// observation. Default `0.0`.
    pub observation_noise: f64,
    /// Append the payload-to-total mass ratio `m2 / (m1 + m2)` to the
    /// observation. Default `false`.
    pub privileged: bool,
    /// Scale of the fine position-error observations [m]: the errors near
    /// the target also enter the observation as `tanh(e / fine_scale)`,
    /// so that the last decimetres before the 0.2 m tolerance are not lost
    /// in a scale of the whole travel. Default `0.5`.
    pub fine_scale: f64,
    /// Relative error of the rope length every controller is told, drawn
    /// per episode: the observation, the operator's shaper design and the
    /// LQR schedule use `l (1 + e)`, the physics the true `l`. Default `0`.
    pub rope_estimate_error: Dist,
    /// The operator under a residual agent. Default
    /// [`ResidualConfig::default`].
    pub residual: ResidualConfig,
    /// Episode start. Default [`StartConfig::default`].
    pub start: StartConfig,
    /// Episode target. Default [`TargetConfig::default`].
    pub target: TargetConfig,
    /// Reward. Default [`RewardConfig::default`].
    pub reward: RewardConfig,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            time_limit: 60.0,
            axes: ActionAxes::SlewTrolley,
            action_mode: ActionMode::Speed,
            action_delay: 0,
            action_repeat: 1,
            position_tolerance: 0.2,
            swing_tolerance: 0.01,
            hold_time: 3.0,
            swing_limit: 0.1,
            observation_noise: 0.0,
            privileged: false,
            fine_scale: 0.5,
            rope_estimate_error: Dist::Fixed(0.0),
            residual: ResidualConfig::default(),
            start: StartConfig::default(),
            target: TargetConfig::default(),
            reward: RewardConfig::default(),
        }
    }
}

/// A complete environment configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnvConfig {
    /// Preset this document starts from (resolved at load time, then empty).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub base: Option<String>,
    /// Name of the configuration. Default `"polar_crane"`.
    pub name: String,
    /// One-line description.
    pub description: String,
    /// Crane parameters (the nominal values). Default [`CraneParams::default`].
    pub crane: CraneParams,
    /// Drives. Default [`DriveSet::default`].
    pub drives: DriveSet,
    /// Integration. Default [`SimConfig::default`].
    pub sim: SimConfig,
    /// Task. Default [`TaskConfig::default`].
    pub task: TaskConfig,
    /// Crane parameters drawn per episode, by `[crane]` field name. Default:
    /// `payload_mass = U(20 t, 217 t)`.
    pub randomize: BTreeMap<String, Dist>,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            base: None,
            name: DEFAULT_PRESET.to_owned(),
            description: "Polar crane of a ~1000 MW reactor building (42 m span, 217 t main hoist)".to_owned(),
            crane: CraneParams::default(),
            drives: DriveSet::default(),
            sim: SimConfig::default(),
            task: TaskConfig::default(),
            randomize: BTreeMap::from([("payload_mass".to_owned(), Dist::Uniform { low: 2.0e4, high: 2.17e5 })]),
        }
    }
}

impl EnvConfig {
    /// Loads a preset by name or a TOML file by path, merges `overrides`, and
    /// validates the result.
    pub fn load(spec: &str, overrides: Option<toml::Table>) -> Result<Self> {
        let mut table = resolve(spec, 0)?;
        if let Some(overrides) = overrides {
            merge_layer(&mut table, expand_dotted(overrides));
        }
        table.remove("base");
        let config: EnvConfig = from_table(&table, spec)?;
        config.validate()?;
        Ok(config)
    }

    /// Parses and validates a TOML document (with `base` resolved).
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let mut table = parse(text, "<string>")?;
        if let Some(base) = take_base(&mut table)? {
            let mut merged = resolve(&base, 1)?;
            merge_layer(&mut merged, table);
            table = merged;
        }
        let config: EnvConfig = from_table(&table, "<string>")?;
        config.validate()?;
        Ok(config)
    }

    /// The configuration as a TOML document that [`EnvConfig::from_toml_str`]
    /// reads back to the same value.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot serialise: {e}"))
    }

    /// Checks every section; the error names the field, value and range.
    pub fn validate(&self) -> Result<()> {
        self.crane.validate()?;
        validate_step(self.sim.dt, self.sim.substeps).map_err(|e| prefix(e, "sim."))?;
        // The shortest rope and strongest gravity any episode may draw.
        let ((rope_min, _), (_, gravity)) = (self.support("rope_min"), self.support("gravity"));
        validate_resolution(self.sim.dt, self.sim.substeps, rope_min, gravity).map_err(|e| prefix(e, "sim."))?;
        self.validate_drives()?;
        self.validate_randomize()?;
        self.validate_task()
    }

    /// Smallest and largest value of a crane parameter over the randomization.
    pub fn support(&self, name: &str) -> (f64, f64) {
        match self.randomize.get(name) {
            Some(dist) => dist.support(),
            None => {
                let v = self.crane.field(name).unwrap_or(f64::NAN);
                (v, v)
            }
        }
    }

    /// Each drive, and a force hoist that holds the heaviest payload.
    fn validate_drives(&self) -> Result<()> {
        let h = self.sim.substep();
        for axis in Axis::ALL {
            self.drives[axis].validate(axis, h)?;
        }
        if self.drives.hoist.kind == crate::params::DriveKind::Force {
            let (_, heaviest) = self.support("payload_mass");
            let holding = heaviest * self.crane.gravity;
            if self.drives.hoist.max_force <= holding {
                return Err(CraneError::invalid(
                    "drives.hoist.max_force",
                    self.drives.hoist.max_force,
                    format!("a force above the heaviest payload's weight {holding} N"),
                ));
            }
        }
        Ok(())
    }

    /// Each randomized parameter: a known name, a valid distribution, and a
    /// valid crane at both ends of its support.
    fn validate_randomize(&self) -> Result<()> {
        for (name, dist) in &self.randomize {
            let field = format!("randomize.{name}");
            if CraneParams::NAMES.iter().all(|n| n != name) {
                return Err(CraneError::UnknownName {
                    kind: "randomized parameter",
                    name: name.clone(),
                    expected: CraneParams::NAMES.join(", "),
                });
            }
            dist.validate(&field)?;
            let (low, high) = dist.support();
            for value in [low, high] {
                let mut params = self.crane;
                params.set(name, value)?;
                params.validate().map_err(|e| match e {
                    CraneError::InvalidValue { field: f, value: v, expected } => {
                        CraneError::InvalidValue { field: format!("{field} (as {f})"), value: v, expected }
                    }
                    other => other,
                })?;
            }
        }
        Ok(())
    }

    /// Checks `[task]`: the horizon, the scales and weights, the
    /// distributions, and that every start and target the distributions can
    /// draw lies inside the crane's limits.
    fn validate_task(&self) -> Result<()> {
        self.validate_horizon()?;
        self.validate_scales()?;
        self.validate_task_distributions()?;
        self.validate_reach()
    }

    /// The time limit: at least one control period, at most
    /// [`MAX_EPISODE_STEPS`] of them.
    fn validate_horizon(&self) -> Result<()> {
        let t = &self.task;
        if !(t.time_limit >= self.sim.dt && t.time_limit / self.sim.dt <= MAX_EPISODE_STEPS) {
            return Err(CraneError::invalid(
                "task.time_limit",
                t.time_limit,
                format!(
                    "a duration in [sim.dt, {MAX_EPISODE_STEPS:e} sim.dt] = [{}, {}] s (limits::MAX_EPISODE_STEPS)",
                    self.sim.dt,
                    MAX_EPISODE_STEPS * self.sim.dt
                ),
            ));
        }
        Ok(())
    }

    /// Tolerances, scales, weights, the swing limit, the delay and the repeat.
    fn validate_scales(&self) -> Result<()> {
        let t = &self.task;
        for (field, value) in [
            ("task.position_tolerance", t.position_tolerance),
            ("task.swing_tolerance", t.swing_tolerance),
            ("task.reward.position_scale", t.reward.position_scale),
            ("task.fine_scale", t.fine_scale),
            ("task.residual.scale", t.residual.scale),
            ("task.reward.swing_scale", t.reward.swing_scale),
        ] {
            if !(value > 0.0 && value.is_finite()) {
                return Err(CraneError::invalid(field, value, "a finite number > 0"));
            }
        }
        for (field, value) in [
            ("task.hold_time", t.hold_time),
            ("task.observation_noise", t.observation_noise),
            ("task.reward.time_weight", t.reward.time_weight),
            ("task.reward.position_weight", t.reward.position_weight),
            ("task.reward.progress_weight", t.reward.progress_weight),
            ("task.reward.swing_weight", t.reward.swing_weight),
            ("task.reward.action_rate_weight", t.reward.action_rate_weight),
            ("task.reward.settle_bonus", t.reward.settle_bonus),
        ] {
            if !(value >= 0.0 && value.is_finite()) {
                return Err(CraneError::invalid(field, value, "a finite number >= 0"));
            }
        }
        let r = &t.reward;
        if r.time_weight + r.position_weight + r.progress_weight + r.swing_weight + r.action_rate_weight <= 0.0 {
            return Err(CraneError::invalid("task.reward", "all weights 0", "at least one weight > 0"));
        }
        if !(t.swing_limit > t.swing_tolerance && t.swing_limit < BETA_LIMIT) {
            return Err(CraneError::invalid("task.swing_limit", t.swing_limit, format!("a limit in (swing_tolerance, {BETA_LIMIT}) rad")));
        }
        if t.action_delay > 100 {
            return Err(CraneError::invalid("task.action_delay", t.action_delay, "at most 100 control periods"));
        }
        if !(1..=100).contains(&t.action_repeat) {
            return Err(CraneError::invalid("task.action_repeat", t.action_repeat, "1 to 100 control periods"));
        }
        Ok(())
    }

    /// The distributions of the start, the target and the rope estimate, and
    /// the residual operator's shaper.
    fn validate_task_distributions(&self) -> Result<()> {
        let t = &self.task;
        let dists = [
            ("task.start.slew", &t.start.slew),
            ("task.start.trolley", &t.start.trolley),
            ("task.start.rope", &t.start.rope),
            ("task.start.swing_radial", &t.start.swing_radial),
            ("task.start.swing_tangential", &t.start.swing_tangential),
            ("task.target.slew_offset", &t.target.slew_offset),
            ("task.target.trolley", &t.target.trolley),
            ("task.target.rope_offset", &t.target.rope_offset),
        ];
        for (field, dist) in dists {
            dist.validate(field)?;
        }
        t.residual.shaper_kind()?;
        t.rope_estimate_error.validate("task.rope_estimate_error")?;
        let (low, _) = t.rope_estimate_error.support();
        if low <= -1.0 {
            return Err(CraneError::invalid("task.rope_estimate_error", low, "relative errors > -1 (a positive estimated length)"));
        }
        Ok(())
    }

    /// Every start and target inside the trolley travel and the rope limits
    /// of every crane the randomization can draw, and every initial swing
    /// inside the swing limit.
    fn validate_reach(&self) -> Result<()> {
        let t = &self.task;
        let (trolley_min, _) = self.support("trolley_min");
        let (_, trolley_max) = self.support("trolley_max");
        let (_, rope_min) = self.support("rope_min");
        let (rope_max, _) = self.support("rope_max");
        within("task.start.trolley", &t.start.trolley, trolley_min, trolley_max, "the trolley travel")?;
        within("task.target.trolley", &t.target.trolley, trolley_min, trolley_max, "the trolley travel")?;
        within("task.start.rope", &t.start.rope, rope_min, rope_max, "the rope limits")?;
        let (low, high) = t.start.rope.support();
        let (offset_low, offset_high) = t.target.rope_offset.support();
        if low + offset_low < rope_min || high + offset_high > rope_max {
            return Err(CraneError::invalid(
                "task.target.rope_offset",
                format!("[{offset_low}, {offset_high}]"),
                format!("offsets keeping start rope + offset within [{rope_min}, {rope_max}] m"),
            ));
        }
        for field in ["swing_radial", "swing_tangential"] {
            let dist = if field == "swing_radial" { &t.start.swing_radial } else { &t.start.swing_tangential };
            let (low, high) = dist.support();
            if low.abs().max(high.abs()) >= t.swing_limit {
                return Err(CraneError::invalid(
                    format!("task.start.{field}"),
                    format!("[{low}, {high}]"),
                    format!("initial swings inside the swing limit ±{} rad", t.swing_limit),
                ));
            }
        }
        Ok(())
    }
}

fn within(field: &str, dist: &Dist, low: f64, high: f64, what: &str) -> Result<()> {
    let (a, b) = dist.support();
    if a < low || b > high {
        return Err(CraneError::invalid(field, format!("[{a}, {b}]"), format!("values within {what} [{low}, {high}]")));
    }
    Ok(())
}

fn prefix(error: CraneError, prefix: &str) -> CraneError {
    match error {
        CraneError::InvalidValue { field, value, expected } => {
            CraneError::InvalidValue { field: format!("{prefix}{field}"), value, expected }
        }
        other => other,
    }
}

/// The TOML text of a preset, if `name` is one.
pub fn preset_text(name: &str) -> Option<&'static str> {
    PRESETS.iter().find(|(n, _)| *n == name).map(|(_, text)| *text)
}

/// Names of the compiled-in presets.
pub fn preset_names() -> Vec<&'static str> {
    PRESETS.iter().map(|(name, _)| *name).collect()
}

fn parse(text: &str, source: &str) -> Result<toml::Table> {
    text.parse::<toml::Table>().map_err(|e| CraneError::Config { source_name: format!(" in {source}"), message: e.to_string() })
}

fn take_base(table: &mut toml::Table) -> Result<Option<String>> {
    match table.remove("base") {
        None => Ok(None),
        Some(toml::Value::String(name)) => Ok(Some(name)),
        Some(other) => Err(CraneError::invalid("base", other, "the name of a preset (a string)")),
    }
}

/// The merged TOML table of a preset or file, following `base` links.
fn resolve(spec: &str, depth: usize) -> Result<toml::Table> {
    if depth > 8 {
        return Err(CraneError::invalid("base", spec, "a chain of at most 8 base presets"));
    }
    let (text, source) = match preset_text(spec) {
        Some(text) => (text.to_owned(), format!("preset `{spec}`")),
        None if spec.ends_with(".toml") || std::path::Path::new(spec).is_file() => {
            let text = std::fs::read_to_string(spec).map_err(|e| CraneError::Io {
                path: spec.to_owned(),
                message: e.to_string(),
                kind: e.kind(),
            })?;
            (text, format!("`{spec}`"))
        }
        None => {
            return Err(CraneError::UnknownName {
                kind: "preset",
                name: spec.to_owned(),
                expected: format!("{} or a path to a .toml file", preset_names().join(", ")),
            });
        }
    };
    let mut table = parse(&text, &source)?;
    match take_base(&mut table)? {
        Some(base) => {
            let mut merged = resolve(&base, depth + 1)?;
            merge_layer(&mut merged, table);
            Ok(merged)
        }
        None => Ok(table),
    }
}

/// Merges a layer (overrides, or a file over its `base`) into what it
/// overrides. The one rule for explicit values against randomization: a
/// `[crane]` value the layer sets explicitly wins, so the `[randomize]`
/// entry it inherits for that parameter is dropped; a layer that sets both
/// keeps both (the value is the nominal one, the draw is per episode).
pub(crate) fn merge_layer(into: &mut toml::Table, from: toml::Table) {
    if let Some(toml::Value::Table(crane)) = from.get("crane") {
        let randomized_here = |name: &str| matches!(from.get("randomize"), Some(toml::Value::Table(r)) if r.contains_key(name));
        if let Some(toml::Value::Table(inherited)) = into.get_mut("randomize") {
            inherited.retain(|name, _| !crane.contains_key(name) || randomized_here(name));
        }
    }
    merge(into, from);
}

/// Deep merge: tables merge key by key, any other value replaces. A
/// distribution table (`{ uniform = [...] }` ...) is a value, not a section,
/// so it replaces too.
pub(crate) fn merge(into: &mut toml::Table, from: toml::Table) {
    for (key, value) in from {
        match (into.get_mut(&key), value) {
            (Some(toml::Value::Table(existing)), toml::Value::Table(incoming))
                if !is_distribution(existing) && !is_distribution(&incoming) =>
            {
                merge(existing, incoming)
            }
            (_, value) => {
                into.insert(key, value);
            }
        }
    }
}

fn is_distribution(table: &toml::Table) -> bool {
    !table.is_empty() && table.keys().all(|k| matches!(k.as_str(), "uniform" | "loguniform" | "choice"))
}

/// Merges override tables in order (later ones win), each with its dotted
/// keys expanded: the one rule by which suites, controllers and callers
/// layer their overrides.
pub fn merge_overrides(layers: impl IntoIterator<Item = toml::Table>) -> toml::Table {
    let mut merged = toml::Table::new();
    for layer in layers {
        merge(&mut merged, expand_dotted(layer));
    }
    merged
}

/// Turns `{"task.time_limit": 60}` into `{"task": {"time_limit": 60}}`,
/// recursively.
fn expand_dotted(table: toml::Table) -> toml::Table {
    let mut out = toml::Table::new();
    for (key, value) in table {
        let value = match value {
            toml::Value::Table(inner) => toml::Value::Table(expand_dotted(inner)),
            other => other,
        };
        let mut parts: Vec<&str> = key.split('.').collect();
        let last = parts.pop().unwrap_or_default().to_owned();
        let mut nested = toml::Table::new();
        nested.insert(last, value);
        for part in parts.into_iter().rev() {
            let mut outer = toml::Table::new();
            outer.insert(part.to_owned(), toml::Value::Table(nested));
            nested = outer;
        }
        merge(&mut out, nested);
    }
    out
}

fn from_table<T: serde::de::DeserializeOwned>(table: &toml::Table, source: &str) -> Result<T> {
    // Round-trip through text so that errors point at the offending line.
    let text = toml::to_string(table).map_err(|e| CraneError::Config { source_name: format!(" in {source}"), message: e.to_string() })?;
    toml::from_str(&text).map_err(|e| CraneError::Config { source_name: format!(" in {source}"), message: e.to_string() })
}
