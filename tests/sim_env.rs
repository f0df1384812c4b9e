//! The peg-in-hole environment: placement, sensing, contact, scripted insertion, determinism
//! and failure modes.

use nalgebra::Vector3;
use pegrl::config::{RobotProfile, TaskConfig, default_eval_starts_path, load_eval_starts};
use pegrl::sim::PegInHoleEnv;
use pegrl::sim::scripted::{ScriptParams, ScriptedPolicy};
use pegrl::{Environment, Outcome, Policy};
use rand::{Rng, SeedableRng, rngs::StdRng};

use crate::sim_models::task;

fn env(robot: &str) -> PegInHoleEnv {
    PegInHoleEnv::by_name(robot, task()).unwrap()
}

/// Run `policy` from evaluation start `i`; returns (outcome, steps, peak force).
fn run(env: &mut PegInHoleEnv, policy: &mut dyn Policy, i: usize) -> (Outcome, usize, f64) {
    let mut obs = env.reset_eval(i).unwrap();
    policy.begin_episode();
    loop {
        let step = env.step(&policy.act(&obs));
        obs = step.observation;
        if let Some(o) = step.outcome {
            return (o, env.stats().steps, env.stats().peak_force);
        }
    }
}

/// Hold a fixed position target (task frame) for `steps` learning steps: mid motion gain,
/// no force term (Kp_f = 0: pure position control).
fn hold(env: &mut PegInHoleEnv, target: Vector3<f64>, steps: usize) -> Option<Outcome> {
    let delta = Vector3::from(env.task().controller.delta);
    for _ in 0..steps {
        let e = target - env.tip();
        let mut a = [0.0f32; 9];
        for i in 0..3 {
            a[i] = (e[i] / delta[i]).clamp(-1.0, 1.0) as f32;
        }
        for k in a.iter_mut().skip(6) {
            *k = -1.0;
        }
        let s = env.step(&a);
        if s.outcome.is_some() {
            return s.outcome;
        }
    }
    None
}

#[test]
fn ik_reaches_targets_across_the_workspace_within_half_a_millimetre() {
    for robot in ["ur5e", "panda"] {
        let mut env = env(robot);
        let mut rng = StdRng::seed_from_u64(3);
        for _ in 0..50 {
            let target = Vector3::new(
                rng.gen_range(-0.06..0.06),
                rng.gen_range(-0.06..0.06),
                rng.gen_range(0.0..0.12),
            );
            let (pos, rot) = env.place_tip(&target);
            assert!(
                pos < 5e-4,
                "{robot}: IK missed {target:?} by {:.3} mm",
                pos * 1e3
            );
            assert!(
                rot < 1e-3,
                "{robot}: orientation off by {rot} rad at {target:?}"
            );
            let q = env.physics().joint_positions();
            for (v, r) in q.iter().zip(env.physics().joint_range()) {
                assert!(*v >= r[0] && *v <= r[1], "{robot}: joint limit violated");
            }
        }
    }
}

#[test]
fn hole_is_where_the_config_says() {
    for robot in ["ur5e", "panda"] {
        // Straight down onto the true hole axis: the peg enters and reaches the success depth.
        let mut e = env(robot);
        let start = pegrl::config::EpisodeStart {
            tip: [0.0, 0.0, 0.01],
            goal_error: [0.0, 0.0],
        };
        e.reset_to_start(&start).unwrap();
        let out = hold(&mut e, Vector3::new(0.0, 0.0, -0.025), 120);
        assert_eq!(
            out,
            Some(Outcome::Success),
            "{robot}: no insertion on the hole axis"
        );
        // 3 mm off the axis the peg lands on the top face (z = 0 in the task frame).
        let start = pegrl::config::EpisodeStart {
            tip: [0.003, 0.0, 0.01],
            goal_error: [0.0, 0.0],
        };
        e.reset_to_start(&start).unwrap();
        hold(&mut e, Vector3::new(0.003, 0.0, -0.001), 80);
        let tip = e.tip();
        assert!(
            tip.z.abs() < 5e-4,
            "{robot}: tip should rest on the top face, z = {}",
            tip.z
        );
        assert!(
            e.force().z < -0.5,
            "{robot}: pressing down reads F_z < 0, got {}",
            e.force().z
        );
    }
    // Moving the hole in the config moves it in the simulation.
    let mut moved = task();
    moved.hole.position[0] += 0.01;
    let mut e = PegInHoleEnv::by_name("ur5e", moved).unwrap();
    assert!((e.hole_world().x - (task().hole.position[0] + 0.01)).abs() < 1e-12);
    let start = pegrl::config::EpisodeStart {
        tip: [0.0, 0.0, 0.01],
        goal_error: [0.0, 0.0],
    };
    e.reset_to_start(&start).unwrap();
    assert_eq!(
        hold(&mut e, Vector3::new(0.0, 0.0, -0.025), 120),
        Some(Outcome::Success)
    );
}

#[test]
fn force_sensor_is_tared_in_free_space() {
    for robot in ["ur5e", "panda"] {
        let mut e = env(robot);
        e.reset_eval(0).unwrap();
        let s = e.step(&[0.0; 9]);
        assert!(
            e.force().norm() < 0.1,
            "{robot}: free-space force {} N",
            e.force().norm()
        );
        assert!(s.outcome.is_none());
    }
}

/// `physics.ft_noise` reaches the reading the controller and policy get, never the contact
/// force that scores an episode, and the same start meets the same noise.
#[test]
fn sensor_noise_reaches_the_reading_not_the_contact_force() {
    let reading = |start: usize| {
        let mut task = task();
        task.physics.ft_noise = [1.0, 0.02];
        let mut e = PegInHoleEnv::by_name("ur5e", task).unwrap();
        e.reset_eval(start).unwrap();
        let mut peak: f32 = 0.0;
        for _ in 0..3 {
            peak = peak.max(e.step(&[0.0; 9]).peak_force);
        }
        (e.force(), e.torque(), peak)
    };
    let (f, t, peak) = reading(0);
    assert!(
        f.norm() > 0.1,
        "free-space reading {f:?} N with 1 N of noise"
    );
    assert!(t.norm() > 0.0, "free-space moment {t:?} N·m with noise");
    assert!(peak < 0.1, "contact force {peak} N in free space");
    assert_eq!(
        reading(0),
        (f, t, peak),
        "start 0 met other noise the second time"
    );
    assert_ne!(reading(1).0, f, "starts 0 and 1 met the same noise");
}

#[test]
fn scripted_search_inserts_where_straight_descent_fails() {
    let task = task();
    for robot in ["ur5e", "panda"] {
        let mut e = env(robot);
        let mut spiral = ScriptedPolicy::spiral(&task);
        let mut straight = ScriptedPolicy::straight(&task);
        let (mut ok_spiral, mut ok_straight) = (0, 0);
        for i in 0..20 {
            let (o, _, _) = run(&mut e, &mut spiral, i);
            ok_spiral += (o == Outcome::Success) as usize;
            ok_straight += (run(&mut e, &mut straight, i).0 == Outcome::Success) as usize;
        }
        // The bars: the search ≥ 90 %, a straight descent ≤ 50 %.
        assert!(
            ok_spiral >= 18,
            "{robot}: spiral search inserted {ok_spiral}/20"
        );
        assert!(
            ok_straight <= 10,
            "{robot}: straight descent inserted {ok_straight}/20: the hole-position error is too small"
        );
    }
}

/// The moment-guided search (the demonstrator of the shipped Panda runs) inserts as reliably
/// as the spiral and sooner: the moment about the tip says which way the hole is.
#[test]
fn moment_guided_search_inserts_sooner_than_the_spiral() {
    let task = task();
    for robot in ["ur5e", "panda"] {
        let mut e = env(robot);
        let mut spiral = ScriptedPolicy::spiral(&task);
        let mut moment = ScriptedPolicy::new(&task, ScriptParams::moment());
        let (mut ok, mut steps_moment, mut steps_spiral) = (0, 0, 0);
        for i in 0..20 {
            let (o, n, _) = run(&mut e, &mut moment, i);
            let (o_spiral, n_spiral, _) = run(&mut e, &mut spiral, i);
            if o == Outcome::Success && o_spiral == Outcome::Success {
                ok += 1;
                steps_moment += n;
                steps_spiral += n_spiral;
            }
        }
        assert!(ok >= 18, "{robot}: both inserted on {ok}/20 starts");
        assert!(
            steps_moment < steps_spiral,
            "{robot}: moment {steps_moment} steps vs spiral {steps_spiral} on the same starts"
        );
    }
}

#[test]
fn same_seed_gives_identical_trajectories() {
    let trajectory = |seed: u64| {
        let mut e = env("panda");
        let mut rng = StdRng::seed_from_u64(seed);
        let mut obs = e.reset(&mut rng).unwrap();
        let mut all = obs.clone();
        for _ in 0..40 {
            let a: Vec<f32> = (0..9).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let s = e.step(&a);
            all.extend(&s.observation);
            all.push(s.reward);
            let done = s.done();
            obs = s.observation;
            if done {
                obs = e.reset(&mut rng).unwrap();
            }
        }
        let _ = obs;
        all
    };
    let a = trajectory(11);
    let b = trajectory(11);
    let c = trajectory(12);
    assert_eq!(
        a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        b.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    assert_ne!(a, c);
}

/// Both arms speak the same interface: the observations they return have the size they
/// declare, are finite and clipped, and one policy network fits both.
#[test]
fn both_arms_return_observations_of_the_declared_size() {
    let starts = load_eval_starts(&default_eval_starts_path()).unwrap();
    let mut sizes = Vec::new();
    for robot in ["ur5e", "panda"] {
        let mut e = env(robot);
        assert_eq!(e.eval_starts(), starts.len());
        let mut obs = e.reset_eval(3).unwrap();
        for _ in 0..5 {
            assert_eq!(obs.len(), e.observation_size(), "{robot}");
            assert!(
                obs.iter().all(|v| v.is_finite() && v.abs() <= 5.0),
                "{robot}: {obs:?}"
            );
            obs = e.step(&vec![0.3; e.action_size()]).observation;
        }
        sizes.push((e.observation_size(), e.action_size()));
    }
    assert_eq!(sizes[0], sizes[1]);
}

#[test]
fn non_finite_action_ends_the_episode_as_unstable() {
    let mut e = env("ur5e");
    e.reset_eval(0).unwrap();
    let mut a = [0.0f32; 9];
    a[0] = f32::NAN;
    let s = e.step(&a);
    assert_eq!(s.outcome, Some(Outcome::Unstable));
    assert!(s.terminated);
    // The environment stays usable.
    assert!(e.reset_eval(1).is_ok());
}

#[test]
fn bad_inputs_are_clear_errors() {
    let err = PegInHoleEnv::by_name("kuka", task())
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("unknown robot 'kuka'") && err.contains("ur5e"),
        "{err}"
    );

    let mut bad = task();
    bad.hole.clearance = -0.001;
    let err = bad
        .validate(std::path::Path::new("t.toml"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("hole.clearance"), "{err}");

    let err = TaskConfig::from_toml_str("[peg]\ndiameter = 0.02")
        .unwrap_err()
        .to_string();
    assert!(err.contains("invalid config"), "{err}");

    let dir = std::env::temp_dir().join(format!("pegrl-bad-mjcf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut profile = RobotProfile::by_name("ur5e").unwrap();
    let broken = dir.join("broken.xml");
    std::fs::write(
        &broken,
        "<mujoco><worldbody><body name='a'><site name='flange'/></body></worldbody><oops></mujoco>",
    )
    .unwrap();
    profile.model = broken;
    let starts = load_eval_starts(&default_eval_starts_path()).unwrap();
    let err = PegInHoleEnv::new(profile.clone(), task(), starts.clone())
        .err()
        .unwrap()
        .to_string();
    assert!(err.starts_with("MuJoCo model"), "{err}");
    profile.model = dir.join("missing.xml");
    let err = PegInHoleEnv::new(profile, task(), starts)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("missing.xml"), "{err}");
}

#[test]
fn moment_about_the_tip_points_toward_the_overhang_when_resting_on_the_rim() {
    // The peg 1.6 mm off the hole along +x rests on the rim only on its +x side (a crescent
    // within ±76° of +x). The moment about the tip of the downward push is r × F, so the
    // contact centre r = (τ_y, −τ_x) / (−F_z) must lie on that side, near the peg's edge.
    // (Which sphere of the rounded edge carries the load depends on sub-mrad tilts, so only
    // the side is asserted, not the exact angle.)
    for robot in ["ur5e", "panda"] {
        let mut e = env(robot);
        let start = pegrl::config::EpisodeStart {
            tip: [0.0016, 0.0, 0.005],
            goal_error: [0.0, 0.0],
        };
        e.reset_to_start(&start).unwrap();
        hold(&mut e, Vector3::new(0.0016, 0.0, -0.0005), 40);
        let (f, t) = (e.force(), e.torque());
        assert!(f.z < -1.0, "{robot}: pressing, F_z = {}", f.z);
        let centre = Vector3::new(t.y, -t.x, 0.0) / (-f.z);
        let angle = centre.y.atan2(centre.x).to_degrees();
        assert!(
            angle.abs() < 80.0,
            "{robot}: contact centre at {angle:.0}° ({centre:?}), F {f:?}, τ {t:?}"
        );
        assert!(
            centre.norm() > 0.002 && centre.norm() < 0.012,
            "{robot}: contact centre {centre:?}"
        );
    }
}

#[test]
fn arms_differ_in_response_through_the_same_controller() {
    let t = task();
    let ur = pegrl::study::dynamics::measure("ur5e", &t).unwrap();
    let panda = pegrl::study::dynamics::measure("panda", &t).unwrap();
    eprintln!("{ur:?}\n{panda:?}");
    for a in [&ur, &panda] {
        assert!(
            a.lateral_follow[0] > 0.05 && a.lateral_follow[2] > a.lateral_follow[0],
            "{a:?}"
        );
        assert!(a.lateral_follow[2] < 1.3, "{a:?}");
        assert!(
            a.contact_stiffness > 1.0 && a.contact_stiffness < 500.0,
            "{a:?}"
        );
    }
    // The Panda's servos (kp 4500…2000, kv = kp/10) are faster and, at this pose, stiffer at
    // the tip than the UR5e's (kp 2000/500, kv 400/100): what a transferred policy meets.
    assert!(panda.lateral_follow[0] > ur.lateral_follow[0]);
    assert!(panda.contact_stiffness > 1.5 * ur.contact_stiffness);
}

/// The fixed starts' hole-position errors follow the task's radius: unchanged at the nominal
/// 1.5 mm, none on a task without error (the paper's exact hole), doubled at 3 mm.
#[test]
fn fixed_starts_take_the_tasks_hole_position_error() {
    let file = load_eval_starts(&default_eval_starts_path()).unwrap();
    for radius in [0.0015, 0.0, 0.003] {
        let mut t = task();
        t.start.goal_error_radius = radius;
        let mut e = PegInHoleEnv::by_name("ur5e", t).unwrap();
        for i in [0, 1, 7] {
            e.reset_eval(i).unwrap();
            // The true goal is on the axis: the given goal's x, y are the error.
            let seen = e.given_goal();
            let scale = radius / 0.0015;
            for axis in 0..2 {
                let want = file[i].goal_error[axis] * scale;
                assert!(
                    (seen[axis] - want).abs() < 1e-12,
                    "radius {radius}, start {i}, axis {axis}: {} vs {want}",
                    seen[axis]
                );
            }
        }
    }
}

/// A force above the limit stops the arm at once, as a real arm's protective stop: the collision
/// step ends at the control tick that crossed the limit instead of pressing on to the step's
/// end (12 ticks per step here, so a crossing before the last tick is all but certain).
#[test]
fn a_force_collision_stops_the_arm_at_the_tick_that_crossed_the_limit() {
    let mut task = task();
    // The protective stop alone: the cell's reflex would hold this press below the limit
    // (its own test is below).
    task.physics.reflex_force = 0.0;
    task.physics.ticks_per_step = 12;
    // A full-down action holds about (contact stiffness × delta): 42 N at 4 mm, more at 10.
    task.controller.delta = [0.01; 3];
    let tick = task.physics.tick();
    let limit = task.reward.force_limit;
    let mut e = PegInHoleEnv::by_name("ur5e", task).unwrap();
    e.reset_eval(0).unwrap();
    // Above the face 15 mm off the axis (the hole's radius is 10 mm), then pressed 20 mm into it
    // under pure position control.
    assert_eq!(hold(&mut e, Vector3::new(0.015, 0.0, 0.005), 20), None);
    let delta = Vector3::from(e.task().controller.delta);
    for _ in 0..50 {
        let target = Vector3::new(0.015, 0.0, -0.02);
        let err = target - e.tip();
        // Full motion gain, no force term (Kp_f = 0).
        let mut a = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, -1.0, -1.0, -1.0f32];
        for i in 0..3 {
            a[i] = (err[i] / delta[i]).clamp(-1.0, 1.0) as f32;
        }
        let t0 = e.physics().time();
        let s = e.step(&a);
        let ticks = ((e.physics().time() - t0) / tick).round() as usize;
        if let Some(o) = s.outcome {
            assert_eq!(o, Outcome::Collision);
            assert!(
                f64::from(s.peak_force) > limit,
                "collision at {} N",
                s.peak_force
            );
            assert!(ticks < 12, "the collision step simulated all {ticks} ticks");
            return;
        }
        assert_eq!(ticks, 12, "a step without a collision simulates every tick");
    }
    panic!("pressing 20 mm into the face never passed the force limit");
}

/// The largest force of pressing the tip full down onto the face 15 mm off the axis (pure
/// position control) for `steps` learning steps, the force limit lifted so nothing ends it.
fn press_peak(robot: &str, reflex_force: f64, steps: usize) -> f64 {
    let mut task = task();
    task.reward.force_limit = 1e4;
    task.physics.reflex_force = reflex_force;
    // A 10 mm step: pressed that far into the face, the servos push well over 100 N.
    task.controller.delta = [0.01; 3];
    let mut e = PegInHoleEnv::by_name(robot, task).unwrap();
    e.reset_eval(0).unwrap();
    assert_eq!(hold(&mut e, Vector3::new(0.015, 0.0, 0.003), 20), None);
    let mut peak: f64 = 0.0;
    for _ in 0..steps {
        // Full down, full motion gain, no force term (Kp_f = 0).
        let s = e.step(&[0.0, 0.0, -1.0, 1.0, 1.0, 1.0, -1.0, -1.0, -1.0]);
        assert_eq!(s.outcome, None);
        peak = peak.max(f64::from(s.peak_force));
    }
    peak
}

/// The servo-rate reflex holds the joints within the control tick that a push crosses it, so
/// a press that reaches well over 100 N without it stays below 100 N: the arm's momentum and
/// the next tick's command still press past the reflex force itself.
#[test]
fn the_reflex_caps_a_hard_press_that_the_tick_rate_cannot() {
    for robot in ["ur5e", "panda"] {
        let free = press_peak(robot, 0.0, 10);
        let capped = press_peak(robot, 20.0, 10);
        eprintln!("{robot}: peak {free:.1} N without the reflex, {capped:.1} N with it at 20 N");
        assert!(free > 100.0, "{robot}: the press only reached {free:.1} N");
        assert!(
            capped < 100.0 && capped < free / 3.0,
            "{robot}: {capped:.1} N with a 20 N reflex, {free:.1} N without"
        );
    }
}

/// Each step names the price of contact force within its reward, and over a press those prices
/// add up to α per newton of the episode's peak above the soft limit.
#[test]
fn a_press_pays_its_price_of_force_per_newton_of_its_peak() {
    let mut task = task();
    task.reward.force_limit = 1e4;
    task.reward.force_soft_limit = 5.0;
    task.reward.alpha_force_excess = 0.5;
    task.physics.reflex_force = 0.0;
    task.controller.delta = [0.01; 3];
    let mut e = PegInHoleEnv::by_name("ur5e", task).unwrap();
    e.reset_eval(0).unwrap();
    assert_eq!(hold(&mut e, Vector3::new(0.015, 0.0, 0.003), 20), None);
    let mut paid = 0.0f64;
    for _ in 0..5 {
        let s = e.step(&[0.0, 0.0, -1.0, 1.0, 1.0, 1.0, -1.0, -1.0, -1.0]);
        assert!(s.force_cost <= 0.0, "a price of {}", s.force_cost);
        paid += f64::from(s.force_cost);
    }
    let peak = e.stats().peak_force;
    assert!(peak > 50.0, "the press only reached {peak:.1} N");
    let expected = -0.5 * (peak - 5.0);
    assert!(
        (paid - expected).abs() < 1e-3 * peak,
        "paid {paid:.3}, expected {expected:.3}"
    );
}

/// With `[observation] time` the observation ends with the fraction of the time limit
/// elapsed, and an episode that reaches the limit ends in a terminal state; without it the
/// limit is a truncation. The task's text, as checkpoints store it, is unchanged when it is off.
#[test]
fn the_observed_time_makes_the_time_limit_terminal() {
    let end_at_the_limit = |time: bool| {
        let mut t = task();
        t.observation.time = time;
        t.reward.max_steps = 4;
        let mut e = PegInHoleEnv::by_name("ur5e", t).unwrap();
        let mut obs = e.reset_eval(0).unwrap();
        let mut elapsed = vec![obs.last().copied().unwrap()];
        loop {
            assert_eq!(obs.len(), e.observation_size());
            let s = e.step(&[0.0; 9]);
            obs = s.observation.clone();
            elapsed.push(obs.last().copied().unwrap());
            if s.done() {
                assert_eq!(s.outcome, Some(Outcome::Timeout));
                return (e.observation_size(), s.terminated, s.truncated, elapsed);
            }
        }
    };
    let (size, terminated, truncated, elapsed) = end_at_the_limit(true);
    assert_eq!(size, 25);
    assert!(terminated && !truncated);
    assert_eq!(elapsed, [0.0, 0.25, 0.5, 0.75, 1.0]);
    let (size, terminated, truncated, _) = end_at_the_limit(false);
    assert_eq!(size, 24);
    assert!(!terminated && truncated);
    assert!(!toml::to_string(&task()).unwrap().contains("\ntime ="));
}

/// An agent is evaluated in its task observed as it observes: the shipped agent (24 inputs)
/// in a task that observes the time gets the time dropped, and an agent fed the wrong length
/// is refused with one line instead of a panic.
#[test]
fn an_agent_acts_in_the_task_observed_as_it_observes() {
    use pegrl::sac::{Backend, Deterministic, SacAgent, SacConfig};
    use pegrl::study::escape::Acting;
    use pegrl::study::eval::evaluate;
    use pegrl::study::scenarios::{evaluate_model, load_agent, observing_as};
    let mut timed = task();
    timed.observation.time = true;
    let model = pegrl::config::project_root().join("checkpoints/ur5e.mpk");
    let agent = load_agent(&model).unwrap();
    assert!(!observing_as(&timed, &agent).observation.time);
    let report = evaluate_model("ur5e", &model, 1, &timed, Acting::Mean).unwrap();
    assert_eq!(report.episodes, 1);
    let mut wide =
        SacAgent::<Backend>::new(SacConfig::default(), 25, 9, 7, &Default::default()).unwrap();
    assert!(observing_as(&task(), &wide).observation.time);
    let err = evaluate(&mut env("ur5e"), &mut Deterministic(&mut wide), 1).unwrap_err();
    assert!(
        err.to_string()
            .contains("the agent observes 25 inputs, the task 24"),
        "{err}"
    );
}
