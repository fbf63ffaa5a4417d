//! One cell of a plan as a method from outside the project meets it: the
//! exact training data of a (task, protocol, profile, N, seed) cell, and
//! the scoring of any policy on exactly the environments, evaluation seeds
//! and normalization that `ibc reproduce` uses for it, so that an outside
//! method lands in the same table as the project's learners, comparable
//! cell by cell.
//!
//! A [`Cell`] is the plan's BC job of that cell ([`Cell::job`]: its
//! environment settings, N, seed and evaluation episodes; every learner of
//! the cell shares them) and the plan's two reference jobs of the task.
//! [`Cell::demonstrations`] generates the job's demonstrations as the sweep
//! does; [`Cell::score`] plays a batched policy in every scored environment
//! (training ones, then the unseen ones) with the evaluation seeds
//! `EVAL_SEED + i`; [`Cell::score_learned`] does the same for a policy file
//! natively, in parallel. Both normalize with [`Cell::references`], the
//! plan's expert and random evaluations.

use ibc_envs::{EnvError, EnvSpec, Task};
use serde::{Deserialize, Serialize};

use super::run::{job_demonstrations, reference_evaluation};
use super::{EnvRole, Job, JobPolicy, PlanOptions, Profile, Protocol, ReproduceError, plan};
use crate::data::Dataset;
use crate::methods::Method;
use crate::policy::{
    EVAL_SEED, EvalSummary, LearnedPolicy, PanelSummary, References, SOLVED_SHARE_AT, evaluate_batched,
    evaluate_parallel,
};

/// Which cell of which plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellOptions {
    /// The task (one with discrete actions).
    pub task: Task,
    /// The protocol.
    pub protocol: Protocol,
    /// The profile: its evaluation episodes and reference episodes.
    pub profile: Profile,
    /// Trajectories per training environment.
    pub trajectories: usize,
    /// The job seed (demonstrations; a learner's own seed).
    pub seed: u64,
    /// Panel protocol: the unseen environments (default: the plan's).
    pub panel: Option<Vec<u32>>,
    /// Panel protocol: the number of training environments (default 2).
    pub train_envs: Option<usize>,
}

impl CellOptions {
    /// Cell (`task`, `protocol`, `profile`, N = `trajectories`, `seed`) with
    /// the plan's default panel and training environments.
    pub fn new(task: Task, protocol: Protocol, profile: Profile, trajectories: usize, seed: u64) -> Self {
        Self {
            task,
            protocol,
            profile,
            trajectories,
            seed,
            panel: None,
            train_envs: None,
        }
    }
}

/// A cell of a plan: what every learner of it trains on and is scored on.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// What the cell was made from.
    pub options: CellOptions,
    /// The plan's BC job of the cell.
    pub job: Job,
    /// The plan's expert and random jobs of the task.
    pub reference_jobs: [Job; 2],
}

/// One scored environment of a [`Scorecard`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScoredEnv {
    /// The environment index.
    pub env_index: u32,
    /// Training or unseen.
    pub role: EnvRole,
    /// Mean return.
    pub mean: f64,
    /// Standard deviation of the returns (ddof 0).
    pub std: f64,
    /// The mean normalized by the references: 0 the random policy, 1 the
    /// expert.
    pub normalized: f64,
    /// Every episode's return, episode `i` reset with `eval_seed + i`.
    pub returns: Vec<f64>,
}

/// A policy's scores on a cell, as RESULTS.md reports the project's
/// learners: every environment, and the summary over the unseen ones.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scorecard {
    /// The cell.
    pub cell: CellOptions,
    /// The training environments.
    pub train_envs: Vec<u32>,
    /// The unseen environments (the panel; the paper's protocol: env 3).
    pub unseen_envs: Vec<u32>,
    /// Evaluation episodes per environment.
    pub eval_episodes: usize,
    /// First evaluation seed.
    pub eval_seed: u64,
    /// Every scored environment, training ones first.
    pub envs: Vec<ScoredEnv>,
    /// The unseen environments' summary: mean, standard deviation over
    /// environments, worst environment, share at or above 0.9 normalized.
    pub panel: PanelSummary,
    /// The mean over the training environments of their mean returns.
    pub training_mean: f64,
    /// The normalization.
    pub references: References,
}

impl Cell {
    /// The cell of `options`, from the plan it belongs to. Refuses what the
    /// plan refuses (panel options with the paper's protocol, a bad panel
    /// or number of training environments), a task without discrete
    /// actions, and seeds or N the seed layout does not hold.
    pub fn new(options: CellOptions) -> Result<Self, ReproduceError> {
        if crate::tasks::info(options.task).shipped_expert.is_none() {
            return Err(ReproduceError::InvalidJob {
                label: options.task.to_string(),
                reason: "the plans cover the tasks with a shipped expert (discrete actions): CartPole, Acrobot, \
                         LunarLander"
                    .into(),
            });
        }
        let plan_options = PlanOptions {
            tasks: vec![options.task],
            methods: vec![Method::Bc],
            oracle: false,
            ablations: false,
            seeds: Some(vec![options.seed]),
            trajectories: Some(vec![options.trajectories]),
            panel: options.panel.clone(),
            train_envs: options.train_envs,
            ..PlanOptions::with_protocol(options.profile, options.protocol)
        };
        let jobs = plan(&plan_options).map_err(|e| ReproduceError::InvalidJob {
            label: options.task.to_string(),
            reason: e.to_string(),
        })?;
        let find = |wanted: fn(&JobPolicy) -> bool| jobs.iter().find(|j| wanted(&j.policy)).cloned();
        let (Some(job), Some(expert), Some(random)) = (
            find(|p| matches!(p, JobPolicy::Learner { .. })),
            find(|p| *p == JobPolicy::Expert),
            find(|p| *p == JobPolicy::Random),
        ) else {
            return Err(ReproduceError::InvalidJob {
                label: options.task.to_string(),
                reason: "the plan has no such cell".into(),
            });
        };
        job.validate()?;
        Ok(Self {
            options,
            job,
            reference_jobs: [expert, random],
        })
    }

    /// The cell's demonstrations: N episodes of the shipped expert per
    /// training environment, exactly those its learners train on.
    pub fn demonstrations(&self) -> Result<Vec<Dataset>, ReproduceError> {
        job_demonstrations(&self.job)
    }

    /// The spec of the cell's environments (`env_index`: the first
    /// training environment), as a policy trained on the cell records it.
    pub fn env_spec(&self) -> EnvSpec {
        let mut spec = self.job.env.family.clone();
        spec.env_index = self.job.env.train_envs.first().copied();
        spec
    }

    /// The scored environments: the training ones, then the unseen ones.
    pub fn targets(&self) -> Vec<(u32, EnvRole)> {
        let env = &self.job.env;
        let training = env.train_envs.iter().map(|&e| (e, EnvRole::Training));
        training
            .chain(env.unseen_envs.iter().map(|&e| (e, EnvRole::Unseen)))
            .collect()
    }

    /// The normalization: the plan's expert and random evaluations on the
    /// plain task.
    pub fn references(&self) -> Result<References, ReproduceError> {
        let [expert, random] = &self.reference_jobs;
        let (expert, random) = (reference_evaluation(expert)?, reference_evaluation(random)?);
        References::new(expert.mean, random.mean, "the plan's expert and random jobs").ok_or_else(|| {
            ReproduceError::InvalidJob {
                label: self.job.describe(),
                reason: "the expert and random references are equal".into(),
            }
        })
    }

    /// Scores a policy that acts on a batch of observations
    /// ([`evaluate_batched`]: `act(obs, rows, actions)`), environment by
    /// environment. An error of `act` stops the scoring and is returned.
    pub fn score<E, F>(&self, mut act: F) -> Result<Scorecard, E>
    where
        E: From<EnvError> + From<ReproduceError>,
        F: FnMut(&[f32], usize, &mut [i64]) -> Result<(), E>,
    {
        let references = self.references()?;
        let summaries =
            self.evaluate_targets(|spec| evaluate_batched(spec, self.job.eval_episodes, EVAL_SEED, &mut act))?;
        Ok(self.scorecard(summaries, references)?)
    }

    /// Scores a policy file's policy natively ([`evaluate_parallel`]); the
    /// same numbers as [`Cell::score`] on the same policy.
    pub fn score_learned(&self, policy: &LearnedPolicy) -> Result<Scorecard, ReproduceError> {
        let references = self.references()?;
        let summaries = self.evaluate_targets(|spec| {
            evaluate_parallel(spec, policy, self.job.eval_episodes, EVAL_SEED).map_err(|err| {
                ReproduceError::InvalidJob {
                    label: self.job.describe(),
                    reason: format!("evaluation in env {:?}: {err}", spec.env_index),
                }
            })
        })?;
        self.scorecard(summaries, references)
    }

    /// `evaluate` in every scored environment ([`Cell::targets`]), in order.
    fn evaluate_targets<E>(
        &self,
        mut evaluate: impl FnMut(&EnvSpec) -> Result<EvalSummary, E>,
    ) -> Result<Vec<(u32, EnvRole, EvalSummary)>, E> {
        self.targets()
            .into_iter()
            .map(|(e, role)| Ok((e, role, evaluate(&self.job.env.family.clone().with_env_index(e))?)))
            .collect()
    }

    fn scorecard(
        &self,
        summaries: Vec<(u32, EnvRole, EvalSummary)>,
        references: References,
    ) -> Result<Scorecard, ReproduceError> {
        let unseen: Vec<(u32, &EvalSummary)> = summaries
            .iter()
            .filter(|(_, role, _)| *role == EnvRole::Unseen)
            .map(|(e, _, s)| (*e, s))
            .collect();
        let panel = PanelSummary::new(&unseen, Some(references.clone()), SOLVED_SHARE_AT).map_err(|e| {
            ReproduceError::InvalidJob {
                label: self.job.describe(),
                reason: e.to_string(),
            }
        })?;
        let training: Vec<f64> = summaries
            .iter()
            .filter(|(_, role, _)| *role == EnvRole::Training)
            .map(|(_, _, s)| s.mean)
            .collect();
        let training_mean = training.iter().sum::<f64>() / training.len().max(1) as f64;
        let envs = summaries
            .into_iter()
            .map(|(env_index, role, s)| ScoredEnv {
                env_index,
                role,
                mean: s.mean,
                std: s.std,
                normalized: references.normalize(s.mean),
                returns: s.returns(),
            })
            .collect();
        Ok(Scorecard {
            cell: self.options.clone(),
            train_envs: self.job.env.train_envs.clone(),
            unseen_envs: self.job.env.unseen_envs.clone(),
            eval_episodes: self.job.eval_episodes,
            eval_seed: EVAL_SEED,
            envs,
            panel,
            training_mean,
            references,
        })
    }
}
