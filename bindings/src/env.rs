//! `ibc_gym._core.Env`: one environment behind `ibc_gym.envs.RustEnv`.

use ibc_envs::{Action, Env, EnvError, EnvSpec, ResetOptions, Seed, Space};
use numpy::{PyArray1, PyArray3, PyArrayDyn, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use pyo3::{IntoPyObjectExt, intern};

use crate::common::{
    RngTuple, extract_discrete, float32_array, frame, invalid_action, json, restore, rng_state, set_rng_state,
    space_info, to_py_err, value_error,
};
use crate::pool::ArrayPool;
use crate::spec::parse_spec;

/// One environment (the unwrapped gymnasium env; time limits are the
/// Python `TimeLimit` wrapper's job).
#[pyclass(module = "ibc_gym._core", name = "Env")]
pub(crate) struct PyEnv {
    env: Box<dyn Env>,
    spec: EnvSpec,
    pool: ArrayPool<f32>,
}

#[pymethods]
impl PyEnv {
    #[new]
    #[pyo3(signature = (task, env_index=None, spurious=None, sutton_barto_reward=false, lunar_lander=None))]
    fn new(
        task: &str,
        env_index: Option<i64>,
        spurious: Option<&str>,
        sutton_barto_reward: bool,
        lunar_lander: Option<&str>,
    ) -> PyResult<Self> {
        let spec = parse_spec(task, env_index, spurious, sutton_barto_reward, lunar_lander, Some(0))?;
        let env = ibc_envs::make(&spec).map_err(value_error)?;
        Ok(Self {
            env,
            spec,
            pool: ArrayPool::new(),
        })
    }

    /// Resets; returns the first observation.
    #[pyo3(signature = (seed=None, low=None, high=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        low: Option<f64>,
        high: Option<f64>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let opts = ResetOptions { low, high };
        let (obs, _) = self.env.reset(seed, &opts).map_err(|e| to_py_err(py, e))?;
        Ok(self.pool.emit(py, &[obs.len()], obs))
    }

    /// Reseeds every generator from a seed given as little-endian u32 words,
    /// without starting an episode.
    fn reseed(&mut self, words: Vec<u32>) {
        self.env.reseed(&Seed::from_words(words));
    }

    /// Steps; returns `(obs, reward, terminated, truncated, info)`.
    fn step<'py>(&mut self, py: Python<'py>, action: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyTuple>> {
        let buf: Vec<f32>;
        let act = match self.env.action_space() {
            Space::Discrete(_) => Action::Discrete(extract_discrete(action).ok_or_else(|| invalid_action(action))?),
            Space::Box(b) => {
                let arr = float32_array::<numpy::Ix1>(action, intern!(py, "asarray"))?;
                buf = arr.to_vec().map_err(|_| invalid_action(action))?;
                if buf.len() != b.dim() {
                    return Err(invalid_action(action));
                }
                if buf.iter().any(|v| !v.is_finite()) {
                    return Err(PyValueError::new_err(format!(
                        "action {buf:?} contains NaN or infinity"
                    )));
                }
                Action::Continuous(&buf)
            }
        };
        let step = match self.env.step(act) {
            Ok(s) => s,
            Err(EnvError::InvalidAction { .. }) => return Err(invalid_action(action)),
            Err(e) => return Err(to_py_err(py, e)),
        };
        let obs = self.pool.emit(py, &[step.obs.len()], step.obs);
        let (reward, terminated, truncated, warning) =
            (step.reward, step.terminated, step.truncated, step.info.warning);
        if let Some(msg) = warning {
            // gymnasium's own envs log through gymnasium.logger.warn.
            py.import(intern!(py, "gymnasium.logger"))?
                .call_method1(intern!(py, "warn"), (msg,))?;
        }
        let info = PyDict::new(py);
        PyTuple::new(
            py,
            [
                obs.into_any(),
                reward.into_bound_py_any(py)?,
                terminated.into_bound_py_any(py)?,
                truncated.into_bound_py_any(py)?,
                info.into_any(),
            ],
        )
    }

    /// The current frame, `(H, W, 3)` uint8.
    fn render<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        frame(py, &self.env.render().map_err(|e| to_py_err(py, e))?)
    }

    fn close(&mut self) {
        self.env.close();
    }

    fn obs_low<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.env.observation_space().low)
    }

    fn obs_high<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.env.observation_space().high)
    }

    /// `("discrete", n, start)` or `("box", low, high)`.
    fn action_space_info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        space_info(py, self.env.action_space())
    }

    /// `(state, inc, has_uint32, uinteger)` of the PCG64 generator.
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

    /// The injection of this env as JSON (mixing matrix included), or None.
    fn injection_json(&self) -> PyResult<Option<String>> {
        match self.spec.injection().map_err(value_error)? {
            Some(inj) => json(serde_json::to_string(&inj)).map(Some),
            None => Ok(None),
        }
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
