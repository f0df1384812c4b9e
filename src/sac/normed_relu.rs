//! LayerNorm without gain or bias, then ReLU, over the last axis: the critics' hidden
//! activation when `critic_layer_norm` is on.
//!
//! Composed from Burn tensor operations it is seven passes forward and about a dozen backward,
//! each a fresh array: measured +8 ms on a 10 ms gradient step (`docs/performance.md`). On
//! the ndarray backends of pegrl it is one host loop per row forward and one backward, with
//! its own autodiff node. Other backends get the composed form, which is also the reference
//! the fused one is tested against.

use std::any::Any;

use burn::backend::NdArray;
use burn::backend::autodiff::Autodiff;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn::tensor::backend::Backend;
use burn::tensor::{Shape, Tensor, TensorData, TensorPrimitive};

type Plain = NdArray<f32>;
type Tracked = Autodiff<Plain, NoCheckpointing>;

/// PyTorch's `nn.LayerNorm` default epsilon.
pub const LAYER_NORM_EPS: f32 = 1e-5;

/// `relu((x − mean) / sqrt(var + eps))`, mean and variance over the last axis.
///
/// # Shapes
/// `x: [a, b, width]` → same
pub fn layer_norm_relu<B: Backend>(x: Tensor<B, 3>) -> Tensor<B, 3> {
    // Dispatch on the concrete backend (the networks are generic over it, the fused kernels
    // exist for pegrl's two): a downcast, since Rust has no specialization.
    let x: Box<dyn Any> = Box::new(x);
    let x = match x.downcast::<Tensor<Tracked, 3>>() {
        Ok(t) => return same_type(fused_tracked(*t)),
        Err(other) => other,
    };
    let x = match x.downcast::<Tensor<Plain, 3>>() {
        Ok(t) => return same_type(fused_plain(*t).0),
        Err(other) => other,
    };
    match x.downcast::<Tensor<B, 3>>() {
        Ok(t) => composed(*t),
        Err(_) => unreachable!("the value was boxed as a Tensor<B, 3>"),
    }
}

/// The reference: the same function from Burn tensor operations.
pub fn composed<B: Backend>(x: Tensor<B, 3>) -> Tensor<B, 3> {
    let centred = x.clone() - x.mean_dim(2);
    let variance = centred.clone().powi_scalar(2).mean_dim(2);
    burn::tensor::activation::relu(centred / (variance + LAYER_NORM_EPS).sqrt())
}

/// A value known to be of type `U` (checked by the caller's downcast), moved back as one.
fn same_type<T: 'static, U: 'static>(value: T) -> U {
    match (Box::new(value) as Box<dyn Any>).downcast::<U>() {
        Ok(u) => *u,
        Err(_) => unreachable!("called only where T is U"),
    }
}

/// What the backward pass needs: the normalized rows (before the ReLU) and 1/σ per row.
#[derive(Debug, Clone)]
struct Saved {
    normed: Vec<f32>,
    inv_std: Vec<f32>,
    shape: Shape,
}

fn into_vec(t: Tensor<Plain, 3>) -> Vec<f32> {
    t.into_data()
        .into_vec::<f32>()
        .unwrap_or_else(|_| unreachable!("an f32 backend's float tensor holds f32"))
}

fn from_vec(values: Vec<f32>, shape: Shape) -> Tensor<Plain, 3> {
    Tensor::from_data(TensorData::new(values, shape), &Default::default())
}

/// Σ a·b over eight lanes, so that the loop vectorizes (a sequential f32 sum cannot be
/// reordered by the compiler).
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut lanes = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            lanes[k] += x[k] * y[k];
        }
    }
    lanes.iter().sum::<f32>() + tail
}

fn sum(a: &[f32]) -> f32 {
    let mut lanes = [0.0f32; 8];
    let chunks = a.chunks_exact(8);
    let tail: f32 = chunks.remainder().iter().sum();
    for x in chunks {
        for k in 0..8 {
            lanes[k] += x[k];
        }
    }
    lanes.iter().sum::<f32>() + tail
}

/// Per row: normalize in place, keep what backward needs, apply the ReLU.
fn fused_plain(x: Tensor<Plain, 3>) -> (Tensor<Plain, 3>, Saved) {
    let shape = x.shape();
    let width = shape[2];
    let scale = 1.0 / width as f32;
    let mut normed = into_vec(x);
    let mut inv_std = Vec::with_capacity(normed.len() / width.max(1));
    let mut out = vec![0.0f32; normed.len()];
    for (row, out_row) in normed
        .chunks_exact_mut(width)
        .zip(out.chunks_exact_mut(width))
    {
        let mean = sum(row) * scale;
        row.iter_mut().for_each(|v| *v -= mean);
        let inv = 1.0 / (dot(row, row) * scale + LAYER_NORM_EPS).sqrt();
        for (v, o) in row.iter_mut().zip(out_row.iter_mut()) {
            *v *= inv;
            *o = v.max(0.0);
        }
        inv_std.push(inv);
    }
    let saved = Saved {
        normed,
        inv_std,
        shape: shape.clone(),
    };
    (from_vec(out, shape), saved)
}

/// dL/dx from dL/dy: with g = dy·[n > 0], dx = (g − mean(g) − n·mean(g·n)) / σ per row.
fn backward_rows(saved: &Saved, grad_out: Vec<f32>) -> Vec<f32> {
    let width = saved.shape[2];
    let scale = 1.0 / width as f32;
    let mut grad = grad_out;
    let rows = grad
        .chunks_exact_mut(width)
        .zip(saved.normed.chunks_exact(width))
        .zip(&saved.inv_std);
    for ((g, n), &inv_std) in rows {
        for (g, &n) in g.iter_mut().zip(n) {
            *g = if n > 0.0 { *g } else { 0.0 };
        }
        let (mean_g, mean_gn) = (sum(g) * scale, dot(g, n) * scale);
        for (g, &n) in g.iter_mut().zip(n) {
            *g = (*g - mean_g - n * mean_gn) * inv_std;
        }
    }
    grad
}

#[derive(Debug)]
struct LayerNormReluBackward;

impl Backward<Plain, 1> for LayerNormReluBackward {
    type State = Saved;

    fn backward(self, ops: Ops<Saved, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let saved = ops.state;
        unary::<Plain, _>(ops.parents, ops.node, grads, |grad| {
            let grad = into_vec(Tensor::from_primitive(TensorPrimitive::Float(grad)));
            let shape = saved.shape.clone();
            from_vec(backward_rows(&saved, grad), shape)
                .into_primitive()
                .tensor()
        });
    }
}

fn fused_tracked(x: Tensor<Tracked, 3>) -> Tensor<Tracked, 3> {
    let x = x.into_primitive().tensor();
    let node = x.node.clone();
    // Moved, not cloned: a uniquely held array is handed over without a copy.
    let input = Tensor::<Plain, 3>::from_primitive(TensorPrimitive::Float(x.primitive));
    let (out, saved) = fused_plain(input);
    let out = out.into_primitive().tensor();
    let prep = LayerNormReluBackward
        .prepare::<NoCheckpointing>([node])
        .compute_bound()
        .stateful();
    let result = match prep {
        OpsKind::Tracked(prep) => prep.finish(saved, out),
        OpsKind::UnTracked(prep) => prep.finish(out),
    };
    Tensor::from_primitive(TensorPrimitive::Float(result))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    const SHAPE: [usize; 3] = [2, 7, 13];

    fn random(seed: u64, scale: f32) -> Vec<f32> {
        let mut rng = StdRng::seed_from_u64(seed);
        let n = SHAPE.iter().product();
        (0..n).map(|_| scale * rng.gen_range(-1.0..1.0)).collect()
    }

    fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    }

    fn values<B: Backend>(t: Tensor<B, 3>) -> Vec<f32> {
        t.into_data().convert::<f32>().into_vec::<f32>().unwrap()
    }

    /// Forward on both backends and the input gradient of a weighted sum agree with the
    /// composed Burn operations.
    #[test]
    fn fused_matches_composed_forward_and_gradient() {
        let dev = Default::default();
        for (seed, scale) in [(0, 1.0), (1, 30.0), (2, 1e-3)] {
            let data = TensorData::new(random(seed, scale), SHAPE);
            let weights = TensorData::new(random(seed + 10, 1.0), SHAPE);
            let plain = Tensor::<Plain, 3>::from_data(data.clone(), &dev);
            let fused = values(layer_norm_relu(plain.clone()));
            let reference = values(composed(plain));
            assert!(max_abs_diff(&fused, &reference) < 1e-5, "scale {scale}");
            assert!(fused.contains(&0.0) && fused.iter().any(|&v| v > 0.0));

            let gradient = |f: fn(Tensor<Tracked, 3>) -> Tensor<Tracked, 3>| {
                let x = Tensor::<Tracked, 3>::from_data(data.clone(), &dev).require_grad();
                let w = Tensor::<Tracked, 3>::from_data(weights.clone(), &dev);
                let y = f(x.clone());
                let grads = (y.clone() * w).sum().backward();
                (values(y), values(x.grad(&grads).unwrap()))
            };
            let (y_fused, g_fused) = gradient(layer_norm_relu::<Tracked>);
            let (y_ref, g_ref) = gradient(composed::<Tracked>);
            assert!(max_abs_diff(&y_fused, &y_ref) < 1e-5, "scale {scale}");
            // Gradients scale as 1/σ: compare relative to their size.
            let size = g_ref.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            assert!(size > 0.0);
            assert!(
                max_abs_diff(&g_fused, &g_ref) < 1e-4 * size,
                "scale {scale}: {} of {size}",
                max_abs_diff(&g_fused, &g_ref)
            );
        }
    }
}
