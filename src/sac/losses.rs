//! SAC's losses as pure functions, in SB3's form (`sac/sac.py`, `SAC.train`).
//!
//! * critic: `0.5 · Σ_k MSE(Q_k(s, a), y)`, `y = r + γ(1 − terminated)(min_k Q̄_k(s', a') − α log π(a'|s'))`
//!   (with an n-step horizon `r` is the discounted sum of m ≤ n rewards, `s'` the state after
//!   them, and the bootstrap is discounted by γ^m);
//! * actor: `mean(α log π(a|s) − min_k Q_k(s, a))`, `a ~ π(·|s)` reparameterized;
//! * entropy coefficient: `−mean(log α · (log π + H̄))` with `log π` detached — optimizing
//!   log α rather than α follows softlearning#37 (cited in SB3 `sac.py`).

use burn::tensor::Tensor;
use burn::tensor::backend::Backend;

/// Soft Bellman target. Only `terminated` stops bootstrapping: a time-limit truncation still
/// bootstraps (SB3 issue #284; the buffer keeps the two flags apart). `horizon_discount` is
/// γ^(m−1) for a row of m rewards (all ones for one-step targets, which leave them exact).
///
/// # Shapes
/// all `[batch, 1]` → `[batch, 1]`
pub fn soft_target<B: Backend>(
    reward: Tensor<B, 2>,
    terminated: Tensor<B, 2>,
    horizon_discount: Tensor<B, 2>,
    next_min_q: Tensor<B, 2>,
    next_log_prob: Tensor<B, 2>,
    gamma: f32,
    alpha: f32,
) -> Tensor<B, 2> {
    let soft_value = next_min_q - next_log_prob.mul_scalar(alpha);
    let not_done = terminated.neg().add_scalar(1.0);
    reward + not_done * (soft_value.mul_scalar(gamma) * horizon_discount)
}

/// Twin critic loss `0.5 · Σ_k mean_i (Q_k,i − y_i)²`.
///
/// # Shapes
/// `q: [2, batch, 1]`, `target: [batch, 1]` → `[1]`
pub fn critic_loss<B: Backend>(q: Tensor<B, 3>, target: Tensor<B, 2>) -> Tensor<B, 1> {
    let n = target.dims()[0] as f32;
    let diff = q - target.unsqueeze::<3>(); // broadcast over the critic axis
    diff.powi_scalar(2).sum().mul_scalar(0.5 / n)
}

/// Actor loss `mean(α log π − min Q)`.
///
/// # Shapes
/// `log_prob, min_q: [batch, 1]` → `[1]`
pub fn actor_loss<B: Backend>(
    log_prob: Tensor<B, 2>,
    min_q: Tensor<B, 2>,
    alpha: f32,
) -> Tensor<B, 1> {
    (log_prob.mul_scalar(alpha) - min_q).mean()
}

/// Q-filtered behaviour cloning (Nair et al. 2018): the mean squared distance between the
/// policy's deterministic action and the demonstrated one, over the rows where `mask` is 1
/// (demonstrations whose action the critic values above the policy's).
///
/// # Shapes
/// `policy_action, demo_action: [batch, act]`, `mask: [batch, 1]` → `[1]`
pub fn bc_loss<B: Backend>(
    policy_action: Tensor<B, 2>,
    demo_action: Tensor<B, 2>,
    mask: Tensor<B, 2>,
) -> Tensor<B, 1> {
    let rows = mask.clone().sum().clamp_min(1.0);
    let sq = (policy_action - demo_action).powi_scalar(2).sum_dim(1);
    (sq * mask).sum() / rows
}

/// Value of the entropy-coefficient loss `−log α · (mean log π + H̄)`.
pub fn entropy_coef_loss(log_alpha: f32, mean_log_prob: f32, target_entropy: f32) -> f32 {
    -log_alpha * (mean_log_prob + target_entropy)
}

/// Its gradient w.r.t. log α: `−(mean log π + H̄)`. Negative (α grows) when the policy's
/// entropy `−mean log π` is below the target `H̄`.
pub fn entropy_coef_grad(mean_log_prob: f32, target_entropy: f32) -> f32 {
    -(mean_log_prob + target_entropy)
}

#[cfg(test)]
mod tests {
    use super::*;
    type Inner = burn::backend::NdArray<f32>;

    #[test]
    fn bc_counts_only_masked_rows() {
        let dev = Default::default();
        let pi = Tensor::<Inner, 2>::from_floats([[0.0, 0.0], [1.0, 1.0], [0.5, 0.0]], &dev);
        let demo = Tensor::<Inner, 2>::from_floats([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]], &dev);
        let mask = Tensor::<Inner, 2>::from_floats([[1.0], [0.0], [1.0]], &dev);
        let v: f32 = bc_loss(pi, demo, mask).into_scalar();
        assert!((v - (1.0 + 0.25) / 2.0).abs() < 1e-6, "{v}");
        let none = Tensor::<Inner, 2>::zeros([1, 1], &dev);
        let one = Tensor::<Inner, 2>::ones([1, 2], &dev);
        let v: f32 = bc_loss(one.clone(), one.neg(), none).into_scalar();
        assert_eq!(v, 0.0);
    }

    #[test]
    fn target_bootstraps_unless_terminated() {
        let dev = Default::default();
        let r = Tensor::<Inner, 2>::from_floats([[1.0], [1.0]], &dev);
        let t = Tensor::<Inner, 2>::from_floats([[0.0], [1.0]], &dev);
        let q = Tensor::<Inner, 2>::from_floats([[10.0], [10.0]], &dev);
        let lp = Tensor::<Inner, 2>::from_floats([[-2.0], [-2.0]], &dev);
        let one = Tensor::<Inner, 2>::ones([2, 1], &dev);
        let y = soft_target(r, t, one, q, lp, 0.5, 0.5)
            .into_data()
            .to_vec::<f32>()
            .unwrap();
        assert_eq!(y, vec![1.0 + 0.5 * (10.0 + 1.0), 1.0]);
    }

    #[test]
    fn an_n_step_target_discounts_its_bootstrap_by_gamma_to_the_m() {
        // A row of m = 3 rewards carries γ^(m−1) = 0.25 at γ = 0.5: the bootstrap weighs 0.125.
        let dev = Default::default();
        let r = Tensor::<Inner, 2>::from_floats([[1.75]], &dev);
        let t = Tensor::<Inner, 2>::zeros([1, 1], &dev);
        let d = Tensor::<Inner, 2>::from_floats([[0.25]], &dev);
        let q = Tensor::<Inner, 2>::from_floats([[8.0]], &dev);
        let lp = Tensor::<Inner, 2>::zeros([1, 1], &dev);
        let y: f32 = soft_target(r, t, d, q, lp, 0.5, 0.5).into_scalar();
        assert_eq!(y, 1.75 + 0.125 * 8.0);
    }

    #[test]
    fn critic_loss_is_half_sum_of_mses() {
        let dev = Default::default();
        let q = Tensor::<Inner, 3>::from_floats([[[1.0], [2.0]], [[0.0], [4.0]]], &dev);
        let y = Tensor::<Inner, 2>::from_floats([[1.0], [0.0]], &dev);
        let l: f32 = critic_loss(q, y).into_scalar();
        // critic 1: (0 + 4)/2 = 2; critic 2: (1 + 16)/2 = 8.5; half the sum = 5.25
        assert!((l - 5.25).abs() < 1e-6);
    }

    #[test]
    fn entropy_gradient_sign() {
        // entropy 1 (log π = −1) below target 3 → gradient negative → log α increases.
        assert!(entropy_coef_grad(-1.0, 3.0) < 0.0);
        assert!(entropy_coef_grad(-5.0, 3.0) > 0.0);
        assert_eq!(entropy_coef_loss(0.0, -1.0, 3.0), 0.0);
    }
}
