//! DQN with soft target updates: the experts that generate the
//! demonstrations (algorithm, hyperparameters and targets in
//! `docs/experts.md`).
//!
//! The algorithm is the reference code's (the Udacity-style DQN the paper's
//! authors used), readable top to bottom in [`train`]:
//!
//! 1. act epsilon-greedily on the task's true state `s`;
//! 2. store `(s, a, r, s', terminated)` in a uniform replay buffer;
//! 3. every `update_every` steps, once the buffer holds a batch, sample a
//!    minibatch and take one Adam step on the mean squared TD error against
//!    `r + gamma * max_a' Q_target(s', a') * (1 - terminated)` (Double DQN:
//!    the online network picks `a'`), then move the target network towards
//!    the online one, `theta_target <- tau * theta + (1 - tau) * theta_target`;
//! 4. after each episode multiply epsilon by `eps_decay` (floor `eps_end`);
//! 5. stop when the average return of the last `window` episodes reaches the
//!    task's target, or after `max_episodes`.
//!
//! Two deliberate differences from the reference code: bootstrapping is cut
//! only on termination, not on time-limit truncation (gymnasium's API
//! separates the two; the reference's old gym API did not), and an optional
//! checkpoint selection ([`SelectionConfig`], off by default) evaluates the
//! greedy policy on dedicated selection seeds during training, keeps the
//! best network and may train on past the stop rule.
//!
//! Everything random comes from [`DqnConfig::seed`] through separate
//! numpy-style `SeedSequence` streams (environment, initial weights,
//! exploration, minibatch sampling), and burn's Flex backend runs on one
//! thread, so a seed fixes the trained weights bit for bit.

use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Int, Tensor, TensorData};
use ibc_envs::{Action, Env, EnvError, EnvSpec, Pcg64, ResetOptions, SeedSequence, Space, Task, make};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::nn::{self, DenseMlp, Mlp, MlpConfig, NnError};
use crate::policy::GreedyQ;
use crate::policy::{self, EvalSummary};
use crate::progress::{Progress, Silent};

/// Errors of DQN training.
#[derive(Debug, Error)]
pub enum DqnError {
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The network could not be built or read back.
    #[error(transparent)]
    Nn(#[from] NnError),
    /// The configuration is inconsistent.
    #[error("invalid DQN configuration: {0}")]
    Config(String),
}

/// Checkpoint selection: evaluate the greedy policy on dedicated
/// selection seeds (disjoint from the evaluation seeds, see
/// [`policy::SELECTION_SEED`]) every few training episodes, keep the best
/// network, and optionally train on past the stop rule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SelectionConfig {
    /// Greedy episodes per checkpoint evaluation; 0 turns selection off
    /// (training stops at the stop rule and returns the last network).
    pub episodes: usize,
    /// Selection episode `i` resets with seed `seed + i`.
    pub seed: u64,
    /// Training episodes between checkpoint evaluations.
    pub every: usize,
    /// Evaluate only once the moving-average training return reaches this
    /// (`None`: from the start).
    pub min_avg_return: Option<f64>,
    /// Training episodes allowed after the stop rule fired (`None`: up to
    /// `max_episodes`).
    pub extra_episodes: Option<usize>,
    /// Stop as soon as a checkpoint's mean greedy return reaches this.
    pub good_enough: Option<f64>,
}

impl Default for SelectionConfig {
    fn default() -> Self {
        Self {
            episodes: 0,
            seed: policy::SELECTION_SEED,
            every: 10,
            min_avg_return: None,
            extra_episodes: None,
            good_enough: None,
        }
    }
}

/// Every hyperparameter of DQN. The defaults are the paper's reference
/// code's (`docs/experts.md`); `target_return` defaults per task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DqnConfig {
    /// The one seed everything random derives from.
    pub seed: u64,
    /// Hidden layers of the Q-network (64-64 ReLU).
    pub net: MlpConfig,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Adam's epsilon (PyTorch's default 1e-8, as the reference used).
    pub adam_epsilon: f64,
    /// Replay buffer capacity (oldest transitions are overwritten).
    pub buffer_size: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Discount factor.
    pub gamma: f64,
    /// Soft target update rate.
    pub tau: f64,
    /// Environment steps between learning steps (each followed by a soft
    /// update).
    pub update_every: usize,
    /// Initial exploration rate.
    pub eps_start: f64,
    /// Final exploration rate.
    pub eps_end: f64,
    /// Per-episode multiplicative decay of epsilon.
    pub eps_decay: f64,
    /// Double DQN: the online network chooses the bootstrap action.
    pub double_dqn: bool,
    /// Training stops after this many episodes at the latest.
    pub max_episodes: usize,
    /// Stop when the moving average of the returns reaches this; `None`
    /// uses [`default_target_return`] of the task.
    pub target_return: Option<f64>,
    /// Episodes in the moving average of the stop rule.
    pub window: usize,
    /// Checkpoint selection (off by default).
    pub selection: SelectionConfig,
}

impl Default for DqnConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            net: MlpConfig::default(),
            learning_rate: 5e-4,
            adam_epsilon: 1e-8,
            buffer_size: 100_000,
            batch_size: 64,
            gamma: 0.99,
            tau: 1e-3,
            update_every: 4,
            eps_start: 1.0,
            eps_end: 0.01,
            eps_decay: 0.995,
            double_dqn: false,
            max_episodes: 2000,
            target_return: None,
            window: 100,
            selection: SelectionConfig::default(),
        }
    }
}

impl DqnConfig {
    fn validate(&self) -> Result<(), DqnError> {
        let bad = |m: &str| Err(DqnError::Config(m.into()));
        if self.batch_size == 0 || self.buffer_size < self.batch_size {
            return bad("need 0 < batch_size <= buffer_size");
        }
        // Guards against a mistyped value exhausting memory: the buffer
        // holds `buffer_size` transitions up front.
        if self.batch_size > crate::data::MAX_BATCH_SIZE || self.buffer_size > MAX_BUFFER_SIZE {
            return bad(&format!(
                "need batch_size <= {} and buffer_size <= {MAX_BUFFER_SIZE}",
                crate::data::MAX_BATCH_SIZE
            ));
        }
        if self.update_every == 0 || self.window == 0 || self.max_episodes == 0 {
            return bad("update_every, window and max_episodes must be positive");
        }
        if !(0.0..=1.0).contains(&self.gamma) || !(0.0..=1.0).contains(&self.tau) {
            return bad("gamma and tau must lie in [0, 1]");
        }
        if !(self.learning_rate > 0.0 && self.adam_epsilon > 0.0) {
            return bad("learning_rate and adam_epsilon must be positive");
        }
        if self.selection.episodes > 0 && self.selection.every == 0 {
            return bad("selection.every must be positive");
        }
        Ok(())
    }
}

/// The stop target of the moving-average return per task (see
/// [`crate::tasks::info`]).
pub fn default_target_return(task: Task) -> f64 {
    crate::tasks::info(task).target_return
}

/// The width of the task's true state and its number of actions (DQN
/// needs a discrete action space).
pub fn task_dims(task: Task) -> Result<(usize, usize), DqnError> {
    let env = make(&EnvSpec::new(task))?;
    match env.action_space() {
        Space::Discrete(d) => Ok((env.observation_space().dim(), d.n as usize)),
        Space::Box(_) => Err(DqnError::Config(format!("{task} has a continuous action space"))),
    }
}

/// The largest replay buffer accepted (transitions).
pub const MAX_BUFFER_SIZE: usize = 1 << 24;

/// Seed-sequence streams of one training run.
const STREAM_ENV: u128 = 0;
const STREAM_INIT: u128 = 1;
const STREAM_EXPLORE: u128 = 2;
const STREAM_REPLAY: u128 = 3;

fn stream(seed: u64, key: u128) -> Pcg64 {
    Pcg64::from_seed_sequence(&SeedSequence::with_spawn_key(u128::from(seed), &[key]))
}

/// A uniform replay buffer, allocated once (structure of arrays, ring
/// order). Sampling writes a minibatch into reusable staging vectors.
#[derive(Debug, Clone)]
pub struct ReplayBuffer {
    dim: usize,
    capacity: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<i64>,
    rewards: Vec<f32>,
    terminated: Vec<f32>,
}

/// One sampled minibatch, row-major.
#[derive(Debug, Clone, Default)]
pub struct Minibatch {
    /// `batch x dim` observations.
    pub obs: Vec<f32>,
    /// `batch x dim` next observations.
    pub next_obs: Vec<f32>,
    /// `batch` actions.
    pub actions: Vec<i64>,
    /// `batch` rewards.
    pub rewards: Vec<f32>,
    /// `batch` termination flags (1.0 = terminal, no bootstrap).
    pub terminated: Vec<f32>,
    indices: Vec<usize>,
}

impl ReplayBuffer {
    /// An empty buffer of `capacity` transitions of `dim`-dimensional
    /// observations.
    pub fn new(capacity: usize, dim: usize) -> Self {
        Self {
            dim,
            capacity,
            len: 0,
            next: 0,
            obs: vec![0.0; capacity * dim],
            next_obs: vec![0.0; capacity * dim],
            actions: vec![0; capacity],
            rewards: vec![0.0; capacity],
            terminated: vec![0.0; capacity],
        }
    }

    /// Stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Stores a transition, overwriting the oldest when full.
    pub fn push(&mut self, obs: &[f32], action: i64, reward: f32, next_obs: &[f32], terminated: bool) {
        let (i, d) = (self.next, self.dim);
        self.obs[i * d..(i + 1) * d].copy_from_slice(&obs[..d]);
        self.next_obs[i * d..(i + 1) * d].copy_from_slice(&next_obs[..d]);
        self.actions[i] = action;
        self.rewards[i] = reward;
        self.terminated[i] = if terminated { 1.0 } else { 0.0 };
        self.next = (i + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Draws `batch` distinct transitions uniformly (like the reference's
    /// `random.sample`) into `out`. Needs `batch <= len()`.
    pub fn sample(&self, batch: usize, rng: &mut Pcg64, out: &mut Minibatch) {
        let d = self.dim;
        out.indices.clear();
        // Rejection of repeats: a batch is tiny next to the buffer, so this
        // takes about `batch` draws.
        while out.indices.len() < batch.min(self.len) {
            let i = rng.integers(0, self.len as i64) as usize;
            if !out.indices.contains(&i) {
                out.indices.push(i);
            }
        }
        out.obs.clear();
        out.next_obs.clear();
        out.actions.clear();
        out.rewards.clear();
        out.terminated.clear();
        for &i in &out.indices {
            out.obs.extend_from_slice(&self.obs[i * d..(i + 1) * d]);
            out.next_obs.extend_from_slice(&self.next_obs[i * d..(i + 1) * d]);
            out.actions.push(self.actions[i]);
            out.rewards.push(self.rewards[i]);
            out.terminated.push(self.terminated[i]);
        }
    }
}

/// Why training ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The moving average reached the target (selection off).
    Target,
    /// A checkpoint reached the selection's `good_enough` score.
    GoodEnough,
    /// The selection's `extra_episodes` after the stop rule ran out.
    ExtraEpisodes,
    /// The episode budget ran out.
    MaxEpisodes,
}

/// One checkpoint evaluation of the selection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Training episodes completed at the checkpoint.
    pub episode: usize,
    /// Mean greedy return on the selection seeds.
    pub mean: f64,
    /// Its standard deviation.
    pub std: f64,
}

/// What a training run did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    /// Episodes trained.
    pub episodes: usize,
    /// Environment steps.
    pub steps: u64,
    /// Learning steps (minibatch updates).
    pub updates: u64,
    /// Moving-average return over the last `window` episodes at the end.
    pub final_avg_return: f64,
    /// Episode at which the stop rule fired, if it did.
    pub target_reached_at: Option<usize>,
    /// Why training ended.
    pub stop: StopReason,
    /// Wall time in seconds.
    pub wall_seconds: f64,
    /// Seconds spent in learning steps (minibatch, Adam, soft update).
    pub learn_seconds: f64,
    /// Seconds spent evaluating checkpoints.
    pub selection_seconds: f64,
    /// Checkpoints evaluated by the selection (empty when off).
    pub checkpoints: Vec<Checkpoint>,
    /// The checkpoint returned (`None`: the last network).
    pub selected: Option<Checkpoint>,
    /// Return of every training episode.
    pub returns: Vec<f64>,
}

/// A trained Q-network and how it was trained.
#[derive(Debug, Clone)]
pub struct Trained {
    /// The task.
    pub task: Task,
    /// The configuration used.
    pub config: DqnConfig,
    /// The Q-network (input: the task's true state; output: one value per
    /// action).
    pub q_net: DenseMlp,
    /// The run's record.
    pub report: TrainReport,
}

/// Trains a DQN expert on the plain task (true state, gymnasium's time
/// limit).
pub fn train(task: Task, config: &DqnConfig) -> Result<Trained, DqnError> {
    train_with_progress(task, config, &Silent)
}

/// What a training run has done so far, and its record.
struct Record {
    /// Every episode's return.
    returns: Vec<f64>,
    /// The sum of the last `window` returns.
    window_sum: f64,
    steps: u64,
    updates: u64,
    target_reached_at: Option<usize>,
    stop: StopReason,
    learn_seconds: f64,
    selection_seconds: f64,
    checkpoints: Vec<Checkpoint>,
    /// The best checkpoint so far, with its network.
    best: Option<(Checkpoint, DenseMlp)>,
}

impl Record {
    fn new() -> Self {
        Record {
            returns: Vec::new(),
            window_sum: 0.0,
            steps: 0,
            updates: 0,
            target_reached_at: None,
            stop: StopReason::MaxEpisodes,
            learn_seconds: 0.0,
            selection_seconds: 0.0,
            checkpoints: Vec::new(),
            best: None,
        }
    }

    /// Records an episode's return; the moving average of the last
    /// `window` returns.
    fn push_return(&mut self, episode_return: f64, window: usize) -> f64 {
        self.returns.push(episode_return);
        self.window_sum += episode_return;
        if self.returns.len() > window {
            self.window_sum -= self.returns[self.returns.len() - 1 - window];
        }
        self.window_sum / self.returns.len().min(window) as f64
    }

    /// Records a selection checkpoint, keeping the best (the earliest on
    /// ties).
    fn push_checkpoint(&mut self, cp: Checkpoint, net: DenseMlp) {
        self.checkpoints.push(cp.clone());
        if self.best.as_ref().is_none_or(|(b, _)| cp.mean > b.mean) {
            self.best = Some((cp, net));
        }
    }

    /// The report, and the network to keep (the best checkpoint, or `last`).
    fn finish(self, window: usize, last: &Mlp, wall_seconds: f64) -> Result<(DenseMlp, TrainReport), DqnError> {
        let window_len = self.returns.len().min(window).max(1);
        let final_avg_return = self.window_sum / window_len as f64;
        let (q_dense, selected) = match self.best {
            Some((cp, net)) => (net, Some(cp)),
            None => (last.valid().to_dense()?, None),
        };
        let report = TrainReport {
            episodes: self.returns.len(),
            steps: self.steps,
            updates: self.updates,
            final_avg_return,
            target_reached_at: self.target_reached_at,
            stop: self.stop,
            wall_seconds,
            learn_seconds: self.learn_seconds,
            selection_seconds: self.selection_seconds,
            checkpoints: self.checkpoints,
            selected,
            returns: self.returns,
        };
        Ok((q_dense, report))
    }
}

/// The greedy policy of `q_net` played on the selection seeds: the
/// checkpoint of `episode` and its network.
fn selection_checkpoint(
    q_net: &Mlp,
    spec: &EnvSpec,
    sel: &SelectionConfig,
    episode: usize,
) -> Result<(Checkpoint, DenseMlp), DqnError> {
    let net = q_net.valid().to_dense()?;
    let summary = evaluate_greedy(spec, &net, sel.episodes, sel.seed)?;
    let cp = Checkpoint {
        episode,
        mean: summary.mean,
        std: summary.std,
    };
    Ok((cp, net))
}

/// The online network (trained, on the autodiff device), the target
/// network (a copy, on the plain device) and the optimizer.
struct Nets {
    q_net: Mlp,
    target_net: Mlp,
    optimizer: burn::optim::ModuleOptimizer,
    /// The plain device.
    device: Device,
}

impl Nets {
    /// One Adam step on `batch`, then the soft update of the target.
    fn learn(mut self, batch: &Minibatch, config: &DqnConfig) -> Self {
        let q_net = learn(
            self.q_net,
            &self.target_net,
            &mut self.optimizer,
            batch,
            config,
            &self.device,
        );
        let target_net = self.target_net.soft_update(&q_net, config.tau);
        Nets {
            q_net,
            target_net,
            ..self
        }
    }
}

/// What an episode reads and writes besides the networks: the replay
/// buffer, the current and next observation, the exploration and replay
/// streams.
struct Memory {
    buffer: ReplayBuffer,
    batch: Minibatch,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    explore_rng: Pcg64,
    replay_rng: Pcg64,
    n_actions: usize,
}

/// One training episode: act epsilon-greedily, store every transition and
/// learn every `update_every` steps once the buffer holds a batch. Returns
/// the networks and the episode's return.
fn play_episode(
    mut nets: Nets,
    env: &mut dyn Env,
    memory: &mut Memory,
    epsilon: f64,
    record: &mut Record,
    config: &DqnConfig,
) -> Result<(Nets, f64), DqnError> {
    let (first, _) = env.reset(None, &ResetOptions::default())?;
    memory.obs.copy_from_slice(first);
    let mut episode_return = 0.0;
    loop {
        // Epsilon-greedy, drawn as the reference does: one uniform, then a
        // uniform action when exploring.
        let action = if memory.explore_rng.random() > epsilon {
            greedy(&nets.q_net.valid(), &memory.obs, &nets.device)?
        } else {
            memory.explore_rng.integers(0, memory.n_actions as i64)
        };
        let step = env.step(Action::Discrete(action))?;
        memory.next_obs.copy_from_slice(step.obs);
        let (reward, terminated, truncated) = (step.reward, step.terminated, step.truncated);
        memory
            .buffer
            .push(&memory.obs, action, reward as f32, &memory.next_obs, terminated);
        episode_return += reward;
        record.steps += 1;

        if record.steps.is_multiple_of(config.update_every as u64) && memory.buffer.len() >= config.batch_size {
            let t = Instant::now();
            memory
                .buffer
                .sample(config.batch_size, &mut memory.replay_rng, &mut memory.batch);
            nets = nets.learn(&memory.batch, config);
            record.updates += 1;
            record.learn_seconds += t.elapsed().as_secs_f64();
        }

        memory.obs.copy_from_slice(&memory.next_obs);
        if terminated || truncated {
            break;
        }
    }
    Ok((nets, episode_return))
}

/// [`train`], reporting its episodes to `progress`: one stage of
/// `max_episodes` steps, one per episode, with the moving-average return,
/// epsilon and the steps per second as the message. The expert does not
/// depend on the sink.
pub fn train_with_progress(task: Task, config: &DqnConfig, progress: &dyn Progress) -> Result<Trained, DqnError> {
    config.validate()?;
    let start = Instant::now();
    let target_return = config.target_return.unwrap_or_else(|| default_target_return(task));
    let spec = EnvSpec::new(task);
    let mut env = make(&spec)?;
    let (obs_dim, n_actions) = task_dims(task)?;

    // Independent random streams from the one seed.
    *env.np_random_mut() = stream(config.seed, STREAM_ENV);
    let mut init_rng = stream(config.seed, STREAM_INIT);
    let explore_rng = stream(config.seed, STREAM_EXPLORE);
    let replay_rng = stream(config.seed, STREAM_REPLAY);

    // Online network (trained, on the autodiff device) and target network
    // (a copy, plain device).
    let device = nn::cpu();
    let train_device = device.clone().autodiff();
    let init = DenseMlp::init(obs_dim, n_actions, &config.net, &mut init_rng)?;
    let mut nets = Nets {
        q_net: Mlp::from_dense(&init, &train_device)?,
        target_net: Mlp::from_dense(&init, &device)?,
        optimizer: AdamConfig::new().with_epsilon(config.adam_epsilon as f32).init(),
        device,
    };
    let mut memory = Memory {
        buffer: ReplayBuffer::new(config.buffer_size, obs_dim),
        batch: Minibatch::default(),
        obs: vec![0.0f32; obs_dim],
        next_obs: vec![0.0f32; obs_dim],
        explore_rng,
        replay_rng,
        n_actions,
    };

    progress.begin("DQN episodes", config.max_episodes as u64);
    let mut epsilon = config.eps_start;
    let mut record = Record::new();
    let selecting = config.selection.episodes > 0;
    let sel = &config.selection;

    for episode in 1..=config.max_episodes {
        let episode_return;
        (nets, episode_return) = play_episode(nets, env.as_mut(), &mut memory, epsilon, &mut record, config)?;
        epsilon = (epsilon * config.eps_decay).max(config.eps_end);

        let avg = record.push_return(episode_return, config.window);
        let rate = record.steps as f64 / start.elapsed().as_secs_f64().max(1e-9);
        progress.advance(1);
        progress.message(&format!(
            "avg{} {avg:8.2} | eps {epsilon:.3} | {rate:6.0} steps/s",
            config.window
        ));

        if record.target_reached_at.is_none() && record.returns.len() >= config.window && avg >= target_return {
            record.target_reached_at = Some(episode);
            if !selecting {
                record.stop = StopReason::Target;
                break;
            }
        }
        // Checkpoint selection: greedy evaluation on the selection seeds.
        if selecting && episode.is_multiple_of(sel.every) && sel.min_avg_return.is_none_or(|m| avg >= m) {
            let t = Instant::now();
            let (cp, net) = selection_checkpoint(&nets.q_net, &spec, sel, episode)?;
            let good_enough = sel.good_enough.is_some_and(|g| cp.mean >= g);
            record.selection_seconds += t.elapsed().as_secs_f64();
            record.push_checkpoint(cp, net);
            if good_enough {
                record.stop = StopReason::GoodEnough;
                break;
            }
        }
        if let (true, Some(at), Some(extra)) = (selecting, record.target_reached_at, sel.extra_episodes)
            && episode - at >= extra
        {
            record.stop = StopReason::ExtraEpisodes;
            break;
        }
    }

    let (q_dense, report) = record.finish(config.window, &nets.q_net, start.elapsed().as_secs_f64())?;
    Ok(Trained {
        task,
        config: config.clone(),
        q_net: q_dense,
        report,
    })
}

/// One learning step: Adam on the mean squared TD error of a minibatch.
fn learn(
    q_net: Mlp,
    target_net: &Mlp,
    optimizer: &mut burn::optim::ModuleOptimizer,
    batch: &Minibatch,
    config: &DqnConfig,
    device: &Device,
) -> Mlp {
    let loss = td_loss(&q_net, target_net, batch, config, device);
    let grads = GradientsParams::from_grads(loss.backward(), &q_net);
    optimizer.step(config.learning_rate, q_net, grads)
}

/// The mean squared TD error of a minibatch, differentiable in `q_net`'s
/// parameters (`q_net` on an autodiff device, `target_net` on `device`).
fn td_loss(q_net: &Mlp, target_net: &Mlp, batch: &Minibatch, config: &DqnConfig, device: &Device) -> Tensor<1> {
    let train_device = device.clone().autodiff();
    let n = batch.actions.len();
    let dim = batch.obs.len() / n.max(1);
    let column = |v: &[f32]| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [n, 1]), device);
    let obs = Tensor::<2>::from_data(TensorData::new(batch.obs.clone(), [n, dim]), &train_device);
    let next_obs = Tensor::<2>::from_data(TensorData::new(batch.next_obs.clone(), [n, dim]), device);
    let actions = Tensor::<2, Int>::from_data(TensorData::new(batch.actions.clone(), [n, 1]), &train_device);
    let not_done = column(&batch.terminated).neg().add_scalar(1.0);

    // TD target, without gradients.
    let next_q = if config.double_dqn {
        let best = q_net.valid().forward(next_obs.clone()).argmax(1);
        target_net.forward(next_obs).gather(1, best)
    } else {
        target_net.forward(next_obs).max_dim(1)
    };
    let td_target = column(&batch.rewards) + next_q.mul(not_done).mul_scalar(config.gamma);

    let q = q_net.forward(obs).gather(1, actions);
    (q - td_target).powi_scalar(2).mean()
}

/// The greedy action of a burn Q-network for one observation.
fn greedy(q_net: &Mlp, obs: &[f32], device: &Device) -> Result<i64, DqnError> {
    let x = Tensor::<2>::from_data(TensorData::new(obs.to_vec(), [1, obs.len()]), device);
    let q = q_net
        .forward(x)
        .try_into_data()
        .map_err(|e| NnError::Backend(e.to_string()))?
        .try_into_vec::<f32>()
        .map_err(|e| NnError::Backend(e.to_string()))?;
    Ok(nn::argmax(&q) as i64)
}

/// Mean and std of the greedy policy of `q_net` over `episodes` episodes
/// of `spec`, episode `i` reset with seed `seed + i`.
pub fn evaluate_greedy(spec: &EnvSpec, q_net: &DenseMlp, episodes: usize, seed: u64) -> Result<EvalSummary, DqnError> {
    let mut policy = GreedyQ::new(q_net.clone());
    let mut env = make(spec)?;
    Ok(policy::evaluate(&mut env, &mut policy, episodes, seed)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::argmax;

    fn batch_of(rng: &mut Pcg64, n: usize, dim: usize, n_actions: i64) -> Minibatch {
        let mut buf = ReplayBuffer::new(4 * n, dim);
        for i in 0..4 * n {
            let s: Vec<f32> = (0..dim).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
            let s2: Vec<f32> = (0..dim).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
            buf.push(
                &s,
                rng.integers(0, n_actions),
                rng.uniform(-1.0, 1.0) as f32,
                &s2,
                i % 3 == 0,
            );
        }
        let mut b = Minibatch::default();
        buf.sample(n, rng, &mut b);
        b
    }

    /// The TD loss equals a direct computation with the plain networks,
    /// for both target rules.
    #[test]
    fn td_loss_matches_a_direct_computation() {
        let device = nn::cpu();
        let mut rng = Pcg64::from_seed(9);
        let cfg = MlpConfig {
            hidden: vec![8],
            activation: nn::Activation::Relu,
        };
        let online = DenseMlp::init(3, 3, &cfg, &mut rng).unwrap();
        let target = DenseMlp::init(3, 3, &cfg, &mut rng).unwrap();
        let batch = batch_of(&mut rng, 16, 3, 3);
        for double_dqn in [false, true] {
            let config = DqnConfig {
                double_dqn,
                gamma: 0.9,
                ..Default::default()
            };
            let q_net = Mlp::from_dense(&online, &device.clone().autodiff()).unwrap();
            let target_net = Mlp::from_dense(&target, &device).unwrap();
            let loss = td_loss(&q_net, &target_net, &batch, &config, &device)
                .into_data()
                .try_into_vec::<f32>()
                .unwrap()[0];
            let (mut s1, mut s2) = (online.scratch(), target.scratch());
            let mut want = 0.0f64;
            for i in 0..16 {
                let s = &batch.obs[i * 3..i * 3 + 3];
                let s_next = &batch.next_obs[i * 3..i * 3 + 3];
                let q = f64::from(online.forward(s, &mut s1)[batch.actions[i] as usize]);
                let tq = target.forward(s_next, &mut s2).to_vec();
                let next = if double_dqn {
                    tq[argmax(online.forward(s_next, &mut s1))]
                } else {
                    tq[argmax(&tq)]
                };
                let y = f64::from(batch.rewards[i]) + 0.9 * f64::from(next) * (1.0 - f64::from(batch.terminated[i]));
                want += (q - y).powi(2) / 16.0;
            }
            assert!(
                (f64::from(loss) - want).abs() < 1e-5 * want.max(1.0),
                "double={double_dqn}: {loss} vs {want}"
            );
        }
    }

    /// A few Adam steps on one batch lower its loss (the gradient has the
    /// right sign and reaches every layer).
    #[test]
    fn learning_steps_lower_the_loss() {
        let device = nn::cpu();
        let mut rng = Pcg64::from_seed(10);
        let config = DqnConfig::default();
        let init = DenseMlp::init(4, 2, &config.net, &mut rng).unwrap();
        let target_net = Mlp::from_dense(&init, &device).unwrap();
        let mut q_net = Mlp::from_dense(&init, &device.clone().autodiff()).unwrap();
        let batch = batch_of(&mut rng, 64, 4, 2);
        let mut optimizer = AdamConfig::new().with_epsilon(1e-8).init();
        let loss = |q: &Mlp| {
            td_loss(q, &target_net, &batch, &config, &device)
                .into_data()
                .try_into_vec::<f32>()
                .unwrap()[0]
        };
        let before = loss(&q_net);
        for _ in 0..20 {
            q_net = learn(q_net, &target_net, &mut optimizer, &batch, &config, &device);
        }
        let after = loss(&q_net);
        assert!(after < 0.9 * before, "{before} -> {after}");
        let trained = q_net.valid().to_dense().unwrap();
        for (a, b) in trained.layers().iter().zip(init.layers()) {
            assert_ne!(a.weights, b.weights, "every layer moves");
        }
    }

    #[test]
    fn replay_buffer_overwrites_the_oldest_and_samples_distinct_rows() {
        let mut buf = ReplayBuffer::new(5, 1);
        for i in 0..7 {
            buf.push(&[i as f32], i, i as f32, &[i as f32 + 0.5], false);
        }
        assert_eq!(buf.len(), 5);
        let mut b = Minibatch::default();
        buf.sample(5, &mut Pcg64::from_seed(0), &mut b);
        let mut seen: Vec<i64> = b.actions.clone();
        seen.sort_unstable();
        // Transitions 0 and 1 were overwritten by 5 and 6.
        assert_eq!(seen, vec![2, 3, 4, 5, 6]);
        for (i, &a) in b.actions.iter().enumerate() {
            assert_eq!(b.obs[i], a as f32);
            assert_eq!(b.next_obs[i], a as f32 + 0.5);
            assert_eq!(b.rewards[i], a as f32);
        }
    }
}
