//! IBC phase 1: the NF-iVAE (Lu et al. 2021) with its prior trained by
//! sliced score matching with variance reduction (SSM-VR, Song et al.
//! 2019), and the factorized iVAE (Khemakhem et al. 2020) for the ablation.
//!
//! The model, for an observation `x` (standardized per dim on the training
//! rows), its action `a`, its environment `e` and `u = onehot(a) ++
//! onehot(e)`:
//!
//! - encoder `q(z | x, u) = N(mu(x, u), diag exp(logvar(x, u)))`, one MLP
//!   reading `[x, u]`;
//! - decoder `p(x | z) = N(f(z), sigma^2 I)` with `sigma^2 = 0.01`;
//! - non-factorized prior, unnormalized:
//!   `log p~(z | u) = <T_NN(z), lambda_NN(u)> + <[z, z^2], lambda_f(u)>`.
//!   The base measure `Q(z)` is Lebesgue (`log Q = 0`). `T_NN` is a tanh
//!   MLP, so it is bounded and smooth (score matching needs second
//!   derivatives), and the coefficients of `z^2` are `-(softplus(.) +
//!   1e-3)`: the density is integrable for every `u`;
//! - factorized prior (iVAE): only the `[z, z^2]` term, i.e. a Gaussian
//!   `N(mu(u), diag sigma^2(u))` in natural parameters, normalized in
//!   closed form.
//!
//! Training, one minibatch per update:
//!
//! 1. `z = mu + exp(logvar / 2) * eps` (reparameterized);
//! 2. `-ELBO = E[-log p(x|z) + log q(z|x,u) - log p~(z|u)]`. For the
//!    NF-iVAE the prior's parameters are frozen in this term (a copy
//!    without gradients) while gradients still flow through `z` into the
//!    encoder; the missing log-normalizer depends on `u` and the prior's
//!    parameters only, so it does not change the encoder's gradient;
//! 3. NF-iVAE only: `SSM-VR = mean over rows and M projections v ~ N(0, I)
//!    of v^T H v + ||s||^2 / 2`, with `s = grad_z log p~` and `H` its
//!    Jacobian, at `z` detached (the encoder frozen). `s` and `v^T H v`
//!    come from forward-mode jets through `T_NN` ([`crate::nn::jet`]); burn's
//!    first-order reverse mode differentiates them;
//! 4. one Adam step for the encoder and decoder on `-ELBO`, one for the
//!    prior on SSM-VR (iVAE: one step for everything on `-ELBO`).
//!
//! Every `eval_every` updates the same loss is computed on held-out
//! training rows with fixed noise; the weights at the lowest held-out loss
//! are the result (best-checkpoint selection). With the unnormalized prior
//! that loss leaves out the prior's log-normalizer, so it compares
//! checkpoints of one run, not models.

use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData, activation};
use ibc_envs::Pcg64;
use serde::{Deserialize, Serialize};

use crate::data::{self, BatchSampler, Demonstrations, LearnError};
use crate::nn::jet::{self, Jet};
use crate::nn::{self, Activation, Mlp, MlpConfig, NnError, scalar};
use crate::progress::Progress;

/// Seed stream of the initial weights.
const STREAM_INIT: u128 = 0x7031_696e;
/// Seed stream of the minibatches.
const STREAM_BATCH: u128 = 0x7031_6261;
/// Seed stream of the reparameterization noise and projections.
const STREAM_NOISE: u128 = 0x7031_6e6f;
/// Seed stream of the held-out split and its fixed noise.
const STREAM_HOLDOUT: u128 = 0x7031_686f;

/// Smallest precision `-eta2` of the prior's quadratic term.
const MIN_PRECISION: f64 = 1e-3;
/// `ln(2 pi)`.
const LN_2PI: f64 = 1.837_877_066_409_345_3;

/// Which prior phase 1 learns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PriorKind {
    /// NF-iVAE: the non-factorized prior, trained by SSM-VR.
    #[default]
    NonFactorized,
    /// iVAE: a factorized Gaussian prior, trained by the ELBO (ablation).
    Factorized,
}

/// Every setting of phase 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Phase1Config {
    /// The prior.
    pub prior: PriorKind,
    /// Number of latents (`None`: the observation's width, as in the paper).
    pub latent_dim: Option<usize>,
    /// Encoder `[x, u] -> [mu, logvar]`.
    pub encoder: MlpConfig,
    /// Decoder `z -> f(z)`.
    pub decoder: MlpConfig,
    /// `T_NN: z -> R^k` (its activation must be smooth for score matching).
    pub t_net: MlpConfig,
    /// `k`, the number of `T_NN` features (`None`: the latent dim).
    pub t_features: Option<usize>,
    /// `lambda_NN` and `lambda_f`: `u -> R^k` and `u -> R^(2 d)`.
    pub lambda_net: MlpConfig,
    /// Variance of the decoder's Gaussian.
    pub decoder_variance: f64,
    /// SSM-VR projections per row (`M`; the reference code used 32, the
    /// paper says 10).
    pub projections: usize,
    /// Adam's step size (both optimizers).
    pub learning_rate: f64,
    /// Rows per minibatch.
    pub batch_size: usize,
    /// Adam updates.
    pub updates: usize,
    /// Share of the training rows held out for checkpoint selection.
    pub holdout_fraction: f64,
    /// Updates between held-out evaluations (and log points).
    pub eval_every: usize,
    /// Seed of initialization, minibatches, noise and the held-out split.
    pub seed: u64,
}

impl Default for Phase1Config {
    fn default() -> Self {
        Self {
            prior: PriorKind::NonFactorized,
            latent_dim: None,
            encoder: MlpConfig {
                hidden: vec![64, 64],
                activation: Activation::Elu,
            },
            decoder: MlpConfig {
                hidden: vec![64, 64],
                activation: Activation::Elu,
            },
            t_net: MlpConfig {
                hidden: vec![64, 64],
                activation: Activation::Tanh,
            },
            t_features: None,
            lambda_net: MlpConfig {
                hidden: vec![64],
                activation: Activation::Elu,
            },
            decoder_variance: 0.01,
            projections: 10,
            learning_rate: 1e-3,
            batch_size: 128,
            updates: 3000,
            holdout_fraction: 0.1,
            eval_every: 100,
            seed: 0,
        }
    }
}

impl Phase1Config {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), LearnError> {
        let bad = |m: String| Err(LearnError::Config(format!("phase 1: {m}")));
        if self.latent_dim == Some(0) || self.t_features == Some(0) {
            return bad("latent_dim and t_features must be positive".into());
        }
        for (name, net) in [
            ("encoder", &self.encoder),
            ("decoder", &self.decoder),
            ("t_net", &self.t_net),
            ("lambda_net", &self.lambda_net),
        ] {
            if net.hidden.contains(&0) {
                return bad(format!("{name} has a hidden layer of width 0"));
            }
        }
        if self.prior == PriorKind::NonFactorized && self.t_net.activation == Activation::Relu {
            return bad("t_net needs a smooth activation (tanh or elu): relu has no curvature".into());
        }
        if !(self.decoder_variance > 0.0 && self.decoder_variance.is_finite()) {
            return bad(format!(
                "decoder_variance must be positive, got {}",
                self.decoder_variance
            ));
        }
        if self.projections == 0 || self.batch_size == 0 || self.eval_every == 0 {
            return bad("projections, batch_size and eval_every must be positive".into());
        }
        if self.batch_size > crate::data::MAX_BATCH_SIZE {
            return bad(format!(
                "batch_size must be at most {}, got {}",
                crate::data::MAX_BATCH_SIZE,
                self.batch_size
            ));
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return bad(format!("learning_rate must be positive, got {}", self.learning_rate));
        }
        if !(0.0..0.5).contains(&self.holdout_fraction) {
            return bad(format!(
                "holdout_fraction must be in [0, 0.5), got {}",
                self.holdout_fraction
            ));
        }
        Ok(())
    }
}

/// The prior `p~(z | u)` as a burn module.
#[derive(Module, Debug)]
pub struct Prior {
    /// `u -> [eta1, raw eta2]`, the natural parameters of `[z, z^2]`.
    lambda_f: Mlp,
    /// `z -> T_NN(z)` (NF-iVAE only).
    t_net: Option<Mlp>,
    /// `u -> lambda_NN(u)` (NF-iVAE only).
    lambda_net: Option<Mlp>,
    #[module(skip)]
    latent_dim: usize,
}

impl Prior {
    fn init(
        config: &Phase1Config,
        latent_dim: usize,
        u_dim: usize,
        rng: &mut Pcg64,
        device: &Device,
    ) -> Result<Self, LearnError> {
        let lambda_f = Mlp::init(u_dim, 2 * latent_dim, &config.lambda_net, rng, device)?;
        let (t_net, lambda_net) = match config.prior {
            PriorKind::Factorized => (None, None),
            PriorKind::NonFactorized => {
                let k = config.t_features.unwrap_or(latent_dim);
                (
                    Some(Mlp::init(latent_dim, k, &config.t_net, rng, device)?),
                    Some(Mlp::init(u_dim, k, &config.lambda_net, rng, device)?),
                )
            }
        };
        Ok(Self {
            lambda_f,
            t_net,
            lambda_net,
            latent_dim,
        })
    }

    /// Which prior this is.
    pub fn kind(&self) -> PriorKind {
        if self.t_net.is_some() {
            PriorKind::NonFactorized
        } else {
            PriorKind::Factorized
        }
    }

    /// `(eta1, eta2)` `[n, d]` each, `eta2 < 0`.
    pub fn natural(&self, u: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let d = self.latent_dim;
        let out = self.lambda_f.forward(u);
        let eta1 = out.clone().narrow(1, 0, d);
        let eta2 = activation::softplus(out.narrow(1, d, d), 1.0)
            .add_scalar(MIN_PRECISION)
            .neg();
        (eta1, eta2)
    }

    /// `log p(z | u)` per row `[n, 1]`: unnormalized for the NF-iVAE,
    /// normalized (a Gaussian) for the iVAE.
    pub fn log_density(&self, z: Tensor<2>, u: Tensor<2>) -> Tensor<2> {
        let (eta1, eta2) = self.natural(u.clone());
        let quadratic = (eta1.clone() * z.clone() + eta2.clone() * z.clone().powi_scalar(2)).sum_dim(1);
        match (&self.t_net, &self.lambda_net) {
            (Some(t), Some(l)) => quadratic + (t.forward(z) * l.forward(u)).sum_dim(1),
            _ => {
                // log N = eta1 z + eta2 z^2 + eta1^2 / (4 eta2) + ln(-eta2 / pi) / 2.
                let normalizer = eta1.powi_scalar(2).div(eta2.clone().mul_scalar(4.0))
                    + eta2.neg().div_scalar(std::f64::consts::PI).log().mul_scalar(0.5);
                quadratic + normalizer.sum_dim(1)
            }
        }
    }

    /// The score `s = grad_z log p~(z | u)` `[n, d]` and `v^T (d s / d z) v`
    /// for every projection `v` of `projections` `[n, M, d]`, as `[n, M]`.
    pub fn score(&self, z: Tensor<2>, u: Tensor<2>, projections: Tensor<3>) -> (Tensor<2>, Tensor<2>) {
        let [n, _] = z.dims();
        let m = projections.dims()[1];
        let (eta1, eta2) = self.natural(u.clone());
        // The quadratic term: s = eta1 + 2 eta2 z, Hessian diag(2 eta2).
        let mut score = eta1 + eta2.clone().mul_scalar(2.0) * z.clone();
        let mut curvature = (projections.clone().powi_scalar(2) * eta2.unsqueeze_dim::<3>(1))
            .sum_dim(2)
            .reshape([n, m])
            .mul_scalar(2.0);
        if let (Some(t), Some(l)) = (&self.t_net, &self.lambda_net) {
            // The projections' jets give v^T H v; the gradient of
            // <T_NN(z), lambda> is one pullback of lambda through the same
            // pass.
            let jet = jet::forward(t, Jet::seed(z, projections, m));
            let lambda = l.forward(u);
            score = score + jet::pullback(t, &jet, lambda.clone());
            curvature = curvature + (jet.second() * lambda.unsqueeze_dim::<3>(1)).sum_dim(2).reshape([n, m]);
        }
        (score, curvature)
    }

    /// The SSM-VR loss `mean_rows (mean_M v^T H v + ||s||^2 / 2)`.
    pub fn ssm_vr(&self, z: Tensor<2>, u: Tensor<2>, projections: Tensor<3>) -> Tensor<1> {
        let (s, curvature) = self.score(z, u, projections);
        (curvature.mean_dim(1) + s.powi_scalar(2).sum_dim(1).mul_scalar(0.5))
            .mean()
            .reshape([1])
    }
}

/// Encoder and decoder as one burn module.
#[derive(Module, Debug)]
pub struct Vae {
    encoder: Mlp,
    decoder: Mlp,
    #[module(skip)]
    latent_dim: usize,
}

impl Vae {
    /// `(mu, logvar)` of `q(z | x, u)`, `[n, d]` each.
    pub fn encode(&self, x: Tensor<2>, u: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let d = self.latent_dim;
        let out = self.encoder.forward(Tensor::cat(vec![x, u], 1));
        // Bounded log-variance keeps exp() finite early in training.
        (out.clone().narrow(1, 0, d), out.narrow(1, d, d).clamp(-12.0, 8.0))
    }

    /// `f(z)`.
    pub fn decode(&self, z: Tensor<2>) -> Tensor<2> {
        self.decoder.forward(z)
    }
}

/// One minibatch with its noise.
struct Batch {
    x: Tensor<2>,
    u: Tensor<2>,
    eps: Tensor<2>,
    projections: Tensor<3>,
}

/// The terms of the phase-1 loss on one batch, each a one-element tensor.
struct Terms {
    /// `-ELBO` (with the prior as given).
    neg_elbo: Tensor<1>,
    /// Mean squared reconstruction error (standardized units).
    mse: Tensor<1>,
    /// SSM-VR at `z` detached (NF-iVAE; zero for the iVAE).
    ssm: Tensor<1>,
}

/// `(-ELBO, MSE, SSM-VR)` of one batch, as read back.
type Losses = (Result<f64, NnError>, Result<f64, NnError>, Result<f64, NnError>);

/// `-ELBO` and the reconstruction MSE of `batch` at the reparameterized
/// `z` (with its `logvar`), the prior `prior` seeing it.
fn neg_elbo(
    vae: &Vae,
    prior: &Prior,
    batch: &Batch,
    z: Tensor<2>,
    logvar: Tensor<2>,
    variance: f64,
) -> (Tensor<1>, Tensor<1>) {
    let x_hat = vae.decode(z.clone());
    let [_, dx] = batch.x.dims();
    let squared = (batch.x.clone() - x_hat).powi_scalar(2);
    let mse = squared.clone().mean().reshape([1]);
    let neg_log_lik = squared
        .sum_dim(1)
        .div_scalar(2.0 * variance)
        .add_scalar(0.5 * dx as f64 * (LN_2PI + variance.ln()));
    let log_q = (batch.eps.clone().powi_scalar(2) + logvar)
        .add_scalar(LN_2PI)
        .sum_dim(1)
        .mul_scalar(-0.5);
    let log_p = prior.log_density(z, batch.u.clone());
    ((neg_log_lik + log_q - log_p).mean().reshape([1]), mse)
}

/// The encoder's `z = mu + exp(logvar / 2) eps` of `batch`, with its
/// `logvar`.
fn reparameterized(vae: &Vae, batch: &Batch) -> (Tensor<2>, Tensor<2>) {
    let (mu, logvar) = vae.encode(batch.x.clone(), batch.u.clone());
    let z = mu + logvar.clone().mul_scalar(0.5).exp() * batch.eps.clone();
    (z, logvar)
}

/// The loss terms: `elbo_prior` is the prior the ELBO sees (a frozen copy
/// for the NF-iVAE), `ssm_prior` the one SSM-VR trains.
fn terms(vae: &Vae, elbo_prior: &Prior, ssm_prior: &Prior, batch: &Batch, variance: f64) -> Terms {
    let (z, logvar) = reparameterized(vae, batch);
    let ssm = match ssm_prior.kind() {
        PriorKind::NonFactorized => ssm_prior.ssm_vr(z.clone().detach(), batch.u.clone(), batch.projections.clone()),
        PriorKind::Factorized => Tensor::zeros([1], &z.device()),
    };
    let (neg_elbo, mse) = neg_elbo(vae, elbo_prior, batch, z, logvar, variance);
    Terms { neg_elbo, mse, ssm }
}

/// One logged point of phase 1 (training values averaged since the last
/// point; held-out values at this update).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Phase1Point {
    /// Updates done.
    pub update: usize,
    /// Mean training `-ELBO`.
    pub neg_elbo: f64,
    /// Mean training reconstruction MSE.
    pub mse: f64,
    /// Mean training SSM-VR loss.
    pub ssm: f64,
    /// Held-out loss (what selection compares).
    pub holdout: f64,
}

/// What phase 1 did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Phase1Report {
    /// The prior learned.
    pub prior: PriorKind,
    /// Number of latents.
    pub latent_dim: usize,
    /// Training rows (held-out rows excluded).
    pub train_rows: usize,
    /// Held-out rows.
    pub holdout_rows: usize,
    /// The log.
    pub log: Vec<Phase1Point>,
    /// The update whose weights were kept.
    pub best_update: usize,
    /// Its held-out loss.
    pub best_holdout: f64,
    /// Wall time in seconds (machine-dependent).
    pub wall_seconds: f64,
}

/// A trained phase-1 model (weights on the plain CPU backend).
#[derive(Debug, Clone)]
pub struct NfIvae {
    vae: Vae,
    prior: Prior,
    /// Per-dim mean of the training observations.
    pub x_mean: Vec<f32>,
    /// Per-dim scale (standard deviation, 1 for constant dims).
    pub x_scale: Vec<f32>,
    n_actions: usize,
    envs: Vec<u32>,
}

/// Per-dim mean and standard deviation of row-major `n x d` data
/// (constant dims get scale 1).
pub fn standardization(obs: &[f32], d: usize) -> (Vec<f32>, Vec<f32>) {
    let n = (obs.len() / d.max(1)).max(1) as f64;
    let mut mean = vec![0.0f64; d];
    for row in obs.chunks_exact(d) {
        for (m, &v) in mean.iter_mut().zip(row) {
            *m += f64::from(v);
        }
    }
    mean.iter_mut().for_each(|m| *m /= n);
    let mut var = vec![0.0f64; d];
    for row in obs.chunks_exact(d) {
        for ((s, &v), m) in var.iter_mut().zip(row).zip(&mean) {
            *s += (f64::from(v) - m).powi(2);
        }
    }
    let scale = var
        .iter()
        .map(|s| {
            let sd = (s / n).sqrt();
            if sd > 1e-8 { sd as f32 } else { 1.0 }
        })
        .collect();
    (mean.iter().map(|&m| m as f32).collect(), scale)
}

/// `(x - mean) / scale` of row-major data.
pub fn standardize(obs: &[f32], mean: &[f32], scale: &[f32]) -> Vec<f32> {
    let d = mean.len();
    let mut out = Vec::with_capacity(obs.len());
    for row in obs.chunks_exact(d) {
        out.extend(row.iter().zip(mean).zip(scale).map(|((v, m), s)| (v - m) / s));
    }
    out
}

/// `u = onehot(a) ++ onehot(position of e in envs)` of every row.
fn conditioning(demos: &Demonstrations, envs: &[u32]) -> Vec<f32> {
    let na = demos.n_actions();
    let width = na + envs.len();
    let mut u = vec![0.0f32; demos.len() * width];
    for (i, (&a, e)) in demos.actions().iter().zip(demos.env_labels()).enumerate() {
        u[i * width + a as usize] = 1.0;
        if let Some(p) = envs.iter().position(|x| x == e) {
            u[i * width + na + p] = 1.0;
        }
    }
    u
}

fn normals(rng: &mut Pcg64, n: usize, out: &mut Vec<f32>) {
    out.clear();
    out.extend((0..n).map(|_| rng.standard_normal() as f32));
}

impl NfIvae {
    /// Number of latents.
    pub fn latent_dim(&self) -> usize {
        self.vae.latent_dim
    }

    /// The prior.
    pub fn prior(&self) -> &Prior {
        &self.prior
    }

    /// Encoder means of every row of `demos` (row-major `n x d`), in
    /// batches. The rows' environments must be among the training ones.
    pub fn means(&self, demos: &Demonstrations) -> Result<Vec<f64>, LearnError> {
        self.check_rows(demos)?;
        let x = standardize(demos.observations(), &self.x_mean, &self.x_scale);
        self.means_given(&x, &conditioning(demos, &self.envs))
    }

    /// Encoder means of every row of `demos` averaged over every value of
    /// the conditioning `u = (a, e)`: each action with each training
    /// environment, whatever the row's own. A function of the observation
    /// alone, as the phase-3 encoder `g(x)` is.
    pub fn means_over_conditioning(&self, demos: &Demonstrations) -> Result<Vec<f64>, LearnError> {
        self.check_rows(demos)?;
        let (na, ne) = (self.n_actions, self.envs.len());
        let width = na + ne;
        let x = standardize(demos.observations(), &self.x_mean, &self.x_scale);
        let mut sum = vec![0.0; demos.len() * self.latent_dim()];
        let mut u = vec![0.0f32; demos.len() * width];
        for a in 0..na {
            for p in 0..ne {
                u.fill(0.0);
                for row in u.chunks_exact_mut(width) {
                    row[a] = 1.0;
                    row[na + p] = 1.0;
                }
                for (total, m) in sum.iter_mut().zip(self.means_given(&x, &u)?) {
                    *total += m;
                }
            }
        }
        let combos = (na * ne) as f64;
        Ok(sum.into_iter().map(|v| v / combos).collect())
    }

    fn check_rows(&self, demos: &Demonstrations) -> Result<(), LearnError> {
        if demos.dim() != self.x_mean.len() || demos.n_actions() != self.n_actions {
            return Err(LearnError::Data(format!(
                "the model reads {} dims and {} actions, the rows have {} and {}",
                self.x_mean.len(),
                self.n_actions,
                demos.dim(),
                demos.n_actions()
            )));
        }
        if let Some(e) = demos.env_indices().iter().find(|e| !self.envs.contains(e)) {
            return Err(LearnError::Data(format!(
                "environment {e} was not a training environment"
            )));
        }
        Ok(())
    }

    /// Encoder means of the standardized rows `x` given the conditioning
    /// `u` (both row-major; `u` is `n_actions + envs` wide).
    fn means_given(&self, x: &[f32], u: &[f32]) -> Result<Vec<f64>, LearnError> {
        let device = nn::cpu();
        let (dx, du, d) = (self.x_mean.len(), self.n_actions + self.envs.len(), self.latent_dim());
        let n = x.len() / dx;
        let mut out = Vec::with_capacity(n * d);
        const CHUNK: usize = 4096;
        for start in (0..n).step_by(CHUNK) {
            let rows = CHUNK.min(n - start);
            let xt = Tensor::<2>::from_data(
                TensorData::new(x[start * dx..(start + rows) * dx].to_vec(), [rows, dx]),
                &device,
            );
            let ut = Tensor::<2>::from_data(
                TensorData::new(u[start * du..(start + rows) * du].to_vec(), [rows, du]),
                &device,
            );
            let (mu, _) = self.vae.encode(xt, ut);
            let v = mu
                .try_into_data()
                .map_err(|e| nn::NnError::Backend(e.to_string()))?
                .try_into_vec::<f32>()
                .map_err(|e| nn::NnError::Backend(format!("{e:?}")))?;
            out.extend(v.into_iter().map(f64::from));
        }
        Ok(out)
    }
}

/// The widths of a phase-1 batch's rows.
#[derive(Debug, Clone, Copy)]
struct Widths {
    /// Observation.
    dx: usize,
    /// Conditioning `u = [one-hot a, one-hot e]`.
    du: usize,
    /// Latent.
    d: usize,
    /// SSM-VR projections per row.
    m: usize,
}

/// The rows `idx` of a table of rows of width `w`, concatenated.
fn gather(idx: impl Iterator<Item = usize>, src: &[f32], w: usize) -> Vec<f32> {
    let mut out = Vec::new();
    for i in idx {
        out.extend_from_slice(&src[i * w..(i + 1) * w]);
    }
    out
}

/// The batch of rows `idx` (standardized observations `x_all`,
/// conditioning `u_all`) with the noise `eps` `[n, d]` and projections
/// `[n, m, d]`, on `device`.
fn batch_of(
    idx: impl Iterator<Item = usize> + Clone,
    (x_all, u_all): (&[f32], &[f32]),
    eps: Vec<f32>,
    projections: Vec<f32>,
    w: Widths,
    device: &Device,
) -> Batch {
    let n = idx.clone().count();
    Batch {
        x: Tensor::from_data(TensorData::new(gather(idx.clone(), x_all, w.dx), [n, w.dx]), device),
        u: Tensor::from_data(TensorData::new(gather(idx, u_all, w.du), [n, w.du]), device),
        eps: Tensor::from_data(TensorData::new(eps, [n, w.d]), device),
        projections: Tensor::from_data(TensorData::new(projections, [n, w.m, w.d]), device),
    }
}

/// The held-out rows (a shuffle of every row from the seed's hold-out
/// stream, the first `holdout_fraction` of it) and the rest, with that
/// stream (which then draws the held-out batch's noise).
fn split_holdout(n: usize, config: &Phase1Config) -> Result<(Vec<u32>, usize, Pcg64), LearnError> {
    let mut rows: Vec<u32> = (0..n as u32).collect();
    let mut holdout_rng = data::stream(config.seed, STREAM_HOLDOUT);
    data::shuffle(&mut rows, &mut holdout_rng);
    let n_holdout = ((n as f64) * config.holdout_fraction).round() as usize;
    let n_holdout = n_holdout.min(n.saturating_sub(1));
    if rows.len() == n_holdout {
        return Err(LearnError::Data("phase 1 needs at least one training row".into()));
    }
    Ok((rows, n_holdout, holdout_rng))
}

/// The held-out batch with fixed noise, on the plain backend (`None`
/// without held-out rows).
fn holdout_batch(
    holdout: &[u32],
    table: (&[f32], &[f32]),
    w: Widths,
    rng: &mut Pcg64,
    plain: &Device,
) -> Option<Batch> {
    if holdout.is_empty() {
        return None;
    }
    let h = holdout.len();
    let mut buf = Vec::new();
    normals(rng, h * w.d, &mut buf);
    let eps = buf.clone();
    normals(rng, h * w.m * w.d, &mut buf);
    Some(batch_of(holdout.iter().map(|&i| i as usize), table, eps, buf, w, plain))
}

/// The held-out loss `-ELBO + SSM` of a checkpoint (without held-out
/// rows, `-update`, so the last weights are kept).
fn holdout_loss(
    vae: &Vae,
    prior: &Prior,
    batch: Option<&Batch>,
    variance: f64,
    update: usize,
) -> Result<f64, LearnError> {
    Ok(match batch {
        Some(hb) => {
            let t = terms(vae, prior, prior, hb, variance);
            scalar(t.neg_elbo)? + scalar(t.ssm)?
        }
        None => -(update as f64),
    })
}

/// The phase-1 networks at initialization: the VAE's encoder and decoder,
/// then the prior, drawn from the seed's init stream.
fn init_model(config: &Phase1Config, w: Widths, device: &Device) -> Result<(Vae, Prior), LearnError> {
    let mut init_rng = data::stream(config.seed, STREAM_INIT);
    let vae = Vae {
        encoder: Mlp::init(w.dx + w.du, 2 * w.d, &config.encoder, &mut init_rng, device)?,
        decoder: Mlp::init(w.d, w.dx, &config.decoder, &mut init_rng, device)?,
        latent_dim: w.d,
    };
    let prior = Prior::init(config, w.d, w.du, &mut init_rng, device)?;
    Ok((vae, prior))
}

/// Phase 1's loss log and its best checkpoint so far.
#[derive(Default)]
struct Log {
    /// Losses summed since the last entry.
    sum_elbo: f64,
    sum_mse: f64,
    sum_ssm: f64,
    points: Vec<Phase1Point>,
    /// Held-out loss, update and weights of the best checkpoint.
    best: Option<(f64, usize, Vae, Prior)>,
}

impl Log {
    /// Logs the interval ending at 0-based `update` and the held-out loss
    /// of the weights after it, keeping them if they are the best so far.
    fn checkpoint(
        &mut self,
        update: usize,
        config: &Phase1Config,
        (vae, prior): (&Vae, &Prior),
        holdout: Option<&Batch>,
    ) -> Result<(), LearnError> {
        let span = (update % config.eval_every + 1) as f64;
        let (v, p) = (vae.valid(), prior.valid());
        let holdout_loss = holdout_loss(&v, &p, holdout, config.decoder_variance, update)?;
        if !holdout_loss.is_finite() {
            return Err(LearnError::Data(format!(
                "phase 1 diverged at update {} (held-out loss {holdout_loss})",
                update + 1
            )));
        }
        self.points.push(Phase1Point {
            update: update + 1,
            neg_elbo: self.sum_elbo / span,
            mse: self.sum_mse / span,
            ssm: self.sum_ssm / span,
            holdout: holdout_loss,
        });
        (self.sum_elbo, self.sum_mse, self.sum_ssm) = (0.0, 0.0, 0.0);
        if self.best.as_ref().is_none_or(|(l, ..)| holdout_loss < *l) {
            self.best = Some((holdout_loss, update + 1, v, p));
        }
        Ok(())
    }
}

/// One NF-iVAE update: an Adam step of the encoder and decoder on `-ELBO`
/// (the prior frozen in it) and one of the prior on SSM-VR (at `z`
/// detached). The two losses share no tracked tensor, so their gradients
/// are those of their sum, and the two steps run on two threads; each is
/// single-threaded, so the weights are the same bits as one backward pass
/// of the sum would give (tested). Returns the new weights and the
/// `(-ELBO, MSE, SSM-VR)` of the batch.
fn nonfactorized_step(
    (vae, vae_opt): (Vae, &mut ModuleOptimizer),
    (prior, prior_opt): (Prior, &mut ModuleOptimizer),
    batch: &Batch,
    variance: f64,
    learning_rate: f64,
) -> (Vae, Prior, Losses) {
    let frozen = prior.clone().no_grad();
    let (z, logvar) = reparameterized(&vae, batch);
    let z_fixed = z.clone().detach();
    let ((vae, elbo, mse), (prior, ssm)) = rayon::join(
        || {
            let (neg_elbo, mse) = neg_elbo(&vae, &frozen, batch, z, logvar, variance);
            let losses = (scalar(neg_elbo.clone().detach()), scalar(mse));
            let mut grads = neg_elbo.backward();
            let grads = GradientsParams::from_module(&mut grads, &vae);
            (vae_opt.step(learning_rate, vae, grads), losses.0, losses.1)
        },
        || {
            let ssm = prior.ssm_vr(z_fixed, batch.u.clone(), batch.projections.clone());
            let value = scalar(ssm.clone().detach());
            let mut grads = ssm.backward();
            let grads = GradientsParams::from_module(&mut grads, &prior);
            (prior_opt.step(learning_rate, prior, grads), value)
        },
    );
    (vae, prior, (elbo, mse, ssm))
}

/// Trains phase 1 on `demos` (module docs); each Adam update advances
/// `progress` by one (the caller announces the stage).
pub fn train(
    demos: &Demonstrations,
    config: &Phase1Config,
    progress: &dyn Progress,
) -> Result<(NfIvae, Phase1Report), LearnError> {
    config.validate()?;
    let start = Instant::now();
    let (n, dx) = (demos.len(), demos.dim());
    let d = config.latent_dim.unwrap_or(dx);
    let du = demos.n_actions() + demos.env_indices().len();
    let w = Widths {
        dx,
        du,
        d,
        m: config.projections,
    };
    let variance = config.decoder_variance;

    // Held-out rows for checkpoint selection.
    let (rows, n_holdout, mut holdout_rng) = split_holdout(n, config)?;
    let (holdout, train_rows) = rows.split_at(n_holdout);

    let (x_mean, x_scale) = standardization(demos.observations(), dx);
    let x_all = standardize(demos.observations(), &x_mean, &x_scale);
    let u_all = conditioning(demos, demos.env_indices());
    let table = (x_all.as_slice(), u_all.as_slice());

    let device = nn::cpu().autodiff();
    let plain = nn::cpu();
    let (mut vae, mut prior) = init_model(config, w, &device)?;
    let mut vae_opt = AdamConfig::new().init();
    let mut prior_opt = AdamConfig::new().init();
    let holdout_batch = holdout_batch(holdout, table, w, &mut holdout_rng, &plain);

    let mut sampler = BatchSampler::new(train_rows.to_vec(), data::stream(config.seed, STREAM_BATCH));
    let mut noise_rng = data::stream(config.seed, STREAM_NOISE);
    let (mut idx, mut eps, mut proj) = (Vec::new(), Vec::new(), Vec::new());
    let b = config.batch_size;
    let mut log = Log::default();
    let nonfactorized = config.prior == PriorKind::NonFactorized;

    for update in 0..config.updates {
        sampler.fill(b, &mut idx);
        normals(&mut noise_rng, b * d, &mut eps);
        normals(&mut noise_rng, b * w.m * d, &mut proj);
        let rows = idx.iter().map(|&i| i as usize);
        let batch = batch_of(rows, table, eps.clone(), proj.clone(), w, &device);
        let losses = if nonfactorized {
            let (vae_next, prior_next, losses) = nonfactorized_step(
                (vae, &mut vae_opt),
                (prior, &mut prior_opt),
                &batch,
                variance,
                config.learning_rate,
            );
            (vae, prior) = (vae_next, prior_next);
            losses
        } else {
            // The factorized prior learns by the ELBO alone, with the VAE.
            let t = terms(&vae, &prior, &prior, &batch, variance);
            let losses = (scalar(t.neg_elbo.clone().detach()), scalar(t.mse.detach()), Ok(0.0));
            let mut grads = t.neg_elbo.backward();
            let vae_grads = GradientsParams::from_module(&mut grads, &vae);
            let prior_grads = GradientsParams::from_module(&mut grads, &prior);
            vae = vae_opt.step(config.learning_rate, vae, vae_grads);
            prior = prior_opt.step(config.learning_rate, prior, prior_grads);
            losses
        };
        log.sum_elbo += losses.0?;
        log.sum_mse += losses.1?;
        log.sum_ssm += losses.2?;
        progress.advance(1);
        LearnError::check_interrupted(progress)?;

        if (update + 1) % config.eval_every == 0 || update + 1 == config.updates {
            log.checkpoint(update, config, (&vae, &prior), holdout_batch.as_ref())?;
        }
    }

    let (best_holdout, best_update, vae, prior) = match log.best {
        Some(b) => b,
        None => (f64::NAN, 0, vae.valid(), prior.valid()),
    };
    let model = NfIvae {
        vae,
        prior,
        x_mean,
        x_scale,
        n_actions: demos.n_actions(),
        envs: demos.env_indices().to_vec(),
    };
    let report = Phase1Report {
        prior: config.prior,
        latent_dim: d,
        train_rows: train_rows.len(),
        holdout_rows: holdout.len(),
        log: log.points,
        best_update,
        best_holdout,
        wall_seconds: start.elapsed().as_secs_f64(),
    };
    Ok((model, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tensor2(v: Vec<f32>, shape: [usize; 2]) -> Tensor<2> {
        Tensor::from_data(TensorData::new(v, shape), &nn::cpu())
    }

    fn read(t: Tensor<2>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().unwrap()
    }

    fn prior(kind: PriorKind, d: usize, du: usize, seed: u64) -> Prior {
        let config = Phase1Config {
            prior: kind,
            ..Phase1Config::default()
        };
        Prior::init(&config, d, du, &mut Pcg64::from_seed(seed), &nn::cpu()).unwrap()
    }

    /// `log p~(z | u)` of one row at `z` (f32 through burn, widened).
    fn log_p(p: &Prior, z: &[f64], u: &[f32]) -> f64 {
        let zt = tensor2(z.iter().map(|&v| v as f32).collect(), [1, z.len()]);
        let ut = tensor2(u.to_vec(), [1, u.len()]);
        f64::from(read(p.log_density(zt, ut))[0])
    }

    #[test]
    fn score_and_hessian_trace_match_finite_differences() {
        let (d, du) = (3, 4);
        let mut p = prior(PriorKind::NonFactorized, d, du, 7);
        // Scale lambda_NN up so that T_NN's curvature dominates the
        // quadratic term's and an error in the jets shows.
        let mut lambda = p.lambda_net.as_ref().unwrap().to_dense().unwrap();
        let mut layers = lambda.layers().to_vec();
        let last = layers.last_mut().unwrap();
        last.weights.iter_mut().for_each(|w| *w *= 30.0);
        last.bias.iter_mut().for_each(|b| *b *= 30.0);
        lambda = crate::nn::DenseMlp::new(layers, lambda.activation()).unwrap();
        p.lambda_net = Some(Mlp::from_dense(&lambda, &nn::cpu()).unwrap());
        let mut rng = Pcg64::from_seed(8);
        for _ in 0..5 {
            let z: Vec<f64> = (0..d).map(|_| rng.uniform(-1.0, 1.0)).collect();
            let u = vec![1.0, 0.0, 0.0, 1.0];
            // Exact trace: the basis vectors as projections.
            let mut eye = vec![0.0f32; d * d];
            for i in 0..d {
                eye[i * d + i] = 1.0;
            }
            let (s, c) = p.score(
                tensor2(z.iter().map(|&v| v as f32).collect(), [1, d]),
                tensor2(u.clone(), [1, du]),
                Tensor::from_data(TensorData::new(eye, [1, d, d]), &nn::cpu()),
            );
            let (s, c) = (read(s), read(c));
            // Finite differences of log p~ itself (f32 evaluation, so a wide step).
            let h = 1e-2;
            let at = |i: usize, t: f64| {
                let mut q = z.clone();
                q[i] += t;
                log_p(&p, &q, &u)
            };
            for i in 0..d {
                let (plus, mid, minus) = (at(i, h), at(i, 0.0), at(i, -h));
                let fd1 = (plus - minus) / (2.0 * h);
                let fd2 = (plus - 2.0 * mid + minus) / (h * h);
                assert!(
                    (f64::from(s[i]) - fd1).abs() < 2e-3 * (1.0 + fd1.abs()),
                    "score {i}: {} vs {fd1}",
                    s[i]
                );
                assert!(
                    (f64::from(c[i]) - fd2).abs() < 2e-2 * (1.0 + fd2.abs()),
                    "H_ii {i}: {} vs {fd2}",
                    c[i]
                );
            }
        }
    }

    #[test]
    fn ssm_vr_is_unbiased_for_the_exact_objective() {
        // mean_v v^T H v -> tr H for v ~ N(0, I): SSM-VR with many
        // projections approaches tr H + ||s||^2 / 2 (basis projections).
        let (d, du) = (4, 3);
        let p = prior(PriorKind::NonFactorized, d, du, 9);
        let mut rng = Pcg64::from_seed(10);
        let n = 8;
        let z: Vec<f32> = (0..n * d).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
        let mut u = vec![0.0f32; n * du];
        for i in 0..n {
            u[i * du + i % du] = 1.0;
        }
        let mut eye = vec![0.0f32; n * d * d];
        for r in 0..n {
            for i in 0..d {
                eye[r * d * d + i * d + i] = 1.0;
            }
        }
        let exact_proj = Tensor::from_data(TensorData::new(eye, [n, d, d]), &nn::cpu());
        // With the basis, mean over M = tr H / d; scale back to tr H.
        let (s, c) = p.score(tensor2(z.clone(), [n, d]), tensor2(u.clone(), [n, du]), exact_proj);
        let (s, c) = (read(s), read(c));
        let exact: f64 = (0..n)
            .map(|r| {
                let tr: f64 = (0..d).map(|i| f64::from(c[r * d + i])).sum();
                let s2: f64 = (0..d).map(|i| f64::from(s[r * d + i]).powi(2)).sum();
                tr + 0.5 * s2
            })
            .sum::<f64>()
            / n as f64;
        let m = 4000;
        let v: Vec<f32> = (0..n * m * d).map(|_| rng.standard_normal() as f32).collect();
        let est = f64::from(
            p.ssm_vr(
                tensor2(z, [n, d]),
                tensor2(u, [n, du]),
                Tensor::from_data(TensorData::new(v, [n, m, d]), &nn::cpu()),
            )
            .into_data()
            .try_to_vec::<f32>()
            .unwrap()[0],
        );
        // Standard error of the mean of v^T H v over n*m draws is about
        // sqrt(2) ||H||_F / sqrt(n m); 4 of them is a loose, honest bound.
        let h_norm: f64 = (0..n * d).map(|i| f64::from(c[i]).abs()).sum::<f64>() / n as f64;
        let tol = 4.0 * 2f64.sqrt() * h_norm / ((n * m) as f64).sqrt() + 1e-4;
        assert!((est - exact).abs() < tol, "SSM-VR {est} vs exact {exact} (tol {tol})");
    }

    #[test]
    fn factorized_prior_is_a_normalized_gaussian() {
        let (d, du) = (2, 3);
        let p = prior(PriorKind::Factorized, d, du, 2);
        let u = vec![0.0, 1.0, 0.0];
        // Integrate exp(log p) on a grid: 1 up to quadrature error.
        let (eta1, eta2) = p.natural(tensor2(u.clone(), [1, du]));
        let (eta1, eta2) = (read(eta1), read(eta2));
        let mut total = 0.0;
        let step = 0.05;
        let span = |i: usize| {
            let var = -0.5 / f64::from(eta2[i]);
            let mean = f64::from(eta1[i]) * var;
            (mean - 8.0 * var.sqrt(), mean + 8.0 * var.sqrt())
        };
        let ((a0, b0), (a1, b1)) = (span(0), span(1));
        let (n0, n1) = (((b0 - a0) / step) as usize, ((b1 - a1) / step) as usize);
        let (s0, s1) = ((b0 - a0) / n0 as f64, (b1 - a1) / n1 as f64);
        for i in 0..n0 {
            for j in 0..n1 {
                let z = [a0 + (i as f64 + 0.5) * s0, a1 + (j as f64 + 0.5) * s1];
                total += log_p(&p, &z, &u).exp() * s0 * s1;
            }
        }
        assert!((total - 1.0).abs() < 1e-3, "integral {total}");
    }

    #[test]
    fn the_elbo_leaves_the_frozen_prior_alone() {
        // The NF-iVAE's ELBO term must give the prior no gradient; SSM-VR
        // must give the encoder none.
        let device = nn::cpu().autodiff();
        let config = Phase1Config::default();
        let mut rng = Pcg64::from_seed(1);
        let (dx, d, du, b) = (3, 3, 4, 5);
        let vae = Vae {
            encoder: Mlp::init(dx + du, 2 * d, &config.encoder, &mut rng, &device).unwrap(),
            decoder: Mlp::init(d, dx, &config.decoder, &mut rng, &device).unwrap(),
            latent_dim: d,
        };
        let prior = Prior::init(&config, d, du, &mut rng, &device).unwrap();
        let mut draw = |k: usize| -> Vec<f32> { (0..k).map(|_| rng.standard_normal() as f32).collect() };
        let batch = Batch {
            x: Tensor::from_data(TensorData::new(draw(b * dx), [b, dx]), &device),
            u: Tensor::from_data(TensorData::new(draw(b * du), [b, du]), &device),
            eps: Tensor::from_data(TensorData::new(draw(b * d), [b, d]), &device),
            projections: Tensor::from_data(TensorData::new(draw(b * 10 * d), [b, 10, d]), &device),
        };
        let frozen = prior.clone().no_grad();
        let t = terms(&vae, &frozen, &prior, &batch, 0.01);
        let mut grads = t.neg_elbo.backward();
        assert!(GradientsParams::from_module(&mut grads, &prior).is_empty());
        assert!(!GradientsParams::from_module(&mut grads, &vae).is_empty());
        let t = terms(&vae, &frozen, &prior, &batch, 0.01);
        let mut grads = t.ssm.backward();
        assert!(GradientsParams::from_module(&mut grads, &vae).is_empty());
        assert!(!GradientsParams::from_module(&mut grads, &prior).is_empty());
    }

    /// The means over the conditioning read the observation alone: the
    /// same observations under other actions and environments give the
    /// same values, which are the average of `means` under each fixed
    /// `(a, e)`; the means given each row's own `u` move with it.
    #[test]
    fn means_over_the_conditioning_do_not_read_the_rows_labels() {
        let mut rng = Pcg64::from_seed(3);
        let n = 64;
        let obs: Vec<f32> = (0..n * 3).map(|_| rng.standard_normal() as f32).collect();
        let actions: Vec<i64> = (0..n).map(|i| (i % 2) as i64).collect();
        let envs: Vec<u32> = (0..n).map(|i| if i < n / 2 { 0 } else { 1 }).collect();
        let demos = Demonstrations::from_parts(3, 2, obs.clone(), actions.clone(), envs.clone()).unwrap();
        let config = Phase1Config {
            latent_dim: Some(2),
            updates: 20,
            eval_every: 10,
            batch_size: 16,
            ..Phase1Config::default()
        };
        let (model, _) = train(&demos, &config, &crate::progress::Silent).unwrap();
        let swapped = Demonstrations::from_parts(
            3,
            2,
            obs.clone(),
            actions.iter().map(|a| 1 - a).collect(),
            envs.iter().map(|e| 1 - e).collect(),
        )
        .unwrap();
        let over = model.means_over_conditioning(&demos).unwrap();
        assert_eq!(over, model.means_over_conditioning(&swapped).unwrap());
        assert_ne!(model.means(&demos).unwrap(), model.means(&swapped).unwrap());
        let mut average = vec![0.0; over.len()];
        for a in 0..2 {
            for e in 0..2u32 {
                let fixed = Demonstrations::from_parts(3, 2, obs.clone(), vec![a; n], vec![e; n]).unwrap();
                for (sum, m) in average.iter_mut().zip(model.means(&fixed).unwrap()) {
                    *sum += m / 4.0;
                }
            }
        }
        for (a, b) in over.iter().zip(&average) {
            assert!((a - b).abs() <= 1e-12 * a.abs().max(1.0), "{a} {b}");
        }
    }

    #[test]
    fn the_two_thread_step_is_one_backward_of_the_sum() {
        // nonfactorized_step's weights must be the bits that one Adam step
        // per module on the gradient of -ELBO + SSM-VR gives, over several
        // updates (Adam's moments included).
        let device = nn::cpu().autodiff();
        let config = Phase1Config::default();
        let mut rng = Pcg64::from_seed(11);
        let (dx, d, du, b, m) = (4, 3, 5, 16, 10);
        let vae = Vae {
            encoder: Mlp::init(dx + du, 2 * d, &config.encoder, &mut rng, &device).unwrap(),
            decoder: Mlp::init(d, dx, &config.decoder, &mut rng, &device).unwrap(),
            latent_dim: d,
        };
        let prior = Prior::init(&config, d, du, &mut rng, &device).unwrap();
        let batches: Vec<Batch> = (0..4)
            .map(|_| {
                let mut draw = |k: usize| -> Vec<f32> { (0..k).map(|_| rng.standard_normal() as f32).collect() };
                Batch {
                    x: Tensor::from_data(TensorData::new(draw(b * dx), [b, dx]), &device),
                    u: Tensor::from_data(TensorData::new(draw(b * du), [b, du]), &device),
                    eps: Tensor::from_data(TensorData::new(draw(b * d), [b, d]), &device),
                    projections: Tensor::from_data(TensorData::new(draw(b * m * d), [b, m, d]), &device),
                }
            })
            .collect();
        let lr = 1e-2;
        let (mut v1, mut p1) = (vae.clone(), prior.clone());
        let (mut o1, mut q1) = (AdamConfig::new().init(), AdamConfig::new().init());
        let (mut v2, mut p2) = (vae, prior);
        let (mut o2, mut q2) = (AdamConfig::new().init(), AdamConfig::new().init());
        for batch in &batches {
            let losses;
            (v1, p1, losses) = nonfactorized_step((v1, &mut o1), (p1, &mut q1), batch, 0.01, lr);
            let frozen = p2.clone().no_grad();
            let t = terms(&v2, &frozen, &p2, batch, 0.01);
            assert_eq!(
                losses.0.unwrap().to_bits(),
                scalar(t.neg_elbo.clone().detach()).unwrap().to_bits()
            );
            assert_eq!(
                losses.2.unwrap().to_bits(),
                scalar(t.ssm.clone().detach()).unwrap().to_bits()
            );
            let mut grads = (t.neg_elbo + t.ssm).backward();
            let vae_grads = GradientsParams::from_module(&mut grads, &v2);
            let prior_grads = GradientsParams::from_module(&mut grads, &p2);
            v2 = o2.step(lr, v2, vae_grads);
            p2 = q2.step(lr, p2, prior_grads);
        }
        let bits = |net: &Mlp| -> Vec<u32> {
            let dense = net.to_dense().unwrap();
            dense
                .layers()
                .iter()
                .flat_map(|l| l.weights.iter().chain(&l.bias).map(|w| w.to_bits()))
                .collect()
        };
        assert_eq!(bits(&v1.encoder), bits(&v2.encoder));
        assert_eq!(bits(&v1.decoder), bits(&v2.decoder));
        assert_eq!(bits(&p1.lambda_f), bits(&p2.lambda_f));
        assert_eq!(bits(p1.t_net.as_ref().unwrap()), bits(p2.t_net.as_ref().unwrap()));
        assert_eq!(
            bits(p1.lambda_net.as_ref().unwrap()),
            bits(p2.lambda_net.as_ref().unwrap())
        );
        // The steps moved the weights (so the comparison is not of the
        // initial ones).
        let init = Mlp::init(dx + du, 2 * d, &config.encoder, &mut Pcg64::from_seed(11), &device).unwrap();
        assert_ne!(bits(&v1.encoder), bits(&init));
    }
}
