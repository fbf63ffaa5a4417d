//! One run of a sweep ([`Job`]): what acts, where, on how many
//! trajectories and with which seed, and the content hash that names its
//! cache file.

use ibc_envs::Task;
use serde::{Deserialize, Serialize};

use super::error::ReproduceError;
use super::fingerprint::{EnvSettings, dynamics_fingerprint, expert_fingerprint, learner_fingerprint};
use super::hash;
use crate::methods::MethodConfig;

/// First reset seed of the demonstrations of seed 0; seed s starts at
/// `DEMO_SEED_BASE + s * DEMO_SEED_STRIDE`.
pub const DEMO_SEED_BASE: u64 = 100_000;
/// Seeds reserved per job seed for demonstration episodes (the largest N).
pub const DEMO_SEED_STRIDE: u64 = 1_000;
/// The largest job seed: the demonstration seeds stay below the checkpoint
/// selection seeds (`rollout::SELECTION_SEED`, 1,000,000).
pub const MAX_SEED: u64 = 899;

/// The first reset seed of job seed `seed`'s demonstrations:
/// `100,000 + 1,000 * seed`, disjoint from the evaluation seeds (0 and up,
/// at most a few hundred episodes) and from the selection seeds (1,000,000
/// and up) for every seed up to [`MAX_SEED`] and N up to 1,000.
pub fn demo_seed(seed: u64) -> u64 {
    DEMO_SEED_BASE + seed * DEMO_SEED_STRIDE
}

/// First reset seed of the distinct demonstrations ([`distinct_demo_seed`]),
/// above every shared demonstration seed (below 1,000,000) and every
/// selection seed (1,000,000 plus a few thousand).
pub const DISTINCT_DEMO_SEED_BASE: u64 = 10_000_000;
/// The most training environments of a job.
pub const MAX_TRAIN_ENVS: usize = 16;

/// The first reset seed of the distinct demonstrations of the training
/// environment at `position` (0, 1, ...) of job seed `seed`:
/// `10,000,000 + (16 * seed + position) * 1,000`. Each environment of each
/// seed has its own block of [`DEMO_SEED_STRIDE`] seeds, so the
/// demonstrations of N are the first N of those of any larger N (a job's
/// data does not depend on the other jobs of its plan), and no two
/// environments or seeds share an episode. With [`MAX_SEED`] and
/// [`MAX_TRAIN_ENVS`] they stay below 25,000,000.
pub fn distinct_demo_seed(seed: u64, position: usize) -> u64 {
    DISTINCT_DEMO_SEED_BASE + (seed * MAX_TRAIN_ENVS as u64 + position as u64) * DEMO_SEED_STRIDE
}

/// What acts in a job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum JobPolicy {
    /// An offline learner trained on N expert trajectories per training
    /// environment (`plain`: on the plain task, the oracle line).
    Learner {
        /// The method and its whole configuration.
        config: MethodConfig,
        /// Trained and evaluated on the plain task (no injection).
        plain: bool,
    },
    /// The shipped expert on the plain task (the upper reference line).
    Expert,
    /// Uniform random actions on the plain task, drawn from one stream
    /// seeded with the job's seed across the episodes (as `ibc rollout
    /// --policy random`), the lower reference line.
    Random,
}

/// One point of an ablation study (Table 2, Fig. 5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Study {
    /// The study, used in file names: e.g. `table2-prior`,
    /// `fig5-latent-dims`, `fig5-threshold`.
    pub name: String,
    /// What varies (the x-axis label).
    pub parameter: String,
    /// Its value in this job.
    pub value: f64,
}

/// One run of the sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Job {
    /// The task.
    pub task: Task,
    /// The series this run belongs to in tables and figures: a method name
    /// (`bc`, `bc-irm`, `ccil`), `bc-plain` (the oracle), `expert`,
    /// `random`, or a variant such as `ibc/ivae`.
    pub label: String,
    /// What acts.
    pub policy: JobPolicy,
    /// Trajectories per training environment (0 for reference policies).
    pub trajectories: usize,
    /// The seed of everything random in the job (see the module docs).
    pub seed: u64,
    /// Evaluation episodes per environment (seeds `EVAL_SEED + i`).
    pub eval_episodes: usize,
    /// Environments.
    pub env: EnvSettings,
    /// The ablation this job belongs to, if any.
    pub study: Option<Study>,
    /// [`expert_fingerprint`] of the shipped expert whose demonstrations the
    /// learner trains on (or who plays, for the expert line); `None` for the
    /// random line. Part of the hash, so shipping a new expert makes new
    /// jobs instead of reusing results of the old one.
    pub expert: Option<String>,
    /// [`dynamics_fingerprint`] of [`Job::env`] in the build that planned
    /// the job (`None` if its environments do not build). Part of the hash:
    /// a build that simulates another world (a physics or injection change
    /// that no configuration field shows) makes new jobs instead of reusing
    /// results of the old one, and refuses jobs planned by the other build.
    pub dynamics: Option<String>,
    /// [`learner_fingerprint`] of the build that planned a learner job
    /// (`None`, and absent from the JSON, for the reference policies). Part
    /// of the hash: a build whose learners round differently makes new jobs
    /// instead of reusing results of the old one, and refuses jobs planned
    /// by the other build.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learner: Option<String>,
}

impl Job {
    /// A learner job in the paper's environments
    /// ([`EnvSettings::paper`]): `config` with every seed of it set to
    /// `seed`.
    pub fn learner(
        task: Task,
        label: &str,
        config: MethodConfig,
        plain: bool,
        trajectories: usize,
        seed: u64,
        eval_episodes: usize,
    ) -> Self {
        let env = EnvSettings::paper(task);
        Self::learner_in(env, label, config, plain, trajectories, seed, eval_episodes)
    }

    /// A learner job in the environments `env` (its task is `env`'s):
    /// `config` with every seed of it set to `seed`.
    pub fn learner_in(
        env: EnvSettings,
        label: &str,
        mut config: MethodConfig,
        plain: bool,
        trajectories: usize,
        seed: u64,
        eval_episodes: usize,
    ) -> Self {
        config.set_seed(seed);
        let task = env.family.task;
        Self {
            task,
            label: label.to_string(),
            policy: JobPolicy::Learner { config, plain },
            trajectories,
            seed,
            eval_episodes,
            dynamics: dynamics_fingerprint(&env).ok(),
            env,
            study: None,
            expert: expert_fingerprint(task),
            learner: learner_fingerprint().ok(),
        }
    }

    /// A reference job (expert or random) on the plain task.
    pub fn reference(task: Task, policy: JobPolicy, eval_episodes: usize) -> Self {
        let (label, expert) = match policy {
            JobPolicy::Random => ("random", None),
            _ => ("expert", expert_fingerprint(task)),
        };
        let env = EnvSettings::paper(task);
        Self {
            task,
            label: label.to_string(),
            policy,
            trajectories: 0,
            seed: 0,
            eval_episodes,
            dynamics: dynamics_fingerprint(&env).ok(),
            env,
            study: None,
            expert,
            learner: None,
        }
    }

    /// The job as JSON (what is hashed and stored).
    pub fn to_value(&self) -> Result<serde_json::Value, ReproduceError> {
        serde_json::to_value(self).map_err(|e| ReproduceError::Output(format!("job does not serialize: {e}")))
    }

    /// The stable content hash: [`hash::content_hash`] of [`Job::to_value`],
    /// 16 hex digits; the cache file is `jobs/<hash>.json`.
    pub fn hash(&self) -> Result<String, ReproduceError> {
        Ok(hash::content_hash(&self.to_value()?))
    }

    /// The hash of what the job computes: [`Job::hash`] of the job without
    /// its label and study, which name it in results and change nothing in
    /// the run. Jobs with the same run hash have the same outcome (an
    /// ablation's variant that equals the main series' configuration, say
    /// Table 2's NF-iVAE at N = 5), so a sweep runs them once.
    pub fn run_hash(&self) -> Result<String, ReproduceError> {
        Job {
            label: String::new(),
            study: None,
            ..self.clone()
        }
        .hash()
    }

    /// Whether the job trains on the plain task or is a reference policy
    /// (evaluated on the plain task only).
    pub fn on_plain_task(&self) -> bool {
        !matches!(self.policy, JobPolicy::Learner { plain: false, .. })
    }

    /// `task label N=n seed=s`, for messages.
    pub fn describe(&self) -> String {
        format!(
            "{} {} N={} seed={}{}",
            crate::tasks::info(self.task).name,
            self.label,
            self.trajectories,
            self.seed,
            self.study
                .as_ref()
                .map(|s| format!(" {}={}", s.parameter, s.value))
                .unwrap_or_default()
        )
    }

    /// Checks what the seed layout and the learners need.
    pub fn validate(&self) -> Result<(), ReproduceError> {
        let bad = |reason: String| ReproduceError::InvalidJob {
            label: self.describe(),
            reason,
        };
        if self.seed > MAX_SEED {
            return Err(bad(format!("seed above {MAX_SEED}")));
        }
        if self.eval_episodes == 0 {
            return Err(bad("no evaluation episodes".into()));
        }
        let uses_expert = !matches!(self.policy, JobPolicy::Random);
        let shipped = expert_fingerprint(self.task);
        if uses_expert && self.expert != shipped {
            return Err(bad(format!(
                "made for the expert file {}, but this binary ships {} (plan the sweep again with this binary)",
                self.expert.as_deref().unwrap_or("none"),
                shipped.as_deref().unwrap_or("none")
            )));
        }
        let simulated = dynamics_fingerprint(&self.env)?;
        if self.dynamics.as_deref() != Some(simulated.as_str()) {
            return Err(bad(format!(
                "planned for environments with the dynamics fingerprint {}, but this binary simulates {simulated} \
                 (another physics or injection; plan the sweep again with this binary)",
                self.dynamics.as_deref().unwrap_or("none"),
            )));
        }
        if let JobPolicy::Learner { plain, .. } = &self.policy {
            let trains = learner_fingerprint()?;
            if self.learner.as_deref() != Some(trains.as_str()) {
                return Err(bad(format!(
                    "planned by a build whose learners have the fingerprint {}, but this binary's have {trains} \
                     (other arithmetic; plan the sweep again with this binary)",
                    self.learner.as_deref().unwrap_or("none"),
                )));
            }
            if self.trajectories == 0 || self.trajectories as u64 > DEMO_SEED_STRIDE {
                return Err(bad(format!("N must be 1..={DEMO_SEED_STRIDE}")));
            }
            if !plain && self.env.train_envs.is_empty() {
                return Err(bad("no training environment".into()));
            }
        }
        check_envs(&self.env).map_err(bad)
    }
}

/// What the environment lists of a job must satisfy: at most
/// [`MAX_TRAIN_ENVS`] training environments, none listed twice, and no
/// unseen environment that is also a training one.
pub(crate) fn check_envs(env: &EnvSettings) -> Result<(), String> {
    if env.train_envs.len() > MAX_TRAIN_ENVS {
        return Err(format!(
            "{} training environments, at most {MAX_TRAIN_ENVS}",
            env.train_envs.len()
        ));
    }
    for (what, list) in [("training", &env.train_envs), ("unseen", &env.unseen_envs)] {
        for (i, e) in list.iter().enumerate() {
            if list[..i].contains(e) {
                return Err(format!("{what} environment {e} is listed twice"));
            }
        }
    }
    if let Some(e) = env.unseen_envs.iter().find(|e| env.train_envs.contains(e)) {
        return Err(format!("environment {e} is both a training and an unseen environment"));
    }
    Ok(())
}
