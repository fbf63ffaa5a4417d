//! Task ids and a `make` that builds any configured environment, the Rust
//! counterpart of `gymnasium.make` / `gymnasium.make_vec`.

use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::acrobot::{self, Acrobot};
use crate::cartpole::{self, CartPole, CartPoleConfig};
use crate::env::{Dynamics, Env, ResetOptions, TaskEnv, TimeLimit};
use crate::error::EnvError;
use crate::lunar_lander::{self, LunarLander, LunarLanderConfig};
use crate::render::RgbImage;
use crate::seeding::{Pcg64, Seed};
use crate::spaces::{BoxSpace, Space};
use crate::spurious::{Spurious, SpuriousConfig, SpuriousInjection};
use crate::vector::{BatchAction, VectorConfig, VectorEnv};

/// The tasks this crate provides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Task {
    /// CartPole-v1.
    #[serde(rename = "CartPole-v1")]
    CartPole,
    /// Acrobot-v1.
    #[serde(rename = "Acrobot-v1")]
    Acrobot,
    /// LunarLander-v3 (discrete actions unless its config says continuous).
    #[serde(rename = "LunarLander-v3")]
    LunarLander,
    /// LunarLanderContinuous-v3: LunarLander with continuous actions.
    #[serde(rename = "LunarLanderContinuous-v3")]
    LunarLanderContinuous,
}

impl Task {
    /// Every task.
    pub const ALL: [Task; 4] = [
        Task::CartPole,
        Task::Acrobot,
        Task::LunarLander,
        Task::LunarLanderContinuous,
    ];

    /// The gymnasium id, e.g. `CartPole-v1`.
    pub fn id(self) -> &'static str {
        match self {
            Task::CartPole => "CartPole-v1",
            Task::Acrobot => "Acrobot-v1",
            Task::LunarLander => "LunarLander-v3",
            Task::LunarLanderContinuous => "LunarLanderContinuous-v3",
        }
    }

    /// The dimension of the task's own observation `s`.
    pub fn obs_dim(self) -> usize {
        match self {
            Task::CartPole => 4,
            Task::Acrobot => 6,
            Task::LunarLander | Task::LunarLanderContinuous => 8,
        }
    }

    /// The default time limit.
    pub fn max_episode_steps(self) -> u32 {
        match self {
            Task::CartPole => cartpole::MAX_EPISODE_STEPS,
            Task::Acrobot => acrobot::MAX_EPISODE_STEPS,
            Task::LunarLander | Task::LunarLanderContinuous => lunar_lander::MAX_EPISODE_STEPS,
        }
    }

    /// The reward threshold of gymnasium's registry.
    pub fn reward_threshold(self) -> f64 {
        match self {
            Task::CartPole => cartpole::REWARD_THRESHOLD,
            Task::Acrobot => acrobot::REWARD_THRESHOLD,
            Task::LunarLander | Task::LunarLanderContinuous => lunar_lander::REWARD_THRESHOLD,
        }
    }
}

impl std::fmt::Display for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.id())
    }
}

impl FromStr for Task {
    type Err = EnvError;
    /// Accepts the gymnasium id (with or without the `ibc_gym/` namespace)
    /// or a short name (`cartpole`, `acrobot`, `lunarlander`,
    /// `lunarlandercontinuous`), case-insensitively.
    fn from_str(s: &str) -> Result<Self, EnvError> {
        let name = s.strip_prefix("ibc_gym/").unwrap_or(s).to_ascii_lowercase();
        match name.as_str() {
            "cartpole" | "cartpole-v1" => Ok(Task::CartPole),
            "acrobot" | "acrobot-v1" => Ok(Task::Acrobot),
            "lunarlander" | "lunarlander-v3" => Ok(Task::LunarLander),
            "lunarlandercontinuous" | "lunarlandercontinuous-v3" => Ok(Task::LunarLanderContinuous),
            _ => Err(EnvError::InvalidConfig(format!(
                "unknown task {s:?}: expected one of CartPole-v1, Acrobot-v1, LunarLander-v3, \
                 LunarLanderContinuous-v3"
            ))),
        }
    }
}

/// Everything that defines an environment: the task, its arguments, the
/// environment index of the injection (`None` = the plain task) and the
/// time limit. Serializable, so datasets and results can carry it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvSpec {
    /// The task.
    pub task: Task,
    /// The environment index; `None` is the plain task.
    #[serde(default)]
    pub env_index: Option<u32>,
    /// The injection scheme (used when `env_index` is set).
    #[serde(default)]
    pub spurious: SpuriousConfig,
    /// CartPole's arguments (ignored by other tasks).
    #[serde(default)]
    pub cartpole: CartPoleConfig,
    /// LunarLander's arguments (ignored by other tasks; `continuous` is
    /// forced on for `LunarLanderContinuous-v3`).
    #[serde(default)]
    pub lunar_lander: LunarLanderConfig,
    /// Time limit; `None` uses the task's default, `Some(0)` disables it.
    #[serde(default)]
    pub max_episode_steps: Option<u32>,
}

impl EnvSpec {
    /// The plain task with defaults.
    pub fn new(task: Task) -> Self {
        Self {
            task,
            env_index: None,
            spurious: SpuriousConfig::default(),
            cartpole: CartPoleConfig::default(),
            lunar_lander: LunarLanderConfig::default(),
            max_episode_steps: None,
        }
    }

    /// LunarLander's effective arguments.
    pub fn lunar_lander_config(&self) -> LunarLanderConfig {
        LunarLanderConfig {
            continuous: self.lunar_lander.continuous || self.task == Task::LunarLanderContinuous,
            ..self.lunar_lander
        }
    }

    /// The same spec in environment `e`.
    pub fn with_env_index(mut self, e: u32) -> Self {
        self.env_index = Some(e);
        self
    }

    /// The effective time limit (0 = none).
    pub fn time_limit(&self) -> u32 {
        self.max_episode_steps.unwrap_or_else(|| self.task.max_episode_steps())
    }

    /// The action space of the task with this spec's arguments.
    pub fn action_space(&self) -> Result<Space, EnvError> {
        Ok(match self.task {
            Task::CartPole => CartPole::new(self.cartpole).action_space(),
            Task::Acrobot => Acrobot::default().action_space(),
            Task::LunarLander | Task::LunarLanderContinuous => {
                LunarLander::new(self.lunar_lander_config())?.action_space()
            }
        })
    }

    /// The id of the dynamics this spec builds ([`Dynamics::id`]): the
    /// task's, except that LunarLander with continuous actions is
    /// `LunarLanderContinuous-v3` whichever LunarLander id the spec names, as
    /// in gymnasium, where the two are the same environment.
    pub fn dynamics_id(&self) -> &'static str {
        match self.task {
            Task::LunarLander | Task::LunarLanderContinuous if self.lunar_lander_config().continuous => {
                Task::LunarLanderContinuous.id()
            }
            Task::LunarLander | Task::LunarLanderContinuous => Task::LunarLander.id(),
            task => task.id(),
        }
    }

    /// The injection of this spec's environment, if any: the one the
    /// environments [`make`] and [`make_vec`] build apply (its unseen mixing
    /// is drawn for [`EnvSpec::dynamics_id`]).
    pub fn injection(&self) -> Result<Option<SpuriousInjection>, EnvError> {
        let Some(e) = self.env_index else { return Ok(None) };
        let actions = self.action_space()?;
        SpuriousInjection::with_action_space(self.dynamics_id(), self.task.obs_dim(), &actions, e, &self.spurious)
            .map(Some)
    }
}

fn wrap_env<D: Dynamics + 'static>(d: D, spec: &EnvSpec) -> Result<Box<dyn Env>, EnvError> {
    let base = TaskEnv::new(d);
    let limit = spec.time_limit();
    let timed: Box<dyn Env> = if limit > 0 {
        Box::new(TimeLimit::new(base, limit))
    } else {
        Box::new(base)
    };
    match spec.env_index {
        None => Ok(timed),
        Some(e) => Ok(Box::new(Spurious::new(timed, e, &spec.spurious)?)),
    }
}

/// Builds the environment a spec describes (time limit included unless
/// disabled), like `gymnasium.make`.
pub fn make(spec: &EnvSpec) -> Result<Box<dyn Env>, EnvError> {
    match spec.task {
        Task::CartPole => wrap_env(CartPole::new(spec.cartpole), spec),
        Task::Acrobot => wrap_env(Acrobot::default(), spec),
        Task::LunarLander | Task::LunarLanderContinuous => {
            wrap_env(LunarLander::new(spec.lunar_lander_config())?, spec)
        }
    }
}

/// A type-erased vector env (what [`make_vec`] returns).
pub trait BatchEnv: Send + Sync {
    /// Number of copies.
    fn num_envs(&self) -> usize;
    /// The observation space of one copy.
    fn single_observation_space(&self) -> &BoxSpace;
    /// The action space of one copy.
    fn single_action_space(&self) -> &Space;
    /// See [`VectorEnv::reset_into`].
    fn reset_into(&mut self, seed: Option<&Seed>, options: &ResetOptions, obs: &mut [f32]) -> Result<(), EnvError>;
    /// See [`VectorEnv::reset_with_seeds`]; observations in [`BatchEnv::obs`].
    fn reset_with_seeds(&mut self, seeds: &[Option<Seed>], options: &ResetOptions) -> Result<(), EnvError>;
    /// See [`VectorEnv::step_into`].
    fn step_into(&mut self, actions: BatchAction<'_>, obs: &mut [f32]) -> Result<(), EnvError>;
    /// Observations of the last `reset_with_seeds`/internal call.
    fn obs(&self) -> &[f32];
    /// Rewards of the last step.
    fn rewards(&self) -> &[f64];
    /// Terminations of the last step.
    fn terminations(&self) -> &[bool];
    /// Truncations of the last step.
    fn truncations(&self) -> &[bool];
    /// Final observations (SameStep mode).
    fn final_obs(&self) -> &[f32];
    /// Which copies ended (SameStep mode).
    fn final_mask(&self) -> &[bool];
    /// The batch generator.
    fn np_random(&self) -> &Pcg64;
    /// Mutable batch generator.
    fn np_random_mut(&mut self) -> &mut Pcg64;
    /// Frames of every copy.
    fn render(&self) -> Result<Vec<RgbImage>, EnvError>;
    /// The true-cause mask of one copy's observation.
    fn true_cause_mask(&self) -> Vec<bool>;
    /// Closes the env.
    fn close(&mut self);
    /// The configuration.
    fn config(&self) -> &VectorConfig;
    /// See [`VectorEnv::snapshot`].
    fn snapshot(&self) -> serde_json::Value;
    /// See [`VectorEnv::restore`].
    fn restore(&mut self, snapshot: &serde_json::Value) -> Result<(), EnvError>;
}

impl<D: Dynamics + 'static> BatchEnv for VectorEnv<D> {
    fn num_envs(&self) -> usize {
        VectorEnv::num_envs(self)
    }
    fn single_observation_space(&self) -> &BoxSpace {
        VectorEnv::single_observation_space(self)
    }
    fn single_action_space(&self) -> &Space {
        VectorEnv::single_action_space(self)
    }
    fn reset_into(&mut self, seed: Option<&Seed>, options: &ResetOptions, obs: &mut [f32]) -> Result<(), EnvError> {
        VectorEnv::reset_into(self, seed, options, obs)
    }
    fn reset_with_seeds(&mut self, seeds: &[Option<Seed>], options: &ResetOptions) -> Result<(), EnvError> {
        VectorEnv::reset_with_seeds(self, seeds, options).map(|_| ())
    }
    fn step_into(&mut self, actions: BatchAction<'_>, obs: &mut [f32]) -> Result<(), EnvError> {
        VectorEnv::step_into(self, actions, obs)
    }
    fn obs(&self) -> &[f32] {
        VectorEnv::obs(self)
    }
    fn rewards(&self) -> &[f64] {
        VectorEnv::rewards(self)
    }
    fn terminations(&self) -> &[bool] {
        VectorEnv::terminations(self)
    }
    fn truncations(&self) -> &[bool] {
        VectorEnv::truncations(self)
    }
    fn final_obs(&self) -> &[f32] {
        VectorEnv::final_obs(self)
    }
    fn final_mask(&self) -> &[bool] {
        VectorEnv::final_mask(self)
    }
    fn np_random(&self) -> &Pcg64 {
        VectorEnv::np_random(self)
    }
    fn np_random_mut(&mut self) -> &mut Pcg64 {
        VectorEnv::np_random_mut(self)
    }
    fn render(&self) -> Result<Vec<RgbImage>, EnvError> {
        VectorEnv::render(self)
    }
    fn true_cause_mask(&self) -> Vec<bool> {
        VectorEnv::true_cause_mask(self)
    }
    fn close(&mut self) {
        VectorEnv::close(self)
    }
    fn config(&self) -> &VectorConfig {
        VectorEnv::config(self)
    }
    fn snapshot(&self) -> serde_json::Value {
        VectorEnv::snapshot(self)
    }
    fn restore(&mut self, snapshot: &serde_json::Value) -> Result<(), EnvError> {
        VectorEnv::restore(self, snapshot)
    }
}

/// Builds a vector env of a spec, like `gymnasium.make_vec`. The spec's
/// time limit overrides `config.max_episode_steps` when set.
pub fn make_vec(spec: &EnvSpec, mut config: VectorConfig) -> Result<Box<dyn BatchEnv>, EnvError> {
    if let Some(m) = spec.max_episode_steps {
        config.max_episode_steps = if m == 0 { u32::MAX } else { m };
    }
    let inj = spec.injection()?;
    Ok(match spec.task {
        Task::CartPole => Box::new(VectorEnv::new(CartPole::new(spec.cartpole), config, inj)?),
        Task::Acrobot => Box::new(VectorEnv::new(Acrobot::default(), config, inj)?),
        Task::LunarLander | Task::LunarLanderContinuous => Box::new(VectorEnv::new(
            LunarLander::new(spec.lunar_lander_config())?,
            config,
            inj,
        )?),
    })
}
