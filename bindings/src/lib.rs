//! Python bindings of `ibc-envs` and `ibc-agent`: the native core of the
//! `ibc_gym` package.
//!
//! The Python classes in `ibc_gym.envs` and `ibc_gym.vector` are the public
//! API (gymnasium `Env`/`VectorEnv` subclasses); this module holds the Rust
//! objects they delegate to. Every Rust error becomes the Python exception
//! gymnasium raises in the same situation; nothing panics across the FFI.
//!
//! - `env`: `_core.Env`, one environment;
//! - `vector`: `_core.VectorEnv`, a batch stepped in one call;
//! - `common`: what both share (errors, actions, frames, spaces, generator
//!   states and snapshots between Python and Rust);
//! - `spec`: the constructors' arguments parsed into an `EnvSpec`;
//! - `pool`: recycled result arrays;
//! - `constants`: `_core.TASK_CONSTANTS`, the tasks' gymnasium attributes;
//! - `agents`: `_core.Policy` and the learners behind `ibc_gym.agents` and
//!   `ibc_gym.benchmark` (training, evaluation, scoring an outside method).

mod agents;
mod common;
mod constants;
mod env;
mod pool;
mod spec;
mod vector;

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// The mixing matrix of an unseen environment (row-major `d x k`).
#[pyfunction]
fn unseen_mixing(task: &str, env_index: u32, d: usize, k: usize) -> PyResult<Vec<f64>> {
    let task = spec::parse_task(task)?;
    if k == 0 || k > d {
        return Err(PyValueError::new_err(format!("need 1 <= k <= d, got d={d}, k={k}")));
    }
    Ok(ibc_envs::spurious::unseen_mixing(task.id(), env_index, d, k))
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<env::PyEnv>()?;
    m.add_class::<vector::PyVectorEnv>()?;
    m.add_function(wrap_pyfunction!(unseen_mixing, m)?)?;
    m.add_class::<agents::PyPolicy>()?;
    m.add_function(wrap_pyfunction!(agents::train, m)?)?;
    m.add_function(wrap_pyfunction!(agents::parse_env_list, m)?)?;
    m.add_function(wrap_pyfunction!(agents::score, m)?)?;
    m.add_function(wrap_pyfunction!(agents::demonstrations, m)?)?;
    m.add("TASK_CONSTANTS", constants::task_constants(m.py())?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
