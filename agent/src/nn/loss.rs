//! The losses of the offline learners: the mean cross-entropy of the
//! expert's actions and the IRMv1 gradient whose square is BC+IRMv1's
//! penalty; and reading a scalar back from the backend.

use burn::tensor::activation;
use burn::tensor::{Int, Tensor};

use super::mlp::NnError;

/// Mean cross-entropy of `logits` `[n, |A|]` against `actions` `[n, 1]`.
pub fn cross_entropy(logits: Tensor<2>, actions: Tensor<2, Int>) -> Tensor<1> {
    activation::log_softmax(logits, 1).gather(1, actions).mean().neg()
}

/// The IRMv1 gradient `d/dw R(w * logits) at w = 1` of the mean
/// cross-entropy `R`, in closed form: `mean_i (sum_k p_ik l_ik - l_{i a_i})`
/// with `p_i = softmax(l_i)`. Its square is the IRMv1 penalty.
pub fn irm_scale_gradient(logits: Tensor<2>, actions: Tensor<2, Int>) -> Tensor<1> {
    let p = activation::softmax(logits.clone(), 1);
    let expected = (p * logits.clone()).sum_dim(1);
    (expected - logits.gather(1, actions)).mean()
}

/// Reads a one-element tensor.
pub fn scalar(t: Tensor<1>) -> Result<f64, NnError> {
    let v = t
        .try_into_data()
        .map_err(|e| NnError::Backend(e.to_string()))?
        .try_into_vec::<f32>()
        .map_err(|e| NnError::Backend(e.to_string()))?;
    v.first()
        .map(|&x| f64::from(x))
        .ok_or_else(|| NnError::Backend("empty tensor".into()))
}

#[cfg(test)]
mod tests {
    use burn::tensor::TensorData;
    use ibc_envs::Pcg64;

    use super::*;
    use crate::nn;

    #[test]
    fn irm_gradient_is_the_derivative_of_the_risk_in_the_logit_scale() {
        let device = nn::cpu();
        let mut rng = Pcg64::from_seed(5);
        let (n, k) = (32, 3);
        let logits: Vec<f32> = (0..n * k).map(|_| rng.uniform(-3.0, 3.0) as f32).collect();
        let actions: Vec<i64> = (0..n).map(|_| rng.integers(0, k as i64)).collect();
        let a = || Tensor::<2, Int>::from_data(TensorData::new(actions.clone(), [n, 1]), &device);
        // R(w) in f64, from the same logits.
        let risk = |w: f64| {
            (0..n)
                .map(|i| {
                    let row: Vec<f64> = (0..k).map(|j| w * f64::from(logits[i * k + j])).collect();
                    let m = row.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                    let lse = m + row.iter().map(|v| (v - m).exp()).sum::<f64>().ln();
                    lse - row[actions[i] as usize]
                })
                .sum::<f64>()
                / n as f64
        };
        let h = 1e-5;
        let fd = (risk(1.0 + h) - risk(1.0 - h)) / (2.0 * h);
        let l = Tensor::<2>::from_data(TensorData::new(logits.clone(), [n, k]), &device);
        let g = scalar(irm_scale_gradient(l.clone(), a())).unwrap();
        assert!(
            (g - fd).abs() < 1e-4 * (1.0 + fd.abs()),
            "closed form {g} vs finite difference {fd}"
        );
        let ce = scalar(cross_entropy(l, a())).unwrap();
        assert!((ce - risk(1.0)).abs() < 1e-5, "{ce} vs {}", risk(1.0));
    }
}
