//! Python bindings of `ibc-envs`: the native core of the `ibc_gym` package.
//!
//! The Python classes in `ibc_gym.envs` and `ibc_gym.vector` are the public
//! API (gymnasium `Env`/`VectorEnv` subclasses); this module holds the Rust
//! objects they delegate to. Every Rust error becomes the Python exception
//! gymnasium raises in the same situation; nothing panics across the FFI.

use ibc_envs::registry::BatchEnv;
use ibc_envs::seeding::Pcg64State;
use ibc_envs::vector::{AutoresetMode, BatchAction, RngMode, VectorConfig};
use ibc_envs::{
    Action, Env, EnvError, EnvSpec, LunarLanderConfig, ResetOptions, RgbImage, Seed, Space, SpuriousConfig, Task,
};
use numpy::{
    Element, IxDyn, PyArray1, PyArray2, PyArray3, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyAssertionError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyInt, PyTuple};
use pyo3::{IntoPyObjectExt, intern};

fn gym_error(py: Python<'_>, name: &str, msg: String) -> PyErr {
    match py
        .import("gymnasium.error")
        .and_then(|m| m.getattr(name))
        .and_then(|cls| cls.call1((msg.clone(),)))
    {
        Ok(exc) => PyErr::from_value(exc),
        Err(_) => PyRuntimeError::new_err(msg),
    }
}

fn to_py_err(py: Python<'_>, e: EnvError) -> PyErr {
    match e {
        EnvError::InvalidAction { .. } | EnvError::ResetNeeded => PyAssertionError::new_err(e.to_string()),
        EnvError::Closed => gym_error(
            py,
            "ClosedEnvironmentError",
            "Trying to use an environment after it was closed.".into(),
        ),
        EnvError::BatchShape { .. } => PyAssertionError::new_err(e.to_string()),
        EnvError::InvalidOption(_) | EnvError::InvalidConfig(_) => PyValueError::new_err(e.to_string()),
        EnvError::Render(_) => PyRuntimeError::new_err(e.to_string()),
    }
}

fn invalid_action(action: &Bound<'_, PyAny>) -> PyErr {
    let repr = action
        .repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "<action>".into());
    let ty = action.get_type().str().map(|s| s.to_string()).unwrap_or_default();
    PyAssertionError::new_err(format!("{repr} ({ty}) invalid"))
}

/// gymnasium's `Discrete.contains` rules: a Python int (bool included) or a
/// numpy integer scalar / 0-d integer array.
fn extract_discrete(action: &Bound<'_, PyAny>) -> Option<i64> {
    if let Ok(i) = action.cast::<PyInt>() {
        return i.extract::<i64>().ok();
    }
    let py = action.py();
    let dtype = action.getattr(intern!(py, "dtype")).ok()?;
    let kind: String = dtype.getattr(intern!(py, "kind")).ok()?.extract().ok()?;
    if kind != "i" && kind != "u" {
        return None;
    }
    let shape: Vec<usize> = action.getattr(intern!(py, "shape")).ok()?.extract().ok()?;
    if !shape.is_empty() {
        return None;
    }
    action.call_method0(intern!(py, "__int__")).ok()?.extract::<i64>().ok()
}

fn parse_spec(
    task: &str,
    env_index: Option<i64>,
    spurious: Option<&str>,
    sutton_barto_reward: bool,
    lunar_lander: Option<&str>,
    max_episode_steps: Option<u32>,
) -> PyResult<EnvSpec> {
    let task: Task = task
        .parse()
        .map_err(|e: EnvError| PyValueError::new_err(e.to_string()))?;
    let mut spec = EnvSpec::new(task);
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
    spec.injection().map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(spec)
}

fn frame<'py>(py: Python<'py>, img: &RgbImage) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let flat = PyArray1::from_slice(py, &img.pixels);
    flat.reshape([img.height as usize, img.width as usize, 3])
}

/// `("discrete", n, start)` or `("box", low, high)` of an action space.
fn space_info<'py>(py: Python<'py>, space: &Space) -> PyResult<Bound<'py, PyTuple>> {
    match space {
        Space::Discrete(d) => ("discrete", d.n, d.start).into_pyobject(py),
        Space::Box(b) => (
            "box",
            PyArray1::from_slice(py, &b.low),
            PyArray1::from_slice(py, &b.high),
        )
            .into_pyobject(py),
    }
}

fn rng_tuple(s: Pcg64State) -> (u128, u128, bool, u32) {
    (s.state, s.inc, s.has_uint32, s.uinteger)
}

/// Result arrays handed out and recycled once nobody else holds them.
///
/// Allocating a numpy array costs more than a CartPole step. An array whose
/// only reference is this pool's (refcount 1: the caller dropped it and no
/// view of it exists) can be refilled and returned again; every array a
/// caller still holds is left untouched, so no two live results ever share
/// memory.
struct ArrayPool<T> {
    arrays: Vec<Py<PyArrayDyn<T>>>,
    next: usize,
}

/// How many arrays a pool keeps: an RL loop holds one or two results while
/// stepping; more live ones get fresh arrays.
const POOL_SIZE: usize = 4;

impl<T: Element + Copy> ArrayPool<T> {
    fn new() -> Self {
        Self {
            arrays: Vec::with_capacity(POOL_SIZE),
            next: 0,
        }
    }

    /// An array of `shape` holding `data` (row-major), recycled if possible.
    fn emit<'py>(&mut self, py: Python<'py>, shape: &[usize], data: &[T]) -> Bound<'py, PyArrayDyn<T>> {
        let arr = self.acquire(py, shape);
        // SAFETY: `acquire` returns an array nobody else references.
        if let Ok(dst) = unsafe { arr.as_slice_mut() } {
            dst.copy_from_slice(data);
        }
        arr
    }

    /// An array of `shape` that nobody else references, recycled if
    /// possible, for the caller to fill completely before handing it out.
    fn acquire<'py>(&mut self, py: Python<'py>, shape: &[usize]) -> Bound<'py, PyArrayDyn<T>> {
        let type_num = T::get_dtype(py).num();
        let mut k = 0;
        while k < self.arrays.len() {
            let i = (self.next + k) % self.arrays.len();
            match check_reusable(self.arrays[i].bind(py), shape, type_num) {
                Reuse::Yes => {
                    self.next = (i + 1) % self.arrays.len();
                    return self.arrays[i].bind(py).clone();
                }
                Reuse::Busy => k += 1,
                Reuse::Evict => {
                    // Changed in place or weakly referenced: let it go, so it
                    // is freed as soon as the caller's last reference is.
                    self.arrays.swap_remove(i);
                }
            }
        }
        let fresh = PyArrayDyn::<T>::zeros(py, IxDyn(shape), false);
        if self.arrays.len() < POOL_SIZE {
            self.arrays.push(fresh.clone().unbind());
        } else {
            self.arrays[self.next] = fresh.clone().unbind();
            self.next = (self.next + 1) % POOL_SIZE;
        }
        fresh
    }
}

/// Whether a pooled array can be refilled: only the pool references it, no
/// weak reference exists, and it is still the contiguous, writeable array of
/// this shape and dtype it was created as (a caller may have reshaped it or
/// changed its dtype in place).
fn check_reusable<T>(arr: &Bound<'_, PyArrayDyn<T>>, shape: &[usize], type_num: std::os::raw::c_int) -> Reuse {
    // SAFETY: reading the header fields of a live numpy array.
    unsafe {
        let f = &(*arr.as_array_ptr()).fields;
        let dims_ok = f.nd as usize == shape.len()
            && shape
                .iter()
                .enumerate()
                .all(|(i, &d)| *f.dimensions.add(i) == d as numpy::npyffi::npy_intp);
        let intact = dims_ok
            && (*f.descr).fields.type_num == type_num
            && f.flags & numpy::npyffi::NPY_ARRAY_WRITEABLE != 0
            && f.flags & numpy::npyffi::NPY_ARRAY_C_CONTIGUOUS != 0
            && f.flags & numpy::npyffi::NPY_ARRAY_OWNDATA != 0
            && f.weakreflist.is_null();
        if !intact {
            Reuse::Evict
        } else if pyo3::ffi::Py_REFCNT(arr.as_ptr()) == 1 {
            Reuse::Yes
        } else {
            Reuse::Busy
        }
    }
}

enum Reuse {
    Yes,
    Busy,
    Evict,
}

/// One environment (the unwrapped gymnasium env; time limits are the
/// Python `TimeLimit` wrapper's job).
#[pyclass(module = "ibc_gym._core", name = "Env")]
struct PyEnv {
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
        let env = ibc_envs::make(&spec).map_err(|e| PyValueError::new_err(e.to_string()))?;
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
            Space::Discrete(_) => match extract_discrete(action) {
                Some(a) => Action::Discrete(a),
                None => return Err(invalid_action(action)),
            },
            Space::Box(b) => {
                let arr = py
                    .import(intern!(py, "numpy"))?
                    .call_method1(intern!(py, "asarray"), (action, intern!(py, "float32")))
                    .map_err(|_| invalid_action(action))?;
                let arr = arr.cast_into::<PyArray1<f32>>().map_err(|_| invalid_action(action))?;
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
        let img = self.env.render().map_err(|e| to_py_err(py, e))?;
        frame(py, &img)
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
    fn rng_state(&self) -> (u128, u128, bool, u32) {
        rng_tuple(self.env.np_random().state())
    }

    fn set_rng_state(&mut self, state: u128, inc: u128, has_uint32: bool, uinteger: u32) {
        self.env
            .np_random_mut()
            .set_state(pcg_state(state, inc, has_uint32, uinteger));
    }

    fn true_cause_mask(&self) -> Vec<bool> {
        self.env.true_cause_mask()
    }

    /// The injection of this env as JSON (mixing matrix included), or None.
    fn injection_json(&self) -> PyResult<Option<String>> {
        match self.spec.injection() {
            Ok(Some(inj)) => serde_json::to_string(&inj)
                .map(Some)
                .map_err(|e| PyRuntimeError::new_err(e.to_string())),
            Ok(None) => Ok(None),
            Err(e) => Err(PyValueError::new_err(e.to_string())),
        }
    }

    fn spec_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.spec).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// The complete mutable state as JSON (for pickling).
    fn snapshot(&self) -> PyResult<String> {
        serde_json::to_string(&self.env.snapshot()).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    fn restore(&mut self, py: Python<'_>, snapshot: &str) -> PyResult<()> {
        self.env
            .restore(&parse_snapshot(snapshot)?)
            .map_err(|e| to_py_err(py, e))
    }
}

fn parse_mode(autoreset_mode: &str) -> PyResult<AutoresetMode> {
    match autoreset_mode.to_ascii_lowercase().as_str() {
        "next_step" | "nextstep" => Ok(AutoresetMode::NextStep),
        "same_step" | "samestep" => Ok(AutoresetMode::SameStep),
        other => Err(PyValueError::new_err(format!(
            "unsupported autoreset_mode {other:?}: expected NextStep or SameStep"
        ))),
    }
}

fn parse_rng_mode(rng_mode: &str) -> PyResult<RngMode> {
    match rng_mode {
        "shared" => Ok(RngMode::Shared),
        "per_env" => Ok(RngMode::PerEnv),
        other => Err(PyValueError::new_err(format!(
            "rng_mode must be 'shared' or 'per_env', got {other:?}"
        ))),
    }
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
    let py = actions.py();
    let arr = py
        .import(intern!(py, "numpy"))?
        .call_method1(intern!(py, "ascontiguousarray"), (actions, intern!(py, "float32")))
        .map_err(|_| invalid_action(actions))?
        .cast_into::<PyArray2<f32>>()
        .map_err(|_| invalid_action(actions))?;
    if arr.shape() != [n, dim] {
        return Err(invalid_action(actions));
    }
    Ok(arr)
}

/// A snapshot string from Python, parsed.
fn parse_snapshot(snapshot: &str) -> PyResult<serde_json::Value> {
    serde_json::from_str(snapshot).map_err(|e| PyValueError::new_err(format!("invalid snapshot: {e}")))
}

fn pcg_state(state: u128, inc: u128, has_uint32: bool, uinteger: u32) -> Pcg64State {
    Pcg64State {
        state,
        inc,
        has_uint32,
        uinteger,
    }
}

/// Upper bound on `num_threads`: far beyond any useful count, low enough that
/// starting the pool cannot stall the interpreter.
const MAX_THREADS: usize = 256;

/// A batch of environments stepped in one call.
#[pyclass(module = "ibc_gym._core", name = "VectorEnv")]
struct PyVectorEnv {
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
        if num_threads > MAX_THREADS {
            return Err(PyValueError::new_err(format!(
                "num_threads must be at most {MAX_THREADS}, got {num_threads}"
            )));
        }
        let spec = parse_spec(task, env_index, spurious, sutton_barto_reward, lunar_lander, None)?;
        let config = VectorConfig {
            num_envs,
            autoreset_mode: parse_mode(autoreset_mode)?,
            rng_mode: parse_rng_mode(rng_mode)?,
            max_episode_steps,
            num_threads,
        };
        let env = ibc_envs::make_vec(&spec, config).map_err(|e| PyValueError::new_err(e.to_string()))?;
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
        let out = unsafe { PyArray2::<f32>::new(py, [n, dim], false) };
        match seeds {
            Some(seeds) => {
                let seeds: Vec<Option<Seed>> = seeds.into_iter().map(|s| s.map(Seed::from_words)).collect();
                self.env.reset_with_seeds(&seeds, &opts).map_err(|e| to_py_err(py, e))?;
                let src = self.env.obs();
                // SAFETY: `out` was just created and is not shared.
                unsafe { out.as_slice_mut() }
                    .map_err(|e| PyRuntimeError::new_err(e.to_string()))?
                    .copy_from_slice(src);
            }
            None => {
                // SAFETY: `out` was just created, is contiguous and not shared.
                let slice = unsafe { out.as_slice_mut() }.map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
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
        {
            // SAFETY: `acquire` returns a contiguous array nobody else holds.
            let slice = unsafe { out.as_slice_mut() }.map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
            match self.env.step_into(batch, slice) {
                Ok(()) => {}
                Err(EnvError::InvalidAction { .. }) | Err(EnvError::BatchShape { .. }) => {
                    return Err(invalid_action(actions));
                }
                // What SyncVectorEnv raises (its envs' OrderEnforcing).
                Err(EnvError::ResetNeeded) => {
                    return Err(gym_error(
                        py,
                        "ResetNeeded",
                        "Cannot call env.step() before calling env.reset()".into(),
                    ));
                }
                Err(e) => return Err(to_py_err(py, e)),
            }
        }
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

    fn rng_state(&self) -> (u128, u128, bool, u32) {
        rng_tuple(self.env.np_random().state())
    }

    fn set_rng_state(&mut self, state: u128, inc: u128, has_uint32: bool, uinteger: u32) {
        self.env
            .np_random_mut()
            .set_state(pcg_state(state, inc, has_uint32, uinteger));
    }

    fn true_cause_mask(&self) -> Vec<bool> {
        self.env.true_cause_mask()
    }

    fn spec_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.spec).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// The complete mutable state as JSON (for pickling).
    fn snapshot(&self) -> PyResult<String> {
        serde_json::to_string(&self.env.snapshot()).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    fn restore(&mut self, py: Python<'_>, snapshot: &str) -> PyResult<()> {
        self.env
            .restore(&parse_snapshot(snapshot)?)
            .map_err(|e| to_py_err(py, e))
    }
}

/// The mixing matrix of an unseen environment (row-major `d x k`).
#[pyfunction]
fn unseen_mixing(task: &str, env_index: u32, d: usize, k: usize) -> PyResult<Vec<f64>> {
    let task: Task = task
        .parse()
        .map_err(|e: EnvError| PyValueError::new_err(e.to_string()))?;
    if k == 0 || k > d {
        return Err(PyValueError::new_err(format!("need 1 <= k <= d, got d={d}, k={k}")));
    }
    Ok(ibc_envs::spurious::unseen_mixing(task.id(), env_index, d, k))
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEnv>()?;
    m.add_class::<PyVectorEnv>()?;
    m.add_function(wrap_pyfunction!(unseen_mixing, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
