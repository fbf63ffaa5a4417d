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
//!    standard error (`tolerance`; of the best set's fold accuracies) of the best, the
//!    smallest; ties go to the higher accuracy, then to the first set in
//!    lexicographic order. Supersets of the causes predict as well as the
//!    causes, so the rule prefers the causes; a set that drops a cause
//!    loses accuracy.
//!
//! If no set is accepted, the policy reads every candidate dim (the report
//! says so). The report carries every candidate's p-value and accuracy.
//!
//! [`invariant_sets_of`] runs the same search with a continuous target `y`
//! in place of the action (IBC's phase-3 encoder, whose target is the kept
//! latents): `y _||_ e | x_S`, ranked by held-out R².
//!
//! Trajectory rows are autocorrelated, which row-level tests read as
//! evidence. Three settings, each off by default (and then absent from the
//! JSON, so configurations and job hashes written before them stand):
//!
//! - `splits: "trajectories"`: FCIT's splits are folds of whole
//!   trajectories ([`fcit::test_grouped`]) instead of random rows.
//! - `mechanisms: "report" | "exclude"`: a per-dim test of `x_j _||_ e | a`
//!   ([`MechanismRule`]): the expert acts on the true state alike in every
//!   environment, so a dim whose relation to the action changes with `e`
//!   is a nuisance; `exclude` searches only the dims it does not flag.
//!   `mechanism_permutations: B` gives each test a trajectory-level
//!   permutation p-value, exact when whole trajectories are exchangeable
//!   across environments (as a true state dim's are).
//! - `calibration: R`: the report's [`Calibration`], the tests' rejections
//!   under `R` trajectory-level permutations of the environment labels,
//!   i.e. their false-positive rate on this very data.
//!
//! Trajectory-level splits, permutations and calibration need the
//! trajectory of every row (demonstrations read from datasets,
//! [`Demonstrations::trajectory_ids`]). With more than two environments
//! the label enters FCIT as one-hot columns.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::bc::{self, BcConfig, FitReport, NoIrm};
use crate::data::{Demonstrations, LearnError};
use crate::progress::Progress;
use crate::stats::fcit::tree::{Column, Tree};
use crate::stats::fcit::{self, FcitConfig, Matrix};

/// Every hyperparameter of ICP: the search's, then the policy's. Its JSON
/// is one object, the search's fields beside `"bc"` (every field
/// optional).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct IcpConfig {
    /// The invariance search over the observation's dims.
    pub search: InvarianceSearch,
    /// The BC policy on the chosen dims.
    pub bc: BcConfig<NoIrm>,
}

impl Serialize for IcpConfig {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::Error;
        let serde_json::Value::Object(mut fields) = serde_json::to_value(&self.search).map_err(S::Error::custom)?
        else {
            return Err(S::Error::custom("the invariance search serializes to an object"));
        };
        fields.insert("bc".into(), serde_json::to_value(&self.bc).map_err(S::Error::custom)?);
        fields.serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for IcpConfig {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut fields = serde_json::Map::<String, serde_json::Value>::deserialize(deserializer)?;
        let bc = match fields.remove("bc") {
            Some(bc) => serde_json::from_value(bc).map_err(D::Error::custom)?,
            None => BcConfig::default(),
        };
        let search = serde_json::from_value(serde_json::Value::Object(fields))
            .map_err(|e| D::Error::custom(format!("{e} (or `bc`, the policy's settings)")))?;
        Ok(Self { search, bc })
    }
}

/// The settings of the invariance search: ICP's on the observation, and
/// what IBC's environment-aware phase 2 runs on the latents.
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
    /// How the tests split rows (left out of the JSON at `rows`).
    #[serde(skip_serializing_if = "Splits::is_rows")]
    pub splits: Splits,
    /// The per-dim mechanism test (left out of the JSON when off).
    #[serde(skip_serializing_if = "MechanismRule::is_off")]
    pub mechanisms: MechanismRule,
    /// Trajectory-level permutations of the environment labels that
    /// measure the tests' false-positive rate on this data (0: none; left
    /// out of the JSON then).
    #[serde(skip_serializing_if = "is_zero")]
    pub calibration: usize,
    /// Trajectory-level permutations of the environment labels that give
    /// each mechanism test its p-value (0: FCIT's own; left out of the
    /// JSON then): `(1 + #{b : p_b <= p}) / (1 + B)` with `p_b` FCIT's
    /// p-value under permutation `b`, exact when whole trajectories are
    /// exchangeable across environments, as a true state dim's are.
    #[serde(skip_serializing_if = "is_zero")]
    pub mechanism_permutations: usize,
    /// The choice's tolerance: the smallest accepted set whose accuracy is
    /// within this many standard errors (of the best set's fold
    /// accuracies) of the best is chosen (0: the most accurate set; left
    /// out of the JSON at 1).
    #[serde(skip_serializing_if = "is_one")]
    pub tolerance: f64,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

fn is_one(x: &f64) -> bool {
    *x == 1.0
}

/// How the invariance and mechanism tests split rows into FCIT's training
/// and test sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Splits {
    /// Row by row, FCIT's own splits.
    #[default]
    Rows,
    /// Whole trajectories ([`fcit::test_grouped`]): a test row's
    /// neighbours in its trajectory are never training rows. Needs the
    /// trajectory of every row (demonstrations read from datasets).
    Trajectories,
}

impl Splits {
    fn is_rows(&self) -> bool {
        *self == Splits::Rows
    }
}

/// The per-dim mechanism test: does the environment help predict dim
/// `x_j` given the action (FCIT of `x_j _||_ e | a`, Sidak-corrected over
/// the candidate dims)? The expert acts on the true state the same way in
/// every environment, so a true state dim's distribution given the action
/// is the same in each; a spurious dim's mixing changes with `e`, which
/// marks a nuisance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MechanismRule {
    /// No mechanism test.
    #[default]
    Off,
    /// Test every candidate dim and report; the search is unchanged.
    Report,
    /// Test, report, and search only the dims whose mechanism does not
    /// change with `e`.
    Exclude,
}

impl MechanismRule {
    fn is_off(&self) -> bool {
        *self == MechanismRule::Off
    }
}

impl Default for InvarianceSearch {
    fn default() -> Self {
        Self {
            alpha: 0.05,
            max_set_size: None,
            max_rows: 2_000,
            folds: 5,
            min_samples_split: 20,
            fcit: FcitConfig::default(),
            splits: Splits::Rows,
            mechanisms: MechanismRule::Off,
            calibration: 0,
            mechanism_permutations: 0,
            tolerance: 1.0,
        }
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
        if !(self.tolerance >= 0.0 && self.tolerance.is_finite()) {
            return bad(format!(
                "tolerance must be a finite number of standard errors >= 0, got {}",
                self.tolerance
            ));
        }
        if self.mechanism_permutations > 0 && self.mechanisms == MechanismRule::Off {
            return bad("mechanism_permutations needs the mechanism test: mechanisms \"report\" or \"exclude\"".into());
        }
        self.fcit
            .validate()
            .map_err(|e| LearnError::Config(format!("icp: {e}")))
    }
}

impl IcpConfig {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), LearnError> {
        self.search.validate()
    }

    /// Sets every seed (the tests' and the policy's).
    pub fn set_seed(&mut self, seed: u64) {
        self.search.fcit.seed = seed;
        self.bc.seed = seed;
    }
}

/// One candidate set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// The dims.
    pub dims: Vec<usize>,
    /// FCIT's p-value of `a _||_ e | x_S` (`y _||_ e | x_S` with a
    /// continuous target).
    pub p_value: f64,
    /// Whether the set is accepted (p at or above the corrected level).
    pub accepted: bool,
    /// Mean held-out accuracy of the action (accepted sets only); R² of
    /// the target in a search with a continuous one
    /// ([`invariant_sets_of`]).
    pub accuracy: Option<f64>,
    /// Standard error of the fold scores (accepted sets only).
    pub accuracy_se: Option<f64>,
}

/// One dim's mechanism test.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MechanismTest {
    /// The dim.
    pub dim: usize,
    /// The p-value of `x_j _||_ e | a`: FCIT's, or its rank among the
    /// label permutations' ([`InvarianceSearch::mechanism_permutations`]).
    pub p_value: f64,
    /// Rejected at the corrected level: the dim's relation to the action
    /// changes with the environment.
    pub changes: bool,
}

/// The mechanism tests of the candidate dims.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mechanisms {
    /// The Sidak-corrected level over the dims.
    pub level: f64,
    /// The label permutations behind each p-value (0: FCIT's own).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub permutations: usize,
    /// Every candidate dim's test.
    pub tests: Vec<MechanismTest>,
}

/// How often one kind of test rejected under permuted environment labels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rejections {
    /// Tests run.
    pub tests: usize,
    /// Rejected at the nominal `alpha` (a calibrated test: about `alpha`
    /// of them).
    pub at_alpha: usize,
    /// Rejected at the test's corrected level.
    pub at_level: usize,
}

/// The tests' false-positive rate measured on the search's own rows:
/// every permutation gives each trajectory the environment label of
/// another (the counts per environment kept), so the environment is
/// independent of everything while each trajectory's autocorrelation
/// stays, and reruns the invariance test of the chosen set (every
/// candidate dim when none was chosen) and, when on, every mechanism test.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Label permutations.
    pub permutations: usize,
    /// The invariance test's rejections.
    pub invariance: Rejections,
    /// Every dim's mechanism-test rejections (when on), with FCIT's own
    /// p-values (a permutation p-value,
    /// [`InvarianceSearch::mechanism_permutations`], holds its level by
    /// construction). A true state dim's are its false-positive rate; a nuisance whose mixing is fixed per
    /// environment stays partly tied to the permuted labels (a few
    /// trajectories' chance agreement with their old labels), so its rate
    /// is not one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mechanisms: Option<Vec<DimRejections>>,
}

/// One dim's mechanism-test rejections under permuted labels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DimRejections {
    /// The dim.
    pub dim: usize,
    /// Its rejections.
    pub rejections: Rejections,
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
    /// The mechanism tests (when on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mechanisms: Option<Mechanisms>,
    /// The measured false-positive rates (when asked for).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<Calibration>,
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
    let search = invariant_sets(demos, &candidate_dims, &config.search)?;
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
            mechanisms: search.mechanisms,
            calibration: search.calibration,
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
    /// The mechanism tests (when on).
    pub mechanisms: Option<Mechanisms>,
    /// The measured false-positive rates (when asked for).
    pub calibration: Option<Calibration>,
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
    search(demos, &rows, candidate_dims, None, config)
}

/// The search with a continuous target `y` in place of the action: `target`
/// is row-major, `width` values per row of `demos` (IBC's phase-3 encoder:
/// the kept latents). A set S is accepted when FCIT does not reject
/// `y _||_ e | x_S` (does `y` help predict the environment beyond `x_S`?);
/// the accepted sets are ranked by their held-out R² of `y` from `x_S`
/// (the mean over `y`'s columns, in [`Candidate::accuracy`]); the mechanism
/// tests are `x_j _||_ e | y`. Everything else is [`invariant_sets`]'s.
pub fn invariant_sets_of(
    demos: &Demonstrations,
    candidate_dims: &[usize],
    target: &[f32],
    width: usize,
    config: &InvarianceSearch,
) -> Result<Search, LearnError> {
    config.validate()?;
    if width == 0 || target.len() != demos.len() * width {
        return Err(LearnError::Config(format!(
            "icp: the target has {} values, expected {} rows x {width} columns (width at least 1)",
            target.len(),
            demos.len()
        )));
    }
    if let Some(i) = target.iter().position(|v| !v.is_finite()) {
        return Err(LearnError::Config(format!(
            "icp: the target's value {i} (row {}) is not finite",
            i / width
        )));
    }
    let rows = thinned_rows(demos, config.max_rows);
    search(demos, &rows, candidate_dims, Some((target, width)), config)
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

/// Seed stream of the calibration's label permutations.
const STREAM_CALIBRATION: u128 = 0x6963_7063_616c;

/// The search's columns on its rows.
struct Table {
    n: usize,
    /// Every observation dim, one column each.
    x: Vec<Vec<f64>>,
    /// The environment label.
    env: Vec<f64>,
    /// What the search predicts, row-major, `width` columns: the one-hot
    /// action, or a continuous target.
    target: Vec<f64>,
    width: usize,
    /// The action of every row (`None`: the target is continuous).
    actions: Option<Vec<i64>>,
    /// The trajectory of every row (trajectory-level splits, calibration).
    groups: Option<Vec<u32>>,
}

impl Table {
    /// The columns of `rows`; the target is the action unless `target`
    /// gives a continuous one (row-major over every row of `demos`, with its
    /// width).
    fn new(
        demos: &Demonstrations,
        rows: &[u32],
        target: Option<(&[f32], usize)>,
        config: &InvarianceSearch,
    ) -> Result<Self, LearnError> {
        let d = demos.dim();
        let column = |j: usize| -> Vec<f64> {
            rows.iter()
                .map(|&r| f64::from(demos.observations()[r as usize * d + j]))
                .collect()
        };
        let needs_groups =
            config.splits == Splits::Trajectories || config.calibration > 0 || config.mechanism_permutations > 0;
        let groups = match demos.trajectory_ids() {
            Some(ids) => Some(rows.iter().map(|&r| ids[r as usize]).collect()),
            None if needs_groups => {
                return Err(LearnError::Config(
                    "icp: trajectory-level splits and label permutations need the trajectory of every row \
                     (demonstrations read from datasets)"
                        .into(),
                ));
            }
            None => None,
        };
        let (target, width, actions) = match target {
            Some((values, width)) => {
                let target = rows
                    .iter()
                    .flat_map(|&r| {
                        values[r as usize * width..(r as usize + 1) * width]
                            .iter()
                            .map(|&v| f64::from(v))
                    })
                    .collect();
                (target, width, None)
            }
            None => {
                let k = demos.n_actions();
                let actions: Vec<i64> = rows.iter().map(|&r| demos.actions()[r as usize]).collect();
                let one_hot = actions
                    .iter()
                    .flat_map(|&a| (0..k).map(move |c| f64::from(u8::from(a as usize == c))))
                    .collect();
                (one_hot, k, Some(actions))
            }
        };
        Ok(Self {
            n: rows.len(),
            x: (0..d).map(column).collect(),
            env: rows
                .iter()
                .map(|&r| f64::from(demos.env_labels()[r as usize]))
                .collect(),
            target,
            width,
            actions,
            groups,
        })
    }

    /// The target as FCIT's matrix.
    fn target_matrix(&self) -> Result<Matrix<'_>, LearnError> {
        Matrix::new(&self.target, self.n, self.width).map_err(|e| LearnError::Config(format!("icp: {e}")))
    }

    /// `count` copies of the labels, each giving every trajectory the label
    /// of another (a shuffle of the trajectories' labels, so the count per
    /// environment stays), from `stream` of `seed`.
    fn permuted_labels(&self, count: usize, seed: u64, stream: u128) -> Result<Vec<Vec<f64>>, LearnError> {
        let Some(groups) = &self.groups else {
            return Err(LearnError::Config(
                "icp: label permutations need the trajectory of every row".into(),
            ));
        };
        let mut first: Vec<u32> = Vec::new();
        let mut label_of = std::collections::HashMap::new();
        for (&g, &e) in groups.iter().zip(&self.env) {
            label_of.entry(g).or_insert_with(|| {
                first.push(g);
                e
            });
        }
        let mut rng = crate::data::stream(seed, stream);
        Ok((0..count)
            .map(|_| {
                let mut labels: Vec<f64> = first.iter().map(|g| label_of[g]).collect();
                crate::data::shuffle(&mut labels, &mut rng);
                let new: std::collections::HashMap<u32, f64> = first.iter().copied().zip(labels).collect();
                groups.iter().map(|g| new[g]).collect()
            })
            .collect())
    }

    /// FCIT's p-value of `x _||_ y | z` with the search's splits.
    fn fcit(
        &self,
        x: Matrix<'_>,
        y: Matrix<'_>,
        z: Option<Matrix<'_>>,
        splits: Splits,
        cfg: &FcitConfig,
    ) -> Result<f64, LearnError> {
        let p = match (splits, &self.groups) {
            (Splits::Trajectories, Some(groups)) => fcit::test_grouped(x, y, z, groups, cfg),
            _ => fcit::test(x, y, z, cfg),
        };
        p.map_err(|e| LearnError::Config(format!("icp: {e}")))
    }

    /// The p-value of `a _||_ e | x_S` (`env` the labels to test; `y`
    /// in place of `a` with a continuous target).
    fn invariance(&self, env: &[f64], set: &[usize], config: &InvarianceSearch, seed: u64) -> Result<f64, LearnError> {
        let mut cfg = config.fcit.clone();
        cfg.seed = seed;
        // The environment label is FCIT's target: does the action (or y)
        // help predict it beyond x_S?
        cfg.discrete = [self.actions.is_some(), true];
        let n = self.n;
        let z: Vec<f64> = (0..n).flat_map(|r| set.iter().map(move |&j| self.x[j][r])).collect();
        let z = if set.is_empty() {
            None
        } else {
            Some(Matrix::new(&z, n, set.len()).map_err(|e| LearnError::Config(format!("icp: {e}")))?)
        };
        let a = self.target_matrix()?;
        let (labels, width) = label_columns(env);
        let e = Matrix::new(&labels, n, width).map_err(|e| LearnError::Config(format!("icp: {e}")))?;
        self.fcit(a, e, z, config.splits, &cfg)
    }

    /// The p-value of `x_j _||_ e | a` (`env` the labels to test; given
    /// `y` with a continuous target).
    fn mechanism(&self, env: &[f64], j: usize, config: &InvarianceSearch, seed: u64) -> Result<f64, LearnError> {
        let mut cfg = config.fcit.clone();
        cfg.seed = seed;
        // The label is the target: does x_j help predict it beyond a?
        cfg.discrete = [false, true];
        let a = self.target_matrix()?;
        let (labels, width) = label_columns(env);
        let e = Matrix::new(&labels, self.n, width).map_err(|e| LearnError::Config(format!("icp: {e}")))?;
        self.fcit(Matrix::column(&self.x[j]), e, Some(a), config.splits, &cfg)
    }
}

/// Seed stream of the mechanism tests' label permutations.
const STREAM_MECHANISM: u128 = 0x6963_706d_6563;

/// The environment labels as FCIT's variable: the label itself with two
/// environments (a regression on it is one on its one-hot code), one-hot
/// columns over the sorted labels with more (a regression on the label's
/// value would treat environments 22 and 23 as neighbours). Returns the
/// row-major columns and their number.
fn label_columns(env: &[f64]) -> (Vec<f64>, usize) {
    let mut values: Vec<f64> = env.to_vec();
    values.sort_by(f64::total_cmp);
    values.dedup();
    if values.len() <= 2 {
        return (env.to_vec(), 1);
    }
    let columns = env
        .iter()
        .flat_map(|&e| values.iter().map(move |&v| f64::from(u8::from(v == e))))
        .collect();
    (columns, values.len())
}

/// The mechanism tests of `dims` at the Sidak level over them.
fn mechanism_tests(table: &Table, dims: &[usize], config: &InvarianceSearch) -> Result<Mechanisms, LearnError> {
    let level = sidak(config.alpha, dims.len());
    let b = config.mechanism_permutations;
    let permuted = if b > 0 {
        table.permuted_labels(b, config.fcit.seed, STREAM_MECHANISM)?
    } else {
        Vec::new()
    };
    let tests = dims
        .par_iter()
        .map(|&dim| {
            let observed = table.mechanism(&table.env, dim, config, config.fcit.seed)?;
            let p_value = if b == 0 {
                observed
            } else {
                let as_small = permuted
                    .par_iter()
                    .enumerate()
                    .map(|(i, env)| table.mechanism(env, dim, config, permutation_seed(config, i)))
                    .collect::<Result<Vec<f64>, _>>()?
                    .into_iter()
                    .filter(|&p| p <= observed)
                    .count();
                (1 + as_small) as f64 / (1 + b) as f64
            };
            Ok(MechanismTest {
                dim,
                p_value,
                changes: p_value < level,
            })
        })
        .collect::<Result<Vec<_>, LearnError>>()?;
    Ok(Mechanisms {
        level,
        permutations: b,
        tests,
    })
}

/// FCIT's seed under label permutation `i` (each permutation its own
/// splits).
fn permutation_seed(config: &InvarianceSearch, i: usize) -> u64 {
    config.fcit.seed.wrapping_add(i as u64 + 1)
}

/// The per-test level of `m` tests at family-wise level `alpha`.
fn sidak(alpha: f64, m: usize) -> f64 {
    1.0 - (1.0 - alpha).powf(1.0 / m.max(1) as f64)
}

fn search(
    demos: &Demonstrations,
    rows: &[u32],
    dims: &[usize],
    target: Option<(&[f32], usize)>,
    config: &InvarianceSearch,
) -> Result<Search, LearnError> {
    if dims.len() > 16 {
        return Err(LearnError::Config(format!(
            "icp searches every subset of the observation's dims: {} dims is too many (at most 16)",
            dims.len()
        )));
    }
    let table = Table::new(demos, rows, target, config)?;
    let mechanisms = match config.mechanisms {
        MechanismRule::Off => None,
        MechanismRule::Report | MechanismRule::Exclude => Some(mechanism_tests(&table, dims, config)?),
    };
    let searched: Vec<usize> = match (&mechanisms, config.mechanisms) {
        (Some(m), MechanismRule::Exclude) => m.tests.iter().filter(|t| !t.changes).map(|t| t.dim).collect(),
        _ => dims.to_vec(),
    };
    let sets = subsets(&searched, config.max_set_size.unwrap_or(searched.len()));
    let level = sidak(config.alpha, sets.len());
    let p_values = sets
        .par_iter()
        .map(|set| table.invariance(&table.env, set, config, config.fcit.seed))
        .collect::<Result<Vec<f64>, _>>()?;
    let blocks = blocks(demos, rows, config.folds);
    let columns: Vec<Column> = table
        .x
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
        let (mean, se) = held_out_score(&columns, &c.dims, &table, &blocks, config);
        c.accuracy = Some(mean);
        c.accuracy_se = Some(se);
    });
    let chosen = choose(&candidates, config.tolerance);
    let calibration = if config.calibration == 0 {
        None
    } else {
        let tested = chosen.clone().unwrap_or_else(|| searched.clone());
        Some(calibrate(&table, &tested, dims, level, mechanisms.as_ref(), config)?)
    };
    Ok(Search {
        rows: table.n,
        level,
        chosen,
        candidates,
        mechanisms,
        calibration,
    })
}

/// [`Calibration`]: `config.calibration` trajectory-level permutations of
/// the labels, each rerunning the invariance test of `set` (at `level`)
/// and, when `mechanisms` ran, every mechanism test of `dims` (at their
/// level), with FCIT's seed moved on for each permutation.
fn calibrate(
    table: &Table,
    set: &[usize],
    dims: &[usize],
    level: f64,
    mechanisms: Option<&Mechanisms>,
    config: &InvarianceSearch,
) -> Result<Calibration, LearnError> {
    let permuted = table.permuted_labels(config.calibration, config.fcit.seed, STREAM_CALIBRATION)?;
    let count = |p: &[f64], level: f64| Rejections {
        tests: p.len(),
        at_alpha: p.iter().filter(|&&p| p < config.alpha).count(),
        at_level: p.iter().filter(|&&p| p < level).count(),
    };
    let seed = |b: usize| permutation_seed(config, b);
    let invariance = permuted
        .par_iter()
        .enumerate()
        .map(|(b, env)| table.invariance(env, set, config, seed(b)))
        .collect::<Result<Vec<f64>, _>>()?;
    let mechanisms = match mechanisms {
        None => None,
        Some(m) => Some(
            dims.par_iter()
                .map(|&dim| {
                    let p = permuted
                        .par_iter()
                        .enumerate()
                        .map(|(b, env)| table.mechanism(env, dim, config, seed(b)))
                        .collect::<Result<Vec<f64>, _>>()?;
                    Ok(DimRejections {
                        dim,
                        rejections: count(&p, m.level),
                    })
                })
                .collect::<Result<Vec<_>, LearnError>>()?,
        ),
    };
    Ok(Calibration {
        permutations: config.calibration,
        invariance: count(&invariance, level),
        mechanisms,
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

/// Mean and standard error over the folds of a tree on `dims` predicting
/// the target: its accuracy on the action (argmax of the one-hot
/// prediction), or its R² on a continuous target (the mean over the
/// target's columns of `1 - SSE / SST` on the held-out rows, columns
/// constant there left out).
fn held_out_score(
    columns: &[Column],
    dims: &[usize],
    table: &Table,
    fold: &[usize],
    config: &InvarianceSearch,
) -> (f64, f64) {
    let used: Vec<&Column> = dims.iter().map(|&j| &columns[j]).collect();
    let k = table.width;
    let accs: Vec<f64> = (0..config.folds)
        .map(|f| {
            let in_train: Vec<bool> = fold.iter().map(|&g| g != f).collect();
            let test: Vec<u32> = (0..fold.len() as u32).filter(|&i| fold[i as usize] == f).collect();
            if test.is_empty() {
                return f64::NAN;
            }
            let tree = Tree::fit(&used, &table.target, k, &in_train, config.min_samples_split);
            let pred = tree.predict(&used, &test);
            match &table.actions {
                Some(actions) => {
                    let hits = test
                        .iter()
                        .zip(pred.chunks_exact(k))
                        .filter(|(i, p)| crate::nn::argmax(p) as i64 == actions[**i as usize])
                        .count();
                    hits as f64 / test.len() as f64
                }
                None => r_squared(&table.target, k, &test, &pred),
            }
        })
        .filter(|a| a.is_finite())
        .collect();
    let m = accs.len().max(1) as f64;
    let mean = accs.iter().sum::<f64>() / m;
    let var = accs.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (m - 1.0).max(1.0);
    (mean, (var / m).sqrt())
}

/// The mean over the columns of `target` (row-major, `k` columns) of the R²
/// of `pred` (row-major over `test`'s rows) on the rows `test`; NaN when
/// every column is constant there.
fn r_squared(target: &[f64], k: usize, test: &[u32], pred: &[f64]) -> f64 {
    let m = test.len() as f64;
    let (mut sum, mut columns) = (0.0, 0usize);
    for c in 0..k {
        let y = |i: usize| target[test[i] as usize * k + c];
        let mean = (0..test.len()).map(y).sum::<f64>() / m;
        let sst: f64 = (0..test.len()).map(|i| (y(i) - mean).powi(2)).sum();
        if sst <= 0.0 {
            continue;
        }
        let sse: f64 = (0..test.len()).map(|i| (y(i) - pred[i * k + c]).powi(2)).sum();
        sum += 1.0 - sse / sst;
        columns += 1;
    }
    if columns == 0 { f64::NAN } else { sum / columns as f64 }
}

/// The smallest accepted set whose accuracy is within `tolerance` standard
/// errors (of the best set's fold accuracies) of the best accuracy (ties:
/// higher accuracy, then search order); `None` when no set is accepted.
pub fn choose(candidates: &[Candidate], tolerance: f64) -> Option<Vec<usize>> {
    let accepted: Vec<&Candidate> = candidates.iter().filter(|c| c.accepted).collect();
    let best = accepted
        .iter()
        .copied()
        .max_by(|a, b| a.accuracy.unwrap_or(0.0).total_cmp(&b.accuracy.unwrap_or(0.0)))?;
    let floor = best.accuracy? - tolerance * best.accuracy_se.unwrap_or(0.0);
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

    /// [`synthetic`] cut into trajectories of `length` rows.
    fn with_trajectories(demos: Demonstrations, length: usize) -> Demonstrations {
        let ids = (0..demos.len() as u32).map(|r| r / length as u32).collect();
        demos.with_trajectory_ids(ids).unwrap()
    }

    #[test]
    fn the_mechanism_test_flags_the_dim_whose_relation_to_the_action_changes_with_e() {
        let demos = with_trajectories(synthetic(600, 3), 50);
        let mut config = quick();
        config.search.mechanisms = MechanismRule::Report;
        config.search.splits = Splits::Trajectories;
        config.search.calibration = 40;
        let r = train(&demos, &config, true, &crate::progress::Silent).unwrap().report;
        let m = r.mechanisms.as_ref().unwrap();
        assert!((m.level - (1.0 - 0.95f64.powf(0.25))).abs() < 1e-15);
        let flagged: Vec<usize> = m.tests.iter().filter(|t| t.changes).map(|t| t.dim).collect();
        assert_eq!(flagged, [3], "{m:?}");
        // Reported, not used: all 16 subsets are searched.
        assert_eq!(r.candidates.len(), 16);
        assert_eq!(r.dims, [0, 1]);
        let c = r.calibration.as_ref().unwrap();
        assert_eq!((c.permutations, c.invariance.tests), (40, 40));
        let mc = c.mechanisms.as_ref().unwrap();
        assert_eq!(mc.iter().map(|d| d.dim).collect::<Vec<_>>(), [0, 1, 2, 3]);
        assert!(c.invariance.at_level <= c.invariance.at_alpha);
        // Labels independent of everything: the invariance test and the
        // mechanism tests of the dims without a per-environment mechanism
        // (0, 1, 2) hold alpha = 0.05. Measured over 100 permutations: 0-2
        // rejections at 0.05 each; the bound is twice alpha's share. (The
        // nuisance, dim 3, rejected 6: its mechanism is tied to the old
        // labels, with which the permuted ones agree by chance on some
        // trajectories.)
        assert!(c.invariance.at_alpha <= 4, "{c:?}");
        for d in &mc[..3] {
            assert_eq!(d.rejections.tests, 40);
            assert!(d.rejections.at_level <= d.rejections.at_alpha);
            assert!(d.rejections.at_alpha <= 4, "{d:?}");
        }

        // Excluded: the flagged dim is never a candidate.
        config.search.mechanisms = MechanismRule::Exclude;
        config.search.calibration = 0;
        let r = train(&demos, &config, true, &crate::progress::Silent).unwrap().report;
        assert_eq!(r.candidates.len(), 8);
        assert!(r.candidates.iter().all(|c| !c.dims.contains(&3)));
        assert_eq!(r.dims, [0, 1]);
        assert!(r.calibration.is_none());
        assert!((r.level - (1.0 - 0.95f64.powf(1.0 / 8.0))).abs() < 1e-15);

        // Permutation p-values: the nuisance's is the smallest possible,
        // 1 / (1 + 99), below the level; the other dims' stay above it.
        config.search.calibration = 0;
        config.search.mechanism_permutations = 99;
        let r = train(&demos, &config, true, &crate::progress::Silent).unwrap().report;
        let m = r.mechanisms.as_ref().unwrap();
        assert_eq!(m.permutations, 99);
        assert_eq!(m.tests[3].p_value, 0.01, "{m:?}");
        assert_eq!(
            m.tests.iter().filter(|t| t.changes).map(|t| t.dim).collect::<Vec<_>>(),
            [3]
        );
        for t in &m.tests {
            // A rank among 100: a multiple of 1/100.
            assert!(((t.p_value * 100.0).round() - t.p_value * 100.0).abs() < 1e-9, "{t:?}");
        }
        assert_eq!(r.dims, [0, 1]);
        config.search.mechanism_permutations = 0;

        // Trajectory-level splits and calibration need trajectories.
        config.search.calibration = 2;
        let Err(err) = train(&synthetic(100, 1), &config, true, &crate::progress::Silent) else {
            panic!("no trajectories: refused")
        };
        assert!(err.to_string().contains("trajectory of every row"), "{err}");
    }

    #[test]
    fn new_settings_stay_out_of_the_json_at_their_defaults() {
        let json = serde_json::to_value(IcpConfig::default()).unwrap();
        for key in [
            "splits",
            "mechanisms",
            "calibration",
            "mechanism_permutations",
            "tolerance",
        ] {
            assert!(json.get(key).is_none(), "{key}");
        }
        let set: IcpConfig = serde_json::from_value(
            serde_json::json!({"splits": "trajectories", "mechanisms": "exclude", "calibration": 5}),
        )
        .unwrap();
        assert_eq!(
            (set.search.splits, set.search.mechanisms, set.search.calibration),
            (Splits::Trajectories, MechanismRule::Exclude, 5)
        );
        assert_eq!(set.bc, BcConfig::default());
        let back: IcpConfig = serde_json::from_value(serde_json::to_value(&set).unwrap()).unwrap();
        assert_eq!(back, set);
        let err = serde_json::from_value::<IcpConfig>(serde_json::json!({"alpha": 0.1, "bogus": 1})).unwrap_err();
        assert!(err.to_string().contains("bogus"), "{err}");
        assert!(serde_json::from_value::<IcpConfig>(serde_json::json!({"mechanisms": "drop"})).is_err());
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
        let with = |f: &dyn Fn(&mut InvarianceSearch)| {
            let mut c = quick();
            f(&mut c.search);
            c
        };
        for bad in [
            with(&|s| s.alpha = 0.0),
            with(&|s| s.folds = 1),
            with(&|s| s.max_set_size = Some(0)),
            with(&|s| s.min_samples_split = 1),
            with(&|s| s.mechanism_permutations = 9),
            with(&|s| s.tolerance = -1.0),
            with(&|s| s.tolerance = f64::NAN),
        ] {
            assert!(matches!(bad.validate(), Err(LearnError::Config(_))));
        }
    }

    #[test]
    fn the_tolerance_trades_accuracy_for_a_smaller_set() {
        let set = |dims: &[usize], accuracy: f64, se: f64| Candidate {
            dims: dims.to_vec(),
            p_value: 0.5,
            accepted: true,
            accuracy: Some(accuracy),
            accuracy_se: Some(se),
        };
        let rejected = Candidate {
            accepted: false,
            ..set(&[7], 0.99, 0.0)
        };
        let candidates = [
            set(&[0], 0.80, 0.01),
            set(&[0, 1], 0.87, 0.02),
            set(&[0, 1, 2], 0.90, 0.02),
            rejected,
        ];
        assert_eq!(choose(&candidates, 0.0), Some(vec![0, 1, 2]), "the most accurate");
        assert_eq!(choose(&candidates, 1.0), Some(vec![0, 1, 2]), "0.87 < 0.90 - 0.02");
        assert_eq!(choose(&candidates, 2.0), Some(vec![0, 1]));
        assert_eq!(choose(&candidates, 10.0), Some(vec![0]));
        assert_eq!(choose(&candidates[3..], 1.0), None, "none accepted");
    }

    #[test]
    fn more_than_two_environments_are_one_hot() {
        assert_eq!(label_columns(&[0.0, 1.0, 1.0]), (vec![0.0, 1.0, 1.0], 1));
        assert_eq!(
            label_columns(&[22.0, 0.0, 1.0, 22.0]),
            (vec![0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], 3)
        );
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

    /// A continuous target with a known answer: `y = s0 + s1 / 2 + noise`;
    /// dim 2 is noise; dim 3 is `y` in environment 0 and `-y` in
    /// environment 1 (its relation to `y` changes with e); dim 4 the
    /// indicator. Returns the demonstrations (the action unused) and `y`.
    fn synthetic_target(rows_per_env: usize, seed: u64) -> (Demonstrations, Vec<f32>) {
        let mut rng = Pcg64::from_seed(seed);
        let (mut obs, mut y, mut envs) = (Vec::new(), Vec::new(), Vec::new());
        for e in 0..2u32 {
            for _ in 0..rows_per_env {
                let (s0, s1, noise) = (rng.standard_normal(), rng.standard_normal(), rng.standard_normal());
                let target = s0 + 0.5 * s1 + 0.5 * rng.standard_normal();
                let sign = if e == 0 { 1.0 } else { -1.0 };
                let nuisance = sign * target + 0.1 * rng.standard_normal();
                obs.extend([s0, s1, noise, nuisance, f64::from(e)].map(|v| v as f32));
                y.push(target as f32);
                envs.push(e);
            }
        }
        let actions = vec![0; envs.len()];
        (Demonstrations::from_parts(5, 2, obs, actions, envs).unwrap(), y)
    }

    #[test]
    fn a_continuous_target_keeps_its_invariant_causes() {
        let (demos, y) = synthetic_target(600, 7);
        let mut config = InvarianceSearch {
            mechanisms: MechanismRule::Report,
            ..InvarianceSearch::default()
        };
        config.fcit.seed = 3;
        let found = invariant_sets_of(&demos, &[0, 1, 2, 3], &y, 1, &config).unwrap();
        assert_eq!(found.chosen, Some(vec![0, 1]), "{:?}", found.candidates);
        // Given dim 3, y tells the environment (its sign): rejected in
        // every set; without it, every set is invariant.
        for c in &found.candidates {
            assert_eq!(c.accepted, !c.dims.contains(&3), "{c:?}");
        }
        // The held-out R² of the causes is about 1.25 / 1.5; the empty
        // set's about 0.
        let r2 = |dims: &[usize]| {
            found
                .candidates
                .iter()
                .find(|c| c.dims == dims)
                .unwrap()
                .accuracy
                .unwrap()
        };
        assert!(r2(&[0, 1]) > 0.7 && r2(&[0, 1]) < 0.9, "{}", r2(&[0, 1]));
        assert!(r2(&[]).abs() < 0.05 && r2(&[0]) < r2(&[0, 1]) - 0.1);
        // The mechanism test given y flags dim 3 alone.
        let m = found.mechanisms.unwrap();
        let flagged: Vec<usize> = m.tests.iter().filter(|t| t.changes).map(|t| t.dim).collect();
        assert_eq!(flagged, [3]);
        // The same data with the action as the target is another search.
        let action = invariant_sets(&demos, &[0, 1, 2, 3], &config).unwrap();
        assert_ne!(action.candidates, found.candidates);
        // A target of the wrong size, or not finite, is refused.
        let err = invariant_sets_of(&demos, &[0, 1], &y[1..], 1, &config).unwrap_err();
        assert!(err.to_string().contains("expected 1200 rows x 1 columns"), "{err}");
        let err = invariant_sets_of(&demos, &[0, 1], &y, 0, &config).unwrap_err();
        assert!(err.to_string().contains("width at least 1"), "{err}");
        let mut bad = y.clone();
        bad[601] = f32::NAN;
        let err = invariant_sets_of(&demos, &[0, 1], &bad, 1, &config).unwrap_err();
        assert!(err.to_string().contains("value 601 (row 601) is not finite"), "{err}");
    }

    #[test]
    fn r_squared_matches_hand_computed_values() {
        // Column 0: y = 1, 2, 3 (mean 2, SST 2), predictions 1, 2, 4 (SSE
        // 1): R² 0.5. Column 1 constant: left out.
        let target = [1.0, 5.0, 2.0, 5.0, 3.0, 5.0, 9.0, 9.0];
        let pred = [1.0, 0.0, 2.0, 0.0, 4.0, 0.0];
        assert!((r_squared(&target, 2, &[0, 1, 2], &pred) - 0.5).abs() < 1e-15);
        assert!(r_squared(&target, 2, &[3], &pred[..2]).is_nan());
    }
}
