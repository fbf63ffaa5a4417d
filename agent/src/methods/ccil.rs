//! CCIL, causal confusion in imitation learning (de Haan, Jayaraman and
//! Levine 2019), with graph selection by policy execution.
//!
//! 1. Train a graph-parameterized policy `pi([x * G, G])`: every training
//!    row gets its own graph `G ~ Bernoulli(mask_prob)^d` over the `d` dims
//!    of `x` (the observation dims are the disentangled factors here, so
//!    de Haan's representation `f` is the identity), with the BC loop of
//!    [`crate::methods::bc::fit`].
//! 2. Select the graph by policy execution in an environment the user
//!    names: a linear model `Q(G) = w . G + b` of the episode return, fit by
//!    ridge regression on every episode so far, with `G` of the next episode
//!    drawn from the Boltzmann distribution `p(G) ~ exp(Q(G) / T)`. Under a
//!    linear `Q` that distribution factorizes, `p(G_j = 1) = sigmoid(w_j /
//!    T)`, so no enumeration of the `2^d` graphs is needed. After the last
//!    episode the mode graph, `G_j = [w_j > 0]`, is the result.
//!
//! de Haan et al.'s code (`SoftQAlgo`) runs the same loop: one episode per
//! iteration, `w` from zero, sklearn's `Ridge(alpha=1)` of the return on the
//! mask after every episode (intercept unpenalized), masks drawn from
//! `Bernoulli(logits = w / T)`, the dims with positive coefficients at the
//! end. It differs from ours in one place: it regresses the raw return, at a
//! temperature in the return's units (10 in its runs), where we standardize
//! the returns over the episodes so far and take `T` in standard deviations
//! (default 1), so one temperature means the same exploration on CartPole's
//! 0-500 returns as on Acrobot's -500-0. `returns: "raw"` with `temperature:
//! 10` is de Haan's rule exactly.
//!
//! The reference code reduced CCIL to input dropout (no graph, no
//! selection); [`GraphSelection::None`] is that mode (acting with every dim
//! shown), and every report says which mode ran and how many environment
//! episodes the selection used.

use burn::tensor::{Device, Tensor, TensorData};
use ibc_envs::{EnvSpec, Pcg64, make};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::data::{self, Demonstrations, LearnError};
use crate::methods::bc::{self, BcConfig, FitReport, InputMap, NoIrm};
use crate::nn::DensePolicyNet;
use crate::policy::{self, LearnedPolicy, PolicyInput};
use crate::progress::Progress;

/// Seed stream of the training masks.
pub const STREAM_MASK: u128 = 0x6d61_736b;
/// Seed stream of the graphs drawn during selection.
pub const STREAM_GRAPH: u128 = 0x6772_6170;

/// Graph selection by policy execution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyExecution {
    /// Environment episodes to spend (de Haan: about 20 suffice on simple
    /// tasks).
    pub episodes: usize,
    /// Boltzmann temperature, in standard deviations of the return.
    pub temperature: f64,
    /// Ridge penalty on `w` (not on the intercept).
    pub ridge: f64,
    /// Episode `i` of the selection resets with seed `seed + i`, disjoint
    /// from the evaluation seeds.
    pub seed: u64,
    /// What the ridge regression fits: the standardized returns (ours) or
    /// the raw ones (de Haan's; left out of the JSON when standardized, so
    /// sweeps' job hashes stay).
    #[serde(skip_serializing_if = "SelectionReturns::is_standardized")]
    pub returns: SelectionReturns,
}

/// What CCIL's ridge regression fits ([`PolicyExecution::returns`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SelectionReturns {
    /// Returns standardized over the episodes so far: `T` in standard
    /// deviations.
    #[default]
    Standardized,
    /// Raw returns: `T` in the return's units (de Haan et al.'s code).
    Raw,
}

impl SelectionReturns {
    fn is_standardized(&self) -> bool {
        *self == SelectionReturns::Standardized
    }
}

impl Default for PolicyExecution {
    fn default() -> Self {
        Self {
            episodes: 20,
            temperature: 1.0,
            ridge: 1.0,
            seed: policy::SELECTION_SEED,
            returns: SelectionReturns::Standardized,
        }
    }
}

/// How CCIL picks its graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum GraphSelection {
    /// de Haan's policy-execution intervention.
    PolicyExecution(PolicyExecution),
    /// No selection: every dim shown (what the reference code's input
    /// dropout amounts to).
    None,
}

/// Every hyperparameter of CCIL.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CcilConfig {
    /// The training loop (network, Adam, batch, updates, seed), without
    /// the IRMv1 penalty.
    pub bc: BcConfig<NoIrm>,
    /// Probability that a dim is shown in a training graph.
    pub mask_prob: f64,
    /// Graph selection.
    pub selection: GraphSelection,
}

impl Default for CcilConfig {
    fn default() -> Self {
        Self {
            bc: BcConfig::default(),
            mask_prob: 0.5,
            selection: GraphSelection::PolicyExecution(PolicyExecution::default()),
        }
    }
}

/// One selection episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectionEpisode {
    /// The graph the policy acted with.
    pub graph: Vec<bool>,
    /// Its return.
    pub ret: f64,
}

/// What the selection did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectionReport {
    /// `"policy_execution"` or `"none"`.
    pub mode: String,
    /// The environment index it ran in (`None` without selection).
    pub env_index: Option<u32>,
    /// Environment episodes used.
    pub episodes_used: usize,
    /// Every episode.
    pub episodes: Vec<SelectionEpisode>,
    /// The final `w` of `Q(G) = w . G + b` (standardized returns).
    pub weights: Vec<f64>,
    /// The chosen graph.
    pub graph: Vec<bool>,
}

/// The CCIL report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CcilReport {
    /// Training of the graph-parameterized policy.
    pub fit: FitReport,
    /// Graph selection.
    pub selection: SelectionReport,
}

/// A trained CCIL policy.
#[derive(Debug, Clone, PartialEq)]
pub struct Trained {
    /// The graph-parameterized network (input `[x * G, G]`).
    pub net: DensePolicyNet,
    /// The selected graph.
    pub graph: Vec<bool>,
    /// The record.
    pub report: CcilReport,
}

impl Trained {
    /// The policy with the selected graph.
    pub fn policy(&self) -> LearnedPolicy {
        LearnedPolicy::new(self.net.clone(), self.input(), self.graph.len())
    }

    /// The input the policy reads.
    pub fn input(&self) -> PolicyInput {
        PolicyInput::Graph {
            mask: self.graph.clone(),
        }
    }
}

/// Random graphs per training row.
struct GraphMasks {
    rng: Pcg64,
    prob: f64,
}

impl InputMap for GraphMasks {
    fn input_dim(&self, obs_dim: usize) -> usize {
        2 * obs_dim
    }
    fn apply(&mut self, obs: Tensor<2>, device: &Device) -> Tensor<2> {
        let [n, d] = obs.dims();
        // burn takes the values by value: a fresh vector per batch is the
        // one allocation the tensor needs anyway.
        let (rng, prob) = (&mut self.rng, self.prob);
        let mask: Vec<f32> = (0..n * d).map(|_| f32::from(u8::from(rng.random() < prob))).collect();
        let g = Tensor::<2>::from_data(TensorData::new(mask, [n, d]), device);
        Tensor::cat(vec![obs * g.clone(), g], 1)
    }
    fn apply_eval(&mut self, obs: Tensor<2>, device: &Device) -> Tensor<2> {
        let [n, d] = obs.dims();
        let g = Tensor::<2>::ones([n, d], device);
        Tensor::cat(vec![obs, g], 1)
    }
}

/// Trains CCIL on `demos` and selects its graph in `selection_env` (the
/// environment CCIL may interact with; unused without selection).
/// `progress` sees two stages: the policy's updates and the selection's
/// episodes.
pub fn train(
    demos: &Demonstrations,
    config: &CcilConfig,
    selection_env: &EnvSpec,
    progress: &dyn Progress,
) -> Result<Trained, LearnError> {
    if !(config.mask_prob > 0.0 && config.mask_prob < 1.0) {
        return Err(LearnError::Config(format!(
            "mask_prob must be in (0, 1), got {}",
            config.mask_prob
        )));
    }
    let mut masks = GraphMasks {
        rng: data::stream(config.bc.seed, STREAM_MASK),
        prob: config.mask_prob,
    };
    progress.begin("CCIL policy", config.bc.updates as u64);
    let fitted = bc::fit(demos, &config.bc.clone().into_optional(), &mut masks, progress)?;
    let d = demos.dim();
    let selection = match &config.selection {
        GraphSelection::None => SelectionReport {
            mode: "none".into(),
            env_index: None,
            episodes_used: 0,
            episodes: Vec::new(),
            weights: Vec::new(),
            graph: vec![true; d],
        },
        GraphSelection::PolicyExecution(pe) => {
            progress.begin("CCIL graph selection (episodes)", pe.episodes as u64);
            select_graph(&fitted.net, d, pe, selection_env, config.bc.seed, progress)?
        }
    };
    Ok(Trained {
        net: fitted.net,
        graph: selection.graph.clone(),
        report: CcilReport {
            fit: fitted.report,
            selection,
        },
    })
}

/// de Haan's policy-execution graph selection (module docs).
pub fn select_graph(
    net: &DensePolicyNet,
    d: usize,
    config: &PolicyExecution,
    env_spec: &EnvSpec,
    seed: u64,
    progress: &dyn Progress,
) -> Result<SelectionReport, LearnError> {
    if config.episodes == 0 {
        return Err(LearnError::Config("selection needs at least one episode".into()));
    }
    let temperature_ok = config.temperature.is_finite() && config.temperature > 0.0;
    let ridge_ok = config.ridge.is_finite() && config.ridge >= 0.0;
    if !(temperature_ok && ridge_ok) {
        return Err(LearnError::Config(
            "temperature must be positive and ridge non-negative".into(),
        ));
    }
    policy::last_seed(config.seed, config.episodes)?;
    let mut env = make(env_spec)?;
    if env.observation_space().dim() != d {
        return Err(LearnError::Data(format!(
            "the selection environment observes {} dims, the policy reads {d}",
            env.observation_space().dim()
        )));
    }
    let mut rng = data::stream(seed, STREAM_GRAPH);
    let mut w = vec![0.0; d];
    let mut episodes = Vec::new(); // grows: `config.episodes` comes from the user
    for i in 0..config.episodes {
        let graph: Vec<bool> = w
            .iter()
            .map(|&wj: &f64| rng.random() < 1.0 / (1.0 + (-wj / config.temperature).exp()))
            .collect();
        let mut policy = LearnedPolicy::new(net.clone(), PolicyInput::Graph { mask: graph.clone() }, d);
        let ep = policy::run_episode(env.as_mut(), &mut policy, Some(config.seed + i as u64), |_| {
            Ok::<(), ibc_envs::EnvError>(())
        })?;
        episodes.push(SelectionEpisode { graph, ret: ep.ret });
        w = fit_linear_q(&episodes, d, config.ridge, config.returns);
        progress.advance(1);
        LearnError::check_interrupted(progress)?;
    }
    let graph = w.iter().map(|&wj| wj > 0.0).collect();
    Ok(SelectionReport {
        mode: "policy_execution".into(),
        env_index: env_spec.env_index,
        episodes_used: episodes.len(),
        episodes,
        weights: w,
        graph,
    })
}

/// Ridge regression of the (standardized or raw) returns on the graphs
/// with an unpenalized intercept; returns `w`.
pub fn fit_linear_q(episodes: &[SelectionEpisode], d: usize, ridge: f64, returns: SelectionReturns) -> Vec<f64> {
    let n = episodes.len();
    let mean = episodes.iter().map(|e| e.ret).sum::<f64>() / n as f64;
    let var = episodes.iter().map(|e| (e.ret - mean).powi(2)).sum::<f64>() / n as f64;
    if var <= 0.0 {
        // Every return equal: no evidence either way.
        return vec![0.0; d];
    }
    // The intercept is unpenalized, so centring changes only it: raw
    // returns give `w` scaled by the standard deviation.
    let sd = match returns {
        SelectionReturns::Standardized => var.sqrt(),
        SelectionReturns::Raw => 1.0,
    };
    let x = DMatrix::from_fn(n, d + 1, |r, c| {
        if c == d {
            1.0
        } else {
            f64::from(u8::from(episodes[r].graph[c]))
        }
    });
    let y = DVector::from_iterator(n, episodes.iter().map(|e| (e.ret - mean) / sd));
    let mut gram = x.transpose() * &x;
    for j in 0..d {
        gram[(j, j)] += ridge;
    }
    // A tiny jitter keeps the system solvable with ridge 0 and few episodes.
    for j in 0..=d {
        gram[(j, j)] += 1e-9;
    }
    let rhs = x.transpose() * y;
    match gram.clone().cholesky() {
        Some(c) => c.solve(&rhs).iter().take(d).copied().collect(),
        None => gram
            .lu()
            .solve(&rhs)
            .map_or_else(|| vec![0.0; d], |b| b.iter().take(d).copied().collect()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_q_finds_the_dims_that_matter() {
        // Return = 10 * G0 - 5 * G2 + noise-free: w0 > 0, w2 < 0, w1 ~ 0.
        let mut rng = Pcg64::from_seed(3);
        let episodes: Vec<SelectionEpisode> = (0..40)
            .map(|_| {
                let graph: Vec<bool> = (0..3).map(|_| rng.random() < 0.5).collect();
                let ret = 10.0 * f64::from(u8::from(graph[0])) - 5.0 * f64::from(u8::from(graph[2]));
                SelectionEpisode { graph, ret }
            })
            .collect();
        let w = fit_linear_q(&episodes, 3, 0.1, SelectionReturns::Standardized);
        assert!(w[0] > 0.5 && w[2] < -0.2 && w[1].abs() < 0.1, "{w:?}");
        assert_eq!(
            fit_linear_q(&episodes[..1], 3, 1.0, SelectionReturns::Standardized),
            vec![0.0; 3]
        );
        // Raw returns: the same fit in the return's units.
        let mean = episodes.iter().map(|e| e.ret).sum::<f64>() / 40.0;
        let sd = (episodes.iter().map(|e| (e.ret - mean).powi(2)).sum::<f64>() / 40.0).sqrt();
        let raw = fit_linear_q(&episodes, 3, 0.1, SelectionReturns::Raw);
        for (r, s) in raw.iter().zip(&w) {
            assert!((r - sd * s).abs() < 1e-6 * sd, "{raw:?} vs {sd} * {w:?}");
        }
    }

    #[test]
    fn ridge_with_one_dim_is_the_closed_form() {
        // sklearn's Ridge(alpha) with an intercept, one regressor: w =
        // S_xy / (S_xx + alpha) over centred sums.
        let data = [(true, 12.0), (false, 3.0), (true, 9.0), (true, 15.0), (false, 6.0)];
        let episodes: Vec<SelectionEpisode> = data
            .iter()
            .map(|&(g, ret)| SelectionEpisode { graph: vec![g], ret })
            .collect();
        let xs: Vec<f64> = data.iter().map(|&(g, _)| f64::from(u8::from(g))).collect();
        let ys: Vec<f64> = data.iter().map(|&(_, r)| r).collect();
        let (mx, my) = (xs.iter().sum::<f64>() / 5.0, ys.iter().sum::<f64>() / 5.0);
        let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
        let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
        let expected = sxy / (sxx + 1.0);
        let w = fit_linear_q(&episodes, 1, 1.0, SelectionReturns::Raw);
        assert!((w[0] - expected).abs() < 1e-6, "{} vs {expected}", w[0]);
    }
}
