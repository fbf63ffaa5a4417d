//! The job cache: one JSON file per finished job, `<out>/jobs/<hash>.json`,
//! written atomically ([`crate::write_atomic`]).
//!
//! ```text
//! {
//!   "format": "ibc-reproduce-job",   // always this string
//!   "version": 1,                    // bumped on any incompatible change
//!   "hash": "89ab...",               // Job::hash of "job", also the file name
//!   "software": {"name": "ibc-agent", "version": "0.1.0"},
//!   "job": { ... },                  // the Job
//!   "outcome": { ... },              // scores per environment, training
//!                                    // headline, timings
//!   "finished_unix_seconds": 1800000000
//! }
//! ```
//!
//! A file is used only when it parses, has this format and version, and
//! its `hash` and its job's recomputed hash both equal the hash it is
//! looked up by; anything else is a [`CacheFault`] and the job runs again
//! (the sweep reports why).

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{Job, JobOutcome, JobRecord, ReproduceError};
use crate::jsonfile::{JsonFault, save_text};

/// The `format` field of every job file.
pub const FORMAT: &str = "ibc-reproduce-job";
/// The version this crate writes and reads.
pub const VERSION: u64 = 1;

/// What produced a job file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Software {
    /// The crate.
    pub name: String,
    /// Its version.
    pub version: String,
}

impl Software {
    /// This build.
    pub fn current() -> Self {
        Self {
            name: env!("CARGO_PKG_NAME").to_string(),
            version: env!("CARGO_PKG_VERSION").to_string(),
        }
    }
}

/// A job file as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobFile {
    /// [`FORMAT`].
    pub format: String,
    /// [`VERSION`].
    pub version: u64,
    /// The job's hash.
    pub hash: String,
    /// What produced it.
    pub software: Software,
    /// The job.
    pub job: Job,
    /// Its outcome.
    pub outcome: JobOutcome,
    /// When it finished (seconds since the Unix epoch).
    pub finished_unix_seconds: u64,
}

/// Why a cached file cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CacheFault {
    /// The text ends before the JSON document does.
    #[error("truncated job file (JSON ends early at line {line}, column {column})")]
    Truncated {
        /// Line of the end.
        line: usize,
        /// Column of the end.
        column: usize,
    },
    /// Not valid JSON, or fields missing or of the wrong type.
    #[error("corrupt job file: {0}")]
    Corrupt(String),
    /// Another format or version.
    #[error("not a version-{VERSION} job file (format {format:?}, version {version})")]
    Format {
        /// The `format` found.
        format: String,
        /// The `version` found.
        version: u64,
    },
    /// The file describes another job than its name says.
    #[error("job file does not match its name (stored hash {stored}, stored job hashes to {recomputed})")]
    Mismatch {
        /// The `hash` field.
        stored: String,
        /// The hash of the stored job.
        recomputed: String,
    },
}

/// The cache file of the job with hash `hash` under `out`.
pub fn job_path(out: &Path, hash: &str) -> PathBuf {
    out.join("jobs").join(format!("{hash}.json"))
}

/// Reads the cached record of the job with hash `hash`: `Ok(None)` when
/// there is no file, `Ok(Some(Err(fault)))` when there is one that cannot
/// be used.
pub fn load(out: &Path, hash: &str) -> Result<Option<Result<JobRecord, CacheFault>>, ReproduceError> {
    let path = job_path(out, hash);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) if e.kind() == std::io::ErrorKind::InvalidData => {
            return Ok(Some(Err(CacheFault::Corrupt("not UTF-8".into()))));
        }
        Err(source) => return Err(ReproduceError::Io { path, source }),
    };
    Ok(Some(parse(&text, hash)))
}

/// Parses and checks a job file's text against the hash it was looked up by.
pub fn parse(text: &str, hash: &str) -> Result<JobRecord, CacheFault> {
    let file: JobFile = serde_json::from_str(text).map_err(|e| match JsonFault::from(e) {
        JsonFault::Truncated { line, column } => CacheFault::Truncated { line, column },
        JsonFault::Corrupt(m) => CacheFault::Corrupt(m),
    })?;
    if file.format != FORMAT || file.version != VERSION {
        return Err(CacheFault::Format {
            format: file.format,
            version: file.version,
        });
    }
    let recomputed = file.job.hash().map_err(|e| CacheFault::Corrupt(e.to_string()))?;
    if file.hash != hash || recomputed != hash {
        return Err(CacheFault::Mismatch {
            stored: file.hash,
            recomputed,
        });
    }
    Ok(JobRecord {
        hash: file.hash,
        job: file.job,
        outcome: file.outcome,
    })
}

/// The usable records under `out` of jobs outside `planned` whose
/// [`Job::run_hash`] is one of `wanted`, by run hash (the smallest job hash
/// of each). A job run on its own (`ibc reproduce --job`) or a plan's part
/// finds its twin from another part this way. Files that cannot be used are
/// skipped: they belong to no job being looked up.
pub fn twins(
    out: &Path,
    planned: &HashSet<&str>,
    wanted: &HashSet<String>,
) -> Result<BTreeMap<String, JobRecord>, ReproduceError> {
    let mut found = BTreeMap::new();
    if wanted.is_empty() {
        return Ok(found);
    }
    let dir = out.join("jobs");
    let entries = match std::fs::read_dir(&dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(found),
        Err(source) => return Err(ReproduceError::Io { path: dir, source }),
    };
    let mut hashes = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|source| ReproduceError::Io {
            path: dir.clone(),
            source,
        })?;
        let name = entry.file_name();
        let Some(hash) = name.to_str().and_then(|n| n.strip_suffix(".json")) else {
            continue;
        };
        if !planned.contains(hash) {
            hashes.push(hash.to_string());
        }
    }
    // Sorted, so that which twin stands for a run does not depend on the
    // directory's order.
    hashes.sort();
    for hash in hashes {
        let Some(Ok(record)) = load(out, &hash)? else {
            continue;
        };
        let Ok(run) = record.job.run_hash() else {
            continue;
        };
        if wanted.contains(&run) {
            found.entry(run).or_insert(record);
        }
    }
    Ok(found)
}

/// Writes `record`'s job file atomically.
pub fn store(out: &Path, record: &JobRecord) -> Result<(), ReproduceError> {
    let finished = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let file = JobFile {
        format: FORMAT.to_string(),
        version: VERSION,
        hash: record.hash.clone(),
        software: Software::current(),
        job: record.job.clone(),
        outcome: record.outcome.clone(),
        finished_unix_seconds: finished,
    };
    let text = serde_json::to_string_pretty(&file)
        .map_err(|e| ReproduceError::Output(format!("job file does not serialize: {e}")))?;
    let path = job_path(out, &record.hash);
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|source| ReproduceError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    save_text(&path, &text).map_err(|source| ReproduceError::Io { path, source })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiments::{EnvRole, EnvScore, JobPolicy, Timings};
    use ibc_envs::Task;

    fn record() -> JobRecord {
        let job = Job::reference(Task::CartPole, JobPolicy::Random, 2);
        JobRecord {
            hash: job.hash().unwrap(),
            job,
            outcome: JobOutcome {
                scores: vec![EnvScore {
                    env_index: None,
                    role: EnvRole::Plain,
                    mean: 2.0,
                    std: 1.0,
                    returns: vec![1.0, 3.0],
                    graph: None,
                }],
                train: serde_json::Value::Null,
                timings: Timings {
                    train_seconds: 0.0,
                    eval_seconds: 0.1,
                },
                same_run_as: None,
            },
        }
    }

    #[test]
    fn round_trip_and_every_fault() {
        let dir = std::env::temp_dir().join(format!("ibc-cache-unit-{}", std::process::id()));
        let r = record();
        store(&dir, &r).unwrap();
        assert_eq!(load(&dir, &r.hash).unwrap(), Some(Ok(r.clone())));
        assert_eq!(load(&dir, "0000000000000000").unwrap(), None);
        let text = std::fs::read_to_string(job_path(&dir, &r.hash)).unwrap();
        assert!(matches!(parse(&text[..40], &r.hash), Err(CacheFault::Truncated { .. })));
        assert!(matches!(parse("[1, 2]", &r.hash), Err(CacheFault::Corrupt(_))));
        let newer = text.replace("\"version\": 1", "\"version\": 2");
        assert!(matches!(
            parse(&newer, &r.hash),
            Err(CacheFault::Format { version: 2, .. })
        ));
        assert!(matches!(
            parse(&text, "ffffffffffffffff"),
            Err(CacheFault::Mismatch { .. })
        ));
        // An edited job no longer matches the hash it is filed under.
        let edited = text.replace("\"eval_episodes\": 2", "\"eval_episodes\": 3");
        assert_ne!(edited, text);
        assert!(matches!(parse(&edited, &r.hash), Err(CacheFault::Mismatch { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
