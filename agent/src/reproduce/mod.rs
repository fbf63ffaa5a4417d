//! `ibc reproduce`: the paper's experiments as a plan of jobs, each cached
//! by a stable content hash, run in parallel, then summarized in one
//! results folder.
//!
//! - A [`Job`] is one run: a task, a method (a label and a
//!   [`MethodConfig`], or a reference policy: the expert or uniform random
//!   actions), the number of trajectories N per training environment, a
//!   seed, the evaluation episodes, the environment settings, the
//!   [`expert_fingerprint`] of the expert it depends on and the
//!   [`dynamics_fingerprint`] of its environments as the build simulates
//!   them. Its
//!   [`Job::hash`] is [`hash::content_hash`] of its JSON (FNV-1a 64 of the
//!   canonical text, 16 hex digits).
//! - A [`Profile`] is a plan: [`Profile::Quick`] (CI-sized, what README
//!   runs) or [`Profile::Full`] (SPEC §6's protocol); [`plan`] lists its
//!   jobs.
//! - [`run_sweep`] runs the jobs that have no valid cache file
//!   `<out>/jobs/<hash>.json` ([`cache`]), in parallel on rayon, and
//!   returns every job's record; [`report::write_outputs`] writes
//!   results.csv, results.json, summary.md and the figures
//!   ([`figures`]). [`cached_part`] runs nothing: it collects the jobs
//!   already cached, and [`report::write_partial_outputs`] writes the same
//!   folder from them, saying how much of the plan is missing.
//!
//! Seeds. Job `seed` s fixes everything random in it: the learner's seed
//! (`BcConfig::seed = s`: initialization, minibatches, masks) and its
//! demonstrations, episodes `i = 0..N` of the shipped expert on the true
//! state reset with seed [`demo_seed`]`(s) + i` (the same raw trajectories
//! in every training environment, and on the plain task for the oracle).
//! The demonstrations of every N for one (task, seed) are the first N of
//! one rollout of the largest N, generated once in memory and shared by the
//! jobs that need them. Evaluation episode `i` resets with seed
//! [`EVAL_SEED`](crate::rollout::EVAL_SEED)` + i` for every job, so methods are compared on the same
//! start states. A job's result depends on the job alone, not on the
//! thread count nor on which other jobs run.

pub mod cache;
pub mod figures;
pub mod hash;
pub mod report;
mod run;

use std::hash::Hasher;
use std::path::PathBuf;
use std::sync::{Mutex, OnceLock, PoisonError};

use ibc_envs::{Action, EnvError, EnvSpec, Pcg64, ResetOptions, Space, Task};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::checkpoint::Method;
use crate::ibc::IbcConfig;
use crate::ibc::nfivae::PriorKind;
use crate::parents::ParentRule;
use crate::train::MethodConfig;

pub use run::{CachedPart, SweepOptions, SweepReport, cached_part, run_sweep};

/// Errors of a sweep.
#[derive(Debug, Error)]
pub enum ReproduceError {
    /// A file or folder could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A job is inconsistent (e.g. N too large for the seed layout).
    #[error("invalid job {label}: {reason}")]
    InvalidJob {
        /// The job's label.
        label: String,
        /// What is wrong.
        reason: String,
    },
    /// A job failed while running.
    #[error("job {hash} ({what}) failed: {reason}")]
    JobFailed {
        /// The job's hash.
        hash: String,
        /// Task, label, N and seed.
        what: String,
        /// The cause.
        reason: String,
    },
    /// Some jobs failed; the others are cached.
    #[error("{} of the sweep's jobs failed; the rest are cached:\n{}", .0.len(), .0.iter().map(ToString::to_string).collect::<Vec<_>>().join("\n"))]
    Failed(Vec<ReproduceError>),
    /// A value did not serialize, or a figure could not be drawn.
    #[error("{0}")]
    Output(String),
    /// The rayon pool could not start.
    #[error("cannot start the thread pool: {0}")]
    Threads(String),
    /// An environment of a job does not build or step.
    #[error("environment {task} ({}): {source}", env_index.map_or("the plain task".to_string(), |e| format!("env {e}")))]
    Env {
        /// The task's id.
        task: &'static str,
        /// The environment index (`None`: the plain task).
        env_index: Option<u32>,
        /// The cause.
        source: EnvError,
    },
}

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

/// Where a job trains and is evaluated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvSettings {
    /// The environment family (task, arguments, injection); its
    /// `env_index` is ignored.
    pub family: EnvSpec,
    /// Training environments (demonstrations, evaluation).
    pub train_envs: Vec<u32>,
    /// Unseen environments (evaluation only).
    pub unseen_envs: Vec<u32>,
    /// The environment a learner that interacts (CCIL's graph selection)
    /// may use.
    pub selection_env: Option<u32>,
}

impl EnvSettings {
    /// SPEC's settings for `task`: the default injection, training
    /// environments 0 and 1, the unseen environment 3, selection in 3.
    pub fn paper(task: Task) -> Self {
        Self {
            family: EnvSpec::new(task),
            train_envs: vec![0, 1],
            unseen_envs: vec![3],
            selection_env: Some(3),
        }
    }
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
}

impl Job {
    /// A learner job: `config` with every seed of it set to `seed`.
    pub fn learner(
        task: Task,
        label: &str,
        mut config: MethodConfig,
        plain: bool,
        trajectories: usize,
        seed: u64,
        eval_episodes: usize,
    ) -> Self {
        config.set_seed(seed);
        let env = EnvSettings::paper(task);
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
            if self.trajectories == 0 || self.trajectories as u64 > DEMO_SEED_STRIDE {
                return Err(bad(format!("N must be 1..={DEMO_SEED_STRIDE}")));
            }
            if !plain && self.env.train_envs.is_empty() {
                return Err(bad("no training environment".into()));
            }
        }
        Ok(())
    }
}

/// FNV-1a 64 (16 hex digits) of the bytes of `task`'s shipped expert file
/// (`experts/<task>.json`, built into the binary), if it has one.
pub fn expert_fingerprint(task: Task) -> Option<String> {
    // Hashed once per process: every job of a plan carries it, and
    // validation checks it again (a plan has over a thousand jobs).
    static FINGERPRINTS: OnceLock<Vec<(Task, Option<String>)>> = OnceLock::new();
    let all = FINGERPRINTS.get_or_init(|| {
        Task::ALL
            .into_iter()
            .map(|t| {
                let fingerprint =
                    crate::expert::shipped::json(t).map(|text| format!("{:016x}", hash::fnv1a64(text.as_bytes())));
                (t, fingerprint)
            })
            .collect()
    });
    all.iter().find(|(t, _)| *t == task).and_then(|(_, f)| f.clone())
}

/// Steps of each rollout of [`dynamics_fingerprint`]. Under random actions
/// that is about 25 CartPole episodes, about 5 LunarLander ones (a crash
/// after about 100 steps) and one Acrobot episode (which runs to its
/// 500-step limit).
pub const FINGERPRINT_STEPS: usize = 500;

/// What `env`'s environments do in this build, as FNV-1a 64 (16 hex
/// digits): for the plain task, then each distinct environment index `env`
/// names (training, unseen, selection) in ascending order, a fixed rollout of
/// [`FINGERPRINT_STEPS`] steps (reset with seed 0, uniform random actions
/// from a generator seeded with 0, unseeded resets at episode ends) whose
/// observations, rewards and episode-end flags are hashed bit for bit.
///
/// A job's configuration names its environments, not the code that
/// simulates them; this names the code's behaviour. Equal fingerprints do
/// not prove equal dynamics (a change that shows only in states the
/// rollouts never reach goes unseen), but a change to the physics, the
/// reward or the injection almost always moves some bit of the 2,000 steps
/// of the paper's settings (the plain task and environments 0, 1 and 3).
/// The bits are those of this platform: the tasks call the system maths
/// library (as numpy does, for parity with gymnasium), so a platform whose
/// library rounds differently simulates another world, gets another
/// fingerprint, and does not share a cache with this one. Computed once per
/// settings and process.
pub fn dynamics_fingerprint(env: &EnvSettings) -> Result<String, ReproduceError> {
    static MEMO: Mutex<Vec<(EnvSettings, String)>> = Mutex::new(Vec::new());
    let mut memo = MEMO.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some((_, fingerprint)) = memo.iter().find(|(settings, _)| settings == env) {
        return Ok(fingerprint.clone());
    }
    let mut indices: Vec<u32> = env.train_envs.iter().chain(&env.unseen_envs).copied().collect();
    indices.extend(env.selection_env);
    indices.sort_unstable();
    indices.dedup();
    let mut h = hash::Fnv1a64::new();
    for env_index in std::iter::once(None).chain(indices.into_iter().map(Some)) {
        let spec = EnvSpec {
            env_index,
            ..env.family.clone()
        };
        fingerprint_rollout(&spec, &mut h).map_err(|source| ReproduceError::Env {
            task: env.family.task.id(),
            env_index,
            source,
        })?;
    }
    let fingerprint = format!("{:016x}", h.finish());
    memo.push((env.clone(), fingerprint.clone()));
    Ok(fingerprint)
}

/// Feeds one rollout of [`dynamics_fingerprint`] into `h`.
fn fingerprint_rollout(spec: &EnvSpec, h: &mut hash::Fnv1a64) -> Result<(), EnvError> {
    fn write_obs(h: &mut hash::Fnv1a64, obs: &[f32]) {
        for x in obs {
            h.write(&x.to_bits().to_le_bytes());
        }
    }
    let mut env = ibc_envs::make(spec)?;
    let space = env.action_space().clone();
    let mut rng = Pcg64::from_seed(0);
    let mut continuous = match &space {
        Space::Box(b) => vec![0.0; b.dim()],
        Space::Discrete(_) => Vec::new(),
    };
    let (obs, _) = env.reset(Some(0), &ResetOptions::default())?;
    write_obs(h, obs);
    for _ in 0..FINGERPRINT_STEPS {
        let step = match &space {
            Space::Discrete(d) => env.step(Action::Discrete(d.sample(&mut rng)))?,
            Space::Box(b) => {
                b.sample_into(&mut rng, &mut continuous);
                env.step(Action::Continuous(&continuous))?
            }
        };
        write_obs(h, step.obs);
        h.write(&step.reward.to_bits().to_le_bytes());
        h.write(&[u8::from(step.terminated), u8::from(step.truncated)]);
        if step.terminated || step.truncated {
            let (obs, _) = env.reset(None, &ResetOptions::default())?;
            write_obs(h, obs);
        }
    }
    Ok(())
}

/// The size of a sweep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Profile {
    /// CI-sized: a few N per task, 2 seeds, 3,000 updates, 20 evaluation
    /// episodes; what README runs (wall time in BENCHMARKS.md).
    Quick,
    /// SPEC §6: every N of the paper's x-axes, 10 seeds, the methods'
    /// default configurations (10k updates), 100 evaluation episodes.
    Full,
}

/// The numbers a [`Profile`] fixes.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileSettings {
    /// Trajectories per training environment, per task.
    pub trajectories: Vec<(Task, Vec<usize>)>,
    /// Seeds of every (method, N).
    pub seeds: Vec<u64>,
    /// Evaluation episodes per environment.
    pub eval_episodes: usize,
    /// Adam updates of every learner (`None`: the method's default).
    pub updates: Option<usize>,
    /// Evaluation episodes of the expert and random reference lines.
    pub reference_episodes: usize,
    /// The ablations' N (CartPole; the paper's Table 2 used 5).
    pub ablation_trajectories: usize,
    /// Fig. 5 (left): latent dims tried.
    pub ablation_latent_dims: Vec<usize>,
    /// Fig. 5 (right): count-rule thresholds T tried.
    pub ablation_thresholds: Vec<usize>,
}

/// The tasks of the paper.
pub const TASKS: [Task; 3] = [Task::CartPole, Task::Acrobot, Task::LunarLander];

impl Profile {
    /// The settings of this profile.
    pub fn settings(self) -> ProfileSettings {
        match self {
            Profile::Quick => ProfileSettings {
                trajectories: vec![
                    (Task::CartPole, vec![1, 5, 20]),
                    (Task::Acrobot, vec![1, 5, 10]),
                    (Task::LunarLander, vec![4, 16, 64]),
                ],
                seeds: vec![0, 1],
                eval_episodes: 20,
                updates: Some(3_000),
                reference_episodes: 100,
                ablation_trajectories: 5,
                ablation_latent_dims: vec![4, 8],
                ablation_thresholds: vec![1, 2, 3],
            },
            Profile::Full => ProfileSettings {
                trajectories: vec![
                    (Task::CartPole, vec![1, 2, 5, 10, 20, 50]),
                    (Task::Acrobot, vec![1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 20]),
                    (Task::LunarLander, vec![2, 4, 8, 16, 32, 64, 128]),
                ],
                seeds: (0..10).collect(),
                eval_episodes: 100,
                updates: None,
                reference_episodes: 100,
                ablation_trajectories: 5,
                ablation_latent_dims: vec![4, 5, 6, 7, 8, 10, 12],
                ablation_thresholds: vec![1, 2, 3, 4, 5],
            },
        }
    }
}

/// The configuration of `method` in a sweep that caps learners at
/// `updates` Adam updates: the method's defaults, with the updates (and an
/// IRM anneal step, kept at the same fraction of training) scaled. IBC's
/// phase-1 and phase-3 encoder updates are capped at half of `updates`
/// (CI-sized sweeps; the full profile keeps every default).
pub fn method_config(method: Method, updates: Option<usize>) -> MethodConfig {
    let mut config = MethodConfig::default_for(method);
    if let Some(updates) = updates {
        let bc = config.bc_mut();
        let default_updates = bc.updates.max(1);
        bc.updates = updates;
        if let Some(irm) = bc.irm.as_mut() {
            irm.anneal_updates = irm.anneal_updates * updates / default_updates;
        }
        if let MethodConfig::Ibc(ibc) = &mut config {
            let half = (updates / 2).max(1);
            ibc.phase1.updates = ibc.phase1.updates.min(half);
            ibc.phase1.eval_every = ibc.phase1.eval_every.min(ibc.phase1.updates);
            ibc.encoder.updates = ibc.encoder.updates.min(half);
        }
    }
    config
}

/// The main series of the sweep: `(label, config, plain)` for the oracle
/// (`bc-plain`: BC on the plain task) and every method of `methods`
/// (default: [`Method::ALL`]), in that order.
pub fn main_series(methods: &[Method], updates: Option<usize>) -> Vec<(String, MethodConfig, bool)> {
    let mut series = vec![("bc-plain".to_string(), method_config(Method::Bc, updates), true)];
    series.extend(
        methods
            .iter()
            .map(|&m| (m.name().to_string(), method_config(m, updates), false)),
    );
    series
}

/// The ablation jobs of Table 2 (NF-iVAE against the factorized iVAE
/// prior) and Fig. 5 (number of latent dims; the count rule's threshold T)
/// on CartPole, as in the paper, at `settings.ablation_trajectories`
/// trajectories, for every seed of the profile. Other tasks have none.
///
/// Every job's `study` names the ablation (`table2-prior`,
/// `fig5-latent-dims`, `fig5-threshold`), its `label` the variant and
/// `study.value` the varied parameter; figures and summary tables follow
/// from them. The IBC jobs of the main series are separate jobs (another
/// label, so another hash), so a study never depends on which methods ran.
pub fn ablation_jobs(task: Task, ns: &[usize], settings: &ProfileSettings) -> Vec<Job> {
    let _ = ns;
    if task != Task::CartPole {
        return Vec::new();
    }
    let n = settings.ablation_trajectories;
    let base = method_config(Method::Ibc, settings.updates);
    let MethodConfig::Ibc(base) = base else {
        return Vec::new();
    };
    let mut variants: Vec<(String, Study, IbcConfig)> = Vec::new();
    for (value, prior, label) in [
        (0.0, PriorKind::NonFactorized, "ibc/nf-ivae"),
        (1.0, PriorKind::Factorized, "ibc/ivae"),
    ] {
        let mut c = (*base).clone();
        c.phase1.prior = prior;
        variants.push((
            label.into(),
            Study {
                name: "table2-prior".into(),
                parameter: "prior (0 = NF-iVAE, 1 = iVAE)".into(),
                value,
            },
            c,
        ));
    }
    // Phase 1's default latent dim is dim(x) of the paper's injection: the
    // variant at that value is IBC's own configuration, so it shares the
    // main series' run at N = 5 (Job::run_hash).
    let default_dims = EnvSettings::paper(task)
        .family
        .with_env_index(0)
        .injection()
        .ok()
        .flatten()
        .map(|injection| injection.obs_dim());
    for &dims in &settings.ablation_latent_dims {
        let mut c = (*base).clone();
        c.phase1.latent_dim = (Some(dims) != default_dims).then_some(dims);
        variants.push((
            format!("ibc/latent-{dims}"),
            Study {
                name: "fig5-latent-dims".into(),
                parameter: "latent dims".into(),
                value: dims as f64,
            },
            c,
        ));
    }
    for &threshold in &settings.ablation_thresholds {
        let mut c = (*base).clone();
        c.parents.rule = ParentRule::Count { alpha: 0.05, threshold };
        variants.push((
            format!("ibc/threshold-{threshold}"),
            Study {
                name: "fig5-threshold".into(),
                parameter: "threshold T (count rule, alpha 0.05)".into(),
                value: threshold as f64,
            },
            c,
        ));
    }
    let mut jobs = Vec::new();
    for (label, study, config) in variants {
        for &seed in &settings.seeds {
            let mut job = Job::learner(
                task,
                &label,
                MethodConfig::Ibc(Box::new(config.clone())),
                false,
                n,
                seed,
                settings.eval_episodes,
            );
            job.study = Some(study.clone());
            jobs.push(job);
        }
    }
    jobs
}

/// Which part of the plan to build.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanOptions {
    /// The profile.
    pub profile: Profile,
    /// Tasks (default [`TASKS`]).
    pub tasks: Vec<Task>,
    /// Methods besides the oracle (default [`Method::ALL`]).
    pub methods: Vec<Method>,
    /// Include the oracle line (BC on the plain task).
    pub oracle: bool,
    /// Include the ablation studies ([`ablation_jobs`]; only when
    /// `methods` has IBC).
    pub ablations: bool,
    /// Replaces the profile's seeds.
    pub seeds: Option<Vec<u64>>,
    /// Replaces the profile's N of every task.
    pub trajectories: Option<Vec<usize>>,
    /// Replaces the profile's Adam updates.
    pub updates: Option<usize>,
    /// Replaces the profile's evaluation episodes (learners and references).
    pub eval_episodes: Option<usize>,
}

impl PlanOptions {
    /// Everything of `profile`.
    pub fn new(profile: Profile) -> Self {
        Self {
            profile,
            tasks: TASKS.to_vec(),
            methods: Method::ALL.to_vec(),
            oracle: true,
            ablations: true,
            seeds: None,
            trajectories: None,
            updates: None,
            eval_episodes: None,
        }
    }
}

/// The jobs of a plan: per task, the expert and random references, then
/// every main series for every N and seed, then the ablations.
pub fn plan(options: &PlanOptions) -> Vec<Job> {
    let mut settings = options.profile.settings();
    if let Some(seeds) = &options.seeds {
        settings.seeds = seeds.clone();
    }
    if let Some(ns) = &options.trajectories {
        for (_, task_ns) in &mut settings.trajectories {
            *task_ns = ns.clone();
        }
    }
    if options.updates.is_some() {
        settings.updates = options.updates;
    }
    if let Some(k) = options.eval_episodes {
        settings.eval_episodes = k;
        settings.reference_episodes = k;
    }
    let mut jobs = Vec::new();
    for &task in &options.tasks {
        let ns: &[usize] = settings
            .trajectories
            .iter()
            .find(|(t, _)| *t == task)
            .map(|(_, ns)| ns.as_slice())
            .unwrap_or(&[]);
        for policy in [JobPolicy::Expert, JobPolicy::Random] {
            jobs.push(Job::reference(task, policy, settings.reference_episodes));
        }
        for (label, config, plain) in main_series(&options.methods, settings.updates) {
            if plain && !options.oracle {
                continue;
            }
            for &n in ns {
                for &seed in &settings.seeds {
                    jobs.push(Job::learner(
                        task,
                        &label,
                        config.clone(),
                        plain,
                        n,
                        seed,
                        settings.eval_episodes,
                    ));
                }
            }
        }
        // The ablations are IBC's: only when IBC is among the methods.
        if options.ablations && options.methods.contains(&Method::Ibc) {
            jobs.extend(ablation_jobs(task, ns, &settings));
        }
    }
    jobs
}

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rollout::SELECTION_SEED;

    #[test]
    fn quick_updates_scale_the_irm_anneal_step() {
        let c = method_config(Method::BcIrm, Some(3_000));
        assert_eq!(c.bc().updates, 3_000);
        let irm = c.bc().irm.as_ref().unwrap();
        assert_eq!(irm.anneal_updates, 1_500);
        assert_eq!(
            method_config(Method::BcIrm, None),
            MethodConfig::default_for(Method::BcIrm)
        );
        assert_eq!(method_config(Method::Ccil, Some(10)).bc().updates, 10);
    }

    #[test]
    fn demonstration_seeds_avoid_evaluation_and_selection_seeds() {
        let full = Profile::Full.settings();
        let max_n = full.trajectories.iter().flat_map(|(_, ns)| ns).max().copied().unwrap() as u64;
        assert!(demo_seed(0) >= full.eval_episodes as u64);
        assert!(demo_seed(MAX_SEED) + DEMO_SEED_STRIDE <= SELECTION_SEED);
        assert!(max_n <= DEMO_SEED_STRIDE);
        let mut job = Job::learner(Task::CartPole, "bc", method_config(Method::Bc, None), false, 5, 0, 10);
        assert!(job.validate().is_ok());
        job.seed = MAX_SEED + 1;
        assert!(job.validate().is_err());
        job.seed = 0;
        job.trajectories = 0;
        assert!(job.validate().is_err());
    }

    #[test]
    fn learner_jobs_carry_their_seed_in_the_config() {
        let job = Job::learner(
            Task::Acrobot,
            "ccil",
            method_config(Method::Ccil, None),
            false,
            2,
            7,
            10,
        );
        let JobPolicy::Learner { config, plain } = &job.policy else {
            panic!("not a learner job");
        };
        assert_eq!(config.bc().seed, 7);
        assert!(!plain && !job.on_plain_task());
        let back: Job = serde_json::from_value(job.to_value().unwrap()).unwrap();
        assert_eq!(back, job);
    }
}
