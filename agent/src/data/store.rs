//! Reading and (atomically) writing datasets on disk.

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use ibc_envs::Space;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use super::arrow_file::{EPISODE_FILE, read_episode_file, write_episode_file};
use super::error::{DatasetError, io_error};
use super::pyjson::{self, PyF64};
use super::space::{SpaceError, box_to_json, space_from_json, space_to_json};
use super::{DATA_FORMAT, Dataset, DatasetInfo, DatasetMetadata, Episode, GymEnvSpec};

/// The name of the metadata files.
const METADATA_FILE: &str = "metadata.json";
/// The folder of a dataset that holds its data.
const DATA_DIR: &str = "data";
/// What Minari writes into each namespace folder.
const NAMESPACE_METADATA_FILE: &str = "namespace_metadata.json";

/// How [`Dataset::write`] treats an existing dataset.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WriteOptions {
    /// Replace an existing dataset with the same id (otherwise
    /// [`DatasetError::AlreadyExists`]).
    pub overwrite: bool,
}

fn is_word(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_' || c == '-'
}

/// Checks a dataset id against Minari's `parse_dataset_id`:
/// `(namespace/)name-vN` with a mandatory version, names of ASCII letters,
/// digits, `_` and `-`, namespace levels separated by `/`.
pub fn validate_dataset_id(id: &str) -> Result<(), DatasetError> {
    let bad = |reason: &str| {
        Err(DatasetError::InvalidDatasetId {
            id: id.to_string(),
            reason: reason.to_string(),
        })
    };
    let (namespace, leaf) = match id.rsplit_once('/') {
        Some((ns, leaf)) => (Some(ns), leaf),
        None => (None, id),
    };
    let Some((name, version)) = leaf.rsplit_once("-v") else {
        return bad("no version: ids end in -v<number>");
    };
    if version.is_empty() || !version.chars().all(|c| c.is_ascii_digit()) {
        return bad("the version after -v must be a number");
    }
    if name.is_empty() || !name.chars().all(is_word) {
        return bad("the name must be non-empty ASCII letters, digits, '_' or '-'");
    }
    if let Some(ns) = namespace {
        // Minari's namespace regex needs two characters at least.
        if ns.len() < 2
            || ns
                .split('/')
                .any(|level| level.is_empty() || !level.chars().all(is_word))
        {
            return bad(
                "namespace levels must be non-empty ASCII letters, digits, '_' or '-' (two characters at least)",
            );
        }
    }
    Ok(())
}

/// The folder of dataset `id` under `root` (`root/<namespace>/<name>`);
/// fails for an invalid id.
pub fn dataset_dir(root: &Path, id: &str) -> Result<PathBuf, DatasetError> {
    validate_dataset_id(id)?;
    Ok(id.split('/').fold(root.to_path_buf(), |p, level| p.join(level)))
}

/// The dataset `metadata.json` as stored (spaces and specs as strings), in
/// the key order Minari writes.
#[derive(Debug, Serialize, Deserialize)]
struct RawMetadata {
    total_episodes: u64,
    total_steps: u64,
    data_format: String,
    #[serde(default = "default_true")]
    jpeg_encoding: bool,
    observation_space: String,
    action_space: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    env_spec: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    dataset_size: Option<PyF64>,
    dataset_id: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    code_permalink: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    author: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    author_email: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    algorithm_name: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    description: Option<String>,
    minari_version: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    eval_env_spec: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    ref_max_score: Option<PyF64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    ref_min_score: Option<PyF64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    num_episodes_average_score: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    requirements: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    combined_datasets: Option<Vec<String>>,
    #[serde(flatten)]
    extra: Map<String, Value>,
}

fn default_true() -> bool {
    true
}

/// An episode's `metadata.json`.
#[derive(Debug, Serialize, Deserialize)]
struct EpisodeMetadata {
    id: u64,
    total_steps: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    seed: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    options: Option<Value>,
    #[serde(flatten)]
    extra: Map<String, Value>,
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, DatasetError> {
    let text = fs::read_to_string(path).map_err(|e| io_error(path, e))?;
    pyjson::from_str(&text).map_err(|source| DatasetError::BadJson {
        path: path.to_path_buf(),
        what: "the file".into(),
        source,
    })
}

fn write_file(path: &Path, text: &str) -> Result<(), DatasetError> {
    use std::io::Write;
    let mut file = fs::File::create(path).map_err(|e| io_error(path, e))?;
    file.write_all(text.as_bytes()).map_err(|e| io_error(path, e))?;
    file.sync_all().map_err(|e| io_error(path, e))
}

fn serialize_error(path: &Path, source: serde_json::Error) -> DatasetError {
    DatasetError::BadJson {
        path: path.to_path_buf(),
        what: "the metadata being written".into(),
        source,
    }
}

fn space_error(path: &Path, key: &str, e: SpaceError) -> DatasetError {
    match e {
        SpaceError::Json(source) => DatasetError::BadJson {
            path: path.to_path_buf(),
            what: key.into(),
            source,
        },
        SpaceError::Unsupported(what) => DatasetError::UnsupportedSpace(format!("{key}: {what}")),
        SpaceError::Invalid(reason) => DatasetError::InvalidMetadata {
            path: path.to_path_buf(),
            reason: format!("{key}: {reason}"),
        },
    }
}

fn parse_env_spec(path: &Path, key: &str, text: Option<&str>) -> Result<Option<GymEnvSpec>, DatasetError> {
    text.map(|t| {
        GymEnvSpec::from_json(t).map_err(|source| DatasetError::BadJson {
            path: path.to_path_buf(),
            what: key.into(),
            source,
        })
    })
    .transpose()
}

fn metadata_from_raw(path: &Path, raw: RawMetadata) -> Result<(DatasetMetadata, u64, u64), DatasetError> {
    if raw.data_format != DATA_FORMAT {
        return Err(DatasetError::UnsupportedDataFormat {
            path: path.to_path_buf(),
            found: raw.data_format,
        });
    }
    let observation_space = match space_from_json(&raw.observation_space) {
        Ok(Space::Box(b)) => b,
        Ok(other) => {
            return Err(DatasetError::UnsupportedSpace(format!(
                "observation_space: {other} (observations must be a Box)"
            )));
        }
        Err(e) => return Err(space_error(path, "observation_space", e)),
    };
    let action_space = space_from_json(&raw.action_space).map_err(|e| space_error(path, "action_space", e))?;
    let metadata = DatasetMetadata {
        dataset_id: raw.dataset_id,
        minari_version: raw.minari_version,
        observation_space,
        action_space,
        env_spec: parse_env_spec(path, "env_spec", raw.env_spec.as_deref())?,
        eval_env_spec: parse_env_spec(path, "eval_env_spec", raw.eval_env_spec.as_deref())?,
        jpeg_encoding: raw.jpeg_encoding,
        dataset_size: raw.dataset_size.map(f64::from),
        combined_datasets: raw.combined_datasets,
        info: DatasetInfo {
            author: raw.author,
            author_email: raw.author_email,
            code_permalink: raw.code_permalink,
            algorithm_name: raw.algorithm_name,
            description: raw.description,
            requirements: raw.requirements,
            ref_min_score: raw.ref_min_score.map(f64::from),
            ref_max_score: raw.ref_max_score.map(f64::from),
            num_episodes_average_score: raw.num_episodes_average_score,
        },
        extra: raw.extra,
    };
    Ok((metadata, raw.total_episodes, raw.total_steps))
}

fn raw_from_metadata(ds: &Dataset, dataset_size: f64) -> RawMetadata {
    let m = ds.metadata();
    let info = m.info.clone();
    RawMetadata {
        total_episodes: ds.total_episodes(),
        total_steps: ds.total_steps(),
        data_format: DATA_FORMAT.into(),
        jpeg_encoding: m.jpeg_encoding,
        observation_space: box_to_json(&m.observation_space),
        action_space: space_to_json(&m.action_space),
        env_spec: m.env_spec.as_ref().map(GymEnvSpec::to_json),
        dataset_size: Some(PyF64(dataset_size)),
        dataset_id: m.dataset_id.clone(),
        code_permalink: info.code_permalink,
        author: info.author,
        author_email: info.author_email,
        algorithm_name: info.algorithm_name,
        description: info.description,
        minari_version: m.minari_version.clone(),
        eval_env_spec: m.eval_env_spec.as_ref().map(GymEnvSpec::to_json),
        ref_max_score: info.ref_max_score.map(PyF64),
        ref_min_score: info.ref_min_score.map(PyF64),
        num_episodes_average_score: info.num_episodes_average_score,
        requirements: info.requirements,
        combined_datasets: m.combined_datasets.clone(),
        extra: m.extra.clone(),
    }
}

/// The one data file of an episode folder (Minari reads every file not
/// starting with `_` or `.` other than `metadata.json`).
fn episode_data_file(dir: &Path) -> Result<PathBuf, DatasetError> {
    let entries = fs::read_dir(dir).map_err(|e| io_error(dir, e))?;
    let mut found = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| io_error(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if !(name.starts_with('_') || name.starts_with('.') || name == METADATA_FILE) {
            found.push(name);
        }
    }
    match found.as_slice() {
        [one] => Ok(dir.join(one)),
        [] => Err(DatasetError::MissingFile {
            path: dir.join(EPISODE_FILE),
        }),
        _ => {
            found.sort();
            Err(DatasetError::EpisodeFiles {
                path: dir.to_path_buf(),
                found,
            })
        }
    }
}

fn read_episode(data: &Path, id: u64, metadata: &DatasetMetadata) -> Result<Episode, DatasetError> {
    let dir = data.join(id.to_string());
    let meta_path = dir.join(METADATA_FILE);
    let meta: EpisodeMetadata = read_json(&meta_path)?;
    if meta.id != id {
        return Err(DatasetError::InvalidMetadata {
            path: meta_path,
            reason: format!("the episode in folder {id} has id {}", meta.id),
        });
    }
    let rows = usize::try_from(meta.total_steps)
        .ok()
        .and_then(|n| n.checked_add(1))
        .ok_or_else(|| DatasetError::InvalidMetadata {
            path: meta_path.clone(),
            reason: format!("total_steps {} is too large", meta.total_steps),
        })?;
    let file = episode_data_file(&dir)?;
    let cols = read_episode_file(&file, rows, &metadata.observation_space, &metadata.action_space)?;
    let ep = Episode::new(
        id,
        meta.seed,
        metadata.observation_space.dim(),
        cols.observations,
        cols.actions,
        cols.rewards,
        cols.terminations,
        cols.truncations,
    )?;
    Ok(ep.with_metadata(meta.options, meta.extra))
}

impl Dataset {
    /// Reads dataset `dataset_id` from under `root` (Minari's
    /// `MINARI_DATASETS_PATH`).
    /// The dataset's folder must match its `dataset_id`, as Minari's
    /// listing requires.
    pub fn read(root: &Path, dataset_id: &str) -> Result<Self, DatasetError> {
        let data = dataset_dir(root, dataset_id)?.join(DATA_DIR);
        let ds = Self::read_data_dir(&data)?;
        if ds.id() != dataset_id {
            return Err(DatasetError::InvalidMetadata {
                path: data.join(METADATA_FILE),
                reason: format!("the dataset in the folder of {dataset_id:?} has id {:?}", ds.id()),
            });
        }
        Ok(ds)
    }

    /// Reads the dataset whose `data` folder is `data` (what
    /// `minari.MinariDataset(path)` takes).
    pub fn read_data_dir(data: &Path) -> Result<Self, DatasetError> {
        let meta_path = data.join(METADATA_FILE);
        let value: Value = read_json(&meta_path)?;
        // An unsupported format is named as such even when other keys differ.
        if let Some(format) = value.get("data_format").and_then(Value::as_str)
            && format != DATA_FORMAT
        {
            return Err(DatasetError::UnsupportedDataFormat {
                path: meta_path,
                found: format.into(),
            });
        }
        let raw: RawMetadata = serde_json::from_value(value).map_err(|source| DatasetError::BadJson {
            path: meta_path.clone(),
            what: "the file".into(),
            source,
        })?;
        let (metadata, total_episodes, total_steps) = metadata_from_raw(&meta_path, raw)?;
        let episodes = (0..total_episodes)
            .map(|id| read_episode(data, id, &metadata))
            .collect::<Result<Vec<_>, _>>()?;
        let found_steps: u64 = episodes.iter().map(|e| e.len() as u64).sum();
        if found_steps != total_steps {
            return Err(DatasetError::TotalMismatch {
                path: meta_path,
                key: "total_steps",
                metadata: total_steps,
                found: found_steps,
            });
        }
        Dataset::new(metadata, episodes)
    }

    /// Writes the dataset under `root` and returns its folder
    /// (`root/<dataset_id>`). The dataset appears complete or not at all.
    pub fn write(&self, root: &Path, options: WriteOptions) -> Result<PathBuf, DatasetError> {
        write_dataset(self, root, options, &mut |_| Ok(()))
    }
}

/// Removes a temporary folder when dropped, unless disarmed.
struct TempDir {
    path: PathBuf,
    armed: bool,
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if self.armed {
            // Best effort: nothing more can be done about a failing removal here.
            let _ = fs::remove_dir_all(&self.path);
        }
    }
}

/// A hidden sibling name for `target`, unique within this process and run.
fn sibling(target: &Path, tag: &str) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    let leaf = target
        .file_name()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    target.with_file_name(format!(".{leaf}.{tag}-{}-{nanos}-{n}", std::process::id()))
}

/// Writes `{}` into every namespace level of `id` that lacks its metadata,
/// as `minari.namespace.create_namespace` does.
fn write_namespace_metadata(root: &Path, id: &str) -> Result<(), DatasetError> {
    let mut dir = root.to_path_buf();
    let levels: Vec<&str> = id.split('/').collect();
    for level in &levels[..levels.len().saturating_sub(1)] {
        dir = dir.join(level);
        let file = dir.join(NAMESPACE_METADATA_FILE);
        if !file.exists() {
            write_file(&file, "{}")?;
        }
    }
    Ok(())
}

/// Bytes of every file below `dir`.
fn tree_size(dir: &Path) -> Result<u64, DatasetError> {
    let mut total = 0;
    for entry in fs::read_dir(dir).map_err(|e| io_error(dir, e))? {
        let entry = entry.map_err(|e| io_error(dir, e))?;
        let meta = entry.metadata().map_err(|e| io_error(&entry.path(), e))?;
        total += if meta.is_dir() {
            tree_size(&entry.path())?
        } else {
            meta.len()
        };
    }
    Ok(total)
}

/// [`Dataset::write`] with a hook called after every file written (tests
/// use it to fail mid-write).
pub(crate) fn write_dataset(
    ds: &Dataset,
    root: &Path,
    options: WriteOptions,
    after_file: &mut dyn FnMut(&Path) -> Result<(), DatasetError>,
) -> Result<PathBuf, DatasetError> {
    // Re-check what metadata_mut may have changed.
    Dataset::validate(&ds.metadata, &ds.episodes)?;
    let target = dataset_dir(root, ds.id())?;
    if target.exists() && !options.overwrite {
        return Err(DatasetError::AlreadyExists { path: target });
    }
    let parent = target.parent().unwrap_or(root).to_path_buf();
    fs::create_dir_all(&parent).map_err(|e| io_error(&parent, e))?;
    write_namespace_metadata(root, ds.id())?;

    let tmp = TempDir {
        path: sibling(&target, "tmp"),
        armed: true,
    };
    let data = tmp.path.join(DATA_DIR);
    fs::create_dir_all(&data).map_err(|e| io_error(&data, e))?;
    for ep in ds.episodes() {
        let dir = data.join(ep.id().to_string());
        fs::create_dir(&dir).map_err(|e| io_error(&dir, e))?;
        let file = dir.join(EPISODE_FILE);
        write_episode_file(&file, ep, &ds.metadata().action_space)?;
        after_file(&file)?;
        let meta = EpisodeMetadata {
            id: ep.id(),
            total_steps: ep.len() as u64,
            seed: ep.seed(),
            options: ep.options().cloned(),
            extra: ep.extra().clone(),
        };
        let meta_path = dir.join(METADATA_FILE);
        let text = pyjson::to_string(&meta).map_err(|e| serialize_error(&meta_path, e))?;
        write_file(&meta_path, &text)?;
        after_file(&meta_path)?;
    }
    // Minari's dataset_size: MB below the data folder, rounded to 0.1.
    let size = (tree_size(&data)? as f64 / 1e5).round() / 10.0;
    let meta_path = data.join(METADATA_FILE);
    let text = pyjson::to_string(&raw_from_metadata(ds, size)).map_err(|e| serialize_error(&meta_path, e))?;
    write_file(&meta_path, &text)?;
    after_file(&meta_path)?;

    if target.exists() {
        // Overwriting (checked above): move the old dataset aside first.
        let old = TempDir {
            path: sibling(&target, "old"),
            armed: true,
        };
        fs::rename(&target, &old.path).map_err(|e| io_error(&target, e))?;
        if let Err(e) = fs::rename(&tmp.path, &target) {
            // Put the old dataset back; it is not to be removed then.
            let mut old = old;
            if fs::rename(&old.path, &target).is_ok() {
                old.armed = false;
            }
            return Err(io_error(&target, e));
        }
    } else if let Err(e) = fs::rename(&tmp.path, &target) {
        // Someone else created the dataset meanwhile.
        return Err(if target.exists() {
            DatasetError::AlreadyExists { path: target }
        } else {
            io_error(&target, e)
        });
    }
    let mut tmp = tmp;
    tmp.armed = false;
    Ok(target)
}
