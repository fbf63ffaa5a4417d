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
//!
//! The jet keeps each hidden layer's `s'(h)`, so one reverse pass built
//! from the same ops ([`pullback`]) gives a vector-Jacobian product `J^T c`:
//! a gradient costs one pass of width 1 instead of one direction per input
//! dim.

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
    /// `[n, M, w]` (`None` while they are zero, as at the seed: the first
    /// layer then skips their product).
    pub second: Option<Tensor<3>>,
    /// `M`.
    pub second_order: usize,
    /// `s'(h)` of every hidden layer passed, input side first, `[n,
    /// w_layer]` each (empty for a seed).
    pub slopes: Vec<Tensor<2>>,
}

impl Jet {
    /// The jet of the identity at `z` `[n, d]` along `directions` `[n, D,
    /// d]`, with second-order terms for the last `second_order` of them.
    pub fn seed(z: Tensor<2>, directions: Tensor<3>, second_order: usize) -> Self {
        Self {
            value: z,
            first: directions,
            second: None,
            second_order,
            slopes: Vec::new(),
        }
    }

    /// Number of directions.
    pub fn directions(&self) -> usize {
        self.first.dims()[1]
    }

    /// Number of second-order directions.
    pub fn second_order(&self) -> usize {
        self.second_order
    }

    /// The second directional derivatives `[n, M, w]`, zeros included.
    pub fn second(&self) -> Tensor<3> {
        match &self.second {
            Some(t) => t.clone(),
            None => {
                let [n, _, w] = self.first.dims();
                Tensor::zeros([n, self.second_order, w], &self.value.device())
            }
        }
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
        let second = jet.second.map(|t| linear_tangent(t, &w));
        if i == last {
            jet = Jet {
                value: h,
                first,
                second,
                second_order: m,
                slopes: jet.slopes,
            };
            break;
        }
        let y = net.activation().tensor(h.clone());
        let (slope, d2) = derivatives(net.activation(), h, y.clone());
        let d1 = slope.clone().unsqueeze_dim::<3>(1);
        let d2 = d2.unsqueeze_dim::<3>(1);
        let k = first.dims()[1];
        let second = (m > 0).then(|| {
            let curved = d2 * first.clone().narrow(1, k - m, m).powi_scalar(2);
            match second {
                Some(second) => curved + d1.clone() * second,
                None => curved,
            }
        });
        let mut slopes = jet.slopes;
        slopes.push(slope);
        jet = Jet {
            value: y,
            second,
            second_order: m,
            first: d1 * first,
            slopes,
        };
    }
    jet
}

/// `J^T c` per row `[n, w_in]`: the cotangent `c` `[n, w_out]` pulled back
/// through `net` at the point whose jet `jet` is (the output of
/// [`forward`], which recorded every hidden layer's slope).
pub fn pullback(net: &Mlp, jet: &Jet, cotangent: Tensor<2>) -> Tensor<2> {
    let layers = net.layers();
    let mut g = cotangent;
    for (i, layer) in layers.iter().enumerate().rev() {
        g = g.matmul(layer.weight.val().transpose());
        if i > 0 {
            g = g * jet.slopes[i - 1].clone();
        }
    }
    g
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

    /// A `3 -> 7 -> 5 -> 4` network with `activation`.
    fn net_3_to_4(activation: Activation, rng: &mut Pcg64) -> Mlp {
        let config = MlpConfig {
            hidden: vec![7, 5],
            activation,
        };
        Mlp::init(3, 4, &config, rng, &cpu()).unwrap()
    }

    #[test]
    fn jets_match_central_differences() {
        let device = cpu();
        let mut rng = Pcg64::from_seed(3);
        for activation in [Activation::Tanh, Activation::Elu] {
            let net = net_3_to_4(activation, &mut rng);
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
            let second = read3(jet.second());
            let first = read3(jet.first);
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

    #[test]
    fn pullback_is_the_gradient_of_the_cotangent_product() {
        // J^T c per row against central differences of <f(z), c> in f64.
        let device = cpu();
        let mut rng = Pcg64::from_seed(5);
        for activation in [Activation::Tanh, Activation::Elu] {
            let net = net_3_to_4(activation, &mut rng);
            let n = 6;
            let z: Vec<f32> = (0..n * 3).map(|_| rng.uniform(-1.5, 1.5) as f32).collect();
            let c: Vec<f32> = (0..n * 4).map(|_| rng.standard_normal() as f32).collect();
            let jet = forward(
                &net,
                Jet::seed(
                    Tensor::from_data(TensorData::new(z.clone(), [n, 3]), &device),
                    Tensor::zeros([n, 1, 3], &device),
                    0,
                ),
            );
            assert_eq!(jet.slopes.len(), 2);
            let cotangent = Tensor::from_data(TensorData::new(c.clone(), [n, 4]), &device);
            let got = pullback(&net, &jet, cotangent).into_data().try_to_vec::<f32>().unwrap();
            let eps = 1e-4;
            for i in 0..n {
                let dot = |p: &[f64]| -> f64 {
                    f64_forward(&net, p)
                        .iter()
                        .zip(&c[i * 4..(i + 1) * 4])
                        .map(|(f, &ci)| f * f64::from(ci))
                        .sum()
                };
                for j in 0..3 {
                    let mut p: Vec<f64> = z[i * 3..(i + 1) * 3].iter().map(|&v| f64::from(v)).collect();
                    p[j] += eps;
                    let plus = dot(&p);
                    p[j] -= 2.0 * eps;
                    let minus = dot(&p);
                    let want = (plus - minus) / (2.0 * eps);
                    let g = f64::from(got[i * 3 + j]);
                    assert!(
                        (g - want).abs() < 1e-4 * (1.0 + want.abs()),
                        "{activation:?} J^T c: {g} vs {want}"
                    );
                }
            }
        }
    }
}
