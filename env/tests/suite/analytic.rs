//! The analytic results of `docs/model.md` ("Analytic checks"), reproduced by
//! the nonlinear simulator.
//!
//! Tolerances are set well below the size of the effect a wrong sign or a
//! missing term would have, and well above the integration error.

use std::f64::consts::PI;

use cranegym_env::physics::{self, ALPHA, BETA, L, PHI, R, apply_stops};
use cranegym_env::{CraneParams, CraneState, DriveKind, Vec5, simulate};

const K: DriveKind = DriveKind::Kinematic;
const F: DriveKind = DriveKind::Force;

/// Substeps at `dt = 0.1 s` for the conservation checks: fine enough that
/// integration drift stays far below the tolerances.
const SUBSTEPS: usize = 4;

fn params() -> CraneParams {
    CraneParams::default()
}

/// The default crane on an unbounded runway, for long constant-acceleration
/// runs that would otherwise hit the end stops.
fn long_runway() -> CraneParams {
    CraneParams { trolley_min: -1e4, trolley_max: 1e4, ..CraneParams::default() }
}

fn state(q: [f64; 5], qd: [f64; 5]) -> CraneState {
    CraneState { q: Vec5::from(q), qd: Vec5::from(qd) }
}

/// Times at which `signal` crosses zero downward, by linear interpolation
/// (accurate near a pendulum's zero crossing, where the curvature vanishes).
fn downward_crossings(signal: &[f64], dt: f64) -> Vec<f64> {
    signal.windows(2).enumerate().filter(|(_, w)| w[0] > 0.0 && w[1] <= 0.0).map(|(k, w)| (k as f64 + w[0] / (w[0] - w[1])) * dt).collect()
}

fn mean_period(signal: &[f64], dt: f64) -> f64 {
    let crossings = downward_crossings(signal, dt);
    assert!(crossings.len() >= 3, "too few oscillations");
    (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64
}

fn column(rows: &[[f64; 10]], index: usize) -> Vec<f64> {
    rows.iter().map(|row| row[index]).collect()
}

/// Complete elliptic integral of the first kind `K(k)` by the
/// arithmetic–geometric mean: `K = π / (2 AGM(1, √(1 − k²)))`.
fn elliptic_k(k: f64) -> f64 {
    let (mut a, mut b) = (1.0, (1.0 - k * k).sqrt());
    while (a - b).abs() > 1e-15 {
        (a, b) = (0.5 * (a + b), (a * b).sqrt());
    }
    PI / (2.0 * a)
}

fn free_swing_period(l: f64, amplitude: f64, dt: f64, steps: usize) -> f64 {
    let rows =
        simulate(&params(), [K; 3], state([0.0, 10.0, l, amplitude, 0.0], [0.0; 5]), &vec![[0.0; 3]; steps], dt, 8).expect("simulate");
    mean_period(&column(&rows, ALPHA), dt)
}

#[test]
fn small_angle_period_is_two_pi_sqrt_l_over_g() {
    for l in [2.0, 10.0, 40.0] {
        let t0 = 2.0 * PI * (l / params().gravity).sqrt();
        let period = free_swing_period(l, 1e-3, 0.01, (10.0 * t0 / 0.01) as usize);
        assert!((period / t0 - 1.0).abs() < 1e-6, "l = {l}: {period} vs {t0}");
    }
}

#[test]
fn finite_amplitude_period_follows_the_elliptic_integral() {
    let l = 10.0;
    let t0 = 2.0 * PI * (l / params().gravity).sqrt();
    for theta in [0.2, 0.5, 1.0, 2.0] {
        let exact = t0 * 2.0 / PI * elliptic_k((theta / 2.0_f64).sin());
        let period = free_swing_period(l, theta, 0.01, (6.0 * exact / 0.01) as usize);
        assert!((period / exact - 1.0).abs() < 1e-6, "theta0 = {theta}: {period} vs {exact}");
    }
    // The two-term series T0 (1 + θ0²/16) at a moderate amplitude, where the
    // next term (11 θ0⁴ / 3072 = 5.7e-6) is below the tolerance.
    let theta = 0.2;
    let period = free_swing_period(l, theta, 0.01, (6.0 * t0 / 0.01) as usize);
    assert!((period / (t0 * (1.0 + theta * theta / 16.0)) - 1.0).abs() < 1e-5);
}

/// Residual amplitude after a trolley acceleration `a` held for `ta` from
/// rest, then constant speed: `√(α² + (α̇/ω0)²)` at the end of a coast.
fn residual_after_acceleration(l: f64, a: f64, ta: f64) -> (f64, f64) {
    // A step that divides `ta` exactly, so the acceleration ends on time.
    let accel_steps = (ta / 0.01).ceil() as usize;
    let dt = ta / accel_steps as f64;
    let mut inputs = vec![[0.0, a, 0.0]; accel_steps];
    inputs.extend(vec![[0.0; 3]; 1000]);
    let rows = simulate(&long_runway(), [K; 3], state([0.0, 0.0, l, 0.0, 0.0], [0.0; 5]), &inputs, dt, 4).expect("simulate");
    let omega = (params().gravity / l).sqrt();
    let last = rows.last().expect("rows");
    let amplitude = (last[ALPHA].powi(2) + (last[5 + ALPHA] / omega).powi(2)).sqrt();
    let peak_during = rows[..=accel_steps].iter().map(|r| r[ALPHA].abs()).fold(0.0, f64::max);
    (amplitude, peak_during)
}

#[test]
fn residual_swing_after_constant_acceleration() {
    let g = params().gravity;
    let l = 10.0;
    let omega = (g / l).sqrt();
    for (a, ta) in [(0.2, 10.0), (0.4, 10.0), (0.6, 10.0), (0.1, 2.5), (0.3, 7.0)] {
        let (residual, peak) = residual_after_acceleration(l, a, ta);
        let expected = 2.0 * a / g * (omega * ta / 2.0).sin().abs();
        // The small-angle formula is exact to O(θ²): 0.5 % at the 0.12 rad of the
        // largest case.
        assert!((residual / expected - 1.0).abs() < 5e-3, "a = {a}, Ta = {ta}: {residual} vs {expected}");
        // During the acceleration the payload swings about −atan(a/g) with
        // that amplitude, so after half a period its peak is twice the steady
        // deflection.
        if ta > PI / omega {
            assert!((peak / (2.0 * (a / g).atan()) - 1.0).abs() < 5e-3, "peak {peak}");
        }
    }
}

#[test]
fn acceleration_over_whole_periods_leaves_no_residual_swing() {
    let g = params().gravity;
    let l = 10.0;
    for (a, periods) in [(0.2, 1.0), (0.2, 10.0), (0.6, 3.0)] {
        // During the acceleration the payload swings about the tilted
        // equilibrium under the effective gravity √(g² + a²), with amplitude
        // atan(a/g): its exact period is that of a pendulum of that amplitude.
        let g_eff = (g * g + a * a).sqrt();
        let theta = (a / g).atan();
        let period = 2.0 * PI * (l / g_eff).sqrt() * 2.0 / PI * elliptic_k((theta / 2.0).sin());
        let (residual, _) = residual_after_acceleration(l, a, periods * period);
        assert!(residual < 1e-3 * 2.0 * a / g, "a = {a}, {periods} periods: residual {residual}");

        // At the small-angle period 2π√(l/g) the residual is still below 1 %
        // of the worst case 2a/g for a single period (the study's finding).
        if periods == 1.0 {
            let (residual, _) = residual_after_acceleration(l, a, 2.0 * PI * (l / g).sqrt());
            assert!(residual < 1e-2 * 2.0 * a / g, "a = {a}: residual {residual} at the small-angle period");
        }
    }
}

#[test]
fn steady_deflection_under_constant_acceleration() {
    let g = params().gravity;
    for a in [0.1, -0.3, 1.0] {
        let alpha = -(a / g).atan();
        let rows = simulate(
            &long_runway(),
            [K; 3],
            state([0.0, 0.0, 12.0, alpha, 0.0], [0.0, 0.05, 0.0, 0.0, 0.0]),
            &vec![[0.0, a, 0.0]; 100],
            0.1,
            SUBSTEPS,
        )
        .expect("simulate");
        for row in &rows {
            assert!((row[ALPHA] - alpha).abs() < 1e-10, "a = {a}: alpha {} vs {alpha}", row[ALPHA]);
            assert!(row[BETA].abs() < 1e-12);
        }
    }
}

#[test]
fn conical_pendulum_under_constant_slew_rate() {
    let g = params().gravity;
    let (r, l) = (15.0, 10.0);
    for omega in [0.02, 0.1, 0.3] {
        // Solve tan α = Ω² (r + l sin α) / g by Newton's method.
        let mut alpha: f64 = 0.0;
        for _ in 0..50 {
            let f = alpha.tan() - omega * omega * (r + l * alpha.sin()) / g;
            let df = 1.0 / alpha.cos().powi(2) - omega * omega * l * alpha.cos() / g;
            alpha -= f / df;
        }
        let rows =
            simulate(&params(), [K; 3], state([0.0, r, l, alpha, 0.0], [omega, 0.0, 0.0, 0.0, 0.0]), &vec![[0.0; 3]; 1200], 0.1, SUBSTEPS)
                .expect("simulate");
        for row in &rows {
            assert!((row[ALPHA] - alpha).abs() < 1e-9 * (1.0 + alpha), "Ω = {omega}: α {} vs {alpha}", row[ALPHA]);
            assert!(row[BETA].abs() < 1e-9, "Ω = {omega}: β {}", row[BETA]);
        }
    }
}

#[test]
fn force_drives_give_the_coupled_frequencies() {
    let p = params();
    let g = p.gravity;
    let (r, l) = (12.0, 10.0);
    let dt = 0.01;
    let steps = 6000;

    // Free trolley (force drive, zero force): radial swing at
    // ω² = (g/l)(1 + m2/m1).
    let rows = simulate(&p, [K, F, K], state([0.0, r, l, 1e-3, 0.0], [0.0; 5]), &vec![[0.0; 3]; steps], dt, 4).expect("simulate");
    let radial = 2.0 * PI / mean_period(&column(&rows, ALPHA), dt);
    let expected = (g / l * (1.0 + p.payload_mass / p.trolley_mass)).sqrt();
    assert!((radial / expected - 1.0).abs() < 1e-5, "radial {radial} vs {expected}");

    // Free bridge: tangential swing at ω² = (g/l)(1 + m2 r² / (J + m1 r²)).
    let rows = simulate(&p, [F, K, K], state([0.0, r, l, 0.0, 1e-3], [0.0; 5]), &vec![[0.0; 3]; steps], dt, 4).expect("simulate");
    let tangential = 2.0 * PI / mean_period(&column(&rows, BETA), dt);
    let expected = (g / l * (1.0 + p.payload_mass * r * r / (p.bridge_inertia + p.trolley_mass * r * r))).sqrt();
    assert!((tangential / expected - 1.0).abs() < 1e-5, "tangential {tangential} vs {expected}");

    // Kinematic drives: the uncoupled frequency √(g/l) in both planes.
    let rows = simulate(&p, [K; 3], state([0.0, r, l, 1e-3, 1e-3], [0.0; 5]), &vec![[0.0; 3]; steps], dt, 4).expect("simulate");
    for index in [ALPHA, BETA] {
        let omega = 2.0 * PI / mean_period(&column(&rows, index), dt);
        assert!((omega / (g / l).sqrt() - 1.0).abs() < 1e-5);
    }
}

#[test]
fn energy_and_angular_momentum_are_conserved_without_inputs() {
    let p = params();
    // Free slew and trolley, hoist held at constant length (a workless
    // constraint): energy and the vertical angular momentum are conserved.
    let initial = state([0.3, 8.0, 9.0, 0.15, -0.1], [0.01, 0.05, 0.0, -0.05, 0.08]);
    let rows = simulate(&p, [F, F, K], initial, &vec![[0.0; 3]; 1200], 0.1, SUBSTEPS).expect("simulate");
    let to_state = |row: &[f64; 10]| state(row[..5].try_into().expect("q"), row[5..].try_into().expect("qd"));
    let e0 = physics::energy(&p, &initial);
    let p0 = physics::momentum(&p, &initial)[PHI];
    // Scale: the swing energy m2 g l (1 − cos θ) of the initial amplitude.
    let swing_energy = p.payload_mass * p.gravity * initial.q[L] * (1.0 - 0.18_f64.cos());
    for row in &rows {
        let s = to_state(row);
        let de = (physics::energy(&p, &s) - e0).abs() / swing_energy;
        let dp = (physics::momentum(&p, &s)[PHI] - p0).abs() / p0.abs();
        assert!(de < 1e-5, "energy drift {de}");
        assert!(dp < 1e-7, "angular momentum drift {dp}");
    }
    // The trolley and the slew really moved: the test exercises the coupling.
    let last = rows.last().expect("rows");
    assert!((last[R] - initial.q[R]).abs() > 1.0 && (last[PHI] - initial.q[PHI]).abs() > 0.5);
}

#[test]
fn jacobi_integral_is_conserved_at_constant_slew_rate() {
    let p = params();
    let initial = state([0.0, 15.0, 10.0, 0.2, 0.1], [0.1, 0.0, 0.0, 0.0, -0.05]);
    let rows = simulate(&p, [K; 3], initial, &vec![[0.0; 3]; 1200], 0.1, SUBSTEPS).expect("simulate");
    let j0 = physics::jacobi_integral(&p, &initial);
    let scale = p.payload_mass * p.gravity * initial.q[L] * (1.0 - 0.2_f64.cos());
    let mut energy_change: f64 = 0.0;
    for row in &rows {
        let s = state(row[..5].try_into().expect("q"), row[5..].try_into().expect("qd"));
        assert!((physics::jacobi_integral(&p, &s) - j0).abs() / scale < 1e-6);
        energy_change = energy_change.max((physics::energy(&p, &s) - physics::energy(&p, &initial)).abs() / scale);
    }
    // The energy itself is not conserved here (the drive does work), so the
    // check above is not the energy test in disguise.
    assert!(energy_change > 1e-2, "energy changed by only {energy_change}");
}

#[test]
fn slow_hoisting_scales_the_swing_as_l_to_the_minus_three_quarters() {
    let p = params();
    let g = p.gravity;
    for (l0, l1) in [(10.0, 20.0), (30.0, 8.0)] {
        let speed = (l1 - l0) / 2000.0;
        let amplitude0 = 0.02;
        let rows =
            simulate(&p, [K; 3], state([0.0, 10.0, l0, amplitude0, 0.0], [0.0, 0.0, speed, 0.0, 0.0]), &vec![[0.0; 3]; 20000], 0.1, 4)
                .expect("simulate");
        let last = rows.last().expect("rows");
        assert!((last[L] - l1).abs() < 1e-6);
        let omega = (g / l1).sqrt();
        let amplitude = (last[ALPHA].powi(2) + (last[5 + ALPHA] / omega).powi(2)).sqrt();
        let expected = amplitude0 * (l1 / l0).powf(-0.75);
        assert!((amplitude / expected - 1.0).abs() < 5e-3, "{l0} -> {l1}: {amplitude} vs {expected}");
    }
}

#[test]
fn end_stop_conserves_the_momentum_of_the_free_coordinates() {
    let p = params();
    for kinds in [[K; 3], [F, F, K], [F, F, F]] {
        let mut s = state([0.0, p.trolley_max + 0.01, 10.0, 0.1, 0.05], [0.01, 0.15, 0.02, -0.1, 0.2]);
        // Momentum just before the impact, at the stop.
        let mut at_stop = s;
        at_stop.q[R] = p.trolley_max;
        let before = physics::momentum(&p, &at_stop);
        let events = apply_stops(&p, kinds, &mut s);
        assert!(events.trolley && !events.hoist);
        assert_eq!(s.q[R], p.trolley_max);
        assert_eq!(s.qd[R], 0.0);
        let after = physics::momentum(&p, &s);
        for (i, kind) in [(PHI, kinds[0]), (L, kinds[2]), (ALPHA, F), (BETA, F)] {
            if kind == F {
                assert!((after[i] - before[i]).abs() < 1e-9 * before[i].abs().max(1.0), "p[{i}] changed under {kinds:?}");
            }
        }
        // The payload keeps moving: its swing rate jumps forward.
        assert!(s.qd[ALPHA] > -0.1 + 1e-3);
    }
}

#[test]
fn hoist_stops_at_the_rope_limits() {
    let p = params();
    let rows = simulate(&p, [K; 3], state([0.0, 5.0, p.rope_max - 0.5, 0.0, 0.0], [0.0, 0.0, 0.2, 0.0, 0.0]), &vec![[0.0; 3]; 100], 0.1, 2)
        .expect("simulate");
    let last = rows.last().expect("rows");
    assert_eq!(last[L], p.rope_max);
    assert_eq!(last[5 + L], 0.0);
}
