//! `ibc reproduce`: the paper's experiments as a plan of jobs, each cached
//! by a stable content hash, run in parallel, then summarized in one
//! results folder.
//!
//! - A [`Job`] is one run: a task, a method (a label and a
//!   [`MethodConfig`](crate::methods::MethodConfig), or a reference policy: the expert or uniform random
//!   actions), the number of trajectories N per training environment, a
//!   seed, the evaluation episodes, the environment settings, the
//!   [`expert_fingerprint`] of the expert it depends on and the
//!   [`dynamics_fingerprint`] of its environments as the build simulates
//!   them and, for a learner, the [`learner_fingerprint`] of how the build
//!   trains networks. Its
//!   [`Job::hash`] is [`hash::content_hash`] of its JSON (FNV-1a 64 of the
//!   canonical text, 16 hex digits).
//! - A [`Profile`] is a plan's size: [`Profile::Quick`] (CI-sized, what
//!   README runs) or [`Profile::Full`] (`docs/reproduce.md`); a
//!   [`Protocol`] is what it measures: [`Protocol::Paper`] (training
//!   environments 0 and 1, the unseen environment 3, shared
//!   demonstrations, the paper's ablations) or [`Protocol::Panel`] (a panel
//!   of unseen environments, 2 to 21 by default, every run scored in each,
//!   distinct demonstrations, CCIL's selection in each environment it is
//!   scored in, and the study over the number of training environments).
//!   [`plan`] lists a plan's jobs.
//! - [`run_sweep`] runs the jobs that have no valid cache file
//!   `<out>/jobs/<hash>.json` ([`cache`]), in parallel on rayon, and
//!   returns every job's record; [`report::write_outputs`] writes
//!   results.csv, results.json, summary.md and the figures
//!   ([`figures`]). [`cached_part`] runs nothing: it collects the jobs
//!   already cached, and [`report::write_partial_outputs`] writes the same
//!   folder from them, saying how much of the plan is missing.
//! - [`benchmark`] opens one cell of a plan to a method from outside the
//!   project: the cell's exact demonstrations, and the scoring of any
//!   batched policy on the cell's environments, evaluation seeds and
//!   normalization.
//!
//! Seeds. Job `seed` s fixes everything random in it: the learner's seed
//! (`BcConfig::seed = s`: initialization, minibatches, masks) and its
//! demonstrations, episodes `i = 0..N` of the shipped expert on the true
//! state reset with seed [`demo_seed`]`(s) + i` (the same raw trajectories
//! in every training environment, and on the plain task for the oracle),
//! or, with distinct demonstrations, the training environment at position
//! p resets with [`distinct_demo_seed`]`(s, p) + i`. The demonstrations of every N for one (task, seed) are the first N of
//! one rollout of the largest N, generated once in memory and shared by the
//! jobs that need them. Evaluation episode `i` resets with seed
//! [`EVAL_SEED`](crate::policy::EVAL_SEED)` + i` for every job, so methods are compared on the same
//! start states. A job's result depends on the job alone, not on the
//! thread count nor on which other jobs run.

pub mod aggregate;
pub mod benchmark;
pub mod cache;
mod error;
pub mod figures;
mod fingerprint;
pub mod hash;
mod job;
mod outcome;
mod plan;
pub mod report;
mod run;

pub use error::ReproduceError;
pub use fingerprint::{EnvSettings, FINGERPRINT_STEPS, dynamics_fingerprint, expert_fingerprint, learner_fingerprint};
pub use job::{
    DEMO_SEED_BASE, DEMO_SEED_STRIDE, DISTINCT_DEMO_SEED_BASE, Job, JobPolicy, MAX_SEED, MAX_TRAIN_ENVS, Study,
    demo_seed, distinct_demo_seed,
};
pub use outcome::{EnvRole, EnvScore, JobOutcome, JobRecord, Timings};
pub use plan::{
    DEFAULT_PANEL, ENTANGLED_STUDY, IBC_PHASES, IBC_PHASES_STUDY, INVARIANT_ENCODER_SERIES, LATENT_ENCODER_SERIES,
    LUNAR_LANDER_PHASES_TRAJECTORIES, PAPER_PHASE_3_SERIES, PlanError, PlanOptions, Profile, ProfileSettings, Protocol,
    TASKS, TRAIN_ENVS_METHODS, TRAIN_ENVS_STUDY, ablation_jobs, entangled_study, extra_train_envs, ibc_phases_study,
    main_series, method_config, plan, train_envs_study,
};
pub use run::{
    CachedPart, SweepOptions, SweepReport, cached_part, job_demonstrations, reference_evaluation, run_sweep,
    run_sweep_with_progress,
};
