//! The integration tests of `cranegym-shm`, one module per subject, linked
//! into one test binary (one LTO link instead of one per file, `make test`).

mod codec;
mod decode_fuzz;
mod protocol;
mod signals;
