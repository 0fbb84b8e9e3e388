//! Physical parameters of the crane and its drives.
//!
//! [`CraneParams`] holds the rigid-body and limit parameters of one episode
//! (`docs/model.md`, "Parameters"); [`DriveParams`] the speed-reference
//! drive of one axis. Their `impl Default` blocks are the one table of
//! defaults: the polar crane of a ~1000 MW plant (the study's Table 1),
//! mirrored by the preset `env/presets/polar_crane.toml` (a test checks they
//! agree).
//!
//! Choices where the study is silent (masses, accelerations) are documented
//! on the field.

use serde::de::{MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};

use crate::error::{CraneError, Result};
use crate::model::modes::pendulum_frequencies;

/// Rigid-body, geometry, limit and damping parameters (SI units).
///
/// Field names are those of the `[crane]` section of a config and of the
/// `params` dict of `cranegym.simulate`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CraneParams {
    /// Bridge moment of inertia about the slew axis, without trolley and
    /// payload [kg·m²]. Default `4.41e7`: a 300 t bridge as a uniform 42 m
    /// beam turning about its centre, `m L² / 12`.
    pub bridge_inertia: f64,
    /// Trolley mass, hoist winch included [kg]. Default `8.0e4` (80 t).
    pub trolley_mass: f64,
    /// Payload mass, hook and lifting beam included [kg]. Default `1.0e5`
    /// (100 t, about half the 217 t rated load of the main hoist).
    pub payload_mass: f64,
    /// Hoist equivalent mass: drum, gearbox and motor inertia reflected to the
    /// rope, `J_drive (i / r_drum)²` [kg]. Default `5.0e3`.
    pub hoist_mass: f64,
    /// Gravitational acceleration [m/s²]. Default `9.81`.
    pub gravity: f64,
    /// Radius of the circular rail, where the bridge speed limit is specified
    /// [m]. Default `21.0` (42 m span).
    pub rail_radius: f64,
    /// Trolley end stop nearest to (or across) the slew axis: signed distance
    /// from the axis [m]. Default `-19.0`.
    pub trolley_min: f64,
    /// Outer trolley end stop [m]. Default `19.0`.
    pub trolley_max: f64,
    /// Shortest rope (upper hook limit), suspension point to payload centre
    /// [m]. Default `2.0`.
    pub rope_min: f64,
    /// Longest rope (lower hook limit) [m]. Default `44.0`: `rope_min` plus the
    /// 42 m lifting range.
    pub rope_max: f64,
    /// Viscous swing damping about the suspension point, on each swing angle
    /// [N·m·s/rad]. Default `0.0` (undamped, as in the study).
    pub swing_damping: f64,
    /// Viscous friction of the slew drive [N·m·s/rad]. Default `0.0`.
    pub slew_damping: f64,
    /// Viscous friction of the trolley drive [N·s/m]. Default `0.0`.
    pub trolley_damping: f64,
    /// Viscous friction of the hoist [N·s/m]. Default `0.0`.
    pub hoist_damping: f64,
    /// Mass of the hook block [kg], `>= 0`. Default `0.0`. Without rigging
    /// (`rigging_length = 0`) it hangs with the payload at the rope's end, a
    /// single pendulum of mass `payload_mass + hook_mass`; with rigging it is
    /// the upper mass of the double pendulum (`docs/model.md`, "Hook block
    /// and rigging").
    pub hook_mass: f64,
    /// Length of the rigging (slings, lifting beam) from the hook block to
    /// the payload's centre [m], in `[0, MAX_RIGGING_LENGTH]`. Default `0.0`:
    /// no rigging, today's single pendulum. Above 0 the payload swings
    /// on its own below the hook (a double pendulum), which needs
    /// `hook_mass > 0`.
    pub rigging_length: f64,
}

/// Longest rigging the model accepts [m] (`crane.rigging_length`): 20 m,
/// beyond the longest sling sets of heavy lifts (a few metres to about 15 m);
/// the hook model's fast mode is then still well above the slow one.
pub const MAX_RIGGING_LENGTH: f64 = 20.0;

impl Default for CraneParams {
    fn default() -> Self {
        Self {
            bridge_inertia: 4.41e7,
            trolley_mass: 8.0e4,
            payload_mass: 1.0e5,
            hoist_mass: 5.0e3,
            gravity: 9.81,
            rail_radius: 21.0,
            trolley_min: -19.0,
            trolley_max: 19.0,
            rope_min: 2.0,
            rope_max: 44.0,
            swing_damping: 0.0,
            slew_damping: 0.0,
            trolley_damping: 0.0,
            hoist_damping: 0.0,
            hook_mass: 0.0,
            rigging_length: 0.0,
        }
    }
}

/// Generates by-name access to the `f64` fields of a parameter struct, for
/// randomization and the `simulate` dict: one list of names, no stringly
/// duplicated match arms elsewhere.
macro_rules! named_fields {
    ($ty:ty { $($field:ident),+ $(,)? }) => {
        impl $ty {
            /// Names of all fields, in declaration order.
            pub const NAMES: &'static [&'static str] = &[$(stringify!($field)),+];

            /// Mutable access to a field by name; `None` for unknown names.
            pub fn field_mut(&mut self, name: &str) -> Option<&mut f64> {
                match name {
                    $(stringify!($field) => Some(&mut self.$field),)+
                    _ => None,
                }
            }

            /// A field by name; `None` for unknown names.
            pub fn field(&self, name: &str) -> Option<f64> {
                match name {
                    $(stringify!($field) => Some(self.$field),)+
                    _ => None,
                }
            }
        }
    };
}

named_fields!(CraneParams {
    bridge_inertia,
    trolley_mass,
    payload_mass,
    hoist_mass,
    gravity,
    rail_radius,
    trolley_min,
    trolley_max,
    rope_min,
    rope_max,
    swing_damping,
    slew_damping,
    trolley_damping,
    hoist_damping,
    hook_mass,
    rigging_length,
});

impl CraneParams {
    /// Sets a field by name, with a clear error for unknown names.
    pub fn set(&mut self, name: &str, value: f64) -> Result<()> {
        match self.field_mut(name) {
            Some(slot) => {
                *slot = value;
                Ok(())
            }
            None => Err(CraneError::UnknownName { kind: "crane parameter", name: name.to_owned(), expected: Self::NAMES.join(", ") }),
        }
    }

    /// Checks every field; the error names the field, the value and the range.
    pub fn validate(&self) -> Result<()> {
        for name in Self::NAMES {
            let value = self.field(name).unwrap_or(f64::NAN);
            if !value.is_finite() {
                return Err(CraneError::invalid(format!("crane.{name}"), value, "a finite number"));
            }
        }
        positive("crane.bridge_inertia", self.bridge_inertia)?;
        positive("crane.trolley_mass", self.trolley_mass)?;
        positive("crane.payload_mass", self.payload_mass)?;
        positive("crane.hoist_mass", self.hoist_mass)?;
        positive("crane.gravity", self.gravity)?;
        positive("crane.rail_radius", self.rail_radius)?;
        positive("crane.rope_min", self.rope_min)?;
        for name in ["swing_damping", "slew_damping", "trolley_damping", "hoist_damping"] {
            let value = self.field(name).unwrap_or(f64::NAN);
            if value < 0.0 {
                return Err(CraneError::invalid(format!("crane.{name}"), value, "a damping >= 0"));
            }
        }
        if self.trolley_max <= self.trolley_min {
            return Err(CraneError::invalid(
                "crane.trolley_max",
                self.trolley_max,
                format!("a value > trolley_min = {}", self.trolley_min),
            ));
        }
        if self.rope_max <= self.rope_min {
            return Err(CraneError::invalid("crane.rope_max", self.rope_max, format!("a value > rope_min = {}", self.rope_min)));
        }
        self.validate_rigging()
    }

    /// The hook block and rigging: a hook mass `>= 0`, a rigging length in
    /// `[0, MAX_RIGGING_LENGTH]`, and a hook mass `> 0` under rigging (a
    /// massless hook leaves the double pendulum's mass matrix singular).
    fn validate_rigging(&self) -> Result<()> {
        if self.hook_mass < 0.0 {
            return Err(CraneError::invalid("crane.hook_mass", self.hook_mass, "a mass >= 0 kg"));
        }
        if !(0.0..=MAX_RIGGING_LENGTH).contains(&self.rigging_length) {
            return Err(CraneError::invalid(
                "crane.rigging_length",
                self.rigging_length,
                format!("a length in [0, {MAX_RIGGING_LENGTH}] m (0: no rigging)"),
            ));
        }
        if self.rigging_length > 0.0 && self.hook_mass <= 0.0 {
            return Err(CraneError::invalid(
                "crane.hook_mass",
                self.hook_mass,
                format!("a mass > 0 kg under rigging (rigging_length = {} m)", self.rigging_length),
            ));
        }
        Ok(())
    }

    /// Mass at the rope's end in the single-pendulum model,
    /// `payload_mass + hook_mass` [kg] (`payload_mass` itself by default).
    #[inline(always)]
    pub fn suspended_mass(&self) -> f64 {
        self.payload_mass + self.hook_mass
    }

    /// The hook model's fast swing frequency at the shortest rope [rad/s]
    /// (`docs/model.md`, "Hook block and rigging"), the fastest motion the
    /// integrator must resolve; `None` without rigging.
    pub fn fastest_hook_mode(&self) -> Option<f64> {
        self.has_rigging()
            .then(|| pendulum_frequencies(self.hook_mass, self.payload_mass, self.rope_min, self.rigging_length, self.gravity).1)
    }

    /// Checks that the hook model can resolve its fast mode at the shortest
    /// rope within [`crate::limits::MAX_SUBSTEPS`] substeps per control
    /// period `dt` (the step takes as many as it needs,
    /// [`crate::model::dynamics::hook`]'s `substeps`, with
    /// [`crate::limits::MIN_SUBSTEPS_PER_SWING`] per period as for the single
    /// pendulum); the error blames `dt`.
    pub(crate) fn validate_hook_resolution(&self, dt: f64) -> Result<()> {
        let Some(omega) = self.fastest_hook_mode() else { return Ok(()) };
        let period = std::f64::consts::TAU / omega;
        let remedy = "lower dt (the hook model takes up to limits::MAX_SUBSTEPS substeps where its fast swing needs them)";
        crate::limits::check_resolves(dt, crate::limits::MAX_SUBSTEPS, period, remedy, || {
            format!(
                "period of the hook block's fast swing ({period:.4} s at rope_min = {} m, rigging_length = {} m, hook_mass = {} kg, \
                 payload_mass = {} kg)",
                self.rope_min, self.rigging_length, self.hook_mass, self.payload_mass
            )
        })
    }

    /// Whether the payload hangs on rigging below the hook (the 7-coordinate
    /// hook model of `docs/model.md`, "Hook block and rigging").
    #[inline(always)]
    pub fn has_rigging(&self) -> bool {
        self.rigging_length > 0.0
    }
}

fn positive(field: &str, value: f64) -> Result<()> {
    if value > 0.0 { Ok(()) } else { Err(CraneError::invalid(field, value, "a finite number > 0")) }
}

/// How a drive acts on its axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DriveKind {
    /// Speed-controlled drive that tracks its reference regardless of load:
    /// the axis acceleration is an input and only the swing rows of the
    /// equations of motion are solved (`docs/model.md`, "Drives").
    Kinematic,
    /// The drive produces a saturated force or torque and all coupled rows are
    /// solved, so payload and trolley masses matter.
    Force,
}

impl DriveKind {
    /// Parses `"kinematic"` or `"force"`.
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "kinematic" => Ok(Self::Kinematic),
            "force" => Ok(Self::Force),
            other => Err(CraneError::UnknownName { kind: "drive kind", name: other.to_owned(), expected: "kinematic, force".to_owned() }),
        }
    }
}

/// The three driven axes, in the order of `inputs` and actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    /// Bridge slew `φ` (rad).
    Slew = 0,
    /// Trolley travel `r` (m).
    Trolley = 1,
    /// Hoist, rope length `l` (m).
    Hoist = 2,
}

impl Axis {
    /// All axes in input order.
    pub const ALL: [Axis; 3] = [Axis::Slew, Axis::Trolley, Axis::Hoist];

    /// Index of the axis in per-axis arrays (`inputs`, actions, drive
    /// states) and of its coordinate in `q`: `φ`, `r`, `l` are `q[0..3]`.
    #[inline(always)]
    pub fn index(self) -> usize {
        self as usize
    }

    /// Config and log name of the axis.
    pub fn name(self) -> &'static str {
        match self {
            Axis::Slew => "slew",
            Axis::Trolley => "trolley",
            Axis::Hoist => "hoist",
        }
    }
}

/// One axis' speed-reference drive.
///
/// Units follow the axis: rad, rad/s, rad/s², N·m for the slew; m, m/s,
/// m/s², N for trolley and hoist.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveParams {
    /// Kinematic (speed follows the reference) or force (PI speed loop,
    /// saturated force or torque).
    pub kind: DriveKind,
    /// Speed at full reference (action ±1) [m/s or rad/s].
    pub max_speed: f64,
    /// Acceleration limit of the speed ramp [m/s² or rad/s²].
    pub max_accel: f64,
    /// Force or torque limit of a force drive [N or N·m]; unused by a
    /// kinematic drive.
    pub max_force: f64,
    /// First-order time constant with which the speed (kinematic) or the
    /// speed setpoint (force) follows the reference [s]; must be at least one
    /// integration substep.
    pub time_constant: f64,
    /// Speed-loop bandwidth of a force drive [rad/s]; the PI gains place both
    /// closed-loop poles there (critical damping) for the axis' rigid inertia
    /// with the payload measured by the load cell at the start of the episode.
    pub bandwidth: f64,
}

impl DriveParams {
    /// Default slew drive: 20 m/min at the 21 m rail (Table 1), 0.1 m/s² at
    /// the rail, 9e5 N·m: 1.5 times the torque that accelerates the rated
    /// load at 16 m radius, the margin left for the swing's reaction.
    pub fn default_slew() -> Self {
        Self {
            kind: DriveKind::Force,
            max_speed: 20.0 / 60.0 / 21.0,
            max_accel: 0.1 / 21.0,
            max_force: 9.0e5,
            time_constant: 0.5,
            bandwidth: 3.0,
        }
    }

    /// Default trolley drive: 10 m/min (Table 1), 0.1 m/s², 40 kN: 1.35
    /// times the force that accelerates trolley and rated load, so that the
    /// swing's reaction `m2 g θ` saturates it only near rated load.
    pub fn default_trolley() -> Self {
        Self { kind: DriveKind::Force, max_speed: 10.0 / 60.0, max_accel: 0.1, max_force: 4.0e4, time_constant: 0.5, bandwidth: 3.0 }
    }

    /// Default hoist drive: 10 m/min (Table 1), 0.1 m/s², kinematic; 2.5 MN
    /// holds the rated 217 t if it is switched to a force drive.
    pub fn default_hoist() -> Self {
        Self { kind: DriveKind::Kinematic, max_speed: 10.0 / 60.0, max_accel: 0.1, max_force: 2.5e6, time_constant: 0.5, bandwidth: 3.0 }
    }

    /// Checks the drive; `axis` names it in errors.
    pub fn validate(&self, axis: Axis, substep: f64) -> Result<()> {
        let name = axis.name();
        for (field, value) in
            [("max_speed", self.max_speed), ("max_accel", self.max_accel), ("max_force", self.max_force), ("bandwidth", self.bandwidth)]
        {
            positive(&format!("drives.{name}.{field}"), value)?;
        }
        if !(self.time_constant >= substep && self.time_constant.is_finite()) {
            return Err(CraneError::invalid(
                format!("drives.{name}.time_constant"),
                self.time_constant,
                format!("a time constant >= the integration substep sim.dt / sim.substeps = {substep} s (or a finer substep)"),
            ));
        }
        // RK4 on the PI loop's poles at -bandwidth stays accurate for
        // bandwidth · h well below its stability bound of 2.78.
        if self.bandwidth * substep > 0.5 {
            return Err(CraneError::invalid(
                format!("drives.{name}.bandwidth"),
                self.bandwidth,
                format!(
                    "a bandwidth <= 0.5 / substep = {} rad/s at the substep sim.dt / sim.substeps = {substep} s (or a finer substep)",
                    0.5 / substep
                ),
            ));
        }
        Ok(())
    }
}

/// The drives of the three axes. A drive's table may be partial, like every
/// other table of a config: its missing keys take that axis' default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveSet {
    /// Bridge slew drive. Default [`DriveParams::default_slew`].
    #[serde(deserialize_with = "slew_over_default")]
    pub slew: DriveParams,
    /// Trolley drive. Default [`DriveParams::default_trolley`].
    #[serde(deserialize_with = "trolley_over_default")]
    pub trolley: DriveParams,
    /// Hoist drive. Default [`DriveParams::default_hoist`].
    #[serde(deserialize_with = "hoist_over_default")]
    pub hoist: DriveParams,
}

fn slew_over_default<'de, D: Deserializer<'de>>(table: D) -> std::result::Result<DriveParams, D::Error> {
    table.deserialize_map(OverDefault(DriveParams::default_slew()))
}

fn trolley_over_default<'de, D: Deserializer<'de>>(table: D) -> std::result::Result<DriveParams, D::Error> {
    table.deserialize_map(OverDefault(DriveParams::default_trolley()))
}

fn hoist_over_default<'de, D: Deserializer<'de>>(table: D) -> std::result::Result<DriveParams, D::Error> {
    table.deserialize_map(OverDefault(DriveParams::default_hoist()))
}

/// The keys of a drive's table (unknown ones are refused with this list).
#[derive(Deserialize)]
#[serde(field_identifier, rename_all = "snake_case")]
enum DriveKey {
    Kind,
    MaxSpeed,
    MaxAccel,
    MaxForce,
    TimeConstant,
    Bandwidth,
}

/// Reads a drive's table over an axis' default: serde's `#[serde(default)]`
/// takes one default per type, and the three axes have their own.
struct OverDefault(DriveParams);

impl<'de> Visitor<'de> for OverDefault {
    type Value = DriveParams;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a drive table")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut table: A) -> std::result::Result<DriveParams, A::Error> {
        let mut drive = self.0;
        while let Some(key) = table.next_key()? {
            match key {
                DriveKey::Kind => drive.kind = table.next_value()?,
                DriveKey::MaxSpeed => drive.max_speed = table.next_value()?,
                DriveKey::MaxAccel => drive.max_accel = table.next_value()?,
                DriveKey::MaxForce => drive.max_force = table.next_value()?,
                DriveKey::TimeConstant => drive.time_constant = table.next_value()?,
                DriveKey::Bandwidth => drive.bandwidth = table.next_value()?,
            }
        }
        Ok(drive)
    }
}

impl Default for DriveSet {
    fn default() -> Self {
        Self { slew: DriveParams::default_slew(), trolley: DriveParams::default_trolley(), hoist: DriveParams::default_hoist() }
    }
}

impl std::ops::Index<Axis> for DriveSet {
    type Output = DriveParams;

    #[inline(always)]
    fn index(&self, axis: Axis) -> &DriveParams {
        match axis {
            Axis::Slew => &self.slew,
            Axis::Trolley => &self.trolley,
            Axis::Hoist => &self.hoist,
        }
    }
}

impl DriveSet {
    /// The drives in axis order.
    pub fn axes(&self) -> [&DriveParams; 3] {
        Axis::ALL.map(|axis| &self[axis])
    }

    /// The drive kinds in axis order.
    pub fn kinds(&self) -> [DriveKind; 3] {
        Axis::ALL.map(|axis| self[axis].kind)
    }
}
