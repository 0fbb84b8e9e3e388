//! Plans scenarios: `cargo run --release -p cranegym-env --example plan --
//! [preset] [episodes] [robust] [overrides]`; prints each plan's horizon,
//! LPs and time.

use std::sync::Arc;
use std::time::Instant;

use cranegym_env::planning::{PlanKind, plan};
use cranegym_env::{CraneEnv, EnvConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let preset = args.first().map_or("polar_crane", String::as_str);
    let n: u64 = args.get(1).map_or(Ok(20), |s| s.parse())?;
    let kind = if args.get(2).is_some_and(|s| s == "robust") { PlanKind::Robust } else { PlanKind::Nominal };
    let overrides = args.get(3).map(|text| text.parse::<toml::Table>()).transpose()?;
    let config = Arc::new(EnvConfig::load(preset, overrides)?.into_inner());
    let mut times = vec![];
    for seed in 0..n {
        let env = CraneEnv::new(config.clone(), seed);
        let start = Instant::now();
        let result = plan(&env, kind);
        let seconds = start.elapsed().as_secs_f64();
        times.push(seconds);
        match result {
            Ok(p) => {
                println!(
                    "{seed}: horizon {} ({:.1} s), {} LPs ({} failed), {} corrections, {:.1} ms, holds {:?}",
                    p.horizon,
                    p.bound,
                    p.solves,
                    p.solver_failures,
                    p.corrections,
                    seconds * 1e3,
                    p.holds
                )
            }
            Err(e) => println!("{seed}: {e} ({:.1} ms)", seconds * 1e3),
        }
    }
    times.sort_by(f64::total_cmp);
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    println!("mean {:.1} ms, median {:.1} ms, max {:.1} ms", mean * 1e3, times[times.len() / 2] * 1e3, times[times.len() - 1] * 1e3);
    Ok(())
}
