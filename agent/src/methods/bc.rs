//! Behavioral cloning (BC) and BC with the IRMv1 penalty (BC+IRMv1), with
//! the paper's network and hyperparameters (`docs/reproduce.md`).
//!
//! Readable top to bottom in [`fit`]:
//!
//! 1. initialize the policy network of [`PolicyNetConfig`] from the seed;
//! 2. every update draws a minibatch: BC one batch from all rows; BC+IRMv1
//!    one batch *per training environment*, because the penalty is a
//!    per-environment quantity;
//! 3. BC minimizes the cross-entropy of the expert's action; BC+IRMv1
//!    minimizes `sum_e R^e + lambda * sum_e (d/dw R^e(w * logits)|_{w=1})^2
//!    + l2 * ||theta||^2` (Arjovsky et al. 2019's IRMv1, the gradient in
//!    closed form for cross-entropy: [`irm_scale_gradient`]), with `lambda`
//!    at `pre_anneal_weight` until `anneal_updates` and `penalty_weight`
//!    after, and the whole loss divided by `lambda` when `lambda > 1`;
//! 4. one Adam step; the loss is logged every `log_every` updates.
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
use burn::tensor::{Device, Tensor};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::data::{self, BatchSampler, Demonstrations, DeviceTable, LearnError};
use crate::nn::{self, DensePolicyNet, PolicyNet, PolicyNetConfig, cross_entropy, irm_scale_gradient, scalar};
use crate::progress::{Progress, Silent};

/// Seed stream of the initial weights.
pub const STREAM_INIT: u128 = 0x696e_6974;
/// Seed stream of the minibatches.
pub const STREAM_BATCH: u128 = 0x6261_7463;

/// The IRMv1 penalty and its schedule (the reference's values).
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
    /// Divide the loss by the penalty weight when it exceeds 1.
    pub rescale: bool,
}

impl Default for IrmConfig {
    fn default() -> Self {
        Self {
            penalty_weight: 1e4,
            pre_anneal_weight: 1.0,
            anneal_updates: 5000,
            l2: 1e-3,
            rescale: true,
        }
    }
}

impl IrmConfig {
    /// The penalty weight at update `u` (0-based).
    pub fn weight_at(&self, u: usize) -> f64 {
        if u >= self.anneal_updates {
            self.penalty_weight
        } else {
            self.pre_anneal_weight
        }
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
            for (name, v) in [
                ("penalty_weight", irm.penalty_weight),
                ("pre_anneal_weight", irm.pre_anneal_weight),
                ("l2", irm.l2),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(LearnError::Config(format!(
                        "irm.{name} must be finite and non-negative, got {v}"
                    )));
                }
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

/// BC+IRMv1's loss at update `u`: the summed risk plus the penalty at its
/// weight, plus the L2 term, divided by the weight when it exceeds 1.
fn irm_loss(irm: &IrmConfig, u: usize, risk: Tensor<1>, penalty: Tensor<1>, net: &PolicyNet) -> Tensor<1> {
    let w = irm.weight_at(u);
    // The L2 term is part of the loss, so the rescaling below scales it
    // too (as in Arjovsky et al.'s code).
    let mut loss = risk + penalty.mul_scalar(w);
    if irm.l2 > 0.0 {
        loss = loss + net.squared_norm().mul_scalar(irm.l2);
    }
    if irm.rescale && w > 1.0 {
        loss.div_scalar(w)
    } else {
        loss
    }
}

/// How many training rows the greedy action of `trained` gets right.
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

/// The training loop of BC, BC+IRMv1 and CCIL (module docs), on a
/// configuration whose penalty is an `Option` ([`BcConfig::into_optional`]
/// makes one of any other). Each Adam
/// update advances `progress` by one; the caller announces the stage.
pub fn fit(
    demos: &Demonstrations,
    config: &BcConfig,
    input: &mut dyn InputMap,
    progress: &dyn Progress,
) -> Result<Fitted, LearnError> {
    config.validate()?;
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
    let mut idx = Vec::with_capacity(config.batch_size);
    let mut losses = Vec::with_capacity(config.updates / config.log_every + 1);
    let (mut risk_sum, mut penalty_sum) = (0.0, 0.0);

    for u in 0..config.updates {
        let mut risk: Option<Tensor<1>> = None;
        let mut penalty: Option<Tensor<1>> = None;
        for sampler in &mut samplers {
            sampler.fill(config.batch_size, &mut idx);
            let (x, a) = table.rows(&idx, &device);
            let logits = net.forward(input.apply(x, &device));
            let r = cross_entropy(logits.clone(), a.clone());
            risk = Some(match risk {
                Some(acc) => acc + r,
                None => r,
            });
            if config.irm.is_some() {
                let p = irm_scale_gradient(logits, a).powi_scalar(2);
                penalty = Some(match penalty {
                    Some(acc) => acc + p,
                    None => p,
                });
            }
        }
        let Some(risk) = risk else {
            return Err(LearnError::Data("no rows to train on".into()));
        };
        risk_sum += scalar(risk.clone().detach())?;
        let loss = match (&config.irm, penalty) {
            (Some(irm), Some(p)) => {
                penalty_sum += scalar(p.clone().detach())?;
                irm_loss(irm, u, risk, p, &net)
            }
            _ => risk,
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
        },
    })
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
