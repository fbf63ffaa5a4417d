//! The plan of a sweep: the [`Profile`]s (quick and full), the
//! configuration of every method in them, the main series and the
//! ablations, and [`plan`], which lists a profile's jobs.

use std::fmt;
use std::str::FromStr;

use ibc_envs::EntangleConfig;
use ibc_envs::Task;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::fingerprint::EnvSettings;
use super::job::{Job, JobPolicy, MAX_TRAIN_ENVS, Study};
use crate::methods::bc::{IrmConfig, PenaltyKind, PenaltySchedule};
use crate::methods::ibc::nfivae::PriorKind;
use crate::methods::ibc::parents::ParentRule;
use crate::methods::ibc::{EncoderInputs, IbcConfig};
use crate::methods::icp::InvarianceSearch;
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

/// What a plan measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Protocol {
    /// The paper's: training environments 0 and 1, shared demonstrations,
    /// every run scored in the one unseen environment 3, CCIL's graph
    /// selected there, and the paper's ablations (Table 2, Fig. 5).
    #[default]
    Paper,
    /// A panel of unseen environments ([`DEFAULT_PANEL`] unless told),
    /// every run scored in each of them with the same evaluation seeds (so
    /// methods compare paired, environment by environment); distinct
    /// demonstrations per training environment; CCIL's graph selected in
    /// each environment it is scored in; and the study over the number of
    /// training environments ([`train_envs_study`]).
    Panel,
}

impl Protocol {
    /// Both protocols.
    pub const ALL: [Protocol; 2] = [Protocol::Paper, Protocol::Panel];

    /// The name on the command line: `paper` or `panel`.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Paper => "paper",
            Protocol::Panel => "panel",
        }
    }
}

impl fmt::Display for Protocol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Protocol {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Protocol::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| format!("unknown protocol {s:?} (paper or panel)"))
    }
}

/// The panel protocol's default unseen environments: the 20 environments
/// 2 to 21.
pub const DEFAULT_PANEL: std::ops::RangeInclusive<u32> = 2..=21;

/// Why a plan's options are refused.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum PlanError {
    /// A panel with no environment.
    #[error("the panel has no environment")]
    EmptyPanel,
    /// A panel environment that is one of the paper's training mixings.
    #[error("panel environment {0} is a training mixing (environments 0 and 1); panel environments start at 2")]
    PanelEnvBelowTwo(u32),
    /// A panel environment listed twice.
    #[error("panel environment {0} is listed twice")]
    DuplicatePanelEnv(u32),
    /// Fewer than two or more than [`MAX_TRAIN_ENVS`] training
    /// environments.
    #[error(
        "{0} training environments: the panel protocol trains on 2 to {MAX_TRAIN_ENVS} (the paper's two, then more)"
    )]
    TrainEnvs(usize),
    /// Panel options given to the paper's protocol.
    #[error("{0} belongs to the panel protocol; the paper's protocol has its fixed environments 0, 1 and 3")]
    NotPanel(&'static str),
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
    /// Panel protocol: evaluation episodes per panel environment (and per
    /// training environment), chosen so that the full plan stays within
    /// its CPU budget (`docs/reproduce.md`).
    pub panel_episodes: usize,
    /// Panel protocol: the numbers of training environments of the study
    /// over them ([`train_envs_study`]).
    pub train_env_counts: Vec<usize>,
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
                panel_episodes: 10,
                train_env_counts: vec![2, 5],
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
                panel_episodes: 30,
                train_env_counts: vec![2, 3, 5, 10],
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
    scaled(MethodConfig::default_for(method), updates)
}

/// `config` in a sweep capped at `updates` Adam updates ([`method_config`]).
fn scaled(mut config: MethodConfig, updates: Option<usize>) -> MethodConfig {
    if let Some(updates) = updates {
        let default_updates = config.updates().max(1);
        config.set_updates(updates);
        if let Some(irm) = config.irm_mut() {
            irm.rescale_anneal(default_updates, updates);
        }
        let ibc = match &mut config {
            MethodConfig::Ibc(c) => Some(&mut **c),
            MethodConfig::IbcInv(c) => Some(&mut c.0),
            _ => None,
        };
        if let Some(ibc) = ibc {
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
/// (default: [`Method::ALL`]), in that order. A method with an invariance
/// penalty (bc-irm, vrex) runs once per schedule of `schedules`: the
/// reference's as its name, DomainBed's ([`IrmConfig::domainbed`], with
/// training-domain validation) as `<name>-domainbed`.
pub fn main_series(
    methods: &[Method],
    schedules: &[PenaltySchedule],
    updates: Option<usize>,
) -> Vec<(String, MethodConfig, bool)> {
    let mut series = vec![("bc-plain".to_string(), method_config(Method::Bc, updates), true)];
    for &m in methods {
        let kind = match m {
            Method::BcIrm => PenaltyKind::Irmv1,
            Method::Vrex => PenaltyKind::Vrex,
            _ => {
                series.push((m.name().to_string(), method_config(m, updates), false));
                continue;
            }
        };
        for &schedule in schedules {
            let (label, config) = match schedule {
                PenaltySchedule::Reference => (m.name().to_string(), MethodConfig::default_for(m)),
                PenaltySchedule::DomainBed => {
                    let mut config = MethodConfig::default_for(m);
                    if let Some(irm) = config.irm_mut() {
                        *irm = IrmConfig::domainbed(kind);
                    }
                    (format!("{}-domainbed", m.name()), config)
                }
            };
            series.push((label, scaled(config, updates), false));
        }
    }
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

/// The training environments of a panel plan with `k` of them: the
/// paper's 0 and 1, then the `k - 2` smallest indices from 2 up that are
/// not in `panel` (their mixings are drawn like the unseen ones'). Refuses
/// `k` outside 2..=[`MAX_TRAIN_ENVS`].
pub fn extra_train_envs(panel: &[u32], k: usize) -> Result<Vec<u32>, PlanError> {
    if !(2..=MAX_TRAIN_ENVS).contains(&k) {
        return Err(PlanError::TrainEnvs(k));
    }
    let mut envs = vec![0, 1];
    envs.extend((2..=u32::MAX).filter(|e| !panel.contains(e)).take(k - 2));
    Ok(envs)
}

/// Checks a panel: not empty, every environment from 2 up, none twice.
fn check_panel(panel: &[u32]) -> Result<(), PlanError> {
    if panel.is_empty() {
        return Err(PlanError::EmptyPanel);
    }
    for (i, &e) in panel.iter().enumerate() {
        if e < 2 {
            return Err(PlanError::PanelEnvBelowTwo(e));
        }
        if panel[..i].contains(&e) {
            return Err(PlanError::DuplicatePanelEnv(e));
        }
    }
    Ok(())
}

/// The study over the number of training environments (panel protocol):
/// the methods of [`TRAIN_ENVS_METHODS`] among `methods` (ibc-inv four
/// times: as it is, as [`PAPER_PHASE_3_SERIES`], as
/// [`INVARIANT_ENCODER_SERIES`] and as [`LATENT_ENCODER_SERIES`]) on CartPole and Acrobot at
/// `settings.ablation_trajectories` trajectories per environment, trained
/// on each count K of `settings.train_env_counts` ([`extra_train_envs`])
/// and scored on `panel`, for every seed. Study `train-envs`, labels
/// `<method>/train-envs-K`; the point at the plan's own K is the main
/// series' run (same [`Job::run_hash`]). Other tasks have none.
pub fn train_envs_study(
    task: Task,
    methods: &[Method],
    panel: &[u32],
    settings: &ProfileSettings,
) -> Result<Vec<Job>, PlanError> {
    let series = TRAIN_ENVS_METHODS
        .into_iter()
        .filter(|m| methods.contains(m))
        .map(|m| (m.name().to_string(), method_config(m, settings.updates)));
    over_train_envs(task, with_phase3_series(series), panel, settings, TRAIN_ENVS_STUDY)
}

/// The study on the entangled observation (panel protocol): every learner
/// series of the main series ([`main_series`] of `methods` and
/// `schedules`: the penalized methods and CCIL too), ibc-inv with its three
/// phase-3 series as in [`train_envs_study`], trained on each count K of
/// `settings.train_env_counts` and scored on `panel`, every job on the
/// entangled mode ([`EntangleConfig`]), whose one orthogonal matrix mixes
/// the true state and the spurious dims of every environment alike, so no
/// observation dim is the true state and a method must recover it (IBC's
/// phase 1) before any search over dims can help. The matrix's seed is the
/// job's seed, so the seeds average over mixings rather than ranking the
/// methods by one draw. Study `entangled`, labels `<series>/entangled-K`;
/// the series of the study over K have the same training environments,
/// panel and seeds there, so the two compare paired, cell by cell. Other
/// tasks have none.
pub fn entangled_study(
    task: Task,
    methods: &[Method],
    schedules: &[PenaltySchedule],
    panel: &[u32],
    settings: &ProfileSettings,
) -> Result<Vec<Job>, PlanError> {
    let series = main_series(methods, schedules, settings.updates)
        .into_iter()
        .filter(|(_, _, plain)| !plain)
        .map(|(label, config, _)| (label, config));
    over_train_envs(task, with_phase3_series(series), panel, settings, ENTANGLED_STUDY)
}

/// `series` with ibc-inv's three variants with the paper's phase 3 after
/// ibc-inv: [`PAPER_PHASE_3_SERIES`], [`INVARIANT_ENCODER_SERIES`] and
/// [`LATENT_ENCODER_SERIES`].
fn with_phase3_series(series: impl Iterator<Item = (String, MethodConfig)>) -> Vec<(String, MethodConfig)> {
    let mut out = Vec::new();
    for (name, config) in series {
        let paper = match &config {
            MethodConfig::IbcInv(inv) => Some((**inv).clone().with_paper_phase_3()),
            _ => None,
        };
        out.push((name, config));
        if let Some(paper) = paper {
            let mut encoder = paper.clone();
            encoder.0.encoder_inputs = EncoderInputs::Invariance(InvarianceSearch::default());
            let mut latent = paper.clone();
            latent.0.encoder_inputs = EncoderInputs::LatentInvariance(InvarianceSearch::default());
            for (label, variant) in [
                (PAPER_PHASE_3_SERIES, paper),
                (INVARIANT_ENCODER_SERIES, encoder),
                (LATENT_ENCODER_SERIES, latent),
            ] {
                out.push((label.to_string(), MethodConfig::IbcInv(Box::new(variant))));
            }
        }
    }
    out
}

/// The panel protocol's main series: `series` with
/// [`PAPER_PHASE_3_SERIES`] after ibc-inv
/// ([`crate::methods::ibc::IbcInvConfig::with_paper_phase_3`]), so what
/// ibc-inv's own phase 3 adds to its environment-aware phase 2 is measured
/// at every N. The paper's protocol keeps its series as they are.
fn with_paper_phase_3_series(series: Vec<(String, MethodConfig, bool)>) -> Vec<(String, MethodConfig, bool)> {
    series
        .into_iter()
        .flat_map(|(name, config, plain)| {
            let paper = match &config {
                MethodConfig::IbcInv(inv) => Some((
                    PAPER_PHASE_3_SERIES.to_string(),
                    MethodConfig::IbcInv(Box::new((**inv).clone().with_paper_phase_3())),
                    plain,
                )),
                _ => None,
            };
            std::iter::once((name, config, plain)).chain(paper)
        })
        .collect()
}

/// The jobs of the studies over K, [`TRAIN_ENVS_STUDY`] or
/// [`ENTANGLED_STUDY`] (entangled observations).
fn over_train_envs(
    task: Task,
    series: Vec<(String, MethodConfig)>,
    panel: &[u32],
    settings: &ProfileSettings,
    study: &str,
) -> Result<Vec<Job>, PlanError> {
    if !matches!(task, Task::CartPole | Task::Acrobot) {
        return Ok(Vec::new());
    }
    let entangled = study == ENTANGLED_STUDY;
    let mut jobs = Vec::new();
    for (name, config) in series {
        for &k in &settings.train_env_counts {
            let base = EnvSettings::panel(task, extra_train_envs(panel, k)?, panel.to_vec());
            for &seed in &settings.seeds {
                let mut env = base.clone();
                if entangled {
                    env.family.spurious.entangle = Some(EntangleConfig { seed });
                }
                let mut job = Job::learner_in(
                    env,
                    &format!("{name}/{study}-{k}"),
                    config.clone(),
                    false,
                    settings.ablation_trajectories,
                    seed,
                    settings.panel_episodes,
                );
                job.study = Some(Study {
                    name: study.into(),
                    parameter: "training environments (K)".into(),
                    value: k as f64,
                });
                jobs.push(job);
            }
        }
    }
    Ok(jobs)
}

/// The name of the study on the entangled observation
/// ([`entangled_study`]).
pub const ENTANGLED_STUDY: &str = "entangled";

/// The name of the study over the number of training environments.
pub const TRAIN_ENVS_STUDY: &str = "train-envs";

/// The series of ibc-inv with the paper's phase 3
/// ([`crate::methods::ibc::IbcInvConfig::with_paper_phase_3`]: the encoder
/// on every observation dim, BC+IRMv1 on the NF-iVAE's means of the kept
/// latents), beside ibc-inv in the panel protocol's main series and in its
/// studies: labels `ibc-inv+paper-phase-3`, `ibc-inv+paper-phase-3/...`.
pub const PAPER_PHASE_3_SERIES: &str = "ibc-inv+paper-phase-3";

/// The studies' series of ibc-inv with the paper's phase 3 but the encoder
/// on the observation dims of ICP's invariance search (`encoder_inputs`;
/// BC+IRMv1 on the NF-iVAE's means, where ibc-inv trains plain BC on the
/// encoder's outputs): labels `ibc-inv+invariant-encoder/train-envs-K`.
pub const INVARIANT_ENCODER_SERIES: &str = "ibc-inv+invariant-encoder";

/// The studies' series of ibc-inv with the paper's phase 3 but the encoder
/// on the observation dims that relate to the kept latents alike in every
/// training environment (`"encoder_inputs": {"rule": "latent_invariance"}`,
/// the search of `z_PA _||_ e | x_S`): labels `ibc-inv+latent-encoder/...`.
pub const LATENT_ENCODER_SERIES: &str = "ibc-inv+latent-encoder";

/// The methods of the study over the number of training environments,
/// those of a plan's methods among them: BC, IBC, and the two whose search
/// compares environments (ICP, ibc-inv), the premise being that more
/// environments make the causal structure identifiable.
pub const TRAIN_ENVS_METHODS: [Method; 4] = [Method::Bc, Method::Ibc, Method::Icp, Method::IbcInv];

/// The name of the study of IBC phase by phase.
pub const IBC_PHASES_STUDY: &str = "ibc-phases";

/// Trajectories per environment of the study of IBC phase by phase on
/// LunarLander: an N of both profiles' main series (so the study's IBC
/// itself is the main series' run) at which the ceiling, BC on the plain
/// task, is near the expert (0.98 normalized in the quick panel plan; at
/// N = 5 the ceiling itself would be low).
pub const LUNAR_LANDER_PHASES_TRAJECTORIES: usize = 16;

/// The variants of the study of IBC phase by phase: `(value, label)`,
/// value 0 IBC itself.
pub const IBC_PHASES: [(f64, &str); 4] = [
    (0.0, "ibc/phases-ibc"),
    (1.0, "ibc/oracle-parents"),
    (2.0, "ibc/bc-phase3"),
    (3.0, "ibc/true-encoder"),
];

/// The study of IBC phase by phase (panel protocol), each variant
/// replacing one phase's output by what an oracle knows, so the variant
/// that recovers the return names the phase that loses it: IBC itself
/// (value 0; the main series' run at that N, same [`Job::run_hash`]); the
/// latents paired with the true state as PA(A) (1, phase 2's oracle,
/// [`crate::methods::ibc::Discovery::Oracle`]); plain BC instead of BC+IRMv1
/// on PA(A) (2, phase 3's policy); the phase-3 encoder on the true state
/// dims alone (3, phase 3's encoder, `encoder_dims`). The ceiling, BC on
/// the true state, is the oracle line `bc-plain`: the true state dims of an
/// injected environment are the plain task's observation, so a policy on
/// them scores in every panel environment what it scores on the plain
/// task. Every task: CartPole and Acrobot at
/// `settings.ablation_trajectories` trajectories per environment,
/// LunarLander at [`LUNAR_LANDER_PHASES_TRAJECTORIES`]; every seed; only
/// when `methods` has IBC.
pub fn ibc_phases_study(task: Task, methods: &[Method], env: &EnvSettings, settings: &ProfileSettings) -> Vec<Job> {
    if !methods.contains(&Method::Ibc) {
        return Vec::new();
    }
    let trajectories = match task {
        Task::LunarLander => LUNAR_LANDER_PHASES_TRAJECTORIES,
        _ => settings.ablation_trajectories,
    };
    let MethodConfig::Ibc(base) = method_config(Method::Ibc, settings.updates) else {
        return Vec::new();
    };
    let mut jobs = Vec::new();
    for (value, label) in IBC_PHASES {
        let mut config = (*base).clone();
        match value as u8 {
            1 => config.discovery = crate::methods::ibc::Discovery::Oracle,
            2 => config.policy.irm = None,
            3 => config.encoder_dims = Some((0..task.obs_dim()).collect()),
            _ => {}
        }
        for &seed in &settings.seeds {
            let mut job = Job::learner_in(
                env.clone(),
                label,
                MethodConfig::Ibc(Box::new(config.clone())),
                false,
                trajectories,
                seed,
                settings.panel_episodes,
            );
            job.study = Some(Study {
                name: IBC_PHASES_STUDY.into(),
                parameter: "variant (0 IBC, 1 oracle parents, 2 plain-BC phase 3, 3 true-state encoder)".into(),
                value,
            });
            jobs.push(job);
        }
    }
    jobs
}

/// A panel plan's unseen environments and its main series' training
/// environments.
type PanelEnvs = (Vec<u32>, Vec<u32>);

/// Which part of the plan to build.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanOptions {
    /// The profile.
    pub profile: Profile,
    /// The protocol.
    pub protocol: Protocol,
    /// Tasks (default [`TASKS`]).
    pub tasks: Vec<Task>,
    /// Methods besides the oracle (default [`Method::ALL`]).
    pub methods: Vec<Method>,
    /// The schedules of the penalized methods' series (default: the
    /// reference's alone; [`main_series`]).
    pub penalty_schedules: Vec<PenaltySchedule>,
    /// Include the oracle line (BC on the plain task).
    pub oracle: bool,
    /// Include the studies: the paper's ablations ([`ablation_jobs`]; only
    /// when `methods` has IBC) in the paper's protocol, the study over the
    /// number of training environments ([`train_envs_study`]) in the
    /// panel's.
    pub ablations: bool,
    /// Replaces the profile's seeds.
    pub seeds: Option<Vec<u64>>,
    /// Replaces the profile's N of every task.
    pub trajectories: Option<Vec<usize>>,
    /// Replaces the profile's Adam updates.
    pub updates: Option<usize>,
    /// Replaces the profile's evaluation episodes (learners and
    /// references; in the panel protocol, per panel environment).
    pub eval_episodes: Option<usize>,
    /// Panel protocol: the unseen environments (default
    /// [`DEFAULT_PANEL`]).
    pub panel: Option<Vec<u32>>,
    /// Panel protocol: the number of training environments of the main
    /// series (default 2, the paper's).
    pub train_envs: Option<usize>,
}

impl PlanOptions {
    /// Everything of `profile` in the paper's protocol.
    pub fn new(profile: Profile) -> Self {
        Self {
            profile,
            protocol: Protocol::Paper,
            tasks: TASKS.to_vec(),
            methods: Method::ALL.to_vec(),
            penalty_schedules: vec![PenaltySchedule::Reference],
            oracle: true,
            ablations: true,
            seeds: None,
            trajectories: None,
            updates: None,
            eval_episodes: None,
            panel: None,
            train_envs: None,
        }
    }

    /// Everything of `profile` in `protocol`.
    pub fn with_protocol(profile: Profile, protocol: Protocol) -> Self {
        Self {
            protocol,
            ..Self::new(profile)
        }
    }

    /// The profile's settings with the options' replacements.
    fn settings(&self) -> ProfileSettings {
        let mut settings = self.profile.settings();
        if let Some(seeds) = &self.seeds {
            settings.seeds = seeds.clone();
        }
        if let Some(ns) = &self.trajectories {
            for (_, task_ns) in &mut settings.trajectories {
                *task_ns = ns.clone();
            }
        }
        if self.updates.is_some() {
            settings.updates = self.updates;
        }
        if let Some(k) = self.eval_episodes {
            settings.eval_episodes = k;
            settings.reference_episodes = k;
            settings.panel_episodes = k;
        }
        settings
    }

    /// The panel and the training environments of the main series, after
    /// the checks ([`PlanError`]); `None` in the paper's protocol (which
    /// refuses panel options).
    fn panel_envs(&self) -> Result<Option<PanelEnvs>, PlanError> {
        match self.protocol {
            Protocol::Paper => {
                if self.panel.is_some() {
                    return Err(PlanError::NotPanel("a panel"));
                }
                if self.train_envs.is_some() {
                    return Err(PlanError::NotPanel("a number of training environments"));
                }
                Ok(None)
            }
            Protocol::Panel => {
                let panel = self.panel.clone().unwrap_or_else(|| DEFAULT_PANEL.collect());
                check_panel(&panel)?;
                let train = extra_train_envs(&panel, self.train_envs.unwrap_or(2))?;
                Ok(Some((panel, train)))
            }
        }
    }
}

/// The jobs of a plan: per task, the expert and random references, then
/// every main series for every N and seed, then the studies. In the panel
/// protocol the learners train on the panel's training environments and
/// are scored on the panel ([`EnvSettings::panel`]); the references and the
/// oracle, which act on the plain task, are the paper protocol's jobs.
/// Refuses inconsistent panel options ([`PlanError`]).
pub fn plan(options: &PlanOptions) -> Result<Vec<Job>, PlanError> {
    let settings = options.settings();
    let panel = options.panel_envs()?;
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
        let mut series = main_series(&options.methods, &options.penalty_schedules, settings.updates);
        if panel.is_some() {
            series = with_paper_phase_3_series(series);
        }
        for (label, config, plain) in series {
            if plain && !options.oracle {
                continue;
            }
            let (env, episodes) = match (&panel, plain) {
                (Some((unseen, train)), false) => (
                    EnvSettings::panel(task, train.clone(), unseen.clone()),
                    settings.panel_episodes,
                ),
                _ => (EnvSettings::paper(task), settings.eval_episodes),
            };
            for &n in ns {
                for &seed in &settings.seeds {
                    jobs.push(Job::learner_in(
                        env.clone(),
                        &label,
                        config.clone(),
                        plain,
                        n,
                        seed,
                        episodes,
                    ));
                }
            }
        }
        if !options.ablations {
            continue;
        }
        match &panel {
            // The ablations are IBC's: only when IBC is among the methods.
            None if options.methods.contains(&Method::Ibc) => jobs.extend(ablation_jobs(task, ns, &settings)),
            None => {}
            Some((unseen, train)) => {
                jobs.extend(train_envs_study(task, &options.methods, unseen, &settings)?);
                jobs.extend(entangled_study(
                    task,
                    &options.methods,
                    &options.penalty_schedules,
                    unseen,
                    &settings,
                )?);
                let env = EnvSettings::panel(task, train.clone(), unseen.clone());
                jobs.extend(ibc_phases_study(task, &options.methods, &env, &settings));
            }
        }
    }
    Ok(jobs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiments::job::{DEMO_SEED_STRIDE, MAX_SEED, demo_seed};
    use crate::policy::SELECTION_SEED;

    #[test]
    fn domainbed_series_sit_beside_the_reference_ones() {
        use crate::methods::bc::GridSelection;
        let both = [PenaltySchedule::Reference, PenaltySchedule::DomainBed];
        let series = main_series(&[Method::Bc, Method::BcIrm, Method::Vrex], &both, Some(3_000));
        let labels: Vec<&str> = series.iter().map(|(l, _, _)| l.as_str()).collect();
        assert_eq!(
            labels,
            ["bc-plain", "bc", "bc-irm", "bc-irm-domainbed", "vrex", "vrex-domainbed"]
        );
        let irm = |i: usize| series[i].1.irm().unwrap().clone();
        assert_eq!(irm(2).schedule, PenaltySchedule::Reference);
        assert_eq!(irm(2).anneal_updates, 1_500);
        let db = irm(3);
        assert_eq!(
            (db.schedule, db.kind, db.penalty_weight),
            (PenaltySchedule::DomainBed, PenaltyKind::Irmv1, 1e2)
        );
        // The anneal step and the grid's keep their share of training.
        assert_eq!(db.anneal_updates, 150);
        let grid = db.selection.unwrap();
        assert_eq!(grid.anneal_updates, vec![150, 1_500]);
        assert_eq!(grid.penalty_weights, GridSelection::default().penalty_weights);
        assert_eq!(
            (irm(4).kind, irm(4).schedule),
            (PenaltyKind::Vrex, PenaltySchedule::Reference)
        );
        assert_eq!((irm(5).kind, irm(5).penalty_weight), (PenaltyKind::Vrex, 1e1));
        assert_eq!(series[3].1.method(), Method::BcIrm);
        assert_eq!(series[5].1.method(), Method::Vrex);
        // Without the option, only the reference series.
        assert_eq!(
            PlanOptions::new(Profile::Quick).penalty_schedules,
            vec![PenaltySchedule::Reference]
        );
    }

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
