//! The one error type of the core crate.
//!
//! Every fallible entry point returns [`CraneError`]; the bindings convert it
//! to Python exceptions in one place (`bindings/python/src/errors.rs`), so a
//! variant here must carry enough context to say *what was expected and what
//! came*.

use thiserror::Error;

/// Errors raised by configuration, validation, simulation and batch calls.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CraneError {
    /// A parameter has a value outside its allowed range.
    #[error("invalid value for `{field}`: expected {expected}, got {value}")]
    InvalidValue {
        /// Dotted name of the field, e.g. `crane.payload_mass`.
        field: String,
        /// The offending value, formatted.
        value: String,
        /// What the field accepts, e.g. `a finite number > 0`.
        expected: String,
    },
    /// A name that is not a known parameter, preset or option.
    #[error("unknown {kind} `{name}`; expected one of: {expected}")]
    UnknownName {
        /// What kind of name it was (`parameter`, `preset`, `drive` ...).
        kind: &'static str,
        /// The name that came.
        name: String,
        /// The accepted names, comma separated.
        expected: String,
    },
    /// A layer of a configuration (a preset, a file, the overrides) that does
    /// not fit the configuration schema.
    #[error("invalid configuration{source_name}: {message}")]
    Config {
        /// The layer: `` in preset `<name>` ``, `` in `<path>` ``, ` in the
        /// overrides` or ` in <string>`.
        source_name: String,
        /// The parser's message: the expected type or keys, then the line
        /// and column of a text, or the key path of the overrides.
        message: String,
    },
    /// A buffer or array with the wrong length or shape.
    #[error("wrong shape for `{what}`: expected {expected}, got {got}")]
    Shape {
        /// Which argument.
        what: &'static str,
        /// Expected shape, e.g. `(16, 2)`.
        expected: String,
        /// Shape that came.
        got: String,
    },
    /// A NaN or infinite number where a finite one is required.
    #[error("non-finite value in `{what}` at index {index}: {value}")]
    NonFinite {
        /// Which argument.
        what: &'static str,
        /// Flat index of the first offending element.
        index: usize,
        /// The value (NaN, inf or -inf).
        value: f64,
    },
    /// A controller (an exported policy, say) produced a NaN or infinite
    /// action in an evaluation.
    #[error(
        "the controller's action for scenario {scenario} at step {step} is non-finite (component {index} = {value}); \
         a policy whose weights or normalization overflow cannot be evaluated"
    )]
    ControllerOutput {
        /// Scenario index.
        scenario: usize,
        /// Step of the episode at which the action was asked for.
        step: u32,
        /// Action component.
        index: usize,
        /// The value.
        value: f64,
    },
    /// The simulation left the model's domain of validity.
    #[error("simulation fault at t = {time:.3} s: {fault}")]
    Simulation {
        /// Simulated time of the fault [s].
        time: f64,
        /// What went wrong.
        fault: Fault,
    },
    /// An operation that is not allowed in the current state (e.g. stepping
    /// an environment whose episode has ended without a reset).
    #[error("{0}")]
    State(String),
    /// A scenario the planner cannot plan, with the cause.
    #[error("cannot plan the scenario: {0}")]
    Plan(crate::control::plan::PlanFailure),
    /// A file could not be read.
    #[error("cannot read `{path}`: {message}")]
    Io {
        /// The path.
        path: String,
        /// The operating system's message.
        message: String,
        /// Its kind (the bindings raise `FileNotFoundError` for `NotFound`).
        kind: std::io::ErrorKind,
    },
}

/// Why a state left the model's domain.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// A coordinate or rate became NaN or infinite.
    NonFinite,
    /// `|β|` reached `BETA_LIMIT` (85°), where the swing coordinates degenerate.
    SwingDomain,
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Fault::NonFinite => write!(f, "the state became non-finite"),
            Fault::SwingDomain => write!(f, "|beta| reached the model's limit of 85 degrees"),
        }
    }
}

/// Result alias of the core crate.
pub type Result<T, E = CraneError> = std::result::Result<T, E>;

impl CraneError {
    /// Shorthand for [`CraneError::InvalidValue`].
    pub fn invalid(field: impl Into<String>, value: impl std::fmt::Display, expected: impl Into<String>) -> Self {
        Self::InvalidValue { field: field.into(), value: value.to_string(), expected: expected.into() }
    }
}

/// Checks that every element of `values` is finite.
pub(crate) fn check_finite(what: &'static str, values: impl IntoIterator<Item = f64>) -> Result<()> {
    match values.into_iter().enumerate().find(|(_, v)| !v.is_finite()) {
        Some((index, value)) => Err(CraneError::NonFinite { what, index, value }),
        None => Ok(()),
    }
}
