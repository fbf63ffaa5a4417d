//! Running a [`Policy`] in an environment: single episodes (with a per-step
//! hook for rendering) and seeded evaluations.
//!
//! Seeds: evaluation episode `i` resets with `seed + i`. Reported scores use
//! [`EVAL_SEED`] (seeds 0, 1, ...); checkpoint selection during training uses
//! [`SELECTION_SEED`] and up, so the two never share a start state unless an
//! evaluation runs a million episodes.

use ibc_envs::{Action, Env, EnvError, EnvSpec, ResetOptions, make};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::actors::{ObsView, Policy};

/// First seed of reported evaluations.
pub const EVAL_SEED: u64 = 0;

/// First seed of the episodes that select checkpoints during training.
pub const SELECTION_SEED: u64 = 1_000_000;

/// The outcome of one episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// Sum of rewards.
    pub ret: f64,
    /// Steps taken.
    pub length: u32,
    /// Whether it ended in a terminal state (else by the time limit).
    pub terminated: bool,
}

/// Returns of an evaluation with their mean and (population) standard
/// deviation, as `numpy.mean` / `numpy.std` report them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// The first reset seed (episode `i` used `seed + i`).
    pub seed: u64,
    /// Every episode.
    pub episodes: Vec<Episode>,
    /// Mean return.
    pub mean: f64,
    /// Standard deviation of the returns (ddof 0).
    pub std: f64,
}

impl EvalSummary {
    /// Summarizes `episodes` that started at `seed`.
    pub fn new(seed: u64, episodes: Vec<Episode>) -> Self {
        let n = episodes.len().max(1) as f64;
        let mean = episodes.iter().map(|e| e.ret).sum::<f64>() / n;
        let var = episodes.iter().map(|e| (e.ret - mean).powi(2)).sum::<f64>() / n;
        Self {
            seed,
            episodes,
            mean,
            std: var.sqrt(),
        }
    }

    /// The returns in episode order.
    pub fn returns(&self) -> Vec<f64> {
        self.episodes.iter().map(|e| e.ret).collect()
    }
}

/// How many leading dims of `env`'s observation are the true state `s`
/// (the injection puts `s` first: `x = [s, spurious, e]`).
pub fn true_state_dim(env: &dyn Env) -> usize {
    env.true_cause_mask().iter().take_while(|&&c| c).count()
}

/// Runs one episode of `policy` from `env.reset(seed)`. `on_step` sees the
/// environment after the reset and after every step (for rendering).
pub fn run_episode<E, F>(
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    seed: Option<u64>,
    mut on_step: F,
) -> Result<Episode, E>
where
    E: From<EnvError>,
    F: FnMut(&dyn Env) -> Result<(), E>,
{
    let width = match policy.view() {
        ObsView::Full => env.observation_space().dim(),
        ObsView::TrueState => true_state_dim(env),
    };
    let mut obs = vec![0.0f32; env.observation_space().dim()];
    let (first, _) = env.reset(seed, &ResetOptions::default())?;
    obs.copy_from_slice(first);
    policy.reset();
    on_step(env)?;
    let mut episode = Episode {
        ret: 0.0,
        length: 0,
        terminated: false,
    };
    loop {
        let step = env.step(policy.act(&obs[..width]))?;
        obs.copy_from_slice(step.obs);
        episode.ret += step.reward;
        episode.length += 1;
        let (terminated, truncated) = (step.terminated, step.truncated);
        on_step(env)?;
        if terminated || truncated {
            episode.terminated = terminated;
            return Ok(episode);
        }
    }
}

/// The last seed of `episodes` episodes from `seed` (`seed + episodes - 1`),
/// or an error when it does not fit in a u64.
pub fn last_seed(seed: u64, episodes: usize) -> Result<u64, EnvError> {
    (episodes as u64)
        .checked_sub(1)
        .and_then(|n| seed.checked_add(n))
        .ok_or_else(|| EnvError::InvalidConfig(format!("{episodes} episodes from seed {seed} do not fit in u64 seeds")))
}

/// `episodes` episodes of `policy`, episode `i` reset with seed `seed + i`.
pub fn evaluate(
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    episodes: usize,
    seed: u64,
) -> Result<EvalSummary, EnvError> {
    if episodes > 0 {
        last_seed(seed, episodes)?;
    }
    let eps = (0..episodes)
        .map(|i| run_episode(env, policy, Some(seed + i as u64), |_| Ok::<(), EnvError>(())))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(EvalSummary::new(seed, eps))
}

/// `episodes` episodes of `policy` in environments made from `spec`, run in
/// parallel on rayon's pool, episode `i` reset with seed `seed + i`. Every
/// worker has its own environment and every episode starts from a fresh
/// copy of `policy`, so an episode is a function of its seed alone and the
/// result is the same for any number of threads (for a stateless policy it
/// equals [`evaluate`]'s).
pub fn evaluate_parallel<P>(spec: &EnvSpec, policy: &P, episodes: usize, seed: u64) -> Result<EvalSummary, EnvError>
where
    P: Policy + Clone + Send + Sync,
{
    if episodes > 0 {
        last_seed(seed, episodes)?;
    }
    let eps = (0..episodes as u64)
        .into_par_iter()
        .map_init(
            || make(spec),
            |env, i| match env {
                Ok(env) => {
                    let mut policy = policy.clone();
                    run_episode(env.as_mut(), &mut policy, Some(seed + i), |_| Ok::<(), EnvError>(()))
                }
                Err(e) => Err(e.clone()),
            },
        )
        .collect::<Result<Vec<_>, _>>()?;
    Ok(EvalSummary::new(seed, eps))
}

/// `episodes` episodes in environments made from `spec`, all played at
/// once by a policy that acts on a batch (an outside method, or one that
/// runs in another language): episode `i` resets with seed `seed + i`, and
/// at every step `act(obs, rows, actions)` receives the observations of the
/// `rows` episodes still running (row-major, `rows x dim`, in episode
/// order) and writes one discrete action per row into `actions`. An
/// episode ends as [`run_episode`]'s does and then leaves the batch, so for
/// a policy that acts on each row alone (no state, no dependence on the
/// other rows) the result equals [`evaluate`]'s. Needs a discrete action
/// space; an action outside it is the environment's error.
pub fn evaluate_batched<E, F>(spec: &EnvSpec, episodes: usize, seed: u64, mut act: F) -> Result<EvalSummary, E>
where
    E: From<EnvError>,
    F: FnMut(&[f32], usize, &mut [i64]) -> Result<(), E>,
{
    if episodes > 0 {
        last_seed(seed, episodes)?;
    }
    let mut envs = Vec::with_capacity(episodes);
    for _ in 0..episodes {
        envs.push(make(spec)?);
    }
    let Some(first) = envs.first() else {
        return Ok(EvalSummary::new(seed, Vec::new()));
    };
    if !matches!(first.action_space(), ibc_envs::Space::Discrete(_)) {
        return Err(EnvError::InvalidConfig(format!(
            "batched evaluation needs a discrete action space, {} has {}",
            spec.task,
            first.action_space()
        ))
        .into());
    }
    let dim = first.observation_space().dim();
    let mut obs = vec![0.0f32; episodes * dim];
    for (i, (env, row)) in envs.iter_mut().zip(obs.chunks_exact_mut(dim)).enumerate() {
        let (first, _) = env.reset(Some(seed + i as u64), &ResetOptions::default())?;
        row.copy_from_slice(first);
    }
    let mut results = vec![
        Episode {
            ret: 0.0,
            length: 0,
            terminated: false,
        };
        episodes
    ];
    // The episodes still running, in episode order; row r of `obs` is
    // episode running[r]'s observation.
    let mut running: Vec<usize> = (0..episodes).collect();
    let mut actions = vec![0i64; episodes];
    while !running.is_empty() {
        let rows = running.len();
        act(&obs[..rows * dim], rows, &mut actions[..rows])?;
        let mut kept = 0;
        for r in 0..rows {
            let i = running[r];
            let step = envs[i].step(Action::Discrete(actions[r]))?;
            let episode = &mut results[i];
            episode.ret += step.reward;
            episode.length += 1;
            if step.terminated || step.truncated {
                episode.terminated = step.terminated;
                continue;
            }
            // Compacts in place: row `kept` <= r, so no row is overwritten
            // before it is read.
            obs[kept * dim..(kept + 1) * dim].copy_from_slice(step.obs);
            running[kept] = i;
            kept += 1;
        }
        running.truncate(kept);
    }
    Ok(EvalSummary::new(seed, results))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::RandomPolicy;
    use ibc_envs::{EnvSpec, Task, make};

    /// Pushes the cart toward the side the pole leans to (a function of the
    /// observation alone, and a poor controller: episodes end at different
    /// steps).
    #[derive(Clone)]
    struct Lean;

    impl Policy for Lean {
        fn act(&mut self, obs: &[f32]) -> ibc_envs::Action<'_> {
            ibc_envs::Action::Discrete(i64::from(obs[2] > 0.0))
        }
    }

    #[test]
    fn batched_evaluation_equals_the_episode_by_episode_one() {
        for env_index in [None, Some(3)] {
            let spec = EnvSpec {
                env_index,
                ..EnvSpec::new(Task::CartPole)
            };
            let mut env = make(&spec).unwrap();
            let one_by_one = evaluate(env.as_mut(), &mut Lean, 12, 40).unwrap();
            let mut calls = 0;
            let mut widest = 0;
            let batched = evaluate_batched::<EnvError, _>(&spec, 12, 40, |obs, rows, actions| {
                calls += 1;
                widest = widest.max(rows);
                let dim = obs.len() / rows;
                for (a, row) in actions.iter_mut().zip(obs.chunks_exact(dim)) {
                    *a = match Lean.act(row) {
                        ibc_envs::Action::Discrete(a) => a,
                        ibc_envs::Action::Continuous(_) => unreachable!(),
                    };
                }
                Ok(())
            })
            .unwrap();
            assert_eq!(batched, one_by_one);
            // One call per step of the longest episode, all 12 at first.
            let longest = one_by_one.episodes.iter().map(|e| e.length).max().unwrap();
            assert_eq!((calls, widest), (longest as usize, 12));
            assert!(one_by_one.episodes.iter().any(|e| e.length != longest));
        }
    }

    #[test]
    fn batched_evaluation_refuses_bad_actions_and_continuous_spaces() {
        let spec = EnvSpec::new(Task::CartPole);
        let err = evaluate_batched::<EnvError, _>(&spec, 3, 0, |_, _, actions| {
            actions.fill(2);
            Ok(())
        })
        .unwrap_err();
        assert!(matches!(err, EnvError::InvalidAction { .. }), "{err}");
        let spec = EnvSpec::new(Task::LunarLanderContinuous);
        let err = evaluate_batched::<EnvError, _>(&spec, 1, 0, |_, _, _| Ok(())).unwrap_err();
        assert!(err.to_string().contains("discrete"), "{err}");
        let empty = evaluate_batched::<EnvError, _>(&spec, 0, 0, |_, _, _| Ok(())).unwrap();
        assert!(empty.episodes.is_empty());
    }

    #[test]
    fn summary_uses_population_std() {
        let ep = |ret| Episode {
            ret,
            length: 1,
            terminated: true,
        };
        let s = EvalSummary::new(0, vec![ep(1.0), ep(3.0)]);
        assert_eq!((s.mean, s.std), (2.0, 1.0));
        assert_eq!(s.returns(), vec![1.0, 3.0]);
    }

    #[test]
    fn evaluation_is_seeded_and_counts_steps() {
        let spec = EnvSpec::new(Task::CartPole);
        let mut env = make(&spec).unwrap();
        let space = env.action_space().clone();
        let mut run = |seed| {
            let mut p = RandomPolicy::new(space.clone(), 1);
            evaluate(&mut env, &mut p, 5, seed).unwrap()
        };
        let a = run(3);
        assert_eq!(a, run(3));
        assert_ne!(a.returns(), run(4).returns());
        // CartPole pays 1 per step.
        for e in &a.episodes {
            assert_eq!(e.ret, f64::from(e.length));
            assert!(e.terminated);
        }
    }

    #[test]
    fn parallel_evaluation_equals_sequential_for_any_thread_count() {
        let spec = EnvSpec::new(Task::Acrobot).with_env_index(3);
        let mut env = make(&spec).unwrap();
        let policy = RandomPolicy::new(env.action_space().clone(), 7);
        // RandomPolicy carries a generator: every episode starts from a
        // fresh copy of it, whatever thread runs it.
        let want: Vec<Episode> = (0..12)
            .map(|i| {
                let mut p = policy.clone();
                run_episode(env.as_mut(), &mut p, Some(40 + i), |_| Ok::<(), EnvError>(())).unwrap()
            })
            .collect();
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let got = pool.install(|| evaluate_parallel(&spec, &policy, 12, 40)).unwrap();
            assert_eq!(got.episodes, want, "{threads} threads");
        }
    }

    #[test]
    fn seed_ranges_must_fit() {
        assert_eq!(last_seed(5, 3), Ok(7));
        assert_eq!(last_seed(u64::MAX, 1), Ok(u64::MAX));
        assert!(last_seed(u64::MAX, 2).is_err());
        assert!(last_seed(0, 0).is_err());
    }

    #[test]
    fn true_state_is_the_leading_block() {
        let plain = make(&EnvSpec::new(Task::Acrobot)).unwrap();
        let injected = make(&EnvSpec::new(Task::Acrobot).with_env_index(1)).unwrap();
        assert_eq!(true_state_dim(plain.as_ref()), 6);
        assert_eq!(true_state_dim(injected.as_ref()), 6);
        assert_eq!(injected.observation_space().dim(), 10);
    }
}
