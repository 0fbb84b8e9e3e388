//! Disturbances (`docs/model.md`, "Disturbances"): a horizontal wind with
//! along-wind turbulence acting on the payload and the hook by aerodynamic
//! drag, and pushes, impulses on the payload at the times of a Poisson
//! process.
//!
//! Each env draws its disturbances from two streams of its own, derived
//! from the env's seed `s` and separate from the stream its episodes draw
//! from: the wind's is `Pcg64::seed_from_u64(s)` advanced by
//! [`WIND_STREAM_JUMP`] draws, the pushes' the same advanced by
//! [`PUSH_STREAM_JUMP`]. An episode draws far fewer than 2⁹⁶ numbers, so the
//! three never overlap; the env's own stream is never touched, so a config
//! without disturbances runs as before, and a record depends on the seed
//! alone, whatever the thread count. The wind and the pushes keep separate
//! streams so that turning pushes on leaves the wind record unchanged, and
//! the anemometer (`task.anemometer`) draws its noise from a fourth,
//! advanced by [`ANEMOMETER_STREAM_JUMP`], so that turning it on leaves
//! every scenario, wind and push as they were.
//!
//! The wind is sampled at the control instants and held over each control
//! period (as the drives' commands are), so the turbulence is an exact
//! discrete-time process at the control period `dt`.

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::config::{AnemometerConfig, DisturbanceConfig, PushConfig, Spectrum, WindConfig};
use crate::model::dynamics::hook::{self, BodyForces, HookState, HookTrig, Vec7};
use crate::model::dynamics::{CraneState, PHI, SwingTrig, Vec5, mass_matrix_and_bias, payload_kinematics, solve_partitioned};
use crate::model::integrator::Advance;
use crate::model::params::{CraneParams, DriveKind};

/// Draws by which the wind's stream is ahead of the env's (2⁹⁶).
pub const WIND_STREAM_JUMP: u128 = 1 << 96;
/// Draws by which the pushes' stream is ahead of the env's (2⁹⁷).
pub const PUSH_STREAM_JUMP: u128 = 1 << 97;
/// Draws by which the anemometer's stream is ahead of the env's (2⁹⁷ + 2⁹⁶).
pub const ANEMOMETER_STREAM_JUMP: u128 = 3 << 96;

/// Time constants of the Kaimal approximation, in units of `T = L / U`.
///
/// Kaimal's spectrum `S(f) = 4 σ² T / (1 + 6 f T)^(5/3)` (Kaimal, Wyngaard,
/// Izumi and Coté, Q. J. R. Meteorol. Soc. 98 (1972) 563–589; IEC 61400-1
/// ed. 3, annex B) is not rational, so no finite shaping filter has it
/// exactly. It is approximated by the sum of five independent first-order
/// (Ornstein–Uhlenbeck) processes of time constants `c_i T` and variances
/// `w_i σ²`, whose spectrum is `Σ w_i 4 σ² c_i T / (1 + (2π f c_i T)²)`; the
/// constants were fitted by least squares on the logarithm of the spectrum
/// over `f T ∈ [10⁻³, 10^2.5]`. The fit is within 3.3 % of Kaimal's over
/// `f T ∈ [0.01, 30]` and 6 % over the whole fitted range
/// (`env/tests/suite/disturbance.rs`), and the weights sum to one, so the
/// variance is exactly `σ²`.
pub const KAIMAL_TIME_CONSTANTS: [f64; 5] = [1.456263e-3, 1.565539e-2, 1.439030e-1, 7.953262e-1, 4.245862];
/// Variance fractions of the Kaimal approximation's processes (sum 1), with
/// [`KAIMAL_TIME_CONSTANTS`].
pub const KAIMAL_WEIGHTS: [f64; 5] = [1.121589e-2, 5.217608e-2, 2.622073e-1, 5.621180e-1, 1.122827e-1];

/// The most first-order processes a spectrum uses.
const MAX_POLES: usize = KAIMAL_WEIGHTS.len();

/// Time constants (in `T`) and variance fractions of a spectrum's processes.
/// Dryden's along-wind spectrum `Φ_u(Ω) = σ² (2L/π) / (1 + (LΩ)²)`
/// (MIL-F-8785C §3.7.3, MIL-HDBK-1797 §B.3.7.3) becomes, in time through
/// Taylor's frozen turbulence (`ω = ΩU`), exactly one such process of time
/// constant `T = L / U`.
fn poles(spectrum: Spectrum) -> (&'static [f64], &'static [f64]) {
    match spectrum {
        Spectrum::None => (&[], &[]),
        Spectrum::Dryden => (&[1.0], &[1.0]),
        Spectrum::Kaimal => (&KAIMAL_TIME_CONSTANTS, &KAIMAL_WEIGHTS),
    }
}

/// The one-sided target spectrum of the along-wind turbulence [(m/s)²/Hz]
/// at frequency `f` [Hz] for mean speed `mean_speed`, intensity `σ_u / U`
/// and length scale `L` (the exact Dryden or Kaimal form, not the
/// approximation the generator uses).
pub fn target_spectrum(spectrum: Spectrum, f: f64, mean_speed: f64, intensity: f64, length_scale: f64) -> f64 {
    let sigma2 = (intensity * mean_speed).powi(2);
    let t = length_scale / mean_speed;
    match spectrum {
        Spectrum::None => 0.0,
        Spectrum::Dryden => 4.0 * sigma2 * t / (1.0 + (std::f64::consts::TAU * f * t).powi(2)),
        Spectrum::Kaimal => 4.0 * sigma2 * t / (1.0 + 6.0 * f * t).powf(5.0 / 3.0),
    }
}

/// The stream of the env seeded `seed`, advanced by `jump` draws.
pub(crate) fn stream(seed: u64, jump: u128) -> Pcg64 {
    let mut rng = Pcg64::seed_from_u64(seed);
    rng.advance(jump);
    rng
}

/// The wind of an episode: its mean, drawn at the start, and the state of
/// its turbulence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Wind {
    /// Mean speed `U` [m/s].
    mean_speed: f64,
    /// `(cos, sin)` of the direction the wind blows toward, building frame.
    heading: (f64, f64),
    /// Number of turbulence processes in use.
    poles: usize,
    /// AR(1) factor `a_i = exp(−dt / τ_i)` of each process.
    decay: [f64; MAX_POLES],
    /// Innovation scale `σ_i √(1 − a_i²)` of each process [m/s].
    innovation: [f64; MAX_POLES],
    /// Each process's gust [m/s].
    gust: [f64; MAX_POLES],
}

impl Wind {
    /// Draws the mean and starts each process from its stationary law.
    fn start(config: &WindConfig, dt: f64, rng: &mut Pcg64) -> Self {
        let mean_speed = config.mean_speed.sample(rng);
        let heading = libm::sincos(config.direction.sample(rng));
        let mut wind = Self {
            mean_speed,
            heading: (heading.1, heading.0),
            poles: 0,
            decay: [0.0; MAX_POLES],
            innovation: [0.0; MAX_POLES],
            gust: [0.0; MAX_POLES],
        };
        let sigma = config.intensity * mean_speed;
        // Validation requires a length scale and U > 0 under a spectrum.
        let scale = config.length_scale.unwrap_or(0.0) / mean_speed;
        let (constants, weights) = poles(config.spectrum);
        for (i, (&c, &w)) in constants.iter().zip(weights).enumerate() {
            let (tau, sigma_i) = (c * scale, sigma * w.sqrt());
            // The exact discretisation of dx = −x/τ dt + σ_i √(2/τ) dW over
            // one period: x' = a x + σ_i √(1 − a²) ξ (1 − a² via expm1, exact
            // for dt ≪ τ).
            wind.decay[i] = (-dt / tau).exp();
            wind.innovation[i] = sigma_i * (-(-2.0 * dt / tau).exp_m1()).sqrt();
            let z: f64 = StandardNormal.sample(rng);
            wind.gust[i] = sigma_i * z;
            wind.poles = i + 1;
        }
        wind
    }

    /// Along-wind speed now [m/s].
    fn speed(&self) -> f64 {
        self.mean_speed + self.gust[..self.poles].iter().sum::<f64>()
    }

    /// Wind velocity now, building frame [m/s].
    fn velocity(&self) -> Vector3<f64> {
        let u = self.speed();
        Vector3::new(u * self.heading.0, u * self.heading.1, 0.0)
    }

    /// Mean wind velocity, building frame [m/s].
    fn mean_velocity(&self) -> Vector3<f64> {
        Vector3::new(self.mean_speed * self.heading.0, self.mean_speed * self.heading.1, 0.0)
    }

    /// Advances the turbulence by one control period.
    fn advance(&mut self, rng: &mut Pcg64) {
        for i in 0..self.poles {
            let z: f64 = StandardNormal.sample(rng);
            self.gust[i] = self.decay[i] * self.gust[i] + self.innovation[i] * z;
        }
    }
}

/// The pushes of one control period.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PeriodPushes {
    /// Number of pushes that arrived in the period.
    pub count: u32,
    /// Their summed impulse, building frame [N·s].
    pub impulse: Vector3<f64>,
}

/// What disturbs one control period `[t, t + dt)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Period {
    /// Wind velocity held over the period, building frame [m/s] (zero
    /// without wind).
    pub wind: Vector3<f64>,
    /// The episode's mean wind velocity, building frame [m/s] (zero without
    /// wind): the wind the success definition's equilibrium is taken in
    /// (`docs/task.md`, "Success under wind").
    pub mean_wind: Vector3<f64>,
    /// The pushes that arrive in the period, applied at its start.
    pub pushes: PeriodPushes,
}

/// What the anemometer reads now: the delayed, noisy wind and the running
/// mean of those readings, horizontal building-frame components [m/s].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AnemometerReading {
    /// The reading of `task.anemometer.delay` periods ago.
    pub wind: [f64; 2],
    /// The first-order running mean of the readings.
    pub mean: [f64; 2],
}

/// The anemometer of an episode: its readings still to be delivered and its
/// running mean.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Anemometer {
    /// The last `delay + 1` readings, oldest first.
    line: Vec<[f64; 2]>,
    /// What it reads now.
    reading: AnemometerReading,
    /// The running mean's factor per period, `1 − exp(−dt / averaging_time)`
    /// (1 without averaging).
    gain: f64,
}

impl Anemometer {
    /// Starts on the reading `first`, as if it had read it for `delay` periods.
    fn start(config: &AnemometerConfig, dt: f64, first: [f64; 2]) -> Self {
        let gain = if config.averaging_time > 0.0 { -(-dt / config.averaging_time).exp_m1() } else { 1.0 };
        Self { line: vec![first; config.delay + 1], reading: AnemometerReading { wind: first, mean: first }, gain }
    }

    /// Takes a new reading, delivering the one `delay` periods old.
    fn read(&mut self, reading: [f64; 2]) {
        self.line.remove(0);
        self.line.push(reading);
        let wind = self.line[0];
        let mean = &mut self.reading.mean;
        for i in 0..2 {
            mean[i] += self.gain * (wind[i] - mean[i]);
        }
        self.reading.wind = wind;
    }
}

/// An env's disturbances: their streams, the episode's wind and next push,
/// and the anemometer reading the wind. Built for any config; with
/// disturbances off it draws nothing and every [`Period`] is zero.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Disturbances {
    wind_rng: Pcg64,
    push_rng: Pcg64,
    anemometer_rng: Pcg64,
    /// Boxed, as only windy configs have one (an env of a batch stays small).
    wind: Option<Box<Wind>>,
    /// With `task.anemometer.enabled`; boxed likewise.
    anemometer: Option<Box<Anemometer>>,
    /// Arrival time of the next push, from the episode's start [s].
    next_push: f64,
    /// Control periods since the episode started.
    periods: u64,
}

impl Disturbances {
    /// The disturbances of the env seeded `seed` (the streams of the module
    /// docs), before any episode.
    pub fn new(seed: u64) -> Self {
        Self {
            wind_rng: stream(seed, WIND_STREAM_JUMP),
            push_rng: stream(seed, PUSH_STREAM_JUMP),
            anemometer_rng: stream(seed, ANEMOMETER_STREAM_JUMP),
            wind: None,
            anemometer: None,
            next_push: f64::INFINITY,
            periods: 0,
        }
    }

    /// Starts an episode of control period `dt`: draws its mean wind and the
    /// first push's time (nothing when off).
    pub fn start_episode(&mut self, config: &DisturbanceConfig, dt: f64) {
        self.periods = 0;
        self.wind = config.wind.enabled().then(|| Box::new(Wind::start(&config.wind, dt, &mut self.wind_rng)));
        self.next_push = if config.push.rate > 0.0 { exponential(&mut self.push_rng, config.push.rate) } else { f64::INFINITY };
    }

    /// Starts the episode's anemometer (after [`Disturbances::start_episode`]),
    /// or none if `config` has it off.
    pub fn start_anemometer(&mut self, config: &AnemometerConfig, dt: f64) {
        self.anemometer = None;
        if config.enabled {
            let first = self.sample_wind(config);
            self.anemometer = Some(Box::new(Anemometer::start(config, dt, first)));
        }
    }

    /// Lets the anemometer read the wind now, after [`Disturbances::period`]
    /// (no-op when it is off).
    #[inline]
    pub fn read_anemometer(&mut self, config: &AnemometerConfig) {
        if let Some(mut anemometer) = self.anemometer.take() {
            anemometer.read(self.sample_wind(config));
            self.anemometer = Some(anemometer);
        }
    }

    /// What the anemometer reads now; `None` when it is off.
    pub fn anemometer(&self) -> Option<&AnemometerReading> {
        self.anemometer.as_deref().map(|a| &a.reading)
    }

    /// The horizontal wind now (zero without wind) plus the anemometer's
    /// noise [m/s].
    fn sample_wind(&mut self, config: &AnemometerConfig) -> [f64; 2] {
        let wind = self.wind.as_deref().map_or(Vector3::zeros(), Wind::velocity);
        let mut reading = [wind.x, wind.y];
        if config.noise > 0.0 {
            for value in &mut reading {
                let z: f64 = StandardNormal.sample(&mut self.anemometer_rng);
                *value += config.noise * z;
            }
        }
        reading
    }

    /// The disturbances of the next control period of length `dt` (the wind
    /// at its start, the pushes arriving in it), advancing past it.
    #[inline]
    pub fn period(&mut self, config: &DisturbanceConfig, dt: f64) -> Period {
        if self.wind.is_none() && self.next_push == f64::INFINITY {
            // Disturbances off (or no push to come): the zero period,
            // without the wind's and the pushes' bookkeeping; the count
            // still advances, as a snapshot records it.
            self.periods += 1;
            return Period::default();
        }
        let wind = self.wind.as_deref().map_or(Vector3::zeros(), Wind::velocity);
        let mean_wind = self.wind.as_deref().map_or(Vector3::zeros(), Wind::mean_velocity);
        if let Some(w) = self.wind.as_mut() {
            w.advance(&mut self.wind_rng);
        }
        self.periods += 1;
        let pushes = self.pushes_until(&config.push, self.periods as f64 * dt);
        Period { wind, mean_wind, pushes }
    }

    /// The pushes arriving before `end` [s]: the schedule of a Poisson
    /// process, each push with its own magnitude and direction.
    fn pushes_until(&mut self, config: &PushConfig, end: f64) -> PeriodPushes {
        let mut out = PeriodPushes::default();
        while self.next_push < end {
            let magnitude = config.magnitude.sample(&mut self.push_rng);
            let (s, c) = libm::sincos(config.direction.sample(&mut self.push_rng));
            out.impulse += Vector3::new(magnitude * c, magnitude * s, 0.0);
            out.count += 1;
            self.next_push += exponential(&mut self.push_rng, config.rate);
        }
        out
    }
}

/// An exponential waiting time of rate `rate` [1/s], by inversion.
fn exponential(rng: &mut Pcg64, rate: f64) -> f64 {
    // 1 − U lies in (0, 1], so the logarithm is finite.
    -(1.0 - rng.random::<f64>()).ln() / rate
}

/// A building-frame vector in the bridge frame `(e_r, e_t, e_z)` of slew
/// angle `slew`: the rotation by `−φ`.
pub fn to_bridge(v: Vector3<f64>, slew: f64) -> Vector3<f64> {
    let (s, c) = libm::sincos(slew);
    Vector3::new(c * v.x + s * v.y, -s * v.x + c * v.y, v.z)
}

/// Aerodynamic drag `½ ρ C_d A |v_rel| v_rel` [N] on a body moving at
/// `body` in air moving at `air` (`v_rel = air − body`, both in the same
/// frame [m/s]), with air density `rho` [kg/m³], drag coefficient `cd` and
/// projected area `area` [m²].
pub fn drag_force(air: Vector3<f64>, body: Vector3<f64>, rho: f64, cd: f64, area: f64) -> Vector3<f64> {
    let relative = air - body;
    relative * (0.5 * rho * cd * area * relative.norm())
}

/// The drag of `config` on the payload and on the hook block in the wind
/// `air`, from their inertial velocities (all in bridge components [m/s]),
/// as the external forces of the equations of motion.
pub fn drag_forces(config: &WindConfig, air: Vector3<f64>, payload: Vector3<f64>, hook: Vector3<f64>) -> BodyForces {
    let rho = config.air_density;
    BodyForces {
        payload: drag_force(air, payload, rho, config.payload_drag_coefficient, config.payload_area),
        hook: drag_force(air, hook, rho, config.hook_drag_coefficient, config.hook_area),
    }
}

/// [`drag_forces`] on the single pendulum, where the hook rides with the
/// payload: both see the payload's velocity.
pub fn wind_forces(config: &WindConfig, state: &CraneState, air: Vector3<f64>) -> BodyForces {
    wind_forces_with(config, state, &state.swing_trig(), air)
}

/// [`wind_forces`] with the state's swing trigonometry at hand.
#[inline]
fn wind_forces_with(config: &WindConfig, state: &CraneState, trig: &SwingTrig, air: Vector3<f64>) -> BodyForces {
    let v = state.payload_velocity_with(trig);
    drag_forces(config, air, v, v)
}

/// [`drag_forces`] on the hook model (rigging length `params.rigging_length`).
pub fn hook_wind_forces(config: &WindConfig, params: &CraneParams, state: &HookState, air: Vector3<f64>) -> BodyForces {
    hook_wind_forces_with(config, params, state, &state.swing_trig(), air)
}

/// [`hook_wind_forces`] with the state's [`HookTrig`] at hand.
#[inline]
fn hook_wind_forces_with(config: &WindConfig, params: &CraneParams, state: &HookState, trig: &HookTrig, air: Vector3<f64>) -> BodyForces {
    let (payload, hook) = state.body_velocities_with(params.rigging_length, trig);
    drag_forces(config, air, payload, hook)
}

/// The generalised force `Jᵀ F` of a force `F` on the payload (bridge
/// components [N]): a torque about the slew axis, forces along `r` and `l`,
/// moments about the swing axes.
pub fn generalised_force(state: &CraneState, force: Vector3<f64>) -> Vec5 {
    payload_kinematics(state, &state.swing_trig()).jacobian.transpose() * force
}

/// The axes a push cannot move: the kinematic ones, which hold their speed
/// whatever the load.
fn held<const N: usize>(kinds: [DriveKind; 3]) -> [Option<f64>; N] {
    let mut prescribed = [None; N];
    for (axis, kind) in kinds.iter().enumerate() {
        if *kind == DriveKind::Kinematic {
            prescribed[axis] = Some(0.0);
        }
    }
    prescribed
}

/// The jump `Δq̇` of the generalised velocities under an impulse `P` on the
/// payload (bridge components [N·s]): integrating `M q̈ + h = Q + Jᵀ F`
/// over an instant gives `M Δq̇ = Jᵀ P` (the bounded `h` and drive forces
/// contribute nothing), with `Δq̇ = 0` on the kinematic axes (the
/// partitioned solve of [`solve_partitioned`]).
pub fn push_velocity_jump(params: &CraneParams, kinds: [DriveKind; 3], state: &CraneState, impulse: Vector3<f64>) -> Vec5 {
    let (mass, _) = mass_matrix_and_bias(params, state);
    solve_partitioned(&mass, &generalised_force(state, impulse), held(kinds))
}

/// [`push_velocity_jump`] of the hook model: `M Δq̇ = J_pᵀ P` over its seven
/// coordinates, the impulse on the payload.
pub fn hook_push_velocity_jump(params: &CraneParams, kinds: [DriveKind; 3], state: &HookState, impulse: Vector3<f64>) -> Vec7 {
    let bodies = hook::kinematics(state, params.rigging_length, &state.swing_trig());
    let (mass, _) = hook::mass_matrix_and_bias_of(params, state, &bodies);
    let load = hook::generalised_forces(&bodies, &BodyForces { payload: impulse, hook: Vector3::zeros() });
    solve_partitioned(&mass, &load, held(kinds))
}

/// Applies a building-frame impulse on the payload to the single pendulum
/// (the jump of [`push_velocity_jump`], the bridge at the state's slew).
pub fn apply_push(params: &CraneParams, kinds: [DriveKind; 3], state: &mut CraneState, impulse: Vector3<f64>) {
    let jump = push_velocity_jump(params, kinds, state, to_bridge(impulse, state.q[PHI]));
    state.qd += jump;
}

/// [`apply_push`] of the hook model.
pub fn apply_hook_push(params: &CraneParams, kinds: [DriveKind; 3], state: &mut HookState, impulse: Vector3<f64>) {
    let jump = hook_push_velocity_jump(params, kinds, state, to_bridge(impulse, state.q[PHI]));
    state.qd += jump;
}

/// What a mechanical model needs to be disturbed: the drag on its bodies
/// and the jump of a push (for [`crate::env::step_disturbed`]).
pub(crate) trait Disturbed: Advance {
    /// The drag of `wind` in the building-frame wind `air` [m/s], at this
    /// state's velocities and slew (`trig` its [`Advance::Trig`]).
    fn drag(&self, params: &CraneParams, trig: &Self::Trig, wind: &WindConfig, air: Vector3<f64>) -> BodyForces;
    /// Applies a building-frame impulse on the payload [N·s].
    fn push(&mut self, params: &CraneParams, kinds: [DriveKind; 3], impulse: Vector3<f64>);
}

impl Disturbed for CraneState {
    #[inline]
    fn drag(&self, _params: &CraneParams, trig: &SwingTrig, wind: &WindConfig, air: Vector3<f64>) -> BodyForces {
        wind_forces_with(wind, self, trig, to_bridge(air, self.q[PHI]))
    }

    fn push(&mut self, params: &CraneParams, kinds: [DriveKind; 3], impulse: Vector3<f64>) {
        apply_push(params, kinds, self, impulse);
    }
}

impl Disturbed for HookState {
    #[inline]
    fn drag(&self, params: &CraneParams, trig: &HookTrig, wind: &WindConfig, air: Vector3<f64>) -> BodyForces {
        hook_wind_forces_with(wind, params, self, trig, to_bridge(air, self.q[PHI]))
    }

    fn push(&mut self, params: &CraneParams, kinds: [DriveKind; 3], impulse: Vector3<f64>) {
        apply_hook_push(params, kinds, self, impulse);
    }
}
