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
//!    T)`, so no enumeration of the `2^d` graphs is needed. Returns are
//!    standardized over the episodes so far, so `T` is in standard
//!    deviations of the return. After the last episode the mode graph,
//!    `G_j = [w_j > 0]`, is the result.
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
}

impl Default for PolicyExecution {
    fn default() -> Self {
        Self {
            episodes: 20,
            temperature: 1.0,
            ridge: 1.0,
            seed: policy::SELECTION_SEED,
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
        w = fit_linear_q(&episodes, d, config.ridge);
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

/// Ridge regression of the standardized returns on the graphs with an
/// unpenalized intercept; returns `w`.
pub fn fit_linear_q(episodes: &[SelectionEpisode], d: usize, ridge: f64) -> Vec<f64> {
    let n = episodes.len();
    let mean = episodes.iter().map(|e| e.ret).sum::<f64>() / n as f64;
    let var = episodes.iter().map(|e| (e.ret - mean).powi(2)).sum::<f64>() / n as f64;
    if var <= 0.0 {
        // Every return equal: no evidence either way.
        return vec![0.0; d];
    }
    let sd = var.sqrt();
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
        let w = fit_linear_q(&episodes, 3, 0.1);
        assert!(w[0] > 0.5 && w[2] < -0.2 && w[1].abs() < 0.1, "{w:?}");
        assert_eq!(fit_linear_q(&episodes[..1], 3, 1.0), vec![0.0; 3]);
    }
}
