//! # cranegym-shm
//!
//! Serves cranegym environment batches from their own process through
//! iceoryx2 shared memory: the protocol ([`protocol`]), the server loop
//! ([`server`]) and the client ([`client`]), and the `cranegym-server`
//! binary. Python reaches it through `cranegym.RemoteVecEnv`.

pub mod client;
pub mod protocol;
pub mod server;

pub use client::Client;
pub use server::{Server, ServerConfig};

/// Errors of the shared-memory transport.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ShmError {
    /// Services, ports or nodes could not be set up.
    #[error("{0}")]
    Setup(String),
    /// An iceoryx2 call failed.
    #[error("shared-memory transport: {0}")]
    Ipc(String),
    /// No server answers on the service.
    #[error("no cranegym server on service {0:?}: start one with `cranegym serve --service {0}`")]
    NoServer(String),
    /// The server process died.
    #[error("the cranegym server on service {0:?} died")]
    ServerDied(String),
    /// No response within the timeout.
    #[error("no response from the cranegym server on service {0:?} within {1:?}")]
    Timeout(String, std::time::Duration),
    /// The server answered with an error status.
    #[error("server rejected the request ({status:?}): {message}")]
    Rejected {
        /// The status.
        status: protocol::Status,
        /// The server's message.
        message: String,
    },
}
