//! Burn's Adam (`burn::optim::Adam`: no weight decay, no AMSGrad) fused into one pass per
//! parameter tensor.
//!
//! Burn's Adam is thirteen tensor operations per parameter, each a pass over the tensor and a
//! fresh array: 7.8 % of a gradient step in the profile (`docs/performance.md`). Here the
//! parameter, its gradient and both moments are taken out as vectors (the ndarray backend
//! hands over a uniquely held contiguous array without a copy, and takes a vector back the
//! same way), updated in one loop with the same f32 operations in the same order, and put
//! back. The state is Burn's own `AdamState`, so checkpoint records are unchanged.

use burn::module::AutodiffModule;
use burn::optim::adaptor::OptimizerAdaptor;
use burn::optim::{AdamState, AdaptiveMomentumState, LearningRate, SimpleOptimizer};
use burn::tensor::backend::{AutodiffBackend, Backend};
use burn::tensor::{Tensor, TensorData};

/// Adam with PyTorch's defaults for the betas and an explicit epsilon.
#[derive(Debug, Clone, Copy)]
pub struct FusedAdam {
    beta_1: f32,
    beta_2: f32,
    epsilon: f32,
}

impl FusedAdam {
    pub fn new(epsilon: f32) -> Self {
        Self {
            beta_1: 0.9,
            beta_2: 0.999,
            epsilon,
        }
    }

    /// The optimizer of one module.
    pub fn init<B: AutodiffBackend, M: AutodiffModule<B>>(
        self,
    ) -> OptimizerAdaptor<FusedAdam, M, B> {
        OptimizerAdaptor::from(self)
    }

    /// One Adam step on `param` with gradient `grad` and moments `m`, `v` at step `time`
    /// (counted from 1), as Burn's `AdaptiveMomentum::transform` and `Adam::step` compute it.
    pub fn update(
        &self,
        lr: f32,
        time: i32,
        param: &mut [f32],
        grad: &[f32],
        m: &mut [f32],
        v: &mut [f32],
    ) {
        let (b1, b2) = (self.beta_1, self.beta_2);
        let (f1, f2) = (1.0 - b1, 1.0 - b2);
        let bias_correction2_sqrt = (1.0 - b2.powi(time)).sqrt();
        let combined = bias_correction2_sqrt / (1.0 - b1.powi(time));
        let eps = self.epsilon * bias_correction2_sqrt;
        for (((x, &g), m), v) in param
            .iter_mut()
            .zip(grad)
            .zip(m.iter_mut())
            .zip(v.iter_mut())
        {
            *m = *m * b1 + g * f1;
            *v = *v * b2 + g * g * f2;
            let step = *m * combined / (v.sqrt() + eps);
            *x -= step * lr;
        }
    }
}

fn into_vec<B: Backend, const D: usize>(t: Tensor<B, D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .into_vec::<f32>()
        .expect("a float tensor converted to f32")
}

fn from_vec<B: Backend, const D: usize>(
    values: Vec<f32>,
    shape: burn::tensor::Shape,
    device: &B::Device,
) -> Tensor<B, D> {
    Tensor::from_data(TensorData::new(values, shape), device)
}

impl<B: Backend> SimpleOptimizer<B> for FusedAdam {
    type State<const D: usize> = AdamState<B, D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<B, D>,
        grad: Tensor<B, D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<B, D>, Option<Self::State<D>>) {
        let (device, shape) = (tensor.device(), tensor.shape());
        let n = shape.num_elements();
        let (time, mut m, mut v) = match state {
            Some(s) => (
                s.momentum.time + 1,
                into_vec(s.momentum.moment_1),
                into_vec(s.momentum.moment_2),
            ),
            // Burn's first step is g·(1 − β1), which is 0·β1 + g·(1 − β1) exactly.
            None => (1, vec![0.0; n], vec![0.0; n]),
        };
        let mut param = into_vec(tensor);
        let grad = into_vec(grad);
        self.update(lr as f32, time as i32, &mut param, &grad, &mut m, &mut v);
        let momentum = AdaptiveMomentumState::new(
            time,
            from_vec(m, shape.clone(), &device),
            from_vec(v, shape.clone(), &device),
        );
        (
            from_vec(param, shape, &device),
            Some(AdamState::new(momentum)),
        )
    }

    fn to_device<const D: usize>(mut state: Self::State<D>, device: &B::Device) -> Self::State<D> {
        state.momentum = state.momentum.to_device(device);
        state
    }
}
