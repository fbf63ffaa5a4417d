//! Identifiability of learned latents: the mean correlation coefficient
//! (MCC) between latents and known true factors, the standard measure of
//! the iVAE literature. Every true factor is paired with a distinct latent
//! so that the sum of absolute Pearson correlations is largest (a linear
//! assignment, solved exactly), and MCC is the mean over the pairs.

use serde::{Deserialize, Serialize};

/// The assignment behind an MCC.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mcc {
    /// Mean absolute correlation over the assigned pairs.
    pub mcc: f64,
    /// For every true factor, the latent assigned to it.
    pub assignment: Vec<usize>,
    /// For every true factor, the absolute correlation with its latent.
    pub correlations: Vec<f64>,
}

/// Pearson correlation of two columns (0 when either is constant).
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    if n < 2 {
        return 0.0;
    }
    let (ma, mb) = (
        a[..n].iter().sum::<f64>() / n as f64,
        b[..n].iter().sum::<f64>() / n as f64,
    );
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a[..n].iter().zip(&b[..n]) {
        let (dx, dy) = (x - ma, y - mb);
        sab += dx * dy;
        saa += dx * dx;
        sbb += dy * dy;
    }
    if saa <= 0.0 || sbb <= 0.0 {
        0.0
    } else {
        sab / (saa * sbb).sqrt()
    }
}

/// The MCC between the columns of `latents` (row-major `n x k`) and of
/// `truth` (row-major `n x t`, `t <= k`). Returns `None` when the shapes
/// do not fit.
pub fn mcc(latents: &[f64], k: usize, truth: &[f64], t: usize) -> Option<Mcc> {
    if k == 0 || t == 0 || t > k || !latents.len().is_multiple_of(k) {
        return None;
    }
    let n = latents.len() / k;
    if truth.len() != n * t {
        return None;
    }
    let column = |m: &[f64], w: usize, j: usize| -> Vec<f64> { (0..n).map(|i| m[i * w + j]).collect() };
    let lat: Vec<Vec<f64>> = (0..k).map(|j| column(latents, k, j)).collect();
    let mut corr = vec![0.0; t * k];
    for i in 0..t {
        let col = column(truth, t, i);
        for (j, l) in lat.iter().enumerate() {
            corr[i * k + j] = pearson(&col, l).abs();
        }
    }
    let cost: Vec<f64> = corr.iter().map(|c| -c).collect();
    let assignment = assign(&cost, t, k);
    let correlations: Vec<f64> = assignment.iter().enumerate().map(|(i, &j)| corr[i * k + j]).collect();
    Some(Mcc {
        mcc: correlations.iter().sum::<f64>() / t as f64,
        assignment,
        correlations,
    })
}

/// The minimum-cost assignment of each of `rows` rows to a distinct
/// column of the row-major `rows x cols` matrix `cost` (`rows <= cols`):
/// the Hungarian method with potentials, O(rows^2 cols).
pub fn assign(cost: &[f64], rows: usize, cols: usize) -> Vec<usize> {
    assert!(rows <= cols && cost.len() == rows * cols, "assign needs rows <= cols");
    // 1-based with a sentinel column 0, as the potentials method is usually
    // stated: u, v potentials, owner[j] the row matched to column j.
    let mut u = vec![0.0; rows + 1];
    let mut v = vec![0.0; cols + 1];
    let mut owner = vec![0usize; cols + 1];
    let mut way = vec![0usize; cols + 1];
    for r in 1..=rows {
        owner[0] = r;
        let mut j0 = 0;
        let mut min_to = vec![f64::INFINITY; cols + 1];
        let mut used = vec![false; cols + 1];
        loop {
            used[j0] = true;
            let i0 = owner[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0;
            for j in 1..=cols {
                if !used[j] {
                    let reduced = cost[(i0 - 1) * cols + (j - 1)] - u[i0] - v[j];
                    if reduced < min_to[j] {
                        min_to[j] = reduced;
                        way[j] = j0;
                    }
                    if min_to[j] < delta {
                        delta = min_to[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=cols {
                if used[j] {
                    u[owner[j]] += delta;
                    v[j] -= delta;
                } else {
                    min_to[j] -= delta;
                }
            }
            j0 = j1;
            if owner[j0] == 0 {
                break;
            }
        }
        // Flip the augmenting path.
        loop {
            let j1 = way[j0];
            owner[j0] = owner[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![0; rows];
    for j in 1..=cols {
        if owner[j] != 0 {
            out[owner[j] - 1] = j - 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use ibc_envs::Pcg64;

    /// Every injective map of rows to columns, by brute force.
    fn brute_force(cost: &[f64], rows: usize, cols: usize) -> f64 {
        fn go(r: usize, rows: usize, cols: usize, cost: &[f64], used: &mut Vec<bool>) -> f64 {
            if r == rows {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for c in 0..cols {
                if !used[c] {
                    used[c] = true;
                    best = best.min(cost[r * cols + c] + go(r + 1, rows, cols, cost, used));
                    used[c] = false;
                }
            }
            best
        }
        go(0, rows, cols, cost, &mut vec![false; cols])
    }

    #[test]
    fn assignment_is_optimal() {
        let mut rng = Pcg64::from_seed(11);
        for trial in 0..200 {
            let rows = 1 + trial % 5;
            let cols = rows + trial % 3;
            let cost: Vec<f64> = (0..rows * cols).map(|_| rng.uniform(-1.0, 1.0)).collect();
            let a = assign(&cost, rows, cols);
            let mut seen = a.clone();
            seen.sort_unstable();
            seen.dedup();
            assert_eq!(seen.len(), rows, "columns must be distinct: {a:?}");
            let total: f64 = a.iter().enumerate().map(|(r, &c)| cost[r * cols + c]).sum();
            assert!((total - brute_force(&cost, rows, cols)).abs() < 1e-12);
        }
    }

    #[test]
    fn mcc_finds_permuted_and_scaled_factors() {
        let mut rng = Pcg64::from_seed(5);
        let n = 2000;
        let truth: Vec<f64> = (0..n * 2).map(|_| rng.standard_normal()).collect();
        // Latents: factor 1 scaled and negated, noise, factor 0 plus a little noise.
        let mut latents = Vec::with_capacity(n * 3);
        for i in 0..n {
            latents.push(-3.0 * truth[i * 2 + 1]);
            latents.push(rng.standard_normal());
            latents.push(truth[i * 2] + 0.1 * rng.standard_normal());
        }
        let m = mcc(&latents, 3, &truth, 2).unwrap();
        assert_eq!(m.assignment, vec![2, 0]);
        assert!((m.correlations[1] - 1.0).abs() < 1e-12);
        assert!(m.correlations[0] > 0.99 && m.correlations[0] < 1.0);
        assert!(m.mcc > 0.99);
        assert!(mcc(&latents, 3, &truth, 4).is_none());
    }
}
