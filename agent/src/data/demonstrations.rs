//! Demonstrations as the learners see them: one contiguous table with
//! environment labels, its seeded minibatches, its rows on a device and the
//! seed streams.
//!
//! Data: a learner gets `N` trajectories of every training environment. By
//! default the environments share the raw trajectories (only the spurious
//! dims differ; with [`super::DemoMode::Distinct`] each has its own;
//! `docs/datasets.md`); either way `N` trajectories per environment means
//! the first `N` episodes of each environment's dataset. A step contributes its
//! observation `x_t` and action `a_t`; the final observation of an episode
//! has no action and is left out.

use burn::tensor::{Device, Int, Tensor, TensorData};
use ibc_envs::{Pcg64, SeedSequence, Space};
use thiserror::Error;

use super::collect::stored_injection;
use super::{Actions, Dataset, DatasetError, Episode};
use crate::nn::NnError;

/// The largest minibatch a learner accepts: a guard against a mistyped
/// value exhausting memory (a batch holds `batch_size` rows of every input).
pub const MAX_BATCH_SIZE: usize = 1 << 20;

/// Errors of preparing data for, or running, an offline learner.
#[derive(Debug, Error)]
pub enum LearnError {
    /// The demonstrations cannot be used as given.
    #[error("invalid demonstrations: {0}")]
    Data(String),
    /// A hyperparameter is out of range.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// Building or reading a network failed.
    #[error(transparent)]
    Network(#[from] NnError),
    /// Evaluating a policy in an environment failed.
    #[error(transparent)]
    Env(#[from] ibc_envs::EnvError),
    /// A dataset could not be read.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The progress sink asked the learner to stop
    /// ([`crate::progress::Progress::interrupted`]).
    #[error("training was interrupted")]
    Interrupted,
}

impl LearnError {
    /// [`LearnError::Interrupted`] if `progress` asks to stop, to be called
    /// once per update with `?`.
    pub fn check_interrupted(progress: &dyn crate::progress::Progress) -> Result<(), LearnError> {
        if progress.interrupted() {
            Err(LearnError::Interrupted)
        } else {
            Ok(())
        }
    }
}

/// Demonstrations as one table: row `i` is an observation, the expert's
/// action and the environment it was recorded in.
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstrations {
    dim: usize,
    n_actions: usize,
    obs: Vec<f32>,
    actions: Vec<i64>,
    envs: Vec<u32>,
    env_indices: Vec<u32>,
    trajectories: usize,
    /// The trajectory of every row, numbered across the table (`None` for
    /// tables built from parts without them).
    trajectory_ids: Option<Vec<u32>>,
}

/// The environment a dataset is from: the index of its stored injection
/// (the plain task, without one: 0).
fn env_of(ds: &Dataset) -> Result<u32, LearnError> {
    Ok(match stored_injection(ds) {
        Some(inj) => {
            inj.map_err(|err| LearnError::Data(format!("{}: unreadable injection: {err}", ds.id())))?
                .env_index
        }
        None => 0,
    })
}

/// The rows of an episode: every observation with an action (the final
/// one has none) and the actions, which must be discrete, the
/// observations finite.
fn steps_of<'e>(ds: &Dataset, ep: &'e Episode, dim: usize) -> Result<(&'e [f32], &'e [i64]), LearnError> {
    let Actions::Discrete(actions) = ep.actions() else {
        return Err(LearnError::Data(format!(
            "{}: episode {} has continuous actions",
            ds.id(),
            ep.id()
        )));
    };
    let obs = &ep.observations()[..actions.len() * dim];
    if let Some(i) = obs.iter().position(|v| !v.is_finite()) {
        return Err(LearnError::Data(format!(
            "{}: episode {}, step {}: observation dim {} is {}",
            ds.id(),
            ep.id(),
            i / dim.max(1),
            i % dim.max(1),
            obs[i]
        )));
    }
    Ok((obs, actions.as_slice()))
}

impl Demonstrations {
    /// The first `trajectories` episodes of every dataset (all of them when
    /// `None`), one dataset per environment. The environment of a dataset
    /// is the index of its stored injection; a dataset without one (the
    /// plain task) is environment 0. The datasets must agree on the
    /// observation width and the (discrete) action space, and hold distinct
    /// environments with enough episodes.
    pub fn from_datasets(datasets: &[&Dataset], trajectories: Option<usize>) -> Result<Self, LearnError> {
        let first = datasets
            .first()
            .ok_or_else(|| LearnError::Data("no datasets given".into()))?;
        let n_actions = match &first.metadata().action_space {
            Space::Discrete(d) if d.start == 0 => d.n as usize,
            other => {
                return Err(LearnError::Data(format!(
                    "the learners need a Discrete action space starting at 0, {} has {other}",
                    first.id()
                )));
            }
        };
        let dim = first.obs_dim();
        let take = trajectories.unwrap_or(usize::MAX);
        if take == 0 {
            return Err(LearnError::Data(
                "at least one trajectory per environment is needed".into(),
            ));
        }
        let mut out = Self {
            dim,
            n_actions,
            obs: Vec::new(),
            actions: Vec::new(),
            envs: Vec::new(),
            env_indices: Vec::new(),
            trajectories: 0,
            trajectory_ids: Some(Vec::new()),
        };
        let mut per_env = usize::MAX;
        let mut trajectory = 0u32;
        for ds in datasets {
            if ds.metadata().action_space != first.metadata().action_space || ds.obs_dim() != dim {
                return Err(LearnError::Data(format!(
                    "{} and {} have different observation or action spaces",
                    first.id(),
                    ds.id()
                )));
            }
            let e = env_of(ds)?;
            if out.env_indices.contains(&e) {
                return Err(LearnError::Data(format!(
                    "two datasets are from environment {e} ({} is the second)",
                    ds.id()
                )));
            }
            let available = ds.episodes().len();
            if trajectories.is_some() && available < take {
                return Err(LearnError::Data(format!(
                    "{} has {available} episodes, {take} asked for",
                    ds.id()
                )));
            }
            out.env_indices.push(e);
            let used = available.min(take);
            per_env = per_env.min(used);
            for ep in &ds.episodes()[..used] {
                let (obs, actions) = steps_of(ds, ep, dim)?;
                out.obs.extend_from_slice(obs);
                out.actions.extend_from_slice(actions);
                out.envs.extend(std::iter::repeat_n(e, actions.len()));
                if let Some(ids) = &mut out.trajectory_ids {
                    ids.extend(std::iter::repeat_n(trajectory, actions.len()));
                }
                trajectory += 1;
            }
        }
        if out.actions.is_empty() {
            return Err(LearnError::Data("the datasets hold no steps".into()));
        }
        out.trajectories = per_env;
        Ok(out)
    }

    /// A table from raw parts (for synthetic data and tests): `obs` is
    /// row-major `actions.len() x dim`.
    pub fn from_parts(
        dim: usize,
        n_actions: usize,
        obs: Vec<f32>,
        actions: Vec<i64>,
        envs: Vec<u32>,
    ) -> Result<Self, LearnError> {
        if dim == 0 || n_actions == 0 || actions.is_empty() {
            return Err(LearnError::Data("empty demonstrations".into()));
        }
        if obs.len() != actions.len() * dim || envs.len() != actions.len() {
            return Err(LearnError::Data(format!(
                "{} observations of width {dim}, {} actions and {} labels do not line up",
                obs.len(),
                actions.len(),
                envs.len()
            )));
        }
        if let Some(a) = actions.iter().find(|&&a| a < 0 || a as usize >= n_actions) {
            return Err(LearnError::Data(format!("action {a} is not in 0..{n_actions}")));
        }
        if !obs.iter().all(|v| v.is_finite()) {
            return Err(LearnError::Data("non-finite observation".into()));
        }
        let mut env_indices = envs.clone();
        env_indices.sort_unstable();
        env_indices.dedup();
        Ok(Self {
            dim,
            n_actions,
            obs,
            actions,
            envs,
            env_indices,
            trajectories: 0,
            trajectory_ids: None,
        })
    }

    /// The same table with the trajectory of every row (any numbering;
    /// rows of one trajectory share an id, which no other environment's
    /// rows use).
    pub fn with_trajectory_ids(mut self, ids: Vec<u32>) -> Result<Self, LearnError> {
        if ids.len() != self.len() {
            return Err(LearnError::Data(format!(
                "{} trajectory ids for {} rows",
                ids.len(),
                self.len()
            )));
        }
        let mut env_of = std::collections::HashMap::new();
        for (&id, &e) in ids.iter().zip(&self.envs) {
            if *env_of.entry(id).or_insert(e) != e {
                return Err(LearnError::Data(format!(
                    "trajectory {id} has rows in environments {} and {e}",
                    env_of[&id]
                )));
            }
        }
        self.trajectory_ids = Some(ids);
        Ok(self)
    }

    /// The trajectory of every row, when known (tables read from
    /// datasets; [`Demonstrations::with_trajectory_ids`]).
    pub fn trajectory_ids(&self) -> Option<&[u32]> {
        self.trajectory_ids.as_deref()
    }

    /// Number of steps.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether there are no steps (never true for a built table).
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Observation width.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of discrete actions.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// Observations, row-major.
    pub fn observations(&self) -> &[f32] {
        &self.obs
    }

    /// Observation of row `i`.
    pub fn observation(&self, i: usize) -> &[f32] {
        &self.obs[i * self.dim..(i + 1) * self.dim]
    }

    /// Actions.
    pub fn actions(&self) -> &[i64] {
        &self.actions
    }

    /// Environment label of every row.
    pub fn env_labels(&self) -> &[u32] {
        &self.envs
    }

    /// The environments present, in dataset order.
    pub fn env_indices(&self) -> &[u32] {
        &self.env_indices
    }

    /// Trajectories per environment (0 for tables built from parts).
    pub fn trajectories(&self) -> usize {
        self.trajectories
    }

    /// The rows of environment `e`.
    pub fn rows_of_env(&self, e: u32) -> Vec<u32> {
        (0..self.len() as u32).filter(|&i| self.envs[i as usize] == e).collect()
    }

    /// The rows `rows`, in that order (each must be in range).
    pub fn select_rows(&self, rows: &[u32]) -> Result<Self, LearnError> {
        if rows.is_empty() {
            return Err(LearnError::Data("no rows selected".into()));
        }
        if let Some(&r) = rows.iter().find(|&&r| r as usize >= self.len()) {
            return Err(LearnError::Data(format!(
                "row {r} is out of range for {} rows",
                self.len()
            )));
        }
        let mut obs = Vec::with_capacity(rows.len() * self.dim);
        for &r in rows {
            obs.extend_from_slice(self.observation(r as usize));
        }
        let envs: Vec<u32> = rows.iter().map(|&r| self.envs[r as usize]).collect();
        let mut env_indices = envs.clone();
        env_indices.sort_unstable();
        env_indices.dedup();
        Ok(Self {
            dim: self.dim,
            n_actions: self.n_actions,
            obs,
            actions: rows.iter().map(|&r| self.actions[r as usize]).collect(),
            envs,
            env_indices,
            trajectories: self.trajectories,
            trajectory_ids: self
                .trajectory_ids
                .as_ref()
                .map(|ids| rows.iter().map(|&r| ids[r as usize]).collect()),
        })
    }

    /// Each environment's rows split in recorded order: the first `1 -
    /// holdout` of them and the last `holdout` (at least one row on each
    /// side). Trajectories are contiguous, so the held-out rows are whole
    /// trajectories where an environment has several, and never neighbours
    /// of a kept row but at one boundary per environment.
    pub fn split_tail(&self, holdout: f64) -> Result<(Self, Self), LearnError> {
        if !(holdout > 0.0 && holdout < 1.0) {
            return Err(LearnError::Config(format!("holdout must be in (0, 1), got {holdout}")));
        }
        let (mut kept, mut held) = (Vec::new(), Vec::new());
        for &e in &self.env_indices {
            let rows = self.rows_of_env(e);
            if rows.len() < 2 {
                return Err(LearnError::Data(format!(
                    "environment {e} has {} row(s): a hold-out split needs at least 2",
                    rows.len()
                )));
            }
            let n_held = ((rows.len() as f64 * holdout).ceil() as usize).clamp(1, rows.len() - 1);
            let cut = rows.len() - n_held;
            kept.extend_from_slice(&rows[..cut]);
            held.extend_from_slice(&rows[cut..]);
        }
        Ok((self.select_rows(&kept)?, self.select_rows(&held)?))
    }

    /// The same rows with only the columns `dims`, in that order.
    pub fn select_dims(&self, dims: &[usize]) -> Result<Self, LearnError> {
        if dims.is_empty() {
            return Err(LearnError::Data("no dims selected".into()));
        }
        if let Some(&d) = dims.iter().find(|&&d| d >= self.dim) {
            return Err(LearnError::Data(format!(
                "dim {d} is out of range for width {}",
                self.dim
            )));
        }
        let obs = self
            .obs
            .chunks_exact(self.dim)
            .flat_map(|row| dims.iter().map(move |&d| row[d]))
            .collect();
        Ok(Self {
            dim: dims.len(),
            obs,
            n_actions: self.n_actions,
            actions: self.actions.clone(),
            envs: self.envs.clone(),
            env_indices: self.env_indices.clone(),
            trajectories: self.trajectories,
            trajectory_ids: self.trajectory_ids.clone(),
        })
    }
}

/// Minibatches of row indices: the rows are shuffled, served in order, and
/// reshuffled when used up (PyTorch's `DataLoader(shuffle=True)` without
/// epoch boundaries), so every row is seen once per pass.
#[derive(Debug, Clone)]
pub struct BatchSampler {
    rows: Vec<u32>,
    next: usize,
    rng: Pcg64,
}

impl BatchSampler {
    /// Batches over `rows`, shuffled with `rng`.
    pub fn new(rows: Vec<u32>, rng: Pcg64) -> Self {
        let next = rows.len();
        Self { rows, next, rng }
    }

    /// Appends `n` row indices to `out` (cleared first).
    pub fn fill(&mut self, n: usize, out: &mut Vec<i64>) {
        out.clear();
        if self.rows.is_empty() {
            return;
        }
        while out.len() < n {
            if self.next == self.rows.len() {
                shuffle(&mut self.rows, &mut self.rng);
                self.next = 0;
            }
            let take = (n - out.len()).min(self.rows.len() - self.next);
            out.extend(self.rows[self.next..self.next + take].iter().map(|&r| i64::from(r)));
            self.next += take;
        }
    }
}

/// Fisher-Yates shuffle drawing from `rng` (numpy's `Generator.shuffle`
/// order: from the last element down).
pub fn shuffle<T>(v: &mut [T], rng: &mut Pcg64) {
    for i in (1..v.len()).rev() {
        let j = rng.integers(0, i as i64 + 1) as usize;
        v.swap(i, j);
    }
}

/// The generator of stream `stream` of a learner's `seed` (streams keep
/// initialization, minibatches and masks independent).
pub fn stream(seed: u64, stream: u128) -> Pcg64 {
    Pcg64::from_seed_sequence(&SeedSequence::with_spawn_key(u128::from(seed), &[stream]))
}

/// The training rows as tensors on one device: observations `[n, d]`,
/// actions `[n]` and the actions as a `[n, 1]` column for gathering.
#[derive(Debug, Clone)]
pub struct DeviceTable {
    /// Observations.
    pub obs: Tensor<2>,
    /// Actions as a column.
    pub actions: Tensor<2, Int>,
}

impl DeviceTable {
    /// Uploads `demos` to `device`.
    pub fn new(demos: &Demonstrations, device: &Device) -> Self {
        let n = demos.len();
        Self {
            obs: Tensor::from_data(TensorData::new(demos.obs.clone(), [n, demos.dim]), device),
            actions: Tensor::from_data(TensorData::new(demos.actions.clone(), [n, 1]), device),
        }
    }

    /// The rows `idx` (observations, action column).
    pub fn rows(&self, idx: &[i64], device: &Device) -> (Tensor<2>, Tensor<2, Int>) {
        let idx = Tensor::<1, Int>::from_data(TensorData::new(idx.to_vec(), [idx.len()]), device);
        (
            self.obs.clone().select(0, idx.clone()),
            self.actions.clone().select(0, idx),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> Demonstrations {
        Demonstrations::from_parts(
            2,
            2,
            vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0],
            vec![0, 1, 1, 0],
            vec![0, 0, 1, 1],
        )
        .unwrap()
    }

    #[test]
    fn parts_must_line_up() {
        let t = table();
        assert_eq!((t.len(), t.dim(), t.env_indices()), (4, 2, &[0u32, 1][..]));
        assert_eq!(t.observation(2), &[4.0, 5.0]);
        assert_eq!(t.rows_of_env(1), vec![2, 3]);
        assert!(Demonstrations::from_parts(2, 2, vec![0.0; 3], vec![0, 1], vec![0, 0]).is_err());
        assert!(Demonstrations::from_parts(1, 2, vec![0.0, 1.0], vec![0, 2], vec![0, 0]).is_err());
        assert!(Demonstrations::from_parts(1, 2, vec![0.0, f32::NAN], vec![0, 1], vec![0, 0]).is_err());
        let cols = t.select_dims(&[1]).unwrap();
        assert_eq!(cols.observations(), &[1.0, 3.0, 5.0, 7.0]);
        assert!(t.select_dims(&[2]).is_err());
    }

    #[test]
    fn sampler_serves_every_row_once_per_pass() {
        let mut s = BatchSampler::new((0..10).collect(), Pcg64::from_seed(1));
        let mut seen = Vec::new();
        let mut b = Vec::new();
        for _ in 0..5 {
            s.fill(4, &mut b);
            assert_eq!(b.len(), 4);
            seen.extend_from_slice(&b);
        }
        // Two full passes: rows 0..10 twice each.
        let mut first: Vec<i64> = seen[..10].to_vec();
        first.sort_unstable();
        assert_eq!(first, (0..10).collect::<Vec<_>>());
        let mut second: Vec<i64> = seen[10..20].to_vec();
        second.sort_unstable();
        assert_eq!(second, (0..10).collect::<Vec<_>>());
        assert_ne!(seen[..10], seen[10..20], "reshuffled between passes");
        // A batch larger than the rows wraps around.
        let mut small = BatchSampler::new(vec![7, 8], Pcg64::from_seed(2));
        small.fill(5, &mut b);
        assert_eq!(b.len(), 5);
        assert!(b.iter().all(|&r| r == 7 || r == 8));
    }
}
