//! Agent-level properties of the SAC learner: targets, Polyak, critic learning, α direction.

use burn::module::{AutodiffModule, Module, ModuleMapper, Param};
use burn::tensor::{Tensor, TensorData};
use pegrl::sac::networks::{Actor, TwinCritic};
use pegrl::sac::polyak::soft_update_inner;
use pegrl::sac::{Backend, Batch, ReplayBuffer, SacAgent, SacConfig, Transition};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

type Inner = burn::backend::NdArray<f32>;

pub fn small_config() -> SacConfig {
    SacConfig {
        actor_hidden: vec![16, 16],
        critic_hidden: vec![32, 24],
        batch_size: 64,
        buffer_size: 10_000,
        learning_starts: 50,
        ..SacConfig::default()
    }
}

pub fn random_batch(obs: usize, act: usize, n: usize, seed: u64) -> Batch {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut buf = ReplayBuffer::new(n, obs, act).unwrap();
    for _ in 0..n {
        let o: Vec<f32> = (0..obs).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let o2: Vec<f32> = (0..obs).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let a: Vec<f32> = (0..act).map(|_| rng.gen_range(-1.0..1.0)).collect();
        buf.push(Transition {
            obs: &o,
            action: &a,
            reward: rng.gen_range(-1.0..1.0),
            next_obs: &o2,
            terminated: rng.gen_bool(0.1),
            truncated: false,
        });
    }
    buf.sample(n, &mut rng)
}

fn q_values(critic: &TwinCritic<Inner>, obs: &[f32], act: &[f32], o: usize, a: usize) -> Vec<f32> {
    let n = obs.len() / o;
    let dev = Default::default();
    let x = Tensor::<Inner, 2>::from_data(TensorData::new(obs.to_vec(), [n, o]), &dev);
    let u = Tensor::<Inner, 2>::from_data(TensorData::new(act.to_vec(), [n, a]), &dev);
    critic.forward(x, u).into_data().to_vec::<f32>().unwrap()
}

#[test]
fn target_critics_equal_critics_at_step_zero() {
    let agent =
        SacAgent::<Backend>::new(SacConfig::default(), 24, 9, 7, &Default::default()).unwrap();
    let b = random_batch(24, 9, 32, 1);
    let online = q_values(&agent.critic().valid(), &b.obs, &b.actions, 24, 9);
    let target = q_values(agent.target_critic(), &b.obs, &b.actions, 24, 9);
    assert_eq!(online, target);
    // And they are not trivially constant.
    assert!(online.iter().any(|&q| (q - online[0]).abs() > 1e-6));
}

/// Adds a constant to every parameter (keeps ids, like an optimizer step).
struct AddConst(f32);
impl ModuleMapper<Inner> for AddConst {
    fn map_float<const D: usize>(&mut self, p: Param<Tensor<Inner, D>>) -> Param<Tensor<Inner, D>> {
        let c = self.0;
        p.map(|t| t.add_scalar(c))
    }
}

#[test]
fn polyak_tau_one_copies_tau_zero_keeps() {
    let agent = SacAgent::<Backend>::new(small_config(), 5, 2, 3, &Default::default()).unwrap();
    let online: TwinCritic<Inner> = agent.critic().valid();
    let shifted = online.clone().map(&mut AddConst(1.0));
    let b = random_batch(5, 2, 8, 2);
    let q_online = q_values(&online, &b.obs, &b.actions, 5, 2);
    let q_shifted = q_values(&shifted, &b.obs, &b.actions, 5, 2);
    assert_ne!(q_online, q_shifted);

    let (copied, missing) = soft_update_inner(shifted.clone(), &online, 1.0);
    assert_eq!(missing, 0);
    assert_eq!(q_values(&copied, &b.obs, &b.actions, 5, 2), q_online);

    let (kept, missing) = soft_update_inner(shifted.clone(), &online, 0.0);
    assert_eq!(missing, 0);
    assert_eq!(q_values(&kept, &b.obs, &b.actions, 5, 2), q_shifted);

    // τ = 0.25: every parameter moves a quarter of the way (the shift was exactly +1).
    let (mixed, _) = soft_update_inner(shifted.clone(), &online, 0.25);
    let half = online.clone().map(&mut AddConst(0.75));
    let qm = q_values(&mixed, &b.obs, &b.actions, 5, 2);
    let qh = q_values(&half, &b.obs, &b.actions, 5, 2);
    for (x, y) in qm.iter().zip(&qh) {
        assert!((x - y).abs() < 1e-4 + 1e-5 * y.abs(), "{x} vs {y}");
    }
}

#[test]
fn target_follows_online_with_tau_after_updates() {
    // With τ = 1 the targets equal the critics after every update.
    let cfg = SacConfig {
        tau: 1.0,
        ..small_config()
    };
    let mut agent = SacAgent::<Backend>::new(cfg, 5, 2, 3, &Default::default()).unwrap();
    let b = random_batch(5, 2, 64, 4);
    agent.update(&b);
    let q1 = q_values(&agent.critic().valid(), &b.obs, &b.actions, 5, 2);
    let q2 = q_values(agent.target_critic(), &b.obs, &b.actions, 5, 2);
    assert_eq!(q1, q2);
    // With the default τ they differ but stay close.
    let mut agent = SacAgent::<Backend>::new(small_config(), 5, 2, 3, &Default::default()).unwrap();
    for _ in 0..5 {
        agent.update(&b);
    }
    let q1 = q_values(&agent.critic().valid(), &b.obs, &b.actions, 5, 2);
    let q2 = q_values(agent.target_critic(), &b.obs, &b.actions, 5, 2);
    assert_ne!(q1, q2);
}

#[test]
fn critic_loss_falls_on_a_fixed_batch() {
    for critic_layer_norm in [false, true] {
        let config = SacConfig {
            critic_layer_norm,
            ..small_config()
        };
        let mut agent = SacAgent::<Backend>::new(config, 6, 2, 11, &Default::default()).unwrap();
        let b = random_batch(6, 2, 64, 5);
        let first = agent.update(&b).critic_loss;
        let mut last = first;
        for _ in 0..300 {
            last = agent.update(&b).critic_loss;
        }
        assert!(first.is_finite() && last.is_finite());
        assert!(
            last < 0.3 * first,
            "layer norm {critic_layer_norm}: critic loss {first} -> {last}"
        );
    }
}

/// The critic's LayerNorm is part of the model: it changes the Q-values, and fine-tuning with
/// a config that drops it is refused rather than silently changing the network.
#[test]
fn critic_layer_norm_is_part_of_the_model() {
    let with = SacConfig {
        critic_layer_norm: true,
        ..small_config()
    };
    let dev = Default::default();
    let plain = SacAgent::<Backend>::new(small_config(), 6, 2, 4, &dev).unwrap();
    let mut normed = SacAgent::<Backend>::new(with.clone(), 6, 2, 4, &dev).unwrap();
    let b = random_batch(6, 2, 16, 3);
    assert_ne!(
        q_values(&plain.critic().valid(), &b.obs, &b.actions, 6, 2),
        q_values(&normed.critic().valid(), &b.obs, &b.actions, 6, 2),
        "same weights, LayerNorm on and off, must give different Q-values"
    );
    assert!(normed.target_critic().layer_norm && normed.critic().layer_norm);
    let err = normed.set_learning_config(small_config()).unwrap_err();
    assert!(err.to_string().contains("critic_layer_norm"), "{err}");
    assert!(normed.set_learning_config(with).is_ok());
}

#[test]
fn entropy_coefficient_moves_toward_target() {
    let b = random_batch(4, 2, 64, 6);
    // Target entropy far above anything a 2-D squashed Gaussian reaches: α must rise.
    let cfg = SacConfig {
        target_entropy: Some(20.0),
        ..small_config()
    };
    let mut agent = SacAgent::<Backend>::new(cfg, 4, 2, 1, &Default::default()).unwrap();
    for _ in 0..20 {
        agent.update(&b);
    }
    assert!(agent.alpha() > 1.0, "alpha {}", agent.alpha());
    // Target far below: α must fall.
    let cfg = SacConfig {
        target_entropy: Some(-20.0),
        ..small_config()
    };
    let mut agent = SacAgent::<Backend>::new(cfg, 4, 2, 1, &Default::default()).unwrap();
    let mut stats = agent.update(&b);
    for _ in 0..19 {
        stats = agent.update(&b);
    }
    assert!(agent.alpha() < 1.0, "alpha {}", agent.alpha());
    assert!(stats.entropy > -20.0);
    // SB3's lr 3e-4 Adam moves log α by about lr per step.
    assert!(
        (agent.log_alpha() + 20.0 * 3e-4).abs() < 2e-3,
        "log alpha {}",
        agent.log_alpha()
    );
}

#[test]
fn actions_are_bounded_and_deterministic_mode_is_repeatable() {
    let mut agent = SacAgent::<Backend>::new(small_config(), 3, 2, 0, &Default::default()).unwrap();
    let obs = [0.5, -0.3, 2.0];
    let a = agent.act(&obs, true);
    assert_eq!(a, agent.act(&obs, true));
    let s1 = agent.act(&obs, false);
    let s2 = agent.act(&obs, false);
    assert_ne!(s1, s2);
    for x in a.iter().chain(&s1).chain(&s2) {
        assert!((-1.0..=1.0).contains(x));
    }
}

#[test]
fn same_seed_same_updates() {
    let b = random_batch(4, 2, 64, 8);
    let run = || {
        let mut agent =
            SacAgent::<Backend>::new(small_config(), 4, 2, 42, &Default::default()).unwrap();
        (0..3).map(|_| agent.update(&b)).collect::<Vec<_>>()
    };
    assert_eq!(run(), run());
}

/// `update_critic` fits the critics (loss falls, targets follow) and leaves the actor and the
/// entropy coefficient exactly as they were.
#[test]
fn critic_only_updates_leave_actor_and_alpha_untouched() {
    let mut agent = SacAgent::<Backend>::new(small_config(), 6, 2, 3, &Default::default()).unwrap();
    let b = random_batch(6, 2, 64, 9);
    let obs = [0.1, -0.2, 0.3, 0.0, 0.5, -0.5];
    let (action_before, log_alpha_before) = (agent.act(&obs, true), agent.log_alpha());
    let target_before = q_values(agent.target_critic(), &b.obs, &b.actions, 6, 2);
    let first = agent.update_critic(&b);
    let mut last = first;
    for _ in 0..200 {
        last = agent.update_critic(&b);
    }
    assert!(last.actor_loss.is_nan(), "no actor loss is computed");
    assert!(
        last.critic_loss < 0.3 * first.critic_loss,
        "{first:?} -> {last:?}"
    );
    assert_eq!(agent.act(&obs, true), action_before);
    assert_eq!(agent.log_alpha(), log_alpha_before);
    assert_ne!(
        q_values(agent.target_critic(), &b.obs, &b.actions, 6, 2),
        target_before
    );
    // A full update then moves the actor.
    agent.update(&b);
    assert_ne!(agent.act(&obs, true), action_before);
}

/// Sum and sum of squares of every float parameter of a module (a fingerprint of its weights).
struct Fingerprint(f64, f64);
impl<B: burn::tensor::backend::Backend> burn::module::ModuleVisitor<B> for Fingerprint {
    fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<B, D>>) {
        for v in p.val().into_data().to_vec::<f32>().unwrap() {
            self.0 += v as f64;
            self.1 += (v as f64) * (v as f64);
        }
    }
}

pub fn fingerprint<B: burn::tensor::backend::Backend, M: Module<B>>(m: &M) -> [f64; 2] {
    let mut f = Fingerprint(0.0, 0.0);
    m.visit(&mut f);
    [f.0, f.1]
}

/// Six updates from a fixed seed and batch (a quarter of it demonstrations): four full
/// steps, then two critic-only steps. Returns each step's critic, actor and entropy-coefficient
/// losses, α and entropy; the actor's, critics' and target critics' weight fingerprints; log α.
fn trajectory(cfg: SacConfig) -> (Vec<[f32; 5]>, [[f64; 2]; 3], f32) {
    let mut agent = SacAgent::<Backend>::new(cfg, 24, 9, 11, &Default::default()).unwrap();
    let mut batch = random_batch(24, 9, 64, 5);
    for (i, d) in batch.demo.iter_mut().enumerate() {
        *d = if i % 4 == 0 { 1.0 } else { 0.0 };
    }
    let mut seen = Vec::new();
    for k in 0..6 {
        let s = if k < 4 {
            agent.update(&batch)
        } else {
            agent.update_critic(&batch)
        };
        seen.push([
            s.critic_loss,
            s.actor_loss,
            s.entropy_coef_loss,
            s.alpha,
            s.entropy,
        ]);
    }
    let weights = [
        fingerprint(agent.actor()),
        fingerprint(agent.critic()),
        fingerprint(agent.target_critic()),
    ];
    println!(
        "stats {seen:?}\nweights {weights:?} log_alpha {}",
        agent.log_alpha()
    );
    (seen, weights, agent.log_alpha())
}

/// Each figure of a trajectory against its recording, to f32 tolerance (NaN where recorded NaN).
fn assert_follows(
    (seen, weights, log_alpha): (Vec<[f32; 5]>, [[f64; 2]; 3], f32),
    recorded: [[f32; 5]; 6],
    recorded_weights: [[f64; 2]; 3],
    recorded_log_alpha: f32,
) {
    for (k, (got, want)) in seen.iter().zip(&recorded).enumerate() {
        for (g, w) in got.iter().zip(want) {
            let same = (g.is_nan() && w.is_nan()) || (g - w).abs() <= 1e-4 * (1.0 + w.abs());
            assert!(same, "step {k}: {got:?} vs recorded {want:?}");
        }
    }
    for (got, want) in weights.iter().zip(&recorded_weights) {
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() <= 1e-4 * (1.0 + w.abs()), "{weights:?}");
        }
    }
    assert!(
        (log_alpha - recorded_log_alpha).abs() < 1e-7,
        "log α {log_alpha}"
    );
}

/// The SAC update with behaviour cloning on, then critic-only steps, without LayerNorm: losses
/// and weights must follow the recorded trajectory to f32 tolerance. Any restructuring or
/// speed-up of the update has to reproduce it (recorded from the update at commit 91163df;
/// critic-only steps then also reported an entropy from next-state log-probabilities, now NaN).
#[test]
fn update_reproduces_the_recorded_trajectory() {
    let cfg = SacConfig {
        bc_weight: 0.4,
        ..small_config()
    };
    let nan = f32::NAN;
    let recorded: [[f32; 5]; 6] = [
        [35.14306, -5.2172246, 0.0, 1.0, 5.7479944],
        [33.293472, -5.1475134, -0.0044046296, 0.99970007, 5.6820974],
        [30.765446, -5.0656166, -0.008753004, 0.9994002, 5.5892086],
        [34.45573, -5.091871, -0.013159175, 0.99910057, 5.6237717],
        // Critic-only steps report no actor, entropy-coefficient or entropy figures.
        [31.463383, nan, nan, 0.998801, nan],
        [33.304573, nan, nan, 0.998801, nan],
    ];
    let recorded_weights = [
        [-2.174509405187564, 16.939622172485283],
        [1.8111793432035483, 39.00301186111951],
        [2.243406076748215, 39.046634689151325],
    ];
    assert_follows(trajectory(cfg), recorded, recorded_weights, -0.0011997247);
}

/// The LayerNorm trajectory recorded at commit accbf7f (losses, weights, log α), checked.
fn assert_follows_layer_norm_recording(seen: (Vec<[f32; 5]>, [[f64; 2]; 3], f32)) {
    let nan = f32::NAN;
    let recorded: [[f32; 5]; 6] = [
        [33.660244, -4.42251, 0.0, 1.0, 5.7479944],
        [31.777643, -4.2683706, -0.004404656, 0.99970007, 5.682186],
        [29.061441, -4.2780657, -0.008753006, 0.9994002, 5.5892124],
        [32.60299, -4.31869, -0.013159075, 0.99910057, 5.6236587],
        [29.51202, nan, nan, 0.998801, nan],
        [30.79476, nan, nan, 0.998801, nan],
    ];
    let recorded_weights = [
        [-2.1667577001207974, 16.940014187327854],
        [2.0034002188476734, 39.06691472797165],
        [2.246969150881341, 39.047801317529284],
    ];
    assert_follows(seen, recorded, recorded_weights, -0.0011997246);
}

/// The same with LayerNorm in the critics, as shipped (recorded at commit accbf7f, before the
/// fused layer took the bias and the first layer's two matmuls in).
#[test]
fn layer_norm_update_reproduces_the_recorded_trajectory() {
    let cfg = SacConfig {
        bc_weight: 0.4,
        critic_layer_norm: true,
        ..small_config()
    };
    assert_follows_layer_norm_recording(trajectory(cfg));
}

fn averaging_config(tau: f32) -> SacConfig {
    SacConfig {
        policy_average_tau: tau,
        ..small_config()
    }
}

/// The averaged actor is `(1 − τ)·θ̄ + τ·θ` after each actor update, starts as the actor, and
/// critic-only steps leave it alone.
#[test]
fn averaged_actor_follows_the_actor_with_its_tau() {
    let tau = 0.25;
    let mut agent =
        SacAgent::<Backend>::new(averaging_config(tau), 5, 2, 3, &Default::default()).unwrap();
    let flat = |m: &Actor<Inner>| -> Vec<f32> {
        let mut v = Vec::new();
        m.visit(&mut Flatten(&mut v));
        v
    };
    let online = |a: &SacAgent<Backend>| flat(&a.actor().valid());
    let average = |a: &SacAgent<Backend>| flat(a.average_actor().unwrap());
    assert_eq!(average(&agent), online(&agent));
    let b = random_batch(5, 2, 64, 4);
    for _ in 0..3 {
        let before = average(&agent);
        agent.update(&b);
        let now = online(&agent);
        for ((avg, old), new) in average(&agent).iter().zip(&before).zip(&now) {
            let want = (1.0 - tau) * old + tau * new;
            assert!(
                (avg - want).abs() <= 1e-6 * (1.0 + want.abs()),
                "{avg} vs {want}"
            );
        }
        assert_ne!(average(&agent), now, "the average lags the actor");
    }
    let before = average(&agent);
    agent.update_critic(&b);
    assert_eq!(average(&agent), before);
}

/// With an average, the deterministic policy is the average's mean; exploration is the online
/// actor's; `act_online_mean` is the online actor's mean.
#[test]
fn deterministic_actions_come_from_the_average() {
    let mut plain = SacAgent::<Backend>::new(small_config(), 5, 2, 3, &Default::default()).unwrap();
    let mut averaged =
        SacAgent::<Backend>::new(averaging_config(0.01), 5, 2, 3, &Default::default()).unwrap();
    let b = random_batch(5, 2, 64, 4);
    for _ in 0..5 {
        plain.update(&b);
        averaged.update(&b);
    }
    let obs = [0.1, -0.4, 0.3, 0.9, -0.2];
    // Averaging changes no learning: the online actors are the same.
    assert_eq!(plain.act(&obs, true), averaged.act_online_mean(&obs));
    assert_ne!(averaged.act(&obs, true), averaged.act_online_mean(&obs));
    plain.reseed(5);
    averaged.reseed(5);
    assert_eq!(plain.act(&obs, false), averaged.act(&obs, false));
}

/// Averaging changes what is evaluated, never what is learned: the shipped update's recorded
/// trajectory still holds with it on.
#[test]
fn averaging_leaves_the_recorded_trajectory_unchanged() {
    let cfg = SacConfig {
        bc_weight: 0.4,
        critic_layer_norm: true,
        policy_average_tau: 0.005,
        ..small_config()
    };
    assert_follows_layer_norm_recording(trajectory(cfg));
}

/// A loaded agent that starts averaging (fine-tuning with `policy_average_tau` > 0) starts
/// the average at its policy; turning averaging off makes the average the actor.
#[test]
fn averaging_switched_on_starts_at_the_loaded_policy() {
    let mut agent = SacAgent::<Backend>::new(small_config(), 5, 2, 3, &Default::default()).unwrap();
    agent.update(&random_batch(5, 2, 64, 4));
    assert!(agent.average_actor().is_none());
    agent.set_learning_config(averaging_config(0.01)).unwrap();
    let obs = [0.3, 0.2, -0.1, 0.0, 0.5];
    assert_eq!(agent.act(&obs, true), agent.act_online_mean(&obs));
    agent.update(&random_batch(5, 2, 64, 5));
    let deterministic = agent.act(&obs, true);
    assert_ne!(
        deterministic,
        agent.act_online_mean(&obs),
        "the average lags"
    );
    // Switched off, the agent goes on from the policy it was evaluated by: the average.
    agent.set_learning_config(small_config()).unwrap();
    assert!(agent.average_actor().is_none());
    assert_eq!(agent.act(&obs, true), deterministic);
    assert_eq!(agent.act_online_mean(&obs), deterministic);
    let bad = SacConfig {
        policy_average_tau: 1.5,
        ..small_config()
    };
    let err = agent.set_learning_config(bad).unwrap_err().to_string();
    assert!(err.contains("policy_average_tau"), "{err}");
}

/// Every float parameter of a module, in visiting order.
struct Flatten<'a>(&'a mut Vec<f32>);

impl<B: burn::tensor::backend::Backend> burn::module::ModuleVisitor<B> for Flatten<'_> {
    fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<B, D>>) {
        self.0.extend(p.val().into_data().to_vec::<f32>().unwrap());
    }
}

/// Two learner threads split the twin critics' products between them; each product is the
/// same sgemm call on either thread, so the updates are bit for bit those of one thread.
#[test]
fn two_learner_threads_give_the_same_updates_bit_for_bit() {
    let cfg = SacConfig {
        bc_weight: 0.4,
        critic_layer_norm: true,
        critic_hidden: vec![64, 48], // blocks above the 32³ threshold that splits them
        ..small_config()
    };
    let one = trajectory(cfg.clone());
    let before = pegrl::sac::pool::helper_batches();
    let two = pegrl::sac::pool::with_learner_threads(2, || trajectory(cfg)).unwrap();
    assert!(
        pegrl::sac::pool::helper_batches() > before,
        "no product was split"
    );
    assert_eq!(format!("{one:?}"), format!("{two:?}"));
    for threads in [0, 3] {
        let err = pegrl::sac::pool::with_learner_threads(threads, || ()).unwrap_err();
        assert!(err.to_string().contains(&format!("got {threads}")), "{err}");
    }
}

/// The anchor term holds the online actor near its average: after the same updates from the
/// same seed, the anchored actor's mean actions are closer to the average's than without it.
/// Without an average to pull toward, the config is refused.
#[test]
fn the_anchor_keeps_the_actor_near_its_average() {
    let b = random_batch(5, 2, 64, 4);
    let distance = |anchor: f32| {
        let cfg = SacConfig {
            policy_average_tau: 1e-4,
            policy_anchor_weight: anchor,
            ..small_config()
        };
        let mut agent = SacAgent::<Backend>::new(cfg, 5, 2, 3, &Default::default()).unwrap();
        for _ in 0..200 {
            agent.update(&b);
        }
        (0..20)
            .map(|i| {
                let obs = &b.obs[i * 5..(i + 1) * 5];
                let (a, m) = (agent.act(obs, true), agent.act_online_mean(obs));
                a.iter().zip(&m).map(|(x, y)| (x - y).powi(2)).sum::<f32>()
            })
            .sum::<f32>()
    };
    let (free, anchored) = (distance(0.0), distance(5.0));
    assert!(anchored < 0.5 * free, "anchored {anchored} vs free {free}");
    let orphan = SacConfig {
        policy_anchor_weight: 1.0,
        ..small_config()
    };
    let err = orphan.validate().unwrap_err().to_string();
    assert!(err.contains("policy_anchor_weight = 1"), "{err}");
}

/// With `mean_action_targets` the critics' target is `r + γ·(1 − d)·min Q̄(s', tanh μ(s'))`:
/// the loss a critic step reports equals that target's loss computed by hand, and the step does
/// not depend on the sampling noise (two noise seeds, the same critics). SAC's target does.
#[test]
fn mean_action_targets_bootstrap_from_the_mean_without_entropy() {
    let (o, a, gamma) = (6, 2, 0.9);
    let b = random_batch(o, a, 64, 11);
    let critics_after_one_step = |mean_action_targets: bool, noise_seed: u64| {
        let cfg = SacConfig {
            gamma,
            mean_action_targets,
            ..small_config()
        };
        let mut agent = SacAgent::<Backend>::new(cfg, o, a, 5, &Default::default()).unwrap();
        agent.reseed(noise_seed);
        let dev = Default::default();
        let rows = |v: &[f32], cols: usize| {
            Tensor::<Inner, 2>::from_data(TensorData::new(v.to_vec(), [b.size, cols]), &dev)
        };
        let (next_mean, _) = agent.actor().valid().forward(rows(&b.next_obs, o));
        let next_q = agent
            .target_critic()
            .min_q(rows(&b.next_obs, o), next_mean.tanh());
        let next_q = next_q.into_data().to_vec::<f32>().unwrap();
        let q = q_values(&agent.critic().valid(), &b.obs, &b.actions, o, a);
        let expected: f32 = (0..b.size)
            .map(|i| {
                let y = b.rewards[i] + gamma * (1.0 - b.terminated[i]) * next_q[i];
                let (q1, q2) = (q[i], q[b.size + i]);
                0.5 * ((q1 - y).powi(2) + (q2 - y).powi(2)) / b.size as f32
            })
            .sum();
        let reported = agent.update_critic(&b).critic_loss;
        let after = q_values(&agent.critic().valid(), &b.obs, &b.actions, o, a);
        (expected, reported, after)
    };
    let (expected, reported, mean_seed_1) = critics_after_one_step(true, 1);
    assert!(
        (expected - reported).abs() <= 1e-4 * expected.abs().max(1.0),
        "hand-computed loss {expected}, reported {reported}"
    );
    assert_eq!(critics_after_one_step(true, 2).2, mean_seed_1);
    let (soft_expected, soft_reported, soft_seed_1) = critics_after_one_step(false, 1);
    assert!((soft_expected - soft_reported).abs() > 1e-4 * soft_expected.abs().max(1.0));
    assert_ne!(critics_after_one_step(false, 2).2, soft_seed_1);
}

/// `act_sampled` is the squashed Gaussian of the deterministic policy's actor, driven by the
/// caller's draws: zero draws give `tanh(mean)`, non-zero ones move the action, and the agent's
/// own stream is untouched (so the stall escape acting during training changes no learning).
#[test]
fn act_sampled_uses_the_callers_noise_and_leaves_the_agents_stream() {
    let new = || SacAgent::<Backend>::new(small_config(), 5, 2, 3, &Default::default()).unwrap();
    let obs = [0.3, -0.2, 0.1, 0.5, -0.4];
    let (mut a, mut b) = (new(), new());
    assert_eq!(a.act_sampled(&obs, &[0.0, 0.0]), a.act(&obs, true));
    let moved = a.act_sampled(&obs, &[1.5, -1.5]);
    assert_ne!(moved, a.act(&obs, true));
    assert!(moved.iter().all(|x| x.abs() <= 1.0), "{moved:?}");
    // a has drawn nothing from its stream: its next samples are b's.
    for _ in 0..3 {
        assert_eq!(a.act(&obs, false), b.act(&obs, false));
    }
}
