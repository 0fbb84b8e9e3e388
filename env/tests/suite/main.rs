//! The integration tests of `cranegym-env`, one module per subject, linked
//! into one test binary: each binary is linked with the release profile's
//! LTO, so one binary instead of one per file saves most of the tests'
//! build time (`make test`).

mod analytic;
mod batch;
mod config;
mod controllers;
mod convergence;
mod curriculum;
mod disturbance;
mod drives;
mod hook;
mod hostile;
mod lagrangian;
mod planning;
mod playback;
mod shaping;
mod snapshot;
