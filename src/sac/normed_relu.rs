//! A critic hidden layer after its matmuls when `critic_layer_norm` is on: the sum of the
//! matmul outputs and the layer's bias, then LayerNorm without gain or bias, then ReLU, over
//! the last axis.
//!
//! Composed from Burn tensor operations it is seven passes forward and about a dozen backward,
//! each a fresh array, plus one pass per addend: measured +8 ms on a 10 ms gradient step
//! (`docs/performance.md`). On the ndarray backends of pegrl it is one host loop per row
//! forward (the addends and the bias summed in it) and one backward, with its own autodiff
//! node. Other backends get the composed form, which is also the reference the fused one is
//! tested against.

use std::any::Any;

use burn::backend::NdArray;
use burn::backend::autodiff::Autodiff;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::tensor::backend::Backend;
use burn::tensor::{Shape, Tensor, TensorData, TensorPrimitive};

type Plain = NdArray<f32>;
type Tracked = Autodiff<Plain, NoCheckpointing>;

/// PyTorch's `nn.LayerNorm` default epsilon.
pub const LAYER_NORM_EPS: f32 = 1e-5;

/// `relu((x − mean) / sqrt(var + eps))` of `x = (terms[0] + bias) + terms[1] + …`, mean and
/// variance over the last axis (the addition in that order, as `Dense` then `+` would do it).
///
/// # Shapes
/// `terms: [a, b, width]` each (one or two), `bias: [a, 1, width]` → `[a, b, width]`
pub fn layer_norm_relu_sum<B: Backend>(
    terms: Vec<Tensor<B, 3>>,
    bias: Tensor<B, 3>,
) -> Tensor<B, 3> {
    // Dispatch on the concrete backend (the networks are generic over it, the fused kernels
    // exist for pegrl's two): a downcast, since Rust has no specialization.
    let inputs: Box<dyn Any> = Box::new((terms, bias));
    let inputs = match inputs.downcast::<(Vec<Tensor<Tracked, 3>>, Tensor<Tracked, 3>)>() {
        Ok(t) => return same_type(fused_tracked(t.0, t.1)),
        Err(other) => other,
    };
    let inputs = match inputs.downcast::<(Vec<Tensor<Plain, 3>>, Tensor<Plain, 3>)>() {
        Ok(t) => {
            let shape = (t.0.first().map(Tensor::shape))
                .unwrap_or_else(|| unreachable!("a hidden layer has at least one matmul"));
            let terms = t.0.into_iter().map(into_vec).collect();
            return same_type(fused_plain(terms, shape, into_vec(t.1)).0);
        }
        Err(other) => other,
    };
    match inputs.downcast::<(Vec<Tensor<B, 3>>, Tensor<B, 3>)>() {
        Ok(t) => composed(sum_terms(t.0, t.1)),
        Err(_) => unreachable!("the value was boxed as (Vec<Tensor<B, 3>>, Tensor<B, 3>)"),
    }
}

/// `(terms[0] + bias) + terms[1] + …` in Burn tensor operations.
pub fn sum_terms<B: Backend>(terms: Vec<Tensor<B, 3>>, bias: Tensor<B, 3>) -> Tensor<B, 3> {
    let mut terms = terms.into_iter();
    let first = terms
        .next()
        .unwrap_or_else(|| unreachable!("a hidden layer has at least one matmul"));
    terms.fold(first + bias, |sum, t| sum + t)
}

/// The reference: LayerNorm and ReLU from Burn tensor operations.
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

/// Per row: sum the addends and the bias, normalize in place, keep what backward needs, apply
/// the ReLU.
fn fused_plain(terms: Vec<Vec<f32>>, shape: Shape, bias: Vec<f32>) -> (Tensor<Plain, 3>, Saved) {
    let (rows_per_group, width) = (shape[1], shape[2]);
    let scale = 1.0 / width as f32;
    let mut terms = terms.into_iter();
    let mut normed = terms
        .next()
        .unwrap_or_else(|| unreachable!("a hidden layer has at least one matmul"));
    let others: Vec<Vec<f32>> = terms.collect();
    let mut inv_std = Vec::with_capacity(normed.len() / width.max(1));
    let mut out = Vec::with_capacity(normed.len());
    for (r, row) in normed.chunks_exact_mut(width).enumerate() {
        let b = &bias[(r / rows_per_group) * width..][..width];
        row.iter_mut().zip(b).for_each(|(v, b)| *v += b);
        for other in &others {
            let o = &other[r * width..][..width];
            row.iter_mut().zip(o).for_each(|(v, o)| *v += o);
        }
        let mean = sum(row) * scale;
        row.iter_mut().for_each(|v| *v -= mean);
        let inv = 1.0 / (dot(row, row) * scale + LAYER_NORM_EPS).sqrt();
        row.iter_mut().for_each(|v| *v *= inv);
        out.extend(row.iter().map(|v| v.max(0.0)));
        inv_std.push(inv);
    }
    let saved = Saved {
        normed,
        inv_std,
        shape: shape.clone(),
    };
    (from_vec(out, shape), saved)
}

/// Σ over the rows of each group: `[a, b, width]` → `[a, 1, width]` (the bias gradient).
fn group_sums(grad: &[f32], shape: &Shape) -> Tensor<Plain, 3> {
    let (groups, rows, width) = (shape[0], shape[1], shape[2]);
    let mut sums = vec![0.0f32; groups * width];
    for (r, row) in grad.chunks_exact(width).enumerate() {
        let s = &mut sums[(r / rows) * width..][..width];
        s.iter_mut().zip(row).for_each(|(s, g)| *s += g);
    }
    from_vec(sums, Shape::new([groups, 1, width]))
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

/// The autodiff node of `N − 1` addends and the bias (the last parent).
#[derive(Debug)]
struct LayerNormReluBackward<const N: usize>;

impl<const N: usize> Backward<Plain, N> for LayerNormReluBackward<N> {
    type State = Saved;

    fn backward(self, ops: Ops<Saved, N>, grads: &mut Gradients, _: &mut Checkpointer) {
        let saved = ops.state;
        let grad = grads.consume::<Plain>(&ops.node);
        let grad = into_vec(Tensor::from_primitive(TensorPrimitive::Float(grad)));
        let grad = backward_rows(&saved, grad);
        let mut parents = Vec::from(ops.parents);
        let bias = parents.pop().flatten();
        if let Some(bias) = bias {
            let sums = group_sums(&grad, &saved.shape);
            grads.register::<Plain>(bias.id, sums.into_primitive().tensor());
        }
        // Every addend gets the same gradient: one array, shared.
        let grad = from_vec(grad, saved.shape.clone())
            .into_primitive()
            .tensor();
        for node in parents.into_iter().flatten() {
            grads.register::<Plain>(node.id, grad.clone());
        }
    }
}

fn fused_tracked(terms: Vec<Tensor<Tracked, 3>>, bias: Tensor<Tracked, 3>) -> Tensor<Tracked, 3> {
    match terms.len() {
        1 => fused_tracked_n::<2>(terms, bias),
        2 => fused_tracked_n::<3>(terms, bias),
        n => unreachable!("a critic hidden layer has one or two matmuls, not {n}"),
    }
}

/// `N − 1` addends and the bias through one autodiff node.
fn fused_tracked_n<const N: usize>(
    terms: Vec<Tensor<Tracked, 3>>,
    bias: Tensor<Tracked, 3>,
) -> Tensor<Tracked, 3> {
    let mut nodes = Vec::with_capacity(N);
    // Moved, not cloned: a uniquely held array is handed over without a copy.
    let mut plain = |t: Tensor<Tracked, 3>| {
        let t = t.into_primitive().tensor();
        nodes.push(t.node.clone());
        Tensor::<Plain, 3>::from_primitive(TensorPrimitive::Float(t.primitive))
    };
    let terms: Vec<Tensor<Plain, 3>> = terms.into_iter().map(&mut plain).collect();
    let bias = plain(bias);
    let shape = terms[0].shape();
    let terms = terms.into_iter().map(into_vec).collect();
    let (out, saved) = fused_plain(terms, shape, into_vec(bias));
    let out = out.into_primitive().tensor();
    let nodes: [_; N] = nodes
        .try_into()
        .unwrap_or_else(|_| unreachable!("N − 1 addends and the bias"));
    let prep = LayerNormReluBackward::<N>
        .prepare::<NoCheckpointing>(nodes)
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

    /// Forward on both backends, and the gradients of a weighted sum with respect to both
    /// addends and the bias, agree with the composed Burn operations.
    #[test]
    fn fused_matches_composed_forward_and_gradient() {
        let dev = Default::default();
        let bias_shape = [SHAPE[0], 1, SHAPE[2]];
        for (seed, scale) in [(0, 1.0), (1, 30.0), (2, 1e-3)] {
            let first = TensorData::new(random(seed, scale), SHAPE);
            let second = TensorData::new(random(seed + 20, scale), SHAPE);
            let bias = random(seed + 30, scale)[..SHAPE[0] * SHAPE[2]].to_vec();
            let bias = TensorData::new(bias, bias_shape);
            let weights = TensorData::new(random(seed + 10, 1.0), SHAPE);
            let plain = |d: &TensorData| Tensor::<Plain, 3>::from_data(d.clone(), &dev);
            let terms = vec![plain(&first), plain(&second)];
            let fused = values(layer_norm_relu_sum(terms.clone(), plain(&bias)));
            let reference = values(composed(sum_terms(terms, plain(&bias))));
            assert!(max_abs_diff(&fused, &reference) < 1e-5, "scale {scale}");
            assert!(fused.contains(&0.0) && fused.iter().any(|&v| v > 0.0));

            type Layer = fn(Vec<Tensor<Tracked, 3>>, Tensor<Tracked, 3>) -> Tensor<Tracked, 3>;
            let gradients = |f: Layer| {
                let tracked = |d: &TensorData| {
                    Tensor::<Tracked, 3>::from_data(d.clone(), &dev).require_grad()
                };
                let (a, b, c) = (tracked(&first), tracked(&second), tracked(&bias));
                let w = Tensor::<Tracked, 3>::from_data(weights.clone(), &dev);
                let y = f(vec![a.clone(), b.clone()], c.clone());
                let grads = (y.clone() * w).sum().backward();
                let g = |t: &Tensor<Tracked, 3>| values(t.grad(&grads).unwrap());
                (values(y), [g(&a), g(&b), g(&c)])
            };
            let (y_fused, g_fused) = gradients(layer_norm_relu_sum::<Tracked>);
            let (y_ref, g_ref) = gradients(|t, b| composed(sum_terms(t, b)));
            assert!(max_abs_diff(&y_fused, &y_ref) < 1e-5, "scale {scale}");
            for (which, (fused, reference)) in g_fused.iter().zip(&g_ref).enumerate() {
                // Gradients scale as 1/σ: compare relative to their size.
                let size = reference.iter().fold(0.0f32, |m, v| m.max(v.abs()));
                assert!(size > 0.0);
                let diff = max_abs_diff(fused, reference);
                assert!(
                    diff < 1e-4 * size,
                    "scale {scale}, input {which}: {diff} of {size}"
                );
            }
        }
    }

    /// One addend, and a bias that is a constant (no gradient): only the addend's gradient
    /// is built, and it matches the composed operations.
    #[test]
    fn fused_with_one_addend_and_a_constant_bias() {
        let dev = Default::default();
        let x = TensorData::new(random(5, 2.0), SHAPE);
        let bias = TensorData::new(random(6, 2.0)[..SHAPE[0] * SHAPE[2]].to_vec(), [2, 1, 13]);
        type Layer = fn(Vec<Tensor<Tracked, 3>>, Tensor<Tracked, 3>) -> Tensor<Tracked, 3>;
        let gradient = |f: Layer| {
            let a = Tensor::<Tracked, 3>::from_data(x.clone(), &dev).require_grad();
            let c = Tensor::<Tracked, 3>::from_data(bias.clone(), &dev);
            let grads = f(vec![a.clone()], c.clone()).sum().backward();
            assert!(c.grad(&grads).is_none());
            values(a.grad(&grads).unwrap())
        };
        let fused = gradient(layer_norm_relu_sum::<Tracked>);
        let reference = gradient(|t, b| composed(sum_terms(t, b)));
        let size = reference.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(size > 0.0 && max_abs_diff(&fused, &reference) < 1e-4 * size);
    }
}
