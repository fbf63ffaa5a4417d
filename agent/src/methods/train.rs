//! One entry point for every offline learner: demonstrations in, a
//! [`PolicyCheckpoint`] out (what `ibc train` and the sweeps call), and the
//! typed layer it works on: [`MethodConfig`], a method with a
//! configuration that cannot name what the method does not take.
//!
//! Demonstrations are either Minari datasets on disk (one per training
//! environment, written by `ibc collect`) or generated in memory from a
//! policy on the true state exactly as `ibc collect` would write them
//! ([`demonstrations`]).

use ibc_envs::{Action, EnvSpec, Task};
use serde::{Deserialize, Serialize};

use super::bc::{self, BcConfig, IrmConfig, IrmSetting, NoIrm, PenaltyKind, VrexPenalty};
use super::ccil::{self, CcilConfig};
use super::ibc::{self, IbcConfig, IbcInvConfig};
use super::icp::{self, IcpConfig};
use super::report::MethodReport;
use crate::data::{CollectConfig, Dataset, DemoMode, Demonstrations, LearnError, PolicyAction, collect};
use crate::nn::DensePolicyNet;
use crate::policy::{Method, Policy, PolicyCheckpoint, PolicyInput};
use crate::progress::{Progress, Silent};

/// A method and its full configuration. Each variant holds exactly what
/// its method takes: plain BC's and CCIL's training loops have no
/// invariance penalty (`"irm": null` in JSON), BC+IRMv1's always has
/// IRMv1's and V-REx's always V-REx's, IBC's phase-3 policy may have any
/// or none (`{"policy": {"irm": null}}` is plain BC on the parents).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", content = "config", rename_all = "kebab-case")]
pub enum MethodConfig {
    /// Behavioral cloning.
    Bc(BcConfig<NoIrm>),
    /// BC+IRMv1.
    BcIrm(BcConfig<IrmConfig>),
    /// CCIL.
    Ccil(CcilConfig),
    /// IBC (boxed: it is several times larger than the others).
    Ibc(Box<IbcConfig>),
    /// Invariant prediction on the observation, then BC (boxed, as IBC).
    Icp(Box<IcpConfig>),
    /// BC with V-REx's penalty.
    Vrex(BcConfig<VrexPenalty>),
    /// IBC with the invariance search as phase 2 (boxed, as IBC).
    IbcInv(Box<IbcInvConfig>),
}

impl MethodConfig {
    /// The defaults of `method`.
    pub fn default_for(method: Method) -> Self {
        match method {
            Method::Bc => MethodConfig::Bc(BcConfig::default()),
            Method::BcIrm => MethodConfig::BcIrm(BcConfig::irm()),
            Method::Ccil => MethodConfig::Ccil(CcilConfig::default()),
            Method::Ibc => MethodConfig::Ibc(Box::default()),
            Method::Icp => MethodConfig::Icp(Box::default()),
            Method::Vrex => MethodConfig::Vrex(BcConfig::vrex()),
            Method::IbcInv => MethodConfig::IbcInv(Box::default()),
        }
    }

    /// `method`'s configuration from JSON holding any of its fields, the
    /// rest at their defaults (the `"config"` of a policy file is one):
    /// an unknown field or a value of the wrong type is an error naming it.
    pub fn from_json_fields(method: Method, fields: serde_json::Value) -> Result<Self, LearnError> {
        let tagged = serde_json::json!({"method": method.name(), "config": fields});
        serde_json::from_value(tagged).map_err(|e| LearnError::Config(format!("not a {method} configuration: {e}")))
    }

    /// The method.
    pub fn method(&self) -> Method {
        match self {
            MethodConfig::Bc(_) => Method::Bc,
            MethodConfig::BcIrm(_) => Method::BcIrm,
            MethodConfig::Ccil(_) => Method::Ccil,
            MethodConfig::Ibc(_) => Method::Ibc,
            MethodConfig::Icp(_) => Method::Icp,
            MethodConfig::Vrex(_) => Method::Vrex,
            MethodConfig::IbcInv(_) => Method::IbcInv,
        }
    }

    /// Sets every seed of the method (weights, batches, masks, noise, tests).
    pub fn set_seed(&mut self, seed: u64) {
        match self {
            MethodConfig::Bc(c) => c.seed = seed,
            MethodConfig::BcIrm(c) => c.seed = seed,
            MethodConfig::Vrex(c) => c.seed = seed,
            MethodConfig::Ccil(c) => c.bc.seed = seed,
            MethodConfig::Ibc(c) => c.set_seed(seed),
            MethodConfig::IbcInv(c) => c.0.set_seed(seed),
            MethodConfig::Icp(c) => c.set_seed(seed),
        }
    }

    /// The seed of the policy's training loop (IBC: its phase-3 policy).
    pub fn seed(&self) -> u64 {
        match self {
            MethodConfig::Bc(c) => c.seed,
            MethodConfig::BcIrm(c) => c.seed,
            MethodConfig::Vrex(c) => c.seed,
            MethodConfig::Ccil(c) => c.bc.seed,
            MethodConfig::Ibc(c) => c.policy.seed,
            MethodConfig::IbcInv(c) => c.0.policy.seed,
            MethodConfig::Icp(c) => c.bc.seed,
        }
    }

    /// The Adam updates of the policy's training loop (IBC: its phase-3
    /// policy).
    pub fn updates(&self) -> usize {
        match self {
            MethodConfig::Bc(c) => c.updates,
            MethodConfig::BcIrm(c) => c.updates,
            MethodConfig::Vrex(c) => c.updates,
            MethodConfig::Ccil(c) => c.bc.updates,
            MethodConfig::Ibc(c) => c.policy.updates,
            MethodConfig::IbcInv(c) => c.0.policy.updates,
            MethodConfig::Icp(c) => c.bc.updates,
        }
    }

    /// Sets [`MethodConfig::updates`].
    pub fn set_updates(&mut self, updates: usize) {
        match self {
            MethodConfig::Bc(c) => c.updates = updates,
            MethodConfig::BcIrm(c) => c.updates = updates,
            MethodConfig::Vrex(c) => c.updates = updates,
            MethodConfig::Ccil(c) => c.bc.updates = updates,
            MethodConfig::Ibc(c) => c.policy.updates = updates,
            MethodConfig::IbcInv(c) => c.0.policy.updates = updates,
            MethodConfig::Icp(c) => c.bc.updates = updates,
        }
    }

    /// The IRMv1 penalty of the policy's training loop, if it has one.
    pub fn irm(&self) -> Option<&IrmConfig> {
        match self {
            MethodConfig::Bc(c) => c.irm.penalty(),
            MethodConfig::BcIrm(c) => c.irm.penalty(),
            MethodConfig::Vrex(c) => c.irm.penalty(),
            MethodConfig::Ccil(c) => c.bc.irm.penalty(),
            MethodConfig::Ibc(c) => c.policy.irm.penalty(),
            MethodConfig::IbcInv(c) => c.0.policy.irm.penalty(),
            MethodConfig::Icp(c) => c.bc.irm.penalty(),
        }
    }

    /// [`MethodConfig::irm`], to change its values.
    pub fn irm_mut(&mut self) -> Option<&mut IrmConfig> {
        match self {
            MethodConfig::Bc(c) => c.irm.penalty_mut(),
            MethodConfig::BcIrm(c) => c.irm.penalty_mut(),
            MethodConfig::Vrex(c) => c.irm.penalty_mut(),
            MethodConfig::Ccil(c) => c.bc.irm.penalty_mut(),
            MethodConfig::Ibc(c) => c.policy.irm.penalty_mut(),
            MethodConfig::IbcInv(c) => c.0.policy.irm.penalty_mut(),
            MethodConfig::Icp(c) => c.bc.irm.penalty_mut(),
        }
    }
}

/// Demonstrations of `episodes` episodes of `policy` (acting on the true
/// state) for every environment in `env_indices` of `env` (an empty list:
/// the plain task, alone): the datasets `ibc collect` writes, in memory.
/// [`DemoMode::Shared`]: episode `i` of every environment is reset with
/// `base_seed + i`; [`DemoMode::Distinct`]: the environment at position `p`
/// of `env_indices` resets its episode `i` with
/// `base_seed + p * episodes + i` ([`DemoMode::first_seed`]). The plain
/// task is one environment at position 0, so both modes give it the same
/// episodes.
pub fn demonstrations(
    env: &EnvSpec,
    env_indices: &[u32],
    episodes: usize,
    base_seed: u64,
    mode: DemoMode,
    policy: &mut dyn Policy,
) -> Result<Vec<Dataset>, LearnError> {
    let mut config = CollectConfig::new(env.task, "expert", episodes);
    config.env = env.clone();
    config.env_indices = env_indices.to_vec();
    config.base_seed = base_seed;
    config.demos = mode;
    let mut act = |s: &[f32]| match policy.act(s) {
        Action::Discrete(a) => PolicyAction::Discrete(a),
        Action::Continuous(v) => PolicyAction::Continuous(v.to_vec()),
    };
    if env_indices.is_empty() {
        // The plain task: the raw trajectories themselves.
        let raw = crate::data::rollout(env, &mut act, episodes, base_seed)?;
        let base = ibc_envs::make(&EnvSpec {
            env_index: None,
            ..env.clone()
        })?;
        let meta = crate::data::DatasetMetadata::new(
            crate::data::dataset_id(env.task, "expert-plain", 0, 0),
            base.observation_space().clone(),
            base.action_space().clone(),
        );
        return Ok(vec![Dataset::new(meta, raw)?]);
    }
    Ok(collect(&config, &mut act)?)
}

/// The environment family (task, arguments, injection scheme; no
/// environment index) that made every dataset of `datasets`, from the
/// `env_spec` each records. They must all record one, of `task`, and the
/// same one: a learner trains on datasets of one family.
pub fn dataset_family(datasets: &[&Dataset], task: Task) -> Result<EnvSpec, LearnError> {
    let mut family: Option<(&str, EnvSpec)> = None;
    for ds in datasets {
        let Some(gym) = ds.metadata().env_spec.as_ref() else {
            return Err(LearnError::Data(format!("{} records no env_spec", ds.id())));
        };
        let mut spec = gym.to_env_spec()?;
        spec.env_index = None;
        if spec.task != task {
            return Err(LearnError::Data(format!(
                "{} was collected on {}, the task is {task}",
                ds.id(),
                spec.task
            )));
        }
        match &family {
            None => family = Some((ds.id(), spec)),
            Some((first, f)) if *f != spec => {
                return Err(LearnError::Data(format!(
                    "{first} and {} were collected with different environment arguments or injection \
                     schemes: train on datasets of one family",
                    ds.id()
                )));
            }
            Some(_) => {}
        }
    }
    family
        .map(|(_, spec)| spec)
        .ok_or_else(|| LearnError::Data("no datasets given".into()))
}

/// Checks that `demos` are as wide as the observations of `env` (the
/// environment they are said to be from), so that the policy file a
/// training run writes loads back ([`PolicyCheckpoint::check_env`]).
pub fn check_width(demos: &Demonstrations, env: &EnvSpec) -> Result<(), LearnError> {
    let width = ibc_envs::make(env)?.observation_space().dim();
    if width != demos.dim() {
        return Err(LearnError::Data(format!(
            "the demonstrations have {} dims, their environment ({}, env {:?}) observes {width}",
            demos.dim(),
            env.task,
            env.env_index
        )));
    }
    Ok(())
}

/// Trains `config`'s method on `demos`. `env` is the spec of the training
/// environments (task, arguments, injection; `env_index` the first
/// training environment, or `None` for the plain task), stored in the
/// checkpoint so evaluation can build any environment of the family; the
/// demonstrations must be as wide as its observations ([`check_width`]).
/// CCIL selects its graph in environment `selection_env` of that family
/// (`None`: the plain task). `command` is recorded as what produced it.
pub fn train(
    demos: &Demonstrations,
    config: &MethodConfig,
    env: Option<&EnvSpec>,
    selection_env: Option<u32>,
    command: &str,
) -> Result<PolicyCheckpoint, LearnError> {
    Ok(train_with_progress(demos, config, env, selection_env, command, &Silent)?.checkpoint)
}

/// A policy file fresh from training, with its report typed.
#[derive(Debug, Clone)]
pub struct Trained {
    /// The policy file (its `report` is [`Trained::report`] as JSON).
    pub checkpoint: PolicyCheckpoint,
    /// The method's report.
    pub report: MethodReport,
}

/// [`train`], reporting its stages to `progress` (BC and BC+IRMv1: one
/// stage of `updates` steps; CCIL: its policy, then its selection
/// episodes; IBC: its three phases), with the typed report. The policy
/// does not depend on the sink.
pub fn train_with_progress(
    demos: &Demonstrations,
    config: &MethodConfig,
    env: Option<&EnvSpec>,
    selection_env: Option<u32>,
    command: &str,
    progress: &dyn Progress,
) -> Result<Trained, LearnError> {
    if let Some(env) = env {
        check_width(demos, env)?;
    }
    let config_json =
        serde_json::to_value(config).map_err(|e| LearnError::Config(format!("config does not serialize: {e}")))?;
    let (net, input, report) = fit(demos, config, env, selection_env, progress)?;
    let report_json =
        serde_json::to_value(&report).map_err(|e| LearnError::Config(format!("report does not serialize: {e}")))?;
    let checkpoint = PolicyCheckpoint {
        method: config.method(),
        env: env.cloned(),
        obs_dim: demos.dim(),
        input,
        net,
        config: config_json,
        report: report_json,
        command: command.to_string(),
    };
    Ok(Trained { checkpoint, report })
}

/// Runs `config`'s learner: the network, how it reads an observation, and
/// the report.
fn fit(
    demos: &Demonstrations,
    config: &MethodConfig,
    env: Option<&EnvSpec>,
    selection_env: Option<u32>,
    progress: &dyn Progress,
) -> Result<(DensePolicyNet, PolicyInput, MethodReport), LearnError> {
    match config {
        MethodConfig::Bc(c) => {
            let fitted = fit_bc(demos, &c.clone().into_optional(), config.method(), progress)?;
            Ok((fitted.net, PolicyInput::Full, MethodReport::Bc(fitted.report)))
        }
        MethodConfig::BcIrm(c) => {
            if c.irm.kind != PenaltyKind::Irmv1 {
                return Err(LearnError::Config(
                    "bc-irm's penalty is IRMv1's: train V-REx with --method vrex".into(),
                ));
            }
            let fitted = fit_bc(demos, &c.clone().into_optional(), config.method(), progress)?;
            Ok((fitted.net, PolicyInput::Full, MethodReport::BcIrm(fitted.report)))
        }
        MethodConfig::Vrex(c) => {
            let fitted = fit_bc(demos, &c.clone().into_optional(), config.method(), progress)?;
            Ok((fitted.net, PolicyInput::Full, MethodReport::Vrex(fitted.report)))
        }
        MethodConfig::Ccil(c) => {
            let env = env.ok_or_else(|| LearnError::Config("CCIL's graph selection needs an environment".into()))?;
            let selection = EnvSpec {
                env_index: selection_env,
                ..env.clone()
            };
            let trained = ccil::train(demos, c, &selection, progress)?;
            let input = trained.input();
            Ok((trained.net, input, MethodReport::Ccil(trained.report)))
        }
        MethodConfig::Ibc(c) => {
            let trained = ibc::train(demos, c, true_state(env)?.as_ref(), has_indicator(env)?, progress)?;
            let input = trained.input();
            Ok((trained.net, input, MethodReport::Ibc(Box::new(trained.report))))
        }
        MethodConfig::IbcInv(c) => {
            let trained = ibc::train(demos, &c.0, true_state(env)?.as_ref(), has_indicator(env)?, progress)?;
            let input = trained.input();
            Ok((trained.net, input, MethodReport::Ibc(Box::new(trained.report))))
        }
        MethodConfig::Icp(c) => {
            let trained = icp::train(demos, c, has_indicator(env)?, progress)?;
            let input = PolicyInput::Select {
                dims: trained.report.dims.clone(),
            };
            Ok((trained.net, input, MethodReport::Icp(trained.report)))
        }
    }
}

/// Where the observations of `env`'s family hold the true state: the
/// task's state dims, un-mixed by the entangling matrix when the
/// observation is entangled; `None` when the family is unknown.
fn true_state(env: Option<&EnvSpec>) -> Result<Option<ibc::TrueState>, LearnError> {
    let Some(env) = env else { return Ok(None) };
    Ok(Some(ibc::TrueState {
        dims: env.task.obs_dim(),
        entangle: env.injection()?.and_then(|inj| inj.entangle),
    }))
}

/// Whether the observations of `env`'s family end with the environment
/// indicator (the family injects one).
fn has_indicator(env: Option<&EnvSpec>) -> Result<bool, LearnError> {
    Ok(env
        .map(|e| e.injection().map(|inj| inj.is_some_and(|inj| inj.indicator)))
        .transpose()?
        .unwrap_or(false))
}

/// BC, BC+IRMv1 or V-REx: one stage of `updates` steps (times the grid
/// points of a training-domain validation).
fn fit_bc(
    demos: &Demonstrations,
    config: &BcConfig,
    method: Method,
    progress: &dyn Progress,
) -> Result<bc::Fitted, LearnError> {
    progress.begin(method.name(), config.total_updates() as u64);
    bc::fit(demos, config, &mut bc::Identity, progress)
}

#[cfg(test)]
mod tests {
    use ibc_envs::Task;

    use super::*;
    use crate::progress::record::Recorder;

    #[test]
    fn every_method_reports_its_stages_in_full_and_the_sink_changes_nothing() {
        let family = EnvSpec::new(Task::CartPole);
        let mut expert = crate::experts::shipped::load(Task::CartPole).unwrap().policy();
        let datasets = demonstrations(&family, &[0, 1], 2, 1000, DemoMode::Shared, &mut expert).unwrap();
        let refs: Vec<&Dataset> = datasets.iter().collect();
        let demos = Demonstrations::from_datasets(&refs, Some(2)).unwrap();
        let env = family.with_env_index(0);
        for method in Method::EVERY {
            let mut config = MethodConfig::default_for(method);
            config.set_updates(40);
            let ibc_config = match &mut config {
                MethodConfig::Ibc(c) => Some(&mut **c),
                MethodConfig::IbcInv(c) => Some(&mut c.0),
                _ => None,
            };
            if let Some(c) = ibc_config {
                c.phase1.updates = 30;
                c.encoder.updates = 20;
                c.phase2_rows = Some(300);
            }
            let recorder = Recorder::default();
            let seen = train_with_progress(&demos, &config, Some(&env), Some(3), "test", &recorder)
                .unwrap()
                .checkpoint;
            let silent = train(&demos, &config, Some(&env), Some(3), "test").unwrap();
            assert_eq!((&seen.net, &seen.input), (&silent.net, &silent.input), "{method}");
            let stages = recorder.stages.into_inner().unwrap();
            let totals: Vec<u64> = stages.iter().map(|s| s.1).collect();
            let expected: Vec<u64> = match method {
                Method::Bc | Method::BcIrm | Method::Vrex => vec![40],
                Method::Ccil => vec![40, 20],
                Method::Ibc | Method::IbcInv => vec![30, 1, 40 + 20],
                Method::Icp => vec![1, 40],
            };
            assert_eq!(totals, expected, "{method}: {stages:?}");
            for (name, total, done) in &stages {
                assert_eq!(done, total, "{method}: stage {name}");
            }
        }
    }
}
