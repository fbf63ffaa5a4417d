//! Collecting demonstrations: roll a policy out on the true state, then
//! write the trajectories for every requested environment of the spurious
//! injection. In [`DemoMode::Shared`] (the default) the policy is rolled
//! out once and every environment gets the same trajectories (only the
//! spurious dims differ between them); in [`DemoMode::Distinct`] each
//! environment gets its own episodes ([`DemoMode::first_seed`]).
//!
//! Shared: episode `i` is reset with seed `base_seed + i` on the plain task
//! with its time limit; distinct: the environment at position `p` of the
//! list resets its episode `i` with seed `base_seed + p * episodes + i`.
//! For environment `e`, the observation of every step is the injection of
//! the true state with the noise generator
//! [`SpuriousInjection::noise_rng`] of that seed, drawn in step order —
//! exactly what the [`ibc_envs::Spurious`] wrapper of environment `e`
//! observes when it is reset with the same seed and stepped with the same
//! actions. With copycat, the previous-action dims come from the recorded
//! actions the same way ([`SpuriousInjection::record_action`]): `fill` in
//! the first row, then each step's action as the task applied it.

use std::fmt;
use std::str::FromStr;

use ibc_envs::{Action, EnvSpec, ResetOptions, Seed, SpuriousInjection, Task, make};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::env_spec::task_name;
use super::{Actions, Dataset, DatasetError, DatasetInfo, DatasetMetadata, Episode, GymEnvSpec, validate_dataset_id};

/// The metadata key under which a collected dataset stores its injection
/// (mixing matrix, noise, previous-action dims, indicator) as JSON.
pub const INJECTION_KEY: &str = "ibc_injection";

/// The metadata key under which a dataset collected in
/// [`DemoMode::Distinct`] stores its mode and seeds as JSON:
/// `{"mode": "distinct", "position": p, "first_seed": s, "episodes": n}`
/// (episode `i` reset with seed `s + i`, as each episode's `seed` also
/// says). Shared datasets do not have it (absent = shared).
pub const DEMOS_KEY: &str = "ibc_demos";

/// Which expert episodes the training environments get.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DemoMode {
    /// One rollout for all: episode `i` of every environment is reset with
    /// seed `base_seed + i`; the true dims, actions and rewards are the same
    /// row for row, only the spurious dims differ.
    #[default]
    Shared,
    /// Each environment its own episodes: the environment at position `p`
    /// (0, 1, ...) of the environment list resets its episode `i` with seed
    /// `base_seed + p * episodes + i` — position 0 is shared's seeds, and the
    /// environments' seeds never overlap (together `base_seed ..
    /// base_seed + k * episodes` for k environments).
    Distinct,
}

impl DemoMode {
    /// Both modes.
    pub const ALL: [DemoMode; 2] = [DemoMode::Shared, DemoMode::Distinct];

    /// The name on the command line and in files: `shared` or `distinct`.
    pub fn name(self) -> &'static str {
        match self {
            DemoMode::Shared => "shared",
            DemoMode::Distinct => "distinct",
        }
    }

    /// The reset seed of episode 0 of the environment at `position` of the
    /// list: `base_seed` (shared), `base_seed + position * episodes`
    /// (distinct).
    pub fn first_seed(self, base_seed: u64, episodes: usize, position: usize) -> Result<u64, DatasetError> {
        match self {
            DemoMode::Shared => Ok(base_seed),
            DemoMode::Distinct => (position as u64)
                .checked_mul(episodes as u64)
                .and_then(|o| o.checked_add(base_seed))
                .ok_or_else(|| {
                    DatasetError::InvalidDataset(format!("seed {base_seed} + {position} * {episodes} overflows"))
                }),
        }
    }
}

impl fmt::Display for DemoMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for DemoMode {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        DemoMode::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("unknown demonstration mode {s:?} (shared or distinct)"))
    }
}

/// An action a policy returns: an owned [`Action`].
#[derive(Debug, Clone, PartialEq)]
pub enum PolicyAction {
    /// An element of a `Discrete` space.
    Discrete(i64),
    /// An element of a `Box` space.
    Continuous(Vec<f32>),
}

impl PolicyAction {
    /// The action to step an environment with.
    pub fn as_action(&self) -> Action<'_> {
        match self {
            PolicyAction::Discrete(a) => Action::Discrete(*a),
            PolicyAction::Continuous(a) => Action::Continuous(a),
        }
    }
}

impl From<i64> for PolicyAction {
    fn from(a: i64) -> Self {
        PolicyAction::Discrete(a)
    }
}

impl From<Vec<f32>> for PolicyAction {
    fn from(a: Vec<f32>) -> Self {
        PolicyAction::Continuous(a)
    }
}

/// `spec` as the plain task (no injection).
fn plain(spec: &EnvSpec) -> EnvSpec {
    EnvSpec {
        env_index: None,
        ..spec.clone()
    }
}

/// Rolls `policy` out for `episodes` episodes on the plain task of `spec`
/// (its arguments and time limit; `env_index` is ignored), episode `i`
/// reset with seed `base_seed + i`. The policy sees the true state; the
/// episodes' observations are the true states.
pub fn rollout(
    spec: &EnvSpec,
    policy: &mut dyn FnMut(&[f32]) -> PolicyAction,
    episodes: usize,
    base_seed: u64,
) -> Result<Vec<Episode>, DatasetError> {
    let spec = plain(spec);
    if spec.time_limit() == 0 {
        return Err(DatasetError::InvalidDataset(
            "collection needs a time limit (max_episode_steps = 0 disables it)".into(),
        ));
    }
    let mut env = make(&spec)?;
    let dim = env.observation_space().dim();
    let options = ResetOptions::default();
    let mut out = Vec::new(); // grows: `episodes` comes from the user
    for i in 0..episodes {
        let seed = base_seed
            .checked_add(i as u64)
            .ok_or_else(|| DatasetError::InvalidDataset(format!("seed {base_seed} + {i} overflows")))?;
        let mut states = env.reset(Some(seed), &options)?.0.to_vec();
        let mut actions = Actions::for_space(env.action_space());
        let (mut rewards, mut terminations, mut truncations) = (Vec::new(), Vec::new(), Vec::new());
        loop {
            let action = policy(&states[states.len() - dim..]);
            actions.push(action.as_action())?;
            let step = env.step(action.as_action())?;
            states.extend_from_slice(step.obs);
            rewards.push(step.reward);
            terminations.push(step.terminated);
            truncations.push(step.truncated);
            if step.terminated || step.truncated {
                break;
            }
        }
        out.push(Episode::new(
            i as u64,
            Some(seed),
            dim,
            states,
            actions,
            rewards,
            terminations,
            truncations,
        )?);
    }
    Ok(out)
}

/// The dataset id of a collection: `ibc_gym/<task>/<name>-e<e>-v<version>`
/// with the task's name in lower case, e.g. `ibc_gym/cartpole/expert-e0-v0`.
pub fn dataset_id(task: Task, name: &str, env_index: u32, version: u32) -> String {
    format!(
        "ibc_gym/{}/{name}-e{env_index}-v{version}",
        task_name(task).to_ascii_lowercase()
    )
}

/// The dataset of environment `env_index` of `spec` made from the raw
/// episodes of [`rollout`] on the same `spec` (observations = true states).
pub fn dataset_for_env(
    spec: &EnvSpec,
    env_index: u32,
    dataset_id: &str,
    raw: &[Episode],
    info: &DatasetInfo,
) -> Result<Dataset, DatasetError> {
    let base = make(&plain(spec))?;
    let base_space = base.observation_space();
    let injection = SpuriousInjection::with_action_space(
        base.id(),
        base_space.dim(),
        base.action_space(),
        env_index,
        &spec.spurious,
    )?;
    let dim = injection.obs_dim();
    let mut episodes = Vec::with_capacity(raw.len());
    for (i, ep) in raw.iter().enumerate() {
        let seed = ep
            .seed()
            .ok_or_else(|| DatasetError::InvalidDataset(format!("raw episode {i} has no seed")))?;
        if ep.obs_dim() != base_space.dim() {
            return Err(DatasetError::InvalidDataset(format!(
                "raw episode {i} has {} state dims, the task {}",
                ep.obs_dim(),
                base_space.dim()
            )));
        }
        let mut noise = SpuriousInjection::noise_rng(&Seed::from(seed));
        let mut prev = injection.initial_prev();
        let mut observations = vec![0.0; (ep.len() + 1) * dim];
        let rows = ep.observations().chunks(ep.obs_dim()).zip(observations.chunks_mut(dim));
        for (t, (s, x)) in rows.enumerate() {
            if t > 0 {
                let action = ep.actions().get(t - 1).ok_or_else(|| {
                    DatasetError::InvalidDataset(format!("raw episode {i} has no action for step {}", t - 1))
                })?;
                injection.record_action(action, &mut prev);
            }
            injection.inject_with_prev(s, &prev, &mut noise, x);
        }
        episodes.push(Episode::new(
            i as u64,
            Some(seed),
            dim,
            observations,
            ep.actions().clone(),
            ep.rewards().to_vec(),
            ep.terminations().to_vec(),
            ep.truncations().to_vec(),
        )?);
    }
    let mut metadata = DatasetMetadata::new(
        dataset_id,
        injection.observation_space(base_space),
        base.action_space().clone(),
    );
    metadata.env_spec = Some(GymEnvSpec::from_env_spec(&spec.clone().with_env_index(env_index))?);
    metadata.info = info.clone();
    let injection_json = serde_json::to_value(&injection)
        .map_err(|e| DatasetError::InvalidDataset(format!("the injection does not serialize: {e}")))?;
    metadata.extra.insert(INJECTION_KEY.into(), injection_json);
    Dataset::new(metadata, episodes)
}

/// What to collect.
#[derive(Debug, Clone, PartialEq)]
pub struct CollectConfig {
    /// The task, its arguments, the injection scheme and the time limit
    /// (`env_index` is ignored: see `env_indices`).
    pub env: EnvSpec,
    /// Number of episodes.
    pub episodes: usize,
    /// Episode `i` is reset with seed `base_seed + i` (distinct: see
    /// [`DemoMode::first_seed`]).
    pub base_seed: u64,
    /// Shared or distinct episodes per environment.
    pub demos: DemoMode,
    /// One dataset per environment index.
    pub env_indices: Vec<u32>,
    /// The dataset name (`expert`, `random`, ...).
    pub name: String,
    /// The dataset version.
    pub version: u32,
    /// Descriptive metadata of every dataset.
    pub info: DatasetInfo,
}

impl CollectConfig {
    /// `episodes` episodes of `task` with defaults: seeds from 0, the two
    /// training environments, version 0.
    pub fn new(task: Task, name: impl Into<String>, episodes: usize) -> Self {
        Self {
            env: EnvSpec::new(task),
            episodes,
            base_seed: 0,
            demos: DemoMode::Shared,
            env_indices: vec![0, 1],
            name: name.into(),
            version: 0,
            info: DatasetInfo::default(),
        }
    }

    /// The dataset id of environment `env_index`.
    pub fn dataset_id(&self, env_index: u32) -> String {
        dataset_id(self.env.task, &self.name, env_index, self.version)
    }
}

/// Rolls `policy` out ([`rollout`]: once when shared, once per environment
/// from its [`DemoMode::first_seed`] when distinct) and returns one dataset
/// per environment index of `config`, in that order. Ids and injections are
/// checked before any episode runs. Distinct datasets record their mode and
/// seeds under [`DEMOS_KEY`].
pub fn collect(
    config: &CollectConfig,
    policy: &mut dyn FnMut(&[f32]) -> PolicyAction,
) -> Result<Vec<Dataset>, DatasetError> {
    for &e in &config.env_indices {
        validate_dataset_id(&config.dataset_id(e))?;
        config.env.clone().with_env_index(e).injection()?;
    }
    match config.demos {
        DemoMode::Shared => {
            let raw = rollout(&config.env, policy, config.episodes, config.base_seed)?;
            config
                .env_indices
                .iter()
                .map(|&e| dataset_for_env(&config.env, e, &config.dataset_id(e), &raw, &config.info))
                .collect()
        }
        DemoMode::Distinct => {
            let firsts = (0..config.env_indices.len())
                .map(|p| config.demos.first_seed(config.base_seed, config.episodes, p))
                .collect::<Result<Vec<_>, _>>()?;
            let mut out = Vec::with_capacity(firsts.len());
            for (p, (&e, &first)) in config.env_indices.iter().zip(&firsts).enumerate() {
                let raw = rollout(&config.env, policy, config.episodes, first)?;
                let mut ds = dataset_for_env(&config.env, e, &config.dataset_id(e), &raw, &config.info)?;
                let record = serde_json::json!({
                    "mode": config.demos,
                    "position": p,
                    "first_seed": first,
                    "episodes": config.episodes,
                });
                ds.metadata_mut().extra.insert(DEMOS_KEY.into(), record);
                out.push(ds);
            }
            Ok(out)
        }
    }
}

/// The demonstration mode a dataset records ([`DEMOS_KEY`]; absent:
/// shared).
pub fn stored_demo_mode(dataset: &Dataset) -> Result<DemoMode, serde_json::Error> {
    match dataset.metadata().extra.get(DEMOS_KEY).and_then(|v| v.get("mode")) {
        Some(mode) => serde_json::from_value(mode.clone()),
        None => Ok(DemoMode::Shared),
    }
}

/// The injection a collected dataset stores, if any.
pub fn stored_injection(dataset: &Dataset) -> Option<Result<SpuriousInjection, serde_json::Error>> {
    dataset
        .metadata()
        .extra
        .get(INJECTION_KEY)
        .map(|v: &Value| serde_json::from_value(v.clone()))
}
