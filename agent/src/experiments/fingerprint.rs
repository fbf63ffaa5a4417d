//! What a job depends on beyond its configuration, as fingerprints: the
//! shipped expert file ([`expert_fingerprint`]), how this build
//! simulates the job's environments ([`dynamics_fingerprint`] of its
//! [`EnvSettings`]) and how it trains networks ([`learner_fingerprint`]).

use std::hash::Hasher;
use std::sync::{Mutex, OnceLock, PoisonError};

use ibc_envs::{Action, EnvError, EnvSpec, Pcg64, ResetOptions, Space, Task};
use serde::{Deserialize, Serialize};

use super::error::ReproduceError;
use super::hash;
use crate::data::DemoMode;

/// Where a job trains and is evaluated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvSettings {
    /// The environment family (task, arguments, injection); its
    /// `env_index` is ignored.
    pub family: EnvSpec,
    /// Training environments (demonstrations, evaluation).
    pub train_envs: Vec<u32>,
    /// Unseen environments (evaluation only).
    pub unseen_envs: Vec<u32>,
    /// The environment a learner that interacts (CCIL's graph selection)
    /// may use, when it selects once for every environment (the paper's
    /// protocol).
    pub selection_env: Option<u32>,
    /// Which expert episodes the training environments get: the same
    /// rollout in all (the paper's protocol; absent from the JSON) or each
    /// its own ([`super::distinct_demo_seed`]).
    #[serde(default, skip_serializing_if = "is_shared")]
    pub demos: DemoMode,
    /// A learner that interacts (CCIL) selects in every environment it is
    /// scored in, with that environment's own episodes, instead of once in
    /// `selection_env` (the panel protocol; absent from the JSON when
    /// false).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub select_in_eval_env: bool,
}

fn is_shared(mode: &DemoMode) -> bool {
    *mode == DemoMode::Shared
}

impl EnvSettings {
    /// The paper's settings for `task` (`docs/reproduce.md`): the default
    /// injection, training
    /// environments 0 and 1, the unseen environment 3, selection in 3.
    pub fn paper(task: Task) -> Self {
        Self {
            family: EnvSpec::new(task),
            train_envs: vec![0, 1],
            unseen_envs: vec![3],
            selection_env: Some(3),
            demos: DemoMode::Shared,
            select_in_eval_env: false,
        }
    }

    /// The panel protocol's settings for `task` (`docs/reproduce.md`): the
    /// default injection, training environments `train_envs`, the unseen
    /// environments `panel`, distinct demonstrations, and an interacting
    /// learner's selection in each environment it is scored in.
    pub fn panel(task: Task, train_envs: Vec<u32>, panel: Vec<u32>) -> Self {
        Self {
            family: EnvSpec::new(task),
            train_envs,
            unseen_envs: panel,
            selection_env: None,
            demos: DemoMode::Distinct,
            select_in_eval_env: true,
        }
    }

    /// Whether these are panel settings: several unseen environments or
    /// per-environment selection.
    pub fn is_panel(&self) -> bool {
        self.unseen_envs.len() > 1 || self.select_in_eval_env
    }
}

/// FNV-1a 64 (16 hex digits) of the bytes of `task`'s shipped expert file
/// (`experts/<task>.json`, built into the binary), if it has one.
pub fn expert_fingerprint(task: Task) -> Option<String> {
    // Hashed once per process: every job of a plan carries it, and
    // validation checks it again (a plan has over a thousand jobs).
    static FINGERPRINTS: OnceLock<Vec<(Task, Option<String>)>> = OnceLock::new();
    let all = FINGERPRINTS.get_or_init(|| {
        Task::ALL
            .into_iter()
            .map(|t| {
                let fingerprint =
                    crate::experts::shipped::json(t).map(|text| format!("{:016x}", hash::fnv1a64(text.as_bytes())));
                (t, fingerprint)
            })
            .collect()
    });
    all.iter().find(|(t, _)| *t == task).and_then(|(_, f)| f.clone())
}

/// Steps of each rollout of [`dynamics_fingerprint`]. Under random actions
/// that is about 25 CartPole episodes, about 5 LunarLander ones (a crash
/// after about 100 steps) and one Acrobot episode (which runs to its
/// 500-step limit).
pub const FINGERPRINT_STEPS: usize = 500;

/// What `env`'s environments do in this build, as FNV-1a 64 (16 hex
/// digits): for the plain task, then each distinct environment index `env`
/// names (training, unseen, selection) in ascending order, a fixed rollout of
/// [`FINGERPRINT_STEPS`] steps (reset with seed 0, uniform random actions
/// from a generator seeded with 0, unseeded resets at episode ends) whose
/// observations, rewards and episode-end flags are hashed bit for bit.
///
/// A job's configuration names its environments, not the code that
/// simulates them; this names the code's behaviour. Equal fingerprints do
/// not prove equal dynamics (a change that shows only in states the
/// rollouts never reach goes unseen), but a change to the physics, the
/// reward or the injection almost always moves some bit of the 2,000 steps
/// of the paper's settings (the plain task and environments 0, 1 and 3).
/// The bits are those of this platform: the tasks call the system maths
/// library (as numpy does, for parity with gymnasium), so a platform whose
/// library rounds differently simulates another world, gets another
/// fingerprint, and does not share a cache with this one. Computed once per
/// settings and process.
pub fn dynamics_fingerprint(env: &EnvSettings) -> Result<String, ReproduceError> {
    static MEMO: Mutex<Vec<(EnvSettings, String)>> = Mutex::new(Vec::new());
    let mut memo = MEMO.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some((_, fingerprint)) = memo.iter().find(|(settings, _)| settings == env) {
        return Ok(fingerprint.clone());
    }
    let mut indices: Vec<u32> = env.train_envs.iter().chain(&env.unseen_envs).copied().collect();
    indices.extend(env.selection_env);
    indices.sort_unstable();
    indices.dedup();
    let mut h = hash::Fnv1a64::new();
    for env_index in std::iter::once(None).chain(indices.into_iter().map(Some)) {
        let spec = EnvSpec {
            env_index,
            ..env.family.clone()
        };
        fingerprint_rollout(&spec, &mut h).map_err(|source| ReproduceError::Env {
            task: env.family.task.id(),
            env_index,
            source,
        })?;
    }
    let fingerprint = format!("{:016x}", h.finish());
    memo.push((env.clone(), fingerprint.clone()));
    Ok(fingerprint)
}

/// Feeds one rollout of [`dynamics_fingerprint`] into `h`.
fn fingerprint_rollout(spec: &EnvSpec, h: &mut hash::Fnv1a64) -> Result<(), EnvError> {
    fn write_obs(h: &mut hash::Fnv1a64, obs: &[f32]) {
        for x in obs {
            h.write(&x.to_bits().to_le_bytes());
        }
    }
    let mut env = ibc_envs::make(spec)?;
    let space = env.action_space().clone();
    let mut rng = Pcg64::from_seed(0);
    let mut continuous = match &space {
        Space::Box(b) => vec![0.0; b.dim()],
        Space::Discrete(_) => Vec::new(),
    };
    let (obs, _) = env.reset(Some(0), &ResetOptions::default())?;
    write_obs(h, obs);
    for _ in 0..FINGERPRINT_STEPS {
        let step = match &space {
            Space::Discrete(d) => env.step(Action::Discrete(d.sample(&mut rng)))?,
            Space::Box(b) => {
                b.sample_into(&mut rng, &mut continuous);
                env.step(Action::Continuous(&continuous))?
            }
        };
        write_obs(h, step.obs);
        h.write(&step.reward.to_bits().to_le_bytes());
        h.write(&[u8::from(step.terminated), u8::from(step.truncated)]);
        if step.terminated || step.truncated {
            let (obs, _) = env.reset(None, &ResetOptions::default())?;
            write_obs(h, obs);
        }
    }
    Ok(())
}

/// Rows of the synthetic table [`learner_fingerprint`] trains on (two
/// environments of 32, four dims, two actions).
const LEARNER_ROWS: usize = 64;
/// Adam updates of each training run of [`learner_fingerprint`].
const LEARNER_UPDATES: usize = 20;

/// How this build trains networks, as FNV-1a 64 (16 hex digits): two short
/// runs on a fixed synthetic table of 64 rows, BC+IRMv1 (the
/// policy network, its loss, the penalty, Adam) and IBC's phase 1 (the
/// NF-iVAE's ELBO, the SSM-VR jets and pullback, checkpoint selection),
/// each of 20 updates, whose weights, latent means and
/// held-out losses are hashed bit for bit.
///
/// A job's configuration names a learner's settings, not the arithmetic
/// that runs them; this names the arithmetic. A change that rounds
/// differently (a reordered sum, another way to the same gradient) moves
/// these bits as it moves every run's, so a sweep does not mix runs of two
/// builds. Like [`dynamics_fingerprint`] it is a platform's: the matrix
/// products pick their SIMD kernels by CPU, and a CPU that rounds
/// differently trains other weights and gets another fingerprint.
/// Computed once per process.
pub fn learner_fingerprint() -> Result<String, ReproduceError> {
    static MEMO: OnceLock<Result<String, String>> = OnceLock::new();
    MEMO.get_or_init(|| compute_learner_fingerprint().map_err(|e| e.to_string()))
        .clone()
        .map_err(|e| ReproduceError::Output(format!("the learner fingerprint failed: {e}")))
}

fn compute_learner_fingerprint() -> Result<String, crate::data::LearnError> {
    use crate::methods::bc::{self, BcConfig};
    use crate::methods::ibc::nfivae::{self, Phase1Config};
    use crate::progress::Silent;

    let dim = 4;
    let mut rng = Pcg64::from_seed(0);
    let obs: Vec<f32> = (0..LEARNER_ROWS * dim).map(|_| rng.standard_normal() as f32).collect();
    // The action follows dim 0; the environment is the row's half.
    let actions: Vec<i64> = (0..LEARNER_ROWS).map(|r| i64::from(obs[r * dim] > 0.0)).collect();
    let envs: Vec<u32> = (0..LEARNER_ROWS).map(|r| (2 * r / LEARNER_ROWS) as u32).collect();
    let demos = crate::data::Demonstrations::from_parts(dim, 2, obs, actions, envs)?;

    fn write(h: &mut hash::Fnv1a64, values: impl Iterator<Item = f64>) {
        for v in values {
            h.write(&v.to_bits().to_le_bytes());
        }
    }
    let mut h = hash::Fnv1a64::new();
    let bc = BcConfig {
        updates: LEARNER_UPDATES,
        batch_size: 16,
        ..BcConfig::irm()
    }
    .into_optional();
    let fitted = bc::fit(&demos, &bc, &mut bc::Identity, &Silent)?;
    for net in [&fitted.net.encoder, &fitted.net.head] {
        for layer in net.layers() {
            write(&mut h, layer.weights.iter().chain(&layer.bias).map(|&w| f64::from(w)));
        }
    }
    let phase1 = Phase1Config {
        updates: LEARNER_UPDATES,
        batch_size: 16,
        eval_every: LEARNER_UPDATES / 2,
        ..Phase1Config::default()
    };
    let (model, report) = nfivae::train(&demos, &phase1, &Silent)?;
    write(&mut h, model.means(&demos)?.into_iter());
    write(&mut h, report.log.iter().map(|p| p.holdout));
    Ok(format!("{:016x}", h.finish()))
}
