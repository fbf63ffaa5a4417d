//! Spurious-correlate injection: multi-environment versions of any task.
//!
//! In environment `e` the observation is `x = [s, spurious(s, e), e]`, where
//! `s` is the task's own observation. The spurious dims are a linear mix of
//! some source dims of `s` plus Gaussian noise,
//! `spurious = s[source] @ M_e + N(0, noise_std^2)`, and the last dim is the
//! environment indicator `e`. They correlate with the expert's action in the
//! training environments, through a mixing that changes with `e`, so a
//! learner that leans on them fails in unseen environments.
//!
//! - Training environments (the paper's section 5): `M_0 = I_3`,
//!   `M_1 = 1 1^T + I_3`, over the last three dims of `s`, noise std 0.001.
//! - Unseen environments `e >= len(train_mixing)`: `M_e` holds the
//!   eigenvectors of `(A + A^T)/2 + 3 I` with `A ~ U[0, 1]^{d x d}` (a random
//!   orthonormal matrix, as the paper's test environment), drawn from a
//!   generator seeded by `(task id, e)` only, so the matrix of an environment
//!   is the same on every run and machine ([`unseen_mixing`]).
//! - The noise comes from a generator of its own, seeded from the reset seed
//!   through `SeedSequence(seed, spawn_key=(NOISE_STREAM,))`, so the true
//!   dims `s` stay bit-identical to the plain task's.
//!
//! - Optionally ([`CopycatConfig`]), de Haan et al. (2019)'s "copycat"
//!   nuisance: dims holding the *previous* action, between the spurious
//!   dims and the indicator, `x = [s, spurious, previous action, e]`. An
//!   expert's actions are autocorrelated, so the previous action predicts
//!   the next one in the demonstrations, yet copying it is no policy. The
//!   dims read `fill` right after reset (no previous action yet) and in the
//!   environments that do not copy.
//!
//! Every part is configurable ([`SpuriousConfig`]) and serializable.

use nalgebra::{DMatrix, SymmetricEigen};
use serde::{Deserialize, Serialize};

use crate::env::{Action, Env, Info, ResetOptions, Step};
use crate::error::EnvError;
use crate::render::RgbImage;
use crate::seeding::{Pcg64, Seed, SeedSequence};
use crate::spaces::{BoxSpace, Space};

/// de Haan et al. (2019)'s copycat case: observation dims that hold the
/// previous action. One dim for a `Discrete` space (the action index), one
/// per action dim for a `Box` space (the action as the task applied it,
/// clipped to the bounds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CopycatConfig {
    /// The environments whose dims copy the previous action; `None` means
    /// every environment (training and unseen). In the others the dims read
    /// `fill`.
    pub envs: Option<Vec<u32>>,
    /// The value of the dims right after reset (there is no previous action
    /// yet) and in the environments that do not copy. Must be finite as an
    /// f32.
    pub fill: f64,
}

impl Default for CopycatConfig {
    fn default() -> Self {
        Self { envs: None, fill: 0.0 }
    }
}

impl CopycatConfig {
    /// Whether the dims of environment `e` copy the previous action.
    pub fn copies_in(&self, e: u32) -> bool {
        self.envs.as_ref().is_none_or(|envs| envs.contains(&e))
    }

    /// Checks `fill`.
    pub fn validate(&self) -> Result<(), EnvError> {
        if !(self.fill.is_finite() && (self.fill as f32).is_finite()) {
            return Err(EnvError::InvalidConfig(format!(
                "copycat fill must be a finite float32 value, got {}",
                self.fill
            )));
        }
        Ok(())
    }
}

/// Spawn key of the noise generator's seed sequence ("IBC" in ASCII).
pub const NOISE_STREAM: u128 = 0x49_4243;

/// Spawn key of the seed sequence of unseen-environment matrices.
pub const MIXING_STREAM: u128 = 0x4d_4958;

/// Default noise std of the spurious dims (the paper's 0.001).
pub const DEFAULT_NOISE_STD: f64 = 0.001;

/// Half-width of the noise allowance in the observation bounds, in noise
/// standard deviations. A 10-sigma draw has probability about 1.5e-23.
const NOISE_BOUND_SIGMAS: f64 = 10.0;

/// How the spurious dims of every environment are built.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpuriousConfig {
    /// Indices into `s` of the dims the spurious dims mix; `None` means the
    /// last three.
    pub source_dims: Option<Vec<usize>>,
    /// Number of spurious dims `k`.
    pub num_spurious: usize,
    /// Mixing matrices of the training environments, each row-major with
    /// `len(source_dims)` rows and `k` columns. Environment `e` uses matrix
    /// `e`; environments past the end are unseen.
    pub train_mixing: Vec<Vec<f64>>,
    /// Std of the Gaussian noise added to each spurious dim.
    pub noise_std: f64,
    /// Whether to append the environment indicator `e`.
    pub indicator: bool,
    /// Previous-action dims (de Haan's copycat case) after the spurious
    /// dims; `None` leaves them out.
    pub copycat: Option<CopycatConfig>,
}

impl Default for SpuriousConfig {
    fn default() -> Self {
        let identity = vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let m1 = vec![2.0, 1.0, 1.0, 1.0, 2.0, 1.0, 1.0, 1.0, 2.0];
        Self {
            source_dims: None,
            num_spurious: 3,
            train_mixing: vec![identity, m1],
            noise_std: DEFAULT_NOISE_STD,
            indicator: true,
            copycat: None,
        }
    }
}

impl SpuriousConfig {
    /// The number of training environments.
    pub fn num_train_envs(&self) -> usize {
        self.train_mixing.len()
    }

    /// The source dims for a task with `obs_dim` true dims.
    pub fn resolved_source_dims(&self, obs_dim: usize) -> Result<Vec<usize>, EnvError> {
        let dims = match &self.source_dims {
            Some(d) => d.clone(),
            None => {
                if obs_dim < 3 {
                    return Err(EnvError::InvalidConfig(format!(
                        "the default source dims are the last three, but the task has only {obs_dim} dims"
                    )));
                }
                (obs_dim - 3..obs_dim).collect()
            }
        };
        if dims.is_empty() {
            return Err(EnvError::InvalidConfig("source_dims must not be empty".into()));
        }
        if let Some(&bad) = dims.iter().find(|&&d| d >= obs_dim) {
            return Err(EnvError::InvalidConfig(format!(
                "source dim {bad} is out of range for a task with {obs_dim} dims"
            )));
        }
        Ok(dims)
    }

    /// Checks the configuration against a task with `obs_dim` true dims.
    ///
    /// `num_spurious` may be 0 only with `copycat` (the previous action is
    /// then the only nuisance besides the indicator); with no spurious dims
    /// there is nothing to mix, and only the number of `train_mixing`
    /// matrices is used (the number of training environments), not their
    /// entries.
    pub fn validate(&self, obs_dim: usize) -> Result<(), EnvError> {
        let d = self.resolved_source_dims(obs_dim)?.len();
        let k = self.num_spurious;
        if let Some(c) = &self.copycat {
            c.validate()?;
        }
        if k == 0 && self.copycat.is_none() {
            return Err(EnvError::InvalidConfig(
                "num_spurious must be at least 1 (0 is allowed only with copycat)".into(),
            ));
        }
        if k > d {
            return Err(EnvError::InvalidConfig(format!(
                "num_spurious ({k}) exceeds the number of source dims ({d}): unseen environments mix with orthonormal columns"
            )));
        }
        // Observations are float32: a value past its range would read inf.
        if !(self.noise_std >= 0.0 && self.noise_std <= F32_MAX) {
            return Err(EnvError::InvalidConfig(format!(
                "noise_std must be finite (as a float32) and non-negative, got {}",
                self.noise_std
            )));
        }
        for (e, m) in self.train_mixing.iter().enumerate().filter(|_| k > 0) {
            if m.len() != d * k {
                return Err(EnvError::InvalidConfig(format!(
                    "train_mixing[{e}] has {} entries, expected len(source_dims) x num_spurious = {d} x {k} = {} \
                     (the default matrices are 3 x 3: other shapes need their own train_mixing)",
                    m.len(),
                    d * k
                )));
            }
            if m.iter().any(|v| !v.is_finite() || v.abs() > F32_MAX) {
                return Err(EnvError::InvalidConfig(format!(
                    "train_mixing[{e}] has a non-finite entry (or one past the float32 range)"
                )));
            }
        }
        Ok(())
    }
}

/// The largest finite float32, as f64.
const F32_MAX: f64 = f32::MAX as f64;

/// FNV-1a, a stable 64-bit hash of the task id (std's hasher is not stable
/// across releases).
fn stable_hash(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The mixing matrix of an unseen environment `e` of task `task_id`:
/// `d x k`, row-major, with orthonormal columns. A fixed function of
/// `(task_id, e, d, k)`: `A ~ U[0,1]^{d x d}` from
/// `SeedSequence(fnv1a64(task_id), spawn_key=(MIXING_STREAM, e))`, the
/// eigenvectors of `(A + A^T)/2 + 3 I` sorted by ascending eigenvalue (as
/// `numpy.linalg.eigh`), each signed so its largest-magnitude entry is
/// positive, the first `k` kept.
pub fn unseen_mixing(task_id: &str, e: u32, d: usize, k: usize) -> Vec<f64> {
    let seq = SeedSequence::with_spawn_key(u128::from(stable_hash(task_id)), &[MIXING_STREAM, u128::from(e)]);
    let mut rng = Pcg64::from_seed_sequence(&seq);
    // A[i][j] drawn in row-major order.
    let mut a = DMatrix::<f64>::zeros(d, d);
    for i in 0..d {
        for j in 0..d {
            a[(i, j)] = rng.random();
        }
    }
    let b = (&a + a.transpose()) * 0.5 + DMatrix::<f64>::identity(d, d) * 3.0;
    let eig = SymmetricEigen::new(b);
    let mut order: Vec<usize> = (0..d).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let mut m = vec![0.0; d * k];
    for (col, &src) in order.iter().take(k).enumerate() {
        let v = eig.eigenvectors.column(src);
        let mut best = 0;
        for r in 1..d {
            if v[r].abs() > v[best].abs() {
                best = r;
            }
        }
        let sign = if v[best] < 0.0 { -1.0 } else { 1.0 };
        for r in 0..d {
            m[r * k + col] = sign * v[r];
        }
    }
    m
}

/// The previous-action dims of one environment, resolved: whether they
/// copy, the fill value and the action space they copy from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CopycatInjection {
    /// Whether the dims of this environment hold the previous action (else
    /// they always read `fill`).
    pub copies: bool,
    /// The value of the dims right after reset and when not copying.
    pub fill: f64,
    /// The task's action space, whose elements the dims hold.
    pub action_space: Space,
}

impl CopycatInjection {
    /// Number of dims: 1 for a `Discrete` space, the action dim for a `Box`.
    pub fn dim(&self) -> usize {
        match &self.action_space {
            Space::Discrete(_) => 1,
            Space::Box(b) => b.dim(),
        }
    }

    /// Bounds of the dims: the action space's (`Discrete`: `[start,
    /// start + n - 1]`), widened to include `fill`.
    pub fn bounds(&self) -> (Vec<f32>, Vec<f32>) {
        let (mut low, mut high) = match &self.action_space {
            Space::Discrete(d) => (vec![d.start as f32], vec![(d.start + d.n - 1) as f32]),
            Space::Box(b) => (b.low.clone(), b.high.clone()),
        };
        let fill = self.fill as f32;
        for (lo, hi) in low.iter_mut().zip(&mut high) {
            *lo = lo.min(fill);
            *hi = hi.max(fill);
        }
        (low, high)
    }

    /// Sets the dims as right after reset: every one `fill`.
    #[inline]
    pub fn clear(&self, prev: &mut [f32]) {
        prev.fill(self.fill as f32);
    }

    /// Sets the dims after a step with `action` (already accepted by the
    /// task): the action index as f32, or the action clipped to the bounds
    /// as the task applies it; `fill` when this environment does not copy.
    #[inline]
    pub fn record(&self, action: Action<'_>, prev: &mut [f32]) {
        if !self.copies {
            return self.clear(prev);
        }
        match (action, &self.action_space) {
            (Action::Discrete(a), Space::Discrete(_)) => prev.fill(a as f32),
            (Action::Continuous(a), Space::Box(b)) => {
                for (((p, &v), &lo), &hi) in prev.iter_mut().zip(a).zip(&b.low).zip(&b.high) {
                    *p = if v < lo {
                        lo
                    } else if v > hi {
                        hi
                    } else {
                        v
                    };
                }
            }
            // Of the wrong kind: the task rejects it, nothing was applied.
            _ => {}
        }
    }
}

/// The injection of one environment: the resolved source dims, mixing
/// matrix, noise, previous-action dims and indicator. Applying it needs only
/// a noise generator (and, with copycat, the previous-action values).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpuriousInjection {
    /// The environment index.
    pub env_index: u32,
    /// Whether `env_index` is a training environment.
    pub is_training: bool,
    /// The source dims of `s`.
    pub source_dims: Vec<usize>,
    /// Number of spurious dims.
    pub num_spurious: usize,
    /// The mixing matrix, row-major `len(source_dims) x num_spurious`.
    pub mixing: Vec<f64>,
    /// Noise std.
    pub noise_std: f64,
    /// Whether the indicator is appended.
    pub indicator: bool,
    /// Dimension of the task's own observation.
    pub base_dim: usize,
    /// The previous-action dims, if any (absent in injections serialized
    /// before they existed).
    #[serde(default)]
    pub copycat: Option<CopycatInjection>,
}

impl SpuriousInjection {
    /// The injection of environment `env_index` for task `task_id` with
    /// `base_dim` true dims. A configuration with `copycat` needs the action
    /// space: use [`SpuriousInjection::with_action_space`].
    pub fn new(task_id: &str, base_dim: usize, env_index: u32, config: &SpuriousConfig) -> Result<Self, EnvError> {
        Self::build(task_id, base_dim, None, env_index, config)
    }

    /// The injection of environment `env_index` for task `task_id` with
    /// `base_dim` true dims and action space `action_space` (which the
    /// copycat dims copy from; unused without copycat).
    pub fn with_action_space(
        task_id: &str,
        base_dim: usize,
        action_space: &Space,
        env_index: u32,
        config: &SpuriousConfig,
    ) -> Result<Self, EnvError> {
        Self::build(task_id, base_dim, Some(action_space), env_index, config)
    }

    fn build(
        task_id: &str,
        base_dim: usize,
        action_space: Option<&Space>,
        env_index: u32,
        config: &SpuriousConfig,
    ) -> Result<Self, EnvError> {
        config.validate(base_dim)?;
        let source_dims = config.resolved_source_dims(base_dim)?;
        let (d, k) = (source_dims.len(), config.num_spurious);
        let is_training = (env_index as usize) < config.train_mixing.len();
        let mixing = if k == 0 {
            Vec::new()
        } else if is_training {
            config.train_mixing[env_index as usize].clone()
        } else {
            unseen_mixing(task_id, env_index, d, k)
        };
        let copycat = match (&config.copycat, action_space) {
            (None, _) => None,
            (Some(c), Some(space)) => {
                if let Space::Discrete(dd) = space
                    && dd.n < 1
                {
                    return Err(EnvError::InvalidConfig(format!(
                        "copycat needs a non-empty action space, got {dd}"
                    )));
                }
                Some(CopycatInjection {
                    copies: c.copies_in(env_index),
                    fill: c.fill,
                    action_space: space.clone(),
                })
            }
            (Some(_), None) => {
                return Err(EnvError::InvalidConfig(
                    "copycat copies the previous action and needs the action space: \
                     build the injection with SpuriousInjection::with_action_space"
                        .into(),
                ));
            }
        };
        Ok(Self {
            env_index,
            is_training,
            source_dims,
            num_spurious: k,
            mixing,
            noise_std: config.noise_std,
            indicator: config.indicator,
            base_dim,
            copycat,
        })
    }

    /// Number of previous-action dims (0 without copycat).
    pub fn copycat_dim(&self) -> usize {
        self.copycat.as_ref().map_or(0, CopycatInjection::dim)
    }

    /// Where the previous-action dims sit in the injected observation
    /// (empty without copycat).
    pub fn copycat_range(&self) -> std::ops::Range<usize> {
        let start = self.base_dim + self.num_spurious;
        start..start + self.copycat_dim()
    }

    /// The previous-action values right after reset (`fill`), one per
    /// previous-action dim: the buffer [`SpuriousInjection::record_action`]
    /// updates and [`SpuriousInjection::inject_with_prev`] reads.
    pub fn initial_prev(&self) -> Vec<f32> {
        let mut prev = vec![0.0; self.copycat_dim()];
        self.clear_prev(&mut prev);
        prev
    }

    /// Sets the previous-action values as right after reset (`fill`).
    #[inline]
    pub fn clear_prev(&self, prev: &mut [f32]) {
        if let Some(c) = &self.copycat {
            c.clear(prev);
        }
    }

    /// Sets the previous-action values after a step with `action` (see
    /// [`CopycatInjection::record`]); nothing without copycat.
    #[inline]
    pub fn record_action(&self, action: Action<'_>, prev: &mut [f32]) {
        if let Some(c) = &self.copycat {
            c.record(action, prev);
        }
    }

    /// Dimension of the injected observation.
    pub fn obs_dim(&self) -> usize {
        self.base_dim + self.num_spurious + self.copycat_dim() + usize::from(self.indicator)
    }

    /// The observation space over a base space.
    pub fn observation_space(&self, base: &BoxSpace) -> BoxSpace {
        let mut low = base.low.clone();
        let mut high = base.high.clone();
        let k = self.num_spurious;
        let slack = NOISE_BOUND_SIGMAS * self.noise_std;
        for j in 0..k {
            let mut b = 0.0f64;
            for (r, &src) in self.source_dims.iter().enumerate() {
                let w = self.mixing[r * k + j];
                if w != 0.0 {
                    let m = f64::from(base.low[src].abs().max(base.high[src].abs()));
                    b += w.abs() * m;
                }
            }
            let b = (b + slack) as f32;
            low.push(-b);
            high.push(b);
        }
        if let Some(c) = &self.copycat {
            let (lo, hi) = c.bounds();
            low.extend(lo);
            high.extend(hi);
        }
        if self.indicator {
            low.push(0.0);
            high.push((self.env_index.max(1)) as f32);
        }
        BoxSpace::new(low, high)
    }

    /// Writes `x = [s, spurious, e]` into `out`, drawing noise from `noise`,
    /// as right after reset: the previous-action dims, if any, read `fill`.
    #[inline]
    pub fn inject(&self, s: &[f32], noise: &mut Pcg64, out: &mut [f32]) {
        self.inject_spurious(s, noise, out);
        let range = self.copycat_range();
        self.clear_prev(&mut out[range]);
        self.write_indicator(out);
    }

    /// Writes `x = [s, spurious, previous action, e]` into `out`, drawing
    /// noise from `noise`; `prev` holds the previous-action values
    /// (`copycat_dim()` of them, see [`SpuriousInjection::record_action`]).
    #[inline]
    pub fn inject_with_prev(&self, s: &[f32], prev: &[f32], noise: &mut Pcg64, out: &mut [f32]) {
        self.inject_spurious(s, noise, out);
        let range = self.copycat_range();
        out[range].copy_from_slice(prev);
        self.write_indicator(out);
    }

    #[inline(always)]
    fn inject_spurious(&self, s: &[f32], noise: &mut Pcg64, out: &mut [f32]) {
        let n = self.base_dim;
        let k = self.num_spurious;
        out[..n].copy_from_slice(&s[..n]);
        for j in 0..k {
            let mut v = 0.0f64;
            for (r, &src) in self.source_dims.iter().enumerate() {
                v += f64::from(s[src]) * self.mixing[r * k + j];
            }
            if self.noise_std > 0.0 {
                v += self.noise_std * noise.standard_normal();
            }
            out[n + j] = v as f32;
        }
    }

    #[inline(always)]
    fn write_indicator(&self, out: &mut [f32]) {
        if self.indicator {
            out[self.copycat_range().end] = self.env_index as f32;
        }
    }

    /// The true-cause mask of the injected observation.
    pub fn true_cause_mask(&self) -> Vec<bool> {
        let mut m = vec![true; self.base_dim];
        m.resize(self.obs_dim(), false);
        m
    }

    /// The noise generator for a reset seed:
    /// `PCG64(SeedSequence(seed, spawn_key=(NOISE_STREAM,)))`.
    pub fn noise_rng(seed: &Seed) -> Pcg64 {
        Pcg64::from_seed_sequence(&SeedSequence::from_seed(seed, &[NOISE_STREAM]))
    }
}

/// Wraps any [`Env`] with the injection of one environment index.
#[derive(Debug, Clone)]
pub struct Spurious<E: Env> {
    inner: E,
    injection: SpuriousInjection,
    noise: Pcg64,
    noise_seeded: bool,
    space: BoxSpace,
    obs: Vec<f32>,
    /// The previous-action values (copycat; empty without).
    prev: Vec<f32>,
}

impl<E: Env> Spurious<E> {
    /// Environment `env_index` of `inner` under `config`.
    pub fn new(inner: E, env_index: u32, config: &SpuriousConfig) -> Result<Self, EnvError> {
        let base = inner.observation_space().clone();
        let injection =
            SpuriousInjection::with_action_space(inner.id(), base.dim(), inner.action_space(), env_index, config)?;
        let space = injection.observation_space(&base);
        Ok(Self {
            obs: vec![0.0; injection.obs_dim()],
            prev: injection.initial_prev(),
            inner,
            injection,
            noise: Pcg64::from_seed(0),
            noise_seeded: false,
            space,
        })
    }

    /// The injection in use (mixing matrix, noise, indicator).
    pub fn injection(&self) -> &SpuriousInjection {
        &self.injection
    }

    /// The wrapped environment.
    pub fn inner(&self) -> &E {
        &self.inner
    }

    /// Mutable access to the wrapped environment.
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.inner
    }

    /// The noise generator.
    pub fn noise_rng(&self) -> &Pcg64 {
        &self.noise
    }

    /// The values of the previous-action dims (copycat): `fill` after reset,
    /// else what the last step's action left there. Empty without copycat.
    pub fn prev_action(&self) -> &[f32] {
        &self.prev
    }
}

impl<E: Env> Env for Spurious<E> {
    fn id(&self) -> &str {
        self.inner.id()
    }
    fn observation_space(&self) -> &BoxSpace {
        &self.space
    }
    fn action_space(&self) -> &Space {
        self.inner.action_space()
    }
    fn reset(&mut self, seed: Option<u64>, options: &ResetOptions) -> Result<(&[f32], Info), EnvError> {
        match seed {
            Some(s) => self.reseed(&Seed::from(s)),
            None if !self.noise_seeded => {
                self.noise = Pcg64::from_os_entropy();
                self.noise_seeded = true;
            }
            None => {}
        }
        let (s, info) = self.inner.reset(None, options)?;
        self.injection.clear_prev(&mut self.prev);
        self.injection
            .inject_with_prev(s, &self.prev, &mut self.noise, &mut self.obs);
        Ok((&self.obs, info))
    }
    fn reseed(&mut self, seed: &Seed) {
        self.noise = SpuriousInjection::noise_rng(seed);
        self.noise_seeded = true;
        self.inner.reseed(seed);
    }
    #[inline]
    fn step(&mut self, action: Action<'_>) -> Result<Step<'_>, EnvError> {
        let st = self.inner.step(action)?;
        self.injection.record_action(action, &mut self.prev);
        self.injection
            .inject_with_prev(st.obs, &self.prev, &mut self.noise, &mut self.obs);
        Ok(Step {
            obs: &self.obs,
            reward: st.reward,
            terminated: st.terminated,
            truncated: st.truncated,
            info: st.info,
        })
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
        self.injection.true_cause_mask()
    }
    fn snapshot(&self) -> serde_json::Value {
        serde_json::json!({
            "inner": self.inner.snapshot(),
            "noise": crate::env::state_value(self.noise.state()),
            "noise_seeded": self.noise_seeded,
            "obs": self.obs,
            "prev": self.prev,
        })
    }
    fn restore(&mut self, v: &serde_json::Value) -> Result<(), EnvError> {
        let inner = crate::env::sub_snapshot(v, "inner")?;
        let noise: crate::seeding::Pcg64State = crate::env::field(v, "noise")?;
        let noise_seeded = crate::env::field(v, "noise_seeded")?;
        let obs: Vec<f32> = crate::env::field(v, "obs")?;
        if obs.len() != self.obs.len() {
            return Err(EnvError::InvalidConfig(format!(
                "snapshot observation has {} dims, expected {}",
                obs.len(),
                self.obs.len()
            )));
        }
        // Absent in snapshots taken before copycat existed: `fill`.
        let prev: Vec<f32> = match v.get("prev") {
            Some(_) => crate::env::field(v, "prev")?,
            None => self.injection.initial_prev(),
        };
        if prev.len() != self.prev.len() {
            return Err(EnvError::InvalidConfig(format!(
                "snapshot has {} previous-action dims, expected {}",
                prev.len(),
                self.prev.len()
            )));
        }
        self.inner.restore(inner)?;
        self.noise.set_state(noise);
        self.noise_seeded = noise_seeded;
        self.obs = obs;
        self.prev = prev;
        Ok(())
    }
}
