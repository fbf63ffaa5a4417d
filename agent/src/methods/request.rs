//! A training run as a user asks for it ([`TrainRequest`]: what `ibc
//! train` and Python's `ibc_gym.agents.train` take), checked and turned into
//! what a learner needs ([`PreparedRun`]): the demonstrations table, the
//! spec of the training environments stored in the policy file, and the
//! environment an interacting learner (CCIL) selects in. Both front ends
//! go through [`TrainRequest::prepare`], so the same request trains the
//! same weights from either.

use ibc_envs::{EnvSpec, SpuriousConfig, Task};

use super::train::{MethodConfig, check_width, dataset_family, demonstrations};
use crate::data::{Dataset, DemoMode, Demonstrations, LearnError};
use crate::experts::shipped;

/// Where a run's demonstrations come from.
#[derive(Debug, Clone)]
pub enum DemoSource {
    /// Generated in memory from the shipped expert (acting on the true
    /// state), exactly as `ibc collect --seed demo_seed` writes them
    /// ([`demonstrations`]), under the injection `spurious` (default: the
    /// paper's).
    Expert {
        /// First reset seed.
        demo_seed: u64,
        /// The same episodes in every training environment, or each its own.
        mode: DemoMode,
        /// The injection scheme (`None`: the default one).
        spurious: Option<SpuriousConfig>,
    },
    /// Minari datasets, one per training environment; they record the
    /// environment family that made them.
    Datasets(Vec<Dataset>),
    /// A table of observations, actions and environment labels (the
    /// training environments are its labels), observed in the family of
    /// the task with the injection `spurious`.
    Table {
        /// The rows.
        demos: Demonstrations,
        /// The injection scheme (`None`: the default one).
        spurious: Option<SpuriousConfig>,
    },
}

/// A training run as asked for.
#[derive(Debug, Clone)]
pub struct TrainRequest {
    /// The task (discrete actions).
    pub task: Task,
    /// The method and its configuration, seeds included.
    pub config: MethodConfig,
    /// Trajectories per training environment: the first N episodes of each
    /// environment's demonstrations (a [`DemoSource::Table`] is used whole).
    pub trajectories: usize,
    /// The training environments (ignored on the plain task and for a
    /// table, whose labels name them).
    pub envs: Vec<u32>,
    /// Train on the plain task (true state only, no injection).
    pub plain: bool,
    /// The demonstrations.
    pub source: DemoSource,
    /// Where CCIL selects its graph (`None`: environment 3, the unseen one
    /// where de Haan et al. intervene; the plain task selects on itself).
    pub selection_env: Option<u32>,
}

/// A checked [`TrainRequest`], ready for [`super::train_with_progress`].
#[derive(Debug, Clone)]
pub struct PreparedRun {
    /// The demonstrations table.
    pub demos: Demonstrations,
    /// The spec of the training environments (`env_index`: the first one;
    /// `None` on the plain task), stored in the policy file.
    pub env: EnvSpec,
    /// The environment CCIL selects in.
    pub selection_env: Option<u32>,
}

/// The environment CCIL selects in when the request names none.
pub const DEFAULT_SELECTION_ENV: u32 = 3;

impl TrainRequest {
    /// A request for the defaults of `config`'s method on `task`: N = 10,
    /// environments 0 and 1, shared demonstrations of the shipped expert
    /// from seed 0.
    pub fn new(task: Task, config: MethodConfig) -> Self {
        Self {
            task,
            config,
            trajectories: 10,
            envs: vec![0, 1],
            plain: false,
            source: DemoSource::Expert {
                demo_seed: 0,
                mode: DemoMode::Shared,
                spurious: None,
            },
            selection_env: None,
        }
    }

    /// Checks the request and builds the demonstrations (generating them if
    /// asked), the training spec and the selection environment. Every
    /// refusal is a [`LearnError::Config`] or [`LearnError::Data`] naming
    /// what is wrong, before any training.
    pub fn prepare(&self) -> Result<PreparedRun, LearnError> {
        if self.trajectories == 0 {
            return Err(LearnError::Config(
                "at least one trajectory per environment is needed".into(),
            ));
        }
        let table = matches!(self.source, DemoSource::Table { .. });
        if !self.plain && !table && self.envs.is_empty() {
            return Err(LearnError::Config("at least one training environment is needed".into()));
        }
        let env_indices: Vec<u32> = if self.plain { Vec::new() } else { self.envs.clone() };
        let mut family = EnvSpec::new(self.task);
        let (demos, mut env) = match &self.source {
            DemoSource::Expert {
                demo_seed,
                mode,
                spurious,
            } => {
                if self.plain && spurious.is_some() {
                    return Err(LearnError::Config(
                        "the plain task has no injection: drop the spurious configuration".into(),
                    ));
                }
                if self.plain && *mode == DemoMode::Distinct {
                    return Err(LearnError::Config(
                        "distinct demonstrations need several training environments; the plain task is one".into(),
                    ));
                }
                if let Some(sp) = spurious {
                    family.spurious = sp.clone();
                }
                let mut expert = shipped::load(self.task)
                    .map_err(|e| LearnError::Config(format!("the shipped expert: {e}")))?
                    .policy();
                let datasets =
                    demonstrations(&family, &env_indices, self.trajectories, *demo_seed, *mode, &mut expert)?;
                let refs: Vec<&Dataset> = datasets.iter().collect();
                (Demonstrations::from_datasets(&refs, Some(self.trajectories))?, family)
            }
            DemoSource::Datasets(datasets) => {
                if self.plain {
                    return Err(LearnError::Config(
                        "the plain task trains on in-memory demonstrations of the expert, not on datasets".into(),
                    ));
                }
                let refs: Vec<&Dataset> = datasets.iter().collect();
                let demos = Demonstrations::from_datasets(&refs, Some(self.trajectories))?;
                let recorded = refs.first().and_then(|d| d.metadata().env_spec.as_ref()).is_some();
                // Datasets say which injection made them: all must say the same.
                let env = if recorded {
                    dataset_family(&refs, self.task)?
                } else {
                    family
                };
                (demos, env)
            }
            DemoSource::Table { demos, spurious } => {
                if self.plain {
                    return Err(LearnError::Config(
                        "the plain task trains on in-memory demonstrations of the expert, not on a table".into(),
                    ));
                }
                if let Some(sp) = spurious {
                    family.spurious = sp.clone();
                }
                (demos.clone(), family)
            }
        };
        env.env_index = if table {
            demos.env_indices().first().copied()
        } else {
            env_indices.first().copied()
        };
        check_width(&demos, &env)?;
        let selection_env = (!self.plain).then(|| self.selection_env.unwrap_or(DEFAULT_SELECTION_ENV));
        Ok(PreparedRun {
            demos,
            env,
            selection_env,
        })
    }
}
