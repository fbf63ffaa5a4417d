//! The constructors' arguments as Python passes them, parsed into the
//! envs' [`EnvSpec`] and [`VectorConfig`].

use ibc_envs::vector::{AutoresetMode, RngMode, VectorConfig};
use ibc_envs::{EnvSpec, LunarLanderConfig, SpuriousConfig, Task};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::common::value_error;

/// Upper bound on `num_threads`: far beyond any useful count, low enough that
/// starting the pool cannot stall the interpreter.
const MAX_THREADS: usize = 256;

/// A task name as the envs know it.
pub(crate) fn parse_task(task: &str) -> PyResult<Task> {
    task.parse().map_err(value_error)
}

/// The spec of both classes' constructors: the task, its arguments (the
/// LunarLander ones as JSON), the environment index and the injection's
/// configuration as JSON, and the time limit.
pub(crate) fn parse_spec(
    task: &str,
    env_index: Option<i64>,
    spurious: Option<&str>,
    sutton_barto_reward: bool,
    lunar_lander: Option<&str>,
    max_episode_steps: Option<u32>,
) -> PyResult<EnvSpec> {
    let mut spec = EnvSpec::new(parse_task(task)?);
    spec.cartpole.sutton_barto_reward = sutton_barto_reward;
    if let Some(json) = lunar_lander {
        spec.lunar_lander = serde_json::from_str::<LunarLanderConfig>(json)
            .map_err(|e| PyValueError::new_err(format!("invalid LunarLander arguments: {e}")))?;
        // The caller's kwargs override the registered ones, as in gymnasium:
        // LunarLanderContinuous-v3 with continuous=False is the discrete task.
        if spec.task == Task::LunarLanderContinuous && !spec.lunar_lander.continuous {
            spec.task = Task::LunarLander;
        }
    }
    spec.max_episode_steps = max_episode_steps;
    if let Some(e) = env_index {
        if e < 0 {
            return Err(PyValueError::new_err(format!(
                "env_index must be a non-negative integer, got {e}"
            )));
        }
        let e = u32::try_from(e).map_err(|_| PyValueError::new_err(format!("env_index {e} is too large")))?;
        spec.env_index = Some(e);
    }
    if let Some(json) = spurious {
        spec.spurious = serde_json::from_str::<SpuriousConfig>(json)
            .map_err(|e| PyValueError::new_err(format!("invalid spurious configuration: {e}")))?;
    }
    // Building the injection validates the configuration.
    spec.injection().map_err(value_error)?;
    Ok(spec)
}

/// Checks `num_threads` (before anything else a vector env's constructor
/// reads).
pub(crate) fn check_threads(num_threads: usize) -> PyResult<()> {
    if num_threads > MAX_THREADS {
        return Err(PyValueError::new_err(format!(
            "num_threads must be at most {MAX_THREADS}, got {num_threads}"
        )));
    }
    Ok(())
}

/// The vector env's arguments: `autoreset_mode` as `"next_step"` or
/// `"same_step"` (any case, with or without the underscore), `rng_mode` as
/// `"shared"` or `"per_env"`.
pub(crate) fn parse_vector_config(
    num_envs: usize,
    autoreset_mode: &str,
    rng_mode: &str,
    max_episode_steps: u32,
    num_threads: usize,
) -> PyResult<VectorConfig> {
    let autoreset_mode = match autoreset_mode.to_ascii_lowercase().as_str() {
        "next_step" | "nextstep" => AutoresetMode::NextStep,
        "same_step" | "samestep" => AutoresetMode::SameStep,
        other => {
            return Err(PyValueError::new_err(format!(
                "unsupported autoreset_mode {other:?}: expected NextStep or SameStep"
            )));
        }
    };
    let rng_mode = match rng_mode {
        "shared" => RngMode::Shared,
        "per_env" => RngMode::PerEnv,
        other => {
            return Err(PyValueError::new_err(format!(
                "rng_mode must be 'shared' or 'per_env', got {other:?}"
            )));
        }
    };
    Ok(VectorConfig {
        num_envs,
        autoreset_mode,
        rng_mode,
        max_episode_steps,
        num_threads,
    })
}
