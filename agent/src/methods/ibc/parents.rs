//! IBC phase 2: which latents are the parents of the action, PA(A).
//!
//! With latents `z` (the phase-1 encoder's means on the training data) and
//! the expert's action `a`, every pair `(z_i, z_j)` is tested twice with
//! FCIT ([`crate::stats::fcit`]): unconditionally, `z_i _||_ z_j`, and given the
//! action, `z_i _||_ z_j | a`. Two causes of `a` are independent but become
//! dependent once their common effect is known (a collider, `z_i -> a <-
//! z_j`), so a pair whose dependence *appears* after conditioning marks both
//! latents as parents:
//!
//! - **Sidak rule** (default): a pair is a collider when the unconditional
//!   test does not reject independence and the conditional test does, both
//!   at `alpha_sidak = 1 - (1 - alpha)^(1/m)` with `m` the number of tests
//!   run (two per pair); PA(A) is the union of the colliders' latents.
//! - **Count rule** (the paper's alternative): the same per-pair decision at
//!   the uncorrected `alpha`; a latent is kept when it is in at least
//!   `threshold` collider pairs (the paper used 2).
//!
//! The report carries every p-value, so either rule can be re-applied
//! without testing again.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::stats::fcit::{self, FcitConfig, FcitError, Matrix};

/// How the tests become a decision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "rule", rename_all = "snake_case", deny_unknown_fields)]
pub enum ParentRule {
    /// Colliders at the Sidak-corrected level; PA(A) is their union.
    Sidak {
        /// Family-wise level.
        alpha: f64,
    },
    /// Colliders at the uncorrected level; a latent is kept when it is in
    /// at least `threshold` of them.
    Count {
        /// Per-test level.
        alpha: f64,
        /// Minimum number of collider pairs.
        threshold: usize,
    },
}

impl Default for ParentRule {
    fn default() -> Self {
        ParentRule::Sidak { alpha: 0.05 }
    }
}

/// Everything phase 2 needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ParentConfig {
    /// The decision rule.
    pub rule: ParentRule,
    /// FCIT's settings (its seed fixes every p-value).
    pub fcit: FcitConfig,
}

/// The two tests of one pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairTest {
    /// The first latent.
    pub i: usize,
    /// The second latent.
    pub j: usize,
    /// p-value of `z_i _||_ z_j`.
    pub p_unconditional: f64,
    /// p-value of `z_i _||_ z_j | a`.
    pub p_conditional: f64,
    /// Whether the pair counts as a collider under the rule.
    pub collider: bool,
}

/// The outcome of phase 2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParentReport {
    /// The rule applied.
    pub rule: ParentRule,
    /// The per-test level the decisions used.
    pub level: f64,
    /// Number of tests run.
    pub tests: usize,
    /// Every pair.
    pub pairs: Vec<PairTest>,
    /// Collider pairs per latent.
    pub counts: Vec<usize>,
    /// PA(A): the kept latents, in increasing order.
    pub parents: Vec<usize>,
}

/// Errors of phase 2.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ParentError {
    /// The inputs do not line up or are too small.
    #[error("invalid phase-2 input: {0}")]
    Input(String),
    /// A rule parameter is out of range.
    #[error("invalid phase-2 rule: {0}")]
    Rule(String),
    /// A test failed.
    #[error(transparent)]
    Fcit(#[from] FcitError),
}

/// The Sidak-corrected per-test level for `m` tests at family-wise `alpha`.
pub fn sidak(alpha: f64, m: usize) -> f64 {
    1.0 - (1.0 - alpha).powf(1.0 / m.max(1) as f64)
}

/// Tests every pair of the `d` columns of `latents` (row-major `n x d`)
/// with and without conditioning on `actions`, and applies the rule.
pub fn discover(
    latents: &[f64],
    d: usize,
    actions: &[i64],
    config: &ParentConfig,
) -> Result<ParentReport, ParentError> {
    let n = actions.len();
    if d < 2 {
        return Err(ParentError::Input(format!("need at least two latents, got {d}")));
    }
    if latents.len() != n * d {
        return Err(ParentError::Input(format!(
            "{} latent values for {n} actions and {d} latents",
            latents.len()
        )));
    }
    let alpha = match config.rule {
        ParentRule::Sidak { alpha } | ParentRule::Count { alpha, .. } => alpha,
    };
    if !(alpha > 0.0 && alpha < 1.0) {
        return Err(ParentError::Rule(format!("alpha must be in (0, 1), got {alpha}")));
    }
    let columns: Vec<Vec<f64>> = (0..d).map(|c| (0..n).map(|r| latents[r * d + c]).collect()).collect();
    let a: Vec<f64> = actions.iter().map(|&x| x as f64).collect();
    let pairs: Vec<(usize, usize)> = (0..d).flat_map(|i| (i + 1..d).map(move |j| (i, j))).collect();
    let tests = 2 * pairs.len();
    let level = match config.rule {
        ParentRule::Sidak { alpha } => sidak(alpha, tests),
        ParentRule::Count { alpha, .. } => alpha,
    };
    let results: Vec<PairTest> = pairs
        .par_iter()
        .map(|&(i, j)| -> Result<PairTest, FcitError> {
            let (x, y) = (Matrix::column(&columns[i]), Matrix::column(&columns[j]));
            let p_unconditional = fcit::test(x, y, None, &config.fcit)?;
            let p_conditional = fcit::test(x, y, Some(Matrix::column(&a)), &config.fcit)?;
            Ok(PairTest {
                i,
                j,
                p_unconditional,
                p_conditional,
                collider: p_unconditional > level && p_conditional <= level,
            })
        })
        .collect::<Result<_, _>>()?;
    let mut counts = vec![0; d];
    for p in results.iter().filter(|p| p.collider) {
        counts[p.i] += 1;
        counts[p.j] += 1;
    }
    let parents = match config.rule {
        ParentRule::Sidak { .. } => (0..d).filter(|&k| counts[k] > 0).collect(),
        ParentRule::Count { threshold, .. } => (0..d).filter(|&k| counts[k] >= threshold.max(1)).collect(),
    };
    Ok(ParentReport {
        rule: config.rule.clone(),
        level,
        tests,
        pairs: results,
        counts,
        parents,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ibc_envs::Pcg64;

    #[test]
    fn sidak_level() {
        assert!((sidak(0.05, 1) - 0.05).abs() < 1e-15);
        let l = sidak(0.05, 12);
        assert!((1.0 - (1.0 - l).powi(12) - 0.05).abs() < 1e-12);
        // Slightly above Bonferroni (0.05 / 12 = 0.004167): 0.004265.
        assert!(l > 0.05 / 12.0 && l < 0.05 / 12.0 * 1.03, "{l}");
    }

    #[test]
    fn recovers_the_two_causes_of_the_action() {
        // z0, z1 independent causes; a = [z0 + z1 > 0]; z2 = a + noise (a
        // child); z3 independent noise. Only (z0, z1) is a collider.
        let n = 1000;
        let mut rng = Pcg64::from_seed(7);
        let mut z = Vec::with_capacity(4 * n);
        let mut a = Vec::with_capacity(n);
        for _ in 0..n {
            let (z0, z1) = (rng.standard_normal(), rng.standard_normal());
            let act = i64::from(z0 + z1 > 0.0);
            let z2 = act as f64 + 0.3 * rng.standard_normal();
            let z3 = rng.standard_normal();
            z.extend_from_slice(&[z0, z1, z2, z3]);
            a.push(act);
        }
        let report = discover(&z, 4, &a, &ParentConfig::default()).unwrap();
        assert_eq!(report.tests, 12);
        assert_eq!(report.pairs.len(), 6);
        assert_eq!(report.parents, vec![0, 1], "{report:#?}");
        // The count rule at T = 1 agrees here; T = 2 keeps nothing (each
        // cause is in one collider pair only).
        let count = |threshold| ParentConfig {
            rule: ParentRule::Count { alpha: 0.05, threshold },
            ..ParentConfig::default()
        };
        assert_eq!(discover(&z, 4, &a, &count(1)).unwrap().parents, vec![0, 1]);
        assert!(discover(&z, 4, &a, &count(2)).unwrap().parents.is_empty());
    }

    #[test]
    fn bad_inputs_are_rejected() {
        let cfg = ParentConfig::default();
        assert!(matches!(
            discover(&[0.0; 3], 1, &[0, 1, 0], &cfg),
            Err(ParentError::Input(_))
        ));
        assert!(matches!(
            discover(&[0.0; 5], 2, &[0, 1, 0], &cfg),
            Err(ParentError::Input(_))
        ));
        let bad = ParentConfig {
            rule: ParentRule::Sidak { alpha: 1.5 },
            ..ParentConfig::default()
        };
        assert!(matches!(
            discover(&[0.0; 6], 2, &[0, 1, 0], &bad),
            Err(ParentError::Rule(_))
        ));
    }
}
