//! The stall escape (how `pegrl eval` agents act by default) on committed agents whose deterministic
//! policy times out: circling above the hole on fixed start 13 (fine-tune seed 2 of
//! `checkpoints/seeds-disk`), and bouncing on the face beside the hole on fixed start 0 (the
//! shipped Panda recipe's seed 2 at 65k steps, `tests/fixtures/panda-bounce-65k.mpk`). With the
//! escape the same agents insert there, and on starts where they make steady progress the
//! escape never acts, so the episodes are step for step the same.

use pegrl::config::{RobotProfile, TaskConfig, load_eval_starts, project_root};
use pegrl::env::Outcome;
use pegrl::sac::Deterministic;
use pegrl::sim::PegInHoleEnv;
use pegrl::study::escape::{PATIENCE_STEPS, StallEscape};
use pegrl::study::eval::{EvalReport, evaluate};
use pegrl::study::scenarios::load_agent;
use pegrl::study::trace::{to_csv, trace_episode};

const CIRCLING: &str = "checkpoints/seeds-disk/seed2/panda_from_ur5e.best.mpk";
/// Its periodic evaluation's cell: the nominal cell of its training task.
const BOUNCING: (&str, &str) = (
    "tests/fixtures/panda-bounce-65k.mpk",
    "configs/task-randomized-panda-disk.toml",
);

fn run(start: usize, escape: bool) -> EvalReport {
    run_in(CIRCLING, &TaskConfig::default_path(), start, escape)
}

fn run_in(model: &str, task: &std::path::Path, start: usize, escape: bool) -> EvalReport {
    let task = TaskConfig::load(task).unwrap();
    let starts = load_eval_starts(&pegrl::config::default_eval_starts_path()).unwrap();
    let profile = RobotProfile::by_name("panda").unwrap();
    let mut env = PegInHoleEnv::new(profile, task.clone(), vec![starts[start]]).unwrap();
    let mut agent = load_agent(&project_root().join(model)).unwrap();
    if escape {
        evaluate(
            &mut env,
            &mut StallEscape::new(&mut agent, task.observation),
            1,
        )
        .unwrap()
    } else {
        evaluate(&mut env, &mut Deterministic(&mut agent), 1).unwrap()
    }
}

#[test]
fn the_stall_escape_inserts_where_the_mean_circles_and_changes_nothing_elsewhere() {
    let stalled = run(13, false);
    assert_eq!(
        stalled.outcomes,
        vec![Some(Outcome::Timeout)],
        "start 13 without the escape"
    );
    let escaped = run(13, true);
    assert_eq!(
        escaped.outcomes,
        vec![Some(Outcome::Success)],
        "start 13 with the escape"
    );
    // The report counts the episodes the escape acted in: this one, and none of the mean's.
    assert_eq!((stalled.escaped, escaped.escaped), (0, 1));
    for start in [0, 1] {
        let (plain, with) = (run(start, false), run(start, true));
        assert_eq!(
            plain.outcomes,
            vec![Some(Outcome::Success)],
            "start {start}"
        );
        assert_eq!(plain.lengths, with.lengths, "start {start}");
        assert_eq!(plain.returns, with.returns, "start {start}");
        assert_eq!(with.escaped, 0, "start {start}");
    }
}

#[test]
fn the_stall_escape_inserts_where_the_mean_bounces_on_the_face() {
    let (model, task) = BOUNCING;
    let task = project_root().join(task);
    let stalled = run_in(model, &task, 0, false);
    assert_eq!(
        stalled.outcomes,
        vec![Some(Outcome::Timeout)],
        "start 0 without the escape"
    );
    // It rests on the face beside the hole and touches it now and then, at 10 N at most: far
    // from a collision's 50 N.
    assert!(stalled.max_peak_force < 15.0, "{}", stalled.max_peak_force);
    let escaped = run_in(model, &task, 0, true);
    assert_eq!(
        escaped.outcomes,
        vec![Some(Outcome::Success)],
        "start 0 with the escape"
    );
    assert_eq!(escaped.escaped, 1);
    let (plain, with) = (
        run_in(model, &task, 1, false),
        run_in(model, &task, 1, true),
    );
    assert_eq!(plain.outcomes, vec![Some(Outcome::Success)], "start 1");
    assert_eq!(plain.lengths, with.lengths, "start 1");
    assert_eq!(plain.returns, with.returns, "start 1");
}

/// `pegrl trace` marks the steps the escape acts on a sample of the policy: none before it
/// has waited its patience, some on the circling start, none for the mean alone.
#[test]
fn the_trace_marks_the_steps_the_escape_samples() {
    let task = TaskConfig::load(&TaskConfig::default_path()).unwrap();
    let trace = |escape: bool| {
        let mut env = PegInHoleEnv::by_name("panda", task.clone()).unwrap();
        let mut agent = load_agent(&project_root().join(CIRCLING)).unwrap();
        if escape {
            let mut policy = StallEscape::new(&mut agent, task.observation.clone());
            trace_episode(&mut env, &mut policy, 13).unwrap()
        } else {
            trace_episode(&mut env, &mut Deterministic(&mut agent), 13).unwrap()
        }
    };
    let rows = trace(true);
    let sampled: Vec<usize> = (rows.iter().filter(|r| r.sampled))
        .map(|r| r.step)
        .collect();
    assert!(!sampled.is_empty(), "the escape never acted");
    assert!(
        sampled[0] > PATIENCE_STEPS,
        "it acted at step {}",
        sampled[0]
    );
    let csv = to_csv(&rows);
    assert!(csv.lines().next().unwrap().ends_with(",outcome,sampled"));
    let marked = csv.lines().skip(1).filter(|l| l.ends_with(",1")).count();
    assert_eq!(marked, sampled.len(), "{csv}");
    assert!(trace(false).iter().all(|r| !r.sampled));
}
