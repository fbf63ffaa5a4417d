//! Small multilayer perceptrons for the learners: a burn module ([`Mlp`]) to
//! train on the Flex CPU backend, and a plain f32 twin ([`DenseMlp`]) for fast
//! inference and for storing weights.
//!
//! Determinism: burn's Flex backend is built here without its `rayon` and
//! `simd` features, so every kernel runs on the calling thread in a fixed
//! order; results do not depend on the number of threads. burn's random
//! initializers draw from one process-wide generator, which concurrent tests
//! would race on, so [`Mlp::init`] draws the initial weights itself from a
//! caller-owned [`Pcg64`].

use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::activation;
use burn::tensor::{Device, Tensor, TensorData};
use ibc_envs::Pcg64;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Errors of building, converting or evaluating a network.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum NnError {
    /// The layer shapes do not chain (or are empty).
    #[error("invalid network shape: {0}")]
    Shape(String),
    /// A weight or bias is NaN or infinite.
    #[error("layer {layer}: non-finite parameter")]
    NonFinite {
        /// Index of the layer.
        layer: usize,
    },
    /// A hyperparameter of a network is out of range (a zero width, no
    /// hidden layer).
    #[error("invalid configuration: {0}")]
    Config(String),
    /// The backend could not read a tensor back.
    #[error("reading a tensor from the backend failed: {0}")]
    Backend(String),
}

/// The nonlinearity between hidden layers (none after the last layer).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// `max(x, 0)`.
    #[default]
    Relu,
    /// `x` for `x > 0`, else `exp(x) - 1` (alpha 1).
    Elu,
    /// `tanh(x)`.
    Tanh,
}

impl Activation {
    /// The activation of every element of a tensor.
    pub fn tensor<const D: usize>(self, x: Tensor<D>) -> Tensor<D> {
        match self {
            Activation::Relu => activation::relu(x),
            Activation::Elu => {
                // burn's `elu` also evaluates exp(x) on the branch it drops;
                // for x > 88 that is inf, and its gradient (inf times the
                // dropped branch's zero) is NaN, which poisons the weights
                // of a net whose pre-activations grow (BC overfitting one
                // trajectory). exp here only sees min(x, 0). The values and
                // gradients are otherwise bit for bit burn's: each element
                // takes one branch, the other adds an exact zero (at x = 0
                // relu passes no gradient and the exp branch passes it once).
                activation::relu(x.clone()) + x.clamp_max(0.0).exp().sub_scalar(1.0)
            }
            Activation::Tanh => activation::tanh(x),
        }
    }

    /// The activation of one value (what the burn module computes).
    #[inline]
    pub fn apply(self, x: f32) -> f32 {
        match self {
            Activation::Relu => x.max(0.0),
            Activation::Elu => {
                if x > 0.0 {
                    x
                } else {
                    x.exp_m1()
                }
            }
            Activation::Tanh => x.tanh(),
        }
    }
}

/// The hidden part of an MLP; input and output widths come from the task.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MlpConfig {
    /// Widths of the hidden layers.
    pub hidden: Vec<usize>,
    /// Nonlinearity after each hidden layer.
    pub activation: Activation,
}

impl Default for MlpConfig {
    /// 64-64 ReLU, the experts' Q-network (`docs/experts.md`).
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
            activation: Activation::Relu,
        }
    }
}

impl MlpConfig {
    /// All layer widths, `input` first and `output` last.
    pub fn widths(&self, input: usize, output: usize) -> Vec<usize> {
        let mut w = Vec::with_capacity(self.hidden.len() + 2);
        w.push(input);
        w.extend_from_slice(&self.hidden);
        w.push(output);
        w
    }
}

/// The CPU device the learners train on (burn's Flex backend).
pub fn cpu() -> Device {
    Device::flex()
}

/// A fully connected network as a burn module: `Linear` layers with the
/// activation between them and none after the last.
#[derive(Module, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
    #[module(skip)]
    activation: Activation,
}

impl Mlp {
    /// A freshly initialized network `input -> hidden... -> output` on
    /// `device`, weights and biases drawn from `U(-1/sqrt(fan_in),
    /// 1/sqrt(fan_in))` (PyTorch's `nn.Linear` default, which the reference
    /// DQN used) with `rng`.
    pub fn init(
        input: usize,
        output: usize,
        config: &MlpConfig,
        rng: &mut Pcg64,
        device: &Device,
    ) -> Result<Self, NnError> {
        Self::from_dense(&DenseMlp::init(input, output, config, rng)?, device)
    }

    /// The burn module holding exactly the weights of `dense`.
    pub fn from_dense(dense: &DenseMlp, device: &Device) -> Result<Self, NnError> {
        let layers = dense
            .layers()
            .iter()
            .map(|l| Linear {
                weight: Param::from_tensor(Tensor::from_data(
                    TensorData::new(l.weights.clone(), [l.input, l.output]),
                    device,
                )),
                bias: Some(Param::from_tensor(Tensor::from_data(
                    TensorData::new(l.bias.clone(), [l.output]),
                    device,
                ))),
            })
            .collect();
        Ok(Self {
            layers,
            activation: dense.activation(),
        })
    }

    /// The forward pass of a batch `[n, input] -> [n, output]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len().saturating_sub(1);
        let mut h = x;
        for (i, layer) in self.layers.iter().enumerate() {
            h = layer.forward(h);
            if i < last {
                h = self.activation.tensor(h);
            }
        }
        h
    }

    /// The activation between layers.
    pub fn activation(&self) -> Activation {
        self.activation
    }

    /// The layers, input first (for passes other than [`Mlp::forward`],
    /// such as the jets of [`crate::nn::jet`]).
    pub fn layers(&self) -> &[Linear] {
        &self.layers
    }

    /// The sum of squares of every weight and bias (an L2 penalty).
    pub fn squared_norm(&self) -> Tensor<1> {
        let mut terms = Vec::with_capacity(2 * self.layers.len());
        for l in &self.layers {
            terms.push(l.weight.val().powi_scalar(2).sum());
            if let Some(b) = &l.bias {
                terms.push(b.val().powi_scalar(2).sum());
            }
        }
        Tensor::cat(terms, 0).sum()
    }

    /// Polyak averaging, `self <- tau * source + (1 - tau) * self`, layer by
    /// layer (the DQN target network update). Both networks must have the
    /// same shape; `source` may live on an autodiff device (its values are
    /// read without gradients).
    pub fn soft_update(self, source: &Mlp, tau: f64) -> Self {
        let mix = |target: Param<Tensor<2>>, src: &Param<Tensor<2>>| {
            let s = src.val().inner();
            target.map(|t| t.mul_scalar(1.0 - tau).add(s.mul_scalar(tau)))
        };
        let mix_bias = |target: Option<Param<Tensor<1>>>, src: &Option<Param<Tensor<1>>>| match (target, src) {
            (Some(t), Some(s)) => {
                let s = s.val().inner();
                Some(t.map(|t| t.mul_scalar(1.0 - tau).add(s.mul_scalar(tau))))
            }
            (t, _) => t,
        };
        let layers = self
            .layers
            .into_iter()
            .zip(&source.layers)
            .map(|(t, s)| Linear {
                weight: mix(t.weight, &s.weight),
                bias: mix_bias(t.bias, &s.bias),
            })
            .collect();
        Self {
            layers,
            activation: self.activation,
        }
    }

    /// The weights as a plain f32 network (reads every tensor back).
    pub fn to_dense(&self) -> Result<DenseMlp, NnError> {
        let read = |t: Tensor<1>| -> Result<Vec<f32>, NnError> {
            t.try_into_data()
                .map_err(|e| NnError::Backend(e.to_string()))?
                .try_into_vec::<f32>()
                .map_err(|e| NnError::Backend(e.to_string()))
        };
        let mut layers = Vec::with_capacity(self.layers.len());
        for l in &self.layers {
            let w = l.weight.val();
            let [input, output] = w.dims();
            let weights = read(w.reshape([input * output]))?;
            let bias = match &l.bias {
                Some(b) => read(b.val())?,
                None => vec![0.0; output],
            };
            layers.push(DenseLayer {
                input,
                output,
                weights,
                bias,
            });
        }
        DenseMlp::new(layers, self.activation)
    }
}

/// One fully connected layer in plain f32: `y = x W + b`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DenseLayer {
    /// Input width.
    pub input: usize,
    /// Output width.
    pub output: usize,
    /// `input x output` weights, row-major (row `i` holds the weights
    /// leaving input `i`), burn's `Linear` layout.
    pub weights: Vec<f32>,
    /// `output` biases.
    pub bias: Vec<f32>,
}

/// A plain f32 MLP: the same function as [`Mlp`] without burn, for
/// inference in tight loops (acting, evaluation, rollouts).
#[derive(Debug, Clone, PartialEq)]
pub struct DenseMlp {
    layers: Vec<DenseLayer>,
    activation: Activation,
    max_width: usize,
}

impl DenseMlp {
    /// Checks that the layers chain and hold finite values.
    pub fn new(layers: Vec<DenseLayer>, activation: Activation) -> Result<Self, NnError> {
        if layers.is_empty() {
            return Err(NnError::Shape("no layers".into()));
        }
        for (i, l) in layers.iter().enumerate() {
            if l.input == 0 || l.output == 0 {
                return Err(NnError::Shape(format!("layer {i} has a zero width")));
            }
            if l.weights.len() != l.input * l.output || l.bias.len() != l.output {
                return Err(NnError::Shape(format!(
                    "layer {i}: {}x{} needs {} weights and {} biases, got {} and {}",
                    l.input,
                    l.output,
                    l.input * l.output,
                    l.output,
                    l.weights.len(),
                    l.bias.len()
                )));
            }
            if i > 0 && layers[i - 1].output != l.input {
                return Err(NnError::Shape(format!(
                    "layer {i} takes {} inputs but layer {} gives {}",
                    l.input,
                    i - 1,
                    layers[i - 1].output
                )));
            }
            if !l.weights.iter().chain(&l.bias).all(|v| v.is_finite()) {
                return Err(NnError::NonFinite { layer: i });
            }
        }
        let max_width = layers.iter().map(|l| l.input.max(l.output)).max().unwrap_or(0);
        Ok(Self {
            layers,
            activation,
            max_width,
        })
    }

    /// Fresh weights, drawn as [`Mlp::init`] describes. The draw order is
    /// layer by layer, all weights (row-major) then all biases.
    pub fn init(input: usize, output: usize, config: &MlpConfig, rng: &mut Pcg64) -> Result<Self, NnError> {
        let widths = config.widths(input, output);
        let layers = widths
            .windows(2)
            .map(|w| {
                let (i, o) = (w[0], w[1]);
                let k = 1.0 / (i.max(1) as f64).sqrt();
                let weights = (0..i * o).map(|_| rng.uniform(-k, k) as f32).collect();
                let bias = (0..o).map(|_| rng.uniform(-k, k) as f32).collect();
                DenseLayer {
                    input: i,
                    output: o,
                    weights,
                    bias,
                }
            })
            .collect();
        Self::new(layers, config.activation)
    }

    /// The layers, input side first.
    pub fn layers(&self) -> &[DenseLayer] {
        &self.layers
    }

    /// The activation between layers.
    pub fn activation(&self) -> Activation {
        self.activation
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.layers[0].input
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        self.layers[self.layers.len() - 1].output
    }

    /// Every weight and bias, layer by layer (weights then biases).
    pub fn parameters(&self) -> impl Iterator<Item = f32> + '_ {
        self.layers
            .iter()
            .flat_map(|l| l.weights.iter().chain(&l.bias))
            .copied()
    }

    /// Scratch space for [`DenseMlp::forward`].
    pub fn scratch(&self) -> Scratch {
        Scratch {
            a: vec![0.0; self.max_width],
            b: vec![0.0; self.max_width],
        }
    }

    /// The outputs for one input `x` (`x.len() == input_dim()`; extra
    /// elements are ignored). Allocates nothing.
    ///
    /// The sums run in input order, one product at a time, in f32; this may
    /// differ from burn's matrix kernels in the last bits, not in argmax
    /// (checked by a test).
    pub fn forward<'s>(&self, x: &[f32], scratch: &'s mut Scratch) -> &'s [f32] {
        let Scratch { a, b } = scratch;
        let n0 = self.input_dim();
        a[..n0].copy_from_slice(&x[..n0]);
        let last = self.layers.len() - 1;
        for (li, l) in self.layers.iter().enumerate() {
            let out = &mut b[..l.output];
            out.copy_from_slice(&l.bias);
            for (xi, row) in a[..l.input].iter().zip(l.weights.chunks_exact(l.output)) {
                for (o, w) in out.iter_mut().zip(row) {
                    *o += xi * w;
                }
            }
            if li < last {
                for o in out.iter_mut() {
                    *o = self.activation.apply(*o);
                }
            }
            std::mem::swap(a, b);
        }
        &a[..self.output_dim()]
    }
}

/// Reusable buffers of [`DenseMlp::forward`].
#[derive(Debug, Clone)]
pub struct Scratch {
    a: Vec<f32>,
    b: Vec<f32>,
}

/// The index of the largest value (the first one on ties; NaN never wins).
pub fn argmax<T: PartialOrd>(values: &[T]) -> usize {
    let mut best = 0;
    for (i, v) in values.iter().enumerate() {
        // A value not equal to itself is NaN.
        let best_is_nan = values[best].partial_cmp(&values[best]).is_none();
        if *v > values[best] || best_is_nan {
            best = i;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn to_tensor(rows: &[Vec<f32>], device: &Device) -> Tensor<2> {
        let n = rows.len();
        let d = rows[0].len();
        let flat: Vec<f32> = rows.iter().flatten().copied().collect();
        Tensor::from_data(TensorData::new(flat, [n, d]), device)
    }

    #[test]
    fn init_is_a_function_of_the_generator() {
        let cfg = MlpConfig::default();
        let a = DenseMlp::init(4, 2, &cfg, &mut Pcg64::from_seed(3)).unwrap();
        let b = DenseMlp::init(4, 2, &cfg, &mut Pcg64::from_seed(3)).unwrap();
        let c = DenseMlp::init(4, 2, &cfg, &mut Pcg64::from_seed(4)).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        let widths: Vec<(usize, usize)> = a.layers().iter().map(|l| (l.input, l.output)).collect();
        assert_eq!(widths, vec![(4, 64), (64, 64), (64, 2)]);
        // PyTorch's bound 1/sqrt(fan_in): 0.5 for the first layer, 0.125 after.
        let max0 = a.layers()[0].weights.iter().fold(0.0f32, |m, w| m.max(w.abs()));
        let max1 = a.layers()[1].weights.iter().fold(0.0f32, |m, w| m.max(w.abs()));
        assert!(max0 <= 0.5 && max0 > 0.4, "{max0}");
        assert!(max1 <= 0.125 && max1 > 0.1, "{max1}");
    }

    #[test]
    fn burn_and_dense_forward_agree() {
        let device = cpu();
        for act in [Activation::Relu, Activation::Elu, Activation::Tanh] {
            let cfg = MlpConfig {
                hidden: vec![16, 8],
                activation: act,
            };
            let mut rng = Pcg64::from_seed(11);
            let dense = DenseMlp::init(5, 3, &cfg, &mut rng).unwrap();
            let net = Mlp::from_dense(&dense, &device).unwrap();
            assert_eq!(net.to_dense().unwrap(), dense, "round trip through burn");
            let rows: Vec<Vec<f32>> = (0..32)
                .map(|_| (0..5).map(|_| rng.uniform(-3.0, 3.0) as f32).collect())
                .collect();
            let out = net
                .forward(to_tensor(&rows, &device))
                .into_data()
                .try_into_vec::<f32>()
                .unwrap();
            let mut scratch = dense.scratch();
            for (r, row) in rows.iter().enumerate() {
                let y = dense.forward(row, &mut scratch);
                for (j, &v) in y.iter().enumerate() {
                    let b = out[r * 3 + j];
                    assert!((v - b).abs() <= 1e-5 * (1.0 + b.abs()), "{act:?} row {r}: {v} vs {b}");
                }
            }
        }
    }

    /// Values and input gradients of `f` at `xs` (the gradient of sum(f)).
    fn value_and_grad(xs: &[f32], f: impl Fn(Tensor<1>) -> Tensor<1>) -> (Vec<f32>, Vec<f32>) {
        let device = cpu().autodiff();
        let x = Tensor::<1>::from_data(TensorData::new(xs.to_vec(), [xs.len()]), &device).require_grad();
        let y = f(x.clone());
        let grads = y.clone().sum().backward();
        let g = x.grad(&grads).unwrap().into_data().try_into_vec::<f32>().unwrap();
        (y.into_data().try_into_vec::<f32>().unwrap(), g)
    }

    #[test]
    fn elu_is_burns_elu_without_its_nan_gradient() {
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        // Where burn's elu is finite, the same values and gradients, bit
        // for bit (0 and -0 included).
        let xs = [
            -30.0f32, -3.5, -1.0, -0.25, -1e-3, -1e-9, -0.0, 0.0, 1e-9, 1e-3, 0.7, 2.0, 40.0, 88.0,
        ];
        let ours = value_and_grad(&xs, |x| Activation::Elu.tensor(x));
        let burns = value_and_grad(&xs, |x| activation::elu(x, 1.0));
        assert_eq!(bits(&ours.0), bits(&burns.0));
        assert_eq!(bits(&ours.1), bits(&burns.1));
        // Above exp's range the value is x and the gradient 1, not NaN.
        let (y, g) = value_and_grad(&[89.0, 100.0, 1e6], |x| Activation::Elu.tensor(x));
        assert_eq!(y, [89.0, 100.0, 1e6]);
        assert_eq!(g, [1.0, 1.0, 1.0]);
        // The per-value form the dense nets use agrees.
        for (&x, &v) in xs.iter().zip(&ours.0) {
            assert!((Activation::Elu.apply(x) - v).abs() <= 1e-6 * (1.0 + v.abs()), "{x}");
        }
    }

    #[test]
    fn soft_update_mixes_parameters() {
        let device = cpu();
        let cfg = MlpConfig {
            hidden: vec![3],
            activation: Activation::Relu,
        };
        let a = DenseMlp::init(2, 2, &cfg, &mut Pcg64::from_seed(1)).unwrap();
        let b = DenseMlp::init(2, 2, &cfg, &mut Pcg64::from_seed(2)).unwrap();
        let target = Mlp::from_dense(&a, &device).unwrap();
        let source = Mlp::from_dense(&b, &device.clone().autodiff()).unwrap();
        let mixed = target.soft_update(&source, 0.25).to_dense().unwrap();
        for ((m, x), y) in mixed.layers().iter().zip(a.layers()).zip(b.layers()) {
            for ((mv, xv), yv) in m
                .weights
                .iter()
                .chain(&m.bias)
                .zip(x.weights.iter().chain(&x.bias))
                .zip(y.weights.iter().chain(&y.bias))
            {
                let want = 0.75 * xv + 0.25 * yv;
                assert!((mv - want).abs() < 1e-6, "{mv} vs {want}");
            }
        }
    }

    #[test]
    fn dense_rejects_bad_shapes_and_values() {
        let l = |i: usize, o: usize| DenseLayer {
            input: i,
            output: o,
            weights: vec![0.0; i * o],
            bias: vec![0.0; o],
        };
        assert!(DenseMlp::new(vec![l(2, 3), l(3, 1)], Activation::Relu).is_ok());
        assert!(matches!(
            DenseMlp::new(vec![], Activation::Relu),
            Err(NnError::Shape(_))
        ));
        assert!(matches!(
            DenseMlp::new(vec![l(2, 3), l(4, 1)], Activation::Relu),
            Err(NnError::Shape(_))
        ));
        let mut short = l(2, 3);
        short.weights.pop();
        assert!(matches!(
            DenseMlp::new(vec![short], Activation::Relu),
            Err(NnError::Shape(_))
        ));
        let mut nan = l(2, 3);
        nan.bias[1] = f32::NAN;
        assert_eq!(
            DenseMlp::new(vec![l(1, 2), nan], Activation::Relu),
            Err(NnError::NonFinite { layer: 1 })
        );
    }

    #[test]
    fn argmax_takes_the_first_maximum() {
        assert_eq!(argmax(&[1.0, 3.0, 3.0, 2.0]), 1);
        assert_eq!(argmax(&[f32::NAN, 0.5]), 1);
        assert_eq!(argmax(&[-1.0]), 0);
    }
}
