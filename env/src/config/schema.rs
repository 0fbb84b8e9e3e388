//! The schema: every section of a config as a struct, whose `impl Default`
//! is the one table of defaults (mirrored by `env/presets/polar_crane.toml`,
//! a test checks they agree). Every table has `#[serde(default,
//! deny_unknown_fields)]`, so any part of a document is a valid partial
//! document: missing keys take the defaults, unknown keys are refused.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::config::dist::Dist;
use crate::control::shaper::ShaperSpec;
use crate::error::{CraneError, Result};
use crate::model::params::{CraneParams, DriveSet};

/// Name of the default preset.
pub const DEFAULT_PRESET: &str = "polar_crane";

/// Default substeps per control interval of the config's `[sim]` and of
/// `simulate`: at `dt = 0.1 s` one RK4 step keeps the swing error below
/// 1e-4 rad over 120 s (`env/tests/suite/convergence.rs`; the tower crane needs 2).
pub const DEFAULT_SUBSTEPS: usize = 1;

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
    /// (3.6e-5 rad measured by `env/tests/suite/convergence.rs`). With
    /// rigging the fewest: the hook model takes as many more as its fast
    /// swing needs at the step's rope (`docs/model.md`, "Hook block and
    /// rigging").
    pub substeps: usize,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self { dt: 0.1, substeps: DEFAULT_SUBSTEPS }
    }
}

impl SimConfig {
    /// The RK4 step `dt / substeps` [s] (the hook model's longest).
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

/// The command a residual action corrects (`docs/task.md`, "Residual
/// actions").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResidualBase {
    /// The operator's trapezoid after `residual.shaper`.
    Operator,
    /// The minimum-time plan at the told rope (the `time_optimal`
    /// controller's table), planned when the episode starts; where the
    /// scenario has no plan, the shaped operator.
    TimeOptimal,
    /// The robust plan over the band around the told rope
    /// (`time_optimal_robust`), with the same fallback.
    TimeOptimalRobust,
}

/// The base command under a residual agent (`action_mode = "residual"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ResidualConfig {
    /// What the action corrects. Default [`ResidualBase::Operator`].
    pub base: ResidualBase,
    /// Input shaper of the operator's trapezoid: `"zv"`, `"zvd"`, `"zvdd"`,
    /// `"ei"`, `"ei2"`, one of them with `"_2mode"` (shaping both modes of a
    /// hook block), or `"unshaped"`. Default `"zv"`. Also the fallback of a
    /// plan base.
    pub shaper: String,
    /// Largest correction as a fraction of each drive's `max_speed`: action
    /// `a` adds `scale · a`. Default `1.0` (the agent can command any
    /// speed).
    pub scale: f64,
    /// Training only: with a plan base, the number of scenarios the episodes
    /// are drawn from, each planned once and shared by the envs of a config
    /// (`docs/task.md`, "Plan pool"); `0` draws and plans every episode
    /// afresh. At most [`crate::limits::MAX_PLAN_POOL`]. Default `0`.
    pub plan_pool: usize,
    /// Seed of the pool's scenarios. Default `0`.
    pub plan_pool_seed: u64,
}

impl Default for ResidualConfig {
    fn default() -> Self {
        Self { base: ResidualBase::Operator, shaper: "zv".to_owned(), scale: 1.0, plan_pool: 0, plan_pool_seed: 0 }
    }
}

impl ResidualConfig {
    /// The shaper design (`None`: unshaped); the name is checked by
    /// [`EnvConfig::validate`].
    pub fn shaper_spec(&self) -> Result<Option<ShaperSpec>> {
        if self.shaper == "unshaped" {
            return Ok(None);
        }
        ShaperSpec::parse(&self.shaper).map(Some).map_err(|_| {
            let names: Vec<String> = ShaperSpec::all().into_iter().map(ShaperSpec::name).collect();
            CraneError::invalid("task.residual.shaper", &self.shaper, format!("one of {}, unshaped", names.join(", ")))
        })
    }
}

/// `[task.anemometer]`: a wind sensor at the jib, as an observation option
/// (`docs/task.md`, "Anemometer"). It reads the horizontal wind velocity
/// of the disturbance model (one air velocity over the crane), `delay`
/// control periods late, with Gaussian noise of standard deviation
/// `noise` on each component, and keeps a running mean of its readings
/// over `averaging_time`, an estimate of the steady wind. It draws its
/// noise from a stream of its own, so turning it on changes no scenario,
/// wind or push.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AnemometerConfig {
    /// Append the four anemometer entries to the observation. Default
    /// `false`.
    pub enabled: bool,
    /// Standard deviation of the noise on each horizontal component of a
    /// reading [m/s]. Default `0.1`: the ±0.1 m/s (plus a percent of the
    /// reading) that cup anemometers are specified to at the speeds cranes
    /// work in.
    pub noise: f64,
    /// Control periods between the wind and its reading. Default `1`.
    pub delay: usize,
    /// Time constant of the running mean [s] (a first-order filter of the
    /// readings, started at the first one). Default `10.0`: a few swing
    /// periods, and short beside the slowest gusts (the wind suite's
    /// `T = L / U` is 57 s at 6 m/s).
    pub averaging_time: f64,
}

impl Default for AnemometerConfig {
    fn default() -> Self {
        Self { enabled: false, noise: 0.1, delay: 1, averaging_time: 10.0 }
    }
}

/// `[task.error_filter]`: a disturbance estimate as an observation option
/// (`docs/task.md`, "Error filter"): a first-order low-pass of the fine
/// payload errors (observation entries 17 and 18), in which a swing
/// averages out and a steady offset, the one a steady wind leaves, stays.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ErrorFilterConfig {
    /// Append the two filtered errors to the observation. Default `false`.
    pub enabled: bool,
    /// Time constant of the filter [s], started at the episode's first
    /// error. Default `5.0`: about half the swing period of a 25 m rope,
    /// the middle of the tower crane's.
    pub time_constant: f64,
}

impl Default for ErrorFilterConfig {
    fn default() -> Self {
        Self { enabled: false, time_constant: 5.0 }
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
    /// The wind sensor of the observation. Default
    /// [`AnemometerConfig::default`]: off.
    pub anemometer: AnemometerConfig,
    /// The disturbance estimate of the observation. Default
    /// [`ErrorFilterConfig::default`]: off.
    pub error_filter: ErrorFilterConfig,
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
            anemometer: AnemometerConfig::default(),
            error_filter: ErrorFilterConfig::default(),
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
    /// Wind and pushes (`docs/model.md`, "Disturbances"). Default
    /// [`DisturbanceConfig::default`]: none.
    pub disturbance: DisturbanceConfig,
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
            disturbance: DisturbanceConfig::default(),
            randomize: BTreeMap::from([("payload_mass".to_owned(), Dist::Uniform { low: 2.0e4, high: 2.17e5 })]),
        }
    }
}

/// Spectrum of the along-wind turbulence (`docs/model.md`, "Disturbances").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Spectrum {
    /// No turbulence: the wind is its mean.
    None,
    /// Dryden's along-wind spectrum (MIL-F-8785C, MIL-HDBK-1797):
    /// `S(f) = 4 σ² T / (1 + (2π f T)²)`, `T = L / U`.
    Dryden,
    /// Kaimal's along-wind spectrum (Kaimal et al. 1972, IEC 61400-1 ed. 3
    /// annex B): `S(f) = 4 σ² T / (1 + 6 f T)^(5/3)`, `T = L / U`.
    Kaimal,
}

impl Spectrum {
    /// The name a config gives it.
    pub fn name(self) -> &'static str {
        match self {
            Spectrum::None => "none",
            Spectrum::Dryden => "dryden",
            Spectrum::Kaimal => "kaimal",
        }
    }
}

/// `[disturbance.wind]`: a horizontal wind on the payload and the hook.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindConfig {
    /// Mean wind speed `U` at the payload [m/s], drawn per episode. Default
    /// `0` (no wind).
    pub mean_speed: Dist,
    /// Direction the mean wind blows *toward* [rad], in the building frame
    /// (from the `φ = 0` bridge direction, positive towards `+φ`), drawn per
    /// episode; the meteorological "from" direction is this plus π.
    /// Default `U(−π, π)`.
    pub direction: Dist,
    /// Spectrum of the along-wind turbulence. Default `none`.
    pub spectrum: Spectrum,
    /// Turbulence intensity `σ_u / U` (the standard deviation of the
    /// along-wind gusts over the mean speed). Default `0.15` (IEC 61400-1's
    /// class B reference intensity 0.14 at 15 m/s, rounded up for the
    /// lower speeds at which cranes work).
    pub intensity: f64,
    /// Turbulence length scale `L` [m]; required by a spectrum. No default:
    /// MIL-HDBK-1797 gives Dryden's `L_u = h / (0.177 + 0.000823 h)^1.2` (in
    /// ft) at low altitude `h`, IEC 61400-1 Kaimal's `L_u = 8.1 Λ`,
    /// `Λ = 0.7 z` below 60 m (283.5 m at 50 m height).
    pub length_scale: Option<f64>,
    /// Air density ρ [kg/m³]. Default `1.225` (ISA sea level, 15 °C).
    pub air_density: f64,
    /// Drag coefficient of the payload. Default `1.1`: a sharp-edged bluff
    /// body, whose drag hardly depends on the Reynolds number (a cube 1.05,
    /// a short box 1.0–1.2; Hoerner, *Fluid-Dynamic Drag*, 1965, ch. 3).
    pub payload_drag_coefficient: f64,
    /// Projected area of the payload normal to the wind [m²]. Default `6.0`:
    /// a ~100 t reactor component, about 2 m across and 3 m long.
    pub payload_area: f64,
    /// Drag coefficient of the hook block. Default `1.2` (a bluff block).
    pub hook_drag_coefficient: f64,
    /// Projected area of the hook block [m²]. Default `1.0`, a sixth of the
    /// payload's.
    pub hook_area: f64,
}

impl Default for WindConfig {
    fn default() -> Self {
        Self {
            mean_speed: Dist::Fixed(0.0),
            direction: Dist::Uniform { low: -std::f64::consts::PI, high: std::f64::consts::PI },
            spectrum: Spectrum::None,
            intensity: 0.15,
            length_scale: None,
            air_density: 1.225,
            payload_drag_coefficient: 1.1,
            payload_area: 6.0,
            hook_drag_coefficient: 1.2,
            hook_area: 1.0,
        }
    }
}

impl WindConfig {
    /// Whether any episode can have wind (a mean speed above zero).
    pub fn enabled(&self) -> bool {
        self.mean_speed.support().1 > 0.0
    }
}

/// `[disturbance.push]`: horizontal impulses on the payload at the times of
/// a Poisson process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PushConfig {
    /// Mean number of pushes per second [1/s]. Default `0` (no pushes).
    pub rate: f64,
    /// Magnitude of each push's impulse [N·s], drawn per push. Default
    /// `U(1000, 10000)`: 1–10 cm/s of a 100 t payload's speed, a swing of
    /// up to 0.01 rad (the swing tolerance) on a 10 m rope.
    pub magnitude: Dist,
    /// Horizontal direction of each push [rad], in the building frame as
    /// the wind's, drawn per push. Default `U(−π, π)`.
    pub direction: Dist,
}

impl Default for PushConfig {
    fn default() -> Self {
        Self {
            rate: 0.0,
            magnitude: Dist::Uniform { low: 1000.0, high: 10000.0 },
            direction: Dist::Uniform { low: -std::f64::consts::PI, high: std::f64::consts::PI },
        }
    }
}

/// `[disturbance]`: what pushes the payload besides the drives. Both parts
/// are off by default, and then draw nothing: every config without them
/// runs bit for bit as before.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DisturbanceConfig {
    /// Wind. Default [`WindConfig::default`]: none.
    pub wind: WindConfig,
    /// Pushes. Default [`PushConfig::default`]: none.
    pub push: PushConfig,
}
