//! The patched burn-ndarray (vendor/burn-ndarray/PATCH.md) against plain definitions: matmul
//! on operands that are transposed, sliced, expanded or batched (now passed to GEMM as strided
//! views instead of copies) and written into an unzeroed output, reshape without a copy, and
//! the one-pass ReLU backward.

use burn::tensor::activation::relu;
use burn::tensor::{Tensor, TensorData};
use pegrl::sac::Backend;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

type Inner = burn::backend::NdArray<f32>;

fn random(rng: &mut StdRng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect()
}

/// Row-major `a [m, k]` × `b [k, n]` by the definition, in f64.
fn naive(a: &[f32], b: &[f32], m: usize, k: usize, n: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; m * n];
    for i in 0..m {
        for j in 0..n {
            let s: f64 = (0..k)
                .map(|p| a[i * k + p] as f64 * b[p * n + j] as f64)
                .sum();
            out[i * n + j] = s as f32;
        }
    }
    out
}

fn values<const D: usize>(t: Tensor<Inner, D>) -> Vec<f32> {
    t.into_data().to_vec::<f32>().unwrap()
}

fn assert_close(got: &[f32], want: &[f32]) {
    assert_eq!(got.len(), want.len());
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= 1e-5 * (1.0 + w.abs()),
            "element {i}: {g} vs {w}"
        );
    }
}

#[test]
fn matmul_of_transposed_and_sliced_operands_is_the_product() {
    let dev = Default::default();
    let mut rng = StdRng::seed_from_u64(3);
    let (m, k, n) = (7, 33, 12);
    let a = random(&mut rng, m * k);
    let b = random(&mut rng, k * n);
    let want = naive(&a, &b, m, k, n);
    let ta = Tensor::<Inner, 2>::from_data(TensorData::new(a.clone(), [m, k]), &dev);
    let tb = Tensor::<Inner, 2>::from_data(TensorData::new(b.clone(), [k, n]), &dev);
    assert_close(&values(ta.clone().matmul(tb.clone())), &want);
    // bᵀ stored as [n, k], transposed back: a strided operand.
    let bt = tb.clone().transpose().into_data().to_vec::<f32>().unwrap();
    let tbt = Tensor::<Inner, 2>::from_data(TensorData::new(bt, [n, k]), &dev).transpose();
    assert_close(&values(ta.clone().matmul(tbt)), &want);
    // A slice of a larger array (an offset view) as the left operand.
    let big = Tensor::<Inner, 2>::cat(vec![Tensor::zeros([3, k], &dev), ta.clone()], 0);
    assert_close(&values(big.slice(3..3 + m).matmul(tb)), &want);
}

#[test]
fn batched_and_expanded_matmul_is_the_product_per_batch() {
    let dev = Default::default();
    let mut rng = StdRng::seed_from_u64(4);
    let (m, k, n) = (5, 9, 6);
    let x = random(&mut rng, m * k);
    let w = random(&mut rng, 2 * k * n);
    let tx = Tensor::<Inner, 2>::from_data(TensorData::new(x.clone(), [m, k]), &dev);
    let tw = Tensor::<Inner, 3>::from_data(TensorData::new(w.clone(), [2, k, n]), &dev);
    // The critics' pattern: one input expanded over the critic axis (stride 0).
    let out = values(tx.unsqueeze::<3>().expand([2, m, k]).matmul(tw.clone()));
    for c in 0..2 {
        let want = naive(&x, &w[c * k * n..(c + 1) * k * n], m, k, n);
        assert_close(&out[c * m * n..(c + 1) * m * n], &want);
    }
    // Weights transposed per batch ([2, n, k] swapped to [2, k, n]).
    let wt = tw
        .clone()
        .swap_dims(1, 2)
        .into_data()
        .to_vec::<f32>()
        .unwrap();
    let twt = Tensor::<Inner, 3>::from_data(TensorData::new(wt, [2, n, k]), &dev).swap_dims(1, 2);
    let xx = random(&mut rng, 2 * m * k);
    let txx = Tensor::<Inner, 3>::from_data(TensorData::new(xx.clone(), [2, m, k]), &dev);
    let out = values(txx.matmul(twt));
    for c in 0..2 {
        let want = naive(
            &xx[c * m * k..(c + 1) * m * k],
            &w[c * k * n..(c + 1) * k * n],
            m,
            k,
            n,
        );
        assert_close(&out[c * m * n..(c + 1) * m * n], &want);
    }
}

/// The output is never zeroed before GEMM (PATCH.md 4): memory reused from a freed array of
/// NaNs must not leak into the product.
#[test]
fn matmul_writes_every_output_element() {
    let dev = Default::default();
    let mut rng = StdRng::seed_from_u64(7);
    for _ in 0..20 {
        // Freed arrays of the same size are what the allocator hands out next.
        drop(Tensor::<Inner, 2>::from_data(
            TensorData::new(vec![f32::NAN; 35], [5, 7]),
            &dev,
        ));
        let (a, b) = (random(&mut rng, 5 * 3), random(&mut rng, 3 * 7));
        let ta = Tensor::<Inner, 2>::from_data(TensorData::new(a.clone(), [5, 3]), &dev);
        let tb = Tensor::<Inner, 2>::from_data(TensorData::new(b.clone(), [3, 7]), &dev);
        assert_close(&values(ta.matmul(tb)), &naive(&a, &b, 5, 3, 7));
    }
}

#[test]
fn reshape_keeps_values_and_order() {
    let dev = Default::default();
    let t = Tensor::<Inner, 1>::from_data(
        TensorData::new((0..24).map(|i| i as f32).collect::<Vec<_>>(), [24]),
        &dev,
    );
    let r = t.clone().reshape([2, 3, 4]);
    assert_eq!(values(r.clone()), values(t.clone()));
    // A transposed (non-standard) array reshaped: its logical order, not its memory order.
    let tr = r.swap_dims(0, 2).reshape([24]);
    let mut want = Vec::new();
    for c in 0..4 {
        for b in 0..3 {
            for a in 0..2 {
                want.push((a * 12 + b * 4 + c) as f32);
            }
        }
    }
    assert_eq!(values(tr), want);
    // The source is not changed by an in-place op on the reshaped copy.
    let r2 = t.clone().reshape([4, 6]).add_scalar(1.0);
    assert_eq!(values(t)[5], 5.0);
    assert_eq!(values(r2)[5], 6.0);
}

#[test]
fn relu_gradient_is_the_upstream_gradient_where_the_input_is_positive() {
    let dev = Default::default();
    let mut rng = StdRng::seed_from_u64(5);
    let x = random(&mut rng, 40);
    let w = random(&mut rng, 40);
    let tx =
        Tensor::<Backend, 2>::from_data(TensorData::new(x.clone(), [4, 10]), &dev).require_grad();
    let tw = Tensor::<Backend, 2>::from_data(TensorData::new(w.clone(), [4, 10]), &dev);
    let grads = (relu(tx.clone()) * tw).sum().backward();
    let g = tx
        .grad(&grads)
        .unwrap()
        .into_data()
        .to_vec::<f32>()
        .unwrap();
    for i in 0..40 {
        let want = if x[i] > 0.0 { w[i] } else { 0.0 };
        assert_eq!(g[i], want, "element {i}: x = {}", x[i]);
    }
}
