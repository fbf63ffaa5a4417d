//! Forward-mode jets through an [`Mlp`], built from ordinary tensor ops so
//! that burn's first-order reverse mode differentiates them: this is how
//! the SSM-VR loss gets its Hessian-vector term without second-order
//! autodiff.
//!
//! A jet of `f` at `z` along directions `v_1..v_D` carries the value
//! `f(z)`, the first directional derivatives `J v_k` for every direction and,
//! for the last `M` directions, the second directional derivatives
//! `d^2/dt^2 f(z + t v)` at 0 (for a scalar `f` that is `v^T H v`). Through
//! a linear layer `h = x W + b` the tangents map by `W` alone; through an
//! elementwise `y = s(h)`:
//!
//! ```text
//! y' = s'(h) h'        y'' = s''(h) (h')^2 + s'(h) h''
//! ```

use burn::tensor::Tensor;

use super::{Activation, Mlp};

/// Value and directional derivatives of a batch through a network.
#[derive(Debug, Clone)]
pub struct Jet {
    /// `f(z)`, `[n, w]`.
    pub value: Tensor<2>,
    /// First directional derivatives along every direction, `[n, D, w]`.
    pub first: Tensor<3>,
    /// Second directional derivatives along the last `M` directions,
    /// `[n, M, w]`.
    pub second: Tensor<3>,
}

impl Jet {
    /// The jet of the identity at `z` `[n, d]` along `directions` `[n, D,
    /// d]`, with second-order terms for the last `second_order` of them.
    pub fn seed(z: Tensor<2>, directions: Tensor<3>, second_order: usize) -> Self {
        let [n, _, d] = directions.dims();
        let second = Tensor::zeros([n, second_order, d], &z.device());
        Self {
            value: z,
            first: directions,
            second,
        }
    }

    /// Number of directions.
    pub fn directions(&self) -> usize {
        self.first.dims()[1]
    }

    /// Number of second-order directions.
    pub fn second_order(&self) -> usize {
        self.second.dims()[1]
    }
}

/// `tangents [n, D, w_in] -> [n, D, w_out]` through the weights `w` `[w_in,
/// w_out]` (no bias: tangents are differences).
fn linear_tangent(t: Tensor<3>, w: &Tensor<2>) -> Tensor<3> {
    let [n, k, w_in] = t.dims();
    let w_out = w.dims()[1];
    t.reshape([n * k, w_in]).matmul(w.clone()).reshape([n, k, w_out])
}

/// `s'(h)` and `s''(h)` given the pre-activation `h` and `y = s(h)`.
fn derivatives(activation: Activation, h: Tensor<2>, y: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
    match activation {
        Activation::Tanh => {
            let d1 = y.clone().powi_scalar(2).neg().add_scalar(1.0);
            let d2 = y.mul(d1.clone()).mul_scalar(-2.0);
            (d1, d2)
        }
        Activation::Elu => {
            // Below 0: s = exp(h) - 1, so s' = s'' = y + 1; above: 1 and 0.
            let positive = h.greater_elem(0.0);
            let below = y.add_scalar(1.0);
            (
                below.clone().mask_fill(positive.clone(), 1.0),
                below.mask_fill(positive, 0.0),
            )
        }
        Activation::Relu => {
            let d1 = h.clone().greater_elem(0.0).float();
            (d1, h.zeros_like())
        }
    }
}

/// The jet of `net` given the jet of its input.
pub fn forward(net: &Mlp, mut jet: Jet) -> Jet {
    let layers = net.layers();
    let last = layers.len().saturating_sub(1);
    let m = jet.second_order();
    for (i, layer) in layers.iter().enumerate() {
        let w = layer.weight.val();
        let h = layer.forward(jet.value);
        let first = linear_tangent(jet.first, &w);
        let second = linear_tangent(jet.second, &w);
        if i == last {
            jet = Jet {
                value: h,
                first,
                second,
            };
            break;
        }
        let y = net.activation().tensor(h.clone());
        let (d1, d2) = derivatives(net.activation(), h, y.clone());
        let d1 = d1.unsqueeze_dim::<3>(1);
        let d2 = d2.unsqueeze_dim::<3>(1);
        let k = first.dims()[1];
        let tail = first.clone().narrow(1, k - m, m);
        jet = Jet {
            value: y,
            second: d2.clone() * tail.powi_scalar(2) + d1.clone() * second,
            first: d1 * first,
        };
    }
    jet
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{MlpConfig, cpu};
    use burn::tensor::TensorData;
    use ibc_envs::Pcg64;

    fn read3(t: Tensor<3>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().unwrap()
    }

    /// `f(z)` of one input in f64 from the network's own weights.
    fn f64_forward(net: &Mlp, z: &[f64]) -> Vec<f64> {
        let dense = net.to_dense().unwrap();
        let mut h: Vec<f64> = z.to_vec();
        let n_layers = dense.layers().len();
        for (i, l) in dense.layers().iter().enumerate() {
            let mut out = vec![0.0; l.output];
            for (o, out_o) in out.iter_mut().enumerate() {
                let mut acc = f64::from(l.bias[o]);
                for (j, hj) in h.iter().enumerate() {
                    acc += hj * f64::from(l.weights[j * l.output + o]);
                }
                *out_o = acc;
            }
            if i + 1 < n_layers {
                for v in &mut out {
                    *v = match net.activation() {
                        Activation::Tanh => v.tanh(),
                        Activation::Elu => {
                            if *v > 0.0 {
                                *v
                            } else {
                                v.exp_m1()
                            }
                        }
                        Activation::Relu => v.max(0.0),
                    };
                }
            }
            h = out;
        }
        h
    }

    #[test]
    fn jets_match_central_differences() {
        let device = cpu();
        let mut rng = Pcg64::from_seed(3);
        for activation in [Activation::Tanh, Activation::Elu] {
            let config = MlpConfig {
                hidden: vec![7, 5],
                activation,
            };
            let net = Mlp::init(3, 4, &config, &mut rng, &device).unwrap();
            let n = 6;
            let (dirs, m) = (3, 2);
            let z: Vec<f32> = (0..n * 3).map(|_| rng.uniform(-1.5, 1.5) as f32).collect();
            let v: Vec<f32> = (0..n * dirs * 3).map(|_| rng.standard_normal() as f32).collect();
            let jet = forward(
                &net,
                Jet::seed(
                    Tensor::from_data(TensorData::new(z.clone(), [n, 3]), &device),
                    Tensor::from_data(TensorData::new(v.clone(), [n, dirs, 3]), &device),
                    m,
                ),
            );
            let first = read3(jet.first);
            let second = read3(jet.second);
            let eps = 1e-4;
            for i in 0..n {
                for k in 0..dirs {
                    let dir: Vec<f64> = (0..3).map(|c| f64::from(v[(i * dirs + k) * 3 + c])).collect();
                    let at = |t: f64| {
                        let p: Vec<f64> = (0..3).map(|c| f64::from(z[i * 3 + c]) + t * dir[c]).collect();
                        f64_forward(&net, &p)
                    };
                    let (plus, mid, minus) = (at(eps), at(0.0), at(-eps));
                    for o in 0..4 {
                        let d1 = (plus[o] - minus[o]) / (2.0 * eps);
                        let got = f64::from(first[(i * dirs + k) * 4 + o]);
                        assert!(
                            (got - d1).abs() < 1e-4 * (1.0 + d1.abs()),
                            "{activation:?} J v: {got} vs {d1}"
                        );
                        if k >= dirs - m {
                            let d2 = (plus[o] - 2.0 * mid[o] + minus[o]) / (eps * eps);
                            let got = f64::from(second[(i * m + k - (dirs - m)) * 4 + o]);
                            assert!(
                                (got - d2).abs() < 2e-3 * (1.0 + d2.abs()),
                                "{activation:?} v^T H v: {got} vs {d2}"
                            );
                        }
                    }
                }
            }
        }
    }
}
