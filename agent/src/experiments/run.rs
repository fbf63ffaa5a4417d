//! Running a plan: cache look-ups, shared demonstrations, parallel jobs.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use ibc_envs::{EnvSpec, make};
use rayon::prelude::*;
use serde_json::Value;

use super::{
    EnvRole, EnvScore, Job, JobOutcome, JobPolicy, JobRecord, ReproduceError, Timings, cache, demo_seed,
    distinct_demo_seed, hash,
};
use crate::data::Demonstrations;
use crate::data::LearnError;
use crate::data::{Dataset, DemoMode};
use crate::experts::shipped;
use crate::methods::ccil::{self, CcilConfig, GraphSelection};
use crate::methods::{MethodConfig, Trained, demonstrations, train_with_progress};
use crate::policy::RandomPolicy;
use crate::policy::{EVAL_SEED, EvalSummary, evaluate, evaluate_parallel};
use crate::policy::{LearnedPolicy, PolicyCheckpoint, PolicyInput};
use crate::progress::{Progress, Silent};

/// How to run a sweep.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// The results folder (job files under `jobs/`).
    pub out: PathBuf,
    /// Worker threads (`None`: all cores); results do not depend on it.
    pub threads: Option<usize>,
    /// Recorded in the policies' `command` field.
    pub command: String,
}

/// What a sweep did.
#[derive(Debug, Clone)]
pub struct SweepReport {
    /// Every job of the plan with its outcome, in plan order (duplicates
    /// of a hash once).
    pub records: Vec<JobRecord>,
    /// Hashes of the jobs that ran now.
    pub executed: Vec<String>,
    /// How many jobs came from the cache.
    pub cached: usize,
    /// Hashes of the jobs that took the outcome of another job with the
    /// same [`Job::run_hash`] (cached, in the plan or not, or run now)
    /// instead of running.
    pub shared: Vec<String>,
    /// Jobs whose cache file could not be used, with the reason; they ran
    /// again.
    pub reruns: Vec<(String, String)>,
    /// Wall time of the sweep.
    pub wall_seconds: f64,
}

/// The key of one set of shared demonstrations: everything they depend on.
fn demo_key(job: &Job, plain: bool) -> Result<String, ReproduceError> {
    let env = serde_json::to_value((&job.env.family, &job.env.train_envs, job.env.demos))
        .map_err(|e| ReproduceError::Output(e.to_string()))?;
    Ok(format!(
        "{:?}/{}/{}/{}",
        job.task,
        plain,
        job.seed,
        hash::canonical_json(&env)
    ))
}

/// The demonstrations every pending learner job needs: per key, the
/// largest N of its jobs, generated once.
struct DemoRequest {
    job: Job,
    plain: bool,
    episodes: usize,
}

fn failed(job: &Job, hash: &str, reason: impl ToString) -> ReproduceError {
    ReproduceError::JobFailed {
        hash: hash.to_string(),
        what: job.describe(),
        reason: reason.to_string(),
    }
}

fn generate(request: &DemoRequest) -> Result<Vec<Dataset>, ReproduceError> {
    let job = &request.job;
    let fail = |e: &dyn std::fmt::Display| failed(job, "demonstrations", e);
    let mut expert = shipped::load(job.task).map_err(|e| fail(&e))?.policy();
    if request.plain || job.env.demos == DemoMode::Shared {
        let indices: &[u32] = if request.plain { &[] } else { &job.env.train_envs };
        return demonstrations(
            &job.env.family,
            indices,
            request.episodes,
            demo_seed(job.seed),
            DemoMode::Shared,
            &mut expert,
        )
        .map_err(|e| fail(&e));
    }
    // Distinct: each environment its own block of seeds, so that N's
    // episodes are a prefix of any larger N's.
    let mut datasets = Vec::with_capacity(job.env.train_envs.len());
    for (position, &e) in job.env.train_envs.iter().enumerate() {
        let seed = distinct_demo_seed(job.seed, position);
        let one = demonstrations(
            &job.env.family,
            &[e],
            request.episodes,
            seed,
            DemoMode::Shared,
            &mut expert,
        )
        .map_err(|e| fail(&e))?;
        datasets.extend(one);
    }
    Ok(datasets)
}

fn score(env_index: Option<u32>, role: EnvRole, summary: &EvalSummary) -> EnvScore {
    EnvScore {
        env_index,
        role,
        mean: summary.mean,
        std: summary.std,
        returns: summary.returns(),
        graph: None,
    }
}

fn plain_spec(job: &Job) -> EnvSpec {
    EnvSpec {
        env_index: None,
        ..job.env.family.clone()
    }
}

/// The demonstrations a learner job trains on, generated as a sweep
/// generates them: its N episodes per training environment (on the plain
/// task for the oracle). Refuses a reference job.
pub fn job_demonstrations(job: &Job) -> Result<Vec<Dataset>, ReproduceError> {
    let JobPolicy::Learner { plain, .. } = &job.policy else {
        return Err(failed(
            job,
            "demonstrations",
            "a reference policy has no demonstrations",
        ));
    };
    job.validate()?;
    generate(&DemoRequest {
        job: job.clone(),
        plain: *plain,
        episodes: job.trajectories,
    })
}

/// The evaluation of a reference job (the expert or uniform random actions)
/// on the plain task, as a sweep runs it. Refuses a learner job.
pub fn reference_evaluation(job: &Job) -> Result<EvalSummary, ReproduceError> {
    let fail = |e: &dyn std::fmt::Display| failed(job, "reference", e);
    let spec = plain_spec(job);
    match job.policy {
        JobPolicy::Expert => {
            let policy = shipped::load(job.task).map_err(|e| fail(&e))?.policy();
            evaluate_parallel(&spec, &policy, job.eval_episodes, EVAL_SEED)
        }
        JobPolicy::Random => {
            // One stream across the episodes, as `ibc rollout --policy random`.
            let mut env = make(&spec).map_err(|e| fail(&e))?;
            let mut policy = RandomPolicy::new(env.action_space().clone(), job.seed);
            evaluate(env.as_mut(), &mut policy, job.eval_episodes, EVAL_SEED)
        }
        JobPolicy::Learner { .. } => return Err(fail(&"a learner job is not a reference")),
    }
    .map_err(|e| fail(&e))
}

/// Runs one job with its demonstrations (`None` for reference policies).
fn run_job(job: &Job, hash: &str, demos: Option<&[Dataset]>, command: &str) -> Result<JobOutcome, ReproduceError> {
    let fail = |e: &dyn std::fmt::Display| failed(job, hash, e);
    let episodes = job.eval_episodes;
    match &job.policy {
        JobPolicy::Expert | JobPolicy::Random => {
            let start = Instant::now();
            let summary = reference_evaluation(job).map_err(|e| match e {
                ReproduceError::JobFailed { reason, .. } => fail(&reason),
                other => other,
            })?;
            Ok(JobOutcome {
                scores: vec![score(None, EnvRole::Plain, &summary)],
                train: Value::Null,
                timings: Timings {
                    train_seconds: 0.0,
                    eval_seconds: start.elapsed().as_secs_f64(),
                },
                same_run_as: None,
            })
        }
        JobPolicy::Learner { config, plain } => {
            let datasets = demos.ok_or_else(|| fail(&"no demonstrations were generated"))?;
            let refs: Vec<&Dataset> = datasets.iter().collect();
            let start = Instant::now();
            let demos = Demonstrations::from_datasets(&refs, Some(job.trajectories)).map_err(|e| fail(&e))?;
            let mut env = job.env.family.clone();
            env.env_index = if *plain {
                None
            } else {
                job.env.train_envs.first().copied()
            };
            let targets: Vec<(Option<u32>, EnvRole)> = if *plain {
                vec![(None, EnvRole::Plain)]
            } else {
                let training = job.env.train_envs.iter().map(|&e| (Some(e), EnvRole::Training));
                let unseen = job.env.unseen_envs.iter().map(|&e| (Some(e), EnvRole::Unseen));
                training.chain(unseen).collect()
            };
            // Selecting in every scored environment: the first one's
            // selection is the training run's own.
            let per_env = !*plain && job.env.select_in_eval_env;
            let selection = match (*plain, per_env) {
                (true, _) => None,
                (false, true) => targets.first().and_then(|t| t.0),
                (false, false) => job.env.selection_env,
            };
            let Trained { checkpoint, report } =
                train_with_progress(&demos, config, Some(&env), selection, command, &Silent).map_err(|e| fail(&e))?;
            let train_seconds = start.elapsed().as_secs_f64();
            let start = Instant::now();
            let mut scores = Vec::with_capacity(targets.len());
            for (e, role) in targets {
                let spec = checkpoint.env_spec(e).unwrap_or_else(|| env.clone());
                let (policy, graph) = match config {
                    MethodConfig::Ccil(c) if per_env => {
                        selected_in(&checkpoint, c, &spec, selection == e).map_err(|e| fail(&e))?
                    }
                    _ => (checkpoint.policy(), None),
                };
                let summary = evaluate_parallel(&spec, &policy, episodes, EVAL_SEED).map_err(|e| fail(&e))?;
                scores.push(EnvScore {
                    graph,
                    ..score(e, role, &summary)
                });
            }
            Ok(JobOutcome {
                scores,
                train: report.headline().to_value(),
                timings: Timings {
                    train_seconds,
                    eval_seconds: start.elapsed().as_secs_f64(),
                },
                same_run_as: None,
            })
        }
    }
}

/// CCIL's policy for environment `spec` when it selects in every
/// environment it is scored in: the training run's graph when `spec` is
/// where that run selected (`trained_here`), else a new selection in
/// `spec` with the same budget, seeds and network; with the graph.
fn selected_in(
    checkpoint: &PolicyCheckpoint,
    config: &CcilConfig,
    spec: &EnvSpec,
    trained_here: bool,
) -> Result<(LearnedPolicy, Option<Vec<bool>>), LearnError> {
    let GraphSelection::PolicyExecution(pe) = &config.selection else {
        return Ok((checkpoint.policy(), None));
    };
    let graph = match (&checkpoint.input, trained_here) {
        (PolicyInput::Graph { mask }, true) => mask.clone(),
        _ => ccil::select_graph(&checkpoint.net, checkpoint.obs_dim, pe, spec, config.bc.seed, &Silent)?.graph,
    };
    let input = PolicyInput::Graph { mask: graph.clone() };
    Ok((
        LearnedPolicy::new(checkpoint.net.clone(), input, checkpoint.obs_dim),
        Some(graph),
    ))
}

/// Every job validated with its hash, in plan order, each hash once.
fn validated(jobs: &[Job]) -> Result<Vec<(String, &Job)>, ReproduceError> {
    let mut seen = HashSet::new();
    let mut planned = Vec::with_capacity(jobs.len());
    for job in jobs {
        job.validate()?;
        let hash = job.hash()?;
        if seen.insert(hash.clone()) {
            planned.push((hash, job));
        }
    }
    Ok(planned)
}

/// `source`'s outcome as the record of `job` (same run hash): marked with
/// the job that ran it, unless that is `job` itself.
fn copy_of(source: &JobRecord, hash: &str, job: &Job) -> JobRecord {
    let ran = source
        .outcome
        .same_run_as
        .clone()
        .unwrap_or_else(|| source.hash.clone());
    JobRecord {
        hash: hash.to_string(),
        job: job.clone(),
        outcome: JobOutcome {
            same_run_as: (ran != hash).then_some(ran),
            ..source.outcome.clone()
        },
    }
}

/// The part of a plan that is already in a results folder's cache.
#[derive(Debug, Clone)]
pub struct CachedPart {
    /// The cached jobs' records, in plan order (duplicates of a hash once),
    /// with those that [`run_sweep`] would copy from a cached job of the
    /// same [`Job::run_hash`].
    pub records: Vec<JobRecord>,
    /// How many of `records` are such copies (not stored).
    pub shared: usize,
    /// Hashes of the jobs without a job file.
    pub missing: Vec<String>,
    /// Jobs whose job file cannot be used, with the reason ([`run_sweep`]
    /// would run them again).
    pub unusable: Vec<(String, String)>,
}

impl CachedPart {
    /// Jobs of the plan not in [`CachedPart::records`].
    pub fn not_cached(&self) -> usize {
        self.missing.len() + self.unusable.len()
    }
}

/// Looks every job of `jobs` up in `out`'s cache and runs none: what a
/// sweep has finished so far (say, while a cluster is still filling the
/// cache), for [`super::report::write_partial_outputs`].
pub fn cached_part(jobs: &[Job], out: &Path) -> Result<CachedPart, ReproduceError> {
    let planned = validated(jobs)?;
    let mut found: BTreeMap<String, Result<JobRecord, String>> = BTreeMap::new();
    let mut runs: BTreeMap<String, String> = BTreeMap::new();
    for (hash, job) in &planned {
        match cache::load(out, hash)? {
            Some(Ok(record)) => {
                runs.entry(job.run_hash()?).or_insert_with(|| hash.clone());
                found.insert(hash.clone(), Ok(record));
            }
            Some(Err(fault)) => {
                let why = format!("{}: {fault}", cache::job_path(out, hash).display());
                found.insert(hash.clone(), Err(why));
            }
            None => {}
        }
    }
    let missing: Vec<(String, &Job)> = planned
        .iter()
        .filter(|(hash, _)| !found.contains_key(hash))
        .map(|(hash, job)| (hash.clone(), *job))
        .collect();
    for (run, record) in unplanned_twins(&planned, &missing, out)? {
        if let std::collections::btree_map::Entry::Vacant(slot) = runs.entry(run) {
            slot.insert(record.hash.clone());
            found.insert(record.hash.clone(), Ok(record));
        }
    }
    let mut part = CachedPart {
        records: Vec::new(),
        shared: 0,
        missing: Vec::new(),
        unusable: Vec::new(),
    };
    for (hash, job) in &planned {
        match found.get(hash) {
            Some(Ok(record)) => part.records.push(record.clone()),
            Some(Err(why)) => part.unusable.push((hash.clone(), why.clone())),
            None => match runs.get(&job.run_hash()?).and_then(|source| found.get(source)) {
                Some(Ok(source)) => {
                    part.records.push(copy_of(source, hash, job));
                    part.shared += 1;
                }
                _ => part.missing.push(hash.clone()),
            },
        }
    }
    Ok(part)
}

/// Runs every job of `jobs` that has no usable cache file under
/// `options.out`, in parallel, writing each job file as soon as its job
/// finishes (so an interrupted sweep resumes where it stopped). A job with
/// the [`Job::run_hash`] of another (in the plan, or cached under
/// `options.out` from another plan or `--job`) takes that one's outcome
/// (marked [`JobOutcome::same_run_as`]) instead of running. Returns
/// every job's record; when jobs fail, the others are still cached and the
/// error lists the failures.
pub fn run_sweep(jobs: &[Job], options: &SweepOptions) -> Result<SweepReport, ReproduceError> {
    run_sweep_with_progress(jobs, options, &Silent)
}

/// [`run_sweep`], reporting to `progress`: one stage of as many steps as
/// jobs run, a step per finished job (the message names it). The records
/// do not depend on the sink.
pub fn run_sweep_with_progress(
    jobs: &[Job],
    options: &SweepOptions,
    progress: &dyn Progress,
) -> Result<SweepReport, ReproduceError> {
    let start = Instant::now();
    let planned = validated(jobs)?;
    let Lookup {
        mut done,
        pending,
        reruns,
    } = look_up(&planned, &options.out)?;
    let cached = done.len();
    // Twins outside the plan stand for runs too; `records` keeps only the
    // plan's jobs.
    for (_, record) in unplanned_twins(&planned, &pending, &options.out)? {
        done.entry(record.hash.clone()).or_insert(record);
    }
    let (pending, copies) = share_runs(&done, pending)?;
    let requests = demo_requests(&pending)?;

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(options.threads.unwrap_or(0))
        .build()
        .map_err(|e| ReproduceError::Threads(e.to_string()))?;
    progress.begin("jobs", pending.len() as u64);
    let results = pool.install(|| run_pending(&requests, &pending, options, progress));
    let mut executed = Vec::new();
    let mut errors = Vec::new();
    for result in results {
        match result {
            Ok(record) => {
                executed.push(record.hash.clone());
                done.insert(record.hash.clone(), record);
            }
            Err(e) => errors.push(e),
        }
    }
    let mut shared = Vec::with_capacity(copies.len());
    for (hash, job, source) in copies {
        let Some(record) = done.get(&source).map(|r| copy_of(r, &hash, job)) else {
            errors.push(failed(job, &hash, format!("its run is job {source}'s, which failed")));
            continue;
        };
        cache::store(&options.out, &record)?;
        shared.push(hash.clone());
        done.insert(hash, record);
    }
    if !errors.is_empty() {
        return Err(ReproduceError::Failed(errors));
    }
    let records = planned.iter().filter_map(|(hash, _)| done.remove(hash)).collect();
    Ok(SweepReport {
        records,
        executed,
        cached,
        shared,
        reruns,
        wall_seconds: start.elapsed().as_secs_f64(),
    })
}

/// The planned jobs split by their cache files.
struct Lookup<'a> {
    /// Records of the jobs whose file is usable.
    done: BTreeMap<String, JobRecord>,
    /// Jobs without a usable file.
    pending: Vec<(String, &'a Job)>,
    /// Jobs whose file is unusable, with the reason.
    reruns: Vec<(String, String)>,
}

/// Looks every planned job up in `out`'s cache.
fn look_up<'a>(planned: &[(String, &'a Job)], out: &Path) -> Result<Lookup<'a>, ReproduceError> {
    let mut lookup = Lookup {
        done: BTreeMap::new(),
        pending: Vec::new(),
        reruns: Vec::new(),
    };
    for (hash, job) in planned {
        match cache::load(out, hash)? {
            Some(Ok(record)) => {
                lookup.done.insert(hash.clone(), record);
            }
            Some(Err(fault)) => {
                lookup.reruns.push((
                    hash.clone(),
                    format!("{}: {fault}", cache::job_path(out, hash).display()),
                ));
                lookup.pending.push((hash.clone(), job));
            }
            None => lookup.pending.push((hash.clone(), job)),
        }
    }
    Ok(lookup)
}

/// The cached records outside the plan that compute what a job of
/// `pending` computes (same run hash), by run hash.
fn unplanned_twins(
    planned: &[(String, &Job)],
    pending: &[(String, &Job)],
    out: &Path,
) -> Result<BTreeMap<String, JobRecord>, ReproduceError> {
    let hashes: HashSet<&str> = planned.iter().map(|(hash, _)| hash.as_str()).collect();
    let wanted = pending
        .iter()
        .map(|(_, job)| job.run_hash())
        .collect::<Result<HashSet<_>, _>>()?;
    cache::twins(out, &hashes, &wanted)
}

/// A job with its hash.
type Hashed<'a> = (String, &'a Job);

/// A pending job to copy: its hash, the job and the hash of the job whose
/// outcome it takes.
type SharedRun<'a> = (String, &'a Job, String);

/// The pending jobs that must run, and those that compute what another job
/// computes (same run hash: they differ only in label and study), which
/// take that job's outcome instead of running again.
fn share_runs<'a>(
    done: &BTreeMap<String, JobRecord>,
    pending: Vec<(String, &'a Job)>,
) -> Result<(Vec<Hashed<'a>>, Vec<SharedRun<'a>>), ReproduceError> {
    let mut runs: BTreeMap<String, String> = BTreeMap::new();
    for (hash, record) in done {
        runs.entry(record.job.run_hash()?).or_insert_with(|| hash.clone());
    }
    let mut copies: Vec<SharedRun<'a>> = Vec::new();
    let mut to_run: Vec<(String, &Job)> = Vec::with_capacity(pending.len());
    for (hash, job) in pending {
        match runs.entry(job.run_hash()?) {
            std::collections::btree_map::Entry::Occupied(source) => copies.push((hash, job, source.get().clone())),
            std::collections::btree_map::Entry::Vacant(slot) => {
                slot.insert(hash.clone());
                to_run.push((hash, job));
            }
        }
    }
    Ok((to_run, copies))
}

/// One demonstration rollout per key, of the largest N that needs it.
fn demo_requests(pending: &[(String, &Job)]) -> Result<BTreeMap<String, DemoRequest>, ReproduceError> {
    let mut requests: BTreeMap<String, DemoRequest> = BTreeMap::new();
    for (_, job) in pending {
        if let JobPolicy::Learner { plain, .. } = &job.policy {
            let key = demo_key(job, *plain)?;
            let entry = requests.entry(key).or_insert_with(|| DemoRequest {
                job: (*job).clone(),
                plain: *plain,
                episodes: 0,
            });
            entry.episodes = entry.episodes.max(job.trajectories);
        }
    }
    Ok(requests)
}

/// Generates the demonstrations, then runs and stores every pending job,
/// in parallel on the current rayon pool.
fn run_pending(
    requests: &BTreeMap<String, DemoRequest>,
    pending: &[(String, &Job)],
    options: &SweepOptions,
    progress: &dyn Progress,
) -> Vec<Result<JobRecord, ReproduceError>> {
    progress.message("demonstrations");
    let generated: Vec<(String, Result<Vec<Dataset>, ReproduceError>)> = requests
        .par_iter()
        .map(|(key, request)| (key.clone(), generate(request)))
        .collect();
    let mut demos: BTreeMap<String, Vec<Dataset>> = BTreeMap::new();
    let mut demo_errors = BTreeMap::new();
    for (key, result) in generated {
        match result {
            Ok(d) => {
                demos.insert(key, d);
            }
            Err(e) => {
                demo_errors.insert(key, e.to_string());
            }
        }
    }
    pending
        .par_iter()
        .map(|(hash, job)| {
            let datasets = match &job.policy {
                JobPolicy::Learner { plain, .. } => {
                    let key = demo_key(job, *plain)?;
                    if let Some(e) = demo_errors.get(&key) {
                        return Err(failed(job, hash, e));
                    }
                    demos.get(&key).map(Vec::as_slice)
                }
                _ => None,
            };
            let outcome = run_job(job, hash, datasets, &options.command)?;
            let record = JobRecord {
                hash: hash.clone(),
                job: (*job).clone(),
                outcome,
            };
            cache::store(&options.out, &record)?;
            progress.message(&job.describe());
            progress.advance(1);
            Ok(record)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiments::method_config;
    use crate::policy::Method;
    use ibc_envs::Task;

    /// Distinct demonstrations: each training environment its own
    /// episodes (different true-state rows), environment p's being the
    /// shared rollout of seed `distinct_demo_seed(s, p)`; shared ones: the
    /// same true-state rows in every environment.
    #[test]
    fn distinct_demonstrations_differ_per_environment_and_shared_ones_do_not() {
        use crate::experiments::EnvSettings;
        let true_rows = |datasets: &[Dataset], env: u32| -> Vec<f32> {
            let refs: Vec<&Dataset> = datasets.iter().collect();
            let demos = Demonstrations::from_datasets(&refs, Some(2)).unwrap();
            let d = demos.dim();
            let rows = demos.rows_of_env(env);
            assert!(!rows.is_empty());
            rows.iter()
                .flat_map(|&r| demos.observations()[r as usize * d..r as usize * d + 4].to_vec())
                .collect()
        };
        let shared = Job::learner(Task::CartPole, "bc", method_config(Method::Bc, None), false, 2, 1, 1);
        let request = |job: &Job| DemoRequest {
            job: job.clone(),
            plain: false,
            episodes: 2,
        };
        let s = generate(&request(&shared)).unwrap();
        assert_eq!(true_rows(&s, 0), true_rows(&s, 1));
        let mut distinct = shared.clone();
        distinct.env = EnvSettings::panel(Task::CartPole, vec![0, 1, 22], vec![2, 3]);
        let d = generate(&request(&distinct)).unwrap();
        assert_eq!(d.len(), 3);
        assert_ne!(true_rows(&d, 0), true_rows(&d, 1));
        assert_ne!(true_rows(&d, 1), true_rows(&d, 22));
        assert_ne!(true_rows(&d, 0), true_rows(&s, 0));
        // Environment 1's episodes are the shared rollout of its own seed.
        let mut expert = shipped::load(Task::CartPole).unwrap().policy();
        let alone = demonstrations(
            &distinct.env.family,
            &[1],
            2,
            distinct_demo_seed(1, 1),
            DemoMode::Shared,
            &mut expert,
        )
        .unwrap();
        assert_eq!(alone[0].episodes(), d[1].episodes());
        // The shared mode is the paper's rollout of demo_seed(s): unchanged.
        let paper = demonstrations(
            &shared.env.family,
            &[0, 1],
            2,
            demo_seed(1),
            DemoMode::Shared,
            &mut expert,
        )
        .unwrap();
        assert_eq!(paper.len(), s.len());
        for (a, b) in paper.iter().zip(&s) {
            assert_eq!(a.episodes(), b.episodes());
        }
    }

    /// A job's demonstrations are the first N of a rollout of any larger
    /// N, so its result does not depend on which other jobs share them.
    #[test]
    fn demonstrations_of_n_are_a_prefix_of_any_larger_rollout() {
        let job = Job::learner(Task::CartPole, "bc", method_config(Method::Bc, None), false, 2, 1, 1);
        let mut distinct = job.clone();
        distinct.env = crate::experiments::EnvSettings::panel(Task::CartPole, vec![0, 1], vec![2]);
        for (job, plain) in [(&job, false), (&job, true), (&distinct, false)] {
            let demos = |episodes| {
                let datasets = generate(&DemoRequest {
                    job: job.clone(),
                    plain,
                    episodes,
                })
                .unwrap();
                let refs: Vec<&Dataset> = datasets.iter().collect();
                Demonstrations::from_datasets(&refs, Some(2)).unwrap()
            };
            let (small, large) = (demos(2), demos(4));
            assert_eq!(small.observations(), large.observations(), "plain {plain}");
            assert_eq!(small.actions(), large.actions());
            assert_eq!(small.env_labels(), large.env_labels());
        }
    }
}
