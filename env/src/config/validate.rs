//! Validation: the checks that need the whole merged document (ranges,
//! the step's resolution of the shortest rope's swing, the drives against the
//! heaviest payload, the reach of the task's distributions), and
//! [`ValidConfig`], the proof that they passed.

use crate::config::dist::Dist;
use crate::error::{CraneError, Result};
use crate::limits::{MAX_EPISODE_STEPS, MAX_PLAN_POOL, validate_resolution, validate_step};
use crate::model::dynamics::BETA_LIMIT;
use crate::model::params::{Axis, CraneParams, DriveKind};

use super::{ActionAxes, EnvConfig, ResidualBase, Spectrum};

/// An [`EnvConfig`] that passed [`EnvConfig::validate`]; only `validate`
/// makes one ([`EnvConfig::load`] and [`EnvConfig::from_toml_str`] return
/// one). Batches and evaluations take it, so a config is checked once, when
/// it is loaded, however many batches it builds. It reads as the
/// [`EnvConfig`] it holds; [`ValidConfig::into_inner`] gives that back to
/// edit (and validate again).
#[derive(Debug, Clone, PartialEq)]
pub struct ValidConfig(EnvConfig);

impl ValidConfig {
    /// The configuration, to edit.
    pub fn into_inner(self) -> EnvConfig {
        self.0
    }
}

impl std::ops::Deref for ValidConfig {
    type Target = EnvConfig;

    fn deref(&self) -> &EnvConfig {
        &self.0
    }
}

impl EnvConfig {
    /// Checks every section; the error names the field, value and range.
    /// The checked config is what batches and evaluations take.
    pub fn validate(self) -> Result<ValidConfig> {
        self.check()?;
        Ok(ValidConfig(self))
    }

    /// The checks of [`EnvConfig::validate`], which span sections: ranges,
    /// the step's resolution of the swing, the drives against the payloads,
    /// and the reach of the task's distributions.
    fn check(&self) -> Result<()> {
        self.crane.validate()?;
        // Before the checks that read the supports: a drawn parameter out of
        // its own range is named as such, not as the step it cannot resolve.
        self.validate_randomize()?;
        validate_step(self.sim.dt, self.sim.substeps).map_err(|e| prefix(e, "sim."))?;
        // The shortest rope and strongest gravity any episode may draw.
        let ((rope_min, _), (_, gravity)) = (self.support("rope_min"), self.support("gravity"));
        validate_resolution(self.sim.dt, self.sim.substeps, rope_min, gravity).map_err(|e| prefix(e, "sim."))?;
        // The hook block's fastest swing any episode may draw: the lightest
        // hook on the shortest rigging under the heaviest payload.
        let mut fastest = self.crane;
        (fastest.rope_min, fastest.gravity) = (rope_min, gravity);
        (fastest.hook_mass, fastest.payload_mass, fastest.rigging_length) =
            (self.support("hook_mass").0, self.support("payload_mass").1, self.support("rigging_length").0);
        if fastest.hook_mass > 0.0 {
            // (A massless hook under rigging is refused by name below.)
            fastest.validate_hook_resolution(self.sim.dt).map_err(|e| prefix(e, "sim."))?;
        }
        self.validate_drives()?;
        self.validate_task()?;
        self.validate_wind()?;
        self.validate_push()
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
        if self.drives.hoist.kind == DriveKind::Force {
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
            // The hook model's coordinates exist in every episode or in none
            // (the observation's size is fixed for a config).
            if name == "rigging_length" && low <= 0.0 && high > 0.0 {
                return Err(CraneError::invalid(
                    field,
                    format!("a distribution over [{low}, {high}] m"),
                    "rigging lengths all > 0 (the hook model in every episode) or all 0",
                ));
            }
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
            ("task.anemometer.noise", t.anemometer.noise),
            ("task.anemometer.averaging_time", t.anemometer.averaging_time),
            ("task.error_filter.time_constant", t.error_filter.time_constant),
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
        if t.anemometer.delay > 100 {
            return Err(CraneError::invalid("task.anemometer.delay", t.anemometer.delay, "at most 100 control periods"));
        }
        if t.residual.plan_pool > MAX_PLAN_POOL {
            return Err(CraneError::invalid("task.residual.plan_pool", t.residual.plan_pool, format!("at most {MAX_PLAN_POOL} scenarios")));
        }
        if t.residual.base != ResidualBase::Operator && t.axes != ActionAxes::SlewTrolley {
            return Err(CraneError::invalid(
                "task.residual.base",
                format!("{:?}", t.residual.base),
                "the operator with task.axes = \"all\" (the plans command the slew and the trolley)",
            ));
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
        t.residual.shaper_spec()?;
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

/// Largest mean wind speed a config may draw [m/s]: twice a hurricane's
/// 50 m/s, a bound against unit slips (km/h for m/s) rather than physics.
pub(crate) const MAX_WIND_SPEED: f64 = 100.0;

/// Largest impulse of one push [N·s]: 100 m/s of a 100 t payload, far past
/// any contact, and small enough that the impulses of a period stay finite.
pub(crate) const MAX_PUSH: f64 = 1.0e7;

impl EnvConfig {
    /// `[disturbance.wind]`: the speeds, the turbulence's intensity and
    /// length scale, and the drag data.
    fn validate_wind(&self) -> Result<()> {
        let w = &self.disturbance.wind;
        w.mean_speed.validate("disturbance.wind.mean_speed")?;
        w.direction.validate("disturbance.wind.direction")?;
        within_range("disturbance.wind.mean_speed", &w.mean_speed, 0.0, MAX_WIND_SPEED, "speeds in [0, 100] m/s")?;
        for (field, value) in [
            ("disturbance.wind.air_density", w.air_density),
            ("disturbance.wind.payload_drag_coefficient", w.payload_drag_coefficient),
            ("disturbance.wind.payload_area", w.payload_area),
            ("disturbance.wind.hook_drag_coefficient", w.hook_drag_coefficient),
            ("disturbance.wind.hook_area", w.hook_area),
        ] {
            if !(value >= 0.0 && value.is_finite()) {
                return Err(CraneError::invalid(field, value, "a finite number >= 0"));
            }
        }
        if !(0.0..=1.0).contains(&w.intensity) {
            return Err(CraneError::invalid("disturbance.wind.intensity", w.intensity, "a ratio sigma_u / U in [0, 1]"));
        }
        if w.spectrum == Spectrum::None {
            return Ok(());
        }
        match w.length_scale {
            None => {
                return Err(CraneError::invalid(
                    "disturbance.wind.length_scale",
                    "none",
                    format!("a length scale > 0 m for spectrum = \"{}\" (or spectrum = \"none\")", w.spectrum.name()),
                ));
            }
            Some(l) if !(l > 0.0 && l.is_finite()) => {
                return Err(CraneError::invalid("disturbance.wind.length_scale", l, "a finite length scale > 0 m"));
            }
            Some(_) => {}
        }
        // Taylor's frozen turbulence turns the spatial spectrum into a
        // temporal one with the time scale L / U, which needs U > 0.
        let (slowest, _) = w.mean_speed.support();
        if slowest <= 0.0 {
            return Err(CraneError::invalid(
                "disturbance.wind.mean_speed",
                slowest,
                "mean speeds > 0 m/s under a turbulence spectrum (its time scale is length_scale / mean_speed)",
            ));
        }
        Ok(())
    }

    /// `[disturbance.push]`: the rate and the distributions of a push.
    fn validate_push(&self) -> Result<()> {
        let p = &self.disturbance.push;
        let max_rate = 1.0 / self.sim.dt;
        if !(p.rate >= 0.0 && p.rate <= max_rate) {
            return Err(CraneError::invalid(
                "disturbance.push.rate",
                p.rate,
                format!("a rate in [0, 1 / sim.dt] = [0, {max_rate}] pushes per second"),
            ));
        }
        p.magnitude.validate("disturbance.push.magnitude")?;
        p.direction.validate("disturbance.push.direction")?;
        within_range("disturbance.push.magnitude", &p.magnitude, 0.0, MAX_PUSH, "impulses in [0, 1e7] N s")
    }
}

/// Every value of `dist` in `[low, high]`; `what` describes the range.
fn within_range(field: &str, dist: &Dist, low: f64, high: f64, what: &str) -> Result<()> {
    let (a, b) = dist.support();
    if a < low || b > high {
        return Err(CraneError::invalid(field, support_text(a, b), what.to_owned()));
    }
    Ok(())
}

fn within(field: &str, dist: &Dist, low: f64, high: f64, what: &str) -> Result<()> {
    let (a, b) = dist.support();
    if a < low || b > high {
        return Err(CraneError::invalid(field, support_text(a, b), format!("values within {what} [{low}, {high}]")));
    }
    Ok(())
}

/// The value a message quotes for a distribution of support `[a, b]`: the
/// number a fixed value was given as, the support of a drawn one.
fn support_text(a: f64, b: f64) -> String {
    if a == b { a.to_string() } else { format!("a distribution over [{a}, {b}]") }
}

fn prefix(error: CraneError, prefix: &str) -> CraneError {
    match error {
        CraneError::InvalidValue { field, value, expected } => {
            CraneError::InvalidValue { field: format!("{prefix}{field}"), value, expected }
        }
        other => other,
    }
}
