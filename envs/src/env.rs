//! The gymnasium-style [`Env`] trait, the [`Dynamics`] trait that tasks
//! implement, and [`TaskEnv`], which turns one into the other.
//!
//! The split follows envpool: a task's *configuration* is a plain serde
//! struct, its *state and stepping* live in a [`Dynamics`] value driven by an
//! external generator, and the environment object ([`TaskEnv`], the vector
//! env) owns the generator and the output buffers. Stepping never allocates.

use crate::error::EnvError;
use crate::render::RgbImage;
use crate::seeding::{Pcg64, Seed};
use crate::spaces::{BoxSpace, Space};

/// An action: an integer for `Discrete` spaces, a float slice for `Box` ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action<'a> {
    /// An element of a `Discrete` space.
    Discrete(i64),
    /// An element of a `Box` space.
    Continuous(&'a [f32]),
}

impl std::fmt::Display for Action<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Action::Discrete(a) => write!(f, "{a}"),
            Action::Continuous(a) => write!(f, "{a:?}"),
        }
    }
}

/// Options of `reset`, gymnasium's `options` dict. The classic-control tasks
/// read `low` and `high`, the bounds of their uniform start state.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ResetOptions {
    /// Lower bound of the start-state draws (default per task).
    pub low: Option<f64>,
    /// Upper bound of the start-state draws (default per task).
    pub high: Option<f64>,
}

impl ResetOptions {
    /// gymnasium's `maybe_parse_reset_bounds`: the given bounds or the
    /// defaults, rejecting `low > high` and non-finite bounds.
    pub fn bounds(&self, default_low: f64, default_high: f64) -> Result<(f64, f64), EnvError> {
        let low = self.low.unwrap_or(default_low);
        let high = self.high.unwrap_or(default_high);
        if !low.is_finite() || !high.is_finite() {
            return Err(EnvError::InvalidOption(format!(
                "Reset bounds must be finite, got low={low}, high={high}."
            )));
        }
        if low > high {
            return Err(EnvError::InvalidOption(format!(
                "Lower bound ({low}) must be lower than higher bound ({high})."
            )));
        }
        Ok((low, high))
    }
}

/// Extra information of a step (gymnasium's `info`). The tasks here return
/// an empty dict; the one thing they report is a warning gymnasium would
/// log (stepping after termination), which the bindings forward to
/// `gymnasium.logger.warn`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Info {
    /// A warning gymnasium would log for this step.
    pub warning: Option<&'static str>,
}

/// The result of [`Env::step`]. The observation borrows the environment's
/// buffer: copy it to keep it past the next call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step<'a> {
    /// The observation after the step.
    pub obs: &'a [f32],
    /// The reward of the step.
    pub reward: f64,
    /// Whether a terminal state was reached.
    pub terminated: bool,
    /// Whether the episode was cut short (time limit).
    pub truncated: bool,
    /// Extra information.
    pub info: Info,
}

/// What a task's dynamics report for one transition.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Transition {
    /// The reward.
    pub reward: f64,
    /// Whether the new state is terminal.
    pub terminated: bool,
    /// Extra information.
    pub info: Info,
}

/// A gymnasium environment: spaces, seeded reset, step, render.
pub trait Env: Send + Sync {
    /// The gymnasium id of the underlying task, e.g. `CartPole-v1`.
    fn id(&self) -> &str;
    /// The observation space.
    fn observation_space(&self) -> &BoxSpace;
    /// The action space.
    fn action_space(&self) -> &Space;
    /// Starts an episode. `Some(seed)` reseeds the generator exactly as
    /// gymnasium does; `None` keeps it (seeding from OS entropy the first
    /// time). Returns the first observation.
    fn reset(&mut self, seed: Option<u64>, options: &ResetOptions) -> Result<(&[f32], Info), EnvError>;
    /// Reseeds every generator of the environment from `seed` (of any size)
    /// without starting an episode, as gymnasium's `Env.reset(seed=...)`
    /// does before it draws. `reset(Some(s), ..)` is `reseed(s)` followed
    /// by `reset(None, ..)`.
    fn reseed(&mut self, seed: &Seed);
    /// Advances one step.
    fn step(&mut self, action: Action<'_>) -> Result<Step<'_>, EnvError>;
    /// The current frame (gymnasium's `rgb_array`).
    fn render(&self) -> Result<RgbImage, EnvError>;
    /// The environment's generator (gymnasium's `np_random`).
    fn np_random(&self) -> &Pcg64;
    /// Mutable access to the generator, e.g. to restore a saved state.
    fn np_random_mut(&mut self) -> &mut Pcg64;
    /// Releases resources; later calls to `reset`/`step` fail with
    /// [`EnvError::Closed`]. Closing twice is allowed.
    fn close(&mut self);
    /// For each observation element, whether it is a true cause of the
    /// expert's action (a dim of the task's state) rather than an injected
    /// nuisance.
    fn true_cause_mask(&self) -> Vec<bool> {
        vec![true; self.observation_space().dim()]
    }
    /// The complete mutable state (task state, generators, counters) as
    /// JSON, for pickling and checkpoints. Floats round-trip exactly.
    fn snapshot(&self) -> serde_json::Value;
    /// Restores a [`Env::snapshot`] of an environment built the same way.
    fn restore(&mut self, snapshot: &serde_json::Value) -> Result<(), EnvError>;
}

/// A generator state as JSON (its integers are strings, so this cannot fail).
pub(crate) fn state_value(s: crate::seeding::Pcg64State) -> serde_json::Value {
    serde_json::json!({
        "state": s.state.to_string(),
        "inc": s.inc.to_string(),
        "has_uint32": s.has_uint32,
        "uinteger": s.uinteger,
    })
}

/// A nested snapshot (a wrapper's inner environment).
pub(crate) fn sub_snapshot<'a>(v: &'a serde_json::Value, name: &str) -> Result<&'a serde_json::Value, EnvError> {
    v.get(name)
        .ok_or_else(|| EnvError::InvalidConfig(format!("snapshot has no field {name:?}")))
}

pub(crate) fn field<T: serde::de::DeserializeOwned>(v: &serde_json::Value, name: &str) -> Result<T, EnvError> {
    let f = v
        .get(name)
        .ok_or_else(|| EnvError::InvalidConfig(format!("snapshot has no field {name:?}")))?;
    serde_json::from_value(f.clone()).map_err(|e| EnvError::InvalidConfig(format!("snapshot field {name:?}: {e}")))
}

/// A task's state and dynamics, driven by an external generator.
///
/// Implementors keep their configuration and state; they never own the
/// generator, which lets a vector env share one generator across copies the
/// way gymnasium's native vector envs do.
pub trait Dynamics: Clone + Send + Sync + serde::Serialize + serde::de::DeserializeOwned {
    /// The gymnasium id, e.g. `CartPole-v1`.
    fn id(&self) -> &'static str;
    /// The observation space.
    fn observation_space(&self) -> BoxSpace;
    /// The action space.
    fn action_space(&self) -> Space;
    /// Draws a start state from `rng`.
    fn reset(&mut self, rng: &mut Pcg64, options: &ResetOptions) -> Result<(), EnvError>;
    /// Applies a (validated or not) action; invalid actions return an error
    /// and leave the state unchanged.
    fn step(&mut self, action: Action<'_>, rng: &mut Pcg64) -> Result<Transition, EnvError>;
    /// [`Dynamics::step`] for an action already checked against the action
    /// space and a state that exists (the vector env validates a whole batch
    /// first). Tasks may skip their checks; an invalid call must still not
    /// panic, and returns a default transition.
    #[inline]
    fn step_valid(&mut self, action: Action<'_>, rng: &mut Pcg64) -> Transition {
        self.step(action, rng).unwrap_or_default()
    }
    /// Writes the observation of the current state into `out`
    /// (`out.len() == observation_space().dim()`).
    fn observe(&self, out: &mut [f32]);
    /// Whether a state exists (reset has been called).
    fn has_state(&self) -> bool;
    /// The current frame.
    fn render(&self) -> Result<RgbImage, EnvError>;
    /// The task's default time limit (gymnasium's `max_episode_steps`).
    fn max_episode_steps(&self) -> u32;
    /// Rough cost of one step in nanoseconds on one core, used by the vector
    /// env to decide whether a call has enough work for several threads.
    fn step_cost_hint_ns(&self) -> u32 {
        1_000
    }

    /// For tasks whose start state is `n` independent uniform draws: `n`
    /// and the `(low, high)` bounds for `options`. gymnasium's native vector
    /// envs draw such start states for a whole batch at once
    /// (`uniform(low, high, size=(n, num_envs))`). `None` otherwise.
    fn batched_reset(&self, options: &ResetOptions) -> Option<Result<(usize, f64, f64), EnvError>> {
        let _ = options;
        None
    }
    /// Sets the start state from `n` values already drawn in
    /// `[low, high)` (see [`Dynamics::batched_reset`]).
    fn reset_from_draws(&mut self, draws: &[f64]) {
        let _ = draws;
    }
}

/// A [`Dynamics`] with its own generator and observation buffer: the plain
/// gymnasium environment (no time limit; wrap it in [`TimeLimit`]).
#[derive(Debug, Clone)]
pub struct TaskEnv<D: Dynamics> {
    dynamics: D,
    rng: Pcg64,
    seeded: bool,
    closed: bool,
    obs: Vec<f32>,
    observation_space: BoxSpace,
    action_space: Space,
}

impl<D: Dynamics> TaskEnv<D> {
    /// Wraps `dynamics`; the generator is seeded at the first reset.
    pub fn new(dynamics: D) -> Self {
        let observation_space = dynamics.observation_space();
        let action_space = dynamics.action_space();
        Self {
            obs: vec![0.0; observation_space.dim()],
            dynamics,
            // Replaced at the first reset (seeded or from OS entropy).
            rng: Pcg64::from_seed(0),
            seeded: false,
            closed: false,
            observation_space,
            action_space,
        }
    }

    /// The task's dynamics (state and configuration).
    pub fn dynamics(&self) -> &D {
        &self.dynamics
    }

    /// Mutable access to the dynamics, e.g. to set a state.
    pub fn dynamics_mut(&mut self) -> &mut D {
        &mut self.dynamics
    }

    /// The current observation (zeros before the first reset).
    pub fn obs(&self) -> &[f32] {
        &self.obs
    }

    /// Recomputes the observation after the state was changed by hand.
    pub fn refresh_obs(&mut self) {
        if self.dynamics.has_state() {
            self.dynamics.observe(&mut self.obs);
        }
    }
}

impl<D: Dynamics> Env for TaskEnv<D> {
    fn id(&self) -> &str {
        self.dynamics.id()
    }
    fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }
    fn action_space(&self) -> &Space {
        &self.action_space
    }
    fn reset(&mut self, seed: Option<u64>, options: &ResetOptions) -> Result<(&[f32], Info), EnvError> {
        if self.closed {
            return Err(EnvError::Closed);
        }
        match seed {
            Some(s) => self.reseed(&Seed::from(s)),
            None if !self.seeded => {
                self.rng = Pcg64::from_os_entropy();
                self.seeded = true;
            }
            None => {}
        }
        self.dynamics.reset(&mut self.rng, options)?;
        self.dynamics.observe(&mut self.obs);
        Ok((&self.obs, Info::default()))
    }
    fn reseed(&mut self, seed: &Seed) {
        self.rng = Pcg64::from_big_seed(seed);
        self.seeded = true;
    }
    #[inline]
    fn step(&mut self, action: Action<'_>) -> Result<Step<'_>, EnvError> {
        if self.closed {
            return Err(EnvError::Closed);
        }
        if !self.dynamics.has_state() {
            return Err(EnvError::ResetNeeded);
        }
        let t = self.dynamics.step(action, &mut self.rng)?;
        self.dynamics.observe(&mut self.obs);
        Ok(Step {
            obs: &self.obs,
            reward: t.reward,
            terminated: t.terminated,
            truncated: false,
            info: t.info,
        })
    }
    fn render(&self) -> Result<RgbImage, EnvError> {
        if !self.dynamics.has_state() {
            return Err(EnvError::ResetNeeded);
        }
        self.dynamics.render()
    }
    fn np_random(&self) -> &Pcg64 {
        &self.rng
    }
    fn np_random_mut(&mut self) -> &mut Pcg64 {
        self.seeded = true;
        &mut self.rng
    }
    fn close(&mut self) {
        self.closed = true;
    }
    fn snapshot(&self) -> serde_json::Value {
        serde_json::json!({
            "dynamics": serde_json::to_value(&self.dynamics).unwrap_or(serde_json::Value::Null),
            "rng": crate::env::state_value(self.rng.state()),
            "seeded": self.seeded,
            "closed": self.closed,
        })
    }
    fn restore(&mut self, v: &serde_json::Value) -> Result<(), EnvError> {
        let dynamics: D = field(v, "dynamics")?;
        let rng: crate::seeding::Pcg64State = field(v, "rng")?;
        self.seeded = field(v, "seeded")?;
        self.closed = field(v, "closed")?;
        self.dynamics = dynamics;
        self.rng.set_state(rng);
        self.refresh_obs();
        Ok(())
    }
}

/// gymnasium's `TimeLimit`: truncates an episode after `max_episode_steps`.
#[derive(Debug, Clone)]
pub struct TimeLimit<E: Env> {
    inner: E,
    max_episode_steps: u32,
    elapsed: u32,
}

impl<E: Env> TimeLimit<E> {
    /// Wraps `inner` with a limit of `max_episode_steps` steps per episode.
    pub fn new(inner: E, max_episode_steps: u32) -> Self {
        Self {
            inner,
            max_episode_steps,
            elapsed: 0,
        }
    }
    /// The wrapped environment.
    pub fn inner(&self) -> &E {
        &self.inner
    }
    /// Mutable access to the wrapped environment.
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.inner
    }
    /// Steps taken in the current episode.
    pub fn elapsed_steps(&self) -> u32 {
        self.elapsed
    }
    /// The limit.
    pub fn max_episode_steps(&self) -> u32 {
        self.max_episode_steps
    }
}

impl<E: Env> Env for TimeLimit<E> {
    fn id(&self) -> &str {
        self.inner.id()
    }
    fn observation_space(&self) -> &BoxSpace {
        self.inner.observation_space()
    }
    fn action_space(&self) -> &Space {
        self.inner.action_space()
    }
    fn reset(&mut self, seed: Option<u64>, options: &ResetOptions) -> Result<(&[f32], Info), EnvError> {
        self.elapsed = 0;
        self.inner.reset(seed, options)
    }
    fn reseed(&mut self, seed: &Seed) {
        self.inner.reseed(seed)
    }
    #[inline]
    fn step(&mut self, action: Action<'_>) -> Result<Step<'_>, EnvError> {
        let limit = self.max_episode_steps;
        let mut step = self.inner.step(action)?;
        self.elapsed += 1;
        if self.elapsed >= limit {
            step.truncated = true;
        }
        Ok(step)
    }
    fn render(&self) -> Result<RgbImage, EnvError> {
        self.inner.render()
    }
    fn np_random(&self) -> &Pcg64 {
        self.inner.np_random()
    }
    fn np_random_mut(&mut self) -> &mut Pcg64 {
        self.inner.np_random_mut()
    }
    fn close(&mut self) {
        self.inner.close()
    }
    fn true_cause_mask(&self) -> Vec<bool> {
        self.inner.true_cause_mask()
    }
    fn snapshot(&self) -> serde_json::Value {
        serde_json::json!({ "inner": self.inner.snapshot(), "elapsed": self.elapsed })
    }
    fn restore(&mut self, v: &serde_json::Value) -> Result<(), EnvError> {
        let inner = crate::env::sub_snapshot(v, "inner")?;
        let elapsed = field(v, "elapsed")?;
        self.inner.restore(inner)?;
        self.elapsed = elapsed;
        Ok(())
    }
}

impl<E: Env + ?Sized> Env for Box<E> {
    fn id(&self) -> &str {
        (**self).id()
    }
    fn observation_space(&self) -> &BoxSpace {
        (**self).observation_space()
    }
    fn action_space(&self) -> &Space {
        (**self).action_space()
    }
    fn reset(&mut self, seed: Option<u64>, options: &ResetOptions) -> Result<(&[f32], Info), EnvError> {
        (**self).reset(seed, options)
    }
    fn reseed(&mut self, seed: &Seed) {
        (**self).reseed(seed)
    }
    fn step(&mut self, action: Action<'_>) -> Result<Step<'_>, EnvError> {
        (**self).step(action)
    }
    fn render(&self) -> Result<RgbImage, EnvError> {
        (**self).render()
    }
    fn np_random(&self) -> &Pcg64 {
        (**self).np_random()
    }
    fn np_random_mut(&mut self) -> &mut Pcg64 {
        (**self).np_random_mut()
    }
    fn close(&mut self) {
        (**self).close()
    }
    fn true_cause_mask(&self) -> Vec<bool> {
        (**self).true_cause_mask()
    }
    fn snapshot(&self) -> serde_json::Value {
        (**self).snapshot()
    }
    fn restore(&mut self, v: &serde_json::Value) -> Result<(), EnvError> {
        (**self).restore(v)
    }
}
