//! The tanh-squashed diagonal Gaussian of SAC: reparameterized sampling and log-probability.
//!
//! Haarnoja et al. 2018, "Soft Actor-Critic", appendix C, eq. 21: for `a = tanh(u)`,
//! `log π(a|s) = log μ(u|s) − Σ_i log(1 − tanh²(u_i))`. SB3 adds ε = 1e-6 inside the log
//! (`common/distributions.py`, `SquashedDiagGaussianDistribution.log_prob`); so do we.

use burn::tensor::Tensor;
use burn::tensor::backend::Backend;

/// SB3's ε inside `log(1 − a² + ε)`.
pub const TANH_EPS: f32 = 1e-6;
/// ½·ln(2π).
const HALF_LN_TWO_PI: f32 = 0.918_938_5;

/// Draw `a = tanh(mean + σ·noise)` and return `(a, log π(a))`.
///
/// `noise` is standard normal. Because `(u − mean)/σ = noise` exactly, the Gaussian term is
/// computed from `noise` directly; its gradient w.r.t. mean and log σ is the same as
/// PyTorch's `Normal(mean, σ).log_prob(rsample())` used by SB3.
///
/// # Shapes
/// `mean, log_std, noise: [batch, act]` → (`action: [batch, act]`, `log_prob: [batch, 1]`)
pub fn sample_squashed<B: Backend>(
    mean: Tensor<B, 2>,
    log_std: Tensor<B, 2>,
    noise: Tensor<B, 2>,
) -> (Tensor<B, 2>, Tensor<B, 2>) {
    let u = mean + log_std.clone().exp() * noise.clone(); // [batch, act]
    let action = u.tanh();
    let gaussian = (noise.powi_scalar(2).mul_scalar(-0.5) - log_std).sub_scalar(HALF_LN_TWO_PI);
    let correction = (action
        .clone()
        .powi_scalar(2)
        .neg()
        .add_scalar(1.0 + TANH_EPS))
    .log();
    let log_prob = (gaussian - correction).sum_dim(1); // [batch, 1]
    (action, log_prob)
}

/// `log π(a)` of a given squashed action `a ∈ (−1, 1)`, via `u = atanh(a)`.
///
/// # Shapes
/// `mean, log_std, action: [batch, act]` → `[batch, 1]`
pub fn log_prob_squashed<B: Backend>(
    mean: Tensor<B, 2>,
    log_std: Tensor<B, 2>,
    action: Tensor<B, 2>,
) -> Tensor<B, 2> {
    // atanh(a) = ½·ln((1 + a)/(1 − a))
    let u = ((action.clone().add_scalar(1.0)) / (action.clone().neg().add_scalar(1.0)))
        .log()
        .mul_scalar(0.5);
    let z = (u - mean) / log_std.clone().exp();
    let gaussian = (z.powi_scalar(2).mul_scalar(-0.5) - log_std).sub_scalar(HALF_LN_TWO_PI);
    let correction = (action.powi_scalar(2).neg().add_scalar(1.0 + TANH_EPS)).log();
    (gaussian - correction).sum_dim(1)
}

#[cfg(test)]
mod tests {
    use super::*;
    type Inner = burn::backend::NdArray<f32>;

    /// Independent f64 change of variables: p_a(a) = N(atanh a; μ, σ) / (1 − a²).
    fn reference_density(a: f64, mu: f64, log_std: f64) -> f64 {
        let sigma = log_std.exp();
        let u = a.atanh();
        let z = (u - mu) / sigma;
        (-0.5 * z * z).exp() / (sigma * (2.0 * std::f64::consts::PI).sqrt()) / (1.0 - a * a)
    }

    #[test]
    fn log_prob_matches_change_of_variables() {
        let dev = Default::default();
        let cases = [
            (0.3f32, -0.5f32, 0.8f32),
            (-1.0, 0.2, -0.4),
            (0.0, -1.5, 0.1),
        ];
        for (mu, ls, a) in cases {
            let m = Tensor::<Inner, 2>::from_floats([[mu]], &dev);
            let s = Tensor::<Inner, 2>::from_floats([[ls]], &dev);
            let x = Tensor::<Inner, 2>::from_floats([[a]], &dev);
            let lp: f32 = log_prob_squashed(m, s, x).into_scalar();
            let reference = reference_density(a as f64, mu as f64, ls as f64).ln();
            // ε = 1e-6 inside the log shifts the value by at most ε/(1 − a²).
            assert!((lp as f64 - reference).abs() < 1e-4, "{lp} vs {reference}");
        }
    }

    #[test]
    fn sampled_log_prob_equals_log_prob_of_the_sample() {
        let dev = Default::default();
        let m = Tensor::<Inner, 2>::from_floats([[0.3, -0.7], [1.2, 0.0]], &dev);
        let s = Tensor::<Inner, 2>::from_floats([[-0.5, 0.1], [-1.0, -0.2]], &dev);
        let e = Tensor::<Inner, 2>::from_floats([[0.4, -1.1], [0.9, 0.2]], &dev);
        let (a, lp) = sample_squashed(m.clone(), s.clone(), e);
        let lp2 = log_prob_squashed(m, s, a);
        let (x, y) = (
            lp.into_data().to_vec::<f32>().unwrap(),
            lp2.into_data().to_vec::<f32>().unwrap(),
        );
        for (p, q) in x.iter().zip(&y) {
            assert!((p - q).abs() < 1e-3, "{p} vs {q}");
        }
    }

    /// The squashed density integrates to one over (−1, 1) (midpoint rule on the f32 code).
    #[test]
    fn density_integrates_to_one() {
        let dev = Default::default();
        let n = 20_000usize;
        let xs: Vec<f32> = (0..n)
            .map(|i| -1.0 + (i as f32 + 0.5) * 2.0 / n as f32)
            .collect();
        let a = Tensor::<Inner, 2>::from_data(burn::tensor::TensorData::new(xs, [n, 1]), &dev);
        let m = Tensor::<Inner, 2>::full([n, 1], 0.4, &dev);
        let s = Tensor::<Inner, 2>::full([n, 1], -0.3, &dev);
        let lp = log_prob_squashed(m, s, a)
            .into_data()
            .to_vec::<f32>()
            .unwrap();
        let integral: f64 = lp.iter().map(|&l| (l as f64).exp() * 2.0 / n as f64).sum();
        assert!((integral - 1.0).abs() < 1e-2, "integral {integral}");
    }
}
