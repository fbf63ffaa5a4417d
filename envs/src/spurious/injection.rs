//! The injection of one environment: the mixing matrix (a training one or
//! the fixed random one of an unseen environment), the noise, the
//! previous-action dims and the indicator, and how they are written into
//! the observation.

use nalgebra::{DMatrix, SymmetricEigen};
use serde::{Deserialize, Serialize};

use super::{CopycatInjection, EntangleInjection, SpuriousConfig};
use crate::env::Action;
use crate::error::EnvError;
use crate::seeding::{Pcg64, Seed, SeedSequence};
use crate::spaces::{BoxSpace, Space};

/// Spawn key of the noise generator's seed sequence ("IBC" in ASCII).
pub const NOISE_STREAM: u128 = 0x49_4243;

/// Spawn key of the seed sequence of unseen-environment matrices.
pub const MIXING_STREAM: u128 = 0x4d_4958;

/// Half-width of the noise allowance in the observation bounds, in noise
/// standard deviations. A 10-sigma draw has probability about 1.5e-23.
const NOISE_BOUND_SIGMAS: f64 = 10.0;

/// Observations of at most this many dims are entangled through a stack
/// buffer by [`SpuriousInjection::inject`] and
/// [`SpuriousInjection::inject_with_prev`] (longer ones allocate one).
const STACK_SCRATCH: usize = 64;

/// Runs `f` on a scratch buffer of `n` floats, on the stack when it fits.
#[inline(always)]
fn with_scratch(n: usize, f: impl FnOnce(&mut [f32])) {
    if n <= STACK_SCRATCH {
        let mut buf = [0.0f32; STACK_SCRATCH];
        f(&mut buf[..n]);
    } else {
        f(&mut vec![0.0; n]);
    }
}

/// FNV-1a, a stable 64-bit hash of the task id (std's hasher is not stable
/// across releases).
pub(super) fn stable_hash(s: &str) -> u64 {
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
    /// The entangling matrix, if entangled (left out of the serialization
    /// when `None`, so injections without it serialize as before).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub entangle: Option<EntangleInjection>,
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
        let mut injection = Self {
            env_index,
            is_training,
            source_dims,
            num_spurious: k,
            mixing,
            noise_std: config.noise_std,
            indicator: config.indicator,
            base_dim,
            copycat,
            entangle: None,
        };
        if let Some(c) = config.entangle {
            let dim = injection.obs_dim() - usize::from(injection.indicator);
            injection.entangle = Some(EntangleInjection::new(task_id, c.seed, dim));
        }
        Ok(injection)
    }

    /// The entangling matrix `A`, row-major `n x n` over the first
    /// `n = obs_dim() - indicator` dims, or `None` when not entangled.
    pub fn entangle_matrix(&self) -> Option<&[f64]> {
        self.entangle.as_ref().map(|e| e.matrix.as_slice())
    }

    /// The length of the scratch buffer
    /// [`SpuriousInjection::inject_with_prev_into`] needs: `obs_dim()` when
    /// entangled, else 0.
    pub fn scratch_len(&self) -> usize {
        if self.entangle.is_some() { self.obs_dim() } else { 0 }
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
        if let Some(ent) = &self.entangle {
            ent.mix_bounds(&mut low, &mut high);
        }
        BoxSpace::new(low, high)
    }

    /// Writes `x = [s, spurious, e]` into `out`, drawing noise from `noise`,
    /// as right after reset: the previous-action dims, if any, read `fill`.
    /// Entangled, `out` gets `[A x[:-1], e]` (see
    /// [`SpuriousInjection::inject_with_prev`]).
    #[inline]
    pub fn inject(&self, s: &[f32], noise: &mut Pcg64, out: &mut [f32]) {
        match &self.entangle {
            None => self.write_raw(s, None, noise, out),
            Some(ent) => with_scratch(self.obs_dim(), |raw| {
                self.write_raw(s, None, noise, raw);
                self.write_mixed(ent, raw, out);
            }),
        }
    }

    /// Writes `x = [s, spurious, previous action, e]` into `out`, drawing
    /// noise from `noise`; `prev` holds the previous-action values
    /// (`copycat_dim()` of them, see [`SpuriousInjection::record_action`]).
    /// Entangled, `out` gets `x' = [A x[:-1], e]` (`[A x]` without the
    /// indicator), through a stack buffer for observations of up to 64
    /// dims; an env that owns a scratch buffer calls
    /// [`SpuriousInjection::inject_with_prev_into`].
    #[inline]
    pub fn inject_with_prev(&self, s: &[f32], prev: &[f32], noise: &mut Pcg64, out: &mut [f32]) {
        match &self.entangle {
            None => self.write_raw(s, Some(prev), noise, out),
            Some(ent) => with_scratch(self.obs_dim(), |raw| {
                self.write_raw(s, Some(prev), noise, raw);
                self.write_mixed(ent, raw, out);
            }),
        }
    }

    /// [`SpuriousInjection::inject_with_prev`] with the un-entangled
    /// observation written into `scratch` (of
    /// [`SpuriousInjection::scratch_len`] floats, which then holds it; unused
    /// when not entangled), so stepping allocates nothing whatever the
    /// dimension.
    #[inline]
    pub fn inject_with_prev_into(
        &self,
        s: &[f32],
        prev: &[f32],
        noise: &mut Pcg64,
        scratch: &mut [f32],
        out: &mut [f32],
    ) {
        match &self.entangle {
            None => self.write_raw(s, Some(prev), noise, out),
            Some(ent) => {
                self.write_raw(s, Some(prev), noise, scratch);
                self.write_mixed(ent, scratch, out);
            }
        }
    }

    /// Writes the un-entangled observation into `out`: the previous-action
    /// dims read `prev`, or `fill` for `None`.
    #[inline(always)]
    fn write_raw(&self, s: &[f32], prev: Option<&[f32]>, noise: &mut Pcg64, out: &mut [f32]) {
        self.inject_spurious(s, noise, out);
        let range = self.copycat_range();
        match prev {
            Some(p) => out[range].copy_from_slice(p),
            None => self.clear_prev(&mut out[range]),
        }
        self.write_indicator(out);
    }

    /// `out = [A raw[:-1], raw[-1]]` (the indicator unmixed).
    #[inline(always)]
    fn write_mixed(&self, ent: &EntangleInjection, raw: &[f32], out: &mut [f32]) {
        ent.mix(raw, out);
        if self.indicator {
            out[ent.dim] = raw[ent.dim];
        }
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

    /// The true-cause mask of the injected observation: true for the dims
    /// of `s`, false for the injected ones.
    ///
    /// Undefined when entangled (every dim but the indicator mixes the true
    /// state with the nuisances, and no dim is a cause by itself): all
    /// false then. Check [`SpuriousInjection::entangle`] before scoring a
    /// choice of parents against it.
    pub fn true_cause_mask(&self) -> Vec<bool> {
        if self.entangle.is_some() {
            return vec![false; self.obs_dim()];
        }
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
