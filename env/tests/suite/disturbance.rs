//! Wind and pushes (`docs/model.md`, "Disturbances"): the Kaimal
//! approximation against Kaimal's spectrum, the turbulence's statistics, the
//! Poisson schedule of the pushes, the drag's steady deflection, the jump of
//! a push against the momentum it must carry, seeding, and the config's
//! errors. The sample spectra against the targets (Welch) are in
//! `tests/test_disturbance.py`.

use std::f64::consts::{PI, TAU};
use std::sync::Arc;

use cranegym_env::disturbances::{
    self, Disturbances, KAIMAL_TIME_CONSTANTS, KAIMAL_WEIGHTS, drag_force, generalised_force, push_velocity_jump, to_bridge,
};
use cranegym_env::physics::hook::{ALPHA2, BETA2};
use cranegym_env::physics::{self, ALPHA, BETA, L, PHI, R};
use cranegym_env::{
    AutoReset, Batch, BodyForces, CraneEnv, CraneParams, CraneState, Dist, DisturbanceConfig, DriveKind, EnvConfig, HookState, INFO_FIELDS,
    Rigging, Spectrum, StepBuffers, Vec5, Vec7, WindConfig,
};
use nalgebra::Vector3;

const K: DriveKind = DriveKind::Kinematic;
const F: DriveKind = DriveKind::Force;

fn load(text: &str) -> cranegym_env::Result<cranegym_env::ValidConfig> {
    EnvConfig::load("polar_crane", Some(text.parse::<toml::Table>().expect("toml")))
}

fn wind(spectrum: Spectrum, mean: f64, intensity: f64, length: f64) -> DisturbanceConfig {
    let wind = WindConfig {
        mean_speed: Dist::Fixed(mean),
        direction: Dist::Fixed(0.7),
        spectrum,
        intensity,
        length_scale: Some(length),
        ..WindConfig::default()
    };
    DisturbanceConfig { wind, ..DisturbanceConfig::default() }
}

/// The along-wind speeds of `n` periods of an episode of the env seeded `seed`.
fn along_wind(config: &DisturbanceConfig, seed: u64, dt: f64, n: usize) -> Vec<f64> {
    let mut d = Disturbances::new(seed);
    d.start_episode(config, dt);
    let (s, c) = 0.7f64.sin_cos();
    (0..n).map(|_| d.period(config, dt).wind).map(|w| w.x * c + w.y * s).collect()
}

#[test]
fn the_kaimal_approximation_is_within_its_documented_error() {
    assert!((KAIMAL_WEIGHTS.iter().sum::<f64>() - 1.0).abs() < 1e-6, "the variance is σ²");
    let (mut band, mut all) = (0.0f64, 0.0f64);
    for k in 0..=550 {
        let x = 10f64.powf(-3.0 + k as f64 * 0.01);
        let kaimal = 4.0 / (1.0 + 6.0 * x).powf(5.0 / 3.0);
        let sum: f64 = KAIMAL_TIME_CONSTANTS.iter().zip(KAIMAL_WEIGHTS).map(|(c, w)| w * 4.0 * c / (1.0 + (TAU * x * c).powi(2))).sum();
        let error = (sum / kaimal - 1.0).abs();
        all = all.max(error);
        if (0.01..=30.0).contains(&x) {
            band = band.max(error);
        }
    }
    assert!(band < 0.033 && all < 0.06, "largest relative error {band} over fT in [0.01, 30], {all} over [1e-3, 10^2.5]");
}

#[test]
fn the_target_spectra_integrate_to_the_variance() {
    for spectrum in [Spectrum::Dryden, Spectrum::Kaimal] {
        // ∫ S df by the trapezoid rule in ln f (S f d ln f) over 12 decades.
        let (u, i, l) = (12.0, 0.2, 150.0);
        let grid: Vec<f64> = (0..=12000).map(|k| 10f64.powf(-7.0 + k as f64 * 1e-3)).collect();
        let g: Vec<f64> = grid.iter().map(|f| f * disturbances::target_spectrum(spectrum, *f, u, i, l)).collect();
        let integral: f64 = g.windows(2).map(|w| 0.5 * (w[0] + w[1]) * 1e-3 * 10f64.ln()).sum();
        let sigma2 = (i * u) * (i * u);
        assert!((integral / sigma2 - 1.0).abs() < 2e-3, "{spectrum:?}: {integral} against σ² = {sigma2}");
    }
}

#[test]
fn dryden_turbulence_is_the_exact_ar1_process_of_its_spectrum() {
    let (u, i, l, dt) = (10.0, 0.15, 100.0, 0.1);
    let config = wind(Spectrum::Dryden, u, i, l);
    let n = 400_000;
    let v = along_wind(&config, 3, dt, n);
    let mean = v.iter().sum::<f64>() / n as f64;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
    let lag1 = v.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum::<f64>() / ((n - 1) as f64 * var);
    let sigma = i * u;
    let tau = l / u;
    // The record spans 4000 time constants: the mean's standard error is
    // about σ √(2τ / (n dt)) = 0.034 m/s, the variance's 2 %.
    assert!((mean - u).abs() < 0.12, "mean {mean} against {u}");
    assert!((var.sqrt() / sigma - 1.0).abs() < 0.05, "σ {} against {sigma}", var.sqrt());
    let expected = (-dt / tau).exp();
    assert!((lag1 - expected).abs() < 2e-3, "lag-1 correlation {lag1} against exp(−dt/τ) = {expected}");
}

#[test]
fn kaimal_turbulence_has_the_variance_of_its_intensity() {
    let (u, i, l, dt) = (8.0, 0.2, 50.0, 0.1);
    let config = wind(Spectrum::Kaimal, u, i, l);
    let n = 400_000;
    let v = along_wind(&config, 11, dt, n);
    let mean = v.iter().sum::<f64>() / n as f64;
    let sigma = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
    assert!((mean - u).abs() < 0.15, "mean {mean} against {u}");
    assert!((sigma / (i * u) - 1.0).abs() < 0.05, "σ {sigma} against {}", i * u);
}

#[test]
fn the_wind_blows_toward_its_direction_rotated_into_the_bridge_frame() {
    let mut config = DisturbanceConfig::default();
    config.wind.mean_speed = Dist::Fixed(5.0);
    config.wind.direction = Dist::Fixed(PI / 2.0);
    let mut d = Disturbances::new(0);
    d.start_episode(&config, 0.1);
    let w = d.period(&config, 0.1).wind;
    assert!((w - Vector3::new(0.0, 5.0, 0.0)).norm() < 1e-12, "{w}");
    // A bridge slewed to φ = π/2 points e_r along the building's y: the
    // wind is all radial; at φ = 0 it is all tangential.
    assert!((to_bridge(w, PI / 2.0) - Vector3::new(5.0, 0.0, 0.0)).norm() < 1e-12);
    assert!((to_bridge(w, 0.0) - Vector3::new(0.0, 5.0, 0.0)).norm() < 1e-12);
    assert!((to_bridge(Vector3::new(1.0, 0.0, 0.0), PI / 2.0) - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
}

#[test]
fn pushes_arrive_as_a_poisson_process_of_their_rate() {
    let mut config = DisturbanceConfig::default();
    let (rate, dt, periods) = (0.5, 0.1, 200_000);
    config.push.rate = rate;
    config.push.magnitude = Dist::Fixed(1000.0);
    let mut d = Disturbances::new(5);
    d.start_episode(&config, dt);
    let (mut count, mut busy, mut sum) = (0u64, 0u64, Vector3::zeros());
    for _ in 0..periods {
        let p = d.period(&config, dt).pushes;
        count += u64::from(p.count);
        busy += u64::from(p.count > 0);
        sum += p.impulse;
        // Every push has the fixed magnitude, and is horizontal.
        assert!(p.impulse.z == 0.0 && p.impulse.norm() <= 1000.0 * f64::from(p.count) + 1e-9);
        if p.count == 1 {
            assert!((p.impulse.norm() - 1000.0).abs() < 1e-9);
        }
    }
    let expected = rate * dt * periods as f64;
    assert!((count as f64 - expected).abs() < 4.0 * expected.sqrt(), "{count} pushes against {expected}");
    let p_busy = 1.0 - (-rate * dt).exp();
    let n = periods as f64;
    assert!((busy as f64 / n - p_busy).abs() < 4.0 * (p_busy * (1.0 - p_busy) / n).sqrt(), "{busy} periods with a push");
    // Uniform directions: the mean impulse is near zero (σ = 1000 / √2 per
    // component and push).
    let count = count as f64;
    assert!(sum.norm() / count < 4.0 * 1000.0 / count.sqrt(), "mean impulse {}", sum / count);
}

#[test]
fn the_same_seed_gives_the_same_disturbances_and_seeds_differ() {
    let mut config = wind(Spectrum::Kaimal, 10.0, 0.15, 200.0);
    config.push.rate = 1.0;
    config.wind.mean_speed = Dist::Uniform { low: 5.0, high: 15.0 };
    let record = |seed: u64| {
        let mut d = Disturbances::new(seed);
        let mut out = Vec::new();
        for _ in 0..3 {
            d.start_episode(&config, 0.1);
            out.extend((0..300).map(|_| d.period(&config, 0.1)));
        }
        out
    };
    assert_eq!(record(42), record(42));
    assert_ne!(record(42), record(43));
    // The pushes do not draw from the wind's stream: pushes off, same wind.
    let mut quiet = config.clone();
    quiet.push.rate = 0.0;
    let mut a = Disturbances::new(42);
    let mut b = Disturbances::new(42);
    a.start_episode(&config, 0.1);
    b.start_episode(&quiet, 0.1);
    for _ in 0..500 {
        let (pa, pb) = (a.period(&config, 0.1), b.period(&quiet, 0.1));
        assert_eq!(pa.wind, pb.wind);
        assert_eq!(pb.pushes.count, 0);
    }
}

#[test]
fn disturbances_off_are_zero_and_leave_the_trajectories_unchanged() {
    let config = DisturbanceConfig::default();
    let mut d = Disturbances::new(9);
    d.start_episode(&config, 0.1);
    for _ in 0..1000 {
        let p = d.period(&config, 0.1);
        assert_eq!(p.wind, Vector3::zeros());
        assert_eq!(p.pushes.count, 0);
    }
    // A config that sets every disturbance field but leaves both off runs
    // bit for bit as the preset.
    let text = "[disturbance.wind]\npayload_area = 10.0\nintensity = 0.3\n[disturbance.push]\nmagnitude = 5000.0\n";
    let quiet = Arc::new(load(text).expect("valid").into_inner());
    let plain = Arc::new(EnvConfig::load("polar_crane", None).expect("valid").into_inner());
    for seed in [0, 17] {
        let (mut a, mut b) = (CraneEnv::new(plain.clone(), seed), CraneEnv::new(quiet.clone(), seed));
        for k in 0..300 {
            let action = [(k as f32 * 0.05).sin(), (k as f32 * 0.03).cos()];
            assert_eq!(a.step(&action), b.step(&action));
            assert_eq!(a.state(), b.state());
        }
    }
}

#[test]
fn drag_is_half_rho_cd_a_v_squared_along_the_relative_velocity() {
    let f = drag_force(Vector3::new(10.0, 0.0, 0.0), Vector3::zeros(), 1.225, 1.1, 6.0);
    assert!((f - Vector3::new(0.5 * 1.225 * 1.1 * 6.0 * 100.0, 0.0, 0.0)).norm() < 1e-9, "{f}");
    // A body moving with the air feels none; one moving through still air
    // is braked, along −v, by the square of its speed.
    assert_eq!(drag_force(Vector3::new(3.0, 4.0, 0.0), Vector3::new(3.0, 4.0, 0.0), 1.2, 1.0, 2.0), Vector3::zeros());
    let brake = drag_force(Vector3::zeros(), Vector3::new(3.0, 4.0, 0.0), 1.2, 1.0, 2.0);
    assert!((brake + Vector3::new(3.0, 4.0, 0.0) * (0.5 * 1.2 * 2.0 * 5.0)).norm() < 1e-12, "{brake}");
}

/// The swing accelerations of the single pendulum under external forces,
/// the axes held (kinematic, at rest): the step's own path.
fn swing_accelerations(params: &CraneParams, state: &CraneState, forces: &BodyForces) -> (f64, f64) {
    let qdd = physics::accelerations_under(params, [K; 3], state, [0.0; 3], Some(forces));
    (qdd[ALPHA], qdd[BETA])
}

#[test]
fn a_constant_wind_deflects_the_payload_to_atan_drag_over_weight() {
    let params = CraneParams::default();
    let m = params.suspended_mass();
    let g = params.gravity;
    let config = WindConfig::default();
    for (direction, slew) in [(0.0, 0.0), (0.4, 1.3), (-2.0, 0.2)] {
        // A 20 m/s storm gust on the payload and the hook, which hang
        // together in the single pendulum.
        let air = to_bridge(Vector3::new(20.0 * f64::cos(direction), 20.0 * f64::sin(direction), 0.0), slew);
        let at_rest = CraneState { q: Vec5::new(slew, 10.0, 15.0, 0.0, 0.0), qd: Vec5::zeros() };
        let forces = disturbances::wind_forces(&config, &at_rest, air);
        let force = forces.payload + forces.hook;
        // The rope lies along the resultant of the drag and the weight.
        let alpha = force.x.atan2(m * g);
        let beta = (force.y / (force.norm_squared() + (m * g).powi(2)).sqrt()).asin();
        if direction == 0.0 && slew == 0.0 {
            assert!((alpha - (force.norm() / (m * g)).atan()).abs() < 1e-15 && beta.abs() < 1e-15);
        }
        let deflected = CraneState { q: Vec5::new(slew, 10.0, 15.0, alpha, beta), qd: Vec5::zeros() };
        let (add, bdd) = swing_accelerations(&params, &deflected, &forces);
        // g / l = 0.65 /s²: a deflection error of 1e-9 rad would show as 6.5e-10.
        assert!(add.abs() < 1e-12 && bdd.abs() < 1e-12, "at α* = {alpha}, β* = {beta}: α̈ = {add}, β̈ = {bdd}");
        // Off the equilibrium the swing is pulled back towards it.
        let off = CraneState { q: Vec5::new(slew, 10.0, 15.0, alpha + 0.01, beta), qd: Vec5::zeros() };
        assert!(swing_accelerations(&params, &off, &forces).0 < -1e-3);
    }
}

fn random_state(k: u32) -> CraneState {
    let x = |i: u32| ((k * 7 + i) as f64 * 0.618_033_988_75).fract() - 0.5;
    CraneState {
        q: Vec5::new(3.0 * x(0), 10.0 + 4.0 * x(1), 15.0 + 10.0 * x(2), 0.4 * x(3), 0.4 * x(4)),
        qd: Vec5::new(0.02 * x(5), 0.2 * x(6), 0.2 * x(7), 0.1 * x(8), 0.1 * x(9)),
    }
}

/// The payload's velocity, the trolley's radial momentum and the axial
/// angular momentum, from the velocities of the bodies.
fn momenta(params: &CraneParams, state: &CraneState) -> (Vector3<f64>, f64, f64) {
    let v = state.payload_velocity();
    let rho = state.payload_position();
    let (r, om, m2) = (state.q[R], state.qd[PHI], params.suspended_mass());
    let radial = params.trolley_mass * state.qd[R] + m2 * v.x;
    let axial = params.bridge_inertia * om + params.trolley_mass * r * r * om + m2 * rho.cross(&v).z;
    (v, radial, axial)
}

#[test]
fn a_push_changes_the_momentum_by_exactly_its_impulse() {
    // A hook mass without rigging: the single pendulum of the sum.
    let params = CraneParams { hook_mass: 5.0e3, ..CraneParams::default() };
    for k in 0..20 {
        let before = random_state(k);
        let impulse = Vector3::new(3000.0 * (k as f64).cos(), 3000.0 * (k as f64 * 1.7).sin(), 0.0);
        let jump = push_velocity_jump(&params, [F; 3], &before, impulse);
        let after = CraneState { q: before.q, qd: before.qd + jump };
        // The generalised momentum jumps by Jᵀ P.
        let dp = physics::momentum(&params, &after) - physics::momentum(&params, &before);
        let expected = generalised_force(&before, impulse);
        for i in 0..5 {
            assert!((dp[i] - expected[i]).abs() <= 1e-9 * expected.norm(), "state {k}, row {i}: {} against {}", dp[i], expected[i]);
        }
        // The free directions of the whole system carry the impulse: the
        // radial linear momentum by P_r, the axial angular momentum by
        // (ρ × P)_z (the bridge's pivot and the rails take the rest), and
        // the energy changes by P · (v⁻ + v⁺) / 2 (Kelvin's theorem).
        let ((v0, radial0, axial0), (v1, radial1, axial1)) = (momenta(&params, &before), momenta(&params, &after));
        let rho = before.payload_position();
        assert!((radial1 - radial0 - impulse.x).abs() < 1e-9 * impulse.norm(), "radial momentum {}", radial1 - radial0);
        assert!((axial1 - axial0 - rho.cross(&impulse).z).abs() < 1e-9 * rho.norm() * impulse.norm());
        let de = physics::energy(&params, &after) - physics::energy(&params, &before);
        let kelvin = impulse.dot(&(v0 + v1)) / 2.0;
        assert!((de - kelvin).abs() < 1e-9 * kelvin.abs().max(1.0), "ΔE {de} against {kelvin}");
    }
}

#[test]
fn a_push_on_a_nearly_free_payload_changes_its_velocity_by_p_over_m() {
    // Bridge, trolley and hoist a millionth of the payload: the payload is a
    // free point mass to that order, and Δv = P / m2.
    let m2 = 1.0e5;
    let params = CraneParams { bridge_inertia: 10.0, trolley_mass: 1e-1, hoist_mass: 1e-1, payload_mass: m2, ..CraneParams::default() };
    let state = random_state(3);
    let impulse = Vector3::new(2000.0, -1500.0, 0.0);
    let jump = push_velocity_jump(&params, [F; 3], &state, impulse);
    let dv = CraneState { q: state.q, qd: state.qd + jump }.payload_velocity() - state.payload_velocity();
    assert!((dv - impulse / m2).norm() < 1e-5 * impulse.norm() / m2, "Δv {dv} against {}", impulse / m2);
}

#[test]
fn a_push_on_held_axes_only_swings_the_payload() {
    let params = CraneParams::default();
    let (m, l) = (params.suspended_mass(), 12.0);
    let plumb = CraneState::at_rest(0.3, 10.0, l);
    let p = 4000.0;
    // On a fixed support a horizontal impulse P starts the pendulum at
    // θ̇ = P / (m l), radially or tangentially.
    let radial = push_velocity_jump(&params, [K; 3], &plumb, Vector3::new(p, 0.0, 0.0));
    assert!(radial.fixed_rows::<3>(0).iter().all(|v| *v == 0.0), "{radial}");
    assert!((radial[ALPHA] - p / (m * l)).abs() < 1e-14 && radial[BETA].abs() < 1e-14, "{radial}");
    let tangential = push_velocity_jump(&params, [K; 3], &plumb, Vector3::new(0.0, p, 0.0));
    assert!((tangential[BETA] - p / (m * l)).abs() < 1e-14 && tangential[ALPHA].abs() < 1e-14, "{tangential}");
    // The hoist kinematic, the others free: the rope length keeps its rate.
    let mixed = push_velocity_jump(&params, [F, F, K], &random_state(5), Vector3::new(p, p, 0.0));
    assert_eq!(mixed[L], 0.0);
    assert!(mixed[PHI] != 0.0 && mixed[R] != 0.0);
    // In the building frame, with the bridge slewed: apply_push rotates.
    let mut pushed = plumb;
    disturbances::apply_push(&params, [K; 3], &mut pushed, Vector3::new(-p * 0.3f64.sin(), p * 0.3f64.cos(), 0.0));
    assert!((pushed.qd[BETA] - p / (m * l)).abs() < 1e-14 && pushed.qd[ALPHA].abs() < 1e-14, "{:?}", pushed.qd);
}

#[test]
fn bad_disturbance_values_are_config_errors_naming_the_field_value_and_range() {
    let cases = [
        ("[disturbance.wind]\nmean_speed = -3.0", "disturbance.wind.mean_speed", "-3", "[0, 100]"),
        ("[disturbance.wind]\nmean_speed = { uniform = [2.0, 150.0] }", "disturbance.wind.mean_speed", "150", "[0, 100]"),
        ("[disturbance.wind]\nmean_speed = 5.0\nspectrum = \"kaimal\"", "disturbance.wind.length_scale", "none", "> 0"),
        ("[disturbance.wind]\nmean_speed = 5.0\nspectrum = \"dryden\"\nlength_scale = 0.0", "disturbance.wind.length_scale", "0", "> 0"),
        (
            "[disturbance.wind]\nmean_speed = 5.0\nspectrum = \"dryden\"\nlength_scale = -10.0",
            "disturbance.wind.length_scale",
            "-10",
            "> 0",
        ),
        ("[disturbance.wind]\nspectrum = \"kaimal\"\nlength_scale = 100.0", "disturbance.wind.mean_speed", "0", "> 0"),
        ("[disturbance.wind]\nintensity = -0.1", "disturbance.wind.intensity", "-0.1", "[0, 1]"),
        ("[disturbance.wind]\nintensity = 1.5", "disturbance.wind.intensity", "1.5", "[0, 1]"),
        ("[disturbance.wind]\nair_density = -1.0", "disturbance.wind.air_density", "-1", ">= 0"),
        ("[disturbance.wind]\npayload_area = -2.0", "disturbance.wind.payload_area", "-2", ">= 0"),
        ("[disturbance.wind]\npayload_drag_coefficient = -1.0", "disturbance.wind.payload_drag_coefficient", "-1", ">= 0"),
        ("[disturbance.wind]\nhook_area = nan", "disturbance.wind.hook_area", "NaN", ">= 0"),
        ("[disturbance.wind]\nhook_drag_coefficient = -0.5", "disturbance.wind.hook_drag_coefficient", "-0.5", ">= 0"),
        ("[disturbance.wind]\ndirection = { uniform = [1.0, -1.0] }", "disturbance.wind.direction", "[1, -1]", "low <= high"),
        ("[disturbance.push]\nrate = -0.5", "disturbance.push.rate", "-0.5", "[0, 10]"),
        ("[disturbance.push]\nrate = 20.0", "disturbance.push.rate", "20", "[0, 10]"),
        ("[disturbance.push]\nmagnitude = { uniform = [-10.0, 10.0] }", "disturbance.push.magnitude", "-10", "[0, 1e7]"),
        ("[disturbance.push]\nmagnitude = 1.0e8", "disturbance.push.magnitude", "100000000", "[0, 1e7]"),
        ("[disturbance.push]\ndirection = inf", "disturbance.push.direction", "inf", "finite"),
        ("[task.anemometer]\nnoise = -0.1", "task.anemometer.noise", "-0.1", ">= 0"),
        ("[task.anemometer]\naveraging_time = nan", "task.anemometer.averaging_time", "NaN", ">= 0"),
        ("[task.anemometer]\ndelay = 500", "task.anemometer.delay", "500", "at most 100"),
    ];
    for (text, field, value, range) in cases {
        let msg = load(text).expect_err(text).to_string();
        assert!(msg.contains(field) && msg.contains(value) && msg.contains(range), "{text}: {msg}");
    }
    let msg = load("[disturbance.wind]\nspectrum = \"von_karman\"").expect_err("unknown spectrum").to_string();
    assert!(msg.contains("von_karman") && msg.contains("dryden") && msg.contains("kaimal"), "{msg}");
    let msg = load("[disturbance.gust]\nrate = 1.0").expect_err("unknown section").to_string();
    assert!(msg.contains("gust") && msg.contains("wind") && msg.contains("push"), "{msg}");
    // A good config round-trips through TOML.
    let good = load("[disturbance.wind]\nmean_speed = { uniform = [2.0, 12.0] }\nspectrum = \"kaimal\"\nlength_scale = 280.0\n[disturbance.push]\nrate = 0.2")
        .expect("valid");
    assert_eq!(EnvConfig::from_toml_str(&good.to_toml_string()).expect("round trip"), good);
}

#[test]
fn a_damped_payload_settles_to_the_wind_deflected_angle() {
    // Swing damping of ratio 0.2 at 15 m of rope (c = 2 ζ ω m l²), the axes
    // held, a steady 15 m/s radial wind from plumb: RK4 of the step's
    // accelerations with the drag of each stage's velocity.
    let (l, mut params) = (15.0, CraneParams { payload_mass: 2.0e4, ..CraneParams::default() });
    let omega = (params.gravity / l).sqrt();
    params.swing_damping = 2.0 * 0.2 * omega * params.payload_mass * l * l;
    let config = WindConfig::default();
    let air = Vector3::new(15.0, 0.0, 0.0);
    let derivative = |s: &CraneState| {
        let forces = disturbances::wind_forces(&config, s, air);
        CraneState { q: s.qd, qd: physics::accelerations_under(&params, [K; 3], s, [0.0; 3], Some(&forces)) }
    };
    let mut state = CraneState::at_rest(0.0, 10.0, l);
    let h = 0.02;
    for _ in 0..(150.0 / h) as usize {
        let k1 = derivative(&state);
        let at = |k: &CraneState, f: f64| CraneState { q: state.q + k.q * f, qd: state.qd + k.qd * f };
        let k2 = derivative(&at(&k1, h / 2.0));
        let k3 = derivative(&at(&k2, h / 2.0));
        let k4 = derivative(&at(&k3, h));
        state.q += (k1.q + (k2.q + k3.q) * 2.0 + k4.q) * (h / 6.0);
        state.qd += (k1.qd + (k2.qd + k3.qd) * 2.0 + k4.qd) * (h / 6.0);
    }
    let f = drag_force(air, Vector3::zeros(), config.air_density, 1.0, 1.0)
        * (config.payload_drag_coefficient * config.payload_area + config.hook_drag_coefficient * config.hook_area);
    let expected = (f.x / (params.payload_mass * params.gravity)).atan();
    // The swing decays as exp(−ζ ω t) = 1e-11 of its 5.5 mrad start by 150 s.
    assert!((state.q[ALPHA] - expected).abs() < 1e-9 && state.q[BETA].abs() < 1e-12, "α = {} against {expected}", state.q[ALPHA]);
    assert!(expected > 5e-3, "a visible deflection: {expected} rad");
}

#[test]
fn with_rigging_the_hook_and_the_payload_deflect_each_by_its_own_load() {
    // Each rope lies along the load below it: the sling carries the
    // payload's drag and weight, the hoist rope both bodies'.
    let params = CraneParams { hook_mass: 8.0e3, rigging_length: 4.0, ..CraneParams::default() };
    let (mp, mh, g) = (params.payload_mass, params.hook_mass, params.gravity);
    let config = WindConfig::default();
    let air = Vector3::new(18.0, -6.0, 0.0);
    let plumb = HookState { q: Vec7::from([0.0, 10.0, 15.0, 0.0, 0.0, 0.0, 0.0]), qd: Vec7::zeros() };
    let forces = disturbances::hook_wind_forces(&config, &params, &plumb, air);
    let along = |f: Vector3<f64>, weight: f64| (f.x.atan2(weight), (f.y / (f.norm_squared() + weight * weight).sqrt()).asin());
    let (a1, b1) = along(forces.payload + forces.hook, (mp + mh) * g);
    let (a2, b2) = along(forces.payload, mp * g);
    let deflected = HookState { q: Vec7::from([0.0, 10.0, 15.0, a1, b1, a2, b2]), qd: Vec7::zeros() };
    let qdd = physics::hook::accelerations(&params, [K; 3], &deflected, [0.0; 3], Some(&forces));
    for i in [ALPHA, BETA, ALPHA2, BETA2] {
        assert!(qdd[i].abs() < 1e-12, "coordinate {i}: {} at the equilibrium {:?}", qdd[i], deflected.q);
    }
    // The hoist rope leans further than the sling: the hook adds 18 % to the
    // drag (1.2 of 6.6 m² C_d A) but only 8 % to the weight.
    assert!(a1 > a2 && a2 > 0.0, "α1 = {a1}, α2 = {a2}");
}

#[test]
fn with_rigging_a_push_on_the_payload_changes_the_momentum_by_its_impulse() {
    let params = CraneParams { hook_mass: 8.0e3, rigging_length: 3.0, ..CraneParams::default() };
    for k in 0..10 {
        let crane = random_state(k);
        let x = |i: u32| ((k * 5 + i) as f64 * 0.414_213_56).fract() - 0.5;
        let rigging = Rigging { angles: [0.3 * x(0), 0.3 * x(1)], rates: [0.1 * x(2), 0.1 * x(3)] };
        let before = HookState::new(&crane, &rigging);
        let impulse = Vector3::new(2500.0 * x(4), 2500.0 * x(5), 0.0);
        let jump = disturbances::hook_push_velocity_jump(&params, [F; 3], &before, impulse);
        let after = HookState { q: before.q, qd: before.qd + jump };
        let dp = physics::hook::momentum(&params, &after) - physics::hook::momentum(&params, &before);
        // J_pᵀ P, from the bodies' velocities: ∂(J_p q̇)/∂q̇_i · P, by finite
        // differences of the (linear) velocity in q̇.
        let d = params.rigging_length;
        for i in 0..7 {
            let mut unit = before;
            unit.qd = Vec7::zeros();
            unit.qd[i] = 1.0;
            let expected = unit.payload_velocity(d).dot(&impulse);
            assert!((dp[i] - expected).abs() <= 1e-9 * impulse.norm() * 20.0, "state {k}, row {i}: {} against {expected}", dp[i]);
        }
        // The radial linear momentum of trolley, hook and payload carries P_r.
        let radial = |s: &HookState| {
            params.trolley_mass * s.qd[R] + params.hook_mass * s.hook_velocity(d).x + params.payload_mass * s.payload_velocity(d).x
        };
        assert!((radial(&after) - radial(&before) - impulse.x).abs() < 1e-9 * impulse.norm());
        // Kinematic axes hold their rates.
        let held = disturbances::hook_push_velocity_jump(&params, [K; 3], &before, impulse);
        assert!(held.fixed_rows::<3>(0).iter().all(|v| *v == 0.0) && held[ALPHA2] != 0.0);
    }
}

/// A kinematic crane held at rest in a steady wind of 15 m/s toward the
/// building's +x, its swing damped at ratio 0.3 on a 10 m rope.
fn steady_wind_env(seed: u64) -> CraneEnv {
    let (l, m, g): (f64, f64, f64) = (10.0, 2.0e4, 9.81);
    let c = 2.0 * 0.3 * (g / l).sqrt() * m * l * l;
    let text = format!(
        "[crane]\npayload_mass = {m}\nswing_damping = {c}\n[task]\ntime_limit = 200.0\n[task.start]\nrope = {l}\n\
         [disturbance.wind]\nmean_speed = 15.0\ndirection = 0.0\n"
    );
    let config = EnvConfig::load("polar_crane_kinematic", Some(text.parse::<toml::Table>().expect("toml"))).expect("valid");
    CraneEnv::new(Arc::new(config.into_inner()), seed)
}

#[test]
fn in_the_env_a_steady_wind_settles_the_payload_at_its_deflection() {
    for seed in [1, 2] {
        let mut env = steady_wind_env(seed);
        for _ in 0..1500 {
            let t = env.step(&[0.0, 0.0]);
            assert!(!t.terminated() && !t.truncated(), "{t:?}");
        }
        let (params, crane) = (env.episode().params, env.state().crane);
        let config = &env.config().disturbance.wind;
        let air = to_bridge(Vector3::new(15.0, 0.0, 0.0), crane.q[PHI]);
        let force = drag_force(air, Vector3::zeros(), config.air_density, 1.0, 1.0)
            * (config.payload_drag_coefficient * config.payload_area + config.hook_drag_coefficient * config.hook_area);
        let weight = params.suspended_mass() * params.gravity;
        let alpha = force.x.atan2(weight);
        let beta = (force.y / (force.norm_squared() + weight * weight).sqrt()).asin();
        let (a, b) = (crane.q[ALPHA], crane.q[BETA]);
        assert!((a - alpha).abs() < 1e-8 && (b - beta).abs() < 1e-8, "seed {seed}: ({a}, {b}) against ({alpha}, {beta})");
        assert!(alpha.hypot(beta) > 5e-3, "a visible deflection");
    }
}

#[test]
fn in_the_env_disturbances_are_seeded_per_env_and_reseeded_with_it() {
    let text = "[disturbance.wind]\nmean_speed = { uniform = [5.0, 15.0] }\nspectrum = \"kaimal\"\nlength_scale = 200.0\n\
                [disturbance.push]\nrate = 0.5\n";
    let config = Arc::new(load(text).expect("valid").into_inner());
    let run = |env: &mut CraneEnv| (0..200).map(|k| env.step(&[(k as f32 * 0.1).sin(), 0.3])).collect::<Vec<_>>();
    let (mut a, mut b, mut c) = (CraneEnv::new(config.clone(), 4), CraneEnv::new(config.clone(), 4), CraneEnv::new(config.clone(), 5));
    let (ra, rb) = (run(&mut a), run(&mut b));
    assert_eq!(ra, rb);
    assert_eq!(a.state(), b.state());
    // The episode's draws are those of the undisturbed config; the motion is not.
    let plain = CraneEnv::new(Arc::new(EnvConfig::load("polar_crane", None).expect("valid").into_inner()), 4);
    assert_eq!(plain.episode(), CraneEnv::new(config.clone(), 4).episode());
    let mut plain = plain;
    assert_ne!(run(&mut plain), ra);
    assert_ne!(run(&mut c), ra);
    // Reseeding restarts the streams: the same episode again.
    a.reset(Some(4));
    assert_eq!(run(&mut a), ra);
}

/// Observations and rewards of `steps` batch steps under gusts and pushes.
fn disturbed_rollout(threads: usize, steps: usize) -> Vec<(Vec<f32>, Vec<f32>)> {
    let text = "[task]\ntime_limit = 5.0\n[disturbance.wind]\nmean_speed = { uniform = [5.0, 15.0] }\nspectrum = \"dryden\"\n\
                length_scale = 120.0\n[disturbance.push]\nrate = 2.0\n";
    let n = 64;
    let mut batch = Batch::new(load(text).expect("valid"), n, 99, Some(threads), AutoReset::SameStep).expect("batch");
    let (d, a) = (batch.observation_size(), batch.action_size());
    let mut out = StepBuffers::new(n, d);
    batch.reset(Some(99), None, &mut out.observations).expect("reset");
    (0..steps)
        .map(|k| {
            let actions: Vec<f32> = (0..n * a).map(|j| ((j * 31 + k * 17) % 100) as f32 / 50.0 - 1.0).collect();
            batch.step(batch.check_actions(&actions).expect("actions"), out.output()).expect("step");
            (out.observations.clone(), out.rewards.clone())
        })
        .collect()
}

#[test]
fn disturbed_batches_do_not_depend_on_the_thread_count() {
    // 120 steps of 50-step episodes: every env crosses two autoresets, its
    // disturbance streams going on.
    let one = disturbed_rollout(1, 120);
    assert!(one == disturbed_rollout(3, 120));
}

/// A ZV move of the tower crane in a steady radial wind (no gusts), from
/// rest to rest: the payload ends at its wind-deflected rest, `l sin α*`
/// beside the target (`tan α* = F / (m g)`, the drag at rest against the
/// weight), and the task measures its swing about that rest, not about the
/// vertical (`docs/task.md`, "Success under wind").
#[test]
fn the_swing_is_measured_about_the_wind_deflected_rest() {
    let text = "[crane]\npayload_mass = 1.0e3\n[randomize]\npayload_mass = 1.0e3\n\
                [task]\ntime_limit = 90.0\n[task.start]\nslew = 0.0\ntrolley = 20.0\nrope = 20.0\n\
                [task.target]\nslew_offset = 0.0\ntrolley = 30.0\n\
                [disturbance.wind]\nmean_speed = 10.0\ndirection = 0.0\n";
    let config = EnvConfig::load("tower_crane", Some(text.parse::<toml::Table>().expect("toml"))).expect("config");
    let wind = config.disturbance.wind.clone();
    let drag =
        0.5 * wind.air_density * (wind.payload_drag_coefficient * wind.payload_area + wind.hook_drag_coefficient * wind.hook_area) * 100.0;
    let deflection = (drag / (1.0e3 * config.crane.gravity)).atan();
    let raw = config.clone().into_inner();
    let mut evaluation = cranegym_env::Evaluation::new(config, 1, 0, Some(1), 0).expect("evaluation");
    let operator = cranegym_env::Operator::new(&raw, Some(cranegym_env::shaping::ShaperKind::Zv.into())).expect("operator");
    evaluation.run(&mut [Box::new(operator) as Box<dyn cranegym_env::Controller>]).expect("run");
    let metrics = evaluation.metrics()[0].expect("ended");
    println!("α* = {deflection:.5} rad, final error {:.4} m, residual {:.4}°", metrics.final_pos_error_m, metrics.residual_swing_deg);
    assert!(deflection > 0.04, "a deflection the test can see: {deflection} rad");
    assert!(
        (metrics.final_pos_error_m - 20.0 * deflection.sin()).abs() < 0.02,
        "{} m vs l sin α* = {} m",
        metrics.final_pos_error_m,
        20.0 * deflection.sin()
    );
    assert!(
        metrics.residual_swing_deg < 0.05 * deflection.to_degrees(),
        "{}° about the rest vs α* = {}°",
        metrics.residual_swing_deg,
        deflection.to_degrees()
    );
}

/// The info rows' wind of env `i` of a batch: `(wind_x, wind_y, wind_z)`.
fn info_wind(out: &StepBuffers, i: usize) -> [f64; 3] {
    let (width, x) = (INFO_FIELDS.len(), INFO_FIELDS.iter().position(|f| *f == "wind_x").expect("a wind field"));
    assert_eq!(INFO_FIELDS[x..x + 3], ["wind_x", "wind_y", "wind_z"]);
    out.infos[i * width + x..i * width + x + 3].try_into().expect("three components")
}

/// Every step's info row carries the wind its period was integrated in, bit
/// for bit the period an independent [`Disturbances`] of the env's seed
/// draws, across autoresets (where the stream goes on into the next
/// episode's mean); a next-step reset's row, which integrated nothing, zero.
#[test]
fn the_info_row_carries_the_wind_of_each_step_period() {
    let text = "[task]\ntime_limit = 2.0\n[disturbance.wind]\nmean_speed = { uniform = [5.0, 15.0] }\n\
                direction = { uniform = [-3.0, 3.0] }\nspectrum = \"kaimal\"\nlength_scale = 150.0\n";
    let config = load(text).expect("valid");
    let (section, dt) = (config.disturbance.clone(), config.sim.dt);
    let (n, seed) = (3, 40);
    for autoreset in [AutoReset::SameStep, AutoReset::NextStep] {
        let mut batch = Batch::new(config.clone(), n, seed, Some(1), autoreset).expect("batch");
        let mut out = StepBuffers::new(n, batch.observation_size());
        batch.reset(Some(seed), None, &mut out.observations).expect("reset");
        let mut reference: Vec<Disturbances> = (0..n as u64).map(|i| Disturbances::new(seed + i)).collect();
        reference.iter_mut().for_each(|d| d.start_episode(&section, dt));
        let (mut resets, mut ended) = (0, vec![false; n]);
        let zero = vec![0.0; n * batch.action_size()];
        // 2.5 episodes of 20 steps.
        for _ in 0..50 {
            batch.step(batch.check_actions(&zero).expect("actions"), out.output()).expect("step");
            for (i, d) in reference.iter_mut().enumerate() {
                if ended[i] {
                    assert_eq!(info_wind(&out, i), [0.0; 3], "{autoreset:?}: the reset row");
                    (ended[i], resets) = (false, resets + 1);
                    d.start_episode(&section, dt);
                    continue;
                }
                let wind = d.period(&section, dt).wind;
                assert_eq!(info_wind(&out, i), [wind.x, wind.y, wind.z], "{autoreset:?}, env {i}");
                assert!(wind.norm() > 1.0 && wind.z == 0.0, "a horizontal wind near its 5-15 m/s mean: {wind}");
                let done = out.terminated[i] == 1 || out.truncated[i] == 1;
                if done && autoreset == AutoReset::NextStep {
                    ended[i] = true;
                } else if done {
                    // SameStep: the ending step's row is the old episode's,
                    // the reset follows within the step.
                    d.start_episode(&section, dt);
                    resets += 1;
                }
            }
        }
        assert_eq!(resets, 2 * n, "{autoreset:?}: every env crossed two autoresets");
    }
}

/// An env of the polar crane in a Kaimal wind of 4-8 m/s whose anemometer
/// is `anemometer` (a TOML inline table).
fn anemometer_env(anemometer: &str, spectrum: &str, seed: u64) -> CraneEnv {
    let text = format!(
        "[task]\nanemometer = {anemometer}\n[disturbance.wind]\nmean_speed = {{ uniform = [4.0, 8.0] }}\nspectrum = \"{spectrum}\"\n\
         length_scale = 200.0\nintensity = 0.2\n"
    );
    CraneEnv::new(Arc::new(load(&text).expect("valid").into_inner()), seed)
}

/// The last four observation entries times the wind scale [m/s], and the rest.
fn read(env: &mut CraneEnv, scale: f64) -> ([f64; 4], Vec<f32>) {
    let mut out = vec![0.0; cranegym_env::observation_size(env.config())];
    env.observe(&mut out);
    let (rest, wind) = out.split_at(out.len() - 4);
    (std::array::from_fn(|i| f64::from(wind[i]) * scale), rest.to_vec())
}

#[test]
fn the_anemometer_reads_the_wind_its_delay_late_in_the_bridge_frame_and_changes_nothing_else() {
    let (delay, seed, dt) = (3, 8, 0.1);
    let scale = 8.0 * (1.0 + 3.0 * 0.2);
    let mut sensed = anemometer_env("{ enabled = true, noise = 0.0, delay = 3, averaging_time = 0.0 }", "kaimal", seed);
    let mut plain = anemometer_env("{ enabled = false }", "kaimal", seed);
    assert_eq!(cranegym_env::observation_size(sensed.config()), cranegym_env::observation_size(plain.config()) + 4);
    assert_eq!(
        &cranegym_env::observation_names(sensed.config())[22..],
        ["wind_radial", "wind_tangential", "wind_mean_radial", "wind_mean_tangential"]
    );
    // The wind record of the env's own streams, as the period generator gives it.
    let section = sensed.config().disturbance.clone();
    let mut reference = Disturbances::new(seed);
    reference.start_episode(&section, dt);
    let record: Vec<Vector3<f64>> = (0..201).map(|_| reference.period(&section, dt).wind).collect();
    let mut plain_observation = vec![0.0; cranegym_env::observation_size(plain.config())];
    for k in 0..200 {
        let (wind, rest) = read(&mut sensed, scale);
        plain.observe(&mut plain_observation);
        assert_eq!(rest, plain_observation, "step {k}: the other entries unchanged");
        // After k periods the wind now is the record's k-th; read `delay` periods late.
        let expected = to_bridge(record[k.max(delay) - delay], sensed.state().crane.q[PHI]);
        for (i, value) in [expected.x, expected.y, expected.x, expected.y].into_iter().enumerate() {
            assert!((wind[i] - value).abs() < 1e-5 * scale, "step {k}, entry {i}: {} against {value}", wind[i]);
        }
        let action = [(k as f32 * 0.07).sin(), 0.4];
        assert_eq!(sensed.step(&action), plain.step(&action), "step {k}: the same transition");
    }
    assert_eq!(sensed.episode(), plain.episode());
}

#[test]
fn the_anemometer_noise_and_running_mean_have_their_analytic_statistics() {
    // A steady wind (no spectrum): every reading is the wind plus white noise
    // of the configured deviation, and the first-order running mean of gain
    // g = 1 − exp(−dt/T) has the stationary deviation σ √(g / (2 − g)).
    let (noise, averaging, dt, scale): (f64, f64, f64, f64) = (0.4, 2.0, 0.1, 8.0);
    let gain = -(-dt / averaging).exp_m1();
    let expected_mean_sd = noise * (gain / (2.0 - gain)).sqrt();
    let (mut errors, mut mean_errors) = (Vec::new(), Vec::new());
    for seed in 0..40 {
        let mut env =
            anemometer_env(&format!("{{ enabled = true, noise = {noise}, delay = 0, averaging_time = {averaging} }}"), "none", seed);
        for k in 0..600 {
            let (wind, _) = read(&mut env, scale);
            // The wind now is the one the next period is held at.
            let truth = to_bridge(env.clone().step_period(&[0.0, 0.0]).wind, env.state().crane.q[PHI]);
            errors.extend([wind[0] - truth.x, wind[1] - truth.y]);
            if k >= 200 {
                mean_errors.extend([wind[2] - truth.x, wind[3] - truth.y]);
            }
            env.step_period(&[0.0, 0.0]);
        }
    }
    let moments = |x: &[f64]| {
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        (mean, (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / x.len() as f64).sqrt())
    };
    let (bias, sd) = moments(&errors);
    assert!(bias.abs() < 0.01 && (sd / noise - 1.0).abs() < 0.03, "reading: bias {bias}, deviation {sd} against {noise}");
    let (bias, sd) = moments(&mean_errors);
    assert!(bias.abs() < 0.02 && (sd / expected_mean_sd - 1.0).abs() < 0.1, "mean: bias {bias}, deviation {sd} against {expected_mean_sd}");
}

#[test]
fn the_error_filter_attenuates_a_swing_as_a_first_order_lag() {
    // A free swing of amplitude a = l α0 under a resting trolley at the
    // target: the payload error is −a cos ωt (ω = √(g/l)), its fine entry
    // tanh(−a cos ωt / fine_scale) linear to 1e-4 at a = 2 cm, and a first
    // order lag of time constant T passes it with the gain 1 / √(1 + (ωT)²).
    let (l, alpha0, time_constant, scale) = (10.0, 0.002, 5.0, 0.5);
    let text = format!(
        "[task]\ntime_limit = 200.0\nhold_time = 150.0\nerror_filter = {{ enabled = true, time_constant = {time_constant} }}\n\
         [task.start]\ntrolley = 10.0\nrope = {l}\nswing_radial = {alpha0}\n[task.target]\ntrolley = 10.0\nslew_offset = 0.0\n"
    );
    let config = EnvConfig::load("polar_crane_kinematic", Some(text.parse::<toml::Table>().expect("toml"))).expect("valid");
    let mut env = CraneEnv::new(Arc::new(config.into_inner()), 3);
    let size = cranegym_env::observation_size(env.config());
    assert_eq!(
        &cranegym_env::observation_names(env.config())[size - 2..],
        ["filtered_payload_error_radial", "filtered_payload_error_tangential"]
    );
    let mut out = vec![0.0; size];
    env.observe(&mut out);
    assert_eq!(out[size - 2..], out[17..19], "the filter starts at the first error");
    let omega = (env.episode().params.gravity / l).sqrt();
    let (mut peak, mut sum, mut n) = (0.0f64, 0.0, 0);
    for k in 1..=1200 {
        let t = env.step(&[0.0, 0.0]);
        assert!(!t.terminated() && !t.truncated(), "step {k}: {t:?}");
        env.observe(&mut out);
        if k > 600 {
            // 60 s = 12 T after the start: the transient is gone (e^-12).
            let y = f64::from(out[size - 2]);
            (peak, sum, n) = (peak.max(y.abs()), sum + y, n + 1);
        }
    }
    let expected = (l * alpha0 / scale) / (1.0 + (omega * time_constant).powi(2)).sqrt();
    assert!((peak / expected - 1.0).abs() < 0.02, "swing gain: {peak} against {expected}");
    // The mean of 60 s, 9.5 swing periods: at most a half period's share,
    // `expected / (9.5 π)`, from zero.
    assert!((sum / n as f64).abs() < 0.04 * expected, "no steady part: mean {}", sum / n as f64);
}
