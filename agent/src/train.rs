//! One entry point for every offline learner: demonstrations in, a
//! [`PolicyCheckpoint`] out (what `ibc train` and the sweeps call).
//!
//! Demonstrations are either Minari datasets on disk (one per training
//! environment, written by `ibc collect`) or generated in memory from a
//! policy on the true state exactly as `ibc collect` would write them
//! ([`demonstrations`]).

use ibc_envs::{Action, EnvSpec};
use serde::{Deserialize, Serialize};

use crate::bc::{self, BcConfig};
use crate::ccil::{self, CcilConfig};
use crate::checkpoint::{Method, PolicyCheckpoint, PolicyInput};
use crate::dataset::{CollectConfig, Dataset, PolicyAction, collect};
use crate::ibc::{self, IbcConfig};
use crate::learner::{Demonstrations, LearnError};
use crate::policy::Policy;
use crate::progress::{Progress, Silent};

/// A method and its full configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", content = "config", rename_all = "kebab-case")]
pub enum MethodConfig {
    /// Behavioral cloning (`irm` must be `None`).
    Bc(BcConfig),
    /// BC+IRMv1 (`irm` set).
    BcIrm(BcConfig),
    /// CCIL.
    Ccil(CcilConfig),
    /// IBC (boxed: it is several times larger than the others).
    Ibc(Box<IbcConfig>),
}

impl MethodConfig {
    /// The defaults of `method`.
    pub fn default_for(method: Method) -> Self {
        match method {
            Method::Bc => MethodConfig::Bc(BcConfig::default()),
            Method::BcIrm => MethodConfig::BcIrm(BcConfig::irm()),
            Method::Ccil => MethodConfig::Ccil(CcilConfig::default()),
            Method::Ibc => MethodConfig::Ibc(Box::default()),
        }
    }

    /// The method.
    pub fn method(&self) -> Method {
        match self {
            MethodConfig::Bc(_) => Method::Bc,
            MethodConfig::BcIrm(_) => Method::BcIrm,
            MethodConfig::Ccil(_) => Method::Ccil,
            MethodConfig::Ibc(_) => Method::Ibc,
        }
    }

    /// Sets every seed of the method (weights, batches, masks, noise, tests).
    pub fn set_seed(&mut self, seed: u64) {
        match self {
            MethodConfig::Ibc(c) => c.set_seed(seed),
            other => other.bc_mut().seed = seed,
        }
    }

    /// The policy's training loop (network, Adam, seed, updates; IBC's
    /// phase-3 policy).
    pub fn bc_mut(&mut self) -> &mut BcConfig {
        match self {
            MethodConfig::Bc(c) | MethodConfig::BcIrm(c) => c,
            MethodConfig::Ccil(c) => &mut c.bc,
            MethodConfig::Ibc(c) => &mut c.policy,
        }
    }

    /// The policy's training loop.
    pub fn bc(&self) -> &BcConfig {
        match self {
            MethodConfig::Bc(c) | MethodConfig::BcIrm(c) => c,
            MethodConfig::Ccil(c) => &c.bc,
            MethodConfig::Ibc(c) => &c.policy,
        }
    }
}

/// Demonstrations of `episodes` episodes of `policy` (acting on the true
/// state) for every environment in `env_indices` of `env` (`None` in the
/// list: the plain task, alone), episode `i` reset with `base_seed + i`:
/// the datasets `ibc collect` writes, in memory.
pub fn demonstrations(
    env: &EnvSpec,
    env_indices: &[u32],
    episodes: usize,
    base_seed: u64,
    policy: &mut dyn Policy,
) -> Result<Vec<Dataset>, LearnError> {
    let mut config = CollectConfig::new(env.task, "expert", episodes);
    config.env = env.clone();
    config.env_indices = env_indices.to_vec();
    config.base_seed = base_seed;
    let mut act = |s: &[f32]| match policy.act(s) {
        Action::Discrete(a) => PolicyAction::Discrete(a),
        Action::Continuous(v) => PolicyAction::Continuous(v.to_vec()),
    };
    if env_indices.is_empty() {
        // The plain task: the raw trajectories themselves.
        let raw = crate::dataset::rollout(env, &mut act, episodes, base_seed)?;
        let base = ibc_envs::make(&EnvSpec {
            env_index: None,
            ..env.clone()
        })?;
        let meta = crate::dataset::DatasetMetadata::new(
            crate::dataset::dataset_id(env.task, "expert-plain", 0, 0),
            base.observation_space().clone(),
            base.action_space().clone(),
        );
        return Ok(vec![Dataset::new(meta, raw)?]);
    }
    Ok(collect(&config, &mut act)?)
}

/// Trains `config`'s method on `demos`. `env` is the spec of the training
/// environments (task, arguments, injection; `env_index` the first
/// training environment, or `None` for the plain task), stored in the
/// checkpoint so evaluation can build any environment of the family. CCIL
/// selects its graph in environment `selection_env` of that family
/// (`None`: the plain task). `command` is recorded as what produced it.
pub fn train(
    demos: &Demonstrations,
    config: &MethodConfig,
    env: Option<&EnvSpec>,
    selection_env: Option<u32>,
    command: &str,
) -> Result<PolicyCheckpoint, LearnError> {
    train_with_progress(demos, config, env, selection_env, command, &Silent)
}

/// [`train`], reporting its stages to `progress` (BC and BC+IRMv1: one
/// stage of `updates` steps; CCIL: its policy, then its selection
/// episodes; IBC: its three phases). The policy does not depend on the
/// sink.
pub fn train_with_progress(
    demos: &Demonstrations,
    config: &MethodConfig,
    env: Option<&EnvSpec>,
    selection_env: Option<u32>,
    command: &str,
    progress: &dyn Progress,
) -> Result<PolicyCheckpoint, LearnError> {
    let config_json =
        serde_json::to_value(config).map_err(|e| LearnError::Config(format!("config does not serialize: {e}")))?;
    let (net, input, report) = match config {
        MethodConfig::Bc(c) | MethodConfig::BcIrm(c) => {
            if c.irm.is_some() != (config.method() == Method::BcIrm) {
                return Err(LearnError::Config(format!(
                    "{} needs irm {}",
                    config.method(),
                    if config.method() == Method::BcIrm {
                        "set"
                    } else {
                        "null"
                    }
                )));
            }
            progress.begin(config.method().name(), c.updates as u64);
            let fitted = bc::fit(demos, c, &mut bc::Identity, progress)?;
            let report = serde_json::to_value(&fitted.report);
            (fitted.net, PolicyInput::Full, report)
        }
        MethodConfig::Ccil(c) => {
            let env = env.ok_or_else(|| LearnError::Config("CCIL's graph selection needs an environment".into()))?;
            let selection = EnvSpec {
                env_index: selection_env,
                ..env.clone()
            };
            let trained = ccil::train(demos, c, &selection, progress)?;
            let input = trained.input();
            let report = serde_json::to_value(&trained.report);
            (trained.net, input, report)
        }
        MethodConfig::Ibc(c) => {
            // The true state is the first dims of the observation.
            let true_dims = env.map(|e| e.task.obs_dim());
            let trained = ibc::train(demos, c, true_dims, progress)?;
            let input = trained.input();
            let report = serde_json::to_value(&trained.report);
            (trained.net, input, report)
        }
    };
    let report = report.map_err(|e| LearnError::Config(format!("report does not serialize: {e}")))?;
    Ok(PolicyCheckpoint {
        method: config.method(),
        env: env.cloned(),
        obs_dim: demos.dim(),
        input,
        net,
        config: config_json,
        report,
        command: command.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use ibc_envs::Task;

    use super::*;
    use crate::dataset::Dataset;
    use crate::progress::record::Recorder;

    #[test]
    fn every_method_reports_its_stages_in_full_and_the_sink_changes_nothing() {
        let family = EnvSpec::new(Task::CartPole);
        let mut expert = crate::expert::shipped::load(Task::CartPole).unwrap().policy();
        let datasets = demonstrations(&family, &[0, 1], 2, 1000, &mut expert).unwrap();
        let refs: Vec<&Dataset> = datasets.iter().collect();
        let demos = Demonstrations::from_datasets(&refs, Some(2)).unwrap();
        let env = family.with_env_index(0);
        for method in [Method::Bc, Method::BcIrm, Method::Ccil, Method::Ibc] {
            let mut config = MethodConfig::default_for(method);
            config.bc_mut().updates = 40;
            if let MethodConfig::Ibc(c) = &mut config {
                c.phase1.updates = 30;
                c.encoder.updates = 20;
                c.phase2_rows = Some(300);
            }
            let recorder = Recorder::default();
            let seen = train_with_progress(&demos, &config, Some(&env), Some(3), "test", &recorder).unwrap();
            let silent = train(&demos, &config, Some(&env), Some(3), "test").unwrap();
            assert_eq!((&seen.net, &seen.input), (&silent.net, &silent.input), "{method}");
            let stages = recorder.stages.into_inner().unwrap();
            let totals: Vec<u64> = stages.iter().map(|s| s.1).collect();
            let expected: Vec<u64> = match method {
                Method::Bc | Method::BcIrm => vec![40],
                Method::Ccil => vec![40, 20],
                Method::Ibc => vec![30, 1, 40 + 20],
            };
            assert_eq!(totals, expected, "{method}: {stages:?}");
            for (name, total, done) in &stages {
                assert_eq!(done, total, "{method}: stage {name}");
            }
        }
    }
}
