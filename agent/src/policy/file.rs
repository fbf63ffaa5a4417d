//! Trained policies on disk: a small, versioned JSON format that carries
//! the network, how its input is formed, the method's full configuration
//! and its training report, and the [`LearnedPolicy`] that acts with it.
//!
//! ```text
//! {
//!   "format": "ibc-policy",          // always this string
//!   "version": 1,                    // bumped on any incompatible change
//!   "method": "bc",                  // bc | bc-irm | ccil | ibc
//!   "env": {"task": "CartPole-v1", "env_index": 0, "spurious": {...}, ...},
//!                                    // the training environments' spec (env_index
//!                                    // null: the plain task); null for synthetic data
//!   "obs_dim": 8,                    // width of the observation x it reads
//!   "n_actions": 2,
//!   "input": {"kind": "full"},       // or {"kind": "graph", "mask": [true, ...]},
//!                                    // or {"kind": "latent", "mean": [...], "scale": [...],
//!                                    //     "activation": "elu", "layers": [...], "parents": [...]}
//!   "activation": "elu",
//!   "feature_activation": false,     // the activation also applied to f(x)
//!   "encoder": [{"shape": [8, 64], "weights": [...], "bias": [...]}, ...],
//!   "head": [...],
//!   "config": { ... },               // the method's config, every field
//!   "report": { ... },               // losses, selection, timings
//!   "command": "ibc train ..."       // what produced the file
//! }
//! ```
//!
//! Floats are written shortest-roundtrip, so a round trip gives the exact
//! bits; files are written atomically ([`crate::write_atomic`]).

use std::path::{Path, PathBuf};

use ibc_envs::{Action, EnvSpec, Task};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use thiserror::Error;

use super::actors::Policy;
use crate::jsonfile::{JsonFault, LayerRecord, layer_records, network, save_text};
use crate::nn::{Activation, DenseMlp, DensePolicyNet, PolicyScratch, Scratch, greedy};

/// The `format` field of every policy file.
pub const FORMAT: &str = "ibc-policy";
/// The version this crate writes and reads.
pub const VERSION: u64 = 1;

/// Errors of reading or writing a policy file.
#[derive(Debug, Error)]
pub enum CheckpointError {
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
        source: Box<CheckpointError>,
    },
    /// The text ends before the JSON document does.
    #[error("truncated policy file (JSON ends early at line {line}, column {column})")]
    Truncated {
        /// Line of the end.
        line: usize,
        /// Column of the end.
        column: usize,
    },
    /// Not valid JSON, or fields missing or of the wrong type.
    #[error("corrupt policy file: {0}")]
    Corrupt(String),
    /// The JSON is not a policy file.
    #[error("not a policy file: \"format\" is {found}, expected \"{FORMAT}\"")]
    NotAPolicy {
        /// The `format` found.
        found: String,
    },
    /// Written by an incompatible version.
    #[error("unsupported policy file version {found} (this build reads version {VERSION})")]
    Version {
        /// The `version` found.
        found: String,
    },
    /// The layers do not form the network the header describes.
    #[error("invalid network in policy file: {0}")]
    Network(String),
    /// The policy cannot act in an environment: its observations or
    /// actions have another shape.
    #[error("the policy does not fit {env}: {reason}")]
    Mismatch {
        /// The environment (task and index).
        env: String,
        /// What differs.
        reason: String,
    },
}

/// The offline learners.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Behavioral cloning.
    Bc,
    /// BC with the IRMv1 penalty.
    BcIrm,
    /// Causal confusion in imitation learning (de Haan et al. 2019).
    Ccil,
    /// Invariant Behavioral Cloning (the paper's method).
    Ibc,
    /// Invariant prediction on the observation's dims, then BC on them.
    Icp,
    /// BC with the V-REx penalty (Krueger et al. 2021).
    Vrex,
    /// IBC whose phase 2 is an invariance search with the environment
    /// label.
    IbcInv,
}

impl Method {
    /// The paper's methods: the default series of `ibc reproduce`.
    pub const ALL: [Method; 4] = [Method::Bc, Method::BcIrm, Method::Ccil, Method::Ibc];
    /// Every method `ibc train` knows: the paper's, ICP, V-REx and
    /// ibc-inv.
    pub const EVERY: [Method; 7] = [
        Method::Bc,
        Method::BcIrm,
        Method::Ccil,
        Method::Ibc,
        Method::Icp,
        Method::Vrex,
        Method::IbcInv,
    ];

    /// The name on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Method::Bc => "bc",
            Method::BcIrm => "bc-irm",
            Method::Ccil => "ccil",
            Method::Ibc => "ibc",
            Method::Icp => "icp",
            Method::Vrex => "vrex",
            Method::IbcInv => "ibc-inv",
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Method::EVERY.into_iter().find(|m| m.name() == s).ok_or_else(|| {
            let names: Vec<&str> = Method::EVERY.iter().map(|m| m.name()).collect();
            format!("unknown method {s:?} (one of {})", names.join(", "))
        })
    }
}

/// How the network's input is formed from the observation `x`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PolicyInput {
    /// `x` itself.
    Full,
    /// CCIL's graph-parameterized input `[x * G, G]` with a fixed graph.
    Graph {
        /// `G`: which dims of `x` the policy may read.
        mask: Vec<bool>,
    },
    /// IBC's inferred parents of the action, `g((x - mean) / scale)`.
    Latent(LatentEncoder),
    /// Some dims of `x`, in the given order (ICP's chosen dims): `x[dims]`.
    Select {
        /// The dims read, ascending, each once.
        dims: Vec<usize>,
    },
}

/// IBC's phase-3 encoder: `x -> PA(A)`, an MLP on the standardized
/// observation. Stored as `{"kind": "latent", "mean": [...], "scale":
/// [...], "activation": "elu", "layers": [...], "parents": [...]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LatentRecord", into = "LatentRecord")]
pub struct LatentEncoder {
    mean: Vec<f32>,
    scale: Vec<f32>,
    net: DenseMlp,
    parents: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LatentRecord {
    mean: Vec<f32>,
    scale: Vec<f32>,
    activation: Activation,
    layers: Vec<LayerRecord>,
    parents: Vec<usize>,
}

impl From<LatentEncoder> for LatentRecord {
    fn from(e: LatentEncoder) -> Self {
        Self {
            activation: e.net.activation(),
            layers: layer_records(&e.net),
            mean: e.mean,
            scale: e.scale,
            parents: e.parents,
        }
    }
}

impl TryFrom<LatentRecord> for LatentEncoder {
    type Error = String;
    fn try_from(r: LatentRecord) -> Result<Self, String> {
        let net = network(r.layers, r.activation).map_err(|e| e.to_string())?;
        LatentEncoder::new(r.mean, r.scale, net, r.parents)
    }
}

impl LatentEncoder {
    /// The encoder `net` reading `(x - mean) / scale`; `parents` names the
    /// latents its outputs stand for (one per output).
    pub fn new(mean: Vec<f32>, scale: Vec<f32>, net: DenseMlp, parents: Vec<usize>) -> Result<Self, String> {
        if mean.len() != scale.len() || mean.len() != net.input_dim() {
            return Err(format!(
                "the encoder reads {} dims, the standardization has {} means and {} scales",
                net.input_dim(),
                mean.len(),
                scale.len()
            ));
        }
        if parents.len() != net.output_dim() {
            return Err(format!(
                "the encoder gives {} latents for {} parents",
                net.output_dim(),
                parents.len()
            ));
        }
        if !mean.iter().all(|v| v.is_finite()) || !scale.iter().all(|&v| v.is_finite() && v > 0.0) {
            return Err("the standardization must be finite with positive scales".into());
        }
        Ok(Self {
            mean,
            scale,
            net,
            parents,
        })
    }

    /// Width of the observation it reads.
    pub fn obs_dim(&self) -> usize {
        self.mean.len()
    }

    /// Number of latents it gives.
    pub fn latent_dim(&self) -> usize {
        self.parents.len()
    }

    /// The latents (of phase 1) its outputs stand for.
    pub fn parents(&self) -> &[usize] {
        &self.parents
    }

    /// The network.
    pub fn net(&self) -> &DenseMlp {
        &self.net
    }
}

impl PolicyInput {
    /// The network input width for observations of width `obs_dim`.
    pub fn input_dim(&self, obs_dim: usize) -> usize {
        match self {
            PolicyInput::Full => obs_dim,
            PolicyInput::Graph { .. } => 2 * obs_dim,
            PolicyInput::Latent(e) => e.latent_dim(),
            PolicyInput::Select { dims } => dims.len(),
        }
    }
}

/// A trained policy with everything needed to reproduce and judge it.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyCheckpoint {
    /// The learner.
    pub method: Method,
    /// The spec of the training environments (task, arguments, injection;
    /// `env_index` is the first training environment, `None` the plain
    /// task), when trained on a task.
    pub env: Option<EnvSpec>,
    /// Width of the observation the policy reads.
    pub obs_dim: usize,
    /// How the input is formed.
    pub input: PolicyInput,
    /// The network.
    pub net: DensePolicyNet,
    /// The method's configuration (every field).
    pub config: Value,
    /// The training report.
    pub report: Value,
    /// What produced the file.
    pub command: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Record {
    format: String,
    version: u64,
    method: Method,
    env: Option<EnvSpec>,
    obs_dim: usize,
    n_actions: usize,
    input: PolicyInput,
    activation: Activation,
    #[serde(default)]
    feature_activation: bool,
    encoder: Vec<LayerRecord>,
    head: Vec<LayerRecord>,
    config: Value,
    report: Value,
    command: String,
}

fn net_of(layers: Vec<LayerRecord>, activation: Activation, part: &str) -> Result<DenseMlp, CheckpointError> {
    network(layers, activation).map_err(|e| CheckpointError::Network(format!("{part}: {e}")))
}

fn json_error(e: serde_json::Error) -> CheckpointError {
    match JsonFault::from(e) {
        JsonFault::Truncated { line, column } => CheckpointError::Truncated { line, column },
        JsonFault::Corrupt(m) => CheckpointError::Corrupt(m),
    }
}

impl PolicyCheckpoint {
    /// The file contents.
    pub fn to_json(&self) -> Result<String, CheckpointError> {
        let record = Record {
            format: FORMAT.into(),
            version: VERSION,
            method: self.method,
            env: self.env.clone(),
            obs_dim: self.obs_dim,
            n_actions: self.net.n_actions(),
            input: self.input.clone(),
            activation: self.net.encoder.activation(),
            feature_activation: self.net.feature_activation.is_some(),
            encoder: layer_records(&self.net.encoder),
            head: layer_records(&self.net.head),
            config: self.config.clone(),
            report: self.report.clone(),
            command: self.command.clone(),
        };
        let mut text = serde_json::to_string_pretty(&record).map_err(|e| CheckpointError::Corrupt(e.to_string()))?;
        text.push('\n');
        Ok(text)
    }

    /// Parses a file's contents; the header is checked first, so a foreign
    /// or newer file says so rather than failing on some field.
    pub fn from_json(text: &str) -> Result<Self, CheckpointError> {
        let value: Value = serde_json::from_str(text).map_err(json_error)?;
        let field = |name: &str| value.get(name).map_or_else(|| "missing".to_string(), |v| v.to_string());
        if value.get("format").and_then(Value::as_str) != Some(FORMAT) {
            return Err(CheckpointError::NotAPolicy { found: field("format") });
        }
        if value.get("version").and_then(Value::as_u64) != Some(VERSION) {
            return Err(CheckpointError::Version {
                found: field("version"),
            });
        }
        let r: Record = serde_json::from_value(value).map_err(|e| CheckpointError::Corrupt(e.to_string()))?;
        let net = DensePolicyNet::new(
            net_of(r.encoder, r.activation, "encoder")?,
            net_of(r.head, r.activation, "head")?,
            r.feature_activation.then_some(r.activation),
        )
        .map_err(|e| CheckpointError::Network(e.to_string()))?;
        let want_in = r.input.input_dim(r.obs_dim);
        if net.input_dim() != want_in || net.n_actions() != r.n_actions {
            return Err(CheckpointError::Network(format!(
                "the network maps {} inputs to {} logits, the header says {want_in} and {}",
                net.input_dim(),
                net.n_actions(),
                r.n_actions
            )));
        }
        if let PolicyInput::Graph { mask } = &r.input
            && mask.len() != r.obs_dim
        {
            return Err(CheckpointError::Network(format!(
                "the graph has {} entries for {} observation dims",
                mask.len(),
                r.obs_dim
            )));
        }
        if let PolicyInput::Select { dims } = &r.input
            && (dims.is_empty() || dims.windows(2).any(|w| w[0] >= w[1]) || dims.iter().any(|&d| d >= r.obs_dim))
        {
            return Err(CheckpointError::Network(format!(
                "the selected dims {dims:?} are not distinct ascending dims of a {}-dim observation",
                r.obs_dim
            )));
        }
        if let PolicyInput::Latent(e) = &r.input
            && e.obs_dim() != r.obs_dim
        {
            return Err(CheckpointError::Network(format!(
                "the latent encoder reads {} dims of a {}-dim observation",
                e.obs_dim(),
                r.obs_dim
            )));
        }
        if let Some(task) = r.env.as_ref().map(|e| e.task)
            && task.obs_dim() > r.obs_dim
        {
            return Err(CheckpointError::Network(format!(
                "{task} observations have at least {} dims, the policy reads {}",
                task.obs_dim(),
                r.obs_dim
            )));
        }
        let checkpoint = Self {
            method: r.method,
            env: r.env,
            obs_dim: r.obs_dim,
            input: r.input,
            net,
            config: r.config,
            report: r.report,
            command: r.command,
        };
        if let Some(spec) = &checkpoint.env {
            checkpoint.check_env(spec)?;
        }
        Ok(checkpoint)
    }

    /// Whether the policy can act in the environment `spec` describes: its
    /// observations are `obs_dim` wide and its actions `Discrete(n_actions)`.
    /// A policy of the plain task does not fit an environment with
    /// injected dims, and one trained with another injection scheme may not
    /// either.
    pub fn check_env(&self, spec: &EnvSpec) -> Result<(), CheckpointError> {
        let name = match spec.env_index {
            None => format!("{} (plain task)", spec.task),
            Some(e) => format!("{} environment {e}", spec.task),
        };
        let mismatch = |reason: String| CheckpointError::Mismatch {
            env: name.clone(),
            reason,
        };
        let env = ibc_envs::make(spec).map_err(|e| mismatch(e.to_string()))?;
        let width = env.observation_space().dim();
        if width != self.obs_dim {
            return Err(mismatch(format!(
                "it observes {width} dims, the policy reads {}",
                self.obs_dim
            )));
        }
        match env.action_space() {
            ibc_envs::Space::Discrete(d) if i64::try_from(self.net.n_actions()).is_ok_and(|n| n == d.n) => Ok(()),
            space => Err(mismatch(format!(
                "it acts in {space}, the policy chooses among {} discrete actions",
                self.net.n_actions()
            ))),
        }
    }

    /// Reads a file.
    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        let text = std::fs::read_to_string(path).map_err(|source| CheckpointError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json(&text).map_err(|e| CheckpointError::InFile {
            path: path.to_path_buf(),
            source: Box::new(e),
        })
    }

    /// Writes the file atomically.
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        save_text(path, &self.to_json()?).map_err(|source| CheckpointError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    /// The task, when trained on one.
    pub fn task(&self) -> Option<Task> {
        self.env.as_ref().map(|e| e.task)
    }

    /// The environment `e` of the training family (`None`: the plain
    /// task), if the policy was trained on a task.
    pub fn env_spec(&self, env_index: Option<u32>) -> Option<EnvSpec> {
        self.env.clone().map(|mut spec| {
            spec.env_index = env_index;
            spec
        })
    }

    /// The environments the policy was trained in, as its report records
    /// them (BC: `envs`, CCIL: `fit.envs`, IBC: `policy.envs`); empty when
    /// the report says nothing.
    pub fn training_envs(&self) -> Vec<u32> {
        ["/envs", "/fit/envs", "/policy/envs"]
            .iter()
            .find_map(|p| self.report.pointer(p))
            .and_then(|v| serde_json::from_value(v.clone()).ok())
            .unwrap_or_default()
    }

    /// The policy that acts with this network.
    pub fn policy(&self) -> LearnedPolicy {
        LearnedPolicy::new(self.net.clone(), self.input.clone(), self.obs_dim)
    }
}

/// A trained network acting greedily on the observation `x` (or on CCIL's
/// masked input, or on IBC's inferred parents). Allocates nothing per
/// action.
#[derive(Debug, Clone)]
pub struct LearnedPolicy {
    net: DensePolicyNet,
    input: InputState,
    scratch: PolicyScratch,
}

/// The per-policy buffers of each input kind.
#[derive(Debug, Clone)]
enum InputState {
    Full,
    Graph {
        mask: Vec<f32>,
        input: Vec<f32>,
    },
    Latent {
        encoder: LatentEncoder,
        standardized: Vec<f32>,
        scratch: Scratch,
    },
    Select {
        dims: Vec<usize>,
        input: Vec<f32>,
    },
}

impl LearnedPolicy {
    /// The policy of `net` reading observations of width `obs_dim` through
    /// `input`.
    pub fn new(net: DensePolicyNet, input: PolicyInput, obs_dim: usize) -> Self {
        let input = match input {
            PolicyInput::Full => InputState::Full,
            PolicyInput::Graph { mask } => InputState::Graph {
                mask: mask.iter().map(|&g| f32::from(u8::from(g))).collect(),
                input: vec![0.0; 2 * obs_dim],
            },
            PolicyInput::Select { dims } => InputState::Select {
                input: vec![0.0; dims.len()],
                dims,
            },
            PolicyInput::Latent(encoder) => InputState::Latent {
                standardized: vec![0.0; encoder.obs_dim()],
                scratch: encoder.net.scratch(),
                encoder,
            },
        };
        let scratch = net.scratch();
        Self { net, input, scratch }
    }

    /// The logits of one observation.
    pub fn logits(&mut self, obs: &[f32]) -> &[f32] {
        match &mut self.input {
            InputState::Full => self.net.logits(obs, &mut self.scratch),
            InputState::Graph { mask, input } => {
                let d = mask.len();
                let (masked, graph) = input.split_at_mut(d);
                for ((m, x), gi) in masked.iter_mut().zip(obs).zip(mask.iter()) {
                    *m = x * gi;
                }
                graph.copy_from_slice(mask);
                self.net.logits(input, &mut self.scratch)
            }
            InputState::Latent {
                encoder,
                standardized,
                scratch,
            } => {
                for (((s, x), m), sc) in standardized.iter_mut().zip(obs).zip(&encoder.mean).zip(&encoder.scale) {
                    *s = (x - m) / sc;
                }
                let z = encoder.net.forward(standardized, scratch);
                self.net.logits(z, &mut self.scratch)
            }
            InputState::Select { dims, input } => {
                for (v, &d) in input.iter_mut().zip(dims.iter()) {
                    *v = obs[d];
                }
                self.net.logits(input, &mut self.scratch)
            }
        }
    }
}

impl Policy for LearnedPolicy {
    fn act(&mut self, obs: &[f32]) -> Action<'_> {
        Action::Discrete(greedy(self.logits(obs)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::PolicyNetConfig;
    use ibc_envs::Pcg64;

    fn sample(input: PolicyInput) -> PolicyCheckpoint {
        let width = input.input_dim(8);
        let net = DensePolicyNet::init(width, 2, &PolicyNetConfig::default(), &mut Pcg64::from_seed(4)).unwrap();
        PolicyCheckpoint {
            method: Method::Ccil,
            env: Some(EnvSpec::new(Task::CartPole).with_env_index(0)),
            obs_dim: 8,
            input,
            net,
            config: serde_json::json!({"updates": 3}),
            report: serde_json::json!({"losses": [0.5, 0.25]}),
            command: "ibc train --method ccil".into(),
        }
    }

    fn obs(seed: u64) -> Vec<Vec<f32>> {
        let mut rng = Pcg64::from_seed(seed);
        (0..50)
            .map(|_| (0..8).map(|_| rng.uniform(-2.0, 2.0) as f32).collect())
            .collect()
    }

    #[test]
    fn round_trip_gives_identical_actions() {
        for input in [
            PolicyInput::Full,
            PolicyInput::Graph {
                mask: vec![true, true, false, true, false, false, true, false],
            },
            PolicyInput::Select { dims: vec![0, 2, 3, 6] },
        ] {
            let cp = sample(input);
            let text = cp.to_json().unwrap();
            let back = PolicyCheckpoint::from_json(&text).unwrap();
            assert_eq!(back, cp);
            let (mut a, mut b) = (cp.policy(), back.policy());
            for x in obs(1) {
                assert_eq!(a.logits(&x).to_vec(), b.logits(&x).to_vec());
                assert_eq!(a.act(&x), b.act(&x));
            }
        }
    }

    /// A selecting policy reads exactly its dims, and a file whose dims
    /// are not distinct ascending dims of the observation is refused.
    #[test]
    fn a_selecting_policy_reads_its_dims_only_and_bad_dims_are_refused() {
        let cp = sample(PolicyInput::Select { dims: vec![1, 4, 5] });
        let mut p = cp.policy();
        let mut scratch = cp.net.scratch();
        for x in obs(2) {
            let picked = [x[1], x[4], x[5]];
            let direct = cp.net.logits(&picked, &mut scratch).to_vec();
            assert_eq!(p.logits(&x).to_vec(), direct);
        }
        let file: serde_json::Value = serde_json::from_str(&cp.to_json().unwrap()).unwrap();
        for bad in [[1, 4, 8], [4, 1, 5], [1, 1, 5]] {
            let mut edited = file.clone();
            edited["input"]["dims"] = serde_json::json!(bad);
            let err = PolicyCheckpoint::from_json(&edited.to_string())
                .unwrap_err()
                .to_string();
            assert!(err.contains("selected dims"), "{bad:?}: {err}");
        }
    }

    fn latent(parents: Vec<usize>) -> PolicyInput {
        let mut rng = Pcg64::from_seed(9);
        let config = crate::nn::MlpConfig {
            hidden: vec![6],
            activation: Activation::Elu,
        };
        let net = DenseMlp::init(8, parents.len(), &config, &mut rng).unwrap();
        let mean = (0..8).map(|i| i as f32 * 0.1).collect();
        let scale = (0..8).map(|i| 1.0 + i as f32).collect();
        PolicyInput::Latent(LatentEncoder::new(mean, scale, net, parents).unwrap())
    }

    #[test]
    fn latent_input_round_trips_and_acts_through_its_encoder() {
        let input = latent(vec![0, 2, 5]);
        let cp = sample(input.clone());
        assert_eq!(cp.net.input_dim(), 3);
        let text = cp.to_json().unwrap();
        assert!(text.contains("\"kind\": \"latent\""), "{text}");
        let back = PolicyCheckpoint::from_json(&text).unwrap();
        assert_eq!(back, cp);
        let PolicyInput::Latent(enc) = &input else {
            unreachable!()
        };
        let (mut a, mut b) = (cp.policy(), back.policy());
        let mut scratch = enc.net().scratch();
        let mut net_scratch = cp.net.scratch();
        for x in obs(3) {
            // By hand: standardize, encode, then the policy network.
            let z: Vec<f32> = x
                .iter()
                .zip(&enc.mean)
                .zip(&enc.scale)
                .map(|((v, m), s)| (v - m) / s)
                .collect();
            let z = enc.net().forward(&z, &mut scratch).to_vec();
            let want = cp.net.logits(&z, &mut net_scratch).to_vec();
            assert_eq!(a.logits(&x).to_vec(), want);
            assert_eq!(b.logits(&x).to_vec(), want);
        }
        // An encoder that does not fit its parents or the observation is refused.
        let bad = text.replacen(
            "\"parents\": [\n      0,\n      2,\n      5\n    ]",
            "\"parents\": [0, 2]",
            1,
        );
        assert_ne!(bad, text, "the replacement must hit");
        let err = PolicyCheckpoint::from_json(&bad).unwrap_err().to_string();
        assert!(err.contains("3 latents for 2 parents"), "{err}");
    }

    #[test]
    fn graph_input_hides_masked_dims() {
        let mask = vec![true, false, true, false, true, false, true, false];
        let mut p = sample(PolicyInput::Graph { mask: mask.clone() }).policy();
        for x in obs(2) {
            let mut y = x.clone();
            for (v, &g) in y.iter_mut().zip(&mask) {
                if !g {
                    *v = 100.0;
                }
            }
            assert_eq!(p.logits(&x).to_vec(), p.logits(&y).to_vec());
        }
    }

    #[test]
    fn damaged_files_give_precise_errors() {
        let text = sample(PolicyInput::Full).to_json().unwrap();
        let cut = &text[..text.len() / 2];
        assert!(matches!(
            PolicyCheckpoint::from_json(cut),
            Err(CheckpointError::Truncated { .. })
        ));
        assert!(matches!(
            PolicyCheckpoint::from_json("{\"format\": \"ibc-expert\"}"),
            Err(CheckpointError::NotAPolicy { .. })
        ));
        let v2 = text.replacen("\"version\": 1", "\"version\": 2", 1);
        assert!(matches!(
            PolicyCheckpoint::from_json(&v2),
            Err(CheckpointError::Version { .. })
        ));
        let bad_dim = text.replacen("\"obs_dim\": 8", "\"obs_dim\": 7", 1);
        assert!(matches!(
            PolicyCheckpoint::from_json(&bad_dim),
            Err(CheckpointError::Network(_))
        ));
        let no_head = text.replacen("\"head\"", "\"heads\"", 1);
        assert!(matches!(
            PolicyCheckpoint::from_json(&no_head),
            Err(CheckpointError::Corrupt(_))
        ));
        let nan = text.replacen("\"bias\": [\n", "\"bias\": [\n      NaN,\n", 1);
        assert!(PolicyCheckpoint::from_json(&nan).is_err());
    }

    #[test]
    fn save_and_load() {
        let dir = std::env::temp_dir().join(format!("ibc-checkpoint-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.json");
        let cp = sample(PolicyInput::Full);
        cp.save(&path).unwrap();
        assert_eq!(PolicyCheckpoint::load(&path).unwrap(), cp);
        assert!(matches!(
            PolicyCheckpoint::load(&dir.join("missing.json")),
            Err(CheckpointError::Io { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn methods_parse() {
        for m in Method::ALL {
            assert_eq!(m.name().parse::<Method>().unwrap(), m);
        }
        assert!("dagger".parse::<Method>().is_err());
    }
}
