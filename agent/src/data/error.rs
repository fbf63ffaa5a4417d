//! The error type of reading, writing and collecting datasets.

use std::path::PathBuf;

use ibc_envs::EnvError;
use thiserror::Error;

/// Everything that can go wrong with a dataset on disk or in memory. Each
/// variant names the file and the offending item, so a corrupted or
/// mismatched dataset is reported precisely instead of panicking.
#[derive(Debug, Error)]
pub enum DatasetError {
    /// A file or folder the layout requires does not exist.
    #[error("{path}: missing")]
    MissingFile {
        /// The path that was expected.
        path: PathBuf,
    },
    /// Any other I/O failure.
    #[error("{path}: {source}")]
    Io {
        /// The path being read or written.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A JSON file (or a JSON string inside one) is not valid JSON, or lacks
    /// a key or has a value of the wrong type.
    #[error("{path}: bad JSON in {what}: {source}")]
    BadJson {
        /// The file.
        path: PathBuf,
        /// Which document: the file itself or a key holding a JSON string.
        what: String,
        /// The parser's error.
        #[source]
        source: serde_json::Error,
    },
    /// The metadata is valid JSON but its content is inconsistent.
    #[error("{path}: invalid metadata: {reason}")]
    InvalidMetadata {
        /// The metadata file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The dataset's `data_format` is not `"arrow"`.
    #[error("{path}: unsupported data_format {found:?} (only \"arrow\" is supported)")]
    UnsupportedDataFormat {
        /// The metadata file.
        path: PathBuf,
        /// The format it declares.
        found: String,
    },
    /// A space this crate cannot represent (e.g. `Dict`, or a non-float32 `Box`).
    #[error("unsupported space: {0}")]
    UnsupportedSpace(String),
    /// An Arrow IPC file ends before its footer (cut off mid-write or truncated).
    #[error("{path}: truncated Arrow IPC file ({len} bytes, no footer)")]
    TruncatedArrowFile {
        /// The file.
        path: PathBuf,
        /// Its length in bytes.
        len: u64,
    },
    /// The Arrow library rejected a file or a batch.
    #[error("{path}: {source}")]
    Arrow {
        /// The file.
        path: PathBuf,
        /// The Arrow error.
        #[source]
        source: arrow_schema::ArrowError,
    },
    /// An episode folder does not hold exactly one data file.
    #[error("{path}: expected exactly one Arrow file in the episode folder, found {found:?}")]
    EpisodeFiles {
        /// The episode folder.
        path: PathBuf,
        /// The data files found.
        found: Vec<String>,
    },
    /// An episode file does not hold exactly one record batch.
    #[error("{path}: expected one record batch, found {found}")]
    RecordBatchCount {
        /// The file.
        path: PathBuf,
        /// The number of batches.
        found: usize,
    },
    /// A required column is absent.
    #[error("{path}: column {column:?} is missing")]
    MissingColumn {
        /// The file.
        path: PathBuf,
        /// The column.
        column: &'static str,
    },
    /// A column has the wrong Arrow type.
    #[error("{path}: column {column:?} has type {found}, expected {expected}")]
    ColumnType {
        /// The file.
        path: PathBuf,
        /// The column.
        column: &'static str,
        /// The type the spaces call for.
        expected: String,
        /// The type in the file.
        found: String,
    },
    /// A column holds nulls.
    #[error("{path}: column {column:?} holds null values")]
    NullValues {
        /// The file.
        path: PathBuf,
        /// The column.
        column: &'static str,
    },
    /// A column's row count disagrees with the episode's `total_steps`.
    #[error("{path}: column {column:?} has {found} rows, expected {expected} (total_steps + 1)")]
    RowCount {
        /// The file.
        path: PathBuf,
        /// The column.
        column: &'static str,
        /// `total_steps + 1`.
        expected: usize,
        /// The rows in the file.
        found: usize,
    },
    /// The observation width disagrees with the observation space.
    #[error("{path}: observations have {found} elements per row, the observation space has {expected}")]
    ObservationWidth {
        /// The file.
        path: PathBuf,
        /// The observation space's dimension.
        expected: usize,
        /// The width in the file.
        found: usize,
    },
    /// The width of continuous actions disagrees with the action space.
    #[error("{path}: actions have {found} elements per row, the action space has {expected}")]
    ActionWidth {
        /// The file.
        path: PathBuf,
        /// The action space's dimension.
        expected: usize,
        /// The width in the file.
        found: usize,
    },
    /// A recorded action is not an element of the action space.
    #[error("{path}: action {action} at step {step} is not in {space}")]
    ActionOutOfSpace {
        /// The file.
        path: PathBuf,
        /// The step index within the episode.
        step: usize,
        /// The action.
        action: String,
        /// The action space.
        space: String,
    },
    /// A dataset total disagrees with its episodes.
    #[error("{path}: metadata says {key} = {metadata}, the episodes add up to {found}")]
    TotalMismatch {
        /// The metadata file.
        path: PathBuf,
        /// `total_steps` or `total_episodes`.
        key: &'static str,
        /// The value in the metadata.
        metadata: u64,
        /// The value the episodes give.
        found: u64,
    },
    /// The dataset id does not follow Minari's `(namespace/)name-vN` rule.
    #[error("invalid dataset id {id:?}: {reason}")]
    InvalidDatasetId {
        /// The id.
        id: String,
        /// What is wrong.
        reason: String,
    },
    /// An env spec that does not describe an `ibc_gym` environment this
    /// crate can build.
    #[error("env spec {id:?}: {reason}")]
    UnsupportedEnvSpec {
        /// The spec's id.
        id: String,
        /// What is wrong.
        reason: String,
    },
    /// An in-memory dataset or episode is inconsistent (lengths, spaces).
    #[error("invalid dataset: {0}")]
    InvalidDataset(String),
    /// The target exists and overwriting was not requested.
    #[error(
        "{path}: a dataset already exists (overwriting replaces it: `ibc collect --overwrite`, WriteOptions::overwrite)"
    )]
    AlreadyExists {
        /// The dataset folder.
        path: PathBuf,
    },
    /// An environment failed during collection.
    #[error(transparent)]
    Env(#[from] EnvError),
}

/// Maps an I/O error on `path`, turning "not found" into [`DatasetError::MissingFile`].
pub(crate) fn io_error(path: &std::path::Path, source: std::io::Error) -> DatasetError {
    if source.kind() == std::io::ErrorKind::NotFound {
        DatasetError::MissingFile {
            path: path.to_path_buf(),
        }
    } else {
        DatasetError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
