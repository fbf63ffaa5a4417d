//! Invariant prediction on the observation (`ibc train --method icp`): the
//! observation dims whose relation to the expert's action is the same in
//! every training environment and that predict it best, then BC on those
//! dims alone. The baseline a reviewer asks of IBC: the same invariance
//! idea without a learned latent space (so it cannot undo an entangled
//! observation, where IBC's phase 1 is the point).
//!
//! The search, after Peters et al.'s invariant causal prediction (ICP), with
//! the choice rule this setting needs:
//!
//! 1. **Rows.** At most `max_rows` rows, every k-th row of each
//!    environment's rows (thinning the trajectories weakens the
//!    autocorrelation a row-level test would read as evidence).
//! 2. **Candidates.** Every set S of the observation's dims but the
//!    environment indicator, up to `max_set_size` dims, the empty set
//!    included.
//! 3. **Invariance.** S is accepted when FCIT ([`crate::stats::fcit`]) does
//!    not reject `a _||_ e | x_S` at the Sidak-corrected level
//!    `1 - (1 - alpha)^(1/m)`, m the number of candidates. Classic ICP
//!    returns the intersection of the accepted sets; here the environments
//!    do not intervene on the state (the expert acts the same in each), so
//!    the empty set is accepted too and the intersection is empty.
//! 4. **Prediction.** Every accepted set's held-out accuracy of `a` from
//!    `x_S`: a regression tree on the one-hot action (scikit-learn's CART,
//!    `min_samples_split`), argmax, over `folds` contiguous blocks of each
//!    environment's rows (whole stretches of trajectories, so a test block
//!    is not interleaved with its neighbours in the training blocks).
//! 5. **Choice.** Among the accepted sets whose mean accuracy is within one
//!    standard error (of the best set's fold accuracies) of the best, the
//!    smallest; ties go to the higher accuracy, then to the first set in
//!    lexicographic order. Supersets of the causes predict as well as the
//!    causes, so the rule prefers the causes; a set that drops a cause
//!    loses accuracy.
//!
//! If no set is accepted, the policy reads every candidate dim (the report
//! says so). The report carries every candidate's p-value and accuracy.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::bc::{self, BcConfig, FitReport, NoIrm};
use crate::data::{Demonstrations, LearnError};
use crate::progress::Progress;
use crate::stats::fcit::tree::{Column, Tree};
use crate::stats::fcit::{self, FcitConfig, Matrix};

/// Every hyperparameter of ICP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IcpConfig {
    /// Family-wise level of the invariance tests (Sidak-corrected over the
    /// candidates).
    pub alpha: f64,
    /// The largest candidate set (`None`: every dim but the indicator).
    pub max_set_size: Option<usize>,
    /// Rows the search uses at most (thinned evenly per environment).
    pub max_rows: usize,
    /// Blocks of the held-out accuracy.
    pub folds: usize,
    /// `min_samples_split` of the accuracy's regression tree.
    pub min_samples_split: usize,
    /// FCIT's settings (its seed fixes every p-value).
    pub fcit: FcitConfig,
    /// The BC policy on the chosen dims.
    pub bc: BcConfig<NoIrm>,
}

impl Default for IcpConfig {
    fn default() -> Self {
        Self {
            alpha: 0.05,
            max_set_size: None,
            max_rows: 2_000,
            folds: 5,
            min_samples_split: 20,
            fcit: FcitConfig::default(),
            bc: BcConfig::default(),
        }
    }
}

/// The search's settings alone (ICP's but the policy): what IBC's
/// environment-aware phase 2 runs on the latents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InvarianceSearch {
    /// Family-wise level of the invariance tests (Sidak-corrected over the
    /// candidates).
    pub alpha: f64,
    /// The largest candidate set (`None`: every candidate dim).
    pub max_set_size: Option<usize>,
    /// Rows the search uses at most (thinned evenly per environment).
    pub max_rows: usize,
    /// Blocks of the held-out accuracy.
    pub folds: usize,
    /// `min_samples_split` of the accuracy's regression tree.
    pub min_samples_split: usize,
    /// FCIT's settings (its seed fixes every p-value).
    pub fcit: FcitConfig,
}

impl Default for InvarianceSearch {
    fn default() -> Self {
        let icp = IcpConfig::default();
        icp.search()
    }
}

impl InvarianceSearch {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), LearnError> {
        let bad = |m: String| Err(LearnError::Config(format!("icp: {m}")));
        if !(self.alpha > 0.0 && self.alpha < 1.0) {
            return bad(format!("alpha must be in (0, 1), got {}", self.alpha));
        }
        if self.folds < 2 {
            return bad(format!("folds must be at least 2, got {}", self.folds));
        }
        if self.min_samples_split < 2 {
            return bad(format!(
                "min_samples_split must be at least 2, got {}",
                self.min_samples_split
            ));
        }
        if self.max_rows < 4 * self.folds {
            return bad(format!("max_rows must be at least 4 per fold, got {}", self.max_rows));
        }
        if self.max_set_size == Some(0) {
            return bad("max_set_size must be at least 1".into());
        }
        self.fcit
            .validate()
            .map_err(|e| LearnError::Config(format!("icp: {e}")))
    }
}

impl IcpConfig {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), LearnError> {
        self.search().validate()
    }

    /// The search's settings.
    pub fn search(&self) -> InvarianceSearch {
        InvarianceSearch {
            alpha: self.alpha,
            max_set_size: self.max_set_size,
            max_rows: self.max_rows,
            folds: self.folds,
            min_samples_split: self.min_samples_split,
            fcit: self.fcit.clone(),
        }
    }

    /// Sets every seed (the tests' and the policy's).
    pub fn set_seed(&mut self, seed: u64) {
        self.fcit.seed = seed;
        self.bc.seed = seed;
    }
}

/// One candidate set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// The dims.
    pub dims: Vec<usize>,
    /// FCIT's p-value of `a _||_ e | x_S`.
    pub p_value: f64,
    /// Whether the set is accepted (p at or above the corrected level).
    pub accepted: bool,
    /// Mean held-out accuracy (accepted sets only).
    pub accuracy: Option<f64>,
    /// Standard error of the fold accuracies (accepted sets only).
    pub accuracy_se: Option<f64>,
}

/// What the search found and the policy's fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IcpReport {
    /// The dims the policy reads.
    pub dims: Vec<usize>,
    /// No set was accepted: the policy reads every candidate dim.
    pub fallback: bool,
    /// The dims the search chose among (all but the indicator).
    pub candidate_dims: Vec<usize>,
    /// Rows the search used.
    pub rows: usize,
    /// The Sidak-corrected level of each test.
    pub level: f64,
    /// Every candidate, in search order.
    pub candidates: Vec<Candidate>,
    /// The BC policy's fit on the chosen dims.
    pub fit: FitReport,
}

/// A trained ICP policy: the network on the chosen dims.
pub struct Trained {
    /// The network (its input is `x[dims]`).
    pub net: crate::nn::DensePolicyNet,
    /// The report.
    pub report: IcpReport,
}

/// Runs the search on `demos` (whose observations end with the environment
/// indicator when `indicator`), then BC on the chosen dims.
pub fn train(
    demos: &Demonstrations,
    config: &IcpConfig,
    indicator: bool,
    progress: &dyn Progress,
) -> Result<Trained, LearnError> {
    config.validate()?;
    let d = demos.dim();
    let candidate_dims: Vec<usize> = (0..d - usize::from(indicator && d > 1)).collect();
    progress.begin("ICP search (invariance, prediction)", 1);
    let search = invariant_sets(demos, &candidate_dims, &config.search())?;
    progress.advance(1);
    LearnError::check_interrupted(progress)?;
    let (dims, fallback) = match search.chosen {
        Some(dims) if !dims.is_empty() => (dims, false),
        // The empty set predicts nothing: read every candidate dim.
        _ => (candidate_dims.clone(), true),
    };
    progress.begin("ICP policy (BC on the chosen dims)", config.bc.updates as u64);
    let selected = demos.select_dims(&dims)?;
    let fitted = bc::fit(
        &selected,
        &config.bc.clone().into_optional(),
        &mut bc::Identity,
        progress,
    )?;
    Ok(Trained {
        net: fitted.net,
        report: IcpReport {
            dims,
            fallback,
            candidate_dims,
            rows: search.rows,
            level: search.level,
            candidates: search.candidates,
            fit: fitted.report,
        },
    })
}

/// At most `max_rows` row indices, every k-th row of each environment's
/// rows (k the same for all), in table order.
fn thinned_rows(demos: &Demonstrations, max_rows: usize) -> Vec<u32> {
    let n = demos.len();
    let stride = n.div_ceil(max_rows.max(1)).max(1);
    demos
        .env_indices()
        .iter()
        .flat_map(|&e| demos.rows_of_env(e).into_iter().step_by(stride))
        .collect()
}

/// The outcome of the search.
#[derive(Debug, Clone, PartialEq)]
pub struct Search {
    /// Rows the search used.
    pub rows: usize,
    /// The Sidak-corrected level of each test.
    pub level: f64,
    /// Every candidate, in search order.
    pub candidates: Vec<Candidate>,
    /// The chosen set (`None`: no set accepted).
    pub chosen: Option<Vec<usize>>,
}

/// The search (module docs) over the subsets of `candidate_dims` of
/// `demos`' columns, on at most `config.max_rows` thinned rows.
pub fn invariant_sets(
    demos: &Demonstrations,
    candidate_dims: &[usize],
    config: &InvarianceSearch,
) -> Result<Search, LearnError> {
    config.validate()?;
    let rows = thinned_rows(demos, config.max_rows);
    search(demos, &rows, candidate_dims, config)
}

/// Every subset of `dims` with at most `max` elements, by size then
/// lexicographically.
fn subsets(dims: &[usize], max: usize) -> Vec<Vec<usize>> {
    let mut all: Vec<Vec<usize>> = (0u64..1 << dims.len())
        .map(|bits| {
            dims.iter()
                .enumerate()
                .filter(|(i, _)| bits >> i & 1 == 1)
                .map(|(_, &d)| d)
                .collect::<Vec<usize>>()
        })
        .filter(|s| s.len() <= max)
        .collect();
    all.sort_by(|a, b| a.len().cmp(&b.len()).then_with(|| a.cmp(b)));
    all
}

fn search(
    demos: &Demonstrations,
    rows: &[u32],
    dims: &[usize],
    config: &InvarianceSearch,
) -> Result<Search, LearnError> {
    if dims.len() > 16 {
        return Err(LearnError::Config(format!(
            "icp searches every subset of the observation's dims: {} dims is too many (at most 16)",
            dims.len()
        )));
    }
    let d = demos.dim();
    let k = demos.n_actions();
    let n = rows.len();
    let column = |j: usize| -> Vec<f64> {
        rows.iter()
            .map(|&r| f64::from(demos.observations()[r as usize * d + j]))
            .collect()
    };
    let x: Vec<Vec<f64>> = (0..d).map(column).collect();
    let env: Vec<f64> = rows
        .iter()
        .map(|&r| f64::from(demos.env_labels()[r as usize]))
        .collect();
    let actions: Vec<i64> = rows.iter().map(|&r| demos.actions()[r as usize]).collect();
    let one_hot: Vec<f64> = actions
        .iter()
        .flat_map(|&a| (0..k).map(move |c| f64::from(u8::from(a as usize == c))))
        .collect();
    let sets = subsets(dims, config.max_set_size.unwrap_or(dims.len()));
    let level = 1.0 - (1.0 - config.alpha).powf(1.0 / sets.len() as f64);
    let mut fcit_config = config.fcit.clone();
    // Both are discrete; the environment label (one column) is the target:
    // does the action help predict it beyond x_S?
    fcit_config.discrete = [true, true];
    let p_values = sets
        .par_iter()
        .map(|s| {
            let x = &x;
            let z: Vec<f64> = (0..n).flat_map(|r| s.iter().map(move |&j| x[j][r])).collect();
            let z = (!s.is_empty()).then(|| Matrix::new(&z, n, s.len())).transpose()?;
            fcit::test(Matrix::new(&one_hot, n, k)?, Matrix::column(&env), z, &fcit_config)
        })
        .collect::<Result<Vec<f64>, _>>()
        .map_err(|e| LearnError::Config(format!("icp: {e}")))?;
    let blocks = blocks(demos, rows, config.folds);
    let columns: Vec<Column> = x
        .iter()
        .map(|c| Column::new(c.iter().map(|&v| v as f32).collect()))
        .collect();
    let mut candidates: Vec<Candidate> = sets
        .into_iter()
        .zip(p_values)
        .map(|(dims, p_value)| Candidate {
            accepted: p_value >= level,
            dims,
            p_value,
            accuracy: None,
            accuracy_se: None,
        })
        .collect();
    candidates.par_iter_mut().filter(|c| c.accepted).for_each(|c| {
        let (mean, se) = held_out_accuracy(&columns, &c.dims, &one_hot, &actions, k, &blocks, config);
        c.accuracy = Some(mean);
        c.accuracy_se = Some(se);
    });
    Ok(Search {
        rows: n,
        level,
        chosen: choose(&candidates),
        candidates,
    })
}

/// The fold of every search row: each environment's rows in `folds`
/// contiguous blocks.
fn blocks(demos: &Demonstrations, rows: &[u32], folds: usize) -> Vec<usize> {
    let labels: Vec<u32> = rows.iter().map(|&r| demos.env_labels()[r as usize]).collect();
    let mut fold = vec![0; rows.len()];
    for &e in demos.env_indices() {
        let mine: Vec<usize> = (0..rows.len()).filter(|&i| labels[i] == e).collect();
        let m = mine.len();
        for (j, &i) in mine.iter().enumerate() {
            fold[i] = j * folds / m.max(1);
        }
    }
    fold
}

/// Mean and standard error over the folds of the accuracy of a tree on
/// `dims` predicting the action.
fn held_out_accuracy(
    columns: &[Column],
    dims: &[usize],
    one_hot: &[f64],
    actions: &[i64],
    k: usize,
    fold: &[usize],
    config: &InvarianceSearch,
) -> (f64, f64) {
    let used: Vec<&Column> = dims.iter().map(|&j| &columns[j]).collect();
    let accs: Vec<f64> = (0..config.folds)
        .map(|f| {
            let in_train: Vec<bool> = fold.iter().map(|&g| g != f).collect();
            let test: Vec<u32> = (0..fold.len() as u32).filter(|&i| fold[i as usize] == f).collect();
            if test.is_empty() {
                return f64::NAN;
            }
            let tree = Tree::fit(&used, one_hot, k, &in_train, config.min_samples_split);
            let pred = tree.predict(&used, &test);
            let hits = test
                .iter()
                .zip(pred.chunks_exact(k))
                .filter(|(i, p)| crate::nn::argmax(p) as i64 == actions[**i as usize])
                .count();
            hits as f64 / test.len() as f64
        })
        .filter(|a| a.is_finite())
        .collect();
    let m = accs.len().max(1) as f64;
    let mean = accs.iter().sum::<f64>() / m;
    let var = accs.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (m - 1.0).max(1.0);
    (mean, (var / m).sqrt())
}

/// The smallest accepted set within one standard error of the best
/// accuracy (ties: higher accuracy, then search order).
fn choose(candidates: &[Candidate]) -> Option<Vec<usize>> {
    let accepted: Vec<&Candidate> = candidates.iter().filter(|c| c.accepted).collect();
    let best = accepted
        .iter()
        .copied()
        .max_by(|a, b| a.accuracy.unwrap_or(0.0).total_cmp(&b.accuracy.unwrap_or(0.0)))?;
    let floor = best.accuracy? - best.accuracy_se.unwrap_or(0.0);
    accepted
        .into_iter()
        .filter(|c| c.accuracy.is_some_and(|a| a >= floor))
        .min_by(|a, b| {
            a.dims
                .len()
                .cmp(&b.dims.len())
                .then_with(|| b.accuracy.unwrap_or(0.0).total_cmp(&a.accuracy.unwrap_or(0.0)))
        })
        .map(|c| c.dims.clone())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ibc_envs::Pcg64;

    /// Synthetic demonstrations with a known answer: the action is a
    /// function of dims 0 and 1; dim 2 is noise; dim 3 copies the action
    /// in environment 0 and its opposite in environment 1 (a nuisance
    /// whose mechanism changes with e, predictive within each environment
    /// but not invariant); dim 4 is the indicator.
    fn synthetic(rows_per_env: usize, seed: u64) -> Demonstrations {
        let mut rng = Pcg64::from_seed(seed);
        let (mut obs, mut actions, mut envs) = (Vec::new(), Vec::new(), Vec::new());
        for e in 0..2u32 {
            for _ in 0..rows_per_env {
                let (s0, s1, noise) = (rng.standard_normal(), rng.standard_normal(), rng.standard_normal());
                let a = i64::from(s0 + 0.5 * s1 > 0.0);
                let flip = if e == 0 { a } else { 1 - a };
                let nuisance = flip as f64 + 0.3 * rng.standard_normal();
                obs.extend([s0, s1, noise, nuisance, f64::from(e)].map(|v| v as f32));
                actions.push(a);
                envs.push(e);
            }
        }
        Demonstrations::from_parts(5, 2, obs, actions, envs).unwrap()
    }

    fn quick() -> IcpConfig {
        let mut c = IcpConfig::default();
        c.bc.updates = 50;
        c
    }

    #[test]
    fn finds_the_invariant_causes_and_drops_the_mechanism_that_changes_with_e() {
        let demos = synthetic(600, 3);
        let trained = train(&demos, &quick(), true, &crate::progress::Silent).unwrap();
        let r = &trained.report;
        assert_eq!(r.dims, [0, 1], "{:?}", r.candidates);
        assert!(!r.fallback);
        assert_eq!(r.candidate_dims, [0, 1, 2, 3]);
        // The nuisance predicts the action in each environment, so any set
        // holding it is rejected as not invariant.
        for c in r.candidates.iter().filter(|c| c.dims.contains(&3)) {
            assert!(!c.accepted, "{c:?}");
        }
        let causes = r.candidates.iter().find(|c| c.dims == [0, 1]).unwrap();
        assert!(causes.accepted && causes.accuracy.unwrap() > 0.9, "{causes:?}");
        // The empty set is invariant too (classic ICP's intersection would
        // be empty), but predicts nothing.
        let empty = r.candidates.iter().find(|c| c.dims.is_empty()).unwrap();
        assert!(empty.accepted && empty.accuracy.unwrap() < 0.7, "{empty:?}");
        assert_eq!(r.candidates.len(), 16);
        assert!((r.level - (1.0 - 0.95f64.powf(1.0 / 16.0))).abs() < 1e-15);
    }

    #[test]
    fn the_search_is_deterministic_and_bad_settings_are_refused() {
        let demos = synthetic(200, 5);
        let a = train(&demos, &quick(), true, &crate::progress::Silent).unwrap();
        let b = train(&demos, &quick(), true, &crate::progress::Silent).unwrap();
        // Everything but the wall-clock time of the fit.
        assert_eq!(
            (&a.report.dims, &a.report.candidates),
            (&b.report.dims, &b.report.candidates)
        );
        assert_eq!(a.report.fit.losses, b.report.fit.losses);
        assert_eq!(a.net, b.net);
        for bad in [
            IcpConfig { alpha: 0.0, ..quick() },
            IcpConfig { folds: 1, ..quick() },
            IcpConfig {
                max_set_size: Some(0),
                ..quick()
            },
            IcpConfig {
                min_samples_split: 1,
                ..quick()
            },
        ] {
            assert!(matches!(bad.validate(), Err(LearnError::Config(_))));
        }
    }

    #[test]
    fn subsets_come_by_size_then_in_order() {
        assert_eq!(
            subsets(&[0, 2, 5], 2),
            vec![vec![], vec![0], vec![2], vec![5], vec![0, 2], vec![0, 5], vec![2, 5]]
        );
    }

    #[test]
    fn thinning_keeps_every_environment_evenly() {
        let demos = synthetic(100, 1);
        let rows = thinned_rows(&demos, 50);
        assert_eq!(rows.len(), 50);
        assert_eq!(rows.iter().filter(|&&r| r < 100).count(), 25);
        assert_eq!(&rows[..3], &[0, 4, 8]);
    }
}
