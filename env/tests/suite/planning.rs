//! The MPC inside an episode: its commands meet the drives' limits at every
//! step, updating its QPs in place decides as building them anew does, and
//! it settles where its plan fails.

use std::sync::Arc;

use cranegym_env::planning::PlanKind;
use cranegym_env::{Cause, Controller, CraneEnv, DriveKind, EnvConfig, Mpc, TimeOptimal, observation_size};

/// A config from the default preset with `overrides` (TOML).
fn config(preset: &str, overrides: &str) -> Arc<EnvConfig> {
    let table = overrides.parse::<toml::Table>().expect("valid TOML");
    Arc::new(EnvConfig::load(preset, Some(table)).expect("a valid config").into_inner())
}

/// Runs `controller` on `env`'s episode, calling `check(env, action)` before
/// every step; the actions and the cause of the end.
fn run(env: &mut CraneEnv, controller: &mut dyn Controller, mut check: impl FnMut(&CraneEnv, &[f32])) -> (Vec<Vec<f32>>, Cause) {
    let mut observation = vec![0.0; observation_size(env.config())];
    let mut action = vec![0.0; env.config().task.axes.count()];
    let mut actions = vec![];
    controller.reset(env);
    loop {
        env.observe(&mut observation);
        controller.act(env, &observation, &mut action);
        check(env, &action);
        actions.push(action.clone());
        let transition = env.step_period(&action);
        if transition.cause != Cause::Running {
            return (actions, transition.cause);
        }
    }
}

#[test]
fn the_mpc_commands_meet_the_drive_limits_at_every_step() {
    // Force drives (polar), a hook block, the kinematic preset and pushes.
    let cases = [
        ("polar_crane", ""),
        ("polar_crane", "crane.hook_mass = 1.0e4\ncrane.rigging_length = 4.0"),
        ("polar_crane_kinematic", ""),
        ("polar_crane", "disturbance.push.rate = 0.1\ndisturbance.push.magnitude = 5.0e3"),
    ];
    for (preset, overrides) in cases {
        let config = config(preset, overrides);
        let mut mpc = Mpc::new(&config).expect("a plannable config");
        for seed in 0..3 {
            let mut env = CraneEnv::new(config.clone(), seed);
            let mut steps = 0;
            let (_, cause) = run(&mut env, &mut mpc, |env, action| {
                steps += 1;
                let drives = &env.config().drives;
                let state = env.state();
                for (i, drive) in [&drives.slew, &drives.trolley].into_iter().enumerate() {
                    // The speed limit, and the setpoint's rate limit from
                    // the drive's true setpoint (the MPC only estimates it).
                    assert!(action[i].abs() <= 1.0, "{preset} {seed}: action {action:?}");
                    let reference = f64::from(action[i]) * drive.max_speed;
                    let setpoint = if drive.kind == DriveKind::Force { state.drives.setpoint[i] } else { state.crane.qd[i] };
                    let rate = (reference - setpoint).abs() / drive.time_constant;
                    assert!(rate <= drive.max_accel * 1.02, "{preset} {overrides} {seed} step {steps}: rate {rate} > {}", drive.max_accel);
                }
            });
            let report = mpc.report().expect("the MPC reports");
            assert_eq!(report.decisions as usize, steps);
            assert_eq!(report.fallbacks, 0, "{preset} {overrides} {seed}: {report:?}");
            if overrides.is_empty() {
                assert_eq!(cause, Cause::Success, "{preset} {seed}");
            }
        }
    }
}

#[test]
fn updating_the_qps_in_place_decides_as_building_them_anew() {
    // The push case solves QPs at about a third of its decisions.
    let config = config("polar_crane", "disturbance.push.rate = 0.1\ndisturbance.push.magnitude = 5.0e3");
    let mut solved = 0;
    for seed in 0..2 {
        let mut reused = Mpc::new(&config).expect("plannable");
        let mut rebuilt = Mpc::new(&config).expect("plannable").rebuilding();
        let (a, _) = run(&mut CraneEnv::new(config.clone(), seed), &mut reused, |_, _| {});
        let (b, _) = run(&mut CraneEnv::new(config.clone(), seed), &mut rebuilt, |_, _| {});
        // The same episode to the solver's tolerance: the trajectories stay
        // together, the commands within a part in ten thousand of the top speed.
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(&b) {
            for (u, v) in x.iter().zip(y) {
                assert!((u - v).abs() <= 1e-4, "seed {seed}: {x:?} against {y:?}");
            }
        }
        solved += reused.report().expect("reports").solves;
    }
    assert!(solved > 100, "the case solves QPs: {solved}");
}

#[test]
fn without_a_plan_the_mpc_regulates_to_the_target_and_says_why() {
    // A 6 m trolley move in a 20 s limit: no plan within the cap, and no
    // success for anyone; the MPC moves towards the target anyway.
    let config = config(
        "polar_crane",
        "task.time_limit = 20.0\ntask.start.trolley = 8.0\ntask.target.trolley = 14.0\ntask.target.slew_offset = 0.0",
    );
    let mut planner = TimeOptimal::new(&config, PlanKind::Nominal).expect("plannable");
    let mut mpc = Mpc::new(&config).expect("plannable");
    let mut env = CraneEnv::new(config.clone(), 0);
    let start = env.state().crane.q[1];
    run(&mut env, &mut mpc, |_, _| {});
    let report = mpc.report().expect("reports");
    assert_eq!(report.fallback, Some("horizon_cap"));
    assert!(env.state().crane.q[1] - start > 2.0, "the trolley moved {}", env.state().crane.q[1] - start);
    run(&mut CraneEnv::new(config.clone(), 0), &mut planner, |_, _| {});
    assert_eq!(planner.report().expect("reports").fallback, Some("horizon_cap"));
}
