//! Justifies the default substeps (`docs/model.md`, "Integration and guards"): over a 120 s episode of
//! hard full-speed moves, the swing angles at each preset's `dt` and
//! substeps stay within 1e-4 rad of a converged solution (512 substeps), on
//! the most demanding default scenario: the shortest default rope, the rated
//! load and the preset's drives (the force drives' PI loops add the fastest
//! poles). Where a preset needs more than one substep, one fewer must miss.
//! The hook model's substeps, which follow its fast swing, meet the same
//! accuracy for the payload's swing.
//!
//! Measured (max swing error, rad): polar_crane 3.6e-5 at 1 substep;
//! polar_crane_kinematic 3.7e-5 at 1; tower_crane 4.9e-2 at 1, 9.4e-6 at 2.

use cranegym_env::physics::{ALPHA, BETA};
use cranegym_env::{DEFAULT_PRESET, DEFAULT_SUBSTEPS, EnvConfig, preset_text, sample_episode, step};
use rand::SeedableRng;
use rand_pcg::Pcg64;

fn scenario(preset: &str, substeps: Option<usize>) -> EnvConfig {
    // Start where the ±11.3 s full-speed runs stay clear of the end stops,
    // with the heaviest payload of the preset's randomization.
    let (trolley, payload) = if preset == "tower_crane" { (25.0, 1.0e4) } else { (4.0, 2.17e5) };
    scenario_with(preset, substeps, (trolley, payload), "")
}

/// [`scenario`]'s moves on `preset` from `trolley` [m] with `payload` [kg]
/// and the `[crane]` entries `crane` (TOML).
fn scenario_with(preset: &str, substeps: Option<usize>, (trolley, payload): (f64, f64), crane: &str) -> EnvConfig {
    let mut text = format!(
        "[task]\ntime_limit = 1000.0\nswing_limit = 0.5\n\
         [task.start]\nslew = 0.0\ntrolley = {trolley}\nrope = 5.0\n[randomize]\npayload_mass = {payload}\n[crane]\n{crane}"
    );
    if let Some(substeps) = substeps {
        text.push_str(&format!("[sim]\nsubsteps = {substeps}\n"));
    }
    EnvConfig::load(preset, Some(text.parse().expect("toml"))).expect("config").into_inner()
}

/// Full-speed references that reverse every 11.3 s (not a multiple of the
/// swing period), on slew and trolley.
fn action(k: usize) -> [f32; 2] {
    let phase = (k / 113) % 4;
    let slew = if phase < 2 { 1.0 } else { -1.0 };
    let trolley = if phase % 2 == 0 { 1.0 } else { -1.0 };
    [slew, trolley]
}

/// The payload's swing angles after each step: the pendulum's, or the
/// payload's own below a hook block.
fn swing_trajectory(config: &EnvConfig) -> Vec<[f64; 2]> {
    let (episode, mut state) = sample_episode(config, &mut Pcg64::seed_from_u64(0));
    let steps = (120.0 / config.sim.dt).round() as usize;
    (0..steps)
        .map(|k| {
            let t = step(config, &episode, &mut state, &action(k));
            assert!(!t.terminated(), "the scenario must not end early: {:?}", t.cause);
            state.rigging.map_or([state.crane.q[ALPHA], state.crane.q[BETA]], |rigging| rigging.angles)
        })
        .collect()
}

fn max_error(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x[0] - y[0]).abs().max((x[1] - y[1]).abs())).fold(0.0, f64::max)
}

#[test]
fn preset_substeps_meet_the_swing_accuracy() {
    for preset in ["polar_crane", "polar_crane_kinematic", "tower_crane"] {
        let reference = swing_trajectory(&scenario(preset, Some(512)));
        let peak = reference.iter().map(|s| s[0].abs().max(s[1].abs())).fold(0.0, f64::max);
        assert!(peak > 1e-2, "{preset}: the scenario must swing ({peak} rad)");
        let config = scenario(preset, None);
        let substeps = config.sim.substeps;
        let error = max_error(&swing_trajectory(&config), &reference);
        println!("{preset}: {substeps} substeps: max swing error {error:.2e} rad (peak swing {peak:.3e} rad)");
        assert!(error <= 1e-4, "{preset}: error {error} rad with {substeps} substeps");
        if substeps > 1 {
            let error = max_error(&swing_trajectory(&scenario(preset, Some(substeps - 1))), &reference);
            println!("{preset}: {} substeps: max swing error {error:.2e} rad", substeps - 1);
            assert!(error > 1e-4, "{preset}: {} substeps would do: error {error}", substeps - 1);
        }
    }
}

/// The hook model's substeps (as many as its fast swing needs at the
/// step's rope, 10 per period, `sim.substeps` = 1 the fewest) meet the same
/// accuracy on the same moves, for the payload's own swing, at the corners
/// of the `hook` suite whose fast swing is quickest (the lightest hook on
/// the shortest rigging under the heaviest payload) and slowest, and under
/// the bench's 10 t hook on 4 m of rigging with the rated 217 t.
///
/// Measured (max swing error, rad): 5 t hook, 2 m, 30 t: 9.9e-6 (2
/// substeps at the 5 m rope); 15 t, 8 m, 5 t: 3.2e-6 (1); 10 t, 4 m,
/// 217 t: 1.7e-5 (2).
#[test]
fn the_hook_models_substeps_meet_the_swing_accuracy() {
    for (hook_mass, rigging_length, payload) in [(5.0e3, 2.0, 3.0e4), (1.5e4, 8.0, 5.0e3), (1.0e4, 4.0, 2.17e5)] {
        let crane = format!("hook_mass = {hook_mass}\nrigging_length = {rigging_length}\n");
        let config = |substeps| scenario_with("polar_crane", substeps, (4.0, payload), &crane);
        let reference = swing_trajectory(&config(Some(512)));
        let peak = reference.iter().map(|s| s[0].abs().max(s[1].abs())).fold(0.0, f64::max);
        assert!(peak > 1e-2, "{crane}: the scenario must swing ({peak} rad)");
        let error = max_error(&swing_trajectory(&config(None)), &reference);
        println!(
            "hook {hook_mass} kg, rigging {rigging_length} m, payload {payload} kg: max swing error {error:.2e} rad (peak {peak:.3e} rad)"
        );
        assert!(error <= 1e-4, "{crane}: error {error} rad");
    }
}

/// `DEFAULT_SUBSTEPS` (what `simulate` and a config without `[sim]` use) is
/// the substeps the default preset's file states, which the test above
/// holds to the accuracy.
#[test]
fn the_default_preset_uses_the_default_substeps() {
    let table: toml::Table = preset_text(DEFAULT_PRESET).expect("the default preset").parse().expect("toml");
    let stated = table.get("sim").and_then(|sim| sim.get("substeps")).and_then(toml::Value::as_integer);
    assert_eq!(stated, Some(DEFAULT_SUBSTEPS as i64), "{DEFAULT_PRESET}.toml's [sim] substeps");
    assert_eq!(scenario(DEFAULT_PRESET, None).sim.substeps, DEFAULT_SUBSTEPS);
}
