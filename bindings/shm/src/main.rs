//! `cranegym-server`: serves cranegym environments over iceoryx2 shared memory.
//!
//! Settings come from `--config FILE` (default: the built-in defaults, which
//! `configs/server.toml` mirrors), then from flags. SIGINT and SIGTERM stop
//! it cleanly: it answers no more requests, frees its services and exits 0.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use cranegym_shm::{Server, ServerConfig};

#[derive(Parser, Debug)]
#[command(name = "cranegym-server", version, about = "Serve cranegym environments over iceoryx2 shared memory")]
struct Args {
    /// Server config file (TOML).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Service name clients connect to.
    #[arg(long)]
    service: Option<String>,
    /// Threads per session batch (0: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Most sessions at once.
    #[arg(long)]
    max_sessions: Option<usize>,
    /// Most envs per session.
    #[arg(long)]
    max_envs: Option<usize>,
    /// Always busy-poll this long after each answer before blocking [µs]
    /// (default: spin up to 100 µs, adaptively, only while a client keeps up).
    #[arg(long)]
    spin_us: Option<u64>,
    /// Log level of iceoryx2 (trace, debug, info, warn, error, fatal).
    #[arg(long, default_value = "warn")]
    log_level: String,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let mut config = match &args.config {
        Some(path) => match std::fs::read_to_string(path)
            .map_err(|e| e.to_string())
            .and_then(|t| ServerConfig::from_toml_str(&t).map_err(|e| e.to_string()))
        {
            Ok(config) => config,
            Err(e) => {
                eprintln!("cranegym-server: {}: {e}", path.display());
                return ExitCode::FAILURE;
            }
        },
        None => ServerConfig::default(),
    };
    if let Some(v) = args.service {
        config.service = v;
    }
    if let Some(v) = args.threads {
        config.threads = v;
    }
    if let Some(v) = args.max_sessions {
        config.max_sessions = v;
    }
    if let Some(v) = args.max_envs {
        config.max_envs = v;
    }
    if let Some(v) = args.spin_us {
        config.spin_us = v;
        config.adaptive_spin = false;
    }
    cranegym_shm::protocol::set_log_level(&args.log_level);
    // iceoryx2's signal handler is in place from here on: a signal ends
    // `run`, and dropping the server frees its services.
    let mut server = match Server::stopping_on_signals(config.clone()) {
        Ok(server) => server,
        Err(e) => {
            eprintln!("cranegym-server: {e}");
            return ExitCode::FAILURE;
        }
    };
    eprintln!("cranegym-server: serving {:?} (pid {})", config.service, std::process::id());
    let result = server.run(|| false);
    drop(server);
    match result {
        Ok(()) => {
            eprintln!("cranegym-server: stopped");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("cranegym-server: {e}");
            ExitCode::FAILURE
        }
    }
}
