//! `ibc_gym._core.VectorEnv`: a batch of environments behind
//! `ibc_gym.vector.RustVectorEnv`, stepped in one call.

use ibc_envs::registry::BatchEnv;
use ibc_envs::vector::BatchAction;
use ibc_envs::{EnvError, EnvSpec, ResetOptions, Seed, Space};
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::common::{
    RngTuple, float32_array, frame, gym_error, invalid_action, json, restore, rng_state, set_rng_state, space_info,
    to_py_err, value_error,
};
use crate::pool::ArrayPool;
use crate::spec::{check_threads, parse_spec, parse_vector_config};

/// A batch of environments stepped in one call.
#[pyclass(module = "ibc_gym._core", name = "VectorEnv")]
pub(crate) struct PyVectorEnv {
    env: Box<dyn BatchEnv>,
    spec: EnvSpec,
    reward_f32: bool,
    obs_pool: ArrayPool<f32>,
    reward_pool_f32: ArrayPool<f32>,
    reward_pool_f64: ArrayPool<f64>,
    term_pool: ArrayPool<bool>,
    trunc_pool: ArrayPool<bool>,
    reward_scratch: Vec<f32>,
}

/// A batch of discrete actions as a contiguous int64 array of `n`, as
/// gymnasium's `MultiDiscrete` accepts them (integer or boolean arrays and
/// sequences); an int64 array passes through untouched.
fn discrete_batch<'py>(actions: &Bound<'py, PyAny>, n: usize) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let py = actions.py();
    let arr = match actions.cast::<PyArray1<i64>>() {
        Ok(a) if a.is_c_contiguous() => a.clone(),
        _ => {
            let np = py.import(intern!(py, "numpy"))?;
            let arr = np
                .call_method1(intern!(py, "asarray"), (actions,))
                .map_err(|_| invalid_action(actions))?;
            let kind: String = arr
                .getattr(intern!(py, "dtype"))?
                .getattr(intern!(py, "kind"))?
                .extract()?;
            if kind != "i" && kind != "u" && kind != "b" {
                return Err(invalid_action(actions));
            }
            // Values beyond int64 cannot be valid actions.
            if arr.getattr(intern!(py, "size"))?.extract::<usize>()? > 0
                && arr.call_method0(intern!(py, "max"))?.gt(i64::MAX)?
            {
                return Err(invalid_action(actions));
            }
            np.call_method1(intern!(py, "ascontiguousarray"), (arr, intern!(py, "int64")))?
                .cast_into::<PyArray1<i64>>()
                .map_err(|_| invalid_action(actions))?
        }
    };
    if arr.ndim() != 1 || arr.len() != n {
        return Err(invalid_action(actions));
    }
    Ok(arr)
}

/// A batch of continuous actions as a contiguous float32 `n x dim` array.
fn continuous_batch<'py>(actions: &Bound<'py, PyAny>, n: usize, dim: usize) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let arr = float32_array::<numpy::Ix2>(actions, intern!(actions.py(), "ascontiguousarray"))?;
    if arr.shape() != [n, dim] {
        return Err(invalid_action(actions));
    }
    Ok(arr)
}

/// The Python exception of a failed batch step: gymnasium's invalid-action
/// error for a wrong action or batch, and what `SyncVectorEnv` raises (its
/// envs' `OrderEnforcing`) for a step before reset.
fn step_error(py: Python<'_>, e: EnvError, actions: &Bound<'_, PyAny>) -> PyErr {
    match e {
        EnvError::InvalidAction { .. } | EnvError::BatchShape { .. } => invalid_action(actions),
        EnvError::ResetNeeded => gym_error(
            py,
            "ResetNeeded",
            "Cannot call env.step() before calling env.reset()".into(),
        ),
        e => to_py_err(py, e),
    }
}

#[pymethods]
impl PyVectorEnv {
    #[new]
    #[pyo3(signature = (task, num_envs, env_index=None, spurious=None, sutton_barto_reward=false,
        autoreset_mode="next_step", rng_mode="per_env", max_episode_steps=500, num_threads=1, reward_f32=false,
        lunar_lander=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        task: &str,
        num_envs: usize,
        env_index: Option<i64>,
        spurious: Option<&str>,
        sutton_barto_reward: bool,
        autoreset_mode: &str,
        rng_mode: &str,
        max_episode_steps: u32,
        num_threads: usize,
        reward_f32: bool,
        lunar_lander: Option<&str>,
    ) -> PyResult<Self> {
        check_threads(num_threads)?;
        let spec = parse_spec(task, env_index, spurious, sutton_barto_reward, lunar_lander, None)?;
        let config = parse_vector_config(num_envs, autoreset_mode, rng_mode, max_episode_steps, num_threads)?;
        let env = ibc_envs::make_vec(&spec, config).map_err(value_error)?;
        Ok(Self {
            env,
            spec,
            reward_f32,
            obs_pool: ArrayPool::new(),
            reward_pool_f32: ArrayPool::new(),
            reward_pool_f64: ArrayPool::new(),
            term_pool: ArrayPool::new(),
            trunc_pool: ArrayPool::new(),
            reward_scratch: vec![0.0; num_envs],
        })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.env.num_envs()
    }

    #[pyo3(signature = (seed=None, seeds=None, low=None, high=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<Vec<u32>>,
        seeds: Option<Vec<Option<Vec<u32>>>>,
        low: Option<f64>,
        high: Option<f64>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let opts = ResetOptions { low, high };
        let n = self.env.num_envs();
        let dim = self.env.single_observation_space().dim();
        // SAFETY: every element of the uninitialised array is written below
        // before it is returned; on an error it is dropped unread.
        let out = unsafe { PyArray2::<f32>::new(py, [n, dim], false) };
        // SAFETY: `out` was just created, is contiguous and not shared.
        let slice = unsafe { out.as_slice_mut() }.map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        match seeds {
            Some(seeds) => {
                let seeds: Vec<Option<Seed>> = seeds.into_iter().map(|s| s.map(Seed::from_words)).collect();
                self.env.reset_with_seeds(&seeds, &opts).map_err(|e| to_py_err(py, e))?;
                slice.copy_from_slice(self.env.obs());
            }
            None => {
                let seed = seed.map(Seed::from_words);
                self.env
                    .reset_into(seed.as_ref(), &opts, slice)
                    .map_err(|e| to_py_err(py, e))?;
            }
        }
        Ok(out)
    }

    /// Steps; returns gymnasium's `(obs, rewards, terminations,
    /// truncations, infos)`. Result arrays are fresh or recycled ones nobody
    /// holds; rewards are float32 when the env was built with `reward_f32`
    /// (gymnasium's CartPoleVectorEnv), else float64 (SyncVectorEnv).
    fn step<'py>(&mut self, py: Python<'py>, actions: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyTuple>> {
        let n = self.env.num_envs();
        let dim = self.env.single_observation_space().dim();
        let discrete;
        let continuous;
        let batch = match self.env.single_action_space() {
            Space::Discrete(_) => {
                discrete = discrete_batch(actions, n)?;
                // SAFETY: the GIL is held for the whole call and no Python code
                // runs until it returns, so nothing can write to the action
                // array while it is read (this skips rust-numpy's dynamic
                // borrow bookkeeping).
                BatchAction::Discrete(unsafe { discrete.as_slice() }.map_err(|_| invalid_action(actions))?)
            }
            Space::Box(b) => {
                continuous = continuous_batch(actions, n, b.dim())?;
                // SAFETY: as above.
                let values = unsafe { continuous.as_slice() }.map_err(|_| invalid_action(actions))?;
                if values.iter().any(|v| !v.is_finite()) {
                    return Err(PyValueError::new_err("actions contain NaN or infinity"));
                }
                BatchAction::Continuous(values)
            }
        };
        let out = self.obs_pool.acquire(py, &[n, dim]);
        // SAFETY: `acquire` returns a contiguous array nobody else holds.
        let slice = unsafe { out.as_slice_mut() }.map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        self.env
            .step_into(batch, slice)
            .map_err(|e| step_error(py, e, actions))?;
        let rewards = if self.reward_f32 {
            for (d, &r) in self.reward_scratch.iter_mut().zip(self.env.rewards()) {
                *d = r as f32;
            }
            self.reward_pool_f32.emit(py, &[n], &self.reward_scratch).into_any()
        } else {
            self.reward_pool_f64.emit(py, &[n], self.env.rewards()).into_any()
        };
        let terms = self.term_pool.emit(py, &[n], self.env.terminations());
        let truncs = self.trunc_pool.emit(py, &[n], self.env.truncations());
        let mask = self.env.final_mask();
        let infos = if mask.iter().any(|&m| m) {
            // SameStep: gymnasium's layout, built by the Python side.
            let fo = PyArray1::from_slice(py, self.env.final_obs()).reshape([n, dim])?;
            py.import(intern!(py, "ibc_gym.vector"))?
                .call_method1(intern!(py, "same_step_infos"), (fo, PyArray1::from_slice(py, mask)))?
        } else {
            PyDict::new(py).into_any()
        };
        PyTuple::new(
            py,
            [out.into_any(), rewards, terms.into_any(), truncs.into_any(), infos],
        )
    }

    /// The current frame of every copy, `(H, W, 3)` uint8 each.
    fn render<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyArray3<u8>>>> {
        let frames = self.env.render().map_err(|e| to_py_err(py, e))?;
        frames.iter().map(|f| frame(py, f)).collect()
    }

    fn close(&mut self) {
        self.env.close();
    }

    fn obs_low<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.env.single_observation_space().low)
    }

    fn obs_high<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.env.single_observation_space().high)
    }

    /// `("discrete", n, start)` or `("box", low, high)` of one copy.
    fn action_space_info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        space_info(py, self.env.single_action_space())
    }

    /// `(state, inc, has_uint32, uinteger)` of the batch generator (copy 0's
    /// in per-env mode).
    fn rng_state(&self) -> RngTuple {
        rng_state(self.env.np_random())
    }

    fn set_rng_state(&mut self, state: u128, inc: u128, has_uint32: bool, uinteger: u32) {
        set_rng_state(self.env.np_random_mut(), (state, inc, has_uint32, uinteger));
    }

    fn true_cause_mask(&self) -> Vec<bool> {
        self.env.true_cause_mask()
    }

    /// The entangling matrix (`n x n` float64), or None when not entangled.
    fn entangle_matrix<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, numpy::PyArray2<f64>>>> {
        crate::common::entangle_matrix(py, &self.spec)
    }

    fn spec_json(&self) -> PyResult<String> {
        json(serde_json::to_string(&self.spec))
    }

    /// The complete mutable state as JSON (for pickling).
    fn snapshot(&self) -> PyResult<String> {
        json(serde_json::to_string(&self.env.snapshot()))
    }

    fn restore(&mut self, py: Python<'_>, snapshot: &str) -> PyResult<()> {
        restore(py, snapshot, |v| self.env.restore(v))
    }
}
