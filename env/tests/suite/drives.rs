//! The speed-reference drives, through the closed loop of the environment.

use cranegym_env::physics::{PHI, R, momentum};
use cranegym_env::{EnvConfig, EnvState, Episode, sample_episode, step};
use rand::SeedableRng;
use rand_pcg::Pcg64;

fn setup(preset: &str, extra: &str) -> (EnvConfig, Episode, EnvState) {
    let text = format!("[task]\ntime_limit = 1000.0\nswing_limit = 0.5\n[task.start]\nslew = 0.0\ntrolley = -15.0\nrope = 10.0\n{extra}");
    let config = EnvConfig::load(preset, Some(text.parse().expect("toml"))).expect("config").into_inner();
    let (episode, state) = sample_episode(&config, &mut Pcg64::seed_from_u64(1));
    (config, episode, state)
}

fn run(config: &EnvConfig, episode: &Episode, state: &mut EnvState, action: [f32; 2], steps: usize) -> Vec<(f64, f64)> {
    (0..steps)
        .map(|_| {
            step(config, episode, state, &action);
            (state.crane.qd[PHI], state.crane.qd[R])
        })
        .collect()
}

#[test]
fn kinematic_speed_ramps_at_the_acceleration_limit_then_lags() {
    let (config, episode, mut state) = setup("polar_crane_kinematic", "");
    let drive = config.drives.trolley;
    let dt = config.sim.dt;
    let speeds: Vec<f64> = run(&config, &episode, &mut state, [0.0, 1.0], 200).iter().map(|s| s.1).collect();
    // The ramp phase: exactly max_accel while (v_ref − v)/τ exceeds it.
    let ramp_end = drive.max_speed - drive.max_accel * drive.time_constant;
    for (k, v) in speeds.iter().enumerate() {
        let t = (k + 1) as f64 * dt;
        if t * drive.max_accel < ramp_end - 1e-9 {
            assert!((v - drive.max_accel * t).abs() < 1e-9, "t = {t}: {v}");
        }
        assert!(*v <= drive.max_speed + 1e-12);
    }
    // Then the first-order approach: the gap closes as exp(−t/τ).
    assert!((speeds[199] - drive.max_speed).abs() < 1e-9);
}

#[test]
fn kinematic_small_reference_is_a_first_order_lag() {
    let (config, episode, mut state) = setup("polar_crane_kinematic", "");
    let drive = config.drives.trolley;
    let fraction = 0.05; // v_ref / τ = 0.017 m/s² < max_accel: never clamped
    let speeds = run(&config, &episode, &mut state, [0.0, fraction], 40);
    for (k, (_, v)) in speeds.iter().enumerate() {
        let t = (k + 1) as f64 * config.sim.dt;
        let expected = fraction as f64 * drive.max_speed * (1.0 - (-t / drive.time_constant).exp());
        // RK4 with h/τ = 0.2: local error ~ (h/τ)⁵/120.
        assert!((v - expected).abs() < 2e-5 * drive.max_speed, "t = {t}: {v} vs {expected}");
    }
}

#[test]
fn force_drive_tracks_its_reference_and_respects_the_force_limit() {
    let (config, episode, mut state) = setup("polar_crane", "[randomize]\npayload_mass = 2.0e4\n");
    let drive = config.drives.trolley;
    let speeds = run(&config, &episode, &mut state, [1.0, 1.0], 600);
    // The undamped swing makes the speed ripple; its mean over the last
    // 20 s (several swing periods) is on the reference.
    let mean = |f: fn(&(f64, f64)) -> f64| speeds[400..].iter().map(f).sum::<f64>() / 200.0;
    let (slew, trolley) = (mean(|s| s.0), mean(|s| s.1));
    assert!((trolley - drive.max_speed).abs() < 2e-3 * drive.max_speed, "trolley speed {trolley}");
    assert!((slew - config.drives.slew.max_speed).abs() < 2e-3 * config.drives.slew.max_speed, "slew speed {slew}");
    let overshoot = speeds.iter().map(|s| s.1).fold(0.0, f64::max) - drive.max_speed;
    assert!(overshoot < 0.05 * drive.max_speed, "overshoot {overshoot}");
}

#[test]
fn saturated_force_drive_accelerates_a_heavy_load_later() {
    // A weak drive: 10 kN cannot give 297 t the 0.1 m/s² of the ramp.
    let max_force = 1.0e4;
    let extra = format!("[drives.trolley]\nmax_force = {max_force}\n[randomize]\npayload_mass = 2.17e5\n");
    let (config, episode, mut state) = setup("polar_crane", &extra);
    let drive = config.drives.trolley;
    let dt = config.sim.dt;
    // Without slew, ∂L/∂r = 0, so the trolley's generalised momentum obeys
    // ṗ_r = F exactly: saturated at F_max it grows as F_max t.
    let mut speeds = Vec::new();
    for k in 1..=600 {
        step(&config, &episode, &mut state, &[0.0, 1.0]);
        speeds.push(state.crane.qd[R]);
        let t = k as f64 * dt;
        let p = momentum(&episode.params, &state.crane)[R];
        assert!(p <= max_force * t * (1.0 + 1e-9), "t = {t}: p_r = {p}");
        if (1.0..=4.0).contains(&t) {
            assert!(p >= max_force * (t - 1.0), "t = {t}: p_r = {p}: the drive is not saturated");
        }
    }
    // Anti-windup: despite the long saturation the speed settles without a
    // large overshoot.
    let overshoot = speeds.iter().fold(0.0_f64, |m, v| m.max(*v)) - drive.max_speed;
    assert!(overshoot < 0.1 * drive.max_speed, "overshoot {overshoot}");
    let mean = speeds[400..].iter().sum::<f64>() / 200.0;
    assert!((mean - drive.max_speed).abs() < 0.01 * drive.max_speed, "mean speed {mean}");
}
