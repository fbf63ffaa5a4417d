//! What a job produced: its scores in every environment, its timings, and
//! the record that pairs it with its job (a cache file's content).

use serde::{Deserialize, Serialize};

use super::job::Job;

/// A job's evaluation in one environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvScore {
    /// The environment (`None`: the plain task).
    pub env_index: Option<u32>,
    /// `plain`, `training` or `unseen`.
    pub role: EnvRole,
    /// Mean return.
    pub mean: f64,
    /// Standard deviation of the returns (ddof 0).
    pub std: f64,
    /// Every episode's return, episode `i` reset with seed `EVAL_SEED + i`.
    pub returns: Vec<f64>,
    /// CCIL in the panel protocol: the graph it selected in this
    /// environment and acted with (absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub graph: Option<Vec<bool>>,
}

/// The part an environment plays in a job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EnvRole {
    /// The plain task (oracle, expert, random).
    Plain,
    /// A training environment.
    Training,
    /// An unseen environment.
    Unseen,
}

impl EnvRole {
    /// The name in files.
    pub fn name(self) -> &'static str {
        match self {
            EnvRole::Plain => "plain",
            EnvRole::Training => "training",
            EnvRole::Unseen => "unseen",
        }
    }
}

/// Seconds spent on one job.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timings {
    /// Training (0 for reference policies).
    pub train_seconds: f64,
    /// Evaluation.
    pub eval_seconds: f64,
}

/// What a job produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobOutcome {
    /// One entry per evaluated environment.
    pub scores: Vec<EnvScore>,
    /// The training report's headline numbers (training accuracy, CCIL's
    /// selection mode and graph), `null` for reference policies.
    pub train: serde_json::Value,
    /// Where the time went.
    pub timings: Timings,
    /// The hash of the job whose run this outcome is a copy of, when the two
    /// have the same [`Job::run_hash`] (its timings are that run's); absent
    /// when the job ran itself.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub same_run_as: Option<String>,
}

impl JobOutcome {
    /// The mean over the environments of `role` of their mean returns, if
    /// any was evaluated.
    pub fn mean_of(&self, role: EnvRole) -> Option<f64> {
        let means: Vec<f64> = self.scores.iter().filter(|s| s.role == role).map(|s| s.mean).collect();
        (!means.is_empty()).then(|| means.iter().sum::<f64>() / means.len() as f64)
    }
}

/// A job with its outcome, as cached and as listed in results.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobRecord {
    /// The job's hash.
    pub hash: String,
    /// The job.
    pub job: Job,
    /// Its outcome.
    pub outcome: JobOutcome,
}
