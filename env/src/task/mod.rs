//! The transfer-without-sway task (`docs/task.md`): observation, reward,
//! episode end.
//!
//! # Observation (`float32`, every entry in `[−1, 1]`, clipped)
//!
//! | index | name | definition |
//! |---|---|---|
//! | 0 | `trolley_radius` | `r / max(|trolley_min|, |trolley_max|)` |
//! | 1 | `trolley_error` | `(r* − r) / (trolley_max − trolley_min)` |
//! | 2 | `slew_error` | `wrap(φ* − φ) / π` |
//! | 3 | `slew_error_arc` | `r* wrap(φ* − φ) / (trolley_max − trolley_min)` |
//! | 4 | `rope_length` | `l̂ / rope_max` |
//! | 5 | `rope_error` | `(l* − l) / (rope_max − rope_min)` |
//! | 6 | `slew_speed` | `Ω / slew.max_speed` |
//! | 7 | `trolley_speed` | `ṙ / trolley.max_speed` |
//! | 8 | `hoist_speed` | `l̇ / hoist.max_speed` |
//! | 9 | `swing_radial` | `α / swing_limit` |
//! | 10 | `swing_tangential` | `β / swing_limit` |
//! | 11 | `swing_radial_rate` | `α̇ / (swing_limit √(g/l̂))` |
//! | 12 | `swing_tangential_rate` | `β̇ / (swing_limit √(g/l̂))` |
//! | 13 | `payload_error_radial` | target minus payload along `e_r`, `/ (trolley_max − trolley_min)` |
//! | 14 | `payload_error_tangential` | the same along `e_t` |
//! | 15 | `fine_trolley_error` | `tanh((r* − r) / fine_scale)` |
//! | 16 | `fine_slew_error_arc` | `tanh(r* wrap(φ* − φ) / fine_scale)` |
//! | 17 | `fine_payload_error_radial` | `tanh(e_r / fine_scale)` of entry 13 |
//! | 18 | `fine_payload_error_tangential` | `tanh(e_t / fine_scale)` of entry 14 |
//! | 19.. | `previous_action_*` | the speed references applied at the last step, as fractions of `max_speed` (2 or 3 entries; in residual mode the operator's command plus the correction) |
//! | next | `time_left` | `1 − steps / episode_steps` (`episode_steps = time_limit / dt`) |
//! | next, if `privileged` | `mass_ratio` | `m2 / (m1 + m2)` |
//! | next 4, with rigging | `payload_swing_radial`, `payload_swing_tangential`, `payload_swing_radial_rate`, `payload_swing_tangential_rate` | the payload's `α2, β2` and their rates, scaled as entries 9–12 |
//! | next 5, with a plan base (`residual.base`) | `plan_time_left`, `plan_position_error_slew`, `plan_position_error_trolley`, `plan_swing_error_slew`, `plan_swing_error_trolley` | the planned horizon's time left `/ time_limit`; the planned minus the measured position along each axis (the slew as an arc), `tanh(·/fine_scale)`, and hook or payload swing, `/ swing_limit` (zero where the scenario has no plan) |
//! | next 2, with `error_filter.enabled` | `filtered_payload_error_radial`, `filtered_payload_error_tangential` | entries 17 and 18 low-passed with time constant `error_filter.time_constant` |
//! | last 4, with `anemometer.enabled` | `wind_radial`, `wind_tangential`, `wind_mean_radial`, `wind_mean_tangential` | the anemometer's reading and its running mean along `e_r`, `e_t`, `/ wind_scale` |
//!
//! With rigging (`crane.rigging_length > 0` for some episode of the config,
//! `docs/model.md`, "Hook block and rigging") entries 9–12 are the hook's
//! swing (what a rope-angle sensor measures) and the last four the
//! payload's; the payload errors are the payload's.
//!
//! Swing angles and rates are those of the bridge frame; the rates are scaled
//! by the pendulum frequency so that a swing of amplitude `swing_limit` maps
//! to a unit circle in `(angle, rate)`. `l̂ = l (1 + e)` is the rope length
//! the controllers are told (`task.rope_estimate_error`, 0 by default); the
//! payload errors 13, 14, 17 and 18 are computed from it too, as a sensor
//! measuring the rope angle would. Entries 15–18 resolve the last
//! decimetres before the position tolerance, which the travel-wide scale of
//! entries 1, 3, 13 and 14 compresses to a few thousandths.
//!
//! The filtered errors (`task.error_filter`, `docs/task.md`, "Error
//! filter") estimate the steady part of the payload's offset: a swing
//! averages out of them, the deflection of a steady wind stays.
//! The anemometer's entries (`task.anemometer`, `docs/task.md`,
//! "Anemometer") are in the bridge frame at the current slew; `wind_scale`
//! is the largest mean wind speed the config draws times `1 + 3 σ_u / U`
//! (a three-sigma gust), 1 m/s without wind.
//!
//! # Reward
//!
//! Per step, in `[−1, w_v / W]`:
//! `r = −(w_t + w_p e_p + w_v e_v + w_s e_s + w_a e_a) / W`,
//! `W = w_t + w_p + w_v + w_s + w_a`, with
//! - `w_t`, a time cost: every step before success costs the same, so that
//!   the return measures the time to settle;
//! - `e_p = min(d / position_scale, 1)`, `d` the payload's horizontal distance
//!   to the target (the integral of the position error);
//! - `e_v = clamp((d − d_prev) / (v_max dt), −1, 1)`, the progress of the
//!   step, `v_max` the fastest the drives move the payload
//!   ([`payload_speed_scale`]). It is a potential-based shaping term
//!   (Ng, Harada & Russell 1999): its sum over an episode is fixed by the
//!   start and end distances, so it leaves the best policy unchanged while
//!   rewarding every step of approach — without it, a 10 Hz agent sees only
//!   the tiny per-step change of `e_p` on a minute-long move;
//! - `e_s = min((θ_eq / swing_scale)², 1)`, `θ_eq` the equivalent swing
//!   amplitude ([`equivalent_amplitude`]; with rigging
//!   [`rigged_amplitude`]), proportional to the square root of the swing
//!   energy;
//! - `e_a = Σ (a_t − a_{t−1})² / (4 n_axes)`, the action rate.
//!
//! Defaults: `w_p = w_v = w_s = 1`, `w_a = 0.2`, `position_scale = 10 m`,
//! `swing_scale = 0.02 rad`. On success `settle_bonus` (50) is added. A fault
//! costs `−(steps left)`, at least the worst return the rest of the episode
//! could have had, so ending an episode by a fault never pays.
//!
//! # Episode end
//! - **terminated / success**: payload within `position_tolerance` of the
//!   target, `θ_eq < swing_tolerance` and every drive at rest (below 5 % of
//!   its `max_speed`), held for `hold_time`;
//! - **terminated / end_stop**: the trolley reached an end stop;
//! - **terminated / swing_limit**: `max(|α|, |β|) > swing_limit` (with
//!   rigging, the largest of the hook's and the payload's four angles);
//! - **terminated / invalid_state**: the state left the model's domain;
//! - **truncated / time_limit**: `t >= time_limit`.
//!
//! The task's other parts live beside it: what is fixed for an episode
//! ([`episode`]), what a step advances ([`state`]) and the metrics of an
//! episode ([`metrics`]).

pub(crate) mod episode;
pub(crate) mod metrics;
pub(crate) mod state;

use std::f64::consts::PI;

use nalgebra::Vector3;

use crate::config::{ActionMode, EnvConfig, ResidualBase, Spectrum};
use crate::control::plan::base::PLAN_NAMES;
use crate::model::disturbance::{AnemometerReading, drag_forces, to_bridge};
use crate::model::dynamics::hook::{HookTrig, Rigging};
use crate::model::dynamics::{ALPHA, BETA, CraneState, L, PHI, R, SwingTrig, wrap_angle};
use crate::model::modes::slow_mode_shape;
use crate::model::params::{Axis, CraneParams};
use crate::task::episode::{Episode, Target};
use crate::task::state::EnvState;

crate::coded_enum! {
    /// Why an episode ended; the code is `info["cause"]`, the name that of
    /// infos and reports.
    #[derive(Default)]
    pub enum Cause: u8 {
        /// Not ended.
        #[default]
        Running = 0 => "running",
        /// Settled at the target.
        Success = 1 => "success",
        /// Time limit reached (truncation).
        TimeLimit = 2 => "time_limit",
        /// The trolley hit an end stop.
        EndStop = 3 => "end_stop",
        /// A swing angle exceeded the safety limit.
        SwingLimit = 4 => "swing_limit",
        /// The state left the model's domain (non-finite, |β| at the limit).
        InvalidState = 5 => "invalid_state",
    }
}

impl Cause {
    /// Whether the cause ends the episode by termination (not truncation).
    pub fn is_terminal(self) -> bool {
        matches!(self, Cause::Success | Cause::EndStop | Cause::SwingLimit | Cause::InvalidState)
    }
}

/// What the fixed observation entries read, computed once per step.
struct Reading<'a> {
    state: &'a CraneState,
    target: &'a Target,
    /// `wrap(φ* − φ)`.
    slew_error: f64,
    /// The rope length the controllers are told, `l̂`.
    rope: f64,
    /// `√(l̂/g)`: rates in units of the pendulum frequency.
    period_scale: f64,
    /// Target minus payload `(e_r, e_t)` on the told rope.
    payload_error: (f64, f64),
    /// The payload's swing below the hook (zero without rigging).
    rigging: Rigging,
}

/// One part of an [`observation_table!`] entry: its `scale` from a config,
/// or its `observed` value from a reading and the reciprocal of its scale
/// (clipped; through [`fine_tanh`] for a `fine` entry, whose scale is
/// `task.fine_scale`).
macro_rules! entry {
    (scale, coarse(|$c:pat_param| $scale:expr, |$r:pat_param| $value:expr), $config:ident) => {{
        let $c = $config;
        $scale
    }};
    (scale, fine(|$r:pat_param| $value:expr), $config:ident) => {
        $config.task.fine_scale
    };
    (observed, coarse(|$c:pat_param| $scale:expr, |$r:pat_param| $value:expr), $reading:ident, $inverse:ident) => {{
        let $r = $reading;
        bounded($value * $inverse)
    }};
    (observed, fine(|$r:pat_param| $value:expr), $reading:ident, $inverse:ident) => {{
        let $r = $reading;
        bounded(fine_tanh($value * $inverse))
    }};
}

/// Defines the observation table `mod $table` from one list of entries,
/// `name => coarse(|config| scale, |reading| value)` or
/// `name => fine(|reading| value)`: its `NAMES`, `LEN`, `scales` and
/// `write`, so that names, scales and values all come from the one list.
/// `write` is straight-line code inlined into [`observe`]: a table of
/// function pointers cost a call per entry (a quarter of an observation's
/// instructions, measured by callgrind).
macro_rules! observation_table {
    ($(#[$doc:meta])* mod $table:ident { $($name:literal => $kind:ident $args:tt),+ $(,)? }) => {
        $(#[$doc])*
        mod $table {
            use super::*;

            /// The entries' names, in order.
            pub(super) const NAMES: [&str; LEN] = [$($name),+];
            /// Number of entries.
            pub(super) const LEN: usize = [$($name),+].len();

            /// The scale each entry is divided by.
            pub(super) fn scales(config: &EnvConfig) -> [f64; LEN] {
                [$(entry!(scale, $kind $args, config)),+]
            }

            /// Writes the entries of `reading` into `out` in order, each
            /// times its `inverse` (the reciprocal of its scale).
            #[inline(always)]
            pub(super) fn write(reading: &Reading<'_>, inverse: &[f64; LEN], out: &mut [f32]) {
                // One slot and scale per entry: `out` holds `LEN` slots
                // (the caller's split), so every `next` is `Some`.
                let mut slots = out.iter_mut().zip(inverse);
                $(if let Some((slot, inverse)) = slots.next() {
                    *slot = entry!(observed, $kind $args, reading, inverse);
                })+
            }
        }
    };
}

observation_table! {
    /// The fixed observation entries in order (the table in the module docs).
    mod fixed {
        "trolley_radius" => coarse(|c| c.crane.trolley_min.abs().max(c.crane.trolley_max.abs()), |r| r.state.q[R]),
        "trolley_error" => coarse(|c| travel(c), |r| r.target.trolley - r.state.q[R]),
        "slew_error" => coarse(|_| PI, |r| r.slew_error),
        "slew_error_arc" => coarse(|c| travel(c), |r| r.target.trolley * r.slew_error),
        "rope_length" => coarse(|c| c.crane.rope_max, |r| r.rope),
        "rope_error" => coarse(|c| c.crane.rope_max - c.crane.rope_min, |r| r.target.rope - r.state.q[L]),
        "slew_speed" => coarse(|c| c.drives.slew.max_speed, |r| r.state.qd[PHI]),
        "trolley_speed" => coarse(|c| c.drives.trolley.max_speed, |r| r.state.qd[R]),
        "hoist_speed" => coarse(|c| c.drives.hoist.max_speed, |r| r.state.qd[L]),
        "swing_radial" => coarse(|c| c.task.swing_limit, |r| r.state.q[ALPHA]),
        "swing_tangential" => coarse(|c| c.task.swing_limit, |r| r.state.q[BETA]),
        "swing_radial_rate" => coarse(|c| c.task.swing_limit, |r| r.state.qd[ALPHA] * r.period_scale),
        "swing_tangential_rate" => coarse(|c| c.task.swing_limit, |r| r.state.qd[BETA] * r.period_scale),
        "payload_error_radial" => coarse(|c| travel(c), |r| r.payload_error.0),
        "payload_error_tangential" => coarse(|c| travel(c), |r| r.payload_error.1),
        "fine_trolley_error" => fine(|r| r.target.trolley - r.state.q[R]),
        "fine_slew_error_arc" => fine(|r| r.target.trolley * r.slew_error),
        "fine_payload_error_radial" => fine(|r| r.payload_error.0),
        "fine_payload_error_tangential" => fine(|r| r.payload_error.1),
    }
}

observation_table! {
    /// The payload's swing entries, observed (last) when the config has
    /// rigging, scaled as the swing entries of [`fixed`].
    mod payload {
        "payload_swing_radial" => coarse(|c| c.task.swing_limit, |r| r.rigging.angles[0]),
        "payload_swing_tangential" => coarse(|c| c.task.swing_limit, |r| r.rigging.angles[1]),
        "payload_swing_radial_rate" => coarse(|c| c.task.swing_limit, |r| r.rigging.rates[0] * r.period_scale),
        "payload_swing_tangential_rate" => coarse(|c| c.task.swing_limit, |r| r.rigging.rates[1] * r.period_scale),
    }
}

/// Whether a config's episodes have rigging (the hook model): the largest
/// `rigging_length` it can draw is above 0 (config validation refuses a
/// randomization that draws both 0 and more).
#[inline]
pub(crate) fn has_rigging(config: &EnvConfig) -> bool {
    config.support("rigging_length").1 > 0.0
}

/// The trolley's travel, `trolley_max − trolley_min`: the scale of the
/// position errors.
fn travel(config: &EnvConfig) -> f64 {
    config.crane.trolley_max - config.crane.trolley_min
}

/// Names of the observation entries for a config, in order.
pub fn observation_names(config: &EnvConfig) -> Vec<String> {
    let mut names: Vec<String> = fixed::NAMES.iter().map(|name| (*name).to_owned()).collect();
    for axis in ["slew", "trolley", "hoist"].iter().take(config.task.axes.count()) {
        names.push(format!("previous_action_{axis}"));
    }
    names.push("time_left".to_owned());
    if config.task.privileged {
        names.push("mass_ratio".to_owned());
    }
    if has_rigging(config) {
        names.extend(payload::NAMES.iter().map(|name| (*name).to_owned()));
    }
    if has_plan_base(config) {
        names.extend(PLAN_NAMES.iter().map(|name| (*name).to_owned()));
    }
    if config.task.error_filter.enabled {
        names.extend(ERROR_FILTER_NAMES.iter().map(|name| (*name).to_owned()));
    }
    if config.task.anemometer.enabled {
        names.extend(ANEMOMETER_NAMES.iter().map(|name| (*name).to_owned()));
    }
    names
}

/// Whether a residual env's base is a plan, whose entries it observes.
fn has_plan_base(config: &EnvConfig) -> bool {
    config.task.action_mode == ActionMode::Residual && config.task.residual.base != ResidualBase::Operator
}

/// The error filter's observation entries, with `task.error_filter.enabled`.
const ERROR_FILTER_NAMES: [&str; 2] = ["filtered_payload_error_radial", "filtered_payload_error_tangential"];

/// The anemometer's observation entries, last with `task.anemometer.enabled`.
const ANEMOMETER_NAMES: [&str; 4] = ["wind_radial", "wind_tangential", "wind_mean_radial", "wind_mean_tangential"];

/// Length of the observation vector for a config.
pub fn observation_size(config: &EnvConfig) -> usize {
    let t = &config.task;
    fixed::LEN
        + t.axes.count()
        + 1
        + usize::from(t.privileged)
        + if has_rigging(config) { payload::LEN } else { 0 }
        + if has_plan_base(config) { PLAN_NAMES.len() } else { 0 }
        + if t.error_filter.enabled { ERROR_FILTER_NAMES.len() } else { 0 }
        + if t.anemometer.enabled { ANEMOMETER_NAMES.len() } else { 0 }
}

/// The scale of the anemometer's entries [m/s] (the module docs): the
/// largest mean wind the config draws with a three-sigma gust, 1 m/s
/// without wind.
fn wind_scale(config: &EnvConfig) -> f64 {
    let wind = &config.disturbance.wind;
    let mean = wind.mean_speed.support().1;
    let gust = if wind.spectrum == Spectrum::None { 0.0 } else { 3.0 * wind.intensity };
    if mean > 0.0 { mean * (1.0 + gust) } else { 1.0 }
}

/// The largest swing angle [rad]: `max(|α|, |β|)`, with rigging over the
/// hook's and the payload's angles.
#[inline]
pub(crate) fn swing_angle(state: &CraneState, rigging: Option<&Rigging>) -> f64 {
    let hook = state.q[ALPHA].abs().max(state.q[BETA].abs());
    rigging.map_or(hook, |r| hook.max(r.angles[0].abs()).max(r.angles[1].abs()))
}

/// Control steps in a full episode, `time_limit / dt` rounded.
pub(crate) fn episode_steps(config: &EnvConfig) -> f64 {
    (config.task.time_limit / config.sim.dt).round()
}

/// Equivalent swing amplitude [rad]: the amplitude of a plane pendulum with
/// the same swing energy per unit mass relative to the suspension point,
/// `E = ½ l² (α̇² cos²β + β̇²) + g l (1 − cos α cos β) = 2 g l sin²(θ/2)`.
/// Exact for a free swing under a resting trolley; the residual-swing metric.
#[inline]
pub(crate) fn equivalent_amplitude(params: &CraneParams, state: &CraneState, trig: &SwingTrig) -> f64 {
    let l = state.q[L];
    let (ad, bd) = (state.qd[ALPHA], state.qd[BETA]);
    let cb = trig.cb;
    let kinetic = 0.5 * l * l * (ad * ad * cb * cb + bd * bd);
    let potential = params.gravity * l * (1.0 - trig.ca * cb);
    let ratio = ((kinetic + potential) / (2.0 * params.gravity * l)).max(0.0);
    2.0 * ratio.sqrt().min(1.0).asin()
}

/// Equivalent swing amplitude of the double pendulum [rad]
/// (`docs/task.md`, "Swing amplitude with rigging"): the amplitude `θ` of
/// the payload's angle about the suspension point in a pure slow-mode swing
/// of the same swing energy relative to the suspension point,
/// `E = T_rel + V_rel = 2 g C sin²(θ/2)`, `C = [m l c1² + m_p d c2²] (l + d)² / (l c1 + d c2)²`
/// with `(c1, c2)` the slow mode's shape. It tends to [`equivalent_amplitude`]
/// of mass `m_h + m_p` as `d → 0`.
pub(crate) fn rigged_amplitude(params: &CraneParams, state: &CraneState, rigging: &Rigging, trig: &HookTrig) -> f64 {
    let (l, d, g) = (state.q[L], params.rigging_length, params.gravity);
    let (m1, m2) = (params.hook_mass, params.payload_mass);
    let swing = |trig: &SwingTrig, ad: f64, bd: f64| {
        let SwingTrig { sa, ca, sb, cb } = *trig;
        // Velocity of the unit rope vector u(α, β) and the lift 1 − cα cβ.
        ([ca * cb * ad - sa * sb * bd, cb * bd, sa * cb * ad + ca * sb * bd], 1.0 - ca * cb)
    };
    let (u1, lift1) = swing(&trig.rope, state.qd[ALPHA], state.qd[BETA]);
    let (u2, lift2) = swing(&trig.sling, rigging.rates[0], rigging.rates[1]);
    let (mut v1, mut v2) = (0.0, 0.0);
    for i in 0..3 {
        v1 += (l * u1[i]) * (l * u1[i]);
        v2 += (l * u1[i] + d * u2[i]) * (l * u1[i] + d * u2[i]);
    }
    let energy = 0.5 * (m1 * v1 + m2 * v2) + g * ((m1 + m2) * l * lift1 + m2 * d * lift2);
    let (c1, c2) = slow_mode_shape(m1, m2, l, d, g);
    let reach = (l * c1 + d * c2) / (l + d);
    let stiffness = ((m1 + m2) * l * c1 * c1 + m2 * d * c2 * c2) / (reach * reach);
    let ratio = (energy / (2.0 * g * stiffness)).max(0.0);
    2.0 * ratio.sqrt().min(1.0).asin()
}

/// The swing amplitude the task scores: [`equivalent_amplitude`], about
/// the wind-deflected rest under a mean wind ([`deflected_amplitude`]), or
/// with rigging [`rigged_amplitude`] (about the vertical, wind or not).
#[inline]
pub(crate) fn swing_amplitude(
    params: &CraneParams,
    state: &CraneState,
    rigging: Option<(&Rigging, &SwingTrig)>,
    trig: &SwingTrig,
    equilibrium: Option<&Equilibrium>,
) -> f64 {
    match (rigging, equilibrium) {
        (Some((rigging, sling)), _) => rigged_amplitude(params, state, rigging, &HookTrig { rope: *trig, sling: *sling }),
        (None, Some(equilibrium)) => deflected_amplitude(state, trig, equilibrium),
        (None, None) => equivalent_amplitude(params, state, trig),
    }
}

/// Where a resting payload hangs in a steady wind (`docs/task.md`,
/// "Success under wind"): its rope along the resultant of the weight and
/// the drag at rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Equilibrium {
    /// Unit vector from the suspension point along the rope at rest, bridge
    /// components.
    pub rope: Vector3<f64>,
    /// The effective gravity `|m g e_z − F| / m` the swing oscillates
    /// under [m/s²].
    pub gravity: f64,
}

/// The payload's rest under the episode's mean wind `mean_wind` (building
/// frame [m/s]) at slew angle `slew`: the drag of the mean wind on the
/// resting payload and hook (`½ ρ C_d A U²` each, `env/src/model/disturbance.rs`)
/// against the weight of `payload_mass + hook_mass`. `None` without wind.
pub(crate) fn wind_equilibrium(config: &EnvConfig, params: &CraneParams, slew: f64, mean_wind: &Vector3<f64>) -> Option<Equilibrium> {
    if mean_wind.iter().all(|v| *v == 0.0) {
        return None;
    }
    let at_rest = Vector3::zeros();
    let drag = drag_forces(&config.disturbance.wind, to_bridge(*mean_wind, slew), at_rest, at_rest);
    let mass = params.payload_mass + params.hook_mass;
    let load = drag.payload + drag.hook - Vector3::new(0.0, 0.0, mass * params.gravity);
    let norm = load.norm();
    Some(Equilibrium { rope: load / norm, gravity: norm / mass })
}

/// [`equivalent_amplitude`] about a wind-deflected rest: the amplitude `θ`
/// about the rope's rest direction `u*` of a pendulum under the effective
/// gravity `g*`, from `E = ½ l² (α̇² cos²β + β̇²) + g* l (1 − u · u*) =
/// 2 g* l sin²(θ/2)`. The mean wind's pull is taken as steady; the gusts'
/// part of it moves the payload about this rest, and counts as swing.
pub(crate) fn deflected_amplitude(state: &CraneState, trig: &SwingTrig, equilibrium: &Equilibrium) -> f64 {
    let l = state.q[L];
    let (ad, bd) = (state.qd[ALPHA], state.qd[BETA]);
    let rope = Vector3::new(trig.sa * trig.cb, trig.sb, -trig.ca * trig.cb);
    let kinetic = 0.5 * l * l * (ad * ad * trig.cb * trig.cb + bd * bd);
    let potential = equilibrium.gravity * l * (1.0 - rope.dot(&equilibrium.rope));
    let ratio = ((kinetic + potential) / (2.0 * equilibrium.gravity * l)).max(0.0);
    2.0 * ratio.sqrt().min(1.0).asin()
}

/// Payload position error `target − payload` in bridge components
/// `(e_r, e_t)` [m]; with rigging, of the payload `d` below the hook.
#[inline]
pub(crate) fn payload_error(
    params: &CraneParams,
    state: &CraneState,
    sling: Option<&SwingTrig>,
    target: &Target,
    trig: &SwingTrig,
) -> (f64, f64) {
    payload_error_for_rope(params, state, sling, target, trig, state.q[L])
}

/// [`payload_error`] with the hook placed on a rope of length `rope`
/// under the trolley (the estimate a controller computes from the swing
/// angles and the rope length it is told).
#[inline]
pub(crate) fn payload_error_for_rope(
    params: &CraneParams,
    state: &CraneState,
    sling: Option<&SwingTrig>,
    target: &Target,
    trig: &SwingTrig,
    rope: f64,
) -> (f64, f64) {
    let (s, c) = libm::sincos(target.slew - state.q[PHI]);
    let mut x = state.q[R] + rope * trig.sa * trig.cb;
    let mut y = rope * trig.sb;
    if let Some(sling) = sling {
        let d = params.rigging_length;
        x += d * sling.sa * sling.cb;
        y += d * sling.sb;
    }
    (target.trolley * c - x, target.trolley * s - y)
}

/// The payload error a controller computes from the rope length it is told
/// (the state's own when the told length is the true one).
#[inline]
pub(crate) fn told_payload_error(episode: &Episode, state: &EnvState) -> (f64, f64) {
    if episode.rope_estimate_error == 0.0 {
        return state.payload_error;
    }
    let sling = state.rigging.as_ref().map(Rigging::swing_trig);
    let rope = episode.estimated_rope(&state.crane);
    payload_error_for_rope(&episode.params, &state.crane, sling.as_ref(), &episode.target, &state.crane.swing_trig(), rope)
}

/// The fine payload errors `tanh(ê / fine_scale)` of the observation
/// (entries 17 and 18), the input of `task.error_filter`.
#[inline]
pub(crate) fn fine_payload_error(config: &EnvConfig, episode: &Episode, state: &EnvState) -> [f64; 2] {
    let (er, et) = told_payload_error(episode, state);
    let scale = config.task.fine_scale;
    [fine_tanh(er / scale), fine_tanh(et / scale)]
}

/// Advances the error filter of `task.error_filter` by one control period
/// (no-op when it is off): `y += (1 − exp(−dt / T)) (x − y)`, the exact
/// discretisation of `T ẏ = x − y` for an input held over the period.
#[inline]
pub(crate) fn filter_errors(config: &EnvConfig, episode: &Episode, state: &mut EnvState) {
    let filter = &config.task.error_filter;
    if !filter.enabled {
        return;
    }
    let gain = -(-config.sim.dt / filter.time_constant).exp_m1();
    let input = fine_payload_error(config, episode, state);
    for (y, x) in state.error_filter.iter_mut().zip(input) {
        // A state outside the model's domain (NaN error) keeps the filter.
        if x.is_finite() {
            *y += gain * (x - *y);
        }
    }
}

/// Reciprocals of a config's observation scales ([`fixed`]), computed once
/// per batch so that an observation costs products, not divisions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ObservationScales {
    /// `1 / scale` of each fixed entry.
    inverse: [f64; fixed::LEN],
    /// `1 / scale` of each payload entry ([`payload`]); `None` without
    /// rigging.
    payload: Option<[f64; 4]>,
    /// `1 / episode_steps`.
    inverse_episode_steps: f64,
    /// `1 / wind_scale`.
    inverse_wind_scale: f64,
}

impl ObservationScales {
    /// The scales of `config`.
    pub(crate) fn new(config: &EnvConfig) -> Self {
        Self {
            inverse: fixed::scales(config).map(f64::recip),
            payload: has_rigging(config).then(|| payload::scales(config).map(f64::recip)),
            inverse_episode_steps: episode_steps(config).recip(),
            inverse_wind_scale: wind_scale(config).recip(),
        }
    }
}

/// Writes the observation of `state` and of the anemometer's reading (with
/// `task.anemometer.enabled`) into `out` (length [`observation_size`]).
pub(crate) fn observe(
    config: &EnvConfig,
    scales: &ObservationScales,
    episode: &Episode,
    state: &EnvState,
    anemometer: Option<&AnemometerReading>,
    out: &mut [f32],
) {
    let t = &config.task;
    let (params, target) = (&episode.params, &episode.target);
    let rope = episode.estimated_rope(&state.crane);
    let rigging = state.rigging.as_ref();
    let payload_error = told_payload_error(episode, state);
    let reading = Reading {
        state: &state.crane,
        target,
        slew_error: wrap_angle(target.slew - state.crane.q[PHI]),
        rope,
        period_scale: (rope / params.gravity).sqrt(),
        payload_error,
        rigging: rigging.copied().unwrap_or_default(),
    };
    let axes = t.axes.count();
    let (fixed_slots, rest) = out.split_at_mut(fixed::LEN);
    fixed::write(&reading, &scales.inverse, fixed_slots);
    for (slot, value) in rest.iter_mut().zip(state.previous_action.iter().take(axes)) {
        *slot = *value as f32;
    }
    rest[axes] = bounded(1.0 - f64::from(state.steps) * scales.inverse_episode_steps);
    let mut next = axes + 1;
    if t.privileged {
        rest[next] = (params.payload_mass / (params.payload_mass + params.trolley_mass)) as f32;
        next += 1;
    }
    if let Some(inverse) = &scales.payload {
        payload::write(&reading, inverse, &mut rest[next..]);
        next += payload::LEN;
    }
    if has_plan_base(config) {
        // Without a plan (the operator standing in) the entries stay zero.
        let slots = &mut rest[next..next + PLAN_NAMES.len()];
        match &state.plan {
            Some(plan) => plan.observe(config, state, slots),
            None => slots.fill(0.0),
        }
        next += PLAN_NAMES.len();
    }
    if t.error_filter.enabled {
        for (slot, value) in rest[next..].iter_mut().zip(state.error_filter) {
            *slot = bounded(value);
        }
        next += ERROR_FILTER_NAMES.len();
    }
    if let Some(anemometer) = anemometer {
        let slew = state.crane.q[PHI];
        let bridge = |v: [f64; 2]| to_bridge(Vector3::new(v[0], v[1], 0.0), slew);
        let (wind, mean) = (bridge(anemometer.wind), bridge(anemometer.mean));
        for (slot, value) in rest[next..].iter_mut().zip([wind.x, wind.y, mean.x, mean.y]) {
            *slot = bounded(value * scales.inverse_wind_scale);
        }
    }
}

/// `tanh x` of the fine entries, equal to libm's after rounding to `f32`
/// (the observation's type) at a fraction of its cost: libm's goes through
/// `expm1`, and four of them were a third of an observation. Below
/// `|x| = 10`, `(1 − e) / (1 + e)` with `e = exp(−2|x|)`, within 1e-14
/// relative of libm's (the `f32` observation resolves 6e-8); below
/// `|x| = 0.02`, where `1 − e` cancels, the Taylor series to `x⁹`
/// (Abramowitz & Stegun 4.5.64; the next term, `1382 x¹¹ / 155925`, is
/// below 1e-19 of `x` there). From `|x| = 10` on, `±1` without the `exp`:
/// there `1 − tanh |x| < 2 e^{−2|x|} < 5e-9`, under half the `f32` spacing
/// below 1 (`2^{−25}` = 3e-8), so both round to `±1`. NaN stays NaN.
#[inline]
pub(crate) fn fine_tanh(x: f64) -> f64 {
    let a = x.abs();
    let t = if a < 0.02 {
        let a2 = a * a;
        a * (1.0 - a2 * (1.0 / 3.0 - a2 * (2.0 / 15.0 - a2 * (17.0 / 315.0 - a2 * (62.0 / 2835.0)))))
    } else if a >= 10.0 {
        1.0
    } else {
        let e = (-2.0 * a).exp();
        (1.0 - e) / (1.0 + e)
    };
    t.copysign(x)
}

/// Clips to `[−1, 1]`; NaN (a state that left the model's domain) reads 0,
/// so an observation is never NaN.
#[inline]
pub(crate) fn bounded(value: f64) -> f32 {
    if value.is_nan() { 0.0 } else { value.clamp(-1.0, 1.0) as f32 }
}

/// Per-step reward terms and the in-tolerance flag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Assessment {
    /// Reward of the step, before bonus or fault penalty.
    pub reward: f64,
    /// Payload's horizontal distance to the target [m].
    pub position_error: f64,
    /// Equivalent swing amplitude [rad].
    pub swing_amplitude: f64,
    /// Target minus payload in bridge components `(e_r, e_t)` [m].
    pub payload_error: (f64, f64),
    /// Whether the success conditions are met now: both tolerances, and
    /// every drive at rest.
    pub in_tolerance: bool,
    /// The [`SwingTrig`] of the scored state's rope angles (the next step's
    /// first RK4 stage needs it again).
    pub trig: SwingTrig,
    /// With rigging, the [`SwingTrig`] of the payload's angles (needed
    /// again likewise).
    pub sling_trig: Option<SwingTrig>,
}

/// Scores a state after an action change `action_change = a_t − a_{t−1}`;
/// `previous_distance` is the payload's distance to the target before the
/// step [m].
pub(crate) fn assess(
    config: &EnvConfig,
    episode: &Episode,
    state: &CraneState,
    rigging: Option<&Rigging>,
    mean_wind: &Vector3<f64>,
    action_change: &[f64],
    previous_distance: f64,
) -> Assessment {
    let (params, target) = (&episode.params, &episode.target);
    let t = &config.task;
    let w = &t.reward;
    let trig = state.swing_trig();
    let sling_trig = rigging.map(Rigging::swing_trig);
    let (ex, ey) = payload_error(params, state, sling_trig.as_ref(), target, &trig);
    let position_error = (ex * ex + ey * ey).sqrt();
    let equilibrium = wind_equilibrium(config, params, state.q[PHI], mean_wind);
    let swing_amplitude = swing_amplitude(params, state, rigging.zip(sling_trig.as_ref()), &trig, equilibrium.as_ref());
    let e_p = (position_error / w.position_scale).min(1.0);
    let e_v = ((position_error - previous_distance) / (payload_speed_scale(config) * config.sim.dt)).clamp(-1.0, 1.0);
    let e_s = (swing_amplitude / w.swing_scale).powi(2).min(1.0);
    let e_a = action_change.iter().map(|d| d * d).sum::<f64>() / (4.0 * action_change.len() as f64);
    let total = w.time_weight + w.position_weight + w.progress_weight + w.swing_weight + w.action_rate_weight;
    Assessment {
        reward: -(w.time_weight + w.position_weight * e_p + w.progress_weight * e_v + w.swing_weight * e_s + w.action_rate_weight * e_a)
            / total,
        position_error,
        swing_amplitude,
        payload_error: (ex, ey),
        in_tolerance: position_error <= t.position_tolerance && swing_amplitude <= t.swing_tolerance && at_rest(config, state),
        trig,
        sling_trig,
    }
}

/// Speed below which a drive counts as at rest, relative to its `max_speed`:
/// 5 %, the creep a crane drive's zero-speed detection ignores (0.5 m/min on
/// the polar crane's trolley).
pub const AT_REST: f64 = 0.05;

/// Whether every axis moves slower than [`AT_REST`] of its `max_speed`.
#[inline]
pub(crate) fn at_rest(config: &EnvConfig, state: &CraneState) -> bool {
    Axis::ALL.iter().all(|&axis| state.qd[axis.index()].abs() <= AT_REST * config.drives[axis].max_speed)
}

/// The fastest the drives move the payload horizontally: trolley speed plus
/// slew speed at the outer end stop [m/s].
pub(crate) fn payload_speed_scale(config: &EnvConfig) -> f64 {
    let c = &config.crane;
    let d = &config.drives;
    d.trolley.max_speed + d.slew.max_speed * c.trolley_min.abs().max(c.trolley_max.abs())
}
