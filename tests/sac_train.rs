//! The training loop end to end on Pendulum: learning beats random, logs, checkpoints, resume,
//! fine-tuning from a checkpoint.

use pegrl::Environment;
use pegrl::classic::Pendulum;
use pegrl::config::TaskConfig;
use pegrl::sac::checkpoint::LoadOptions;
use pegrl::sac::checkpoint::read_meta;
use pegrl::sac::{Backend, ReplayBuffer, SacAgent, SacConfig};
use pegrl::sim::PegInHoleEnv;
use pegrl::study::eval::evaluate;
use pegrl::study::pendulum::pendulum_config;
use pegrl::study::train::{JudgingCells, TrainOptions, train, train_with_demonstrator};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::sac_agent::fingerprint;

fn tmp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("pegrl-train-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A short SAC run on Pendulum (RL Zoo config) clearly beats the random policy.
#[test]
fn pendulum_short_training_beats_random() {
    let mut env = Pendulum::new(10);
    let mut rng = StdRng::seed_from_u64(0);
    let mut random = |_: &[f32]| vec![rng.gen_range(-1.0f32..=1.0)];
    let random_report = evaluate(&mut env, &mut random, 10).unwrap();
    assert!(
        random_report.mean_return < -900.0,
        "random {}",
        random_report.mean_return
    );

    let mut opts = TrainOptions::new(4000, 1);
    opts.progress = false;
    opts.eval_every = 0;
    opts.eval_episodes = 10;
    let summary = train(&mut env, &pendulum_config(), &opts).unwrap();
    let ret = summary.final_eval.mean_return;
    eprintln!(
        "pendulum 4000 steps: {ret:.1} ± {:.1} (random {:.1})",
        summary.final_eval.std_return, random_report.mean_return
    );
    // Measured ≈ −180 at 3000 steps (seed 0); −450 leaves a wide margin yet is far above random.
    assert!(ret > -450.0, "trained mean return {ret}");
}

fn tiny() -> SacConfig {
    SacConfig {
        actor_hidden: vec![8],
        critic_hidden: vec![8, 8],
        batch_size: 32,
        learning_starts: 100,
        ..SacConfig::default()
    }
}

#[test]
fn log_checkpoint_resume_and_init() {
    let dir = tmp_dir("loop");
    let out = dir.join("run.mpk");
    let mut env = Pendulum::new(3);
    let mut opts = TrainOptions::new(600, 3);
    opts.progress = false;
    opts.out = Some(out.clone());
    opts.eval_every = 400;
    opts.eval_episodes = 2;
    opts.checkpoint_every = 300;
    opts.env_name = "pendulum".into();
    let s = train(&mut env, &tiny(), &opts).unwrap();
    assert_eq!(s.steps, 600);
    assert_eq!(s.episodes, 3);
    assert_eq!(s.evaluations.len(), 1);
    assert_eq!(read_meta(&out).unwrap().env_steps, 600);
    let csv = std::fs::read_to_string(dir.join("run.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert!(lines[0].starts_with("kind,step,episode"));
    assert_eq!(
        lines.iter().filter(|l| l.starts_with("episode,")).count(),
        3
    );
    assert_eq!(lines.iter().filter(|l| l.starts_with("eval,")).count(), 2);
    let cols = lines[0].split(',').count();
    assert!(lines.iter().all(|l| l.split(',').count() == cols));
    let buffer_of = |p: &std::path::Path| {
        ReplayBuffer::from_bytes(&std::fs::read(p.with_extension("buffer")).unwrap()).unwrap()
    };
    assert_eq!(buffer_of(&out).len(), 600);

    // Resume to 1000 steps: same checkpoint, appended log, step count continues.
    opts.steps = 1000;
    opts.resume = true;
    let s = train(&mut env, &tiny(), &opts).unwrap();
    assert_eq!(s.run_steps, 400);
    assert_eq!(read_meta(&out).unwrap().env_steps, 1000);
    let csv = std::fs::read_to_string(dir.join("run.csv")).unwrap();
    assert_eq!(csv.lines().filter(|l| l.starts_with("kind,")).count(), 1);
    assert_eq!(csv.lines().filter(|l| l.starts_with("episode,")).count(), 5);
    // The replay buffer was reloaded, not refilled: it holds both runs' transitions.
    assert_eq!(buffer_of(&out).len(), 1000);

    // Fine-tune from it into a new file; refusing to overwrite the input.
    let mut ft = TrainOptions::new(400, 4);
    ft.progress = false;
    ft.eval_episodes = 2;
    ft.init = Some(out.clone());
    ft.out = Some(out.clone());
    assert!(train(&mut env, &tiny(), &ft).is_err());
    let out2 = dir.join("ft.mpk");
    ft.out = Some(out2.clone());
    let s = train(&mut env, &tiny(), &ft).unwrap();
    assert_eq!(s.steps, 400);
    assert_eq!(read_meta(&out2).unwrap().env_steps, 400);
    assert_eq!(read_meta(&out).unwrap().env_steps, 1000);

    // Fine-tuning that starts with critic-only steps runs through them (their actor and
    // entropy-coefficient losses are NaN by design, not a divergence) and leaves the actor
    // as it was loaded while the critics learn.
    let out3 = dir.join("critic_only.mpk");
    ft.out = Some(out3.clone());
    ft.critic_only_until = 400;
    let s = train(&mut env, &tiny(), &ft).unwrap();
    assert_eq!(s.steps, 400);
    let (mut before, mut after) = (load_pendulum_agent(&out), load_pendulum_agent(&out3));
    let obs = [0.3f32, -0.8, 0.5];
    assert_eq!(before.act(&obs, true), after.act(&obs, true));
    assert_eq!(before.log_alpha(), after.log_alpha());
    let q = |a: &SacAgent<Backend>| fingerprint(a.critic());
    assert_ne!(q(&before), q(&after), "the critics learned");
    ft.critic_only_until = 0;

    // A checkpoint for another observation size is refused with a clear error.
    struct Wide(Pendulum);
    impl Environment for Wide {
        fn observation_size(&self) -> usize {
            4
        }
        fn action_size(&self) -> usize {
            1
        }
        fn reset(&mut self, rng: &mut StdRng) -> pegrl::Result<Vec<f32>> {
            self.0.reset(rng).map(|mut o| {
                o.push(0.0);
                o
            })
        }
        fn eval_starts(&self) -> usize {
            self.0.eval_starts()
        }
        fn reset_eval(&mut self, i: usize) -> pegrl::Result<Vec<f32>> {
            self.0.reset_eval(i).map(|mut o| {
                o.push(0.0);
                o
            })
        }
        fn step(&mut self, a: &[f32]) -> pegrl::Step {
            let mut s = self.0.step(a);
            s.observation.push(0.0);
            s
        }
    }
    ft.out = Some(dir.join("wide.mpk"));
    let err = train(&mut Wide(Pendulum::new(3)), &tiny(), &ft).unwrap_err();
    assert!(matches!(err, pegrl::Error::Checkpoint { .. }), "{err}");
}

/// A Pendulum agent saved at `path`.
fn load_pendulum_agent(path: &std::path::Path) -> SacAgent<Backend> {
    let opts = LoadOptions {
        expect_observation_size: Some(3),
        expect_action_size: Some(1),
        keep_optimizer: false,
        seed: 0,
    };
    SacAgent::<Backend>::load(path, &Default::default(), &opts)
        .unwrap()
        .0
}

/// With an actor warm-up after the critic-only phase, the fine-tuned actor's updates take a
/// rising share of its learning rate: it learns, but moves a small part of what it moves at
/// the full rate over the same updates.
#[test]
fn an_actor_warm_up_moves_the_fine_tuned_actor_a_fraction_of_the_full_rate() {
    let dir = tmp_dir("actor-warmup");
    let options = |steps: u64, seed: u64, out: std::path::PathBuf| {
        let mut opts = TrainOptions::new(steps, seed);
        opts.progress = false;
        opts.eval_every = 0;
        opts.eval_episodes = 2;
        opts.out = Some(out);
        opts
    };
    let base = dir.join("base.mpk");
    train(
        &mut Pendulum::new(4),
        &tiny(),
        &options(600, 3, base.clone()),
    )
    .unwrap();
    let states = [[0.3f32, -0.8, 0.5], [-1.0, 0.0, 2.0], [0.7, 0.7, -3.0]];
    let moved = |warmup: u64| {
        let out = dir.join(format!("warmup-{warmup}.mpk"));
        let mut ft = options(600, 4, out.clone());
        ft.init = Some(base.clone());
        ft.critic_only_until = 300;
        ft.actor_warmup = warmup;
        train(&mut Pendulum::new(4), &tiny(), &ft).unwrap();
        let (mut before, mut after) = (load_pendulum_agent(&base), load_pendulum_agent(&out));
        let change = |o: &[f32; 3]| (before.act(o, true)[0] - after.act(o, true)[0]).abs();
        states.iter().map(change).sum::<f32>()
    };
    // 300 actor updates of a 30k-step warm-up take 0.5 % of the learning rate on average.
    let (full, warm) = (moved(0), moved(30_000));
    eprintln!("mean action change: full rate {full:.5}, warm-up {warm:.5}");
    assert!(warm > 0.0, "the warmed-up actor learned nothing");
    assert!(warm < 0.1 * full, "full rate {full}, warm-up {warm}");
}

#[test]
fn bad_options_are_errors() {
    let mut env = Pendulum::new(3);
    let mut opts = TrainOptions::new(10, 0);
    opts.progress = false;
    opts.eval_episodes = 5;
    assert!(train(&mut env, &tiny(), &opts).is_err());
    opts.eval_episodes = 1;
    opts.resume = true;
    assert!(train(&mut env, &tiny(), &opts).is_err());
}

/// Demonstrations go first, count as steps, are logged as `demo` rows, and are taken by a run
/// from scratch and by a fine-tuning run, not when resuming.
#[test]
fn demonstrations_fill_the_buffer_except_on_resume() {
    let dir = tmp_dir("demo");
    let out = dir.join("demo.mpk");
    let mut env = Pendulum::new(5);
    let calls = std::cell::Cell::new(0usize);
    let mut demo = |obs: &[f32]| {
        calls.set(calls.get() + 1);
        // Push along the angular velocity: pumps energy, unlike a random policy.
        vec![obs[2].signum()]
    };
    let mut opts = TrainOptions::new(600, 2);
    opts.progress = false;
    opts.out = Some(out.clone());
    opts.eval_episodes = 1;
    opts.demo_episodes = 2;
    opts.demo_noise = 0.1;
    let mut run = |opts: &TrainOptions| {
        train_with_demonstrator(&mut env, &tiny(), opts, Some(&mut demo), Default::default())
            .unwrap()
    };
    let s = run(&opts);
    assert_eq!(calls.get(), 400, "two Pendulum episodes of 200 steps");
    assert_eq!((s.steps, s.episodes), (600, 3));
    let csv = std::fs::read_to_string(dir.join("demo.csv")).unwrap();
    let demo_rows: Vec<&str> = csv.lines().filter(|l| l.starts_with("demo,")).collect();
    assert_eq!(demo_rows.len(), 2);
    assert!(demo_rows[1].starts_with("demo,400,2,"), "{}", demo_rows[1]);
    assert_eq!(csv.lines().filter(|l| l.starts_with("episode,")).count(), 1);

    opts.steps = 800;
    opts.resume = true;
    run(&opts);
    assert_eq!(calls.get(), 400, "a resumed run takes no demonstrations");

    opts.resume = false;
    opts.init = Some(out.clone());
    opts.out = Some(dir.join("tuned.mpk"));
    opts.steps = 500;
    let s = run(&opts);
    assert_eq!(
        calls.get(),
        800,
        "a fine-tuning run takes its own demonstrations"
    );
    assert_eq!(s.steps, 500);
    let csv = std::fs::read_to_string(dir.join("tuned.csv")).unwrap();
    assert_eq!(csv.lines().filter(|l| l.starts_with("demo,")).count(), 2);
}

/// A run from scratch stopped inside its random warm-up finishes the warm-up when resumed:
/// no update happens before `learning_starts`, however the run was split.
#[test]
fn resume_inside_the_warm_up_keeps_acting_at_random() {
    let dir = tmp_dir("warmup");
    let out = dir.join("warm.mpk");
    let mut env = Pendulum::new(6);
    let config = SacConfig {
        learning_starts: 300,
        ..tiny()
    };
    let mut opts = TrainOptions::new(200, 8);
    opts.progress = false;
    opts.out = Some(out.clone());
    opts.eval_episodes = 1;
    train(&mut env, &config, &opts).unwrap();
    assert_eq!(read_meta(&out).unwrap().random_until, Some(300));
    let fresh = SacAgent::<Backend>::new(config.clone(), 3, 1, 8, &Default::default()).unwrap();
    let actor_of = |path: &std::path::Path| {
        let opts = LoadOptions {
            keep_optimizer: false,
            ..Default::default()
        };
        let (agent, _) = SacAgent::<Backend>::load(path, &Default::default(), &opts).unwrap();
        fingerprint(agent.actor())
    };
    opts.resume = true;
    opts.steps = 300;
    train(&mut env, &config, &opts).unwrap();
    assert_eq!(
        actor_of(&out),
        fingerprint(fresh.actor()),
        "no update up to step 300"
    );
    opts.steps = 400;
    train(&mut env, &config, &opts).unwrap();
    assert_ne!(
        actor_of(&out),
        fingerprint(fresh.actor()),
        "it learns after"
    );
    assert_eq!(read_meta(&out).unwrap().random_until, Some(300));
}

/// A stop signal that arrives during a periodic evaluation ends it before its next episode:
/// the run writes its set at once instead of playing the remaining episodes.
#[test]
fn a_stop_during_evaluation_abandons_it() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicUsize, Ordering};
    struct SignalOnEval {
        inner: Pendulum,
        stop: Arc<AtomicUsize>,
        eval_resets: usize,
    }
    impl Environment for SignalOnEval {
        fn observation_size(&self) -> usize {
            3
        }
        fn action_size(&self) -> usize {
            1
        }
        fn reset(&mut self, rng: &mut StdRng) -> pegrl::Result<Vec<f32>> {
            self.inner.reset(rng)
        }
        fn eval_starts(&self) -> usize {
            self.inner.eval_starts()
        }
        fn reset_eval(&mut self, i: usize) -> pegrl::Result<Vec<f32>> {
            self.eval_resets += 1;
            self.stop.store(15, Ordering::SeqCst);
            self.inner.reset_eval(i)
        }
        fn step(&mut self, a: &[f32]) -> pegrl::Step {
            self.inner.step(a)
        }
    }
    let dir = tmp_dir("stop-eval");
    let out = dir.join("run.mpk");
    let stop = Arc::new(AtomicUsize::new(0));
    let mut env = SignalOnEval {
        inner: Pendulum::new(5),
        stop: stop.clone(),
        eval_resets: 0,
    };
    let mut opts = TrainOptions::new(1000, 2);
    opts.progress = false;
    opts.out = Some(out.clone());
    opts.eval_every = 300;
    opts.eval_episodes = 5;
    opts.stop = Some(stop);
    let err = train(&mut env, &tiny(), &opts).unwrap_err();
    assert!(
        matches!(err, pegrl::Error::Interrupted { step: 400, .. }),
        "{err}"
    );
    assert_eq!(env.eval_resets, 1, "one episode started, then abandoned");
    assert_eq!(read_meta(&out).unwrap().env_steps, 400);
    let csv = std::fs::read_to_string(dir.join("run.csv")).unwrap();
    assert!(!csv.lines().any(|l| l.starts_with("eval,")), "{csv}");
}

/// With `keep_best` every periodic evaluation is followed by a validation on fixed
/// training-distribution starts, and the agent that validated best is kept apart.
#[test]
fn keep_best_validates_apart_from_the_test_starts_and_keeps_the_best() {
    let dir = tmp_dir("best");
    let out = dir.join("run.mpk");
    let mut env = Pendulum::new(3);
    let mut opts = TrainOptions::new(600, 5);
    opts.progress = false;
    opts.out = Some(out.clone());
    opts.eval_every = 200;
    opts.eval_episodes = 2;
    opts.keep_best = true;
    train(&mut env, &tiny(), &opts).unwrap();
    let csv = std::fs::read_to_string(dir.join("run.csv")).unwrap();
    let valid: Vec<&str> = csv.lines().filter(|l| l.starts_with("valid,")).collect();
    let evals = csv.lines().filter(|l| l.starts_with("eval,")).count();
    assert_eq!(valid.len(), evals, "one validation per evaluation");
    let best = pegrl::study::train::best_path(&out);
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.with_extension("best.json")).unwrap())
            .unwrap();
    let step = record["step"].as_u64().unwrap();
    assert_eq!(read_meta(&best).unwrap().env_steps, step);
    // Pendulum episodes never succeed and always last 200 steps: every validation ties, and
    // a tie keeps the earlier agent.
    assert_eq!(step, 200);
    assert!(valid[0].starts_with("valid,200,"));
    // The pick records its validation's mean peak contact force (none on the pendulum).
    assert_eq!(record["mean_peak_force"].as_f64(), Some(0.0), "{record}");
    // The kept candidates are the pick alone (every later agent ties and is dominated), and
    // the best agent is its bytes.
    let candidates = out.with_extension("candidates");
    let kept: Vec<String> = std::fs::read_dir(&candidates)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(kept, vec!["200.mpk".to_string()]);
    assert_eq!(
        std::fs::read(candidates.join("200.mpk")).unwrap(),
        std::fs::read(&best).unwrap()
    );
    assert_eq!(record["front"]["members"].as_array().unwrap().len(), 1);

    // A run resumed from a record written before fronts were kept (its pick only, no
    // candidates folder) goes on from that pick.
    let old = serde_json::json!({"step": 200, "success_pct": 0.0, "mean_steps": 200.0});
    std::fs::write(out.with_extension("best.json"), old.to_string()).unwrap();
    std::fs::remove_dir_all(&candidates).unwrap();
    let picked = std::fs::read(&best).unwrap();
    opts.steps = 800;
    opts.resume = true;
    opts.pick_gentlest_within = 2.0;
    opts.accept_changes = true; // a changed pick is refused without it
    train(&mut env, &tiny(), &opts).unwrap();
    assert_eq!(std::fs::read(candidates.join("200.mpk")).unwrap(), picked);
    assert_eq!(std::fs::read(&best).unwrap(), picked);
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.with_extension("best.json")).unwrap())
            .unwrap();
    assert_eq!(record["step"].as_u64(), Some(200));
    assert!(record["front"].is_object(), "{record}");
    // The resumed run's front picks by the tolerance it was resumed with.
    assert_eq!(record["front"]["gentlest_within"].as_f64(), Some(2.0));
    assert_eq!(
        read_meta(&best).unwrap().env_steps,
        record["step"].as_u64().unwrap()
    );

    // Validation starts are not the test starts.
    let mut agent_policy = |o: &[f32]| vec![-o[2].clamp(-1.0, 1.0)];
    let test = evaluate(&mut env, &mut agent_policy, 2).unwrap();
    let val = pegrl::study::eval::validate(&mut env, &mut agent_policy, 2, 7).unwrap();
    assert_ne!(test.returns, val.returns);
}

/// `validation_episodes` sets the validation's size apart from the evaluation's: the logged
/// validation of the kept agent is its return on that many validation starts.
#[test]
fn validation_runs_its_own_number_of_starts() {
    let dir = tmp_dir("validation-episodes");
    let out = dir.join("run.mpk");
    let mut env = Pendulum::new(3);
    let mut opts = TrainOptions::new(400, 5);
    opts.progress = false;
    opts.out = Some(out.clone());
    opts.eval_every = 200;
    opts.eval_episodes = 2;
    opts.validation_episodes = Some(5);
    opts.keep_best = true;
    train(&mut env, &tiny(), &opts).unwrap();
    let csv = std::fs::read_to_string(dir.join("run.csv")).unwrap();
    let logged = csv.lines().find(|l| l.starts_with("valid,200,")).unwrap();
    let logged_return = logged.rsplit(',').next().unwrap().to_string();
    // Pendulum never succeeds: every validation ties and the agent of step 200 is kept.
    let best = pegrl::study::train::best_path(&out);
    let (mut agent, _) =
        SacAgent::<Backend>::load(&best, &Default::default(), &LoadOptions::default()).unwrap();
    let mut policy = |o: &[f32]| agent.act(o, true);
    let seed = pegrl::study::train::VALIDATION_SEED;
    let mut mean_return = |episodes| {
        let r = pegrl::study::eval::validate(&mut env, &mut policy, episodes, seed).unwrap();
        format!("{:.4}", r.mean_return)
    };
    assert_eq!(mean_return(5), logged_return, "{logged}");
    assert_ne!(mean_return(2), logged_return, "{logged}");

    // Validation leaves the training alone: with two starts the run ends on the same weights.
    let other = dir.join("other.mpk");
    opts.out = Some(other.clone());
    opts.validation_episodes = Some(2);
    train(&mut env, &tiny(), &opts).unwrap();
    let weights = |path: &std::path::Path| {
        let (a, _) =
            SacAgent::<Backend>::load(path, &Default::default(), &LoadOptions::default()).unwrap();
        (fingerprint(a.actor()), fingerprint(a.critic()))
    };
    assert_eq!(weights(&out), weights(&other));
}

/// The evaluations with the stall escape leave the training alone: the escape draws from its
/// own noise stream, so a peg-in-hole run ends on the same weights. A run that trains in the
/// cell it is judged in logs them as "eval_cell_escape" rows.
#[test]
fn evaluating_with_the_stall_escape_changes_no_learning() {
    let dir = tmp_dir("eval-escape");
    let task = TaskConfig::load(&TaskConfig::default_path()).unwrap();
    let run = |name: &str, escape: bool| {
        let mut env = PegInHoleEnv::by_name("ur5e", task.clone()).unwrap();
        let mut opts = TrainOptions::new(300, 5);
        opts.progress = false;
        opts.out = Some(dir.join(format!("{name}.mpk")));
        opts.eval_every = 150;
        opts.eval_episodes = 2;
        opts.demo_episodes = 0;
        opts.eval_escape = escape.then(|| task.observation.clone());
        train(&mut env, &tiny(), &opts).unwrap();
        let csv = std::fs::read_to_string(dir.join(format!("{name}.csv"))).unwrap();
        let (a, _) = SacAgent::<Backend>::load(
            &dir.join(format!("{name}.mpk")),
            &Default::default(),
            &LoadOptions::default(),
        )
        .unwrap();
        (csv, fingerprint(a.actor()), fingerprint(a.critic()))
    };
    let (plain_csv, plain_actor, plain_critic) = run("plain", false);
    let (escaped_csv, escaped_actor, escaped_critic) = run("escaped", true);
    assert!(!plain_csv.contains("escape,"), "{plain_csv}");
    assert!(escaped_csv.contains("\neval_cell_escape,"), "{escaped_csv}");
    assert!(!escaped_csv.contains("\neval_escape,"), "{escaped_csv}");
    assert_eq!((plain_actor, plain_critic), (escaped_actor, escaped_critic));
}

/// `n_step` reaches the learner: on one seed, three-step targets give other critic losses than
/// one-step ones, and they learn Pendulum (RL Zoo config) as the one-step targets do.
#[test]
fn n_step_targets_change_the_updates_and_learn_pendulum() {
    let dir = tmp_dir("nstep");
    let critic_losses = |n_step: usize| -> Vec<String> {
        let log = dir.join(format!("n{n_step}.csv"));
        let mut opts = TrainOptions::new(600, 4);
        opts.progress = false;
        opts.eval_every = 0;
        opts.eval_episodes = 1;
        opts.log = Some(log.clone());
        let cfg = SacConfig { n_step, ..tiny() };
        train(&mut Pendulum::new(4), &cfg, &opts).unwrap();
        let text = std::fs::read_to_string(&log).unwrap();
        let rows = text.lines().filter(|l| l.starts_with("episode,"));
        rows.map(|l| l.split(',').nth(7).unwrap().to_string())
            .collect()
    };
    let (one, three) = (critic_losses(1), critic_losses(3));
    assert_eq!(one.len(), 3);
    assert_eq!(one, critic_losses(1), "a seed reproduces its run");
    assert_ne!(one, three);

    let mut env = Pendulum::new(10);
    let mut opts = TrainOptions::new(4000, 1);
    opts.progress = false;
    opts.eval_every = 0;
    opts.eval_episodes = 10;
    let cfg = SacConfig {
        n_step: 3,
        ..pendulum_config()
    };
    let ret = train(&mut env, &cfg, &opts).unwrap().final_eval.mean_return;
    eprintln!("pendulum 4000 steps, 3-step targets: {ret:.1}");
    // The one-step bound of `pendulum_short_training_beats_random` (random: below −900).
    assert!(ret > -450.0, "trained mean return {ret}");
}

/// A run resumed in the middle of an episode starts another one: the stopped run's last
/// transition is marked as its episode's end in the replay, so no n-step row joins the two.
#[test]
fn a_resume_mid_episode_cuts_the_stopped_episode_in_the_replay() {
    let dir = tmp_dir("cut");
    let out = dir.join("run.mpk");
    let replay =
        || ReplayBuffer::from_bytes(&std::fs::read(out.with_extension("buffer")).unwrap()).unwrap();
    let mut opts = TrainOptions::new(350, 5);
    opts.progress = false;
    opts.out = Some(out.clone());
    opts.eval_every = 0;
    opts.eval_episodes = 1;
    opts.env_name = "pendulum".into();
    let cfg = SacConfig {
        n_step: 3,
        ..tiny()
    };
    train(&mut Pendulum::new(5), &cfg, &opts).unwrap();
    // Pendulum's episodes are cut at 200 steps; the run stopped 150 steps into its second.
    let before = replay();
    assert_eq!(before.len(), 350);
    assert!(before.truncated_at(199) && !before.truncated_at(349));
    opts.steps = 450;
    opts.resume = true;
    train(&mut Pendulum::new(5), &cfg, &opts).unwrap();
    let after = replay();
    assert_eq!(after.len(), 450);
    assert!(after.truncated_at(199) && after.truncated_at(349));
    assert!(!after.truncated_at(348) && !after.truncated_at(350) && !after.truncated_at(449));
}

/// Episodes of three steps whose outcome cycles: an insertion at 5 N, one at 20 N, a timeout.
/// Each reward is `10 · episode + step`, so a stored transition names where it came from.
struct CyclingOutcomes {
    episode: u32,
    t: u32,
    /// The price of contact force charged on every step (within the reward).
    price: f32,
}

impl CyclingOutcomes {
    fn new(price: f32) -> Self {
        Self {
            episode: 0,
            t: 0,
            price,
        }
    }

    /// A quiet run of `steps` on this environment into `out`: no evaluations, no demonstrations.
    fn options(steps: u64, out: &std::path::Path) -> TrainOptions {
        let mut opts = TrainOptions::new(steps, 4);
        opts.progress = false;
        opts.out = Some(out.to_path_buf());
        opts.eval_every = 0;
        opts.eval_episodes = 1;
        opts.demo_episodes = 0;
        opts
    }

    fn begin(&mut self, episode: u32) -> Vec<f32> {
        (self.episode, self.t) = (episode, 0);
        vec![episode as f32, 0.0]
    }
}

impl Environment for CyclingOutcomes {
    fn observation_size(&self) -> usize {
        2
    }
    fn action_size(&self) -> usize {
        1
    }
    fn reset(&mut self, _: &mut StdRng) -> pegrl::Result<Vec<f32>> {
        let next = self.episode + 1;
        Ok(self.begin(next))
    }
    fn eval_starts(&self) -> usize {
        1
    }
    fn reset_eval(&mut self, _: usize) -> pegrl::Result<Vec<f32>> {
        Ok(self.begin(1000))
    }
    fn step(&mut self, _: &[f32]) -> pegrl::Step {
        self.t += 1;
        let last = self.t == 3;
        let kind = self.episode % 3;
        let outcome = match kind {
            0 | 1 => pegrl::Outcome::Success,
            _ => pegrl::Outcome::Timeout,
        };
        pegrl::Step {
            observation: vec![self.episode as f32, self.t as f32],
            reward: (10 * self.episode + self.t) as f32 - self.price,
            terminated: last && kind < 2,
            truncated: last && kind == 2,
            outcome: last.then_some(outcome),
            peak_force: if kind == 1 { 20.0 } else { 5.0 },
            force_cost: -self.price,
        }
    }
}

/// Self-imitation: each insertion at or under `clone_successes_below` joins the cloning store
/// whole, in order and with its terminal flag; harder ones and failures do not, and without
/// the option nothing does.
#[test]
fn gentle_successes_join_the_cloning_store() {
    let dir = tmp_dir("clone-successes");
    let run = |name: &str, bound: Option<f32>| {
        let out = dir.join(format!("{name}.mpk"));
        let opts = CyclingOutcomes::options(150, &out);
        let config = SacConfig {
            bc_weight: 0.4,
            clone_successes_below: bound,
            ..tiny()
        };
        train(&mut CyclingOutcomes::new(0.0), &config, &opts).unwrap();
        let demos = out.with_extension("demos");
        demos
            .is_file()
            .then(|| ReplayBuffer::from_bytes(&std::fs::read(demos).unwrap()).unwrap())
    };
    assert!(
        run("off", None).is_none(),
        "nothing cloned without the option"
    );
    let store = run("on", Some(10.0)).expect("a cloning store");
    let rows: Vec<(u32, u32, bool)> = (0..store.len())
        .filter_map(|i| store.transition(i))
        .map(|t| ((t.reward as u32) / 10, (t.reward as u32) % 10, t.terminated))
        .collect();
    // 150 steps = episodes 1..=50; the 5 N insertions are episodes 3, 6, …, 48.
    let expected: Vec<(u32, u32, bool)> = (1..=16)
        .flat_map(|k| (1..=3).map(move |t| (3 * k, t, t == 3)))
        .collect();
    assert_eq!(rows, expected);
}

/// `force_price_from`: the transitions of earlier steps are stored without the step's price of
/// contact force, the later ones with it.
#[test]
fn the_price_of_force_is_left_out_before_force_price_from() {
    let dir = tmp_dir("force-price-from");
    let out = dir.join("priced.mpk");
    let mut opts = CyclingOutcomes::options(90, &out);
    opts.force_price_from = 60;
    train(&mut CyclingOutcomes::new(0.5), &tiny(), &opts).unwrap();
    let bytes = std::fs::read(out.with_extension("buffer")).unwrap();
    let buffer = ReplayBuffer::from_bytes(&bytes).unwrap();
    assert_eq!(buffer.len(), 90);
    for i in 0..90u32 {
        let (step, episode, t) = (i + 1, i / 3 + 1, i % 3 + 1);
        let unpriced = (10 * episode + t) as f32;
        let expected = if step < 60 { unpriced } else { unpriced - 0.5 };
        let stored = buffer.transition(i as usize).unwrap().reward;
        assert_eq!(stored, expected, "step {step}");
    }
}

/// Pendulum whose rewards count twice: the same starts and dynamics, another cell's figures.
struct DoubledReward(Pendulum);

impl Environment for DoubledReward {
    fn observation_size(&self) -> usize {
        self.0.observation_size()
    }
    fn action_size(&self) -> usize {
        self.0.action_size()
    }
    fn reset(&mut self, rng: &mut StdRng) -> pegrl::Result<Vec<f32>> {
        self.0.reset(rng)
    }
    fn eval_starts(&self) -> usize {
        self.0.eval_starts()
    }
    fn reset_eval(&mut self, i: usize) -> pegrl::Result<Vec<f32>> {
        self.0.reset_eval(i)
    }
    fn step(&mut self, a: &[f32]) -> pegrl::Step {
        let mut s = self.0.step(a);
        s.reward *= 2.0;
        s
    }
}

/// The mean returns of a log's rows of `kind`, by step.
fn eval_returns(csv: &str, kind: &str) -> Vec<(u64, f64)> {
    (csv.lines())
        .filter(|l| l.starts_with(&format!("{kind},")))
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[1].parse().unwrap(), f[13].parse().unwrap())
        })
        .collect()
}

/// An evaluation cell is judged beside every evaluation of the training environment, on its own
/// figures, a validation cell instead of it; neither changes the training.
#[test]
fn the_evaluation_and_validation_cells_judge_on_their_own_figures_and_change_no_learning() {
    let dir = tmp_dir("cell");
    let mut opts = TrainOptions::new(700, 4);
    opts.progress = false;
    opts.eval_every = 200;
    opts.eval_episodes = 2;
    opts.keep_best = true;
    let named = |name: &str| TrainOptions {
        out: Some(dir.join(name)),
        ..opts.clone()
    };
    let (plain, judged, validated) = (named("plain.mpk"), named("cell.mpk"), named("valid.mpk"));
    let mut env = Pendulum::new(3);
    let train = train_with_demonstrator;
    train(&mut env, &tiny(), &plain, None, JudgingCells::default()).unwrap();
    let mut cell = DoubledReward(Pendulum::new(3));
    let cells = JudgingCells {
        eval: Some(&mut cell),
        validation: None,
    };
    train(&mut env, &tiny(), &judged, None, cells).unwrap();
    let mut cell = DoubledReward(Pendulum::new(3));
    let cells = JudgingCells {
        eval: None,
        validation: Some(&mut cell),
    };
    train(&mut env, &tiny(), &validated, None, cells).unwrap();

    let read = |name: &str| std::fs::read_to_string(dir.join(name)).unwrap();
    let (plain, judged, validated) = (read("plain.csv"), read("cell.csv"), read("valid.csv"));
    let episodes = |csv: &str| -> Vec<String> {
        let rows = csv.lines().filter(|l| l.starts_with("episode,"));
        // Everything but the speed column.
        rows.map(|l| l.split(',').take(10).collect::<Vec<_>>().join(","))
            .collect()
    };
    assert_eq!(episodes(&plain), episodes(&judged), "the same learning");
    assert_eq!(episodes(&plain), episodes(&validated), "the same learning");
    assert_eq!(eval_returns(&plain, "eval"), eval_returns(&judged, "eval"));
    assert_eq!(
        eval_returns(&plain, "eval"),
        eval_returns(&validated, "eval")
    );
    let (valid, doubled) = (
        eval_returns(&plain, "valid"),
        eval_returns(&validated, "valid"),
    );
    assert_eq!(
        valid.len(),
        4,
        "three periodic validations and the final one: {plain}"
    );
    for ((step, ret), (doubled_step, doubled_ret)) in valid.iter().zip(&doubled) {
        assert_eq!(step, doubled_step);
        assert!(
            (doubled_ret - 2.0 * ret).abs() < 1e-3 * ret.abs().max(1.0),
            "validated in the doubled cell: {doubled_ret} against {ret}"
        );
    }
    assert!(eval_returns(&plain, "eval_cell").is_empty());
    let (evals, cells) = (
        eval_returns(&judged, "eval"),
        eval_returns(&judged, "eval_cell"),
    );
    assert_eq!(cells.len(), 4, "three periodic and the final one: {judged}");
    for ((step, ret), (cell_step, cell_ret)) in evals.iter().zip(&cells) {
        assert_eq!(step, cell_step);
        assert!(
            (cell_ret - 2.0 * ret).abs() < 1e-3 * ret.abs().max(1.0),
            "{cell_ret} {ret}"
        );
    }
    let load = |name: &str| {
        let path = dir.join(name);
        let (agent, _) =
            SacAgent::<Backend>::load(&path, &Default::default(), &LoadOptions::default()).unwrap();
        fingerprint(agent.actor())
    };
    assert_eq!(load("plain.mpk"), load("cell.mpk"));
    assert_eq!(load("plain.mpk"), load("valid.mpk"));

    // A cell with fewer starts than an evaluation takes is refused before training.
    opts.out = Some(dir.join("refused.mpk"));
    let mut small = DoubledReward(Pendulum::new(1));
    let cells = JudgingCells {
        eval: Some(&mut small),
        validation: None,
    };
    let err = train_with_demonstrator(&mut env, &tiny(), &opts, None, cells).unwrap_err();
    assert!(
        err.to_string().contains("evaluation cell's fixed starts"),
        "{err}"
    );
    assert!(!dir.join("refused.mpk").exists());
}
