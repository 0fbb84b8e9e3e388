//! Raw batch throughput: `cargo run --release -p cranegym-env --example
//! throughput -- [preset] [num_envs] [threads] [steps] [overrides]`, the
//! overrides a TOML text, e.g. the hook option of `make bench`:
//! `$'crane.hook_mass = 1.0e4\ncrane.rigging_length = 4.0'`.

use std::time::Instant;

use cranegym_env::{AutoReset, Batch, EnvConfig, StepBuffers};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let preset = args.first().map_or("polar_crane", String::as_str);
    let n: usize = args.get(1).map_or(Ok(4096), |s| s.parse())?;
    let threads: usize = args.get(2).map_or(Ok(2), |s| s.parse())?;
    let steps: usize = args.get(3).map_or(Ok(200), |s| s.parse())?;
    let overrides = args.get(4).map(|text| text.parse::<toml::Table>()).transpose()?;
    let mut batch = Batch::new(EnvConfig::load(preset, overrides)?, n, 0, Some(threads), AutoReset::SameStep)?;
    let mut buffers = StepBuffers::new(n, batch.observation_size());
    batch.reset(Some(0), None, &mut buffers.observations)?;
    let actions: Vec<f32> = (0..n * batch.action_size()).map(|i| ((i % 7) as f32 - 3.0) / 3.0).collect();
    let actions = batch.check_actions(&actions)?;
    let start = Instant::now();
    for _ in 0..steps {
        batch.step(actions, buffers.output())?;
    }
    let rate = (n * steps) as f64 / start.elapsed().as_secs_f64();
    println!("{preset}: n = {n}, threads = {threads}: {:.3} M steps/s", rate / 1e6);
    Ok(())
}
