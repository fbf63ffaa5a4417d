//! Expert weight files: a small, versioned JSON format that carries the
//! network, the configuration it was trained with and the training record.
//!
//! ```text
//! {
//!   "format": "ibc-expert",          // always this string
//!   "version": 1,                    // bumped on any incompatible change
//!   "task": "CartPole-v1",           // gymnasium id of the task
//!   "algorithm": "dqn",
//!   "obs_dim": 4,                    // the true state s the expert reads
//!   "n_actions": 2,
//!   "activation": "relu",            // between layers, none after the last
//!   "config": { ... },               // the full DqnConfig
//!   "training": { ... },             // TrainingRecord: episodes, steps, ...
//!   "layers": [                      // input side first
//!     {"shape": [4, 64], "weights": [...], "bias": [...]},
//!     ...
//!   ]
//! }
//! ```
//!
//! `weights` is row-major `shape[0] x shape[1]` (`y = x W + b`, burn's
//! `Linear` layout). Floats are written shortest-roundtrip, so loading gives
//! back the exact bits. Files are written atomically ([`crate::write_atomic`]), so
//! a crash never leaves half a file under the final name.

use std::path::{Path, PathBuf};

use ibc_envs::Task;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::dqn::{Checkpoint, DqnConfig, SelectionConfig, StopReason, Trained};
use crate::jsonfile::{JsonFault, LayerRecord, layer_records, network, save_text};
use crate::nn::{Activation, DenseMlp, NnError};
use crate::policy::GreedyQ;

/// The `format` field of every expert file.
pub const FORMAT: &str = "ibc-expert";
/// The version this crate writes and reads.
pub const VERSION: u64 = 1;

/// Errors of reading or writing an expert file.
#[derive(Debug, Error)]
pub enum ExpertError {
    /// Reading or writing the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The contents of a file read by `load` are wrong (the cause says how).
    #[error("{path}: {source}")]
    InFile {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: Box<ExpertError>,
    },
    /// The text ends before the JSON document does.
    #[error("truncated expert file (JSON ends early at line {line}, column {column})")]
    Truncated {
        /// Line of the end.
        line: usize,
        /// Column of the end.
        column: usize,
    },
    /// The text is not valid JSON or does not have the expected fields.
    #[error("corrupt expert file: {0}")]
    Corrupt(String),
    /// The JSON is not an expert file (no or another `format`).
    #[error("not an expert file: \"format\" is {found}, expected \"{FORMAT}\"")]
    NotAnExpert {
        /// The `format` found.
        found: String,
    },
    /// The file was written by an incompatible version.
    #[error("unsupported expert file version {found} (this build reads version {VERSION})")]
    Version {
        /// The `version` found.
        found: String,
    },
    /// The layers do not form a valid network or disagree with the header.
    #[error("invalid network in expert file: {0}")]
    Network(String),
    /// No expert is shipped for the task (LunarLanderContinuous-v3: the DQN
    /// experts need discrete actions).
    #[error("no expert is shipped for {0}: the DQN experts need a discrete action space (`random` works)")]
    NotShipped(Task),
    /// The expert is for another task than requested.
    #[error("expert is for {found}, not {expected}")]
    TaskMismatch {
        /// The task asked for.
        expected: Task,
        /// The task in the file.
        found: Task,
    },
}

impl From<NnError> for ExpertError {
    fn from(e: NnError) -> Self {
        ExpertError::Network(e.to_string())
    }
}

/// How an expert was trained (the file's `training` field).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingRecord {
    /// The command that reproduces the file.
    pub command: String,
    /// Episodes trained.
    pub episodes: usize,
    /// Environment steps.
    pub steps: u64,
    /// Minibatch updates.
    pub updates: u64,
    /// Moving-average training return at the end.
    pub final_avg_return: f64,
    /// The stop target of the moving average.
    pub target_return: f64,
    /// Episode at which the moving average reached the target, if it did.
    pub target_reached_at: Option<usize>,
    /// Why training ended.
    pub stop: StopReason,
    /// The checkpoint shipped (`None`: the network at the end of training).
    pub selected: Option<Checkpoint>,
    /// Every checkpoint evaluated on the selection seeds.
    pub checkpoints: Vec<Checkpoint>,
    /// Wall time of training in seconds (machine-dependent, for reference).
    pub wall_seconds: f64,
    /// Return of every training episode.
    pub returns: Vec<f64>,
    /// Free-form remarks (what was done beyond the reference algorithm).
    pub notes: String,
    /// The greedy evaluation on the evaluation seeds, run once after
    /// training (never used for any choice).
    pub evaluation: Option<Evaluation>,
}

/// A greedy evaluation as recorded in an expert file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Evaluation {
    /// Episodes.
    pub episodes: usize,
    /// Episode `i` reset with seed `seed + i`.
    pub seed: u64,
    /// Mean return.
    pub mean: f64,
    /// Standard deviation (ddof 0).
    pub std: f64,
}

/// The whole file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ExpertRecord {
    format: String,
    version: u64,
    task: Task,
    algorithm: String,
    obs_dim: usize,
    n_actions: usize,
    activation: Activation,
    config: DqnConfig,
    training: TrainingRecord,
    layers: Vec<LayerRecord>,
}

/// A trained expert: its Q-network, configuration and training record.
#[derive(Debug, Clone, PartialEq)]
pub struct Expert {
    /// The task.
    pub task: Task,
    /// The Q-network on the true state.
    pub q_net: DenseMlp,
    /// The configuration it was trained with.
    pub config: DqnConfig,
    /// How it was trained.
    pub training: TrainingRecord,
}

impl Expert {
    /// The expert of a finished training run; `command` is what reproduces
    /// it and `notes` says anything the record does not.
    pub fn from_trained(trained: Trained, command: String, notes: String) -> Self {
        let r = trained.report;
        let target_return = trained
            .config
            .target_return
            .unwrap_or_else(|| crate::experts::dqn::default_target_return(trained.task));
        Self {
            task: trained.task,
            q_net: trained.q_net,
            training: TrainingRecord {
                command,
                episodes: r.episodes,
                steps: r.steps,
                updates: r.updates,
                final_avg_return: r.final_avg_return,
                target_return,
                target_reached_at: r.target_reached_at,
                stop: r.stop,
                selected: r.selected,
                checkpoints: r.checkpoints,
                wall_seconds: r.wall_seconds,
                returns: r.returns,
                notes,
                evaluation: None,
            },
            config: trained.config,
        }
    }

    /// The greedy policy (acts on the true state).
    pub fn policy(&self) -> GreedyQ {
        GreedyQ::new(self.q_net.clone())
    }

    /// The file contents.
    pub fn to_json(&self) -> Result<String, ExpertError> {
        let record = ExpertRecord {
            format: FORMAT.into(),
            version: VERSION,
            task: self.task,
            algorithm: "dqn".into(),
            obs_dim: self.q_net.input_dim(),
            n_actions: self.q_net.output_dim(),
            activation: self.q_net.activation(),
            config: self.config.clone(),
            training: self.training.clone(),
            layers: layer_records(&self.q_net),
        };
        let mut text = serde_json::to_string_pretty(&record).map_err(|e| ExpertError::Corrupt(e.to_string()))?;
        text.push('\n');
        Ok(text)
    }

    /// Parses a file's contents, checking the header before the body so an
    /// old or foreign file says so rather than failing on some field.
    pub fn from_json(text: &str) -> Result<Self, ExpertError> {
        let value: serde_json::Value = serde_json::from_str(text).map_err(json_error)?;
        let field = |name: &str| value.get(name).map_or_else(|| "missing".to_string(), |v| v.to_string());
        if value.get("format").and_then(|v| v.as_str()) != Some(FORMAT) {
            return Err(ExpertError::NotAnExpert { found: field("format") });
        }
        if value.get("version").and_then(|v| v.as_u64()) != Some(VERSION) {
            return Err(ExpertError::Version {
                found: field("version"),
            });
        }
        let record: ExpertRecord = serde_json::from_str(text).map_err(json_error)?;
        if record.algorithm != "dqn" {
            return Err(ExpertError::Corrupt(format!(
                "unknown algorithm {:?}",
                record.algorithm
            )));
        }
        let q_net = network(record.layers, record.activation)?;
        if q_net.input_dim() != record.obs_dim || q_net.output_dim() != record.n_actions {
            return Err(ExpertError::Network(format!(
                "layers map {} inputs to {} outputs, the header says obs_dim {} and n_actions {}",
                q_net.input_dim(),
                q_net.output_dim(),
                record.obs_dim,
                record.n_actions
            )));
        }
        let expected = crate::experts::dqn::task_dims(record.task).map_err(|e| ExpertError::Network(e.to_string()))?;
        if (record.obs_dim, record.n_actions) != expected {
            return Err(ExpertError::Network(format!(
                "{} has {} state dims and {} actions, the file {} and {}",
                record.task, expected.0, expected.1, record.obs_dim, record.n_actions
            )));
        }
        Ok(Self {
            task: record.task,
            q_net,
            config: record.config,
            training: record.training,
        })
    }

    /// Checks that the expert is for `task`.
    pub fn require_task(self, task: Task) -> Result<Self, ExpertError> {
        if self.task == task {
            Ok(self)
        } else {
            Err(ExpertError::TaskMismatch {
                expected: task,
                found: self.task,
            })
        }
    }

    /// Reads a file.
    pub fn load(path: &Path) -> Result<Self, ExpertError> {
        let text = std::fs::read_to_string(path).map_err(|source| ExpertError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json(&text).map_err(|e| ExpertError::InFile {
            path: path.to_path_buf(),
            source: Box::new(e),
        })
    }

    /// Writes the file atomically (see [`crate::write_atomic`]).
    pub fn save(&self, path: &Path) -> Result<(), ExpertError> {
        save_text(path, &self.to_json()?).map_err(|source| ExpertError::Io {
            path: path.to_path_buf(),
            source,
        })
    }
}

fn json_error(e: serde_json::Error) -> ExpertError {
    match JsonFault::from(e) {
        JsonFault::Truncated { line, column } => ExpertError::Truncated { line, column },
        JsonFault::Corrupt(m) => ExpertError::Corrupt(m),
    }
}

/// The configuration the shipped experts are trained with (what
/// `ibc expert train --task T` runs): the paper's DQN and hyperparameters
/// (`docs/experts.md`) unchanged, plus
/// checkpoint selection, because the last network of the reference stop
/// rule is not a reliable greedy expert (README, "Experts"): every 10
/// episodes the greedy policy plays 100 selection episodes and the best is
/// kept. CartPole stops at the first checkpoint scoring 500 on all of them
/// (budget 4000 episodes); Acrobot trains the reference's 2000 episodes.
/// LunarLander uses Double DQN with gamma 0.995 for 4000 episodes with
/// training seed 1 and evaluates checkpoints only once the moving average
/// reaches 200 (earlier ones never came close and each costs up to 100,000
/// steps); see README, "Experts", for how this was chosen.
pub fn recipe(task: Task) -> DqnConfig {
    let mut config = DqnConfig {
        selection: SelectionConfig {
            episodes: 100,
            every: 10,
            ..SelectionConfig::default()
        },
        ..DqnConfig::default()
    };
    if task == Task::CartPole {
        config.selection.good_enough = Some(500.0);
        config.max_episodes = 4000;
    }
    if task == Task::LunarLander {
        config.seed = 1;
        config.double_dqn = true;
        config.gamma = 0.995;
        config.max_episodes = 4000;
        config.selection.min_avg_return = Some(200.0);
    }
    config
}

/// The experts shipped in the repository's `experts/` folder, compiled into
/// the binary so they work from any directory.
pub mod shipped {
    use super::{Expert, ExpertError};
    use crate::tasks;
    use ibc_envs::Task;

    /// The shipped file of a task's expert, if there is one.
    pub fn json(task: Task) -> Option<&'static str> {
        tasks::info(task).shipped_expert
    }

    /// The path of the shipped file inside the repository.
    pub fn repo_path(task: Task) -> String {
        format!("experts/{}.json", tasks::info(task).name)
    }

    /// The shipped expert of `task`.
    pub fn load(task: Task) -> Result<Expert, ExpertError> {
        let text = json(task).ok_or(ExpertError::NotShipped(task))?;
        Expert::from_json(text)?.require_task(task)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experts::dqn::{Checkpoint, StopReason};
    use crate::nn::MlpConfig;
    use ibc_envs::Pcg64;

    fn sample(task: Task, seed: u64) -> Expert {
        let (obs, act) = crate::experts::dqn::task_dims(task).unwrap();
        let q_net = DenseMlp::init(obs, act, &MlpConfig::default(), &mut Pcg64::from_seed(seed)).unwrap();
        Expert {
            task,
            q_net,
            config: recipe(task),
            training: TrainingRecord {
                command: "ibc expert train --task x".into(),
                episodes: 3,
                steps: 30,
                updates: 7,
                final_avg_return: 10.0 / 3.0,
                target_return: 495.0,
                target_reached_at: None,
                stop: StopReason::MaxEpisodes,
                selected: Some(Checkpoint {
                    episode: 2,
                    mean: 0.1,
                    std: 0.2,
                }),
                checkpoints: vec![],
                wall_seconds: 0.5,
                returns: vec![1.0, 2.0, 7.0],
                notes: "test".into(),
                evaluation: Some(Evaluation {
                    episodes: 100,
                    seed: 0,
                    mean: 500.0,
                    std: 0.0,
                }),
            },
        }
    }

    fn bits(e: &Expert) -> Vec<u32> {
        e.q_net.parameters().map(f32::to_bits).collect()
    }

    #[test]
    fn round_trip_is_bit_exact() {
        // Every task a DQN expert can exist for (discrete actions).
        for task in Task::ALL
            .into_iter()
            .filter(|&t| crate::experts::dqn::task_dims(t).is_ok())
        {
            let mut e = sample(task, 1);
            // Awkward values: subnormals, negative zero, extremes.
            let w = &mut e.q_net;
            let mut layers = w.layers().to_vec();
            layers[0].weights[..5].copy_from_slice(&[
                -0.0,
                f32::MIN_POSITIVE / 3.0,
                f32::MAX,
                -f32::MIN_POSITIVE,
                1.0e-45,
            ]);
            *w = DenseMlp::new(layers, w.activation()).unwrap();
            let text = e.to_json().unwrap();
            let back = Expert::from_json(&text).unwrap();
            assert_eq!(bits(&back), bits(&e));
            assert_eq!(back.config, e.config);
            assert_eq!(back.training, e.training);
            assert_eq!(back.to_json().unwrap(), text, "re-serialization is identical");
        }
    }

    #[test]
    fn save_and_load_through_a_file() {
        let dir = std::env::temp_dir().join(format!("ibc-expert-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("e.json");
        let e = sample(Task::Acrobot, 2);
        e.save(&path).unwrap();
        assert_eq!(bits(&Expert::load(&path).unwrap()), bits(&e));
        let missing = Expert::load(&dir.join("missing.json"));
        assert!(matches!(missing, Err(ExpertError::Io { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn truncated_files_say_so() {
        let text = sample(Task::CartPole, 3).to_json().unwrap();
        for cut in [0, 1, 10, text.len() / 3, text.len() / 2, text.len() - 3] {
            let err = Expert::from_json(&text[..cut]).unwrap_err();
            assert!(matches!(err, ExpertError::Truncated { .. }), "cut {cut}: {err}");
        }
    }

    #[test]
    fn corrupt_and_foreign_files_are_rejected_precisely() {
        let text = sample(Task::CartPole, 4).to_json().unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let with = |f: &dyn Fn(&mut serde_json::Value)| {
            let mut c = v.clone();
            f(&mut c);
            Expert::from_json(&c.to_string()).unwrap_err()
        };
        let e = with(&|c| c["format"] = "something-else".into());
        assert!(matches!(e, ExpertError::NotAnExpert { .. }), "{e}");
        let e = with(&|c| c["version"] = 2.into());
        assert!(matches!(e, ExpertError::Version { .. }), "{e}");
        assert!(e.to_string().contains("version 2"), "{e}");
        let e = with(&|c| c["layers"][1]["weights"][3] = "x".into());
        assert!(matches!(e, ExpertError::Corrupt(_)), "{e}");
        let e = with(&|c| {
            c["layers"][1]["bias"].as_array_mut().unwrap().pop();
        });
        assert!(matches!(e, ExpertError::Network(_)), "{e}");
        let e = with(&|c| c["layers"][0]["shape"] = serde_json::json!([6, 64]));
        assert!(matches!(e, ExpertError::Network(_)), "{e}");
        // A consistent network of the wrong width for the task.
        let e = with(&|c| {
            c["obs_dim"] = 3.into();
            c["layers"][0]["shape"] = serde_json::json!([3, 64]);
            let w = c["layers"][0]["weights"].as_array_mut().unwrap();
            w.truncate(3 * 64);
        });
        assert!(e.to_string().contains("4 state dims"), "{e}");
        let e = with(&|c| c["task"] = "Pendulum-v1".into());
        assert!(matches!(e, ExpertError::Corrupt(_)), "{e}");
        v["task"] = "Acrobot-v1".into();
        let e = Expert::from_json(&v.to_string()).unwrap_err();
        assert!(e.to_string().contains("Acrobot-v1 has 6 state dims"), "{e}");
        let e = Expert::from_json(&text)
            .unwrap()
            .require_task(Task::Acrobot)
            .unwrap_err();
        assert!(matches!(e, ExpertError::TaskMismatch { .. }), "{e}");
        assert!(matches!(Expert::from_json("[1, 2"), Err(ExpertError::Truncated { .. })));
        assert!(matches!(
            Expert::from_json("{\"format\": 1} x"),
            Err(ExpertError::Corrupt(_))
        ));
    }
}
