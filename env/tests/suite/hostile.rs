//! Hostile and careless input (issue 9): sizes, work, seeds, time steps,
//! policies and randomization conflicts are errors that name the argument,
//! never aborts, hangs, panics or silently wrong results.

use cranegym_env::limits::{MAX_ENVS, MAX_EPISODES, MAX_THREADS};
use cranegym_env::{
    AutoReset, Batch, Controller, CraneError, CraneParams, CraneState, DriveKind, EnvConfig, Evaluation, Mlp, PolicyController,
    ValidConfig, Vec5,
};

fn config(text: &str) -> ValidConfig {
    EnvConfig::load("polar_crane", Some(text.parse().expect("toml"))).expect("config")
}

fn default_config() -> ValidConfig {
    EnvConfig::default().validate().expect("the default config is valid")
}

fn rejected<T: std::fmt::Debug>(result: Result<T, CraneError>) -> String {
    result.expect_err("must be rejected").to_string()
}

fn field(result: Result<ValidConfig, CraneError>) -> String {
    match result.expect_err("must be rejected") {
        CraneError::InvalidValue { field, .. } => field,
        other => panic!("expected an invalid value, got {other}"),
    }
}

#[test]
fn oversized_batches_and_evaluations_are_errors_before_allocating() {
    let e = rejected(Batch::new(default_config(), 1_000_000_000, 0, Some(1), AutoReset::NextStep));
    assert!(e.contains("`num_envs`") && e.contains(&MAX_ENVS.to_string()), "{e}");
    let e = rejected(Evaluation::new(default_config(), 1_000_000_000, 0, Some(1), 1));
    assert!(e.contains("`episodes`") && e.contains(&MAX_EPISODES.to_string()), "{e}");
}

#[test]
fn thread_counts_are_bounded_and_no_idle_thread_starts() {
    let e = rejected(Batch::new(default_config(), 4, 0, Some(20_000), AutoReset::NextStep));
    assert!(e.contains("`num_threads`") && e.contains(&MAX_THREADS.to_string()), "{e}");
    // 64 envs keep at most 2 threads busy (32 envs per thread).
    let batch = Batch::new(default_config(), 64, 0, Some(MAX_THREADS), AutoReset::NextStep).expect("batch");
    assert_eq!(batch.num_threads(), 2);
    let e = rejected(Evaluation::new(default_config(), 2, 0, Some(20_000), 0));
    assert!(e.contains("`num_threads`"), "{e}");
}

#[test]
fn seeds_never_wrap_around() {
    let e = rejected(Batch::new(default_config(), 3, u64::MAX - 1, Some(1), AutoReset::NextStep));
    assert!(e.contains("`seed`"), "{e}");
    let mut batch = Batch::new(default_config(), 3, u64::MAX - 2, Some(1), AutoReset::NextStep).expect("the largest seed that fits");
    let mut obs = vec![0.0; 3 * batch.observation_size()];
    assert!(rejected(batch.reset(Some(u64::MAX), None, &mut obs)).contains("`seed`"));
    assert!(rejected(Evaluation::new(default_config(), 2, u64::MAX, Some(1), 0)).contains("`seed`"));
}

#[test]
fn per_env_seeds_give_each_env_exactly_its_seed() {
    let mut batch = Batch::new(default_config(), 3, 0, Some(1), AutoReset::NextStep).expect("batch");
    let d = batch.observation_size();
    let mut each = vec![0.0; 3 * d];
    batch.reset_each(&[Some(u64::MAX), Some(7), Some(0)], None, &mut each).expect("reset");
    let mut single = Batch::new(default_config(), 1, 0, Some(1), AutoReset::NextStep).expect("batch");
    let mut obs = vec![0.0; d];
    for (i, seed) in [u64::MAX, 7, 0].into_iter().enumerate() {
        single.reset(Some(seed), None, &mut obs).expect("reset");
        assert_eq!(obs, each[i * d..(i + 1) * d], "env {i}");
    }
}

#[test]
fn substeps_and_dt_are_bounded_and_a_wrong_dt_is_blamed_on_sim_dt() {
    let load = |text: &str| EnvConfig::load("polar_crane", Some(text.parse().expect("toml")));
    assert_eq!(field(load("[sim]\nsubsteps = 1000000000")), "sim.substeps");
    assert_eq!(field(load("[sim]\ndt = 1.0e6")), "sim.dt");
    // Within MAX_DT but too coarse for the 2 m rope's 2.8 s swing period.
    assert_eq!(field(load("[sim]\ndt = 0.5")), "sim.dt");
    load("[sim]\ndt = 0.5\nsubsteps = 4").expect("finer substeps resolve it");
    // A substep too coarse for a drive names the drive and the substep.
    let e = rejected(load("[sim]\ndt = 0.5\nsubsteps = 2"));
    assert!(e.contains("drives.slew.bandwidth") && e.contains("sim.dt / sim.substeps = 0.25 s"), "{e}");
    assert_eq!(field(load("[task]\ntime_limit = 1.0e300")), "task.time_limit");
}

#[test]
fn simulate_refuses_a_step_that_does_not_resolve_the_dynamics() {
    let initial = CraneState { q: Vec5::new(0.0, 10.0, 10.0, 0.0, 0.0), qd: Vec5::zeros() };
    let run = |dt: f64, substeps: usize| {
        cranegym_env::simulate(&CraneParams::default(), [DriveKind::Kinematic; 3], initial, &[[0.0; 3]; 3], dt, substeps)
    };
    for (dt, substeps) in [(1.0e6, 1), (0.5, 1), (0.1, 1_000_000_000)] {
        match run(dt, substeps).expect_err("must be rejected") {
            CraneError::InvalidValue { field, .. } => assert!(field == "dt" || field == "substeps", "{field}"),
            other => panic!("{other}"),
        }
    }
    run(0.1, 1000).expect("the finest allowed substep");
}

#[test]
fn an_explicit_crane_value_wins_over_the_inherited_randomization() {
    let fixed = config("[crane]\npayload_mass = 5.0e4");
    assert!(!fixed.randomize.contains_key("payload_mass"), "{:?}", fixed.randomize);
    let mut batch = Batch::new(fixed, 3, 0, Some(1), AutoReset::NextStep).expect("batch");
    let mut obs = vec![0.0; 3 * batch.observation_size()];
    batch.reset(Some(0), None, &mut obs).expect("reset");
    for env in batch.envs() {
        assert_eq!(env.episode().params.payload_mass, 5.0e4);
    }
    // The same layer giving both keeps both: a nominal value and its draw.
    let both = config("[crane]\npayload_mass = 5.0e4\n[randomize]\npayload_mass = { uniform = [4.0e4, 6.0e4] }");
    assert_eq!(both.crane.payload_mass, 5.0e4);
    assert!(both.randomize.contains_key("payload_mass"));
    // A file over its base follows the same rule.
    let fixed = EnvConfig::from_toml_str("base = \"polar_crane\"\n[crane]\npayload_mass = 5.0e4").expect("config");
    assert!(!fixed.randomize.contains_key("payload_mass"));
}

fn policy(clip: &str, var: &str, epsilon: &str, layers: &str) -> String {
    let zeros = vec!["0"; 22].join(", ");
    format!(
        r#"{{"format": "cranegym-mlp-v1", "observation_mean": [{zeros}], "observation_var": [{var}{}], "epsilon": {epsilon},
            "clip_observation": {clip}, "layers": {layers}}}"#,
        ", 1".repeat(21)
    )
}

const LINEAR: &str = r#"[{"weight": [[0.1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]], "bias": [0, 0], "activation": "tanh"}]"#;

#[test]
fn policy_files_are_validated_on_load() {
    Mlp::from_json(&policy("10.0", "1", "1e-8", LINEAR)).expect("a valid policy");
    Mlp::from_json(&policy("null", "1", "1e-8", LINEAR)).expect("no clipping");
    for (doc, name) in [
        (policy("-1", "1", "1e-8", LINEAR), "policy.clip_observation"),
        (policy("0", "1", "1e-8", LINEAR), "policy.clip_observation"),
        (policy("10", "-1", "1e-8", LINEAR), "policy.observation_var[0]"),
        (policy("10", "1", "0", LINEAR), "policy.epsilon"),
        (policy("10", "1", "-1e-8", LINEAR), "policy.epsilon"),
    ] {
        let e = rejected(Mlp::from_json(&doc));
        assert!(e.contains(&format!("`{name}`")), "{e}");
    }
    assert!(rejected(Mlp::from_json(&policy("10", "1", "1e-8", &LINEAR.replace("0.1", "1e400")))).contains("out of range"));
}

/// Finite weights whose products overflow: the hidden layer is 1e308, the
/// output `10 h - 10 h = inf - inf`, NaN.
fn overflowing_policy() -> String {
    let zeros = vec!["0"; 22].join(", ");
    let hidden = format!(r#"{{"weight": [[{zeros}], [{zeros}]], "bias": [1e308, 1e308], "activation": "identity"}}"#);
    let output = r#"{"weight": [[10, -10], [10, -10]], "bias": [0, 0], "activation": "identity"}"#;
    policy("10", "1", "1e-8", &format!("[{hidden}, {output}]"))
}

#[test]
fn a_policy_with_non_finite_actions_is_an_error_naming_scenario_and_step() {
    let config = default_config();
    let network = Mlp::from_json(&overflowing_policy()).expect("loads: every weight is finite");
    let mut evaluation = Evaluation::new(config.clone(), 3, 0, Some(1), 0).expect("evaluation");
    let mut controllers: Vec<Box<dyn Controller>> =
        (0..3).map(|_| Box::new(PolicyController::new(&config, network.clone()).expect("sizes")) as Box<dyn Controller>).collect();
    match evaluation.run(&mut controllers).expect_err("NaN actions") {
        CraneError::ControllerOutput { step, value, .. } => {
            assert_eq!(step, 0);
            assert!(value.is_nan());
        }
        other => panic!("{other}"),
    }
    // External actions: the error names the scenario of the NaN row.
    let mut evaluation = Evaluation::new(config, 3, 0, Some(1), 0).expect("evaluation");
    let e = rejected(evaluation.step(&[0.0, 0.0, 0.0, 0.0, 0.0, f32::NAN]));
    assert!(e.contains("scenario 2 at step 0"), "{e}");
}
