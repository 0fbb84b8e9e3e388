//! Per-call times of the planners and the MPC on 2 threads (`make
//! bench-plan` runs it): `cargo run --release -p cranegym-env --example
//! control_timing -- <preset> <scenarios> <seed> [overrides TOML]`. Prints
//! one JSON object: each `time_optimal` and `time_optimal_robust` plan's
//! time and each `mpc` decision's, in seconds, in the order measured.

use std::sync::Arc;
use std::time::Instant;

use cranegym_env::planning::PlanKind;
use cranegym_env::{Cause, Controller, CraneEnv, EnvConfig, Mpc, TimeOptimal, observation_size};

/// Times `make()`'s controller on scenarios `seeds` (each a fresh env): the
/// reset's time (a plan) and each `act`'s (a decision).
fn time_scenarios(config: &Arc<EnvConfig>, seeds: &[u64], make: &(dyn Fn() -> Box<dyn Controller> + Sync)) -> (Vec<f64>, Vec<f64>) {
    let (mut resets, mut decisions) = (vec![], vec![]);
    let mut observation = vec![0.0; observation_size(config)];
    let mut action = vec![0.0; config.task.axes.count()];
    for &seed in seeds {
        let mut controller = make();
        let mut env = CraneEnv::new(config.clone(), seed);
        let start = Instant::now();
        controller.reset(&env);
        resets.push(start.elapsed().as_secs_f64());
        loop {
            env.observe(&mut observation);
            let start = Instant::now();
            controller.act(&env, &observation, &mut action);
            decisions.push(start.elapsed().as_secs_f64());
            if env.step_period(&action).cause != Cause::Running {
                break;
            }
        }
    }
    (resets, decisions)
}

/// Runs `make()`'s controller on `n` scenarios from `seed`, half on each of two threads.
fn on_two_threads(config: &Arc<EnvConfig>, n: u64, seed: u64, make: &(dyn Fn() -> Box<dyn Controller> + Sync)) -> (Vec<f64>, Vec<f64>) {
    let seeds: Vec<u64> = (seed..seed + n).collect();
    let (first, second) = seeds.split_at(seeds.len() / 2);
    let (a, b) = std::thread::scope(|scope| {
        let a = scope.spawn(|| time_scenarios(config, first, make));
        let b = scope.spawn(|| time_scenarios(config, second, make));
        (a.join().expect("a timing thread"), b.join().expect("a timing thread"))
    });
    ([a.0, b.0].concat(), [a.1, b.1].concat())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let preset = args.first().map_or("polar_crane", String::as_str);
    let n: u64 = args.get(1).map_or(Ok(100), |s| s.parse())?;
    let seed: u64 = args.get(2).map_or(Ok(0), |s| s.parse())?;
    let overrides = args.get(3).map(|text| text.parse::<toml::Table>()).transpose()?;
    let config = Arc::new(EnvConfig::load(preset, overrides)?.into_inner());
    let nominal = TimeOptimal::new(&config, PlanKind::Nominal)?;
    let robust = TimeOptimal::new(&config, PlanKind::Robust)?;
    let mpc = Mpc::new(&config)?;
    let (plans, _) = on_two_threads(&config, n, seed, &|| Box::new(nominal.clone()));
    let (robust_plans, _) = on_two_threads(&config, n, seed, &|| Box::new(robust.clone()));
    let (mpc_plans, decisions) = on_two_threads(&config, n, seed, &|| Box::new(mpc.clone()));
    let json = serde_json::json!({
        "time_optimal": plans,
        "time_optimal_robust": robust_plans,
        "mpc_plan": mpc_plans,
        "mpc_decision": decisions,
    });
    println!("{json}");
    Ok(())
}
