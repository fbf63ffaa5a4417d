//! gymnasium's `EnvSpec` as JSON (`EnvSpec.to_json` / `EnvSpec.from_json`),
//! the `env_spec` a Minari dataset carries so that
//! `dataset.recover_environment()` can call `gymnasium.make` on it.
//!
//! For this crate's environments the spec is the one
//! `gymnasium.make("ibc_gym/<task id>", env_index=e, ...)` gives: the
//! `ibc_gym` registration (entry points `ibc_gym.envs:<Name>Env` and
//! `ibc_gym.vector:<Name>VectorEnv`, where `<Name>` is the task id without
//! its version), the time limit, the reward threshold and, as `kwargs`,
//! exactly the `make` keyword arguments that differ from the defaults. The
//! entry point imports `ibc_gym`, so a fresh interpreter needs no import.

use ibc_envs::{CopycatConfig, EnvSpec, LunarLanderConfig, SpuriousConfig, Task};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};

use super::error::DatasetError;
use super::pyjson;

/// The namespace of the `ibc_gym` registrations.
pub const IBC_GYM_NAMESPACE: &str = "ibc_gym";

/// The fields of gymnasium's `EnvSpec` that `to_json` writes, in its order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GymEnvSpec {
    /// The id `gymnasium.make` was called with, e.g. `ibc_gym/CartPole-v1`.
    pub id: String,
    /// `module:attribute` of the environment class.
    #[serde(default)]
    pub entry_point: Option<String>,
    /// The score at which the task counts as solved.
    #[serde(default)]
    pub reward_threshold: Option<f64>,
    /// Whether the environment is nondeterministic.
    #[serde(default)]
    pub nondeterministic: bool,
    /// The time limit (`None`: none).
    #[serde(default)]
    pub max_episode_steps: Option<u64>,
    /// Whether `make` adds the `OrderEnforcing` wrapper.
    #[serde(default = "default_true")]
    pub order_enforce: bool,
    /// Whether `make` skips the `PassiveEnvChecker`.
    #[serde(default)]
    pub disable_env_checker: bool,
    /// Keyword arguments of the environment's constructor.
    #[serde(default)]
    pub kwargs: Map<String, Value>,
    /// Wrapper specs applied after `make` (gymnasium's `WrapperSpec` dicts).
    #[serde(default)]
    pub additional_wrappers: Vec<Value>,
    /// `module:attribute` of the vector environment class.
    #[serde(default)]
    pub vector_entry_point: Option<String>,
    /// Keys of other gymnasium versions (kept as they are).
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

fn default_true() -> bool {
    true
}

/// The task id without its version: `CartPole-v1` -> `CartPole`.
pub fn task_name(task: Task) -> &'static str {
    let id = task.id();
    id.rsplit_once("-v").map_or(id, |(name, _)| name)
}

/// The `make` keyword arguments of a task's own configuration that differ
/// from its defaults. The one place a new task's arguments are listed.
fn task_kwargs(spec: &EnvSpec, kwargs: &mut Map<String, Value>) {
    match spec.task {
        Task::CartPole => {
            if spec.cartpole.sutton_barto_reward {
                kwargs.insert("sutton_barto_reward".into(), Value::Bool(true));
            }
        }
        Task::Acrobot => {}
        Task::LunarLander | Task::LunarLanderContinuous => {
            let (cfg, def) = (&spec.lunar_lander, LunarLanderConfig::default());
            // LunarLanderContinuous-v3 is continuous by registration.
            if cfg.continuous && spec.task == Task::LunarLander {
                kwargs.insert("continuous".into(), Value::Bool(true));
            }
            if cfg.gravity != def.gravity {
                kwargs.insert("gravity".into(), json!(cfg.gravity));
            }
            if cfg.enable_wind != def.enable_wind {
                kwargs.insert("enable_wind".into(), json!(cfg.enable_wind));
            }
            if cfg.wind_power != def.wind_power {
                kwargs.insert("wind_power".into(), json!(cfg.wind_power));
            }
            if cfg.turbulence_power != def.turbulence_power {
                kwargs.insert("turbulence_power".into(), json!(cfg.turbulence_power));
            }
        }
    }
}

/// The injection keyword arguments of `ibc_gym` that differ from the defaults.
fn spurious_kwargs(spec: &EnvSpec, kwargs: &mut Map<String, Value>) -> Result<(), DatasetError> {
    let Some(injection) = spec.injection()? else {
        return Ok(());
    };
    let (cfg, def) = (&spec.spurious, SpuriousConfig::default());
    if cfg.num_spurious != def.num_spurious {
        kwargs.insert("num_spurious".into(), json!(cfg.num_spurious));
    }
    if let Some(dims) = &cfg.source_dims {
        kwargs.insert("source_dims".into(), json!(dims));
    }
    if cfg.train_mixing != def.train_mixing {
        // ibc_gym takes each matrix as rows (`len(source_dims) x k`).
        let k = injection.num_spurious.max(1);
        let mats: Vec<Vec<&[f64]>> = cfg.train_mixing.iter().map(|m| m.chunks(k).collect()).collect();
        kwargs.insert("train_mixing".into(), json!(mats));
    }
    if cfg.noise_std != def.noise_std {
        kwargs.insert("noise_std".into(), json!(cfg.noise_std));
    }
    if cfg.indicator != def.indicator {
        kwargs.insert("indicator".into(), json!(cfg.indicator));
    }
    if let Some(c) = &cfg.copycat {
        kwargs.insert("copycat".into(), copycat_kwarg(c));
    }
    Ok(())
}

/// The `copycat` keyword argument of `ibc_gym`: `True` for the defaults
/// (copy in every environment, fill 0), else a dict of the fields that
/// differ from them.
fn copycat_kwarg(c: &CopycatConfig) -> Value {
    let def = CopycatConfig::default();
    if *c == def {
        return Value::Bool(true);
    }
    let mut m = Map::new();
    if let Some(envs) = &c.envs {
        m.insert("envs".into(), json!(envs));
    }
    if c.fill != def.fill {
        m.insert("fill".into(), json!(c.fill));
    }
    Value::Object(m)
}

/// The `copycat` keyword argument as `ibc_gym` takes it: `True`, `False`
/// (none), `None` (none) or a dict with `envs` and `fill`.
fn parse_copycat_kwarg(v: &Value) -> Result<Option<CopycatConfig>, serde_json::Error> {
    match v {
        Value::Null | Value::Bool(false) => Ok(None),
        Value::Bool(true) => Ok(Some(CopycatConfig::default())),
        other => serde_json::from_value(other.clone()).map(Some),
    }
}

impl GymEnvSpec {
    /// The spec `gymnasium.make` gives for `spec` through `ibc_gym`.
    pub fn from_env_spec(spec: &EnvSpec) -> Result<Self, DatasetError> {
        let name = task_name(spec.task);
        let mut kwargs = Map::new();
        if let Some(e) = spec.env_index {
            kwargs.insert("env_index".into(), json!(e));
            spurious_kwargs(spec, &mut kwargs)?;
        }
        task_kwargs(spec, &mut kwargs);
        let limit = spec.time_limit();
        Ok(Self {
            id: format!("{IBC_GYM_NAMESPACE}/{}", spec.task.id()),
            entry_point: Some(format!("{IBC_GYM_NAMESPACE}.envs:{name}Env")),
            reward_threshold: Some(spec.task.reward_threshold()),
            nondeterministic: false,
            max_episode_steps: (limit > 0).then_some(u64::from(limit)),
            order_enforce: true,
            disable_env_checker: false,
            kwargs,
            additional_wrappers: Vec::new(),
            vector_entry_point: Some(format!("{IBC_GYM_NAMESPACE}.vector:{name}VectorEnv")),
            extra: Map::new(),
        })
    }

    /// The [`EnvSpec`] of an `ibc_gym` spec, e.g. to rebuild a dataset's
    /// environment in Rust. Fails for other environments and for keyword
    /// arguments `ibc_gym` does not take.
    pub fn to_env_spec(&self) -> Result<EnvSpec, DatasetError> {
        let bad = |reason: String| DatasetError::UnsupportedEnvSpec {
            id: self.id.clone(),
            reason,
        };
        let task_id = self
            .id
            .strip_prefix(IBC_GYM_NAMESPACE)
            .and_then(|s| s.strip_prefix('/'))
            .ok_or_else(|| bad("not an ibc_gym environment".into()))?;
        let task: Task = task_id.parse().map_err(|e| bad(format!("{e}")))?;
        let mut spec = EnvSpec::new(task);
        spec.max_episode_steps = match self.max_episode_steps {
            None => Some(0),
            Some(n) if n == u64::from(task.max_episode_steps()) => None,
            Some(n) => Some(u32::try_from(n).map_err(|_| bad(format!("max_episode_steps {n} is too large")))?),
        };
        let mut spurious = Map::new();
        for (key, v) in &self.kwargs {
            let parse_err = |e: serde_json::Error| bad(format!("kwarg {key}: {e}"));
            match key.as_str() {
                "env_index" => spec.env_index = serde_json::from_value(v.clone()).map_err(parse_err)?,
                "render_mode" => {}
                "sutton_barto_reward" if task == Task::CartPole => {
                    spec.cartpole.sutton_barto_reward = serde_json::from_value(v.clone()).map_err(parse_err)?;
                }
                "continuous" if task == Task::LunarLander => {
                    spec.lunar_lander.continuous = serde_json::from_value(v.clone()).map_err(parse_err)?;
                }
                "gravity" | "enable_wind" | "wind_power" | "turbulence_power"
                    if matches!(task, Task::LunarLander | Task::LunarLanderContinuous) =>
                {
                    let mut cfg = serde_json::to_value(spec.lunar_lander).map_err(parse_err)?;
                    cfg[key.as_str()] = v.clone();
                    spec.lunar_lander = serde_json::from_value(cfg).map_err(parse_err)?;
                }
                "train_mixing" => {
                    let mats: Vec<Vec<Vec<f64>>> = serde_json::from_value(v.clone()).map_err(parse_err)?;
                    let flat: Vec<Vec<f64>> = mats.into_iter().map(|m| m.concat()).collect();
                    spurious.insert(key.clone(), json!(flat));
                }
                "num_spurious" | "source_dims" | "noise_std" | "indicator" => {
                    spurious.insert(key.clone(), v.clone());
                }
                "copycat" => {
                    if let Some(c) = parse_copycat_kwarg(v).map_err(parse_err)? {
                        let c = serde_json::to_value(c).map_err(parse_err)?;
                        spurious.insert(key.clone(), c);
                    }
                }
                _ => return Err(bad(format!("unknown kwarg {key:?}"))),
            }
        }
        if !spurious.is_empty() {
            if spec.env_index.is_none() {
                return Err(bad("injection kwargs without an env_index".into()));
            }
            spec.spurious = serde_json::from_value(Value::Object(spurious)).map_err(|e| bad(format!("{e}")))?;
        }
        spec.injection()?;
        Ok(spec)
    }

    /// `EnvSpec.to_json()`: the JSON text, laid out as Python writes it.
    pub fn to_json(&self) -> String {
        // A struct of strings, numbers and JSON values always serializes.
        pyjson::to_string(self).unwrap_or_default()
    }

    /// `EnvSpec.from_json(text)`.
    pub fn from_json(text: &str) -> Result<Self, serde_json::Error> {
        pyjson::from_str(text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cartpole_spec_matches_gymnasium_make() {
        let spec = EnvSpec::new(Task::CartPole).with_env_index(1);
        let gym = GymEnvSpec::from_env_spec(&spec).expect("spec");
        // What `gymnasium.make("ibc_gym/CartPole-v1", env_index=1).spec.to_json()` prints.
        assert_eq!(
            gym.to_json(),
            r#"{"id": "ibc_gym/CartPole-v1", "entry_point": "ibc_gym.envs:CartPoleEnv", "reward_threshold": 475.0, "nondeterministic": false, "max_episode_steps": 500, "order_enforce": true, "disable_env_checker": false, "kwargs": {"env_index": 1}, "additional_wrappers": [], "vector_entry_point": "ibc_gym.vector:CartPoleVectorEnv"}"#
        );
        assert_eq!(GymEnvSpec::from_json(&gym.to_json()).expect("parses"), gym);
    }

    #[test]
    fn specs_round_trip_through_kwargs() {
        let mut custom = EnvSpec::new(Task::CartPole).with_env_index(4);
        custom.spurious.noise_std = 0.01;
        custom.spurious.indicator = false;
        custom.spurious.source_dims = Some(vec![0, 2]);
        custom.spurious.num_spurious = 2;
        custom.spurious.train_mixing = vec![vec![1.0, 0.0, 0.0, 1.0], vec![2.0, 1.0, 1.0, 2.0]];
        custom.cartpole.sutton_barto_reward = true;
        custom.max_episode_steps = Some(50);
        let mut plain = EnvSpec::new(Task::Acrobot);
        plain.max_episode_steps = Some(0);
        let mut lander = EnvSpec::new(Task::LunarLander).with_env_index(3);
        lander.lunar_lander.continuous = true;
        lander.lunar_lander.gravity = -5.0;
        lander.lunar_lander.enable_wind = true;
        lander.lunar_lander.turbulence_power = 0.5;
        let mut continuous = EnvSpec::new(Task::LunarLanderContinuous);
        continuous.lunar_lander.wind_power = 5.0;
        let mut copycat = EnvSpec::new(Task::CartPole).with_env_index(1);
        copycat.spurious.copycat = Some(CopycatConfig::default());
        let mut copycat_custom = EnvSpec::new(Task::LunarLanderContinuous).with_env_index(2);
        copycat_custom.spurious.num_spurious = 0;
        copycat_custom.spurious.copycat = Some(CopycatConfig {
            envs: Some(vec![0, 2]),
            fill: -0.5,
        });
        for spec in [
            custom,
            plain,
            EnvSpec::new(Task::Acrobot).with_env_index(0),
            lander,
            continuous,
            copycat,
            copycat_custom,
        ] {
            let gym = GymEnvSpec::from_env_spec(&spec).expect("spec");
            let back = GymEnvSpec::from_json(&gym.to_json()).expect("parses");
            assert_eq!(back.to_env_spec().expect("ibc spec"), spec);
        }
    }

    #[test]
    fn copycat_kwargs_are_what_ibc_gym_takes() {
        let mut spec = EnvSpec::new(Task::CartPole).with_env_index(0);
        spec.spurious.copycat = Some(CopycatConfig::default());
        let gym = GymEnvSpec::from_env_spec(&spec).expect("spec");
        assert_eq!(gym.kwargs["copycat"], json!(true));
        spec.spurious.copycat = Some(CopycatConfig { envs: None, fill: 2.0 });
        let gym = GymEnvSpec::from_env_spec(&spec).expect("spec");
        assert_eq!(gym.kwargs["copycat"], json!({"fill": 2.0}));
        // False and None mean no copycat; unknown keys are refused.
        let mut gym = GymEnvSpec::from_env_spec(&EnvSpec::new(Task::CartPole).with_env_index(0)).expect("spec");
        for off in [json!(false), Value::Null] {
            gym.kwargs.insert("copycat".into(), off);
            assert_eq!(gym.to_env_spec().expect("spec").spurious.copycat, None);
        }
        gym.kwargs.insert("copycat".into(), json!({"fil": 1.0}));
        assert!(matches!(
            gym.to_env_spec(),
            Err(DatasetError::UnsupportedEnvSpec { .. })
        ));
    }

    #[test]
    fn foreign_or_unknown_specs_are_rejected() {
        let mut gym = GymEnvSpec::from_env_spec(&EnvSpec::new(Task::CartPole)).expect("spec");
        gym.kwargs.insert("gravity".into(), json!(9.8));
        assert!(matches!(
            gym.to_env_spec(),
            Err(DatasetError::UnsupportedEnvSpec { .. })
        ));
        gym.kwargs.clear();
        gym.id = "CartPole-v1".into();
        assert!(matches!(
            gym.to_env_spec(),
            Err(DatasetError::UnsupportedEnvSpec { .. })
        ));
    }
}
