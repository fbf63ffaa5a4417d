//! Invariant Behavioral Cloning (the paper's Algorithm 1), readable top to
//! bottom in [`train`]:
//!
//! 1. **Phase 1** ([`nfivae`]): an NF-iVAE `q(z | x, a, e)` learns latents
//!    whose prior depends on the action and the environment (SSM-VR for the
//!    prior, ELBO for the encoder and decoder; the iVAE for the ablation).
//! 2. **Phase 2** ([`parents`]): the encoder means of the training
//!    rows are tested pair by pair with FCIT, unconditionally and given the
//!    action; latents in pairs whose dependence appears given the action
//!    (colliders on `z_i -> a <- z_j`) are the action's parents PA(A).
//!    The environment-aware variant (`ibc train --method ibc-inv`,
//!    [`Discovery::Invariance`]) uses the environment label instead: ICP's
//!    invariant-prediction search ([`crate::methods::icp`]) over the
//!    latents, the smallest set `S` with `a _||_ e | z_S` that predicts the
//!    action within one standard error of the best. [`Discovery::Oracle`],
//!    for studies of where the return is lost, keeps the latents that stand
//!    for the true state.
//! 3. **Phase 3**: a policy on PA(A) trained with BC+IRMv1 ([`crate::methods::bc`]),
//!    and a new encoder `x -> PA(A)` fitted by regression, so the policy
//!    can act on an observation alone (the NF-iVAE encoder also reads the
//!    action and the environment). At test time `a = pi(g(x))`.
//!    [`PolicyTrainedOn::EncoderOutputs`] trains the policy on `g(x)`
//!    instead of the NF-iVAE's means, the input it is deployed on.
//!    ibc-inv's phase 3 ([`IbcInvConfig`]) is that, with plain BC and the
//!    encoder on the observation dims of ICP's search
//!    ([`EncoderInputs::Invariance`]): what it reads has the same relation
//!    to the action in every training environment.
//!
//! Only the demonstrations given are used, in every phase: the reference
//! code fitted its phase-3 encoder on all 2000 expert trajectories whatever
//! `N` was (`docs/ibc.md`), which this does not repeat.
//!
//! When the true state is known (demonstrations of a task, [`TrueState`]),
//! the report carries the identifiability of phase 1: the MCC between the
//! encoder means and the true state ([`crate::stats::mcc`]), un-mixed from
//! an entangled observation first.

pub mod nfivae;
pub mod parents;

use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Tensor, TensorData};
use ibc_envs::EntangleInjection;
use serde::{Deserialize, Serialize};

use crate::data::{self, BatchSampler, Demonstrations, LearnError};
use crate::methods::bc::{self, BcConfig, FitReport};
use crate::methods::icp::{self, Candidate, InvarianceSearch};
use crate::nn::{self, Activation, DenseMlp, DensePolicyNet, Mlp, MlpConfig, scalar};
use crate::policy::{LatentEncoder, PolicyInput};
use crate::progress::Progress;
use crate::stats::mcc;
use parents::{ParentConfig, ParentReport};

use self::nfivae::{NfIvae, Phase1Config, Phase1Report, standardize};
use crate::stats::mcc::Mcc;

/// Seed stream of the phase-3 encoder's weights.
const STREAM_ENCODER_INIT: u128 = 0x7033_696e;
/// Seed stream of its minibatches.
const STREAM_ENCODER_BATCH: u128 = 0x7033_6261;
/// Seed stream of phase 2's row subsample.
const STREAM_PHASE2_ROWS: u128 = 0x7032_726f;

/// The phase-3 encoder `x -> PA(A)`: an MLP fitted by mean squared error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegressionConfig {
    /// Hidden layers.
    pub net: MlpConfig,
    /// Adam's step size.
    pub learning_rate: f64,
    /// Rows per minibatch.
    pub batch_size: usize,
    /// Adam updates.
    pub updates: usize,
    /// Seed of initialization and minibatches.
    pub seed: u64,
}

impl Default for RegressionConfig {
    fn default() -> Self {
        Self {
            net: MlpConfig {
                hidden: vec![64, 64],
                activation: Activation::Elu,
            },
            learning_rate: 1e-3,
            batch_size: 64,
            updates: 3000,
            seed: 0,
        }
    }
}

/// How phase 2 finds the action's parents among the latents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "rule", rename_all = "snake_case")]
pub enum Discovery {
    /// The paper's collider rule on pairs of latents ([`IbcConfig::parents`]).
    Colliders,
    /// ICP's invariant-prediction search over the latents, with the
    /// environment label (ibc-inv).
    Invariance(InvarianceSearch),
    /// An oracle for studies: the latents the identifiability assignment
    /// pairs with the true state dims (needs the true state: demonstrations
    /// of a task, entangled or not).
    Oracle,
}

impl Discovery {
    fn is_colliders(&self) -> bool {
        *self == Discovery::Colliders
    }
}

/// Which observation dims phase 3's encoder `x -> PA(A)` reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "rule", rename_all = "snake_case")]
pub enum EncoderInputs {
    /// Every dim (the paper's).
    All,
    /// The dims of ICP's invariance search on the observation (all but the
    /// indicator): those whose relation to the action is the same in every
    /// training environment and that predict it best.
    Invariance(InvarianceSearch),
    /// The dims of the same search with the encoder's own target, the kept
    /// latents PA(A), in place of the action
    /// ([`icp::invariant_sets_of`]): the sets S of observation dims with
    /// `z_PA _||_ e | x_S` (the relation of the inputs to PA(A) the same in
    /// every training environment), the one predicting PA(A) best
    /// (held-out R²), the smallest within the tolerance. Its FCIT seed is
    /// the run's.
    LatentInvariance(InvarianceSearch),
}

impl EncoderInputs {
    fn is_all(&self) -> bool {
        *self == EncoderInputs::All
    }
}

/// What phase 3's policy is trained on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PolicyTrainedOn {
    /// The NF-iVAE encoder's means of PA(A) on the training rows (the
    /// paper's). They are computed from `u = (a, e)` as well as `x`, so
    /// they can carry the action itself, which the deployed encoder
    /// `g(x)` cannot reproduce: the policy learns an input it never sees.
    #[default]
    Latents,
    /// The phase-3 encoder's outputs `g(x)` on the training rows: the
    /// input the policy gets at test time. The encoder is fitted first,
    /// then the policy on its outputs (one after the other, not on two
    /// threads).
    EncoderOutputs,
}

impl PolicyTrainedOn {
    fn is_latents(&self) -> bool {
        *self == PolicyTrainedOn::Latents
    }
}

/// What phase 3 takes for PA(A) on the training rows: the encoder's
/// regression target (and the policy's input with
/// [`PolicyTrainedOn::Latents`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EncoderTarget {
    /// The NF-iVAE encoder's means given each row's own `u = (a, e)` (the
    /// paper's). They can depend on the environment beyond the
    /// observation, and an encoder `g(x)` fitted to them then learns to
    /// tell the training environments apart from the observation.
    #[default]
    Means,
    /// The same means averaged over every value of `u`, each action with
    /// each training environment
    /// ([`nfivae::NfIvae::means_over_conditioning`]): a function of the
    /// observation alone, as `g(x)` is.
    MeansOverConditioning,
}

impl EncoderTarget {
    fn is_means(&self) -> bool {
        *self == EncoderTarget::Means
    }
}

/// Every setting of IBC, one per phase.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IbcConfig {
    /// Phase 1: the NF-iVAE (or the iVAE).
    pub phase1: Phase1Config,
    /// Phase 2's rule: the paper's colliders (left out of the JSON, so
    /// configurations written before ibc-inv keep their bytes and job
    /// hashes) or the invariance search.
    #[serde(skip_serializing_if = "Discovery::is_colliders")]
    pub discovery: Discovery,
    /// Phase 2: the collider rule and FCIT (with [`Discovery::Colliders`]).
    pub parents: ParentConfig,
    /// Phase 2 tests at most this many training rows (a seeded subsample;
    /// `None`: all). FCIT's cost grows with the rows; the decision needs a
    /// few thousand.
    pub phase2_rows: Option<usize>,
    /// Phase 3: the policy on PA(A), BC+IRMv1 by default.
    pub policy: BcConfig,
    /// Phase 3: the encoder `x -> PA(A)`.
    pub encoder: RegressionConfig,
    /// An oracle for studies: the only observation dims the phase-3
    /// encoder reads (the others get zero weight); `None`, every dim (left
    /// out of the JSON then).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub encoder_dims: Option<Vec<usize>>,
    /// Which dims the phase-3 encoder reads, chosen from the training data
    /// (left out of the JSON when every dim).
    #[serde(skip_serializing_if = "EncoderInputs::is_all")]
    pub encoder_inputs: EncoderInputs,
    /// What the phase-3 policy is trained on (left out of the JSON when
    /// the paper's latents).
    #[serde(skip_serializing_if = "PolicyTrainedOn::is_latents")]
    pub policy_trained_on: PolicyTrainedOn,
    /// What phase 3 regresses for PA(A) (left out of the JSON when the
    /// paper's means).
    #[serde(skip_serializing_if = "EncoderTarget::is_means")]
    pub encoder_target: EncoderTarget,
}

impl Default for IbcConfig {
    fn default() -> Self {
        Self {
            phase1: Phase1Config::default(),
            discovery: Discovery::Colliders,
            parents: ParentConfig::default(),
            phase2_rows: Some(20_000),
            policy: BcConfig::irm().into_optional(),
            encoder: RegressionConfig::default(),
            encoder_dims: None,
            encoder_inputs: EncoderInputs::All,
            policy_trained_on: PolicyTrainedOn::Latents,
            encoder_target: EncoderTarget::Means,
        }
    }
}

impl IbcConfig {
    /// Sets the seed of every phase (weights, batches, noise, FCIT).
    pub fn set_seed(&mut self, seed: u64) {
        self.phase1.seed = seed;
        self.parents.fcit.seed = seed;
        if let Discovery::Invariance(search) = &mut self.discovery {
            search.fcit.seed = seed;
        }
        // `Invariance`'s search keeps the seed it is given, as the job
        // files written with it do.
        if let EncoderInputs::LatentInvariance(search) = &mut self.encoder_inputs {
            search.fcit.seed = seed;
        }
        self.policy.seed = seed;
        self.encoder.seed = seed;
    }

    /// Checks the settings.
    pub fn validate(&self) -> Result<(), LearnError> {
        self.phase1.validate()?;
        self.policy.validate()?;
        if let Discovery::Invariance(search) = &self.discovery {
            search.validate()?;
        }
        let e = &self.encoder;
        if e.net.hidden.contains(&0)
            || e.batch_size == 0
            || e.batch_size > crate::data::MAX_BATCH_SIZE
            || !(e.learning_rate > 0.0 && e.learning_rate.is_finite())
        {
            return Err(LearnError::Config(format!(
                "phase-3 encoder: widths must be positive, batch_size in 1..={}, learning_rate positive",
                crate::data::MAX_BATCH_SIZE
            )));
        }
        if let EncoderInputs::Invariance(search) | EncoderInputs::LatentInvariance(search) = &self.encoder_inputs {
            search.validate()?;
            if self.encoder_dims.is_some() {
                return Err(LearnError::Config(
                    "encoder_dims and encoder_inputs both choose the encoder's inputs: give one".into(),
                ));
            }
        }
        if let Some(dims) = &self.encoder_dims {
            let mut sorted = dims.clone();
            sorted.sort_unstable();
            sorted.dedup();
            if dims.is_empty() || sorted.len() != dims.len() {
                return Err(LearnError::Config(
                    "encoder_dims must list at least one dim, each once".into(),
                ));
            }
        }
        if self.phase2_rows.is_some_and(|r| r < 20) {
            return Err(LearnError::Config("phase2_rows must be at least 20".into()));
        }
        Ok(())
    }
}

/// The configuration of ibc-inv: an [`IbcConfig`] whose phase 2 is the
/// invariance search over the latents and whose phase 3 reads only what is
/// invariant: its encoder `x -> PA(A)` reads the observation dims of ICP's
/// search ([`EncoderInputs::Invariance`]) and its policy is plain BC
/// trained on the encoder's outputs ([`PolicyTrainedOn::EncoderOutputs`]),
/// the input it is deployed on. [`IbcInvConfig::with_paper_phase_3`] puts
/// the paper's phase 3 back (encoder on every dim, BC+IRMv1 on the latents).
///
/// Its JSON is an `IbcConfig`'s with `encoder_inputs` and
/// `policy_trained_on` always written (their ibc-inv defaults are not
/// IBC's); a field left out takes ibc-inv's default, `discovery` included
/// (it must be the invariance search).
#[derive(Debug, Clone, PartialEq)]
pub struct IbcInvConfig(pub IbcConfig);

impl Default for IbcInvConfig {
    fn default() -> Self {
        let ibc = IbcConfig::default();
        Self(IbcConfig {
            discovery: Discovery::Invariance(InvarianceSearch::default()),
            policy: BcConfig {
                irm: None,
                ..ibc.policy
            },
            encoder_inputs: EncoderInputs::Invariance(InvarianceSearch::default()),
            policy_trained_on: PolicyTrainedOn::EncoderOutputs,
            ..ibc
        })
    }
}

impl IbcInvConfig {
    /// This configuration with the paper's phase 3: the encoder reads every
    /// observation dim, and the policy is BC+IRMv1 trained on the NF-iVAE's
    /// means of the kept latents (IBC's defaults, the penalty's anneal at
    /// the same fraction of this policy's updates as of IBC's). Everything
    /// else is kept.
    pub fn with_paper_phase_3(mut self) -> Self {
        let paper = IbcConfig::default();
        let mut irm = paper.policy.irm;
        if let Some(irm) = &mut irm {
            irm.rescale_anneal(paper.policy.updates, self.0.policy.updates);
        }
        self.0.encoder_inputs = paper.encoder_inputs;
        self.0.policy.irm = irm;
        self.0.policy_trained_on = paper.policy_trained_on;
        self
    }
}

impl Serialize for IbcInvConfig {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::Error;
        let mut value = serde_json::to_value(&self.0).map_err(S::Error::custom)?;
        if let serde_json::Value::Object(fields) = &mut value {
            for (key, field) in [
                ("encoder_inputs", serde_json::to_value(&self.0.encoder_inputs)),
                ("policy_trained_on", serde_json::to_value(self.0.policy_trained_on)),
            ] {
                fields.insert(key.into(), field.map_err(S::Error::custom)?);
            }
        }
        value.serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for IbcInvConfig {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut fields = serde_json::Map::<String, serde_json::Value>::deserialize(deserializer)?;
        if let Some(given) = fields.get("discovery")
            && !given.get("rule").is_some_and(|r| r == "invariance")
        {
            return Err(D::Error::custom(format!(
                "ibc-inv's phase 2 is the invariance search: discovery.rule must be \"invariance\", got {given}"
            )));
        }
        let serde_json::Value::Object(defaults) =
            serde_json::to_value(IbcInvConfig::default()).map_err(D::Error::custom)?
        else {
            return Err(D::Error::custom("ibc-inv's defaults are not a JSON object"));
        };
        for (key, default) in defaults {
            fields.entry(key).or_insert(default);
        }
        serde_json::from_value(serde_json::Value::Object(fields))
            .map(IbcInvConfig)
            .map_err(D::Error::custom)
    }
}

/// What the invariance search of phase 2 found (ibc-inv).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InvarianceReport {
    /// Rows the search used.
    pub rows: usize,
    /// The Sidak-corrected level of each test.
    pub level: f64,
    /// Every candidate set of latents, in search order, with its p-value
    /// and held-out accuracy.
    pub candidates: Vec<Candidate>,
    /// Every latent's mechanism test (when on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mechanisms: Option<icp::Mechanisms>,
    /// The measured false-positive rates (when asked for).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<icp::Calibration>,
}

impl From<icp::Search> for InvarianceReport {
    fn from(found: icp::Search) -> Self {
        Self {
            rows: found.rows,
            level: found.level,
            candidates: found.candidates,
            mechanisms: found.mechanisms,
            calibration: found.calibration,
        }
    }
}

/// One logged point of the phase-3 encoder's fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegressionPoint {
    /// Updates done.
    pub update: usize,
    /// Mean squared error averaged since the last point.
    pub mse: f64,
}

/// What the phase-3 encoder's fit did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegressionReport {
    /// The log.
    pub losses: Vec<RegressionPoint>,
    /// Mean squared error on all training rows at the end.
    pub final_mse: f64,
    /// Share of the targets' variance explained on the training rows.
    pub r2: f64,
}

/// Precision and recall of the kept latents against the latents that
/// stand for the true state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParentScores {
    /// The latents paired with a true state dim.
    pub true_latents: Vec<usize>,
    /// Share of the kept latents that are true latents.
    pub precision: f64,
    /// Share of the true latents that are kept.
    pub recall: f64,
}

impl ParentScores {
    /// The scores of `kept` given the MCC assignment.
    pub fn new(kept: &[usize], identifiability: &Mcc) -> Self {
        let mut true_latents = identifiability.assignment.clone();
        true_latents.sort_unstable();
        let hits = kept.iter().filter(|k| true_latents.contains(k)).count() as f64;
        Self {
            precision: if kept.is_empty() { 0.0 } else { hits / kept.len() as f64 },
            recall: if true_latents.is_empty() {
                0.0
            } else {
                hits / true_latents.len() as f64
            },
            true_latents,
        }
    }
}

/// Wall time per phase, in seconds (machine-dependent).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Phase 1.
    pub phase1: f64,
    /// Phase 2.
    pub phase2: f64,
    /// Phase 3 (policy and encoder).
    pub phase3: f64,
    /// All of it.
    pub total: f64,
}

/// Everything an IBC run reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IbcReport {
    /// Phase 1's losses and selection.
    pub phase1: Phase1Report,
    /// Rows phase 2 tested (0 with oracle parents, which test nothing).
    pub phase2_rows: usize,
    /// Phase 2's collider tests and decision (every p-value), with the
    /// paper's rule.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parents: Option<ParentReport>,
    /// Phase 2's invariance search (ibc-inv).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub invariance: Option<InvarianceReport>,
    /// The latents the policy reads: PA(A), or every latent when phase 2
    /// kept none (`fallback`).
    pub kept: Vec<usize>,
    /// Phase 2 kept no latent, so the policy reads them all.
    pub fallback: bool,
    /// MCC between the encoder means and the true state dims (when known).
    pub identifiability: Option<Mcc>,
    /// How well the kept latents match the true causes (when known): the
    /// latents the MCC assignment pairs with a true state dim count as true
    /// causes.
    pub parent_scores: Option<ParentScores>,
    /// Phase 3's policy fit.
    pub policy: FitReport,
    /// Phase 3's encoder fit.
    pub encoder: RegressionReport,
    /// The observation dims the encoder reads, when not all of them
    /// (`encoder_dims` or `encoder_inputs`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoder_dims: Option<Vec<usize>>,
    /// The search that chose them (`encoder_inputs` not `all`): every
    /// candidate set of observation dims with its p-value and held-out
    /// score (accuracy of the action, or R² of PA(A)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoder_search: Option<InvarianceReport>,
    /// Wall times.
    pub timings: Timings,
}

/// A trained IBC policy: the phase-3 encoder and the policy on its output.
#[derive(Debug, Clone)]
pub struct Trained {
    /// The policy network on PA(A).
    pub net: DensePolicyNet,
    /// `x -> PA(A)`.
    pub encoder: LatentEncoder,
    /// The record.
    pub report: IbcReport,
    /// The phase-1 model.
    pub model: NfIvae,
}

impl Trained {
    /// The policy's input map.
    pub fn input(&self) -> PolicyInput {
        PolicyInput::Latent(self.encoder.clone())
    }
}

/// Where the demonstrations' observations hold the true state: the first
/// `dims` dims of the un-entangled observation, which an entangled one
/// mixes by its orthogonal matrix (`x'[..n] = A x[..n]`, un-mixed by
/// [`EntangleInjection::unmix`]).
#[derive(Debug, Clone, PartialEq)]
pub struct TrueState {
    /// The number of true state dims.
    pub dims: usize,
    /// The entangling of the observation; `None` when not entangled.
    pub entangle: Option<EntangleInjection>,
}

impl TrueState {
    /// The true state of every row of `demos`, row-major `rows x dims`;
    /// `None` when the observation is too narrow for it (or the matrix).
    pub fn of(&self, demos: &Demonstrations) -> Option<Vec<f64>> {
        let (t, w) = (self.dims, demos.dim());
        let rows = demos.observations().chunks_exact(w);
        match &self.entangle {
            None if t <= w => Some(rows.flat_map(|row| row[..t].iter().map(|&v| f64::from(v))).collect()),
            Some(e) if t <= e.dim && e.dim <= w && e.matrix.len() == e.dim * e.dim => {
                let mut raw = vec![0.0f32; e.dim];
                let mut truth = Vec::with_capacity(demos.len() * t);
                for row in rows {
                    e.unmix(row, &mut raw);
                    truth.extend(raw[..t].iter().map(|&v| f64::from(v)));
                }
                Some(truth)
            }
            _ => None,
        }
    }
}

/// The MCC between the encoder means `[n, d]` and the true state, when it
/// is known and has at most `d` dims.
fn identifiability(demos: &Demonstrations, means: &[f64], d: usize, truth: Option<&TrueState>) -> Option<Mcc> {
    let truth = truth.filter(|t| t.dims <= d)?;
    mcc::mcc(means, d, &truth.of(demos)?, truth.dims)
}

/// The rows phase 2 tests: every row, or `phase2_rows` of them drawn from
/// the FCIT seed's stream, in row order.
fn phase2_rows(n: usize, config: &IbcConfig) -> Vec<usize> {
    let mut rows: Vec<usize> = (0..n).collect();
    if let Some(cap) = config.phase2_rows
        && cap < rows.len()
    {
        let mut rng = data::stream(config.parents.fcit.seed, STREAM_PHASE2_ROWS);
        data::shuffle(&mut rows, &mut rng);
        rows.truncate(cap);
        rows.sort_unstable();
    }
    rows
}

/// Runs IBC on `demos`. `truth`: where the true state is (for the
/// identifiability report and the oracle parents), when known;
/// `indicator`: the last observation dim is the environment indicator
/// (which an invariance search of the encoder's inputs leaves out).
///
/// `progress` sees three stages: phase 1's updates, phase 2 (one step: the
/// tests), and phase 3's policy and encoder updates together (they run on
/// two threads).
pub fn train(
    demos: &Demonstrations,
    config: &IbcConfig,
    truth: Option<&TrueState>,
    indicator: bool,
    progress: &dyn Progress,
) -> Result<Trained, LearnError> {
    config.validate()?;
    if config.discovery == Discovery::Oracle && truth.is_none() {
        return Err(no_true_state());
    }
    let start = Instant::now();

    // Phase 1: latents.
    progress.begin("IBC phase 1 (latents)", config.phase1.updates as u64);
    let (model, phase1) = nfivae::train(demos, &config.phase1, progress)?;
    let d = model.latent_dim();
    let means = model.means(demos)?;
    let identifiability = identifiability(demos, &means, d, truth);
    let phase1_seconds = start.elapsed().as_secs_f64();

    // Phase 2: the action's parents among the latents.
    let t2 = Instant::now();
    progress.begin("IBC phase 2 (parents)", 1);
    let (found, rows_tested, parents, invariance) = match &config.discovery {
        Discovery::Colliders => {
            let rows = phase2_rows(demos.len(), config);
            let sub_means: Vec<f64> = rows
                .iter()
                .flat_map(|&i| means[i * d..(i + 1) * d].iter().copied())
                .collect();
            let sub_actions: Vec<i64> = rows.iter().map(|&i| demos.actions()[i]).collect();
            let parents = parents::discover(&sub_means, d, &sub_actions, &config.parents)
                .map_err(|e| LearnError::Config(format!("phase 2: {e}")))?;
            (parents.parents.clone(), rows.len(), Some(parents), None)
        }
        Discovery::Invariance(search) => {
            let mut latents = Demonstrations::from_parts(
                d,
                demos.n_actions(),
                means.iter().map(|&v| v as f32).collect(),
                demos.actions().to_vec(),
                demos.env_labels().to_vec(),
            )?;
            if let Some(ids) = demos.trajectory_ids() {
                latents = latents.with_trajectory_ids(ids.to_vec())?;
            }
            let all: Vec<usize> = (0..d).collect();
            let found = icp::invariant_sets(&latents, &all, search)?;
            let chosen = found.chosen.clone().unwrap_or_default();
            let report = InvarianceReport::from(found);
            (chosen, report.rows, None, Some(report))
        }
        Discovery::Oracle => {
            let Some(m) = &identifiability else {
                return Err(no_true_state());
            };
            let mut latents = m.assignment.clone();
            latents.sort_unstable();
            (latents, 0, None, None)
        }
    };
    progress.advance(1);
    LearnError::check_interrupted(progress)?;
    let fallback = found.is_empty();
    let kept: Vec<usize> = if fallback { (0..d).collect() } else { found };
    let parent_scores = identifiability.as_ref().map(|m| ParentScores::new(&kept, m));
    let phase2_seconds = t2.elapsed().as_secs_f64();

    // Phase 3: the invariant policy on PA(A), and the encoder x -> PA(A).
    let t3 = Instant::now();
    let k = kept.len();
    let over_conditioning = match config.encoder_target {
        EncoderTarget::Means => None,
        EncoderTarget::MeansOverConditioning => Some(model.means_over_conditioning(demos)?),
    };
    let targets: Vec<f32> = over_conditioning
        .as_ref()
        .unwrap_or(&means)
        .chunks_exact(d)
        .flat_map(|row| kept.iter().map(move |&j| row[j] as f32))
        .collect();
    let x = standardize(demos.observations(), &model.x_mean, &model.x_scale);
    let candidates: Vec<usize> = (0..demos.dim() - usize::from(indicator && demos.dim() > 1)).collect();
    let encoder_search = match (&config.encoder_dims, &config.encoder_inputs) {
        (Some(_), _) | (None, EncoderInputs::All) => None,
        (None, EncoderInputs::Invariance(search)) => Some(icp::invariant_sets(demos, &candidates, search)?),
        (None, EncoderInputs::LatentInvariance(search)) => {
            Some(icp::invariant_sets_of(demos, &candidates, &targets, k, search)?)
        }
    };
    let encoder_dims = match (&config.encoder_dims, &encoder_search) {
        (Some(dims), _) => Some(dims.clone()),
        // No invariant set, or only the empty one: every dim, as IBC.
        (None, Some(found)) => found.chosen.clone().filter(|d| !d.is_empty()),
        (None, None) => None,
    };
    let encoder_search = encoder_search.map(InvarianceReport::from);
    progress.begin(
        "IBC phase 3 (policy, encoder)",
        (config.policy.total_updates() + config.encoder.updates) as u64,
    );
    let fit_encoder = || match &encoder_dims {
        None => fit_regression(&x, demos.dim(), &targets, k, &config.encoder, progress),
        Some(dims) => fit_regression_on(&x, demos.dim(), dims, &targets, k, &config.encoder, progress),
    };
    let (fitted, regression) = match config.policy_trained_on {
        // The policy and the encoder do not depend on each other: one thread each.
        PolicyTrainedOn::Latents => {
            let latent_demos = Demonstrations::from_parts(
                k,
                demos.n_actions(),
                targets.clone(),
                demos.actions().to_vec(),
                demos.env_labels().to_vec(),
            )?;
            rayon::join(
                || bc::fit(&latent_demos, &config.policy, &mut bc::Identity, progress),
                fit_encoder,
            )
        }
        PolicyTrainedOn::EncoderOutputs => {
            let (net, report) = fit_encoder()?;
            let encoded = Demonstrations::from_parts(
                k,
                demos.n_actions(),
                encode_rows(&net, &x, demos.dim()),
                demos.actions().to_vec(),
                demos.env_labels().to_vec(),
            )?;
            (
                bc::fit(&encoded, &config.policy, &mut bc::Identity, progress),
                Ok((net, report)),
            )
        }
    };
    let (fitted, (regression, encoder_report)) = (fitted?, regression?);
    let encoder = LatentEncoder::new(model.x_mean.clone(), model.x_scale.clone(), regression, kept.clone())
        .map_err(|e| LearnError::Config(format!("phase 3 encoder: {e}")))?;
    let phase3_seconds = t3.elapsed().as_secs_f64();

    Ok(Trained {
        net: fitted.net,
        encoder,
        report: IbcReport {
            phase1,
            phase2_rows: rows_tested,
            parents,
            invariance,
            kept,
            fallback,
            identifiability,
            parent_scores,
            policy: fitted.report,
            encoder: encoder_report,
            encoder_dims,
            encoder_search,
            timings: Timings {
                phase1: phase1_seconds,
                phase2: phase2_seconds,
                phase3: phase3_seconds,
                total: start.elapsed().as_secs_f64(),
            },
        },
        model,
    })
}

/// `g(x)` for every row of `x` (row-major, `dx` wide), row-major.
fn encode_rows(net: &DenseMlp, x: &[f32], dx: usize) -> Vec<f32> {
    let mut scratch = net.scratch();
    let mut out = Vec::with_capacity(x.len() / dx.max(1) * net.output_dim());
    for row in x.chunks_exact(dx.max(1)) {
        out.extend_from_slice(net.forward(row, &mut scratch));
    }
    out
}

fn no_true_state() -> LearnError {
    LearnError::Config(
        "oracle parents need the true state: demonstrations of a known task whose latents can be matched to it".into(),
    )
}

/// [`fit_regression`] on the columns `dims` of `x` alone, returned as an
/// MLP on all `dx` columns whose first layer gives the others zero weight
/// (so the policy file's encoder keeps its form).
fn fit_regression_on(
    x: &[f32],
    dx: usize,
    dims: &[usize],
    y: &[f32],
    dy: usize,
    config: &RegressionConfig,
    progress: &dyn Progress,
) -> Result<(DenseMlp, RegressionReport), LearnError> {
    if let Some(&d) = dims.iter().find(|&&d| d >= dx) {
        return Err(LearnError::Config(format!(
            "encoder_dims: dim {d} is out of range for {dx} observation dims"
        )));
    }
    let picked: Vec<f32> = x
        .chunks_exact(dx.max(1))
        .flat_map(|row| dims.iter().map(move |&d| row[d]))
        .collect();
    let (net, report) = fit_regression(&picked, dims.len(), y, dy, config, progress)?;
    let mut layers = net.layers().to_vec();
    let Some(first) = layers.first() else {
        return Err(LearnError::Config("phase 3 encoder: no layer".into()));
    };
    let mut weights = vec![0.0; dx * first.output];
    for (i, &d) in dims.iter().enumerate() {
        weights[d * first.output..(d + 1) * first.output]
            .copy_from_slice(&first.weights[i * first.output..(i + 1) * first.output]);
    }
    layers[0] = nn::DenseLayer {
        input: dx,
        output: first.output,
        weights,
        bias: first.bias.clone(),
    };
    let widened =
        DenseMlp::new(layers, net.activation()).map_err(|e| LearnError::Config(format!("phase 3 encoder: {e}")))?;
    Ok((widened, report))
}

/// Fits an MLP `x [n, dx] -> y [n, dy]` (row-major) by mean squared error;
/// each Adam update advances `progress` by one.
pub fn fit_regression(
    x: &[f32],
    dx: usize,
    y: &[f32],
    dy: usize,
    config: &RegressionConfig,
    progress: &dyn Progress,
) -> Result<(DenseMlp, RegressionReport), LearnError> {
    let n = y.len() / dy.max(1);
    if dx == 0 || dy == 0 || n == 0 || x.len() != n * dx || y.len() != n * dy {
        return Err(LearnError::Data(format!(
            "regression: {} inputs of width {dx} and {} targets of width {dy} do not line up",
            x.len(),
            y.len()
        )));
    }
    let device = nn::cpu().autodiff();
    let mut init_rng = data::stream(config.seed, STREAM_ENCODER_INIT);
    let mut net = Mlp::init(dx, dy, &config.net, &mut init_rng, &device)?;
    let mut optimizer = AdamConfig::new().init();
    let xt = Tensor::<2>::from_data(TensorData::new(x.to_vec(), [n, dx]), &device);
    let yt = Tensor::<2>::from_data(TensorData::new(y.to_vec(), [n, dy]), &device);
    let mut sampler = BatchSampler::new((0..n as u32).collect(), data::stream(config.seed, STREAM_ENCODER_BATCH));
    let mut idx = Vec::with_capacity(config.batch_size);
    let log_every = (config.updates / 20).max(1);
    let mut losses = Vec::new();
    let mut sum = 0.0;
    for u in 0..config.updates {
        sampler.fill(config.batch_size, &mut idx);
        let rows = Tensor::<1, burn::tensor::Int>::from_data(TensorData::new(idx.clone(), [idx.len()]), &device);
        let pred = net.forward(xt.clone().select(0, rows.clone()));
        let loss = (pred - yt.clone().select(0, rows)).powi_scalar(2).mean().reshape([1]);
        sum += scalar(loss.clone().detach())?;
        let grads = GradientsParams::from_grads(loss.backward(), &net);
        net = optimizer.step(config.learning_rate, net, grads);
        progress.advance(1);
        LearnError::check_interrupted(progress)?;
        if (u + 1) % log_every == 0 || u + 1 == config.updates {
            losses.push(RegressionPoint {
                update: u + 1,
                mse: sum / (u % log_every + 1) as f64,
            });
            sum = 0.0;
        }
    }
    let net = net.valid();
    let plain = nn::cpu();
    let pred = net.forward(Tensor::from_data(TensorData::new(x.to_vec(), [n, dx]), &plain));
    let target = Tensor::<2>::from_data(TensorData::new(y.to_vec(), [n, dy]), &plain);
    let final_mse = scalar((pred - target.clone()).powi_scalar(2).mean().reshape([1]))?;
    let variance = scalar((target.clone() - target.mean_dim(0)).powi_scalar(2).mean().reshape([1]))?;
    let r2 = if variance > 0.0 {
        1.0 - final_mse / variance
    } else {
        0.0
    };
    Ok((net.to_dense()?, RegressionReport { losses, final_mse, r2 }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::Silent;

    #[test]
    fn parent_scores_count_the_assigned_latents() {
        let m = Mcc {
            mcc: 0.9,
            assignment: vec![3, 0],
            correlations: vec![0.9, 0.9],
        };
        let s = ParentScores::new(&[0, 1, 2], &m);
        assert_eq!(s.true_latents, vec![0, 3]);
        assert!((s.precision - 1.0 / 3.0).abs() < 1e-12);
        assert!((s.recall - 0.5).abs() < 1e-12);
        let none = ParentScores::new(&[], &m);
        assert_eq!((none.precision, none.recall), (0.0, 0.0));
    }

    #[test]
    fn an_encoder_on_some_dims_ignores_the_others() {
        let mut rng = ibc_envs::Pcg64::from_seed(4);
        let n = 200;
        let x: Vec<f32> = (0..3 * n).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
        let y: Vec<f32> = x.chunks_exact(3).map(|r| r[0] - r[2]).collect();
        let config = RegressionConfig {
            updates: 200,
            ..RegressionConfig::default()
        };
        let (net, _) = fit_regression_on(&x, 3, &[2, 0], &y, 1, &config, &Silent).unwrap();
        assert_eq!(net.input_dim(), 3);
        let picked: Vec<f32> = x.chunks_exact(3).flat_map(|r| [r[2], r[0]]).collect();
        let (narrow, _) = fit_regression(&picked, 2, &y, 1, &config, &Silent).unwrap();
        let mut scratch = net.scratch();
        let mut small_scratch = narrow.scratch();
        for row in x.chunks_exact(3).take(20) {
            let wide = net.forward(row, &mut scratch).to_vec();
            let mut moved = row.to_vec();
            moved[1] += 3.0;
            assert_eq!(net.forward(&moved, &mut scratch), &wide[..], "dim 1 is not read");
            let small = narrow.forward(&[row[2], row[0]], &mut small_scratch);
            assert!((small[0] - wide[0]).abs() < 1e-5, "{} vs {}", small[0], wide[0]);
        }
        assert!(fit_regression_on(&x, 3, &[3], &y, 1, &config, &Silent).is_err());
    }

    #[test]
    fn regression_fits_a_smooth_map() {
        // y = [sin(x0), x0 * x1] on 400 rows: R^2 close to 1 after 1500 updates.
        let mut rng = ibc_envs::Pcg64::from_seed(3);
        let n = 400;
        let x: Vec<f32> = (0..2 * n).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
        let y: Vec<f32> = x.chunks_exact(2).flat_map(|r| [r[0].sin(), r[0] * r[1]]).collect();
        let config = RegressionConfig {
            updates: 1500,
            ..RegressionConfig::default()
        };
        let (net, report) = fit_regression(&x, 2, &y, 2, &config, &Silent).unwrap();
        assert_eq!((net.input_dim(), net.output_dim()), (2, 2));
        assert!(report.r2 > 0.95, "R^2 {}", report.r2);
        assert!(report.final_mse < report.losses[0].mse, "{report:?}");
        assert!(fit_regression(&x, 3, &y, 2, &config, &Silent).is_err());
    }
}
