//! The first stage of the pipeline: demonstrations. Datasets in Minari's
//! arrow layout on disk, written and read in Rust, so that
//! `minari.load_dataset(id)` (minari 0.5.4) opens what this crate writes
//! and this crate reads what Minari writes; their collection from a policy
//! ([`collect()`]); and the table a learner reads them into
//! ([`Demonstrations`], with its minibatch sampler [`BatchSampler`]).
//!
//! # Layout
//!
//! A dataset with id `namespace/name-vN` lives under a root folder (Minari's
//! `MINARI_DATASETS_PATH`) as
//!
//! ```text
//! <root>/<namespace>/namespace_metadata.json   {} (one per namespace level, as Minari creates them)
//! <root>/<dataset_id>/data/metadata.json       the dataset's metadata
//! <root>/<dataset_id>/data/<i>/part-0.arrow    episode i: an Arrow IPC file, one record batch
//! <root>/<dataset_id>/data/<i>/metadata.json   {"id": i, "total_steps": N, "seed": s, ...}
//! ```
//!
//! Episode folders are named by the bare episode index (`0`, `1`, ...), the
//! partition folders `pyarrow.dataset.write_dataset(partitioning=["episode_id"])`
//! makes; pyarrow names the file in each `part-0.arrow`, and Minari reads
//! any file in the folder not starting with `_` or `.` other than
//! `metadata.json`.
//!
//! The Arrow file of an episode of `N` steps has `N + 1` rows in every
//! column: `observations` (`fixed_size_list<float>[obs_dim]`, the reset
//! observation and one per step), `actions` (`int64` for `Discrete`,
//! `fixed_size_list<float>[dim]` for `Box`), `rewards` (`double`),
//! `terminations` and `truncations` (`bool`); all but `observations` end with
//! one zero/false padding row, which Minari drops on reading.
//!
//! The dataset's `metadata.json` holds the keys Minari writes:
//! `total_episodes`, `total_steps`, `data_format` (`"arrow"`),
//! `jpeg_encoding`, `observation_space` and `action_space` (JSON strings, see
//! [`space`]), `env_spec` (a JSON string, see [`env_spec`]), `dataset_size`
//! (MB), `dataset_id`, `minari_version`, and the optional `code_permalink`,
//! `author`, `author_email` (lists), `algorithm_name`, `description`,
//! `eval_env_spec`, `ref_min_score`, `ref_max_score`,
//! `num_episodes_average_score`, `requirements`, `combined_datasets`. Other
//! keys are kept in [`DatasetMetadata::extra`]. The JSON is laid out as
//! Python's `json` writes it, `Infinity` tokens included.
//!
//! # Writing and reading
//!
//! [`Dataset::write`] builds the whole dataset in a hidden temporary folder
//! beside the target (`.<name>.tmp-...`, which Minari's listing skips) and
//! renames it into place, so a failed write leaves no dataset behind; it
//! refuses to replace an existing dataset unless [`WriteOptions::overwrite`]
//! is set. [`Dataset::read`] validates everything against the metadata and
//! the spaces and reports problems as a [`DatasetError`].
//!
//! [`collect()`] rolls out a policy on the true state once and writes the same
//! trajectories for several environment indices of the spurious injection.
//!
//! ```
//! use ibc_agent::dataset::{collect, CollectConfig, Dataset, PolicyAction, WriteOptions};
//! use ibc_agent::envs::Task;
//!
//! let root = std::env::temp_dir().join(format!("ibc-dataset-doc-{}", std::process::id()));
//! let mut config = CollectConfig::new(Task::CartPole, "expert", 3);
//! config.env_indices = vec![0, 1];
//! // A policy acting on the true state s (pole angle and angular velocity).
//! let mut policy = |s: &[f32]| PolicyAction::Discrete(i64::from(s[2] + 0.5 * s[3] > 0.0));
//! for ds in collect(&config, &mut policy)? {
//!     ds.write(&root, WriteOptions::default())?;
//! }
//! let ds = Dataset::read(&root, "ibc_gym/cartpole/expert-e1-v0")?;
//! assert_eq!(ds.total_episodes(), 3);
//! assert_eq!(ds.obs_dim(), 8);
//! # std::fs::remove_dir_all(&root)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod arrow_file;
pub mod collect;
mod demonstrations;
pub mod env_spec;
mod error;
mod pyjson;
pub mod space;
mod store;
#[cfg(test)]
mod tests;

use ibc_envs::{Action, BoxSpace, Space};
use serde_json::{Map, Value};

pub use collect::{
    CollectConfig, DEMOS_KEY, DemoMode, PolicyAction, collect, dataset_for_env, dataset_id, rollout, stored_demo_mode,
};
pub use demonstrations::{BatchSampler, Demonstrations, DeviceTable, LearnError, MAX_BATCH_SIZE, shuffle, stream};
pub use env_spec::GymEnvSpec;
pub use error::DatasetError;
pub use store::{WriteOptions, dataset_dir, validate_dataset_id};

/// The Minari version whose layout this module writes.
pub const MINARI_VERSION: &str = "0.5.4";

/// The only `data_format` supported.
pub const DATA_FORMAT: &str = "arrow";

/// The actions of an episode, one per step.
#[derive(Debug, Clone, PartialEq)]
pub enum Actions {
    /// Elements of a `Discrete` space.
    Discrete(Vec<i64>),
    /// Elements of a `Box` space, row-major (`len() x dim`).
    Continuous {
        /// Elements per action.
        dim: usize,
        /// The actions, row-major.
        values: Vec<f32>,
    },
}

impl Actions {
    /// Empty actions of the kind an action space calls for.
    pub fn for_space(space: &Space) -> Self {
        match space {
            Space::Discrete(_) => Actions::Discrete(Vec::new()),
            Space::Box(b) => Actions::Continuous {
                dim: b.dim(),
                values: Vec::new(),
            },
        }
    }

    /// The number of actions.
    pub fn len(&self) -> usize {
        match self {
            Actions::Discrete(a) => a.len(),
            Actions::Continuous { dim, values } => values.len().checked_div(*dim).unwrap_or(0),
        }
    }

    /// Whether there are no actions.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The action of step `t`.
    pub fn get(&self, t: usize) -> Option<Action<'_>> {
        match self {
            Actions::Discrete(a) => a.get(t).copied().map(Action::Discrete),
            Actions::Continuous { dim, values } => values.get(t * dim..(t + 1) * dim).map(Action::Continuous),
        }
    }

    /// Appends an action; fails when its kind or width does not match.
    pub fn push(&mut self, action: Action<'_>) -> Result<(), DatasetError> {
        match (self, action) {
            (Actions::Discrete(a), Action::Discrete(x)) => a.push(x),
            (Actions::Continuous { dim, values }, Action::Continuous(x)) if x.len() == *dim => {
                values.extend_from_slice(x)
            }
            (actions, action) => {
                return Err(DatasetError::InvalidDataset(format!(
                    "action {action} does not fit {}",
                    match actions {
                        Actions::Discrete(_) => "discrete actions".to_string(),
                        Actions::Continuous { dim, .. } => format!("continuous actions of {dim} elements"),
                    }
                )));
            }
        }
        Ok(())
    }

    /// Whether every action is an element of `space`.
    fn check(&self, space: &Space) -> Result<(), DatasetError> {
        let bad =
            |t: usize, a: String| DatasetError::InvalidDataset(format!("action {a} at step {t} is not in {space}"));
        match (self, space) {
            (Actions::Discrete(a), Space::Discrete(d)) => match a.iter().position(|&x| !d.contains(x)) {
                Some(t) => Err(bad(t, a[t].to_string())),
                None => Ok(()),
            },
            (Actions::Continuous { dim, values }, Space::Box(b)) if *dim == b.dim() && *dim > 0 => {
                match values.chunks(*dim).position(|x| !b.contains(x)) {
                    Some(t) => Err(bad(t, format!("{:?}", &values[t * dim..(t + 1) * dim]))),
                    None => Ok(()),
                }
            }
            _ => Err(DatasetError::InvalidDataset(format!(
                "the actions do not match the action space {space}"
            ))),
        }
    }
}

/// One episode: `N` steps, `N + 1` observations.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    id: u64,
    seed: Option<u64>,
    obs_dim: usize,
    observations: Vec<f32>,
    actions: Actions,
    rewards: Vec<f64>,
    terminations: Vec<bool>,
    truncations: Vec<bool>,
    options: Option<Value>,
    extra: Map<String, Value>,
}

impl Episode {
    /// An episode of `rewards.len()` steps. `observations` is row-major,
    /// `(N + 1) x obs_dim`; `actions`, `terminations` and `truncations`
    /// have `N` entries.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        id: u64,
        seed: Option<u64>,
        obs_dim: usize,
        observations: Vec<f32>,
        actions: Actions,
        rewards: Vec<f64>,
        terminations: Vec<bool>,
        truncations: Vec<bool>,
    ) -> Result<Self, DatasetError> {
        let n = rewards.len();
        let bad = |what: &str, found: usize, expected: usize| {
            Err(DatasetError::InvalidDataset(format!(
                "episode {id}: {what} has {found} entries, expected {expected}"
            )))
        };
        if obs_dim == 0 {
            return Err(DatasetError::InvalidDataset(format!("episode {id}: obs_dim is 0")));
        }
        if observations.len() != (n + 1) * obs_dim {
            return bad("observations", observations.len(), (n + 1) * obs_dim);
        }
        if actions.len() != n {
            return bad("actions", actions.len(), n);
        }
        if let Actions::Continuous { dim, values } = &actions
            && (*dim == 0 || values.len() % dim != 0)
        {
            return bad("continuous actions", values.len(), n * dim);
        }
        if terminations.len() != n {
            return bad("terminations", terminations.len(), n);
        }
        if truncations.len() != n {
            return bad("truncations", truncations.len(), n);
        }
        Ok(Self {
            id,
            seed,
            obs_dim,
            observations,
            actions,
            rewards,
            terminations,
            truncations,
            options: None,
            extra: Map::new(),
        })
    }

    /// Sets the reset `options` and other keys of the episode's
    /// `metadata.json` (e.g. the reward statistics Minari's
    /// `DataCollector` adds).
    pub fn with_metadata(mut self, options: Option<Value>, extra: Map<String, Value>) -> Self {
        self.options = options;
        self.extra = extra;
        self
    }

    /// The episode index (its folder name).
    pub fn id(&self) -> u64 {
        self.id
    }
    /// The seed of the episode's reset, if it was seeded.
    pub fn seed(&self) -> Option<u64> {
        self.seed
    }
    /// The number of steps `N`.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }
    /// Whether the episode has no steps.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }
    /// Elements per observation.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    /// All `N + 1` observations, row-major.
    pub fn observations(&self) -> &[f32] {
        &self.observations
    }
    /// Observation `t` (`0..=N`; 0 is the reset observation).
    pub fn observation(&self, t: usize) -> Option<&[f32]> {
        self.observations.get(t * self.obs_dim..(t + 1) * self.obs_dim)
    }
    /// The `N` actions.
    pub fn actions(&self) -> &Actions {
        &self.actions
    }
    /// The `N` rewards.
    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }
    /// The `N` termination flags.
    pub fn terminations(&self) -> &[bool] {
        &self.terminations
    }
    /// The `N` truncation flags.
    pub fn truncations(&self) -> &[bool] {
        &self.truncations
    }
    /// The undiscounted return.
    pub fn total_reward(&self) -> f64 {
        self.rewards.iter().sum()
    }
    /// The reset options recorded in the episode's metadata.
    pub fn options(&self) -> Option<&Value> {
        self.options.as_ref()
    }
    /// Other keys of the episode's metadata.
    pub fn extra(&self) -> &Map<String, Value> {
        &self.extra
    }
}

/// Descriptive metadata keys, all optional (Minari warns when the first five
/// are missing).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DatasetInfo {
    /// `author`: the authors' names.
    pub author: Option<Vec<String>>,
    /// `author_email`: the authors' contacts.
    pub author_email: Option<Vec<String>>,
    /// `code_permalink`: a link to the code that made the data.
    pub code_permalink: Option<String>,
    /// `algorithm_name`: the policy that made the data.
    pub algorithm_name: Option<String>,
    /// `description`.
    pub description: Option<String>,
    /// `requirements`: pip requirements to recover the environment.
    pub requirements: Option<Vec<String>>,
    /// `ref_min_score`: a random policy's average return.
    pub ref_min_score: Option<f64>,
    /// `ref_max_score`: an expert's average return.
    pub ref_max_score: Option<f64>,
    /// `num_episodes_average_score`: episodes behind the reference scores.
    pub num_episodes_average_score: Option<u64>,
}

/// A dataset's `metadata.json`, less the totals (which [`Dataset`] derives
/// from its episodes).
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetMetadata {
    /// `dataset_id`: `(namespace/)name-vN`.
    pub dataset_id: String,
    /// `minari_version`: the Minari version the layout follows.
    pub minari_version: String,
    /// `observation_space`.
    pub observation_space: BoxSpace,
    /// `action_space`.
    pub action_space: Space,
    /// `env_spec`: what `recover_environment()` makes.
    pub env_spec: Option<GymEnvSpec>,
    /// `eval_env_spec`: the environment meant for evaluation, if another.
    pub eval_env_spec: Option<GymEnvSpec>,
    /// `jpeg_encoding` (Minari's default `true`; it only concerns image spaces).
    pub jpeg_encoding: bool,
    /// `dataset_size` in MB as read (recomputed on writing).
    pub dataset_size: Option<f64>,
    /// `combined_datasets`: ids this dataset was combined from.
    pub combined_datasets: Option<Vec<String>>,
    /// The descriptive keys.
    pub info: DatasetInfo,
    /// Every other key, kept as is.
    pub extra: Map<String, Value>,
}

impl DatasetMetadata {
    /// Metadata with the given id and spaces and nothing else.
    pub fn new(dataset_id: impl Into<String>, observation_space: BoxSpace, action_space: Space) -> Self {
        Self {
            dataset_id: dataset_id.into(),
            minari_version: MINARI_VERSION.into(),
            observation_space,
            action_space,
            env_spec: None,
            eval_env_spec: None,
            jpeg_encoding: true,
            dataset_size: None,
            combined_datasets: None,
            info: DatasetInfo::default(),
            extra: Map::new(),
        }
    }
}

/// A dataset in memory: its metadata and its episodes `0..n`.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    metadata: DatasetMetadata,
    episodes: Vec<Episode>,
}

impl Dataset {
    /// A dataset; checks the id, that episode `i` has id `i`, and every
    /// episode against the spaces (observation width, action kind and
    /// membership).
    pub fn new(metadata: DatasetMetadata, episodes: Vec<Episode>) -> Result<Self, DatasetError> {
        Self::validate(&metadata, &episodes)?;
        Ok(Self { metadata, episodes })
    }

    fn validate(metadata: &DatasetMetadata, episodes: &[Episode]) -> Result<(), DatasetError> {
        validate_dataset_id(&metadata.dataset_id)?;
        let dim = metadata.observation_space.dim();
        for (i, ep) in episodes.iter().enumerate() {
            if ep.id != i as u64 {
                return Err(DatasetError::InvalidDataset(format!(
                    "episode {i} has id {} (ids must be 0..n in order)",
                    ep.id
                )));
            }
            if ep.obs_dim != dim {
                return Err(DatasetError::InvalidDataset(format!(
                    "episode {i} has {} elements per observation, the observation space {dim}",
                    ep.obs_dim
                )));
            }
            ep.actions.check(&metadata.action_space)?;
        }
        Ok(())
    }

    /// The metadata.
    pub fn metadata(&self) -> &DatasetMetadata {
        &self.metadata
    }
    /// Mutable metadata (id and spaces are checked again on writing).
    pub fn metadata_mut(&mut self) -> &mut DatasetMetadata {
        &mut self.metadata
    }
    /// The dataset id.
    pub fn id(&self) -> &str {
        &self.metadata.dataset_id
    }
    /// The episodes.
    pub fn episodes(&self) -> &[Episode] {
        &self.episodes
    }
    /// Episode `i`.
    pub fn episode(&self, i: usize) -> Option<&Episode> {
        self.episodes.get(i)
    }
    /// Takes the episodes out.
    pub fn into_episodes(self) -> Vec<Episode> {
        self.episodes
    }
    /// `total_episodes`.
    pub fn total_episodes(&self) -> u64 {
        self.episodes.len() as u64
    }
    /// `total_steps`: the sum of the episodes' steps.
    pub fn total_steps(&self) -> u64 {
        self.episodes.iter().map(|e| e.len() as u64).sum()
    }
    /// Elements per observation.
    pub fn obs_dim(&self) -> usize {
        self.metadata.observation_space.dim()
    }
}
