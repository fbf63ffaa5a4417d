//! FCIT, the fast (conditional) independence test of Chalupka, Perona and
//! Eberhardt (2018), as the Python package `fcit` 1.2.0 implements it.
//!
//! The test asks whether `x` helps predict `y` (given `z`). With `n_test =
//! floor(n * prop_test)`:
//!
//! 1. if only `x` is discrete, or `x` has fewer columns than `y`, `x` and `y`
//!    swap roles (the package predicts the smaller or the discrete-free
//!    variable); the target `y` alone is standardized (mean 0, population
//!    standard deviation 1 per column; `x` and `z` are left as they are);
//! 2. the *full* model regresses `y` on `(x, z)` with a CART regression tree
//!    whose `min_samples_split` is chosen from [`FcitConfig::cv_grid`] by the
//!    mean R² over 3 shuffle splits (test size `ceil(n * prop_test)`), as the
//!    package's `GridSearchCV` does (the first best grid entry wins);
//! 3. the *reduced* model drops `x` when `z` is given (a tree on `z` alone)
//!    and, for the unconditional test, regresses `y` on `x` with its rows
//!    permuted afresh for every split. It uses the full model's
//!    `min_samples_split`: the package also cross-validates the reduced model
//!    but never uses the result (its `datadict['clf']` keeps the full model's
//!    tree), so that search is skipped here;
//! 4. both models are fitted on the same `num_perm` random train/test splits
//!    (the first `n_test` rows of a permutation are the test set), giving
//!    paired test MSEs `mse_full[i]`, `mse_reduced[i]`;
//! 5. the p-value is one-sided for a one-sample t-test of the ratios
//!    `mse_reduced[i] / mse_full[i]` against 1: `P(T > t)` for Student's t
//!    with `num_perm - 1` degrees of freedom.
//!
//! The trees follow scikit-learn's `DecisionTreeRegressor` (see the `tree`
//! module's notes): features are compared as `f32` as scikit-learn does,
//! targets are `f64`.
//!
//! Degenerate ratios, where scipy would return NaN: `0 / 0` counts as 1 (both
//! models perfect); a positive MSE over a zero one makes the p-value 0; if
//! every ratio is the same, the p-value is 0 above 1, 1 below 1 and 1 at
//! exactly 1 (no evidence of dependence).
//!
//! Randomness: every draw comes from SplitMix64 streams keyed by
//! [`FcitConfig::seed`] ([`Draws::generate`]), so one seed gives the same
//! p-value on any platform and any number of threads. The fits run in
//! parallel on rayon's current pool. [`test_with_draws`] replays the draws of
//! another run, for instance those the Python package made (the parity tests
//! record them).
//!
//! Speed: the cross-validation grows one tree per split with
//! `min_samples_split = 2` and reads every grid value's predictions off it
//! (a tree grown with a larger value is that tree cut at its first node with
//! fewer samples), and every fit reuses one presorting of each column.
//!
//! ```
//! use ibc_agent::stats::fcit::{self, FcitConfig, Matrix};
//!
//! let n = 500;
//! let x: Vec<f64> = (0..n).map(|i| ((i * 7919) % 1000) as f64 / 1000.0).collect();
//! let y: Vec<f64> = x.iter().map(|v| 2.0 * v).collect();
//! let p = fcit::test(
//!     Matrix::column(&x),
//!     Matrix::column(&y),
//!     None,
//!     &FcitConfig::default(),
//! )
//! .unwrap();
//! assert!(p < 0.05);
//! ```

mod rng;
pub(crate) mod tree;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};
use thiserror::Error;

use rng::SplitMix64;
use tree::{Column, Tree};

/// The package's `cv_grid`: `[2, 8, 64, 512, 0.01, 0.2, 0.4]`.
pub const DEFAULT_CV_GRID: [MinSamplesSplit; 7] = [
    MinSamplesSplit::Count(2),
    MinSamplesSplit::Count(8),
    MinSamplesSplit::Count(64),
    MinSamplesSplit::Count(512),
    MinSamplesSplit::Fraction(0.01),
    MinSamplesSplit::Fraction(0.2),
    MinSamplesSplit::Fraction(0.4),
];

/// Number of shuffle splits the package's cross-validation uses.
pub const CV_SPLITS: usize = 3;

/// A borrowed row-major matrix of `f64`: row `r`, column `c` is
/// `data[r * cols + c]`.
#[derive(Clone, Copy, Debug)]
pub struct Matrix<'a> {
    data: &'a [f64],
    rows: usize,
    cols: usize,
}

impl<'a> Matrix<'a> {
    /// A `rows x cols` view of `data`; fails unless `data.len() == rows * cols`.
    pub fn new(data: &'a [f64], rows: usize, cols: usize) -> Result<Self, FcitError> {
        if rows.checked_mul(cols) != Some(data.len()) {
            return Err(FcitError::Shape {
                len: data.len(),
                rows,
                cols,
            });
        }
        Ok(Self { data, rows, cols })
    }

    /// One column: `data.len() x 1`.
    pub fn column(data: &'a [f64]) -> Self {
        Self {
            data,
            rows: data.len(),
            cols: 1,
        }
    }

    /// Number of rows (samples).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns (dimensions).
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Element `(r, c)`.
    pub fn get(&self, r: usize, c: usize) -> f64 {
        self.data[r * self.cols + c]
    }
}

/// A `min_samples_split` candidate, in scikit-learn's two forms. In JSON an
/// integer is a count and a number with a fraction part or exponent a
/// fraction, as in Python.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum MinSamplesSplit {
    /// At least this many samples (>= 2) to split a node.
    Count(usize),
    /// At least `ceil(fraction * n_train)` samples (fraction in (0, 1]), where
    /// `n_train` is the size of the training set the tree is fitted on.
    Fraction(f64),
}

impl MinSamplesSplit {
    /// The absolute count for a fit on `n_train` samples (never below 2), as
    /// scikit-learn resolves it.
    pub fn resolve(self, n_train: usize) -> usize {
        match self {
            Self::Count(c) => c.max(2),
            // A fraction in (0, 1] of a usize fits a usize.
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            Self::Fraction(f) => ((f * n_train as f64).ceil() as usize).max(2),
        }
    }

    fn validate(self) -> Result<(), FcitError> {
        match self {
            Self::Count(c) if c < 2 => Err(FcitError::Config(format!(
                "cv_grid: a count min_samples_split must be >= 2, got {c}"
            ))),
            Self::Fraction(f) if !(f > 0.0 && f <= 1.0) => Err(FcitError::Config(format!(
                "cv_grid: a fractional min_samples_split must be in (0, 1], got {f}"
            ))),
            _ => Ok(()),
        }
    }
}

/// FCIT's settings; the defaults are the package's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FcitConfig {
    /// Number of train/test splits (the package's `num_perm`, default 8;
    /// at least 2 for the t-test).
    pub num_perm: usize,
    /// Fraction of samples in each test set (`prop_test`, default 0.1).
    pub prop_test: f64,
    /// `min_samples_split` candidates ([`DEFAULT_CV_GRID`]). Empty means 2
    /// and one candidate means that one, both without cross-validation, as in
    /// the package.
    pub cv_grid: Vec<MinSamplesSplit>,
    /// Whether `x`, `y` are discrete (the package's `discrete`): it only
    /// decides which of the two is predicted (see the module docs).
    pub discrete: [bool; 2],
    /// Seed of every random draw.
    pub seed: u64,
}

impl Default for FcitConfig {
    fn default() -> Self {
        Self {
            num_perm: 8,
            prop_test: 0.1,
            cv_grid: DEFAULT_CV_GRID.to_vec(),
            discrete: [false, false],
            seed: 0,
        }
    }
}

impl FcitConfig {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), FcitError> {
        if self.num_perm < 2 {
            return Err(FcitError::Config(format!(
                "num_perm must be >= 2 for the t-test, got {}",
                self.num_perm
            )));
        }
        if !(self.prop_test > 0.0 && self.prop_test < 1.0) {
            return Err(FcitError::Config(format!(
                "prop_test must be in (0, 1), got {}",
                self.prop_test
            )));
        }
        self.cv_grid.iter().try_for_each(|g| g.validate())
    }

    /// Test-set size of each of the `num_perm` splits: `floor(n * prop_test)`.
    pub fn n_test(&self, n: usize) -> usize {
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let t = (n as f64 * self.prop_test).floor() as usize;
        t
    }

    /// Test-set size of each cross-validation split: `ceil(n * prop_test)`
    /// (scikit-learn's `ShuffleSplit`).
    pub fn n_test_cv(&self, n: usize) -> usize {
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let t = (n as f64 * self.prop_test).ceil() as usize;
        t
    }

    /// The smallest sample count the test accepts: both test sets need 2
    /// rows (an R² needs two) and both training sets 2.
    pub fn min_samples(&self) -> usize {
        (4..)
            .find(|&n| self.n_test(n) >= 2 && n - self.n_test_cv(n) >= 2 && self.n_test_cv(n) < n)
            .unwrap_or(usize::MAX)
    }
}

/// Why a test could not run.
#[derive(Debug, Error, PartialEq)]
pub enum FcitError {
    /// A matrix's data does not have `rows * cols` values.
    #[error("matrix data has {len} values, not rows * cols = {rows} * {cols}")]
    Shape {
        /// Values given.
        len: usize,
        /// Rows claimed.
        rows: usize,
        /// Columns claimed.
        cols: usize,
    },
    /// `y` or `z` has a different number of rows than `x`.
    #[error("{name} has {rows} rows but x has {expected}")]
    RowMismatch {
        /// `"y"`, `"z"` or `"groups"`.
        name: &'static str,
        /// Its rows.
        rows: usize,
        /// `x`'s rows.
        expected: usize,
    },
    /// `x` or `y` has no column.
    #[error("{name} has no columns")]
    NoColumns {
        /// `"x"` or `"y"`.
        name: &'static str,
    },
    /// A value is NaN or infinite.
    #[error("{name}[{row}, {col}] is not finite ({value})")]
    NonFinite {
        /// `"x"`, `"y"` or `"z"`.
        name: &'static str,
        /// Row.
        row: usize,
        /// Column.
        col: usize,
        /// The value.
        value: f64,
    },
    /// Fewer samples than the splits need ([`FcitConfig::min_samples`]).
    #[error("too few samples: {n}, the test needs at least {needed} with this prop_test")]
    TooFewSamples {
        /// Samples given.
        n: usize,
        /// Samples needed.
        needed: usize,
    },
    /// More samples than row indices hold (`u32`).
    #[error("too many samples: {0} (at most 4294967295)")]
    TooManySamples(usize),
    /// An invalid setting.
    #[error("invalid FCIT config: {0}")]
    Config(String),
    /// [`Draws`] that do not fit the data or the config.
    #[error("invalid draws: {0}")]
    Draws(String),
}

/// One cross-validation split: row indices to fit on and to score on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CvSplit {
    /// Training rows.
    pub train: Vec<u32>,
    /// Test rows.
    pub test: Vec<u32>,
}

/// Every random draw of one run. [`Draws::generate`] makes them from the
/// seed; [`test_with_draws`] accepts any, e.g. the ones the Python package
/// drew, to replay its run exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Draws {
    /// `num_perm` permutations of `0..n`: split `i` tests on the first
    /// `n_test` rows of permutation `i` and trains on the rest.
    pub data_permutations: Vec<Vec<u32>>,
    /// The cross-validation splits choosing `min_samples_split` (any number
    /// but 0; ignored without cross-validation).
    pub cv_splits: Vec<CvSplit>,
    /// Unconditional test only: a permutation `p` of `x`'s rows (the
    /// package's `x_indep_y`; its row `r` is `x`'s row `p[r]`).
    pub x_permutation: Option<Vec<u32>>,
    /// Unconditional test only: per split `i`, a further permutation `q` of
    /// those rows (row `r` of split `i` is `x`'s row `p[q[r]]`).
    pub x_repermutations: Vec<Vec<u32>>,
    /// The test-set size of every split, when not `n_test` (splits of whole
    /// groups, [`Draws::grouped`]); empty: `n_test` for all.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub test_sizes: Vec<usize>,
}

/// Draw-stream purposes (the second key of [`SplitMix64::stream`]).
const STREAM_DATA: u64 = 1;
const STREAM_CV: u64 = 2;
const STREAM_X_PERM: u64 = 4;
const STREAM_X_REPERM: u64 = 5;

impl Draws {
    /// The draws of a run on `n` rows, conditional or not, from `cfg.seed`.
    pub fn generate(n: usize, conditional: bool, cfg: &FcitConfig) -> Self {
        let seed = cfg.seed;
        let perm = |purpose, i| SplitMix64::stream(seed, purpose, i as u64).permutation(n);
        let n_test_cv = cfg.n_test_cv(n).min(n);
        let cv = || {
            (0..CV_SPLITS)
                .map(|s| {
                    let p = perm(STREAM_CV, s);
                    CvSplit {
                        test: p[..n_test_cv].to_vec(),
                        train: p[n_test_cv..].to_vec(),
                    }
                })
                .collect()
        };
        let cross_validate = cfg.cv_grid.len() > 1;
        Self {
            data_permutations: (0..cfg.num_perm).map(|i| perm(STREAM_DATA, i)).collect(),
            cv_splits: if cross_validate { cv() } else { Vec::new() },
            x_permutation: (!conditional).then(|| perm(STREAM_X_PERM, 0)),
            x_repermutations: if conditional {
                Vec::new()
            } else {
                (0..cfg.num_perm).map(|i| perm(STREAM_X_REPERM, i)).collect()
            },
            test_sizes: Vec::new(),
        }
    }

    /// The draws of a run on `groups.len()` rows whose splits are folds of
    /// whole groups: the groups, shuffled, are dealt into `min(groups,
    /// num_perm)` folds (leave-one-group-out when there are no more groups
    /// than `num_perm`), and split `i` tests on fold `i` and trains on the
    /// rest, so every group is tested once and no group is ever cut. On
    /// trajectories (a group per trajectory) a test row's neighbours,
    /// which it nearly copies, are then never training rows, as they are
    /// with row-level splits, where a tree can tell the trajectory (and so
    /// the environment) from any autocorrelated column; and the t-test's
    /// ratios come from disjoint test sets, where random splits of a few
    /// long trajectories would test the same ones again and again. The
    /// cross-validation's splits take shuffled whole groups until they hold
    /// `ceil(n * prop_test)` rows. The unconditional test's permutations of
    /// `x` stay row-level: they only break the dependence of `x` on `y`.
    /// Group ids can be any `u32`; fewer than 2 groups is an error.
    ///
    /// A run with these draws has `data_permutations.len()` splits:
    /// [`test_grouped`] sets `num_perm` to it.
    pub fn grouped(groups: &[u32], conditional: bool, cfg: &FcitConfig) -> Result<Self, FcitError> {
        let n = groups.len();
        let seed = cfg.seed;
        let mut order: Vec<u32> = Vec::new();
        let mut members: std::collections::HashMap<u32, Vec<u32>> = std::collections::HashMap::new();
        for (row, &g) in groups.iter().enumerate() {
            members
                .entry(g)
                .or_insert_with(|| {
                    order.push(g);
                    Vec::new()
                })
                .push(row as u32);
        }
        if order.len() < 2 {
            return Err(FcitError::Config(format!(
                "splits by group need at least 2 groups, got {}",
                order.len()
            )));
        }
        let folds = order.len().min(cfg.num_perm.max(2));
        let dealt = SplitMix64::stream(seed, STREAM_DATA, 0).permutation(order.len());
        let rows_of = |k: u32| members[&order[k as usize]].iter().copied();
        let (data_permutations, test_sizes): (Vec<Vec<u32>>, Vec<usize>) = (0..folds)
            .map(|f| {
                let groups_where = |tested: bool| {
                    dealt
                        .iter()
                        .enumerate()
                        .filter(move |(pos, _)| (pos % folds == f) == tested)
                        .flat_map(|(_, &k)| rows_of(k))
                };
                // The fold's rows first: they are the test set.
                let mut rows: Vec<u32> = groups_where(true).collect();
                let size = rows.len();
                rows.extend(groups_where(false));
                (rows, size)
            })
            .unzip();
        let cv_split = |s: usize| {
            let at_least = cfg.n_test_cv(n).max(1);
            let shuffled = SplitMix64::stream(seed, STREAM_CV, s as u64).permutation(order.len());
            let mut rows = Vec::with_capacity(n);
            let mut size = 0;
            for (i, &k) in shuffled.iter().enumerate() {
                rows.extend(rows_of(k));
                // Whole groups up to `at_least` rows, never the last group.
                if size < at_least && i + 1 < shuffled.len() {
                    size = rows.len();
                }
            }
            CvSplit {
                test: rows[..size].to_vec(),
                train: rows[size..].to_vec(),
            }
        };
        let row_perm = |purpose, i| SplitMix64::stream(seed, purpose, i as u64).permutation(n);
        Ok(Self {
            data_permutations,
            cv_splits: if cfg.cv_grid.len() > 1 {
                (0..CV_SPLITS).map(cv_split).collect()
            } else {
                Vec::new()
            },
            x_permutation: (!conditional).then(|| row_perm(STREAM_X_PERM, 0)),
            x_repermutations: if conditional {
                Vec::new()
            } else {
                (0..folds).map(|i| row_perm(STREAM_X_REPERM, i)).collect()
            },
            test_sizes,
        })
    }

    fn validate(&self, n: usize, conditional: bool, cfg: &FcitConfig) -> Result<(), FcitError> {
        let err = |m: String| Err(FcitError::Draws(m));
        let is_perm = |p: &[u32]| {
            let mut seen = vec![false; n];
            p.len() == n
                && p.iter().all(|&i| {
                    let i = i as usize;
                    i < n && !std::mem::replace(&mut seen[i], true)
                })
        };
        if self.data_permutations.len() != cfg.num_perm {
            return err(format!(
                "{} data permutations for num_perm = {}",
                self.data_permutations.len(),
                cfg.num_perm
            ));
        }
        if !self.data_permutations.iter().all(|p| is_perm(p)) {
            return err(format!("a data permutation is not a permutation of 0..{n}"));
        }
        if !self.test_sizes.is_empty()
            && (self.test_sizes.len() != cfg.num_perm || self.test_sizes.iter().any(|&t| t < 2 || t + 2 > n))
        {
            return err(format!(
                "test_sizes must give num_perm = {} sizes, each leaving 2 or more test and training rows of {n}",
                cfg.num_perm
            ));
        }
        if cfg.cv_grid.len() > 1 {
            if self.cv_splits.is_empty() {
                return err("cv_splits is empty".into());
            }
            for s in &self.cv_splits {
                if s.test.len() < 2 || s.train.len() < 2 {
                    return err("cv_splits: a split needs >= 2 train and test rows".into());
                }
                if s.train.iter().chain(&s.test).any(|&i| i as usize >= n) {
                    return err(format!("cv_splits: a row index is >= {n}"));
                }
            }
        }
        if !conditional {
            match &self.x_permutation {
                Some(p) if is_perm(p) => {}
                _ => return err(format!("unconditional: x_permutation must permute 0..{n}")),
            }
            if self.x_repermutations.len() != cfg.num_perm || !self.x_repermutations.iter().all(|p| is_perm(p)) {
                return err(format!(
                    "unconditional: x_repermutations must be num_perm permutations of 0..{n}"
                ));
            }
        }
        Ok(())
    }
}

/// Everything one test computed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FcitOutcome {
    /// One-sided p-value of "x does not help predict y (given z)".
    pub p_value: f64,
    /// The t statistic of the ratios against 1; `None` in the degenerate
    /// cases the module docs list, where it is infinite or undefined.
    pub t_statistic: Option<f64>,
    /// Test MSE of the full model per split (the package's `d1_stats`).
    pub mse_full: Vec<f64>,
    /// Test MSE of the reduced model per split (`d0_stats`).
    pub mse_reduced: Vec<f64>,
    /// The `cv_grid` entry chosen (used by both models).
    pub chosen: MinSamplesSplit,
    /// Whether `x` and `y` swapped roles (step 1 of the module docs).
    pub swapped: bool,
}

/// FCIT's p-value for "x is independent of y" (given `z` when `z` is `Some`
/// with at least one column). `x`, `y`, `z` have one row per sample.
pub fn test(x: Matrix<'_>, y: Matrix<'_>, z: Option<Matrix<'_>>, cfg: &FcitConfig) -> Result<f64, FcitError> {
    test_detailed(x, y, z, cfg).map(|o| o.p_value)
}

/// [`test()`] with its MSEs and choices.
pub fn test_detailed(
    x: Matrix<'_>,
    y: Matrix<'_>,
    z: Option<Matrix<'_>>,
    cfg: &FcitConfig,
) -> Result<FcitOutcome, FcitError> {
    let conditional = check_inputs(x, y, z, cfg)?;
    let draws = Draws::generate(x.rows, conditional, cfg);
    run(x, y, z, cfg, &draws)
}

/// [`test()`] on folds of whole groups of rows ([`Draws::grouped`];
/// `groups[r]` is row `r`'s group, e.g. its trajectory): `min(groups,
/// num_perm)` splits, each testing on one fold, and the t-test over them.
pub fn test_grouped(
    x: Matrix<'_>,
    y: Matrix<'_>,
    z: Option<Matrix<'_>>,
    groups: &[u32],
    cfg: &FcitConfig,
) -> Result<f64, FcitError> {
    let conditional = check_inputs(x, y, z, cfg)?;
    if groups.len() != x.rows {
        return Err(FcitError::RowMismatch {
            name: "groups",
            rows: groups.len(),
            expected: x.rows,
        });
    }
    let draws = Draws::grouped(groups, conditional, cfg)?;
    let cfg = FcitConfig {
        num_perm: draws.data_permutations.len(),
        ..cfg.clone()
    };
    draws.validate(x.rows, conditional, &cfg)?;
    run(x, y, z, &cfg, &draws).map(|o| o.p_value)
}

/// [`test_detailed`] with given draws instead of ones from `cfg.seed`.
pub fn test_with_draws(
    x: Matrix<'_>,
    y: Matrix<'_>,
    z: Option<Matrix<'_>>,
    cfg: &FcitConfig,
    draws: &Draws,
) -> Result<FcitOutcome, FcitError> {
    let conditional = check_inputs(x, y, z, cfg)?;
    draws.validate(x.rows, conditional, cfg)?;
    run(x, y, z, cfg, draws)
}

/// Validates everything; returns whether the test is conditional.
fn check_inputs(x: Matrix<'_>, y: Matrix<'_>, z: Option<Matrix<'_>>, cfg: &FcitConfig) -> Result<bool, FcitError> {
    cfg.validate()?;
    let n = x.rows;
    for (name, m) in [("x", x), ("y", y)] {
        if m.cols == 0 {
            return Err(FcitError::NoColumns { name });
        }
    }
    for (name, m) in [("y", Some(y)), ("z", z)] {
        if let Some(m) = m
            && m.rows != n
        {
            return Err(FcitError::RowMismatch {
                name,
                rows: m.rows,
                expected: n,
            });
        }
    }
    for (name, m) in [("x", Some(x)), ("y", Some(y)), ("z", z)] {
        let Some(m) = m else { continue };
        if let Some(i) = m.data.iter().position(|v| !v.is_finite()) {
            return Err(FcitError::NonFinite {
                name,
                row: i / m.cols,
                col: i % m.cols,
                value: m.data[i],
            });
        }
    }
    let needed = cfg.min_samples();
    if n < needed {
        return Err(FcitError::TooFewSamples { n, needed });
    }
    if u32::try_from(n).is_err() {
        return Err(FcitError::TooManySamples(n));
    }
    Ok(z.is_some_and(|z| z.cols > 0))
}

/// `f32` columns of `m` (scikit-learn's cast), each presorted.
fn columns(m: Matrix<'_>) -> Vec<Column> {
    (0..m.cols)
        .map(|c| {
            // The cast to f32 is scikit-learn's own.
            #[allow(clippy::cast_possible_truncation)]
            let values = (0..m.rows).map(|r| m.get(r, c) as f32).collect();
            Column::new(values)
        })
        .collect()
}

/// Row-major standardized copy of `y` (scikit-learn's `StandardScaler`:
/// population variance; a column whose variance is within rounding of zero
/// keeps scale 1).
fn standardize(y: Matrix<'_>) -> Vec<f64> {
    let n = y.rows as f64;
    let mut out = y.data.to_vec();
    for c in 0..y.cols {
        let mean = (0..y.rows).map(|r| y.get(r, c)).sum::<f64>() / n;
        let var = (0..y.rows).map(|r| (y.get(r, c) - mean).powi(2)).sum::<f64>() / n;
        let eps = f64::EPSILON;
        let upper = n * eps * var + (n * mean * eps).powi(2);
        let scale = if var <= upper { 1.0 } else { var.sqrt() };
        for r in 0..y.rows {
            out[r * y.cols + c] = (y.get(r, c) - mean) / scale;
        }
    }
    out
}

/// The features one model regresses on.
enum Features<'a> {
    /// Fixed columns.
    Fixed(Vec<&'a Column>),
    /// `x`'s columns with rows permuted (the unconditional reduced model).
    PermutedX(&'a [Column]),
}

impl Features<'_> {
    /// Runs `f` on the columns for split `i`.
    fn with<R>(&self, draws: &Draws, i: usize, f: impl FnOnce(&[&Column]) -> R) -> R {
        match self {
            Self::Fixed(cols) => f(cols),
            Self::PermutedX(x) => {
                let p = draws.x_permutation.as_deref().unwrap_or_default();
                let perm: Vec<u32> = draws.x_repermutations[i].iter().map(|&q| p[q as usize]).collect();
                let owned: Vec<Column> = x.iter().map(|c| c.permuted(&perm)).collect();
                let refs: Vec<&Column> = owned.iter().collect();
                f(&refs)
            }
        }
    }
}

fn mask(n: usize, rows: &[u32], value: bool) -> Vec<bool> {
    let mut m = vec![!value; n];
    for &r in rows {
        m[r as usize] = value;
    }
    m
}

/// Mean R² of each grid value (absolute counts) on one cross-validation split.
fn cv_scores(cols: &[&Column], y: &[f64], k: usize, n: usize, split: &CvSplit, grid: &[usize]) -> Vec<f64> {
    let tree = Tree::fit(cols, y, k, &mask(n, &split.train, true), 2);
    let g = grid.len();
    let mut stops = vec![0usize; g];
    let mut ss_res = vec![0.0; g * k];
    let mut mean = vec![0.0; k];
    for &row in &split.test {
        for c in 0..k {
            mean[c] += y[row as usize * k + c];
        }
    }
    mean.iter_mut().for_each(|m| *m /= split.test.len() as f64);
    let mut ss_tot = vec![0.0; k];
    for &row in &split.test {
        let row = row as usize;
        tree.stop_nodes(cols, row, grid, &mut stops);
        for c in 0..k {
            let t = y[row * k + c];
            ss_tot[c] += (t - mean[c]).powi(2);
            for (gi, &node) in stops.iter().enumerate() {
                ss_res[gi * k + c] += (t - tree.value(node)[c]).powi(2);
            }
        }
    }
    (0..g)
        .map(|gi| {
            // sklearn's r2_score with force_finite: a constant test target
            // scores 1 when predicted exactly, else 0.
            (0..k)
                .map(|c| {
                    let (res, tot) = (ss_res[gi * k + c], ss_tot[c]);
                    if tot == 0.0 {
                        if res == 0.0 { 1.0 } else { 0.0 }
                    } else {
                        1.0 - res / tot
                    }
                })
                .sum::<f64>()
                / k as f64
        })
        .collect()
}

/// Test MSE of a tree with `min_samples_split = mss` on split `perm`.
fn split_mse(cols: &[&Column], y: &[f64], k: usize, perm: &[u32], n_test: usize, mss: usize) -> f64 {
    let n = perm.len();
    let (test, train) = perm.split_at(n_test);
    let tree = Tree::fit(cols, y, k, &mask(n, train, true), mss);
    let pred = tree.predict(cols, test);
    let mut se = 0.0;
    for (i, &row) in test.iter().enumerate() {
        for c in 0..k {
            se += (y[row as usize * k + c] - pred[i * k + c]).powi(2);
        }
    }
    se / (test.len() * k) as f64
}

fn run(
    x: Matrix<'_>,
    y: Matrix<'_>,
    z: Option<Matrix<'_>>,
    cfg: &FcitConfig,
    draws: &Draws,
) -> Result<FcitOutcome, FcitError> {
    let n = x.rows;
    let z = z.filter(|z| z.cols > 0);
    let swapped = if cfg.discrete[0] && !cfg.discrete[1] {
        true
    } else {
        x.cols < y.cols
    };
    let (x, y) = if swapped { (y, x) } else { (x, y) };
    let k = y.cols;
    let ys = standardize(y);
    let x_cols = columns(x);
    let z_cols = z.map(columns).unwrap_or_default();
    let full: Vec<&Column> = x_cols.iter().chain(&z_cols).collect();
    let reduced = if z.is_some() {
        Features::Fixed(z_cols.iter().collect())
    } else {
        Features::PermutedX(&x_cols)
    };
    let models = [&Features::Fixed(full.clone()), &reduced];

    // Cross-validation of the full model: one tree per split, every grid
    // value read off it.
    let chosen = match cfg.cv_grid.as_slice() {
        [] => MinSamplesSplit::Count(2),
        [only] => *only,
        grid => {
            let scores: Vec<Vec<f64>> = draws
                .cv_splits
                .par_iter()
                .map(|split| {
                    let abs: Vec<usize> = grid.iter().map(|g| g.resolve(split.train.len())).collect();
                    cv_scores(&full, &ys, k, n, split, &abs)
                })
                .collect();
            let mut best = (f64::NEG_INFINITY, grid[0]);
            for (gi, g) in grid.iter().enumerate() {
                let mean = scores.iter().map(|r| r[gi]).sum::<f64>() / scores.len() as f64;
                if mean > best.0 {
                    best = (mean, *g);
                }
            }
            best.1
        }
    };

    // The paired fits.
    let mses: Vec<f64> = (0..2 * cfg.num_perm)
        .into_par_iter()
        .map(|t| {
            let (m, i) = (t / cfg.num_perm, t % cfg.num_perm);
            let perm = &draws.data_permutations[i];
            let n_test = draws.test_sizes.get(i).copied().unwrap_or_else(|| cfg.n_test(n));
            let mss = chosen.resolve(n - n_test);
            models[m].with(draws, i, |cols| split_mse(cols, &ys, k, perm, n_test, mss))
        })
        .collect();
    let (mse_full, mse_reduced) = mses.split_at(cfg.num_perm);
    let (t_statistic, p_value) = one_sided_ratio_test(mse_reduced, mse_full)?;
    Ok(FcitOutcome {
        p_value,
        t_statistic,
        mse_full: mse_full.to_vec(),
        mse_reduced: mse_reduced.to_vec(),
        chosen,
        swapped,
    })
}

/// `(t, P(T > t))` for the one-sample t-test of `reduced[i] / full[i]`
/// against 1, with the module docs' rules for degenerate ratios (`t` is then
/// `None`).
fn one_sided_ratio_test(reduced: &[f64], full: &[f64]) -> Result<(Option<f64>, f64), FcitError> {
    let ratios: Vec<f64> = reduced
        .iter()
        .zip(full)
        .map(|(&r, &f)| match (r == 0.0, f == 0.0) {
            (true, true) => 1.0,
            (false, true) => f64::INFINITY,
            _ => r / f,
        })
        .collect();
    if ratios.iter().any(|r| r.is_infinite()) {
        return Ok((None, 0.0));
    }
    let m = ratios.len() as f64;
    let mean = ratios.iter().sum::<f64>() / m;
    let var = ratios.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (m - 1.0);
    let sd = var.sqrt();
    if sd == 0.0 || !sd.is_finite() {
        let p = if mean > 1.0 { 0.0 } else { 1.0 };
        return Ok((None, p));
    }
    let t = (mean - 1.0) / (sd / m.sqrt());
    let dist = StudentsT::new(0.0, 1.0, m - 1.0)
        .map_err(|e| FcitError::Config(format!("Student's t with {} dof: {e}", m - 1.0)))?;
    Ok((Some(t), dist.sf(t)))
}

#[cfg(test)]
mod tests;
