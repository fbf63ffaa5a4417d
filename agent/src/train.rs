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
            let fitted = bc::train(demos, c)?;
            let report = serde_json::to_value(&fitted.report);
            (fitted.net, PolicyInput::Full, report)
        }
        MethodConfig::Ccil(c) => {
            let env = env.ok_or_else(|| LearnError::Config("CCIL's graph selection needs an environment".into()))?;
            let selection = EnvSpec {
                env_index: selection_env,
                ..env.clone()
            };
            let trained = ccil::train(demos, c, &selection)?;
            let input = trained.input();
            let report = serde_json::to_value(&trained.report);
            (trained.net, input, report)
        }
        MethodConfig::Ibc(c) => {
            // The true state is the first dims of the observation.
            let true_dims = env.map(|e| e.task.obs_dim());
            let trained = ibc::train(demos, c, true_dims)?;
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
