//! The entangled observation mode: one fixed orthogonal matrix `A` mixes
//! every dim of the observation but the indicator, `x' = [A x[:-1], e]`, so
//! no single coordinate is the true state.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use super::injection::stable_hash;
use crate::seeding::{Pcg64, SeedSequence};

/// Spawn key of the seed sequence of entangling matrices ("ENT" in ASCII).
pub const ENTANGLE_STREAM: u128 = 0x45_4e54;

/// The entangling matrix of task `task_id` with seed `seed` over `n` dims:
/// `n x n`, row-major, orthogonal. A fixed function of
/// `(task_id, seed, n)`, the same in every environment: `G` with i.i.d.
/// standard normal entries drawn in row-major order from
/// `PCG64(SeedSequence(seed, spawn_key=(ENTANGLE_STREAM, fnv1a64(task_id))))`,
/// its QR decomposition `G = QR`, and `A = Q diag(sign(diag(R)))` (the sign
/// fix makes the decomposition unique and `A` Haar-distributed over the
/// orthogonal group).
///
/// Orthogonal, so `A` is invertible with `A^-1 = A^T`, has condition number
/// 1 and keeps the Euclidean norm of the observation: the mixing hides
/// which coordinate is which without changing the scale or losing
/// precision.
pub fn entangle_matrix(task_id: &str, seed: u64, n: usize) -> Vec<f64> {
    if n == 0 {
        return Vec::new();
    }
    let seq = SeedSequence::with_spawn_key(u128::from(seed), &[ENTANGLE_STREAM, u128::from(stable_hash(task_id))]);
    let mut rng = Pcg64::from_seed_sequence(&seq);
    let mut g = DMatrix::<f64>::zeros(n, n);
    for i in 0..n {
        for j in 0..n {
            g[(i, j)] = rng.standard_normal();
        }
    }
    let qr = g.qr();
    let (q, r) = (qr.q(), qr.r());
    let mut a = vec![0.0; n * n];
    for j in 0..n {
        let sign = if r[(j, j)] < 0.0 { -1.0 } else { 1.0 };
        for i in 0..n {
            a[i * n + j] = sign * q[(i, j)];
        }
    }
    a
}

/// The entangling of one configuration, resolved: the seed and the matrix
/// over the first `dim` dims of the observation (all but the indicator).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EntangleInjection {
    /// The seed the matrix was drawn with.
    pub seed: u64,
    /// Number of dims mixed: the true, spurious and copycat dims.
    pub dim: usize,
    /// The orthogonal matrix `A`, row-major `dim x dim` ([`entangle_matrix`]).
    pub matrix: Vec<f64>,
}

impl EntangleInjection {
    /// The entangling of task `task_id` over `dim` dims with `seed`.
    pub fn new(task_id: &str, seed: u64, dim: usize) -> Self {
        Self {
            seed,
            dim,
            matrix: entangle_matrix(task_id, seed, dim),
        }
    }

    /// Writes `out[..dim] = A raw[..dim]` (in f64, rounded to f32 once).
    #[inline]
    pub fn mix(&self, raw: &[f32], out: &mut [f32]) {
        let n = self.dim;
        for (row, o) in self.matrix.chunks_exact(n).zip(&mut out[..n]) {
            let mut v = 0.0f64;
            for (&a, &x) in row.iter().zip(&raw[..n]) {
                v += a * f64::from(x);
            }
            *o = v as f32;
        }
    }

    /// Writes `out[..dim] = A^T mixed[..dim] = A^-1 mixed[..dim]`: the
    /// un-entangled observation back (up to float32 rounding).
    pub fn unmix(&self, mixed: &[f32], out: &mut [f32]) {
        let n = self.dim;
        for (j, o) in out[..n].iter_mut().enumerate() {
            let mut v = 0.0f64;
            for (i, &x) in mixed[..n].iter().enumerate() {
                v += self.matrix[i * n + j] * f64::from(x);
            }
            *o = v as f32;
        }
    }

    /// The tight box of `A x` over `x` in the box `[low, high]` (the first
    /// `dim` entries are read and written): per row `i`,
    /// `sum_j min(A_ij low_j, A_ij high_j)` to `sum_j max(..)` (for
    /// symmetric bounds `±sum_j |A_ij| max(|low_j|, |high_j|)`). An infinite
    /// bound `j` with `A_ij != 0` makes row `i`'s bound infinite, as does a
    /// sum past the float32 range; finite bounds are rounded outward to
    /// float32, so every mixed observation of a raw one in the box is in
    /// the mixed box.
    pub fn mix_bounds(&self, low: &mut [f32], high: &mut [f32]) {
        let n = self.dim;
        let (lo_in, hi_in): (Vec<f64>, Vec<f64>) = (0..n).map(|j| (f64::from(low[j]), f64::from(high[j]))).unzip();
        for (i, row) in self.matrix.chunks_exact(n).enumerate() {
            let (mut lo, mut hi) = (0.0f64, 0.0f64);
            for (j, &a) in row.iter().enumerate() {
                if a == 0.0 {
                    continue;
                }
                let (p, q) = (a * lo_in[j], a * hi_in[j]);
                lo += p.min(q);
                hi += p.max(q);
            }
            // The f64 sums of the observation and of the bound may differ
            // by a few f64 ulps: widen by far more than that, then round
            // outward to float32.
            let lo = lo - lo.abs() * 1e-12;
            let hi = hi + hi.abs() * 1e-12;
            low[i] = round_down(lo);
            high[i] = round_up(hi);
        }
    }
}

/// The largest float32 at most `v`.
fn round_down(v: f64) -> f32 {
    let r = v as f32;
    if f64::from(r) > v { r.next_down() } else { r }
}

/// The smallest float32 at least `v`.
fn round_up(v: f64) -> f32 {
    let r = v as f32;
    if f64::from(r) < v { r.next_up() } else { r }
}
