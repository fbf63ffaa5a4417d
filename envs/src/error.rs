//! The error type of every fallible environment operation.

use thiserror::Error;

/// Everything that can go wrong when configuring, resetting or stepping an
/// environment. Each variant names the offending input, so the Python
/// bindings can map it onto the exception gymnasium would raise.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum EnvError {
    /// The action is not an element of the action space.
    #[error("{action} invalid: not in {space}")]
    InvalidAction {
        /// The action as given.
        action: String,
        /// The space it should belong to.
        space: String,
    },
    /// `step` was called before the first `reset`.
    #[error("Call reset before using step method.")]
    ResetNeeded,
    /// The environment was closed.
    #[error("the environment is closed")]
    Closed,
    /// A reset option could not be parsed or is inconsistent.
    #[error("{0}")]
    InvalidOption(String),
    /// A configuration (task arguments, injection) is inconsistent.
    #[error("invalid configuration: {0}")]
    InvalidConfig(String),
    /// A batched call received the wrong number of entries.
    #[error("expected a batch of {expected} actions, got {got}")]
    BatchShape {
        /// The number of sub-environments.
        expected: usize,
        /// What was passed.
        got: usize,
    },
    /// Rendering failed.
    #[error("render failed: {0}")]
    Render(String),
}
