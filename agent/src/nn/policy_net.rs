//! The policy network the offline learners share (BC, BC+IRMv1, CCIL,
//! IBC's policy; its architecture is the paper's, `docs/reproduce.md`) and
//! its plain f32 twin for acting and storing.

use burn::module::Module;
use burn::tensor::{Device, Tensor};
use ibc_envs::Pcg64;
use serde::{Deserialize, Serialize};

use super::mlp::{self, Activation, DenseMlp, Mlp, MlpConfig, NnError, Scratch};

/// The policy network of the paper (`docs/reproduce.md`): an encoder `x -> f(x)` and a head
/// `f(x) -> logits`, each an MLP with the activation between its layers and
/// none after its last (so `f(x)` is linear in the encoder's last hidden
/// layer, as in the reference).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyNetConfig {
    /// Hidden widths of the encoder.
    pub encoder_hidden: Vec<usize>,
    /// Width of the feature `f(x)`.
    pub feature_dim: usize,
    /// Hidden widths of the head.
    pub head_hidden: Vec<usize>,
    /// Nonlinearity.
    pub activation: Activation,
    /// Apply the nonlinearity to `f(x)` too (off in the reference, where
    /// `f(x)` is linear; on, the network is one plain MLP).
    pub feature_activation: bool,
}

impl Default for PolicyNetConfig {
    /// in -> 64 -> 64 -> 16 and 16 -> 64 -> 64 -> |A|, ELU: the paper's
    /// architecture (`docs/reproduce.md`).
    fn default() -> Self {
        Self {
            encoder_hidden: vec![64, 64],
            feature_dim: 16,
            head_hidden: vec![64, 64],
            activation: Activation::Elu,
            feature_activation: false,
        }
    }
}

impl PolicyNetConfig {
    fn encoder(&self) -> MlpConfig {
        MlpConfig {
            hidden: self.encoder_hidden.clone(),
            activation: self.activation,
        }
    }
    fn head(&self) -> MlpConfig {
        MlpConfig {
            hidden: self.head_hidden.clone(),
            activation: self.activation,
        }
    }

    /// A plain MLP `in -> hidden... -> |A|` with `activation` after every
    /// hidden layer (the last hidden layer is the feature).
    pub fn mlp(hidden: &[usize], activation: Activation) -> Result<Self, NnError> {
        let (&last, rest) = hidden
            .split_last()
            .ok_or_else(|| NnError::Config("an MLP needs at least one hidden layer".into()))?;
        Ok(Self {
            encoder_hidden: rest.to_vec(),
            feature_dim: last,
            head_hidden: Vec::new(),
            activation,
            feature_activation: true,
        })
    }

    /// Checks the widths.
    pub fn validate(&self) -> Result<(), NnError> {
        if self.feature_dim == 0 || self.encoder_hidden.contains(&0) || self.head_hidden.contains(&0) {
            return Err(NnError::Config("network widths must be positive".into()));
        }
        Ok(())
    }
}

/// [`PolicyNetConfig`]'s network as a burn module.
#[derive(Module, Debug)]
pub struct PolicyNet {
    encoder: Mlp,
    head: Mlp,
    #[module(skip)]
    feature_activation: Option<Activation>,
}

impl PolicyNet {
    /// The module holding exactly the weights of `dense`.
    pub fn from_dense(dense: &DensePolicyNet, device: &Device) -> Result<Self, NnError> {
        Ok(Self {
            encoder: Mlp::from_dense(&dense.encoder, device)?,
            head: Mlp::from_dense(&dense.head, device)?,
            feature_activation: dense.feature_activation,
        })
    }

    /// Logits of a batch `[n, input] -> [n, |A|]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let f = self.encoder.forward(x);
        let f = match self.feature_activation {
            Some(act) => act.tensor(f),
            None => f,
        };
        self.head.forward(f)
    }

    /// The sum of squares of every weight and bias.
    pub fn squared_norm(&self) -> Tensor<1> {
        self.encoder.squared_norm() + self.head.squared_norm()
    }

    /// The weights as plain f32 networks.
    pub fn to_dense(&self) -> Result<DensePolicyNet, NnError> {
        Ok(DensePolicyNet {
            encoder: self.encoder.to_dense()?,
            head: self.head.to_dense()?,
            feature_activation: self.feature_activation,
        })
    }
}

/// The plain f32 twin of [`PolicyNet`], for acting and storing.
#[derive(Debug, Clone, PartialEq)]
pub struct DensePolicyNet {
    /// `x -> f(x)`.
    pub encoder: DenseMlp,
    /// `f(x) -> logits`.
    pub head: DenseMlp,
    /// The nonlinearity applied to `f(x)`, if any.
    pub feature_activation: Option<Activation>,
}

impl DensePolicyNet {
    /// Fresh weights for `input` inputs and `n_actions` logits (PyTorch's
    /// default init, encoder first).
    pub fn init(input: usize, n_actions: usize, config: &PolicyNetConfig, rng: &mut Pcg64) -> Result<Self, NnError> {
        config.validate()?;
        let encoder = DenseMlp::init(input, config.feature_dim, &config.encoder(), rng)?;
        let head = DenseMlp::init(config.feature_dim, n_actions, &config.head(), rng)?;
        Self::new(encoder, head, config.feature_activation.then_some(config.activation))
    }

    /// Checks that the head reads the encoder's output.
    pub fn new(encoder: DenseMlp, head: DenseMlp, feature_activation: Option<Activation>) -> Result<Self, NnError> {
        if encoder.output_dim() != head.input_dim() {
            return Err(NnError::Shape(format!(
                "the encoder gives {} features, the head reads {}",
                encoder.output_dim(),
                head.input_dim()
            )));
        }
        Ok(Self {
            encoder,
            head,
            feature_activation,
        })
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.encoder.input_dim()
    }

    /// Number of logits.
    pub fn n_actions(&self) -> usize {
        self.head.output_dim()
    }

    /// Buffers for [`DensePolicyNet::logits`].
    pub fn scratch(&self) -> PolicyScratch {
        PolicyScratch {
            encoder: self.encoder.scratch(),
            head: self.head.scratch(),
            feature: vec![0.0; self.encoder.output_dim()],
        }
    }

    /// The logits of one input. Allocates nothing.
    pub fn logits<'s>(&self, x: &[f32], scratch: &'s mut PolicyScratch) -> &'s [f32] {
        let f = self.encoder.forward(x, &mut scratch.encoder);
        match self.feature_activation {
            None => self.head.forward(f, &mut scratch.head),
            Some(act) => {
                for (o, &v) in scratch.feature.iter_mut().zip(f) {
                    *o = act.apply(v);
                }
                self.head.forward(&scratch.feature, &mut scratch.head)
            }
        }
    }
}

/// Reusable buffers of [`DensePolicyNet::logits`].
#[derive(Debug, Clone)]
pub struct PolicyScratch {
    encoder: Scratch,
    head: Scratch,
    feature: Vec<f32>,
}

/// Greedy action of logits (ties to the lowest action).
pub fn greedy(logits: &[f32]) -> i64 {
    mlp::argmax(logits) as i64
}

#[cfg(test)]
mod tests {
    use burn::tensor::TensorData;

    use super::*;
    use crate::nn;

    #[test]
    fn dense_and_burn_policy_nets_agree() {
        let device = nn::cpu();
        let mut rng = Pcg64::from_seed(9);
        let dense = DensePolicyNet::init(5, 3, &PolicyNetConfig::default(), &mut rng).unwrap();
        assert_eq!(
            (dense.input_dim(), dense.encoder.output_dim(), dense.n_actions()),
            (5, 16, 3)
        );
        let net = PolicyNet::from_dense(&dense, &device).unwrap();
        assert_eq!(net.to_dense().unwrap(), dense);
        let x: Vec<f32> = (0..5).map(|_| rng.uniform(-2.0, 2.0) as f32).collect();
        let out = net
            .forward(Tensor::from_data(TensorData::new(x.clone(), [1, 5]), &device))
            .into_data()
            .try_into_vec::<f32>()
            .unwrap();
        let mut s = dense.scratch();
        let y = dense.logits(&x, &mut s);
        for (a, b) in y.iter().zip(&out) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        // A plain MLP: 5 -> 64 -> relu -> 64 -> relu -> 3.
        let cfg = PolicyNetConfig::mlp(&[64, 64], Activation::Relu).unwrap();
        let mlp = DensePolicyNet::init(5, 3, &cfg, &mut rng).unwrap();
        let widths: Vec<usize> = mlp
            .encoder
            .layers()
            .iter()
            .chain(mlp.head.layers())
            .map(|l| l.output)
            .collect();
        assert_eq!(widths, vec![64, 64, 3]);
        let burn_mlp = PolicyNet::from_dense(&mlp, &device).unwrap();
        assert_eq!(burn_mlp.to_dense().unwrap(), mlp);
        let out = burn_mlp
            .forward(Tensor::from_data(TensorData::new(x.clone(), [1, 5]), &device))
            .into_data()
            .try_into_vec::<f32>()
            .unwrap();
        let mut s = mlp.scratch();
        // Same function as the DenseMlp chain with the activation between.
        let chain = DenseMlp::new(
            mlp.encoder.layers().iter().chain(mlp.head.layers()).cloned().collect(),
            Activation::Relu,
        )
        .unwrap();
        let mut cs = chain.scratch();
        let want = chain.forward(&x, &mut cs).to_vec();
        for ((a, b), w) in mlp.logits(&x, &mut s).iter().zip(&out).zip(&want) {
            assert!((a - b).abs() < 1e-5 && (a - w).abs() < 1e-6, "{a} vs {b} vs {w}");
        }
    }
}
