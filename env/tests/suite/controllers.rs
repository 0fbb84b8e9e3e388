//! Residual actions on the operator and on plans, plan pools, the
//! rope-length estimate and the LQR controller.

use std::sync::Arc;

use cranegym_env::Dist;
use cranegym_env::physics::{ALPHA, R};
use cranegym_env::planning::PlanKind;
use cranegym_env::shaping::ShaperKind;
use cranegym_env::{
    ActionMode, Cause, Controller, CraneEnv, EnvConfig, Evaluation, Lqr, LqrGains, Operator, ResidualBase, TimeOptimal, observation_names,
    observation_size,
};

fn residual_config(shaper: &str) -> EnvConfig {
    let mut config = EnvConfig::default();
    config.task.action_mode = ActionMode::Residual;
    config.task.residual.shaper = shaper.to_owned();
    config
}

/// Steps `env` to the end of its episode with `act`; returns every state and
/// observation along the way and the cause of the end.
fn run(env: &mut CraneEnv, mut act: impl FnMut(&CraneEnv, &[f32], &mut [f32])) -> (Vec<[f64; 10]>, Vec<Vec<f32>>, Cause) {
    let mut observation = vec![0.0; observation_size(env.config())];
    let mut action = vec![0.0; env.config().task.axes.count()];
    let (mut states, mut observations) = (Vec::new(), Vec::new());
    loop {
        env.observe(&mut observation);
        observations.push(observation.clone());
        act(env, &observation, &mut action);
        let transition = env.step(&action);
        states.push(env.state().crane.to_array());
        if transition.cause != Cause::Running {
            return (states, observations, transition.cause);
        }
    }
}

/// Runs `controller` on `played` and a zero correction on `corrected` (a
/// residual env of the same seed), asserts the two trajectories and ends
/// are the same, and returns the end.
fn assert_zero_residual_is(controller: &mut dyn Controller, mut played: CraneEnv, mut corrected: CraneEnv, what: &str) -> Cause {
    controller.reset(&played);
    let (expected, _, expected_cause) = run(&mut played, |env, obs, action| controller.act(env, obs, action));
    let (states, _, cause) = run(&mut corrected, |_, _, action| action.fill(0.0));
    assert_eq!(cause, expected_cause, "{what}");
    assert!(states == expected, "{what}: the trajectories differ");
    cause
}

#[test]
fn a_zero_residual_reproduces_the_shaped_operator_bit_for_bit() {
    for (shaper, kind) in [("zv", Some(ShaperKind::Zv.into())), ("ei2", Some(ShaperKind::Ei2.into())), ("unshaped", None)] {
        let residual = Arc::new(residual_config(shaper));
        let speed = Arc::new(EnvConfig::default());
        for seed in 0..12 {
            let mut operator = Operator::new(&speed, kind).expect("operator");
            assert_zero_residual_is(
                &mut operator,
                CraneEnv::new(speed.clone(), seed),
                CraneEnv::new(residual.clone(), seed),
                &format!("{shaper}, seed {seed}"),
            );
        }
    }
}

#[test]
fn a_residual_action_changes_the_command_by_its_scale() {
    // At the first step of a move the ZV operator commands its first small
    // speed; a full correction of scale 0.25 adds a quarter of max speed.
    let mut config = residual_config("zv");
    config.task.residual.scale = 0.25;
    let config = Arc::new(config);
    let mut zero = CraneEnv::new(config.clone(), 3);
    let mut pushed = CraneEnv::new(config, 3);
    zero.step(&[0.0, 0.0]);
    pushed.step(&[0.0, 1.0]);
    let change = pushed.state().previous_action[1] - zero.state().previous_action[1];
    assert!((change - 0.25).abs() < 1e-6, "the trolley command changed by {change}");
    assert_eq!(pushed.state().previous_action[0], zero.state().previous_action[0]);
}

#[test]
fn an_unknown_residual_shaper_is_rejected_by_name() {
    let error =
        EnvConfig::load("polar_crane", Some("[task.residual]\nshaper = \"zz\"".parse().expect("toml"))).expect_err("unknown shaper");
    let text = error.to_string();
    assert!(text.contains("task.residual.shaper") && text.contains("zz") && text.contains("ei2"), "{text}");
}

#[test]
fn controllers_are_told_the_estimated_rope_and_the_physics_keeps_the_true_one() {
    let exact = Arc::new(EnvConfig::default());
    let mut config = EnvConfig::default();
    config.task.rope_estimate_error = Dist::Fixed(0.25);
    let estimated = Arc::new(config);
    let names = observation_names(&exact);
    let rope = names.iter().position(|n| n == "rope_length").expect("rope_length");
    let mut a = CraneEnv::new(exact.clone(), 11);
    let mut b = CraneEnv::new(estimated.clone(), 11);
    let push = |k: usize| if k < 30 { [0.5f32, 1.0] } else { [0.0, 0.0] };
    let mut step = 0;
    let (states_a, observations_a, _) = run(&mut a, |_, _, action| {
        action.copy_from_slice(&push(step));
        step += 1;
    });
    step = 0;
    let (states_b, observations_b, _) = run(&mut b, |_, _, action| {
        action.copy_from_slice(&push(step));
        step += 1;
    });
    assert!(states_a == states_b, "the estimate must not change the physics");
    let rope_max = exact.crane.rope_max;
    for (oa, ob) in observations_a.iter().zip(&observations_b) {
        assert!((f64::from(ob[rope]) - 1.25 * f64::from(oa[rope])).abs() < 1e-6 * rope_max);
    }
    // The swing is the same, but a longer rope puts the payload further out:
    // the payload errors seen by the controller differ once the load swings.
    let payload = names.iter().position(|n| n == "payload_error_radial").expect("payload_error_radial");
    assert!(observations_a.iter().zip(&observations_b).any(|(oa, ob)| oa[payload] != ob[payload]));
}

#[test]
fn the_estimate_is_drawn_after_the_scenario() {
    // A randomized estimate must leave the scenarios of a suite as they are,
    // so that `length_error` poses the nominal problems.
    let nominal = Arc::new(EnvConfig::default());
    let mut config = EnvConfig::default();
    config.task.rope_estimate_error = Dist::Uniform { low: -0.3, high: 0.3 };
    let drawn = Arc::new(config);
    let mut errors = Vec::new();
    for seed in 0..20 {
        let a = CraneEnv::new(nominal.clone(), seed);
        let b = CraneEnv::new(drawn.clone(), seed);
        assert_eq!(a.state().crane, b.state().crane);
        assert_eq!(a.episode().target, b.episode().target);
        assert_eq!(a.episode().params, b.episode().params);
        errors.push(b.episode().rope_estimate_error);
    }
    assert!(errors.iter().all(|e| e.abs() <= 0.3) && errors.windows(2).any(|w| w[0] != w[1]));
}

#[test]
fn lqr_gains_are_interpolated_in_the_rope_length_and_checked() {
    let config = EnvConfig::default();
    let g = |k: f64| [[k, 2.0 * k, 3.0 * k, 4.0 * k, 5.0 * k, 6.0 * k], [-k, -2.0 * k, -3.0 * k, -4.0 * k, -5.0 * k, -6.0 * k]];
    let lqr = Lqr::new(&config, vec![LqrGains { rope: 10.0, gains: g(1.0) }, LqrGains { rope: 20.0, gains: g(3.0) }]).expect("lqr");
    assert_eq!(lqr.gains(15.0), g(2.0));
    assert_eq!(lqr.gains(5.0), g(1.0));
    assert_eq!(lqr.gains(30.0), g(3.0));
    let unsorted = Lqr::new(&config, vec![LqrGains { rope: 20.0, gains: g(1.0) }, LqrGains { rope: 10.0, gains: g(1.0) }]);
    assert!(unsorted.expect_err("unsorted").to_string().contains("increasing"));
    let nan = Lqr::new(&config, vec![LqrGains { rope: 10.0, gains: g(f64::NAN) }]);
    assert!(nan.is_err());
    assert!(Lqr::new(&config, vec![]).is_err());
}

#[test]
fn an_env_step_holds_the_action_for_the_repeat_and_sums_the_rewards() {
    let mut repeated = EnvConfig::default();
    repeated.task.action_repeat = 4;
    let mut long = CraneEnv::new(Arc::new(repeated), 21);
    let mut short = CraneEnv::new(Arc::new(EnvConfig::default()), 21);
    for k in 0..200 {
        let action = [0.3 * (k as f32 * 0.1).sin(), 0.8];
        let t = long.step(&action);
        let mut reward = 0.0;
        let mut last = None;
        for _ in 0..4 {
            let p = short.step(&action);
            reward += p.reward;
            last = Some(p);
            if p.cause != Cause::Running {
                break;
            }
        }
        let last = last.expect("a period");
        assert_eq!(long.state(), short.state(), "step {k}");
        assert_eq!(t.cause, last.cause);
        assert!((t.reward - reward).abs() < 1e-12);
        if t.cause != Cause::Running {
            return;
        }
    }
    panic!("the episode did not end");
}

#[test]
fn the_lqr_feeds_back_the_payload_swing_below_a_hook_block_and_nothing_without_one() {
    // Two LQRs on the same state, one with gains on the payload's swing and
    // rate only: the difference of their commands is −K θ2 over the axis's
    // speed scale, θ2 the payload's own swing (β2 for the slew, α2 for the
    // trolley), not the hook's.
    let gains = [[0.0, 0.0, 0.0, 0.0, 0.3, 0.2], [0.0, 0.0, 0.0, 0.0, 0.5, 0.4]];
    for rigging in [5.0, 0.0] {
        let mut config = EnvConfig::default();
        (config.crane.hook_mass, config.crane.rigging_length, config.sim.substeps) = (1.0e4, rigging, 2);
        (config.task.start.swing_radial, config.task.start.swing_tangential) = (Dist::Fixed(0.02), Dist::Fixed(-0.01));
        let config = Arc::new(config);
        let mut env = CraneEnv::new(config.clone(), 5);
        for _ in 0..7 {
            env.step(&[0.0, 0.0]);
        }
        let mut payload = Lqr::new(&config, vec![LqrGains { rope: 10.0, gains }]).expect("lqr");
        let mut zero = Lqr::new(&config, vec![LqrGains { rope: 10.0, gains: [[0.0; 6]; 2] }]).expect("lqr");
        let (mut with, mut without) = ([0.0f32; 2], [0.0f32; 2]);
        payload.reset(&env);
        zero.reset(&env);
        payload.act(&env, &[], &mut with);
        zero.act(&env, &[], &mut without);
        let Some(swing) = env.state().rigging else {
            assert_eq!(with, without, "no rigging: the payload's gains multiply nothing");
            continue;
        };
        // The hook and payload swing apart after a few steps: the test tells them apart.
        assert!((swing.angles[0] - env.state().crane.q[ALPHA]).abs() > 1e-4);
        let radius = env.state().crane.q[R].abs().max(1.0);
        let scales = [radius * config.drives.slew.max_speed, config.drives.trolley.max_speed];
        let thetas = [(swing.angles[1], swing.rates[1]), (swing.angles[0], swing.rates[0])];
        for axis in 0..2 {
            let expected = -(gains[axis][4] * thetas[axis].0 + gains[axis][5] * thetas[axis].1) / scales[axis];
            assert!(expected.abs() > 1e-3 && expected.abs() < 0.5, "axis {axis}: {expected}");
            let got = f64::from(with[axis]) - f64::from(without[axis]);
            assert!((got - expected).abs() < 1e-6, "axis {axis}: {got} vs {expected}");
        }
    }
}

fn plan_base_config(base: ResidualBase) -> EnvConfig {
    let mut config = residual_config("zv");
    config.task.residual.base = base;
    config
}

#[test]
fn a_zero_residual_reproduces_the_plan_bit_for_bit() {
    for (base, kind) in [(ResidualBase::TimeOptimal, PlanKind::Nominal), (ResidualBase::TimeOptimalRobust, PlanKind::Robust)] {
        let residual = Arc::new(plan_base_config(base));
        let speed = Arc::new(EnvConfig::default());
        for seed in 0..4 {
            let mut planner = TimeOptimal::new(&speed, kind).expect("planner");
            let corrected = CraneEnv::new(residual.clone(), seed);
            assert!(corrected.state().plan.is_some(), "{base:?}, seed {seed}: the base did not plan");
            let cause =
                assert_zero_residual_is(&mut planner, CraneEnv::new(speed.clone(), seed), corrected, &format!("{base:?}, seed {seed}"));
            assert_eq!(planner.report().expect("a report").fallback, None, "{base:?}, seed {seed}: no plan");
            assert_eq!(cause, Cause::Success, "{base:?}, seed {seed}");
        }
    }
}

#[test]
fn the_plan_entries_follow_the_planned_horizon_and_trajectory() {
    // Under a zero residual the crane follows its plan: the time left falls
    // by dt / time_limit a period through zero at the horizon, and the
    // nonlinear crane stays within half the position and swing tolerances
    // of the trajectory the linear model planned.
    let config = Arc::new(plan_base_config(ResidualBase::TimeOptimal));
    let names = observation_names(&config);
    let at = |name: &str| names.iter().position(|n| n == name).expect(name);
    let (time_left, positions, swings) = (
        at("plan_time_left"),
        [at("plan_position_error_slew"), at("plan_position_error_trolley")],
        [at("plan_swing_error_slew"), at("plan_swing_error_trolley")],
    );
    let (dt, limit, fine, swing_limit) = (config.sim.dt, config.task.time_limit, config.task.fine_scale, config.task.swing_limit);
    for seed in 0..4 {
        let mut env = CraneEnv::new(config.clone(), seed);
        let (_, observations, cause) = run(&mut env, |_, _, action| action.fill(0.0));
        assert_eq!(cause, Cause::Success);
        let first = f64::from(observations[0][time_left]);
        assert!(first > 10.0 * dt / limit, "seed {seed}: the plan's horizon is {first} of the time limit");
        for (k, observation) in observations.iter().enumerate() {
            let expected = (first - k as f64 * dt / limit).clamp(-1.0, 1.0);
            assert!((f64::from(observation[time_left]) - expected).abs() < 1e-6, "seed {seed}, period {k}");
            for &i in &positions {
                let metres = f64::from(observation[i]).atanh() * fine;
                assert!(
                    metres.abs() < 0.5 * config.task.position_tolerance,
                    "seed {seed}, period {k}: {metres} m off the planned position"
                );
            }
            for &i in &swings {
                let radians = f64::from(observation[i]) * swing_limit;
                assert!(radians.abs() < 0.5 * config.task.swing_tolerance, "seed {seed}, period {k}: {radians} rad off the planned swing");
            }
        }
    }
}

#[test]
fn a_plan_pool_draws_the_same_scenarios_whichever_env_plans_them() {
    // With one scenario in the pool every env starts every episode on it,
    // planned once: the pool's stream, not the envs' seeds, draws it.
    let mut config = plan_base_config(ResidualBase::TimeOptimal);
    config.task.residual.plan_pool = 1;
    config.task.residual.plan_pool_seed = 9;
    let config = Arc::new(config);
    let mut a = CraneEnv::new(config.clone(), 1);
    let mut b = CraneEnv::new(config.clone(), 2);
    let first = *a.episode();
    assert_eq!(*b.episode(), first);
    assert!(a.state().plan.is_some());
    a.reset(None);
    b.reset(Some(77));
    assert_eq!((*a.episode(), *b.episode()), (first, first));
    assert!(a.state() == b.state(), "the pooled start states differ");
    // A larger pool spreads the envs over its scenarios, and another seed
    // draws other ones.
    let mut larger = (*config).clone();
    larger.task.residual.plan_pool = 64;
    let larger = Arc::new(larger);
    let mut env = CraneEnv::new(larger.clone(), 3);
    let mut episodes = vec![*env.episode()];
    for _ in 0..20 {
        env.reset(None);
        episodes.push(*env.episode());
    }
    let distinct = episodes.iter().filter(|e| e.target != first.target).count();
    assert!(distinct > 10, "{distinct} of 21 episodes differ from the first pool's");
    let mut reseeded = (*larger).clone();
    reseeded.task.residual.plan_pool_seed = 10;
    assert_ne!(*CraneEnv::new(Arc::new(reseeded), 3).episode(), episodes[0]);
}

#[test]
fn plan_bases_and_pools_are_checked_by_name() {
    let load = |text: &str| EnvConfig::load("polar_crane", Some(text.parse().expect("toml"))).map(|_| ()).expect_err(text).to_string();
    let text = load("[task]\naxes = \"all\"\n[task.residual]\nbase = \"time_optimal\"");
    assert!(text.contains("task.residual.base") && text.contains("slew and the trolley"), "{text}");
    let text = load("[task.residual]\nplan_pool = 100000");
    assert!(text.contains("task.residual.plan_pool") && text.contains("100000") && text.contains("65536"), "{text}");
    let text = load("[task.residual]\nbase = \"lqr\"");
    assert!(text.contains("base") && text.contains("time_optimal"), "{text}");
    let mut config = plan_base_config(ResidualBase::TimeOptimal);
    config.task.residual.plan_pool = 8;
    let error = Evaluation::new(config.validate().expect("valid"), 4, 0, Some(1), 0).expect_err("a pooled evaluation");
    assert!(error.to_string().contains("task.residual.plan_pool"), "{error}");
}
