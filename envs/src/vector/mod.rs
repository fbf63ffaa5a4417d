//! A native vector environment: `N` copies of a task stepped in one call
//! over contiguous buffers, with gymnasium's autoreset semantics.
//!
//! Two generator layouts reproduce gymnasium's two kinds of vector env:
//! - [`RngMode::PerEnv`]: every copy owns a generator, seeded `seed + i`
//!   on `reset(seed)`, like `SyncVectorEnv` over single envs. Copy `i`
//!   then follows exactly the trajectory of a single env reset with
//!   `seed + i`.
//! - [`RngMode::Shared`]: one generator for the batch, drawing start states
//!   for all resetting copies at once, dimension-major
//!   (`uniform(low, high, size=(n, k))`), like gymnasium's native
//!   `CartPoleVectorEnv`. Only tasks with a batched reset support it.
//!
//! Autoreset is [`AutoresetMode::NextStep`] (the step after a copy ends
//! resets it, reporting reward 0 and no termination) or
//! [`AutoresetMode::SameStep`] (a copy that ends is reset in the same call;
//! its last observation is kept in [`VectorEnv::final_obs`]).
//!
//! Stepping can run on rayon threads; each copy's computation touches only
//! its own state and generators, and resets that draw from a shared
//! generator run afterwards in index order, so results do not depend on the
//! number of threads. Stepping allocates nothing.

mod step;

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::env::{Dynamics, ResetOptions, Transition};
use crate::error::EnvError;
use crate::render::RgbImage;
use crate::seeding::{Pcg64, Seed};
use crate::spaces::{BoxSpace, Space};
use crate::spurious::SpuriousInjection;
use step::{Batch, PAR_MIN_WORK_NS, Params, observe, process_chunk, process_parallel};

/// When a finished sub-environment is reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AutoresetMode {
    /// On the next step (gymnasium's default).
    #[default]
    NextStep,
    /// Within the step that ended the episode.
    SameStep,
}

/// How sub-environments draw their random numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RngMode {
    /// One generator per copy, seeded `seed + i` (`SyncVectorEnv`).
    #[default]
    PerEnv,
    /// One generator for the batch (gymnasium's native vector envs).
    Shared,
}

/// The vector env's arguments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VectorConfig {
    /// Number of copies.
    pub num_envs: usize,
    /// Autoreset behaviour.
    pub autoreset_mode: AutoresetMode,
    /// Generator layout.
    pub rng_mode: RngMode,
    /// Steps after which an episode is truncated.
    pub max_episode_steps: u32,
    /// Worker threads: 1 steps on the calling thread, 0 uses rayon's global
    /// pool, `n > 1` a dedicated pool of `n` threads.
    pub num_threads: usize,
}

impl Default for VectorConfig {
    fn default() -> Self {
        Self {
            num_envs: 1,
            autoreset_mode: AutoresetMode::NextStep,
            rng_mode: RngMode::PerEnv,
            max_episode_steps: 500,
            num_threads: 1,
        }
    }
}

/// The actions of a batch, one per copy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BatchAction<'a> {
    /// One integer per copy.
    Discrete(&'a [i64]),
    /// `num_envs x action_dim` floats, row-major.
    Continuous(&'a [f32]),
}

#[derive(Debug, Clone)]
struct Slot<D> {
    dynamics: D,
    rng: Pcg64,
    noise: Pcg64,
    base: Vec<f32>,
    /// The previous-action values (copycat; empty without).
    prev: Vec<f32>,
    /// The un-entangled observation (entangled mode; empty without).
    scratch: Vec<f32>,
    steps: u32,
    done: bool,
    pending_reset: bool,
}

/// Most start-state draws a batched reset may take per copy.
const MAX_RESET_DRAWS: usize = 16;

/// `N` copies of a task behind one batched API.
pub struct VectorEnv<D: Dynamics> {
    slots: Vec<Slot<D>>,
    config: VectorConfig,
    injection: Option<SpuriousInjection>,
    shared_rng: Pcg64,
    seeded: bool,
    /// The caller set [`VectorEnv::np_random`]'s generator before the first
    /// reset: an unseeded first reset keeps it (and seeds the rest from OS
    /// entropy).
    np_random_set: bool,
    reset_called: bool,
    closed: bool,
    bounds: (f64, f64),
    /// Start-state draws per copy of a batched (Shared mode) reset.
    reset_draws: usize,
    draws: Vec<f64>,
    pending: Vec<usize>,
    trans: Vec<Option<Transition>>,
    obs: Vec<f32>,
    rewards: Vec<f64>,
    terminations: Vec<bool>,
    truncations: Vec<bool>,
    final_obs: Vec<f32>,
    final_mask: Vec<bool>,
    single_observation_space: BoxSpace,
    single_action_space: Space,
    pool: Option<Arc<rayon::ThreadPool>>,
}

/// Start-state draws per copy of a batched reset: 0 in PerEnv mode; in
/// Shared mode the task's batched reset (of at most [`MAX_RESET_DRAWS`]),
/// which it must have.
fn reset_draws<D: Dynamics>(dynamics: &D, rng_mode: RngMode) -> Result<usize, EnvError> {
    match (rng_mode, dynamics.batched_reset(&ResetOptions::default())) {
        (RngMode::PerEnv, _) => Ok(0),
        (RngMode::Shared, Some(Ok((n, _, _)))) if n <= MAX_RESET_DRAWS => Ok(n),
        (RngMode::Shared, _) => Err(EnvError::InvalidConfig(format!(
            "{} has no batched reset (of at most {MAX_RESET_DRAWS} draws): use rng_mode per_env",
            dynamics.id()
        ))),
    }
}

/// The observation space of one copy under `inj`, which must fit the task:
/// its base dims and, with copycat, its action space.
fn injected_space<D: Dynamics>(
    dynamics: &D,
    inj: &SpuriousInjection,
    base_space: &BoxSpace,
) -> Result<BoxSpace, EnvError> {
    if inj.base_dim != base_space.dim() {
        return Err(EnvError::InvalidConfig(format!(
            "the injection expects {} base dims, {} has {}",
            inj.base_dim,
            dynamics.id(),
            base_space.dim()
        )));
    }
    if let Some(c) = &inj.copycat
        && c.action_space != dynamics.action_space()
    {
        return Err(EnvError::InvalidConfig(format!(
            "the injection copies actions of {}, {} acts in {}",
            c.action_space,
            dynamics.id(),
            dynamics.action_space()
        )));
    }
    Ok(inj.observation_space(base_space))
}

/// An absurd number of copies is an error, not an allocation abort later:
/// reserves (and releases at once) what the buffers of `n` copies will
/// hold.
fn check_memory<D: Dynamics>(n: usize, dim: usize, base_dim: usize) -> Result<(), EnvError> {
    let per_env = std::mem::size_of::<Slot<D>>()
        + std::mem::size_of::<Option<Transition>>()
        + (3 * dim + base_dim) * std::mem::size_of::<f32>()
        + MAX_RESET_DRAWS * std::mem::size_of::<f64>()
        + std::mem::size_of::<f64>() // reward
        + std::mem::size_of::<usize>() // pending autoreset index
        + 3 * std::mem::size_of::<bool>(); // termination, truncation, final mask
    let fits = n
        .checked_mul(per_env)
        .is_some_and(|bytes| Vec::<u8>::new().try_reserve_exact(bytes).is_ok());
    if !fits {
        return Err(EnvError::InvalidConfig(format!(
            "num_envs {n} needs more memory than this machine can allocate ({per_env} bytes per copy)"
        )));
    }
    Ok(())
}

/// The dedicated pool of `num_threads > 1` threads; none for 0 (rayon's
/// global pool) or 1 (the calling thread).
fn thread_pool(num_threads: usize) -> Result<Option<Arc<rayon::ThreadPool>>, EnvError> {
    match num_threads {
        0 | 1 => Ok(None),
        t => rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .map(|p| Some(Arc::new(p)))
            .map_err(|e| EnvError::InvalidConfig(format!("cannot start {t} threads: {e}"))),
    }
}

impl<D: Dynamics> VectorEnv<D> {
    /// `config.num_envs` copies of `dynamics`, with an optional injection
    /// (the same environment index for every copy).
    pub fn new(dynamics: D, config: VectorConfig, injection: Option<SpuriousInjection>) -> Result<Self, EnvError> {
        if config.num_envs == 0 {
            return Err(EnvError::InvalidConfig("num_envs must be at least 1".into()));
        }
        if config.max_episode_steps == 0 {
            return Err(EnvError::InvalidConfig("max_episode_steps must be at least 1".into()));
        }
        let base_space = dynamics.observation_space();
        let reset_draws = reset_draws(&dynamics, config.rng_mode)?;
        let single_observation_space = match &injection {
            Some(inj) => injected_space(&dynamics, inj, &base_space)?,
            None => base_space.clone(),
        };
        let n = config.num_envs;
        check_memory::<D>(n, single_observation_space.dim(), base_space.dim())?;
        let pool = thread_pool(config.num_threads)?;
        let dim = single_observation_space.dim();
        let slot = Slot {
            dynamics: dynamics.clone(),
            rng: Pcg64::from_seed(0),
            noise: Pcg64::from_seed(0),
            base: vec![0.0; base_space.dim()],
            prev: injection
                .as_ref()
                .map_or_else(Vec::new, SpuriousInjection::initial_prev),
            scratch: vec![0.0; injection.as_ref().map_or(0, SpuriousInjection::scratch_len)],
            steps: 0,
            done: false,
            pending_reset: false,
        };
        Ok(Self {
            slots: vec![slot; n],
            single_action_space: dynamics.action_space(),
            config,
            injection,
            shared_rng: Pcg64::from_seed(0),
            seeded: false,
            np_random_set: false,
            reset_called: false,
            closed: false,
            bounds: (0.0, 0.0),
            reset_draws,
            draws: Vec::with_capacity(n * MAX_RESET_DRAWS),
            pending: Vec::with_capacity(n),
            trans: vec![None; n],
            obs: vec![0.0; n * dim],
            rewards: vec![0.0; n],
            terminations: vec![false; n],
            truncations: vec![false; n],
            final_obs: vec![0.0; n * dim],
            final_mask: vec![false; n],
            single_observation_space,
            pool,
        })
    }

    /// Number of copies.
    pub fn num_envs(&self) -> usize {
        self.config.num_envs
    }
    /// The configuration.
    pub fn config(&self) -> &VectorConfig {
        &self.config
    }
    /// The injection, if any.
    pub fn injection(&self) -> Option<&SpuriousInjection> {
        self.injection.as_ref()
    }
    /// The observation space of one copy.
    pub fn single_observation_space(&self) -> &BoxSpace {
        &self.single_observation_space
    }
    /// The action space of one copy.
    pub fn single_action_space(&self) -> &Space {
        &self.single_action_space
    }
    /// Observations of the last call, `num_envs x obs_dim` row-major.
    pub fn obs(&self) -> &[f32] {
        &self.obs
    }
    /// Rewards of the last step.
    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }
    /// Terminations of the last step.
    pub fn terminations(&self) -> &[bool] {
        &self.terminations
    }
    /// Truncations of the last step.
    pub fn truncations(&self) -> &[bool] {
        &self.truncations
    }
    /// With [`AutoresetMode::SameStep`]: the last observation of the copies
    /// that ended in the last step (rows where [`VectorEnv::final_mask`] is
    /// set).
    pub fn final_obs(&self) -> &[f32] {
        &self.final_obs
    }
    /// Which copies ended in the last step (SameStep mode).
    pub fn final_mask(&self) -> &[bool] {
        &self.final_mask
    }
    /// The shared generator (RngMode::Shared) or copy 0's generator.
    pub fn np_random(&self) -> &Pcg64 {
        match self.config.rng_mode {
            RngMode::Shared => &self.shared_rng,
            RngMode::PerEnv => &self.slots[0].rng,
        }
    }
    /// Mutable access to the generator of [`VectorEnv::np_random`].
    pub fn np_random_mut(&mut self) -> &mut Pcg64 {
        self.np_random_set = true;
        match self.config.rng_mode {
            RngMode::Shared => &mut self.shared_rng,
            RngMode::PerEnv => &mut self.slots[0].rng,
        }
    }
    /// The true-cause mask of one copy's observation (all false when
    /// entangled: see [`SpuriousInjection::true_cause_mask`]).
    pub fn true_cause_mask(&self) -> Vec<bool> {
        match &self.injection {
            Some(inj) => inj.true_cause_mask(),
            None => vec![true; self.single_observation_space.dim()],
        }
    }
    /// The dynamics of copy `i`.
    pub fn dynamics(&self, i: usize) -> Option<&D> {
        self.slots.get(i).map(|s| &s.dynamics)
    }
    /// Frames of every copy.
    pub fn render(&self) -> Result<Vec<RgbImage>, EnvError> {
        if !self.reset_called {
            return Err(EnvError::ResetNeeded);
        }
        self.slots.iter().map(|s| s.dynamics.render()).collect()
    }
    /// The complete mutable state (every copy's task state, generators,
    /// counters, the batch generator and the last results) as JSON, for
    /// pickling. Floats and generator states round-trip exactly.
    pub fn snapshot(&self) -> serde_json::Value {
        let copies: Vec<serde_json::Value> = self
            .slots
            .iter()
            .map(|s| {
                serde_json::json!({
                    "dynamics": serde_json::to_value(&s.dynamics).unwrap_or(serde_json::Value::Null),
                    "rng": crate::env::state_value(s.rng.state()),
                    "noise": crate::env::state_value(s.noise.state()),
                    "prev": s.prev,
                    "steps": s.steps,
                    "done": s.done,
                })
            })
            .collect();
        serde_json::json!({
            "copies": copies,
            "shared_rng": crate::env::state_value(self.shared_rng.state()),
            "seeded": self.seeded,
            "np_random_set": self.np_random_set,
            "reset_called": self.reset_called,
            "closed": self.closed,
            "bounds": [self.bounds.0, self.bounds.1],
            "obs": self.obs,
            "rewards": self.rewards,
            "terminations": self.terminations,
            "truncations": self.truncations,
        })
    }

    /// Restores a [`VectorEnv::snapshot`] of a vector env built the same way
    /// (same task, injection and number of copies).
    pub fn restore(&mut self, v: &serde_json::Value) -> Result<(), EnvError> {
        use crate::env::field;
        let copies = crate::env::sub_snapshot(v, "copies")?
            .as_array()
            .ok_or_else(|| EnvError::InvalidConfig("snapshot field \"copies\" is not a list".into()))?;
        if copies.len() != self.slots.len() {
            return Err(EnvError::InvalidConfig(format!(
                "snapshot has {} copies, this env {}",
                copies.len(),
                self.slots.len()
            )));
        }
        let n = self.slots.len();
        let obs: Vec<f32> = field(v, "obs")?;
        let rewards: Vec<f64> = field(v, "rewards")?;
        let terminations: Vec<bool> = field(v, "terminations")?;
        let truncations: Vec<bool> = field(v, "truncations")?;
        if obs.len() != self.obs.len() || rewards.len() != n || terminations.len() != n || truncations.len() != n {
            return Err(EnvError::InvalidConfig("snapshot buffers have the wrong sizes".into()));
        }
        // Parse everything before changing anything.
        let mut parsed = Vec::with_capacity(n);
        for (c, slot) in copies.iter().zip(&self.slots) {
            let dynamics: D = field(c, "dynamics")?;
            let rng: crate::seeding::Pcg64State = field(c, "rng")?;
            let noise: crate::seeding::Pcg64State = field(c, "noise")?;
            // Absent in snapshots taken before copycat existed: `fill`.
            let prev: Vec<f32> = match (c.get("prev"), &self.injection) {
                (Some(_), _) => field(c, "prev")?,
                (None, Some(inj)) => inj.initial_prev(),
                (None, None) => Vec::new(),
            };
            if prev.len() != slot.prev.len() {
                return Err(EnvError::InvalidConfig(format!(
                    "snapshot has {} previous-action dims, expected {}",
                    prev.len(),
                    slot.prev.len()
                )));
            }
            let steps: u32 = field(c, "steps")?;
            let done: bool = field(c, "done")?;
            parsed.push((dynamics, rng, noise, prev, steps, done));
        }
        let shared: crate::seeding::Pcg64State = field(v, "shared_rng")?;
        let bounds: [f64; 2] = field(v, "bounds")?;
        self.seeded = field(v, "seeded")?;
        // Absent from snapshots made before the field existed.
        self.np_random_set = v
            .get("np_random_set")
            .and_then(serde_json::Value::as_bool)
            .unwrap_or(false);
        self.reset_called = field(v, "reset_called")?;
        self.closed = field(v, "closed")?;
        for (slot, (dynamics, rng, noise, prev, steps, done)) in self.slots.iter_mut().zip(parsed) {
            slot.dynamics = dynamics;
            slot.rng.set_state(rng);
            slot.noise.set_state(noise);
            slot.prev = prev;
            slot.steps = steps;
            slot.done = done;
            slot.pending_reset = false;
        }
        self.shared_rng.set_state(shared);
        self.bounds = (bounds[0], bounds[1]);
        self.obs = obs;
        self.rewards = rewards;
        self.terminations = terminations;
        self.truncations = truncations;
        self.final_mask.fill(false);
        Ok(())
    }

    /// Closes the env; later calls fail with [`EnvError::Closed`].
    pub fn close(&mut self) {
        self.closed = true;
    }

    /// Resets every copy. In PerEnv mode copy `i` is seeded `seed + i`.
    pub fn reset(&mut self, seed: Option<u64>, options: &ResetOptions) -> Result<&[f32], EnvError> {
        let seed = seed.map(Seed::from);
        let seeds = self.consecutive_seeds(seed.as_ref());
        let mut obs = std::mem::take(&mut self.obs);
        let r = self.reset_impl(&seeds, seed.as_ref(), options, &mut obs);
        self.obs = obs;
        r.map(|_| self.obs.as_slice())
    }

    /// Resets every copy with its own seed (PerEnv mode); in Shared mode
    /// only the first seed seeds the batch generator.
    pub fn reset_with_seeds(&mut self, seeds: &[Option<Seed>], options: &ResetOptions) -> Result<&[f32], EnvError> {
        if seeds.len() != self.num_envs() {
            return Err(EnvError::BatchShape {
                expected: self.num_envs(),
                got: seeds.len(),
            });
        }
        let mut obs = std::mem::take(&mut self.obs);
        let r = self.reset_impl(seeds, seeds[0].as_ref(), options, &mut obs);
        self.obs = obs;
        r.map(|_| self.obs.as_slice())
    }

    /// [`VectorEnv::reset`] writing the observations into `obs_out`
    /// (`num_envs x obs_dim`) instead of the internal buffer.
    pub fn reset_into(
        &mut self,
        seed: Option<&Seed>,
        options: &ResetOptions,
        obs_out: &mut [f32],
    ) -> Result<(), EnvError> {
        let seeds = self.consecutive_seeds(seed);
        self.reset_impl(&seeds, seed, options, obs_out)
    }

    /// `[seed + i for i in range(num_envs)]`, as `SyncVectorEnv.reset`.
    fn consecutive_seeds(&self, seed: Option<&Seed>) -> Vec<Option<Seed>> {
        (0..self.num_envs()).map(|i| seed.map(|s| s.plus(i as u64))).collect()
    }

    fn reset_impl(
        &mut self,
        seeds: &[Option<Seed>],
        batch_seed: Option<&Seed>,
        options: &ResetOptions,
        obs_out: &mut [f32],
    ) -> Result<(), EnvError> {
        if self.closed {
            return Err(EnvError::Closed);
        }
        self.check_obs_len(obs_out)?;
        // Validate options before touching any state.
        let batched = match self.config.rng_mode {
            RngMode::Shared => Some(
                self.slots[0]
                    .dynamics
                    .batched_reset(options)
                    .ok_or_else(|| EnvError::InvalidConfig("no batched reset".into()))??,
            ),
            RngMode::PerEnv => {
                let mut probe = self.slots[0].dynamics.clone();
                probe.reset(&mut Pcg64::from_seed(0), options)?;
                None
            }
        };
        let first = !self.seeded;
        // A generator the caller set before this first reset drives it.
        let keep = first && self.np_random_set;
        let per_env = self.config.rng_mode == RngMode::PerEnv;
        let (keep_copy0, keep_shared) = (keep && per_env, keep && !per_env);
        for (i, (slot, seed)) in self.slots.iter_mut().zip(seeds).enumerate() {
            match seed {
                Some(s) => {
                    slot.rng = Pcg64::from_big_seed(s);
                    slot.noise = SpuriousInjection::noise_rng(s);
                }
                None if first => {
                    if !(keep_copy0 && i == 0) {
                        slot.rng = Pcg64::from_os_entropy();
                    }
                    slot.noise = Pcg64::from_os_entropy();
                }
                None => {}
            }
            if let Some(inj) = &self.injection {
                inj.clear_prev(&mut slot.prev);
            }
            slot.steps = 0;
            slot.done = false;
        }
        match batch_seed {
            Some(s) => self.shared_rng = Pcg64::from_big_seed(s),
            None if first && !keep_shared => self.shared_rng = Pcg64::from_os_entropy(),
            None => {}
        }
        self.seeded = true;
        match batched {
            Some((_, low, high)) => {
                self.bounds = (low, high);
                let all: Vec<usize> = (0..self.num_envs()).collect();
                self.batched_reset_of(&all);
            }
            None => {
                for slot in &mut self.slots {
                    slot.dynamics.reset(&mut slot.rng, options)?;
                }
            }
        }
        let dim = self.single_observation_space.dim();
        let inj = self.injection.as_ref();
        for (slot, row) in self.slots.iter_mut().zip(obs_out.chunks_exact_mut(dim)) {
            observe(slot, inj, row);
        }
        self.rewards.fill(0.0);
        self.terminations.fill(false);
        self.truncations.fill(false);
        self.final_mask.fill(false);
        self.reset_called = true;
        Ok(())
    }

    /// Draws start states for the copies in `idx` from the shared generator,
    /// dimension-major as numpy's `uniform(size=(n, len(idx)))`.
    fn batched_reset_of(&mut self, idx: &[usize]) {
        let n = self.reset_draws;
        let k = idx.len();
        if k == 0 {
            return;
        }
        let (low, high) = self.bounds;
        self.draws.clear();
        for _ in 0..n * k {
            let v = self.shared_rng.uniform(low, high);
            self.draws.push(v);
        }
        let mut one = [0.0f64; MAX_RESET_DRAWS];
        for (c, &i) in idx.iter().enumerate() {
            for (d, v) in one.iter_mut().take(n).enumerate() {
                *v = self.draws[d * k + c];
            }
            let slot = &mut self.slots[i];
            slot.dynamics.reset_from_draws(&one[..n]);
            if let Some(inj) = &self.injection {
                inj.clear_prev(&mut slot.prev);
            }
            slot.steps = 0;
        }
    }

    fn check_obs_len(&self, obs: &[f32]) -> Result<(), EnvError> {
        let want = self.num_envs() * self.single_observation_space.dim();
        if obs.len() != want {
            return Err(EnvError::InvalidConfig(format!(
                "observation buffer has {} floats, expected {want}",
                obs.len()
            )));
        }
        Ok(())
    }

    fn validate(&self, actions: &BatchAction<'_>) -> Result<(), EnvError> {
        let n = self.num_envs();
        match (actions, &self.single_action_space) {
            (BatchAction::Discrete(a), Space::Discrete(d)) => {
                if a.len() != n {
                    return Err(EnvError::BatchShape {
                        expected: n,
                        got: a.len(),
                    });
                }
                if let Some(bad) = a.iter().find(|&&x| !d.contains(x)) {
                    return Err(EnvError::InvalidAction {
                        action: bad.to_string(),
                        space: d.to_string(),
                    });
                }
            }
            (BatchAction::Continuous(a), Space::Box(b)) => {
                let dim = b.dim();
                if a.len() != n * dim {
                    return Err(EnvError::BatchShape {
                        expected: n,
                        got: a.len() / dim.max(1),
                    });
                }
                if let Some(bad) = a.iter().find(|v| !v.is_finite()) {
                    return Err(EnvError::InvalidAction {
                        action: bad.to_string(),
                        space: b.to_string(),
                    });
                }
            }
            (_, space) => {
                return Err(EnvError::InvalidAction {
                    action: "batch of the wrong kind".into(),
                    space: space.to_string(),
                });
            }
        }
        Ok(())
    }

    /// Shared mode: resets the copies that ended (marked `pending_reset`)
    /// from the batch generator and writes their first observations.
    /// This runs after the parallel phase, in index order, so the draw order
    /// (and the result) does not depend on the thread count.
    fn reset_pending(&mut self, obs_out: &mut [f32], dim: usize) {
        let mut pending = std::mem::take(&mut self.pending);
        pending.clear();
        pending.extend(
            self.slots
                .iter()
                .enumerate()
                .filter(|(_, s)| s.pending_reset)
                .map(|(i, _)| i),
        );
        self.batched_reset_of(&pending);
        let inj = self.injection.as_ref();
        for &i in &pending {
            let slot = &mut self.slots[i];
            slot.pending_reset = false;
            slot.done = false;
            observe(slot, inj, &mut obs_out[i * dim..(i + 1) * dim]);
        }
        self.pending = pending;
    }

    /// Steps every copy with its action; results in the internal buffers.
    pub fn step(&mut self, actions: BatchAction<'_>) -> Result<&[f32], EnvError> {
        let mut obs = std::mem::take(&mut self.obs);
        let r = self.step_into(actions, &mut obs);
        self.obs = obs;
        r.map(|_| self.obs.as_slice())
    }

    /// [`VectorEnv::step`] writing observations into `obs_out`
    /// (`num_envs x obs_dim`), e.g. a freshly allocated numpy array.
    pub fn step_into(&mut self, actions: BatchAction<'_>, obs_out: &mut [f32]) -> Result<(), EnvError> {
        if self.closed {
            return Err(EnvError::Closed);
        }
        if !self.reset_called {
            return Err(EnvError::ResetNeeded);
        }
        self.check_obs_len(obs_out)?;
        self.validate(&actions)?;
        let dim = self.single_observation_space.dim();
        let act_dim = match &self.single_action_space {
            Space::Box(b) => b.dim(),
            Space::Discrete(_) => 1,
        };
        let mode = self.config.autoreset_mode;
        let shared = self.config.rng_mode == RngMode::Shared;
        let max_steps = self.config.max_episode_steps;
        let inj = self.injection.as_ref();
        let params = Params {
            actions,
            act_dim,
            mode,
            shared,
            max_steps,
            inj,
        };
        {
            let mut trans = std::mem::take(&mut self.trans);
            let batch = Batch {
                obs: obs_out,
                rewards: &mut self.rewards,
                terminations: &mut self.terminations,
                truncations: &mut self.truncations,
                final_obs: &mut self.final_obs,
                final_mask: &mut self.final_mask,
                trans: &mut trans,
            };
            let slots = &mut self.slots;
            // Waking worker threads costs tens of microseconds; below that
            // much work per call, one thread is faster.
            let work_ns = slots.len() as u64 * u64::from(slots[0].dynamics.step_cost_hint_ns());
            let sequential = self.config.num_threads == 1 || work_ns < PAR_MIN_WORK_NS;
            match &self.pool {
                _ if sequential => process_chunk(slots, 0, batch, &params, dim),
                Some(pool) => pool.install(|| process_parallel(slots, batch, &params, dim)),
                None => process_parallel(slots, batch, &params, dim),
            }
            self.trans = trans;
        }

        if shared {
            self.reset_pending(obs_out, dim);
        }
        Ok(())
    }
}
