//! The fused Adam against Burn's: the same parameters after several steps, and Burn's saved
//! optimizer record continues in the fused one (old checkpoints resume unchanged).

use burn::nn::{Linear, LinearConfig};
use burn::optim::adaptor::OptimizerAdaptor;
use burn::optim::{Adam, AdamConfig, GradientsParams, Optimizer};
use burn::record::{FullPrecisionSettings, NamedMpkBytesRecorder, Recorder};
use burn::tensor::{Tensor, TensorData};
use pegrl::sac::Backend;
use pegrl::sac::adam::FusedAdam;

const EPS: f32 = 1e-8;
const LR: f64 = 3e-4;

fn model() -> Linear<Backend> {
    LinearConfig::new(6, 5).init(&Default::default())
}

/// One step on a loss whose gradient changes with the weights: the moments matter.
fn step<O: Optimizer<Linear<Backend>, Backend>>(
    m: Linear<Backend>,
    o: &mut O,
    k: usize,
) -> Linear<Backend> {
    let device = Default::default();
    let x: Vec<f32> = (0..24)
        .map(|i| ((i * 7 + k * 3) % 11) as f32 / 5.0 - 1.0)
        .collect();
    let x = Tensor::<Backend, 2>::from_data(TensorData::new(x, [4, 6]), &device);
    let y = m.forward(x);
    let loss = (y.clone() * y.clone() * y).sum();
    let grads = GradientsParams::from_grads(loss.backward(), &m);
    o.step(LR, m, grads)
}

fn weights(m: &Linear<Backend>) -> Vec<f32> {
    let mut w: Vec<f32> = m.weight.val().into_data().to_vec().unwrap();
    w.extend(
        m.bias
            .as_ref()
            .unwrap()
            .val()
            .into_data()
            .to_vec::<f32>()
            .unwrap(),
    );
    w
}

fn assert_close(a: &[f32], b: &[f32], what: &str) {
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= 1e-6 * (1.0 + x.abs()),
            "{what}: parameter {i}: {x} vs {y}"
        );
    }
}

#[test]
fn fused_adam_takes_burns_steps_and_resumes_from_its_record() {
    let mut burn_opt: OptimizerAdaptor<Adam, Linear<Backend>, Backend> =
        AdamConfig::new().with_epsilon(EPS).init();
    let mut fused_opt: OptimizerAdaptor<FusedAdam, Linear<Backend>, Backend> =
        FusedAdam::new(EPS).init();
    let mut a = model();
    // Read first: Burn initializes parameters lazily, and a clone of an uninitialized
    // parameter would draw its own values.
    let start = weights(&a);
    let mut b = a.clone();
    assert_eq!(weights(&b), start);
    for k in 0..5 {
        a = step(a, &mut burn_opt, k);
        b = step(b, &mut fused_opt, k);
        assert_close(&weights(&a), &weights(&b), &format!("step {k}"));
    }
    assert!(
        weights(&a)
            .iter()
            .zip(&start)
            .any(|(x, y)| (x - y).abs() > 1e-4),
        "the steps moved nothing"
    );

    // Burn's record, encoded as checkpoints are, loaded into the fused optimizer.
    let recorder = NamedMpkBytesRecorder::<FullPrecisionSettings>::new();
    let bytes = recorder.record(burn_opt.to_record(), ()).unwrap();
    let record = recorder.load(bytes, &Default::default()).unwrap();
    let mut resumed: OptimizerAdaptor<FusedAdam, Linear<Backend>, Backend> =
        FusedAdam::new(EPS).init().load_record(record);
    let mut c = a.clone();
    for k in 5..8 {
        a = step(a, &mut burn_opt, k);
        c = step(c, &mut resumed, k);
        assert_close(&weights(&a), &weights(&c), &format!("resumed step {k}"));
    }
}
