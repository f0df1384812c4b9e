//! Randomized training cells: every corner of `[randomize]` is reachable and physically stable
//! on both arms (and every corner of the Panda recipes' own ranges on the Panda), the scripted
//! search still inserts there, and the environment draws a new cell per training episode while
//! evaluation stays on the nominal one.

use pegrl::config::RobotProfile;
use pegrl::config::{RandomizeConfig, TaskConfig, default_eval_starts_path, load_eval_starts};
use pegrl::sim::PegInHoleEnv;
use pegrl::sim::scripted::{ScriptParams, ScriptedPolicy};
use pegrl::{Environment, Outcome, Policy};
use rand::{SeedableRng, rngs::StdRng};

/// A task of `configs/`.
fn load(name: &str) -> TaskConfig {
    TaskConfig::load(&pegrl::config::project_root().join("configs").join(name)).unwrap()
}

/// The UR5e recipe's task (`configs/task-randomized.toml`).
fn task() -> TaskConfig {
    load("task-randomized.toml")
}

/// The 2⁶ corners of the ranges that change the physics (friction, hole x, y, z, clearance,
/// servo stiffness), each with the slowest and fastest servo time constant.
fn corners(nominal: &TaskConfig, r: &RandomizeConfig) -> Vec<TaskConfig> {
    let mut cells = Vec::new();
    for bits in 0..128u32 {
        let pick = |k: u32, range: [f64; 2]| range[((bits >> k) & 1) as usize];
        let mut c = nominal.clone();
        c.randomize = None;
        c.physics.friction = pick(0, r.friction);
        for i in 0..3 {
            let d = r.hole_offset[i];
            c.hole.position[i] += pick(1 + i as u32, [-d, d]);
        }
        c.hole.clearance = pick(4, r.clearance);
        c.physics.servo_stiffness = pick(5, r.servo_stiffness);
        c.physics.servo_damping = c.physics.servo_stiffness * pick(6, r.servo_time_constant);
        cells.push(c);
    }
    cells
}

fn episode(env: &mut PegInHoleEnv, policy: &mut dyn Policy, start: usize) -> (Outcome, f64) {
    let mut obs = env.reset_eval(start).unwrap();
    policy.begin_episode();
    loop {
        let step = env.step(&policy.act(&obs));
        obs = step.observation;
        if let Some(o) = step.outcome {
            return (o, env.stats().peak_force);
        }
    }
}

/// Every corner of `task`'s ranges builds on `robot` and stays stable, and the moment-guided
/// search inserts at most of them.
fn check_corners(task: &TaskConfig, robot: &str) {
    let ranges = task.randomize.clone().expect("the task has [randomize]");
    let starts = load_eval_starts(&default_eval_starts_path()).unwrap();
    let profile = RobotProfile::by_name(robot).unwrap();
    let (mut ok, mut n, mut peak) = (0, 0, 0.0f64);
    for (k, cell) in corners(task, &ranges).into_iter().enumerate() {
        let mut policy = ScriptedPolicy::new(&cell, ScriptParams::moment());
        let mut env = PegInHoleEnv::new(profile.clone(), cell.clone(), starts.clone())
            .unwrap_or_else(|e| panic!("{robot} corner {k} ({cell:?}) cannot be built: {e}"));
        let (outcome, p) = episode(&mut env, &mut policy, k % starts.len());
        assert_ne!(
            outcome,
            Outcome::Unstable,
            "{robot} corner {k} went unstable"
        );
        n += 1;
        ok += usize::from(outcome == Outcome::Success);
        peak = peak.max(p);
    }
    println!("{robot}: moment-guided search inserts at {ok}/{n} corners, max peak {peak:.1} N");
    // The script fails at some corners for its own reasons (with the softest servos the
    // peg's weight leaves the tip 0.8 mm below its hover target, past the script's 0.5 mm
    // tolerance); the cell itself must stay workable.
    assert!(
        ok * 10 >= n * 6,
        "{robot}: the search inserts at only {ok}/{n} corners"
    );
}

#[test]
fn every_corner_of_the_randomized_cell_is_stable_and_searchable_on_both_arms() {
    for robot in ["ur5e", "panda"] {
        check_corners(&task(), robot);
    }
}

/// The Panda recipes' cells: the servo range in the Panda's own units reaches softer servos
/// (×0.18) than the UR5e recipe's, and up to twice the Panda's own stiffness (×2.2).
#[test]
fn every_corner_of_the_panda_cells_is_stable_and_searchable_on_the_panda() {
    let panda = load("task-randomized-panda.toml");
    assert_eq!(
        panda.randomize.as_ref().unwrap().servo_stiffness,
        [0.18, 2.2]
    );
    check_corners(&panda, "panda");
}

#[test]
fn training_episodes_draw_new_cells_and_evaluation_stays_nominal() {
    let nominal = task();
    let mut env = PegInHoleEnv::by_name("ur5e", nominal.clone()).unwrap();
    let mut rng = StdRng::seed_from_u64(5);
    let mut frictions = Vec::new();
    for _ in 0..3 {
        env.reset(&mut rng).unwrap();
        frictions.push(env.task().physics.friction);
        assert!(env.task().randomize.is_none());
    }
    assert!(frictions.windows(2).all(|w| w[0] != w[1]), "{frictions:?}");
    let hole = env.hole_world();
    env.reset_eval(0).unwrap();
    assert_eq!(env.task(), &nominal);
    assert_ne!(
        env.hole_world(),
        hole,
        "the nominal hole is back for evaluation"
    );
    // The same seed draws the same cells.
    let mut again = PegInHoleEnv::by_name("ur5e", nominal).unwrap();
    let mut rng = StdRng::seed_from_u64(5);
    again.reset(&mut rng).unwrap();
    assert_eq!(again.task().physics.friction, frictions[0]);
}

/// `pegrl eval --drawn SEED --json` with the scripted search on the UR5e's randomized cells.
fn drawn_eval(args: &[&str]) -> serde_json::Value {
    let mut all = vec!["eval", "--policy", "scripted", "--episodes", "3", "--json"];
    all.extend_from_slice(args);
    let out = crate::cli_support::pegrl().args(&all).output().unwrap();
    assert!(out.status.success(), "{}", crate::cli_support::stderr(&out));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn eval_on_drawn_starts_repeats_with_its_seed_and_leaves_the_fixed_starts() {
    let task = ["--task", "configs/task-randomized.toml"];
    let drawn = |seed: &str| drawn_eval(&[&task[..], &["--drawn", seed]].concat());
    let (a, again, other) = (drawn("11"), drawn("11"), drawn("12"));
    let fixed = drawn_eval(&task);
    assert_eq!(a, again, "the same seed draws the same starts and cells");
    assert_eq!(a["episodes"], 3);
    for b in [&other, &fixed] {
        assert_ne!(
            a["returns"], b["returns"],
            "other starts give other episodes"
        );
    }
}
