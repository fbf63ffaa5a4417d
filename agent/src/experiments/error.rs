//! What can go wrong in a sweep.

use std::path::PathBuf;

use ibc_envs::EnvError;
use thiserror::Error;

/// Errors of a sweep.
#[derive(Debug, Error)]
pub enum ReproduceError {
    /// A file or folder could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The plan's options are inconsistent.
    #[error(transparent)]
    Plan(#[from] super::plan::PlanError),
    /// A job is inconsistent (e.g. N too large for the seed layout).
    #[error("invalid job {label}: {reason}")]
    InvalidJob {
        /// The job's label.
        label: String,
        /// What is wrong.
        reason: String,
    },
    /// A job failed while running.
    #[error("job {hash} ({what}) failed: {reason}")]
    JobFailed {
        /// The job's hash.
        hash: String,
        /// Task, label, N and seed.
        what: String,
        /// The cause.
        reason: String,
    },
    /// Some jobs failed; the others are cached.
    #[error("{} of the sweep's jobs failed; the rest are cached:\n{}", .0.len(), .0.iter().map(ToString::to_string).collect::<Vec<_>>().join("\n"))]
    Failed(Vec<ReproduceError>),
    /// A value did not serialize, or a figure could not be drawn.
    #[error("{0}")]
    Output(String),
    /// The rayon pool could not start.
    #[error("cannot start the thread pool: {0}")]
    Threads(String),
    /// An environment of a job does not build or step.
    #[error("environment {task} ({}): {source}", env_index.map_or("the plain task".to_string(), |e| format!("env {e}")))]
    Env {
        /// The task's id.
        task: &'static str,
        /// The environment index (`None`: the plain task).
        env_index: Option<u32>,
        /// The cause.
        source: EnvError,
    },
}
