//! The plan of a sweep: the [`Profile`]s (quick and full), the
//! configuration of every method in them, the main series and the
//! ablations, and [`plan`], which lists a profile's jobs.

use ibc_envs::Task;
use serde::{Deserialize, Serialize};

use super::fingerprint::EnvSettings;
use super::job::{Job, JobPolicy, Study};
use crate::methods::ibc::IbcConfig;
use crate::methods::ibc::nfivae::PriorKind;
use crate::methods::ibc::parents::ParentRule;
use crate::methods::{Method, MethodConfig};

/// The size of a sweep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Profile {
    /// CI-sized: a few N per task, 2 seeds, 3,000 updates, 20 evaluation
    /// episodes; what README runs (wall time in BENCHMARKS.md).
    Quick,
    /// The paper's protocol (`docs/reproduce.md`): every N of its x-axes,
    /// 10 seeds, the methods' default configurations (10k updates), 100 evaluation episodes.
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
        let default_updates = config.updates().max(1);
        config.set_updates(updates);
        if let Some(irm) = config.irm_mut() {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiments::job::{DEMO_SEED_STRIDE, MAX_SEED, demo_seed};
    use crate::policy::SELECTION_SEED;

    #[test]
    fn quick_updates_scale_the_irm_anneal_step() {
        let c = method_config(Method::BcIrm, Some(3_000));
        assert_eq!(c.updates(), 3_000);
        let irm = c.irm().unwrap();
        assert_eq!(irm.anneal_updates, 1_500);
        assert_eq!(
            method_config(Method::BcIrm, None),
            MethodConfig::default_for(Method::BcIrm)
        );
        assert_eq!(method_config(Method::Ccil, Some(10)).updates(), 10);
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
        assert_eq!(config.seed(), 7);
        assert!(!plain && !job.on_plain_task());
        let back: Job = serde_json::from_value(job.to_value().unwrap()).unwrap();
        assert_eq!(back, job);
    }
}
