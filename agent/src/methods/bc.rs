//! Behavioral cloning (BC), BC with the IRMv1 penalty (BC+IRMv1) and BC with
//! the V-REx penalty, with the paper's network and hyperparameters
//! (`docs/reproduce.md`).
//!
//! Readable top to bottom in [`fit`]:
//!
//! 1. initialize the policy network of [`PolicyNetConfig`] from the seed;
//! 2. every update draws a minibatch: BC one batch from all rows; BC+IRMv1
//!    one batch *per training environment*, because the penalty is a
//!    per-environment quantity;
//! 3. BC minimizes the cross-entropy of the expert's action. With a penalty
//!    ([`IrmConfig`]), the loss is the risks `R^e` of the environments plus
//!    `lambda` times a penalty `P`, plus `l2 * ||theta||^2`, with `lambda` at
//!    `pre_anneal_weight` until `anneal_updates` and `penalty_weight` after.
//!    The penalty ([`PenaltyKind`]) is IRMv1's (Arjovsky et al. 2019: the
//!    squared derivative of `R^e(w * logits)` in `w` at 1, in closed form for
//!    cross-entropy: [`irm_scale_gradient`]) or V-REx's (Krueger et al. 2021:
//!    the variance of the `R^e` over environments). The schedule
//!    ([`PenaltySchedule`]) is the reference code's (`sum_e R^e + lambda *
//!    sum_e P^e`, the whole loss divided by `lambda` when `lambda > 1`) or
//!    DomainBed's (`mean_e R^e + lambda * mean_e P^e`, never divided, Adam
//!    re-created at the anneal step, IRMv1's penalty the product of the two
//!    half-batch derivatives);
//! 4. one Adam step; the loss is logged every `log_every` updates.
//!
//! A penalty may also choose its weight and anneal step from a grid by
//! training-domain validation ([`GridSelection`], DomainBed's model
//! selection): every grid point trains on the first 80% of each training
//! environment's rows, the one with the best mean accuracy on the held-out
//! rest is the result. No evaluation environment is read.
//!
//! The same loop trains CCIL's graph-parameterized policy
//! ([`crate::methods::ccil`]), whose input is a masked copy of the observation.
//!
//! Determinism: initialization, minibatches and masks come from separate
//! streams of the one seed and burn's Flex backend runs on one thread, so
//! a seed fixes the trained weights bit for bit.

use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Int, Tensor};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::data::{self, BatchSampler, Demonstrations, DeviceTable, LearnError};
use crate::nn::{self, DensePolicyNet, PolicyNet, PolicyNetConfig, cross_entropy, irm_scale_gradient, scalar};
use crate::progress::{Progress, Silent};

/// Seed stream of the initial weights.
pub const STREAM_INIT: u128 = 0x696e_6974;
/// Seed stream of the minibatches.
pub const STREAM_BATCH: u128 = 0x6261_7463;

/// Which invariance penalty the loss adds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PenaltyKind {
    /// IRMv1 (Arjovsky et al. 2019): the squared derivative of each
    /// environment's risk in a scale of the logits.
    #[default]
    Irmv1,
    /// V-REx (Krueger et al. 2021): the variance of the environments' risks.
    Vrex,
}

impl PenaltyKind {
    fn is_irmv1(&self) -> bool {
        *self == PenaltyKind::Irmv1
    }
}

/// How the loss combines the environments' risks and penalties, and what
/// happens at the anneal step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PenaltySchedule {
    /// Arjovsky et al.'s code (the paper's reference): summed risks and
    /// penalties, the loss divided by the weight when it exceeds 1 (with
    /// `rescale`), one Adam throughout.
    #[default]
    Reference,
    /// DomainBed (Gulrajani and Lopez-Paz 2021): mean risk and mean
    /// penalty, never divided, Adam re-created at `anneal_updates` (the
    /// gradient's scale jumps there), and IRMv1's penalty the product of
    /// the derivatives on the two halves of each environment's minibatch
    /// (an unbiased estimate of the squared derivative).
    #[serde(rename = "domainbed")]
    DomainBed,
}

impl PenaltySchedule {
    fn is_reference(&self) -> bool {
        *self == PenaltySchedule::Reference
    }

    /// The name in configurations and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            PenaltySchedule::Reference => "reference",
            PenaltySchedule::DomainBed => "domainbed",
        }
    }
}

impl std::str::FromStr for PenaltySchedule {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        [PenaltySchedule::Reference, PenaltySchedule::DomainBed]
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| format!("unknown penalty schedule {s:?} (reference or domainbed)"))
    }
}

/// Training-domain validation (DomainBed's model selection) over a grid of
/// penalty weights and anneal steps: every pair trains on the first
/// `1 - holdout` of each training environment's rows (in recorded order,
/// so whole trajectories where there are several), and the pair with the
/// best mean held-out accuracy over the training environments is the
/// result, its model the one trained on the kept rows (as DomainBed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridSelection {
    /// Candidate `penalty_weight`s.
    pub penalty_weights: Vec<f64>,
    /// Candidate `anneal_updates`.
    pub anneal_updates: Vec<usize>,
    /// Share of each training environment's rows held out (the last ones).
    pub holdout: f64,
}

impl Default for GridSelection {
    /// DomainBed's 20% hold-out; weights and anneal steps spanning
    /// DomainBed's random-search ranges (`10^[-1, 5]` and `10^[0, 4]`) at
    /// the paper's 10,000 updates.
    fn default() -> Self {
        Self {
            penalty_weights: vec![1.0, 1e2, 1e4],
            anneal_updates: vec![500, 5000],
            holdout: 0.2,
        }
    }
}

/// An invariance penalty and its schedule (defaults: the reference's
/// IRMv1 values).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IrmConfig {
    /// Penalty weight from `anneal_updates` on.
    pub penalty_weight: f64,
    /// Penalty weight before `anneal_updates`.
    pub pre_anneal_weight: f64,
    /// The update at which the weight switches.
    pub anneal_updates: usize,
    /// Weight of the squared L2 norm of all parameters in the loss.
    pub l2: f64,
    /// Divide the loss by the penalty weight when it exceeds 1 (the
    /// reference schedule only).
    pub rescale: bool,
    /// The penalty (left out of the JSON when IRMv1's, so configurations
    /// written before V-REx keep their bytes and job hashes).
    #[serde(skip_serializing_if = "PenaltyKind::is_irmv1")]
    pub kind: PenaltyKind,
    /// The schedule (left out of the JSON when the reference's).
    #[serde(skip_serializing_if = "PenaltySchedule::is_reference")]
    pub schedule: PenaltySchedule,
    /// Choose `penalty_weight` and `anneal_updates` by training-domain
    /// validation (left out of the JSON when absent).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub selection: Option<Box<GridSelection>>,
}

impl Default for IrmConfig {
    fn default() -> Self {
        Self {
            penalty_weight: 1e4,
            pre_anneal_weight: 1.0,
            anneal_updates: 5000,
            l2: 1e-3,
            rescale: true,
            kind: PenaltyKind::Irmv1,
            schedule: PenaltySchedule::Reference,
            selection: None,
        }
    }
}

impl IrmConfig {
    /// Moves the anneal step, and the selection grid's, to the same
    /// fraction of a training loop of `to` updates as it is of one of
    /// `from` (integer arithmetic, rounding down).
    pub fn rescale_anneal(&mut self, from: usize, to: usize) {
        let from = from.max(1);
        self.anneal_updates = self.anneal_updates * to / from;
        if let Some(grid) = &mut self.selection {
            for a in &mut grid.anneal_updates {
                *a = *a * to / from;
            }
        }
    }

    /// DomainBed's defaults for `kind` (its `irm_lambda` 1e2 and
    /// `vrex_lambda` 1e1, anneal at 500, no weight decay), with the
    /// default grid selection.
    pub fn domainbed(kind: PenaltyKind) -> Self {
        Self {
            penalty_weight: match kind {
                PenaltyKind::Irmv1 => 1e2,
                PenaltyKind::Vrex => 1e1,
            },
            pre_anneal_weight: 1.0,
            anneal_updates: 500,
            l2: 0.0,
            rescale: false,
            kind,
            schedule: PenaltySchedule::DomainBed,
            selection: Some(Box::default()),
        }
    }

    /// The penalty weight at update `u` (0-based).
    pub fn weight_at(&self, u: usize) -> f64 {
        if u >= self.anneal_updates {
            self.penalty_weight
        } else {
            self.pre_anneal_weight
        }
    }

    /// Checks the values.
    fn validate(&self) -> Result<(), LearnError> {
        for (name, v) in [
            ("penalty_weight", self.penalty_weight),
            ("pre_anneal_weight", self.pre_anneal_weight),
            ("l2", self.l2),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(LearnError::Config(format!(
                    "irm.{name} must be finite and non-negative, got {v}"
                )));
            }
        }
        if self.schedule == PenaltySchedule::DomainBed && self.rescale {
            return Err(LearnError::Config(
                "irm.rescale divides the loss in the reference schedule only: the DomainBed schedule needs \
                 rescale false"
                    .into(),
            ));
        }
        if let Some(grid) = &self.selection {
            if grid.penalty_weights.is_empty() || grid.anneal_updates.is_empty() {
                return Err(LearnError::Config(
                    "irm.selection needs at least one penalty weight and one anneal step".into(),
                ));
            }
            if let Some(w) = grid.penalty_weights.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
                return Err(LearnError::Config(format!(
                    "irm.selection.penalty_weights must be finite and non-negative, got {w}"
                )));
            }
            if !(grid.holdout > 0.0 && grid.holdout < 1.0) {
                return Err(LearnError::Config(format!(
                    "irm.selection.holdout must be in (0, 1), got {}",
                    grid.holdout
                )));
            }
        }
        Ok(())
    }
}

/// Whether and how a training loop adds the IRMv1 penalty: the type of
/// [`BcConfig::irm`]. [`NoIrm`] (plain BC, CCIL: JSON `null` only),
/// [`IrmConfig`] (BC+IRMv1: always a penalty) or `Option<IrmConfig>` (IBC's
/// phase-3 policy, either), so a configuration cannot name a penalty its
/// method does not take.
pub trait IrmSetting: std::fmt::Debug + Clone + PartialEq + Default + Serialize + DeserializeOwned {
    /// The penalty, if any.
    fn penalty(&self) -> Option<&IrmConfig>;
    /// The penalty, if any, to change its values.
    fn penalty_mut(&mut self) -> Option<&mut IrmConfig>;
}

/// No IRMv1 penalty. Serializes as JSON `null` and reads only `null`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NoIrm;

impl Serialize for NoIrm {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_none()
    }
}

impl<'de> Deserialize<'de> for NoIrm {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        match Option::<serde::de::IgnoredAny>::deserialize(deserializer)? {
            None => Ok(NoIrm),
            Some(_) => Err(serde::de::Error::custom(
                "this method trains without the IRMv1 penalty: irm must be null",
            )),
        }
    }
}

impl IrmSetting for NoIrm {
    fn penalty(&self) -> Option<&IrmConfig> {
        None
    }
    fn penalty_mut(&mut self) -> Option<&mut IrmConfig> {
        None
    }
}

impl IrmSetting for IrmConfig {
    fn penalty(&self) -> Option<&IrmConfig> {
        Some(self)
    }
    fn penalty_mut(&mut self) -> Option<&mut IrmConfig> {
        Some(self)
    }
}

/// V-REx's penalty: an [`IrmConfig`] whose `kind` is V-REx. Its JSON is
/// an `IrmConfig`'s, `kind` optional (`"vrex"` when given), so `{"irm":
/// {"penalty_weight": 10}}` configures V-REx under `--method vrex`.
#[derive(Debug, Clone, PartialEq)]
pub struct VrexPenalty(pub IrmConfig);

impl Default for VrexPenalty {
    /// The reference schedule's values with V-REx's penalty.
    fn default() -> Self {
        Self(IrmConfig {
            kind: PenaltyKind::Vrex,
            ..IrmConfig::default()
        })
    }
}

impl Serialize for VrexPenalty {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.0.serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for VrexPenalty {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        super::with_fixed_field(
            deserializer,
            "kind",
            serde_json::Value::from("vrex"),
            |kind| kind == "vrex",
            "this method's penalty is V-REx's: kind must be \"vrex\"",
        )
        .map(VrexPenalty)
    }
}

impl IrmSetting for VrexPenalty {
    fn penalty(&self) -> Option<&IrmConfig> {
        Some(&self.0)
    }
    fn penalty_mut(&mut self) -> Option<&mut IrmConfig> {
        Some(&mut self.0)
    }
}

impl IrmSetting for Option<IrmConfig> {
    fn penalty(&self) -> Option<&IrmConfig> {
        self.as_ref()
    }
    fn penalty_mut(&mut self) -> Option<&mut IrmConfig> {
        self.as_mut()
    }
}

/// Every hyperparameter of BC and BC+IRMv1; `I` says whether the loop adds
/// the IRMv1 penalty ([`IrmSetting`]): plain BC is `BcConfig<NoIrm>`,
/// BC+IRMv1 `BcConfig<IrmConfig>`, and the default `BcConfig` may have
/// either (IBC's phase-3 policy).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, bound = "I: IrmSetting")]
pub struct BcConfig<I = Option<IrmConfig>> {
    /// The policy network.
    pub net: PolicyNetConfig,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Minibatch size (per environment with IRM).
    pub batch_size: usize,
    /// Number of Adam updates.
    pub updates: usize,
    /// The one seed of initialization and minibatches.
    pub seed: u64,
    /// The IRMv1 penalty (none: plain BC).
    pub irm: I,
    /// Updates between two loss log entries.
    pub log_every: usize,
}

impl<I: IrmSetting> Default for BcConfig<I> {
    /// The paper's hyperparameters (`docs/reproduce.md`): Adam 1e-3, batch
    /// 64, 10k updates; `I`'s default penalty (none for `Option`, the
    /// reference IRMv1 penalty for [`IrmConfig`]).
    fn default() -> Self {
        Self {
            net: PolicyNetConfig::default(),
            learning_rate: 1e-3,
            batch_size: 64,
            updates: 10_000,
            seed: 0,
            irm: I::default(),
            log_every: 100,
        }
    }
}

impl BcConfig<IrmConfig> {
    /// The defaults with the reference IRMv1 penalty.
    pub fn irm() -> Self {
        Self::default()
    }
}

impl BcConfig<VrexPenalty> {
    /// The defaults with V-REx's penalty on the reference schedule.
    pub fn vrex() -> Self {
        Self::default()
    }
}

impl<I: IrmSetting> BcConfig<I> {
    /// The same loop with the penalty held as an `Option` (what IBC's
    /// phase-3 policy takes).
    pub fn into_optional(self) -> BcConfig {
        BcConfig {
            net: self.net,
            learning_rate: self.learning_rate,
            batch_size: self.batch_size,
            updates: self.updates,
            seed: self.seed,
            irm: self.irm.penalty().cloned(),
            log_every: self.log_every,
        }
    }

    /// Adam updates of a whole run: `updates`, times the grid points of a
    /// training-domain validation.
    pub fn total_updates(&self) -> usize {
        let points = self
            .irm
            .penalty()
            .and_then(|irm| irm.selection.as_deref())
            .map_or(1, |g| g.penalty_weights.len() * g.anneal_updates.len());
        self.updates * points
    }

    /// Checks the values.
    pub fn validate(&self) -> Result<(), LearnError> {
        self.net.validate()?;
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return Err(LearnError::Config(format!(
                "learning_rate must be positive, got {}",
                self.learning_rate
            )));
        }
        if self.batch_size == 0 || self.updates == 0 || self.log_every == 0 {
            return Err(LearnError::Config(
                "batch_size, updates and log_every must be positive".into(),
            ));
        }
        if self.batch_size > crate::data::MAX_BATCH_SIZE {
            return Err(LearnError::Config(format!(
                "batch_size must be at most {}, got {}",
                crate::data::MAX_BATCH_SIZE,
                self.batch_size
            )));
        }
        if let Some(irm) = self.irm.penalty() {
            irm.validate()?;
            if irm.kind == PenaltyKind::Irmv1 && irm.schedule == PenaltySchedule::DomainBed && self.batch_size < 2 {
                return Err(LearnError::Config(
                    "the DomainBed schedule splits each minibatch in two halves: batch_size must be at least 2".into(),
                ));
            }
        }
        Ok(())
    }
}

/// The loss over one logging interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LossPoint {
    /// Updates done at the end of the interval.
    pub update: usize,
    /// Mean cross-entropy (summed over environments with IRM).
    pub risk: f64,
    /// Mean IRMv1 penalty (0 without IRM).
    pub penalty: f64,
}

/// What a training run did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// Training rows.
    pub rows: usize,
    /// Training environments.
    pub envs: Vec<u32>,
    /// Adam updates.
    pub updates: usize,
    /// The loss log.
    pub losses: Vec<LossPoint>,
    /// Accuracy of the greedy action on the training rows at the end.
    pub train_accuracy: f64,
    /// Wall time in seconds (machine-dependent).
    pub wall_seconds: f64,
    /// The training-domain validation that chose the penalty's weight and
    /// anneal step, when the configuration asks for one (the fields above
    /// are then the chosen run's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub selection: Option<GridReport>,
}

/// One grid point of a training-domain validation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridPoint {
    /// Its penalty weight.
    pub penalty_weight: f64,
    /// Its anneal step.
    pub anneal_updates: usize,
    /// Held-out accuracy in each training environment, in the order of
    /// [`FitReport::envs`].
    pub held_out_accuracy: Vec<f64>,
    /// Their mean: the selection's criterion.
    pub mean_held_out_accuracy: f64,
    /// Accuracy on the rows it trained on.
    pub train_accuracy: f64,
}

/// What a training-domain validation did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridReport {
    /// Share of each training environment's rows held out.
    pub holdout: f64,
    /// Rows trained on and rows held out, over all environments.
    pub rows_kept: usize,
    /// Rows held out.
    pub rows_held_out: usize,
    /// Every grid point, weights outer, anneal steps inner.
    pub points: Vec<GridPoint>,
    /// Index of the chosen point in `points` (the best mean held-out
    /// accuracy; the first on ties).
    pub chosen: usize,
}

/// A trained policy network and its record.
#[derive(Debug, Clone, PartialEq)]
pub struct Fitted {
    /// The network.
    pub net: DensePolicyNet,
    /// The record.
    pub report: FitReport,
}

/// The input the network sees for a minibatch of observations: the
/// observations themselves (BC) or a transformation drawn per batch (CCIL's
/// masks). Its width is `input_dim`.
pub trait InputMap {
    /// Network input width for observations of width `obs_dim`.
    fn input_dim(&self, obs_dim: usize) -> usize;
    /// The network input of a batch `[n, obs_dim]`.
    fn apply(&mut self, obs: Tensor<2>, device: &Device) -> Tensor<2>;
    /// The input of the accuracy pass (deterministic).
    fn apply_eval(&mut self, obs: Tensor<2>, device: &Device) -> Tensor<2>;
}

/// The observation as it is.
#[derive(Debug, Clone, Copy, Default)]
pub struct Identity;

impl InputMap for Identity {
    fn input_dim(&self, obs_dim: usize) -> usize {
        obs_dim
    }
    fn apply(&mut self, obs: Tensor<2>, _device: &Device) -> Tensor<2> {
        obs
    }
    fn apply_eval(&mut self, obs: Tensor<2>, _device: &Device) -> Tensor<2> {
        obs
    }
}

/// Trains BC (or BC+IRMv1 when `config.irm` has a penalty) on `demos`.
pub fn train(demos: &Demonstrations, config: &BcConfig) -> Result<Fitted, LearnError> {
    fit(demos, config, &mut Identity, &Silent)
}

/// One sampler over all rows (BC) or one per training environment
/// (BC+IRMv1), each from its stream of the seed.
fn samplers(demos: &Demonstrations, config: &BcConfig) -> Vec<BatchSampler> {
    let batch_rng = data::stream(config.seed, STREAM_BATCH);
    match config.irm {
        None => vec![BatchSampler::new((0..demos.len() as u32).collect(), batch_rng)],
        Some(_) => demos
            .env_indices()
            .iter()
            .enumerate()
            .map(|(i, &e)| {
                let rng = data::stream(config.seed, STREAM_BATCH + 1 + i as u128);
                BatchSampler::new(demos.rows_of_env(e), rng)
            })
            .collect(),
    }
}

/// The penalty of one environment's minibatch, before the schedule
/// combines the environments: IRMv1's squared derivative (DomainBed: the
/// product of the two halves' derivatives); nothing for V-REx, whose
/// penalty is over the risks ([`combine`]).
fn env_penalty(irm: &IrmConfig, logits: Tensor<2>, actions: Tensor<2, Int>) -> Option<Tensor<1>> {
    match (irm.kind, irm.schedule) {
        (PenaltyKind::Vrex, _) => None,
        (PenaltyKind::Irmv1, PenaltySchedule::Reference) => Some(irm_scale_gradient(logits, actions).powi_scalar(2)),
        (PenaltyKind::Irmv1, PenaltySchedule::DomainBed) => {
            let n = logits.dims()[0];
            let half = n / 2;
            let first = irm_scale_gradient(logits.clone().narrow(0, 0, half), actions.clone().narrow(0, 0, half));
            let second = irm_scale_gradient(logits.narrow(0, half, n - half), actions.narrow(0, half, n - half));
            Some(first * second)
        }
    }
}

/// The penalized loss at update `u` from each environment's risk and
/// penalty (module docs), and the risk and penalty to log.
fn combine(
    irm: &IrmConfig,
    u: usize,
    risks: &[Tensor<1>],
    penalties: &[Tensor<1>],
    net: &PolicyNet,
) -> Result<(Tensor<1>, Tensor<1>, Tensor<1>), LearnError> {
    let n_envs = risks.len() as f64;
    let Some(summed) = risks.iter().cloned().reduce(|a, b| a + b) else {
        return Err(LearnError::Data("no environment to train on".into()));
    };
    let penalty = match irm.kind {
        PenaltyKind::Irmv1 => {
            let total = penalties
                .iter()
                .cloned()
                .reduce(|a, b| a + b)
                .unwrap_or_else(|| summed.zeros_like());
            match irm.schedule {
                PenaltySchedule::Reference => total,
                PenaltySchedule::DomainBed => total.div_scalar(n_envs),
            }
        }
        // Variance over the environments (the population variance, as
        // DomainBed and Krueger et al. compute it).
        PenaltyKind::Vrex => {
            let mean = summed.clone().div_scalar(n_envs);
            risks
                .iter()
                .map(|r| (r.clone() - mean.clone()).powi_scalar(2))
                .reduce(|a, b| a + b)
                .unwrap_or_else(|| summed.zeros_like())
                .div_scalar(n_envs)
        }
    };
    let risk = match irm.schedule {
        PenaltySchedule::Reference => summed,
        PenaltySchedule::DomainBed => summed.div_scalar(n_envs),
    };
    let w = irm.weight_at(u);
    // The L2 term is part of the loss, so the reference's rescaling below
    // scales it too (as in Arjovsky et al.'s code).
    let mut loss = risk.clone() + penalty.clone().mul_scalar(w);
    if irm.l2 > 0.0 {
        loss = loss + net.squared_norm().mul_scalar(irm.l2);
    }
    if irm.schedule == PenaltySchedule::Reference && irm.rescale && w > 1.0 {
        loss = loss.div_scalar(w);
    }
    Ok((loss, risk, penalty))
}

/// How many rows of `table` the greedy action of `trained` gets right.
fn correct_actions(trained: &PolicyNet, input: &mut dyn InputMap, table: &DeviceTable) -> Result<i64, LearnError> {
    let logits = trained.forward(input.apply_eval(table.obs.clone().inner(), &nn::cpu()));
    let predicted = logits.argmax(1);
    let correct = predicted.equal(table.actions.clone().inner()).int().sum();
    Ok(correct
        .try_into_data()
        .map_err(|e| nn::NnError::Backend(e.to_string()))?
        .iter::<i64>()
        .next()
        .unwrap_or(0))
}

/// The training loop of BC, BC+IRMv1, V-REx and CCIL (module docs), on a
/// configuration whose penalty is an `Option` ([`BcConfig::into_optional`]
/// makes one of any other). Each Adam update advances `progress` by one
/// ([`BcConfig::total_updates`] in all); the caller announces the stage.
pub fn fit(
    demos: &Demonstrations,
    config: &BcConfig,
    input: &mut dyn InputMap,
    progress: &dyn Progress,
) -> Result<Fitted, LearnError> {
    config.validate()?;
    match config.irm.as_ref().and_then(|irm| irm.selection.as_deref()) {
        Some(grid) => fit_selected(demos, config, grid, input, progress),
        None => fit_once(demos, config, input, progress),
    }
}

/// One training run with the configuration's weight and anneal step.
fn fit_once(
    demos: &Demonstrations,
    config: &BcConfig,
    input: &mut dyn InputMap,
    progress: &dyn Progress,
) -> Result<Fitted, LearnError> {
    let start = Instant::now();
    let device = nn::cpu().autodiff();
    let mut init_rng = data::stream(config.seed, STREAM_INIT);
    let init = DensePolicyNet::init(
        input.input_dim(demos.dim()),
        demos.n_actions(),
        &config.net,
        &mut init_rng,
    )?;
    let mut net = PolicyNet::from_dense(&init, &device)?;
    let mut optimizer = AdamConfig::new().init();

    let table = DeviceTable::new(demos, &device);
    let mut samplers = samplers(demos, config);
    if samplers.is_empty() {
        return Err(LearnError::Data("no rows to train on".into()));
    }
    let mut idx = Vec::with_capacity(config.batch_size);
    let mut risks = Vec::with_capacity(samplers.len());
    let mut penalties = Vec::with_capacity(samplers.len());
    let mut losses = Vec::with_capacity(config.updates / config.log_every + 1);
    let (mut risk_sum, mut penalty_sum) = (0.0, 0.0);

    for u in 0..config.updates {
        for sampler in &mut samplers {
            sampler.fill(config.batch_size, &mut idx);
            let (x, a) = table.rows(&idx, &device);
            let logits = net.forward(input.apply(x, &device));
            risks.push(cross_entropy(logits.clone(), a.clone()));
            if let Some(p) = config.irm.as_ref().and_then(|irm| env_penalty(irm, logits, a)) {
                penalties.push(p);
            }
        }
        let loss = match &config.irm {
            Some(irm) => {
                if irm.schedule == PenaltySchedule::DomainBed && u == irm.anneal_updates {
                    // DomainBed: Adam's moments belong to the gradient
                    // scale before the weight's jump.
                    optimizer = AdamConfig::new().init();
                }
                let (loss, risk, penalty) = combine(irm, u, &risks, &penalties, &net)?;
                risks.clear();
                penalties.clear();
                risk_sum += scalar(risk.detach())?;
                penalty_sum += scalar(penalty.detach())?;
                loss
            }
            None => {
                let Some(risk) = risks.pop() else {
                    return Err(LearnError::Data("no rows to train on".into()));
                };
                risk_sum += scalar(risk.clone().detach())?;
                risk
            }
        };
        let grads = GradientsParams::from_grads(loss.backward(), &net);
        net = optimizer.step(config.learning_rate, net, grads);
        progress.advance(1);
        LearnError::check_interrupted(progress)?;

        if (u + 1) % config.log_every == 0 || u + 1 == config.updates {
            let span = (u % config.log_every + 1) as f64;
            losses.push(LossPoint {
                update: u + 1,
                risk: risk_sum / span,
                penalty: penalty_sum / span,
            });
            risk_sum = 0.0;
            penalty_sum = 0.0;
        }
    }

    let trained = net.valid();
    let correct = correct_actions(&trained, input, &table)?;
    Ok(Fitted {
        net: trained.to_dense()?,
        report: FitReport {
            rows: demos.len(),
            envs: demos.env_indices().to_vec(),
            updates: config.updates,
            losses,
            train_accuracy: correct as f64 / demos.len() as f64,
            wall_seconds: start.elapsed().as_secs_f64(),
            selection: None,
        },
    })
}

/// Training-domain validation ([`GridSelection`]): one run per grid point on
/// the kept rows, the best mean held-out accuracy wins.
fn fit_selected(
    demos: &Demonstrations,
    config: &BcConfig,
    grid: &GridSelection,
    input: &mut dyn InputMap,
    progress: &dyn Progress,
) -> Result<Fitted, LearnError> {
    let start = Instant::now();
    let (kept, held) = demos.split_tail(grid.holdout)?;
    // Each training environment's held-out rows, uploaded once for all
    // grid points.
    let held_by_env = held
        .env_indices()
        .iter()
        .map(|&e| {
            let rows = held.select_rows(&held.rows_of_env(e))?;
            Ok((DeviceTable::new(&rows, &nn::cpu()), rows.len()))
        })
        .collect::<Result<Vec<_>, LearnError>>()?;
    let mut points: Vec<GridPoint> = Vec::with_capacity(grid.penalty_weights.len() * grid.anneal_updates.len());
    let mut best: Option<(usize, Fitted)> = None;
    for &penalty_weight in &grid.penalty_weights {
        for &anneal_updates in &grid.anneal_updates {
            let mut point = config.clone();
            if let Some(irm) = point.irm.as_mut() {
                irm.penalty_weight = penalty_weight;
                irm.anneal_updates = anneal_updates;
                irm.selection = None;
            }
            let fitted = fit_once(&kept, &point, input, progress)?;
            let dense = PolicyNet::from_dense(&fitted.net, &nn::cpu())?;
            let held_out_accuracy = held_by_env
                .iter()
                .map(|(table, n)| Ok(correct_actions(&dense, input, table)? as f64 / *n as f64))
                .collect::<Result<Vec<f64>, LearnError>>()?;
            let mean = held_out_accuracy.iter().sum::<f64>() / held_out_accuracy.len() as f64;
            let better = best
                .as_ref()
                .is_none_or(|(i, _)| mean > points[*i].mean_held_out_accuracy);
            points.push(GridPoint {
                penalty_weight,
                anneal_updates,
                held_out_accuracy,
                mean_held_out_accuracy: mean,
                train_accuracy: fitted.report.train_accuracy,
            });
            if better {
                best = Some((points.len() - 1, fitted));
            }
        }
    }
    let Some((chosen, mut fitted)) = best else {
        return Err(LearnError::Config("irm.selection has an empty grid".into()));
    };
    fitted.report.wall_seconds = start.elapsed().as_secs_f64();
    fitted.report.selection = Some(GridReport {
        holdout: grid.holdout,
        rows_kept: kept.len(),
        rows_held_out: held.len(),
        points,
        chosen,
    });
    Ok(fitted)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ibc_envs::Pcg64;

    /// Two separable clusters: action = [x0 > 0].
    fn clusters(n: usize, seed: u64) -> Demonstrations {
        let mut rng = Pcg64::from_seed(seed);
        let mut obs = Vec::new();
        let mut actions = Vec::new();
        for _ in 0..n {
            let a = rng.integers(0, 2);
            let x0 = if a == 1 { 1.0 } else { -1.0 } + rng.uniform(-0.5, 0.5);
            obs.extend_from_slice(&[x0 as f32, rng.uniform(-1.0, 1.0) as f32]);
            actions.push(a);
        }
        let envs = (0..n as u32).map(|i| i % 2).collect();
        Demonstrations::from_parts(2, 2, obs, actions, envs).unwrap()
    }

    fn small(irm: bool) -> BcConfig {
        BcConfig {
            updates: 300,
            log_every: 50,
            irm: irm.then(|| IrmConfig {
                anneal_updates: 100,
                ..IrmConfig::default()
            }),
            ..BcConfig::default()
        }
    }

    #[test]
    fn bc_fits_separable_data_and_is_deterministic() {
        let demos = clusters(400, 1);
        let a = train(&demos, &small(false)).unwrap();
        assert!(a.report.train_accuracy > 0.99, "{}", a.report.train_accuracy);
        assert_eq!(a.report.losses.len(), 6);
        let first = a.report.losses[0].risk;
        let last = a.report.losses[5].risk;
        assert!(last < first / 5.0, "loss {first} -> {last}");
        let b = train(&demos, &small(false)).unwrap();
        assert_eq!(a.net, b.net, "same seed, same weights");
        let c = train(
            &demos,
            &BcConfig {
                seed: 1,
                ..small(false)
            },
        )
        .unwrap();
        assert_ne!(a.net, c.net);
    }

    #[test]
    fn irm_trains_and_logs_its_penalty() {
        let demos = clusters(400, 2);
        let fitted = train(&demos, &small(true)).unwrap();
        assert!(fitted.report.train_accuracy > 0.99, "{}", fitted.report.train_accuracy);
        assert!(
            fitted
                .report
                .losses
                .iter()
                .all(|l| l.penalty >= 0.0 && l.penalty.is_finite())
        );
        assert!(fitted.report.losses[0].penalty > 0.0);
        assert_eq!(fitted.report.envs, vec![0, 1]);
    }

    fn domainbed(anneal_updates: usize, updates: usize) -> BcConfig {
        BcConfig {
            updates,
            log_every: 10,
            irm: Some(IrmConfig {
                // The weight stays 1 across the anneal step, so only the
                // re-created Adam can tell the runs apart.
                penalty_weight: 1.0,
                anneal_updates,
                selection: None,
                ..IrmConfig::domainbed(PenaltyKind::Irmv1)
            }),
            ..BcConfig::default()
        }
    }

    #[test]
    fn domainbed_recreates_adam_exactly_at_the_anneal_step() {
        let demos = clusters(300, 4);
        let never = 1_000_000;
        for k in [1, 17] {
            let at_k = train(&demos, &domainbed(k, k)).unwrap();
            let without = train(&demos, &domainbed(never, k)).unwrap();
            assert_eq!(at_k.net, without.net, "the first {k} updates share one Adam");
            let after = train(&demos, &domainbed(k, k + 1)).unwrap();
            let without = train(&demos, &domainbed(never, k + 1)).unwrap();
            assert_ne!(after.net, without.net, "update {k} runs on a fresh Adam");
        }
        // The reference schedule keeps its Adam: with the weight at 1 on
        // both sides of the step, the anneal changes nothing.
        let reference = |anneal_updates| BcConfig {
            updates: 30,
            irm: Some(IrmConfig {
                penalty_weight: 1.0,
                anneal_updates,
                ..IrmConfig::default()
            }),
            ..BcConfig::default()
        };
        assert_eq!(
            train(&demos, &reference(10)).unwrap().net,
            train(&demos, &reference(never)).unwrap().net
        );
    }

    #[test]
    fn penalties_and_schedules_combine_as_their_papers_say() {
        let device = nn::cpu().autodiff();
        let net = PolicyNet::from_dense(
            &DensePolicyNet::init(2, 2, &PolicyNetConfig::default(), &mut Pcg64::from_seed(1)).unwrap(),
            &device,
        )
        .unwrap();
        let t = |v: f32| Tensor::<1>::from_data(burn::tensor::TensorData::new(vec![v], [1]), &device);
        let value = |x: Tensor<1>| scalar(x).unwrap();
        let (r0, r1, p0, p1) = (0.7_f32, 0.3_f32, 0.02_f32, 0.06_f32);
        let run = |irm: &IrmConfig, u: usize| {
            let risks = vec![t(r0), t(r1)];
            let penalties = if irm.kind == PenaltyKind::Irmv1 {
                vec![t(p0), t(p1)]
            } else {
                vec![]
            };
            let (loss, risk, penalty) = combine(irm, u, &risks, &penalties, &net).unwrap();
            (value(loss), value(risk), value(penalty))
        };
        let close = |a: f64, b: f64| (a - b).abs() < 1e-6 * (1.0 + b.abs());
        let (r0, r1, p0, p1) = (f64::from(r0), f64::from(r1), f64::from(p0), f64::from(p1));

        // Reference IRMv1: summed, divided by the weight after the anneal.
        let reference = IrmConfig {
            l2: 0.0,
            ..IrmConfig::default()
        };
        let (loss, risk, penalty) = run(&reference, 0);
        assert!(close(risk, r0 + r1) && close(penalty, p0 + p1) && close(loss, r0 + r1 + p0 + p1));
        let (loss, _, _) = run(&reference, 5000);
        assert!(close(loss, (r0 + r1 + 1e4 * (p0 + p1)) / 1e4), "{loss}");

        // DomainBed IRMv1: means, never divided.
        let db = IrmConfig::domainbed(PenaltyKind::Irmv1);
        let (loss, risk, penalty) = run(&db, 500);
        let (mr, mp) = ((r0 + r1) / 2.0, (p0 + p1) / 2.0);
        assert!(
            close(risk, mr) && close(penalty, mp) && close(loss, mr + 100.0 * mp),
            "{loss}"
        );

        // V-REx: the population variance of the risks.
        let vrex = IrmConfig::domainbed(PenaltyKind::Vrex);
        let (loss, _, penalty) = run(&vrex, 0);
        let var = ((r0 - r1) / 2.0).powi(2);
        assert!(close(penalty, var) && close(loss, mr + var), "{penalty} {loss}");
        let (loss, _, _) = run(&vrex, 500);
        assert!(close(loss, mr + 10.0 * var), "{loss}");
    }

    #[test]
    fn domainbeds_irm_penalty_is_the_product_of_the_half_batch_derivatives() {
        let device = nn::cpu();
        let mut rng = Pcg64::from_seed(9);
        let logits: Vec<f32> = (0..16).map(|_| rng.uniform(-2.0, 2.0) as f32).collect();
        let actions: Vec<i64> = (0..8).map(|_| rng.integers(0, 2)).collect();
        let l = |lo: usize, hi: usize| {
            Tensor::<2>::from_data(
                burn::tensor::TensorData::new(logits[2 * lo..2 * hi].to_vec(), [hi - lo, 2]),
                &device,
            )
        };
        let a = |lo: usize, hi: usize| {
            Tensor::<2, Int>::from_data(
                burn::tensor::TensorData::new(actions[lo..hi].to_vec(), [hi - lo, 1]),
                &device,
            )
        };
        let db = IrmConfig::domainbed(PenaltyKind::Irmv1);
        let p = scalar(env_penalty(&db, l(0, 8), a(0, 8)).unwrap()).unwrap();
        let first = scalar(irm_scale_gradient(l(0, 4), a(0, 4))).unwrap();
        let second = scalar(irm_scale_gradient(l(4, 8), a(4, 8))).unwrap();
        assert!((p - first * second).abs() < 1e-6, "{p} vs {}", first * second);
        let whole = scalar(irm_scale_gradient(l(0, 8), a(0, 8))).unwrap();
        let reference = scalar(env_penalty(&IrmConfig::default(), l(0, 8), a(0, 8)).unwrap()).unwrap();
        assert!((reference - whole * whole).abs() < 1e-6);
        assert!(env_penalty(&IrmConfig::domainbed(PenaltyKind::Vrex), l(0, 8), a(0, 8)).is_none());
    }

    #[test]
    fn training_domain_validation_trains_on_the_kept_rows_and_keeps_the_best_point() {
        let demos = clusters(400, 5);
        let grid = GridSelection {
            penalty_weights: vec![1.0, 1e3],
            anneal_updates: vec![20, 60],
            holdout: 0.2,
        };
        let config = BcConfig {
            updates: 80,
            log_every: 40,
            irm: Some(IrmConfig {
                selection: Some(Box::new(grid.clone())),
                ..IrmConfig::domainbed(PenaltyKind::Irmv1)
            }),
            ..BcConfig::default()
        };
        assert_eq!(config.total_updates(), 320);
        let fitted = train(&demos, &config).unwrap();
        let report = fitted.report.selection.clone().unwrap();
        assert_eq!(report.points.len(), 4);
        assert_eq!((report.rows_kept, report.rows_held_out), (320, 80));
        assert_eq!(fitted.report.rows, 320, "the chosen model trained on the kept rows");
        let best = report
            .points
            .iter()
            .map(|p| p.mean_held_out_accuracy)
            .fold(f64::NEG_INFINITY, f64::max);
        let chosen = &report.points[report.chosen];
        assert_eq!(chosen.mean_held_out_accuracy, best);
        assert!(
            report.points[..report.chosen]
                .iter()
                .all(|p| p.mean_held_out_accuracy < best)
        );

        // The chosen model is the chosen point's run on the first 80% of each
        // environment's rows, and its held-out accuracies are those rows'.
        let (kept, held) = demos.split_tail(0.2).unwrap();
        let mut point = config.clone();
        let irm = point.irm.as_mut().unwrap();
        irm.penalty_weight = chosen.penalty_weight;
        irm.anneal_updates = chosen.anneal_updates;
        irm.selection = None;
        let alone = train(&kept, &point).unwrap();
        assert_eq!(alone.net, fitted.net);
        let mut scratch = alone.net.scratch();
        for (i, &e) in held.env_indices().iter().enumerate() {
            let rows = held.rows_of_env(e);
            let hits = rows
                .iter()
                .filter(|&&r| {
                    let logits = alone.net.logits(held.observation(r as usize), &mut scratch);
                    crate::nn::greedy(logits) == held.actions()[r as usize]
                })
                .count();
            let acc = hits as f64 / rows.len() as f64;
            assert!((acc - chosen.held_out_accuracy[i]).abs() < 1e-12, "env {e}: {acc}");
        }
    }

    #[test]
    fn the_hold_out_is_the_tail_of_each_environment() {
        let demos = clusters(50, 6);
        let (kept, held) = demos.split_tail(0.2).unwrap();
        for e in [0, 1] {
            let rows = demos.rows_of_env(e);
            let n_held = held.rows_of_env(e).len();
            assert_eq!(n_held, 5, "ceil(20% of 25)");
            let tail = &rows[rows.len() - n_held..];
            for (j, &r) in held.rows_of_env(e).iter().enumerate() {
                assert_eq!(held.observation(r as usize), demos.observation(tail[j] as usize));
            }
            assert_eq!(kept.rows_of_env(e).len(), 20);
        }
        for bad in [0.0, 1.0, f64::NAN] {
            assert!(matches!(demos.split_tail(bad), Err(LearnError::Config(_))));
        }
        let one = Demonstrations::from_parts(1, 2, vec![0.5], vec![1], vec![0]).unwrap();
        assert!(matches!(one.split_tail(0.2), Err(LearnError::Data(_))));
    }

    #[test]
    fn penalty_json_stays_as_before_and_vrex_reads_its_own() {
        // The reference IRMv1 configuration serializes as before V-REx and
        // the schedules existed: sweeps' job hashes do not move.
        let json = serde_json::to_value(IrmConfig::default()).unwrap();
        let keys: Vec<&str> = json.as_object().unwrap().keys().map(String::as_str).collect();
        assert_eq!(
            keys,
            ["anneal_updates", "l2", "penalty_weight", "pre_anneal_weight", "rescale"]
        );
        let vrex: VrexPenalty = serde_json::from_str(r#"{"penalty_weight": 10}"#).unwrap();
        assert_eq!(vrex.0.kind, PenaltyKind::Vrex);
        assert_eq!(vrex.0.penalty_weight, 10.0);
        let back: VrexPenalty = serde_json::from_value(serde_json::to_value(&vrex).unwrap()).unwrap();
        assert_eq!(back, vrex);
        let err = serde_json::from_str::<VrexPenalty>(r#"{"kind": "irmv1"}"#).unwrap_err();
        assert!(err.to_string().contains("V-REx"), "{err}");
        assert!(serde_json::from_str::<VrexPenalty>(r#"{"weight": 1}"#).is_err());
        let db: IrmConfig = serde_json::from_str(r#"{"schedule": "domainbed", "rescale": false}"#).unwrap();
        assert_eq!(db.schedule, PenaltySchedule::DomainBed);
        assert_eq!("domainbed".parse::<PenaltySchedule>(), Ok(PenaltySchedule::DomainBed));
        assert!("domain_bed".parse::<PenaltySchedule>().is_err());
    }

    #[test]
    fn bad_configs_are_rejected() {
        let demos = clusters(10, 3);
        for bad in [
            BcConfig {
                learning_rate: 0.0,
                ..BcConfig::default()
            },
            BcConfig {
                batch_size: 0,
                ..BcConfig::default()
            },
            BcConfig {
                irm: Some(IrmConfig {
                    penalty_weight: f64::NAN,
                    ..IrmConfig::default()
                }),
                ..BcConfig::default()
            },
            // DomainBed never divides the loss.
            BcConfig {
                irm: Some(IrmConfig {
                    schedule: PenaltySchedule::DomainBed,
                    ..IrmConfig::default()
                }),
                ..BcConfig::default()
            },
            // Its IRMv1 penalty needs two halves.
            BcConfig {
                batch_size: 1,
                irm: Some(IrmConfig::domainbed(PenaltyKind::Irmv1)),
                ..BcConfig::default()
            },
            BcConfig {
                irm: Some(IrmConfig {
                    selection: Some(Box::new(GridSelection {
                        penalty_weights: vec![],
                        ..GridSelection::default()
                    })),
                    ..IrmConfig::default()
                }),
                ..BcConfig::default()
            },
            BcConfig {
                irm: Some(IrmConfig {
                    selection: Some(Box::new(GridSelection {
                        holdout: 1.0,
                        ..GridSelection::default()
                    })),
                    ..IrmConfig::default()
                }),
                ..BcConfig::default()
            },
        ] {
            assert!(matches!(train(&demos, &bad), Err(LearnError::Config(_))));
        }
    }

    #[test]
    fn penalty_weight_anneals() {
        let irm = IrmConfig::default();
        assert_eq!(irm.weight_at(4999), 1.0);
        assert_eq!(irm.weight_at(5000), 1e4);
    }
}
