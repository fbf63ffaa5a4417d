//! The learners from Python: `_core.Policy` (a policy file loaded and
//! acting on numpy observations) and the functions behind `ibc_gym.agents`
//! (`train`, `evaluate`) and `ibc_gym.benchmark` (`score`,
//! `demonstrations`). The Python modules parse the user's arguments (minari
//! datasets, dicts, lists) into the plain values these take.
//!
//! Long work runs without the GIL: training on a worker thread while the
//! calling thread waits, wakes every [`POLL`] to run the progress callback
//! and to look for Ctrl-C (which stops the learner at its next update, so
//! nothing is returned and nothing written); native evaluation on rayon.
//! A panic of the Rust side becomes a RuntimeError, never an abort.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

use ibc_agent::data::{Dataset, DemoMode, Demonstrations, GymEnvSpec, LearnError};
use ibc_agent::envs::{EnvError, EnvSpec, SpuriousConfig, Task};
use ibc_agent::experiments::benchmark::{Cell, CellOptions};
use ibc_agent::experiments::{Profile, Protocol, ReproduceError};
use ibc_agent::methods::{DemoSource, Method, MethodConfig, TrainRequest, Trained, train_with_progress};
use ibc_agent::nn::greedy;
use ibc_agent::policy::{CheckpointError, EVAL_SEED, LearnedPolicy, PolicyCheckpoint, evaluate_parallel};
use ibc_agent::progress::Progress;
use numpy::{
    PyArray1, PyArray2, PyArrayDyn, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyKeyboardInterrupt, PyOSError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::spec::parse_task;

/// How often a waiting call runs the progress callback and checks for
/// Ctrl-C.
const POLL: Duration = Duration::from_millis(50);

/// A ValueError with `e`'s message.
fn value_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The Python exception for a policy-file error: OSError for the file
/// system, ValueError for contents.
fn checkpoint_err(e: CheckpointError) -> PyErr {
    match &e {
        CheckpointError::Io { .. } => PyOSError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// The Python exception for a learner's error.
fn learn_err(e: LearnError) -> PyErr {
    match e {
        LearnError::Interrupted => PyKeyboardInterrupt::new_err("training was interrupted"),
        LearnError::Dataset(ref d) if matches!(d, ibc_agent::data::DatasetError::Io { .. }) => {
            PyOSError::new_err(e.to_string())
        }
        other => PyValueError::new_err(other.to_string()),
    }
}

/// The message of a caught panic.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// A JSON value as the Python object `json.loads` gives.
fn to_python<'py>(py: Python<'py>, value: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    py.import(intern!(py, "json"))?
        .call_method1(intern!(py, "loads"), (text,))
}

/// Observations from Python as a float32 array of one observation (1-D,
/// `single`) or a batch (2-D) of `rows` observations of width `dim`: a
/// float32 numpy array as it is (read in place when contiguous), other
/// floating arrays and sequences converted.
fn observations<'py>(obs: &Bound<'py, PyAny>, dim: usize) -> PyResult<(Bound<'py, PyArrayDyn<f32>>, usize, bool)> {
    let py = obs.py();
    let array = match obs.cast::<PyArrayDyn<f32>>() {
        Ok(a) => a.clone(),
        Err(_) => {
            let np = py.import(intern!(py, "numpy"))?;
            let any = np.call_method1(intern!(py, "asarray"), (obs,))?;
            let kind: String = any
                .getattr(intern!(py, "dtype"))?
                .getattr(intern!(py, "kind"))?
                .extract()?;
            if kind != "f" {
                let dtype = any.getattr(intern!(py, "dtype"))?.str()?.to_string();
                return Err(PyTypeError::new_err(format!(
                    "observations must be floating point (float32, as the envs emit), got dtype {dtype}"
                )));
            }
            any.call_method1(intern!(py, "astype"), (intern!(py, "float32"),))?
                .cast_into::<PyArrayDyn<f32>>()?
        }
    };
    let shape = array.shape().to_vec();
    let (rows, single) = match shape.as_slice() {
        [d] if *d == dim => (1, true),
        [n, d] if *d == dim => (*n, false),
        _ => {
            return Err(PyValueError::new_err(format!(
                "expected one observation of shape ({dim},) or a batch of shape (n, {dim}), got shape {shape:?}"
            )));
        }
    };
    Ok((array, rows, single))
}

/// A ValueError naming the first non-finite value of `data`, if any.
fn check_finite(data: &[f32], dim: usize) -> PyResult<()> {
    match data.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(PyValueError::new_err(format!(
            "observation {} has a non-finite value ({}) in dim {}",
            i / dim.max(1),
            data[i],
            i % dim.max(1)
        ))),
    }
}

/// An environment (None: the policy's own) with its episodes' returns.
type EnvReturns<'py> = (Option<u32>, Bound<'py, PyArray1<f64>>);

/// A trained policy: a policy file in memory, acting greedily.
#[pyclass(module = "ibc_gym._core", name = "Policy")]
pub(crate) struct PyPolicy {
    checkpoint: PolicyCheckpoint,
    policy: LearnedPolicy,
}

impl PyPolicy {
    fn new(checkpoint: PolicyCheckpoint) -> Self {
        let policy = checkpoint.policy();
        Self { checkpoint, policy }
    }

    /// The spec of environment `env_index` of the policy's family (`None`:
    /// the family's own, i.e. its first training environment or the plain
    /// task), checked to fit the policy.
    fn spec_for(&self, env_index: Option<u32>) -> PyResult<EnvSpec> {
        let spec = match env_index {
            None => self.checkpoint.env.clone(),
            Some(e) => self.checkpoint.env_spec(Some(e)),
        }
        .ok_or_else(|| {
            PyValueError::new_err("this policy file records no environment (it was not trained on a task)")
        })?;
        self.checkpoint.check_env(&spec).map_err(checkpoint_err)?;
        Ok(spec)
    }

    /// The greedy actions of `rows` observations.
    fn act_rows(&mut self, data: &[f32], rows: usize, out: &mut [i64]) {
        let dim = self.checkpoint.obs_dim;
        for (a, row) in out.iter_mut().zip(data.chunks_exact(dim)).take(rows) {
            *a = greedy(self.policy.logits(row));
        }
    }
}

#[pymethods]
impl PyPolicy {
    /// Reads a policy file (as `ibc train` writes it).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        Ok(Self::new(PolicyCheckpoint::load(&path).map_err(checkpoint_err)?))
    }

    /// A policy from the text of a policy file.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        Ok(Self::new(PolicyCheckpoint::from_json(text).map_err(checkpoint_err)?))
    }

    /// The text of the policy file.
    fn to_json(&self) -> PyResult<String> {
        self.checkpoint.to_json().map_err(checkpoint_err)
    }

    /// Writes the policy file atomically (a failed write leaves any old file
    /// as it was).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        self.checkpoint.save(&path).map_err(checkpoint_err)
    }

    /// The action of one observation (an int), or of each row of a batch
    /// (an int64 array).
    fn act<'py>(&mut self, py: Python<'py>, obs: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let dim = self.checkpoint.obs_dim;
        let (array, rows, single) = observations(obs, dim)?;
        let readonly = array.readonly();
        let copy: Vec<f32>;
        let data: &[f32] = match readonly.as_slice() {
            Ok(s) => s,
            Err(_) => {
                copy = readonly.as_array().iter().copied().collect();
                &copy
            }
        };
        check_finite(data, dim)?;
        if single {
            let mut a = [0i64];
            self.act_rows(data, 1, &mut a);
            return Ok(a[0].into_pyobject(py)?.into_any());
        }
        let mut out = vec![0i64; rows];
        // A large batch runs without the GIL.
        if rows >= 64 {
            py.detach(|| self.act_rows(data, rows, &mut out));
        } else {
            self.act_rows(data, rows, &mut out);
        }
        Ok(PyArray1::from_vec(py, out).into_any())
    }

    /// The method's name: bc, bc-irm, ccil, ibc, ibc-inv, icp or vrex.
    #[getter]
    fn method(&self) -> &'static str {
        self.checkpoint.method.name()
    }

    /// The gymnasium id of the task, without the namespace (None if the file
    /// records no environment).
    #[getter]
    fn task(&self) -> Option<&'static str> {
        self.checkpoint.task().map(|t| t.id())
    }

    /// The width of the observations the policy reads.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.checkpoint.obs_dim
    }

    /// The number of discrete actions.
    #[getter]
    fn n_actions(&self) -> usize {
        self.checkpoint.net.n_actions()
    }

    /// The training environments (empty for the plain task).
    #[getter]
    fn training_envs(&self) -> Vec<u32> {
        self.checkpoint.training_envs()
    }

    /// The command that produced the file.
    #[getter]
    fn command(&self) -> &str {
        &self.checkpoint.command
    }

    /// The method's configuration (every field) as a dict, as `train`'s
    /// `config` takes it.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        // The file tags the fields with the method: {"method", "config"}.
        let config = &self.checkpoint.config;
        to_python(py, config.get("config").unwrap_or(config))
    }

    /// The training report as a dict.
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.checkpoint.report)
    }

    /// The gymnasium `EnvSpec` of the training environments (its
    /// `env_index` the first one), so that `gymnasium.make(policy.env_spec,
    /// env_index=e)` builds any environment of the family; None if the file
    /// records none.
    #[getter]
    fn env_spec<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        let Some(spec) = &self.checkpoint.env else {
            return Ok(None);
        };
        let json = GymEnvSpec::from_env_spec(spec).map_err(value_err)?.to_json();
        py.import(intern!(py, "ibc_gym"))?;
        let spec = py
            .import(intern!(py, "gymnasium.envs.registration"))?
            .getattr(intern!(py, "EnvSpec"))?
            .call_method1(intern!(py, "from_json"), (json,))?;
        Ok(Some(spec))
    }

    /// `policy(obs)`: [`PyPolicy::act`].
    fn __call__<'py>(&mut self, py: Python<'py>, obs: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        self.act(py, obs)
    }

    /// Pickles as the text of its policy file.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let text = slf.borrow().to_json()?;
        Ok((slf.get_type().getattr(intern!(slf.py(), "from_json"))?, (text,)))
    }

    /// Native evaluation: `episodes` episodes in each environment of
    /// `env_indices` (None: the policy's own environment), episode `i`
    /// reset with `seed + i`, in parallel; a list of `(env_index, returns)`.
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        env_indices: Vec<Option<u32>>,
        episodes: usize,
        seed: u64,
    ) -> PyResult<Vec<EnvReturns<'py>>> {
        let specs: Vec<EnvSpec> = env_indices.iter().map(|&e| self.spec_for(e)).collect::<PyResult<_>>()?;
        let policy = &self.policy;
        let results = py.detach(|| {
            specs
                .iter()
                .map(|spec| evaluate_parallel(spec, policy, episodes, seed))
                .collect::<Result<Vec<_>, EnvError>>()
        });
        let results = results.map_err(value_err)?;
        Ok(env_indices
            .into_iter()
            .zip(results)
            .map(|(e, summary)| (e, PyArray1::from_vec(py, summary.returns())))
            .collect())
    }

    fn __repr__(&self) -> String {
        format!(
            "Policy(method={:?}, task={:?}, obs_dim={}, training_envs={:?})",
            self.checkpoint.method.name(),
            self.checkpoint.task().map(|t| t.id()).unwrap_or("none"),
            self.checkpoint.obs_dim,
            self.checkpoint.training_envs()
        )
    }
}

/// The progress of a training run on a worker thread, read by the waiting
/// caller: the current stage (a counter, its name, its total), the steps
/// done in it, and the caller's request to stop.
#[derive(Default)]
struct Sink {
    stage: Mutex<(u64, String, u64)>,
    done: AtomicU64,
    stop: AtomicBool,
}

impl Progress for Sink {
    fn begin(&self, stage: &str, total: u64) {
        let mut current = self.stage.lock().unwrap_or_else(|p| p.into_inner());
        *current = (current.0 + 1, stage.to_string(), total);
        self.done.store(0, Ordering::Relaxed);
    }

    fn advance(&self, n: u64) {
        self.done.fetch_add(n, Ordering::Relaxed);
    }

    fn interrupted(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

impl Sink {
    fn snapshot(&self) -> (u64, String, u64, u64) {
        let stage = self.stage.lock().unwrap_or_else(|p| p.into_inner()).clone();
        (stage.0, stage.1, self.done.load(Ordering::Relaxed), stage.2)
    }
}

/// Runs `work` on a worker thread without the GIL while this thread calls
/// `progress(stage, done, total)` whenever it changed and checks for
/// Ctrl-C, every [`POLL`]. Ctrl-C or an exception of the callback asks the
/// worker to stop and is raised once it has.
fn run_detached<T: Send>(
    py: Python<'_>,
    progress: Option<&Bound<'_, PyAny>>,
    work: impl FnOnce(&Sink) -> Result<T, LearnError> + Send,
) -> PyResult<T> {
    let sink = Sink::default();
    let done = (Mutex::new(false), Condvar::new());
    let mut raised: Option<PyErr> = None;
    let outcome = std::thread::scope(|scope| {
        let (sink, done) = (&sink, &done);
        let worker = scope.spawn(move || {
            let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(sink)));
            *done.0.lock().unwrap_or_else(|p| p.into_inner()) = true;
            done.1.notify_all();
            out
        });
        let mut shown = (0, String::new(), u64::MAX, 0);
        loop {
            let finished = py.detach(|| {
                let guard = done.0.lock().unwrap_or_else(|p| p.into_inner());
                let (guard, _) = done
                    .1
                    .wait_timeout_while(guard, POLL, |finished| !*finished)
                    .unwrap_or_else(|p| p.into_inner());
                *guard
            });
            if raised.is_none()
                && let Err(e) = py.check_signals()
            {
                raised = Some(e);
            }
            if let (Some(callback), None) = (progress, raised.as_ref()) {
                let now = sink.snapshot();
                if now.0 > 0 && now != shown {
                    if let Err(e) = callback.call1((now.1.as_str(), now.2, now.3)) {
                        raised = Some(e);
                    }
                    shown = now;
                }
            }
            if raised.is_some() {
                sink.stop.store(true, Ordering::Relaxed);
            }
            if finished {
                break;
            }
        }
        worker.join()
    });
    if let Some(e) = raised {
        return Err(e);
    }
    match outcome {
        Ok(Ok(result)) => result.map_err(learn_err),
        Ok(Err(panic)) | Err(panic) => Err(PyRuntimeError::new_err(format!(
            "the learner panicked: {}",
            panic_message(panic.as_ref())
        ))),
    }
}

/// A table of demonstrations from Python: observations `(rows, obs_dim)`,
/// actions and environment labels.
type Table<'py> = (
    PyReadonlyArray2<'py, f32>,
    PyReadonlyArray1<'py, i64>,
    PyReadonlyArray1<'py, i64>,
);

/// The demonstrations as given from Python: Minari dataset folders (their
/// `data` folders), or a table of observations, actions and environment
/// labels.
fn demo_source(
    dataset_dirs: Option<Vec<PathBuf>>,
    table: Option<Table<'_>>,
    expert: DemoSource,
    n_actions: usize,
    spurious: Option<SpuriousConfig>,
) -> PyResult<DemoSource> {
    match (dataset_dirs, table) {
        (Some(_), Some(_)) => Err(PyValueError::new_err("give datasets or a table, not both")),
        (Some(dirs), None) => {
            if spurious.is_some() {
                return Err(PyValueError::new_err(
                    "spurious shapes generated demonstrations; datasets record their own injection",
                ));
            }
            let datasets = dirs
                .iter()
                .map(|d| Dataset::read_data_dir(d))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| learn_err(e.into()))?;
            Ok(DemoSource::Datasets(datasets))
        }
        (None, Some((obs, actions, envs))) => {
            let shape = obs.shape();
            let (rows, dim) = (shape[0], shape[1]);
            let actions = actions.as_array().to_vec();
            let labels = envs
                .as_array()
                .iter()
                .map(|&e| {
                    u32::try_from(e)
                        .map_err(|_| PyValueError::new_err(format!("environment label {e} is not in 0..2**32")))
                })
                .collect::<PyResult<Vec<u32>>>()?;
            if actions.len() != rows || labels.len() != rows {
                return Err(PyValueError::new_err(format!(
                    "{rows} observations, {} actions and {} environment labels do not line up",
                    actions.len(),
                    labels.len()
                )));
            }
            let obs = obs.as_array().iter().copied().collect();
            let demos = Demonstrations::from_parts(dim, n_actions, obs, actions, labels).map_err(learn_err)?;
            Ok(DemoSource::Table { demos, spurious })
        }
        (None, None) => Ok(match expert {
            DemoSource::Expert { demo_seed, mode, .. } => DemoSource::Expert {
                demo_seed,
                mode,
                spurious,
            },
            other => other,
        }),
    }
}

/// The number of discrete actions of `task`.
fn n_actions(task: Task) -> PyResult<usize> {
    let env = ibc_agent::envs::make(&EnvSpec::new(task)).map_err(value_err)?;
    match env.action_space() {
        ibc_agent::envs::Space::Discrete(d) => Ok(d.n as usize),
        other => Err(PyValueError::new_err(format!(
            "the learners need discrete actions; {task} acts in {other}"
        ))),
    }
}

/// Trains a learner; see `ibc_gym.agents.train`.
#[pyfunction]
#[pyo3(signature = (
    method, task, *, trajectories, envs, plain, demos, demo_seed, spurious, config, seed, updates,
    selection_env, dataset_dirs, table, out, command, progress
))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn train(
    py: Python<'_>,
    method: &str,
    task: &str,
    trajectories: usize,
    envs: Vec<u32>,
    plain: bool,
    demos: &str,
    demo_seed: u64,
    spurious: Option<&str>,
    config: Option<&str>,
    seed: Option<u64>,
    updates: Option<usize>,
    selection_env: Option<u32>,
    dataset_dirs: Option<Vec<PathBuf>>,
    table: Option<Table<'_>>,
    out: Option<PathBuf>,
    command: &str,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<PyPolicy> {
    let method: Method = method.parse().map_err(value_err)?;
    let task = parse_task(task)?;
    let mode: DemoMode = demos.parse().map_err(value_err)?;
    let spurious = spurious
        .map(serde_json::from_str::<SpuriousConfig>)
        .transpose()
        .map_err(|e| PyValueError::new_err(format!("invalid spurious configuration: {e}")))?;
    let mut config = match config {
        Some(json) => {
            let fields: serde_json::Value = serde_json::from_str(json).map_err(value_err)?;
            MethodConfig::from_json_fields(method, fields).map_err(learn_err)?
        }
        None => MethodConfig::default_for(method),
    };
    if let Some(seed) = seed {
        config.set_seed(seed);
    }
    if let Some(updates) = updates {
        config.set_updates(updates);
    }
    let expert = DemoSource::Expert {
        demo_seed,
        mode,
        spurious: None,
    };
    let source = demo_source(dataset_dirs, table, expert, n_actions(task)?, spurious)?;
    let request = TrainRequest {
        trajectories,
        envs,
        plain,
        source,
        selection_env,
        ..TrainRequest::new(task, config.clone())
    };
    if let Some(out) = &out {
        ibc_agent::check_writable(out).map_err(|e| PyOSError::new_err(e.to_string()))?;
    }
    let command = command.to_string();
    // Generating the demonstrations is long work too: on the worker.
    let trained = run_detached(py, progress.as_ref(), |sink| {
        let prepared = request.prepare()?;
        LearnError::check_interrupted(sink)?;
        let Trained { checkpoint, .. } = train_with_progress(
            &prepared.demos,
            &config,
            Some(&prepared.env),
            prepared.selection_env,
            &command,
            sink,
        )?;
        Ok(checkpoint)
    })?;
    if let Some(out) = &out {
        trained.save(out).map_err(checkpoint_err)?;
    }
    Ok(PyPolicy::new(trained))
}

/// Parses an environment list (`"2..21"`, `"0,1,3"`, `"2..5,9"`).
#[pyfunction]
pub(crate) fn parse_env_list(text: &str) -> PyResult<Vec<u32>> {
    ibc_agent::policy::parse_env_list(text).map_err(value_err)
}

/// The cell of a plan that `ibc_gym.benchmark` names, beside its task:
/// the JSON the Python module writes.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct CellArgs {
    protocol: Protocol,
    profile: Profile,
    trajectories: usize,
    seed: u64,
    #[serde(default)]
    panel: Option<Vec<u32>>,
    #[serde(default)]
    train_envs: Option<usize>,
}

/// The cell of `task` that `args` (a [`CellArgs`] as JSON) names.
fn cell(task: &str, args: &str) -> PyResult<Cell> {
    let task = parse_task(task)?;
    let args: CellArgs = serde_json::from_str(args).map_err(|e| PyValueError::new_err(format!("invalid cell: {e}")))?;
    let options = CellOptions {
        panel: args.panel,
        train_envs: args.train_envs,
        ..CellOptions::new(task, args.protocol, args.profile, args.trajectories, args.seed)
    };
    Cell::new(options).map_err(value_err)
}

/// Why scoring an outside policy stopped.
enum ScoreError {
    Py(PyErr),
    Env(EnvError),
    Cell(ReproduceError),
}

impl From<EnvError> for ScoreError {
    fn from(e: EnvError) -> Self {
        ScoreError::Env(e)
    }
}

impl From<ReproduceError> for ScoreError {
    fn from(e: ReproduceError) -> Self {
        ScoreError::Cell(e)
    }
}

impl From<PyErr> for ScoreError {
    fn from(e: PyErr) -> Self {
        ScoreError::Py(e)
    }
}

/// The actions a Python policy returned for `rows` observations, into
/// `out`: anything numpy reads as `rows` integers.
fn actions_from(value: &Bound<'_, PyAny>, rows: usize, out: &mut [i64]) -> PyResult<()> {
    let py = value.py();
    let array = py
        .import(intern!(py, "numpy"))?
        .call_method1(intern!(py, "asarray"), (value,))?;
    let kind: String = array
        .getattr(intern!(py, "dtype"))?
        .getattr(intern!(py, "kind"))?
        .extract()?;
    if kind != "i" && kind != "u" {
        let dtype = array.getattr(intern!(py, "dtype"))?.str()?.to_string();
        return Err(PyTypeError::new_err(format!(
            "the policy must return integer actions (one per observation), got dtype {dtype}"
        )));
    }
    let flat = array
        .call_method1(intern!(py, "astype"), (intern!(py, "int64"),))?
        .call_method1(intern!(py, "reshape"), (-1,))?
        .cast_into::<PyArray1<i64>>()?;
    let readonly = flat.readonly();
    let values = readonly
        .as_slice()
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    if values.len() != rows {
        return Err(PyValueError::new_err(format!(
            "the policy returned {} actions for a batch of {rows} observations",
            values.len()
        )));
    }
    out.copy_from_slice(values);
    Ok(())
}

/// Scores a policy on a plan's cell; see `ibc_gym.benchmark.score`. A
/// `Policy` is scored natively; any other callable gets each step's batch
/// of observations (float32, `(rows, obs_dim)`) and returns `rows` actions.
#[pyfunction]
pub(crate) fn score<'py>(
    py: Python<'py>,
    policy: &Bound<'py, PyAny>,
    task: &str,
    cell: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let cell = self::cell(task, cell)?;
    if let Ok(ours) = policy.cast::<PyPolicy>() {
        let ours = ours.borrow();
        ours.checkpoint.check_env(&cell.env_spec()).map_err(checkpoint_err)?;
        let policy = &ours.policy;
        let card = py.detach(|| cell.score_learned(policy)).map_err(value_err)?;
        return to_python(py, &card);
    }
    if !policy.is_callable() {
        return Err(PyTypeError::new_err(
            "policy must be an ibc_gym.agents.Policy or a callable mapping a batch of observations to actions",
        ));
    }
    let card = cell.score::<ScoreError, _>(|obs, rows, actions| {
        py.check_signals()?;
        let dim = obs.len() / rows.max(1);
        let batch = PyArray1::from_slice(py, obs).reshape([rows, dim])?;
        let returned = policy.call1((batch,))?;
        actions_from(&returned, rows, actions)?;
        Ok(())
    });
    match card {
        Ok(card) => to_python(py, &card),
        Err(ScoreError::Py(e)) => Err(e),
        Err(ScoreError::Env(e @ EnvError::InvalidAction { .. })) => Err(PyValueError::new_err(format!(
            "the policy returned an action outside the action space: {e}"
        ))),
        Err(ScoreError::Env(e)) => Err(value_err(e)),
        Err(ScoreError::Cell(e)) => Err(value_err(e)),
    }
}

/// The training data of a plan's cell; see
/// `ibc_gym.benchmark.demonstrations`.
#[pyfunction]
pub(crate) fn demonstrations<'py>(py: Python<'py>, task: &str, cell: &str) -> PyResult<Bound<'py, PyDict>> {
    let cell = self::cell(task, cell)?;
    let trajectories = cell.options.trajectories;
    let datasets = py.detach(|| cell.demonstrations()).map_err(value_err)?;
    let refs: Vec<&Dataset> = datasets.iter().collect();
    let demos = Demonstrations::from_datasets(&refs, Some(trajectories)).map_err(learn_err)?;
    // The episode of every row, numbered from 0 within its environment,
    // in the order the table holds the rows.
    let mut episode = Vec::with_capacity(demos.len());
    for ds in &datasets {
        for (i, ep) in ds.episodes().iter().take(trajectories).enumerate() {
            episode.extend(std::iter::repeat_n(i as i64, ep.len()));
        }
    }
    let dict = PyDict::new(py);
    let obs = PyArray1::from_slice(py, demos.observations()).reshape([demos.len(), demos.dim()])?;
    let obs: Bound<'py, PyArray2<f32>> = obs;
    dict.set_item("observations", obs)?;
    dict.set_item("actions", PyArray1::from_slice(py, demos.actions()))?;
    let labels: Vec<i64> = demos.env_labels().iter().map(|&e| i64::from(e)).collect();
    dict.set_item("env", PyArray1::from_vec(py, labels))?;
    dict.set_item("episode", PyArray1::from_vec(py, episode))?;
    dict.set_item("env_indices", demos.env_indices().to_vec())?;
    dict.set_item("trajectories", trajectories)?;
    let spec = GymEnvSpec::from_env_spec(&cell.env_spec()).map_err(value_err)?;
    dict.set_item("env_spec_json", spec.to_json())?;
    dict.set_item("eval_seed", EVAL_SEED)?;
    Ok(dict)
}
