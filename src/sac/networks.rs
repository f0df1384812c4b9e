//! The paper's networks: a Gaussian actor with mean and log-std heads, and twin Q critics.
//!
//! Both critics live in one module ([`TwinCritic`]) whose weights are stacked along a leading
//! axis of 2, so each layer of both critics is one batched matmul (see
//! `docs/performance.md`: fewer, larger ops are what makes the update fast). The
//! first critic layer is split into an observation part and an action part, which avoids a
//! `cat` of `[obs, act]` in every forward pass. Weights are drawn from the caller's seeded
//! `StdRng` with PyTorch's `nn.Linear` default, U(−1/√fan_in, 1/√fan_in) for weights and biases
//! (`torch/nn/modules/linear.py`, `reset_parameters`), so SB3's starting point is matched and
//! there is no lazy initialization (Burn's lazy init made clones of a fresh module diverge).
//!
//! The generic is literally named `B`: `#[derive(Module)]` silently treated fields as constants
//! with another name (Burn 0.21 treats its fields as constants).

use burn::module::{Module, Param};
use burn::tensor::activation::relu;
use burn::tensor::backend::{AutodiffBackend, Backend as BackendTrait};
use burn::tensor::{Tensor, TensorData};
use rand::Rng;
use rand::rngs::StdRng;

use super::normed_relu::layer_norm_relu_sum;

/// The one concrete backend of pegrl: CPU ndarray (single-threaded) with autodiff.
pub type Backend = burn::backend::Autodiff<burn::backend::NdArray<f32>>;

/// PyTorch `nn.Linear` default init: U(−1/√fan_in, 1/√fan_in).
fn uniform(rng: &mut StdRng, count: usize, fan_in: usize) -> Vec<f32> {
    let bound = 1.0 / (fan_in as f32).sqrt();
    (0..count).map(|_| rng.gen_range(-bound..bound)).collect()
}

/// A dense layer `y = x W + b`, `W` of shape `[in, out]` (Burn's `Linear` layout).
#[derive(Module, Debug)]
pub struct Dense<B: BackendTrait> {
    pub weight: Param<Tensor<B, 2>>,
    pub bias: Param<Tensor<B, 1>>,
}

impl<B: BackendTrait> Dense<B> {
    pub fn new(d_in: usize, d_out: usize, rng: &mut StdRng, device: &B::Device) -> Self {
        let w = uniform(rng, d_in * d_out, d_in);
        let b = uniform(rng, d_out, d_in);
        Self {
            weight: Param::from_tensor(Tensor::from_data(
                TensorData::new(w, [d_in, d_out]),
                device,
            )),
            bias: Param::from_tensor(Tensor::from_data(TensorData::new(b, [d_out]), device)),
        }
    }

    /// # Shapes
    /// `x: [batch, in]` → `[batch, out]`
    pub fn forward(&self, x: Tensor<B, 2>) -> Tensor<B, 2> {
        x.matmul(self.weight.val()) + self.bias.val().unsqueeze()
    }
}

/// Gaussian policy network (SB3 `sac/policies.py` `Actor`): ReLU MLP, then a mean head and a
/// log-std head. The log-std clamp and the tanh squash are applied by the caller
/// (`distribution.rs`), with bounds from `SacConfig`.
#[derive(Module, Debug)]
pub struct Actor<B: BackendTrait> {
    pub hidden: Vec<Dense<B>>,
    pub mean: Dense<B>,
    pub log_std: Dense<B>,
}

impl<B: BackendTrait> Actor<B> {
    pub fn new(
        obs_size: usize,
        hidden: &[usize],
        action_size: usize,
        rng: &mut StdRng,
        device: &B::Device,
    ) -> Self {
        let mut layers = Vec::with_capacity(hidden.len());
        let mut d_in = obs_size;
        for &h in hidden {
            layers.push(Dense::new(d_in, h, rng, device));
            d_in = h;
        }
        Self {
            hidden: layers,
            mean: Dense::new(d_in, action_size, rng, device),
            log_std: Dense::new(d_in, action_size, rng, device),
        }
    }

    /// # Shapes
    /// `obs: [batch, obs]` → (`mean: [batch, act]`, unclamped `log_std: [batch, act]`)
    pub fn forward(&self, obs: Tensor<B, 2>) -> (Tensor<B, 2>, Tensor<B, 2>) {
        let mut x = obs;
        for layer in &self.hidden {
            x = relu(layer.forward(x));
        }
        (self.mean.forward(x.clone()), self.log_std.forward(x))
    }
}

/// Two dense layers side by side: weights `[2, in, out]`, biases `[2, 1, out]`.
#[derive(Module, Debug)]
pub struct TwinDense<B: BackendTrait> {
    pub weight: Param<Tensor<B, 3>>,
    pub bias: Param<Tensor<B, 3>>,
}

impl<B: BackendTrait> TwinDense<B> {
    /// `fan_in` may exceed `d_in` for the split first layer (PyTorch's bound uses the full
    /// input width of the layer being split).
    fn new(
        d_in: usize,
        d_out: usize,
        fan_in: usize,
        with_bias: bool,
        rng: &mut StdRng,
        device: &B::Device,
    ) -> Self {
        let w = uniform(rng, 2 * d_in * d_out, fan_in);
        let b = if with_bias {
            uniform(rng, 2 * d_out, fan_in)
        } else {
            vec![0.0; 2 * d_out]
        };
        Self {
            weight: Param::from_tensor(Tensor::from_data(
                TensorData::new(w, [2, d_in, d_out]),
                device,
            )),
            bias: Param::from_tensor(Tensor::from_data(TensorData::new(b, [2, 1, d_out]), device)),
        }
    }

    /// # Shapes
    /// `x: [2, batch, in]` → `[2, batch, out]`
    fn forward(&self, x: Tensor<B, 3>) -> Tensor<B, 3> {
        x.matmul(self.weight.val()) + self.bias.val()
    }
}

/// Twin soft Q-networks (SB3 `ContinuousCritic` with `n_critics = 2`), evaluated together.
#[derive(Module, Debug)]
pub struct TwinCritic<B: BackendTrait> {
    /// First layer, observation columns (carries the layer's bias).
    pub obs_in: TwinDense<B>,
    /// First layer, action columns: `[2, act, h0]`, no bias of its own.
    pub act_in: Param<Tensor<B, 3>>,
    pub hidden: Vec<TwinDense<B>>,
    pub out: TwinDense<B>,
    /// Normalize every hidden pre-activation over its features before its ReLU (LayerNorm
    /// without a learned gain or bias, so the record layout is the same either way; RLPD, Ball
    /// et al. 2023: bounds the features, and so the Q-values, that extrapolate beyond the data). Not a parameter: set from
    /// `SacConfig::critic_layer_norm` when the critic is built.
    pub layer_norm: bool,
}

impl<B: BackendTrait> TwinCritic<B> {
    pub fn new(
        obs_size: usize,
        action_size: usize,
        hidden: &[usize],
        layer_norm: bool,
        rng: &mut StdRng,
        device: &B::Device,
    ) -> Self {
        let fan_in = obs_size + action_size;
        let h0 = hidden[0];
        let obs_in = TwinDense::new(obs_size, h0, fan_in, true, rng, device);
        let act_w = uniform(rng, 2 * action_size * h0, fan_in);
        let act_in = Param::from_tensor(Tensor::from_data(
            TensorData::new(act_w, [2, action_size, h0]),
            device,
        ));
        let mut layers = Vec::new();
        for pair in hidden.windows(2) {
            layers.push(TwinDense::new(pair[0], pair[1], pair[0], true, rng, device));
        }
        let last = hidden[hidden.len() - 1];
        Self {
            obs_in,
            act_in,
            hidden: layers,
            out: TwinDense::new(last, 1, last, true, rng, device),
            layer_norm,
        }
    }

    /// Q-values of both critics.
    ///
    /// # Shapes
    /// `obs: [batch, obs]`, `act: [batch, act]` → `[2, batch, 1]`
    pub fn forward(&self, obs: Tensor<B, 2>, act: Tensor<B, 2>) -> Tensor<B, 3> {
        let [n, o] = obs.dims();
        let a = act.dims()[1];
        // Expanding (rather than relying on matmul broadcasting) keeps the backward pass of a
        // tracked action input a plain sum over the critic axis.
        let obs = obs.unsqueeze::<3>().expand([2, n, o]);
        let act = act.unsqueeze::<3>().expand([2, n, a]);
        let act_part = act.matmul(self.act_in.val());
        if self.layer_norm {
            // The bias adds and the action part's sum happen inside the fused layer.
            let mut x = layer_norm_relu_sum(
                vec![obs.matmul(self.obs_in.weight.val()), act_part],
                self.obs_in.bias.val(),
            ); // [2, n, h0]
            for layer in &self.hidden {
                x = layer_norm_relu_sum(vec![x.matmul(layer.weight.val())], layer.bias.val());
            }
            return self.out.forward(x); // [2, n, 1]
        }
        let mut x = relu(self.obs_in.forward(obs) + act_part); // [2, n, h0]
        for layer in &self.hidden {
            x = relu(layer.forward(x)); // [2, n, h_i]
        }
        self.out.forward(x) // [2, n, 1]
    }

    /// The elementwise minimum of the two critics (clipped double-Q, Fujimoto et al. 2018).
    ///
    /// # Shapes
    /// `obs: [batch, obs]`, `act: [batch, act]` → `[batch, 1]`
    pub fn min_q(&self, obs: Tensor<B, 2>, act: Tensor<B, 2>) -> Tensor<B, 2> {
        let n = obs.dims()[0];
        self.forward(obs, act).min_dim(0).reshape([n, 1])
    }
}

/// An inner-backend parameter on the autodiff backend, same id.
fn lift_param<B: AutodiffBackend, const D: usize>(
    p: Param<Tensor<B::InnerBackend, D>>,
) -> Param<Tensor<B, D>> {
    let id = p.id;
    Param::initialized(id, Tensor::from_inner(p.val()).require_grad())
}

fn lift_dense<B: AutodiffBackend>(d: Dense<B::InnerBackend>) -> Dense<B> {
    Dense {
        weight: lift_param::<B, 2>(d.weight),
        bias: lift_param::<B, 1>(d.bias),
    }
}

fn lift_twin_dense<B: AutodiffBackend>(d: TwinDense<B::InnerBackend>) -> TwinDense<B> {
    TwinDense {
        weight: lift_param::<B, 3>(d.weight),
        bias: lift_param::<B, 3>(d.bias),
    }
}

/// Lift an inner-backend critic onto the autodiff backend, keeping parameter ids (used to save
/// the target critics, which live on the inner backend, in the same record type).
pub fn lift_critic<B: AutodiffBackend>(inner: TwinCritic<B::InnerBackend>) -> TwinCritic<B> {
    TwinCritic {
        obs_in: lift_twin_dense::<B>(inner.obs_in),
        act_in: lift_param::<B, 3>(inner.act_in),
        hidden: inner.hidden.into_iter().map(lift_twin_dense::<B>).collect(),
        out: lift_twin_dense::<B>(inner.out),
        layer_norm: inner.layer_norm,
    }
}

/// Lift an inner-backend actor onto the autodiff backend, keeping parameter ids (used to save
/// the averaged actor in the actor's record type).
pub fn lift_actor<B: AutodiffBackend>(inner: Actor<B::InnerBackend>) -> Actor<B> {
    Actor {
        hidden: inner.hidden.into_iter().map(lift_dense::<B>).collect(),
        mean: lift_dense::<B>(inner.mean),
        log_std: lift_dense::<B>(inner.log_std),
    }
}

/// Number of scalar parameters of a module.
pub fn parameter_count<B: BackendTrait, M: Module<B>>(module: &M) -> usize {
    module.num_params()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    type Inner = burn::backend::NdArray<f32>;

    #[test]
    fn shapes_and_counts() {
        let dev = Default::default();
        let mut rng = StdRng::seed_from_u64(0);
        let actor = Actor::<Inner>::new(24, &[64, 64], 9, &mut rng, &dev);
        let critic = TwinCritic::<Inner>::new(24, 9, &[300, 400], false, &mut rng, &dev);
        assert_eq!(
            actor.num_params(),
            24 * 64 + 64 + 64 * 64 + 64 + 2 * (64 * 9 + 9)
        );
        assert_eq!(
            critic.num_params(),
            2 * (33 * 300 + 300 + 300 * 400 + 400 + 400 + 1)
        );
        let obs = Tensor::<Inner, 2>::zeros([5, 24], &dev);
        let act = Tensor::<Inner, 2>::zeros([5, 9], &dev);
        let (m, s) = actor.forward(obs.clone());
        assert_eq!(m.dims(), [5, 9]);
        assert_eq!(s.dims(), [5, 9]);
        assert_eq!(critic.forward(obs.clone(), act.clone()).dims(), [2, 5, 1]);
        assert_eq!(critic.min_q(obs, act).dims(), [5, 1]);
    }

    /// A critic with one hidden layer of `width` on observations of 3 and actions of 2, two
    /// input rows, and its Q-values `[critic][row]` flattened.
    fn two_rows(
        width: usize,
        layer_norm: bool,
        seed: u64,
    ) -> (
        TwinCritic<Inner>,
        Tensor<Inner, 2>,
        Tensor<Inner, 2>,
        Vec<f32>,
    ) {
        let dev = Default::default();
        let mut rng = StdRng::seed_from_u64(seed);
        let critic = TwinCritic::<Inner>::new(3, 2, &[width], layer_norm, &mut rng, &dev);
        let obs = Tensor::<Inner, 2>::from_floats([[0.1, -0.2, 0.3], [1.0, 0.5, -0.5]], &dev);
        let act = Tensor::<Inner, 2>::from_floats([[0.7, -0.1], [0.0, 0.9]], &dev);
        let q = critic
            .forward(obs.clone(), act.clone())
            .into_data()
            .to_vec::<f32>()
            .unwrap();
        (critic, obs, act, q)
    }

    /// With LayerNorm, each hidden pre-activation is centred and scaled to unit variance
    /// over its features before the ReLU, critic by critic.
    #[test]
    fn layer_norm_normalizes_each_hidden_row() {
        let (critic, obs, act, q) = two_rows(5, true, 2);
        let pre = (critic
            .obs_in
            .forward(obs.unsqueeze::<3>().expand([2, 2, 3]))
            + act
                .unsqueeze::<3>()
                .expand([2, 2, 2])
                .matmul(critic.act_in.val()))
        .into_data()
        .to_vec::<f32>()
        .unwrap();
        let w = critic.out.weight.val().into_data().to_vec::<f32>().unwrap();
        let b = critic.out.bias.val().into_data().to_vec::<f32>().unwrap();
        for k in 0..2 {
            for i in 0..2 {
                let row = &pre[(k * 2 + i) * 5..(k * 2 + i + 1) * 5];
                let mean = row.iter().sum::<f32>() / 5.0;
                let var = row.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / 5.0;
                let expected: f32 = row
                    .iter()
                    .zip(&w[k * 5..(k + 1) * 5])
                    .map(|(x, w)| ((x - mean) / (var + 1e-5).sqrt()).max(0.0) * w)
                    .sum::<f32>()
                    + b[k];
                assert!(
                    (expected - q[k * 2 + i]).abs() < 1e-5,
                    "{expected} vs {}",
                    q[k * 2 + i]
                );
            }
        }
    }

    /// The split first layer equals one dense layer over `[obs, act]`, critic by critic.
    #[test]
    fn split_first_layer_matches_concatenation() {
        let (critic, obs, act, q) = two_rows(4, false, 1);
        let x = Tensor::cat(vec![obs, act], 1);
        for k in 0..2 {
            let w_o = critic.obs_in.weight.val().slice(k..k + 1).reshape([3, 4]);
            let w_a = critic.act_in.val().slice(k..k + 1).reshape([2, 4]);
            let w = Tensor::cat(vec![w_o, w_a], 0);
            let b1 = critic.obs_in.bias.val().slice(k..k + 1).reshape([1, 4]);
            let h = relu(x.clone().matmul(w) + b1);
            let w3 = critic.out.weight.val().slice(k..k + 1).reshape([4, 1]);
            let b3 = critic.out.bias.val().slice(k..k + 1).reshape([1, 1]);
            let qk = (h.matmul(w3) + b3).into_data().to_vec::<f32>().unwrap();
            for i in 0..2 {
                assert!((qk[i] - q[k * 2 + i]).abs() < 1e-6);
            }
        }
    }
}
