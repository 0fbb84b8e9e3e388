//! The one place where core errors become Python exceptions.
//!
//! Exception classes (all exported from `cranegym`):
//! - `ConfigError(ValueError)`: invalid values, unknown names, TOML errors;
//! - `ShapeError(ValueError)`: arrays of the wrong shape;
//! - `NonFiniteError(ValueError)`: NaN or infinite inputs;
//! - `SimulationError(RuntimeError)`: the state left the model's domain;
//! - `StateError(RuntimeError)`: an operation not allowed now (closed env,
//!   stepping an ended episode, an unknown remote session);
//! - `RemoteError(ConnectionError)`: no server, a dead server, a protocol
//!   mismatch; `TimeoutError` when a server does not answer in time;
//! - `InternalError(RuntimeError)`: a panic in the native code (a bug),
//!   caught before it reaches Python as pyo3's `PanicException`, a
//!   `BaseException` that `except Exception` would miss;
//! - file errors are `OSError` (`FileNotFoundError` for a missing file);
//! - pickling or copying a remote batch is a `TypeError`, as for any object
//!   that cannot be pickled ([`not_picklable`]).
//!
//! A server's refusal carries the kind of its error as a status code
//! (`cranegym_shm::protocol::Status`); the core's errors are given the same
//! status, and one table ([`exception`]) picks the class for both, so the
//! same input raises the same class in process and through a server.

use cranegym_env::CraneError;
use cranegym_shm::ShmError;
use cranegym_shm::protocol::Status;
use pyo3::create_exception;
use pyo3::exceptions::{PyConnectionError, PyFileNotFoundError, PyOSError, PyRuntimeError, PyTimeoutError, PyTypeError, PyValueError};
use pyo3::prelude::*;

create_exception!(cranegym, ConfigError, PyValueError, "An invalid configuration value, name or document.");
create_exception!(cranegym, ShapeError, PyValueError, "An array with the wrong shape.");
create_exception!(cranegym, NonFiniteError, PyValueError, "A NaN or infinite value where a finite one is required.");
create_exception!(cranegym, SimulationError, PyRuntimeError, "The simulated state left the model's domain of validity.");
create_exception!(cranegym, StateError, PyRuntimeError, "An operation that is not allowed in the current state.");
create_exception!(cranegym, RemoteError, PyConnectionError, "The environment server is missing, died, or speaks another protocol.");
create_exception!(cranegym, InternalError, PyRuntimeError, "A bug in cranegym's native code (a caught panic); please report it.");

/// A core error or a Python error, so that bindings can use `?` on both.
#[derive(Debug)]
pub enum Error {
    /// From the core crate.
    Core(CraneError),
    /// From the shared-memory transport.
    Shm(ShmError),
    /// Raised by Python or by a conversion.
    Py(PyErr),
}

impl From<ShmError> for Error {
    fn from(e: ShmError) -> Self {
        Error::Shm(e)
    }
}

impl From<CraneError> for Error {
    fn from(e: CraneError) -> Self {
        Error::Core(e)
    }
}

impl From<PyErr> for Error {
    fn from(e: PyErr) -> Self {
        Error::Py(e)
    }
}

impl From<Error> for PyErr {
    fn from(e: Error) -> PyErr {
        match e {
            Error::Py(e) => e,
            Error::Shm(e @ ShmError::Rejected { status, .. }) => exception(status, e.to_string()),
            Error::Shm(e @ ShmError::Timeout(..)) => PyTimeoutError::new_err(e.to_string()),
            Error::Shm(e) => RemoteError::new_err(e.to_string()),
            Error::Core(e @ CraneError::Io { kind: std::io::ErrorKind::NotFound, .. }) => PyFileNotFoundError::new_err(e.to_string()),
            Error::Core(e @ CraneError::Io { .. }) => PyOSError::new_err(e.to_string()),
            // The same kind raises the same class in process as through a
            // server: both go through the wire's status.
            Error::Core(e) => exception(Status::of(&e), e.to_string()),
        }
    }
}

/// The exception class of each kind of error: the one table for the core's
/// errors and the server's refusals.
fn exception(status: Status, message: String) -> PyErr {
    match status {
        Status::Rejected | Status::BadRequest => ConfigError::new_err(message),
        Status::Shape => ShapeError::new_err(message),
        Status::NonFinite => NonFiniteError::new_err(message),
        Status::Simulation => SimulationError::new_err(message),
        Status::State | Status::UnknownSession => StateError::new_err(message),
        Status::Internal => InternalError::new_err(message),
        Status::VersionMismatch | Status::Ok => RemoteError::new_err(message),
    }
}

/// Result of a binding call.
pub type Result<T> = std::result::Result<T, Error>;

/// Runs a native call, turning a panic into [`InternalError`] so that no
/// panic crosses into Python.
pub fn guard<T, E: Into<Error>>(call: impl FnOnce() -> std::result::Result<T, E>) -> Result<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(call)) {
        Ok(result) => result.map_err(Into::into),
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_owned());
            Err(InternalError::new_err(format!("internal error in cranegym's native code (please report it): {what}")).into())
        }
    }
}

/// The `TypeError` of pickling or copying `what`, an object that cannot be:
/// `why` says why and what to pickle instead.
pub fn not_picklable(what: &str, why: &str) -> Error {
    PyTypeError::new_err(format!("cannot pickle '{what}' object: {why}")).into()
}

/// Exclusive access to an object that one thread steps at a time; a second
/// thread gets a clear `StateError` instead of pyo3's "Already mutably
/// borrowed".
pub fn exclusive<'py, T: pyo3::PyClass<Frozen = pyo3::pyclass::boolean_struct::False>>(
    slf: &Bound<'py, T>,
    what: &str,
) -> Result<PyRefMut<'py, T>> {
    slf.try_borrow_mut().map_err(|_| {
        StateError::new_err(format!(
            "this {what} is in use by another thread; call it from one thread at a time, or give each thread its own"
        ))
        .into()
    })
}

/// Registers the exception classes on the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("ConfigError", py.get_type::<ConfigError>())?;
    m.add("ShapeError", py.get_type::<ShapeError>())?;
    m.add("NonFiniteError", py.get_type::<NonFiniteError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("StateError", py.get_type::<StateError>())?;
    m.add("RemoteError", py.get_type::<RemoteError>())?;
    m.add("InternalError", py.get_type::<InternalError>())?;
    Ok(())
}
