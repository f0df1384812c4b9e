//! Agent-level properties of the SAC learner: targets, Polyak, critic learning, α direction.

use burn::module::{AutodiffModule, Module, ModuleMapper, Param};
use burn::tensor::{Tensor, TensorData};
use pegrl::sac::networks::TwinCritic;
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
    let mut agent =
        SacAgent::<Backend>::new(small_config(), 6, 2, 11, &Default::default()).unwrap();
    let b = random_batch(6, 2, 64, 5);
    let first = agent.update(&b).critic_loss;
    let mut last = first;
    for _ in 0..300 {
        last = agent.update(&b).critic_loss;
    }
    assert!(first.is_finite() && last.is_finite());
    assert!(last < 0.3 * first, "critic loss {first} -> {last}");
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
