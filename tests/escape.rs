//! The stall escape (`pegrl eval --stall-escape`) on a committed agent whose deterministic
//! policy times out circling above the hole on fixed start 13 (fine-tune seed 2 of
//! `checkpoints/seeds-disk`): with the escape the same agent inserts there, and on starts where
//! it makes steady progress the escape never acts, so the episodes are step for step the same.

use pegrl::config::{RobotProfile, TaskConfig, load_eval_starts, project_root};
use pegrl::env::Outcome;
use pegrl::sac::Deterministic;
use pegrl::sim::PegInHoleEnv;
use pegrl::study::escape::StallEscape;
use pegrl::study::eval::{EvalReport, evaluate};
use pegrl::study::scenarios::load_agent;

const MODEL: &str = "checkpoints/seeds-disk/seed2/panda_from_ur5e.best.mpk";

fn run(start: usize, escape: bool) -> EvalReport {
    let task = TaskConfig::load(&TaskConfig::default_path()).unwrap();
    let starts = load_eval_starts(&pegrl::config::default_eval_starts_path()).unwrap();
    let profile = RobotProfile::by_name("panda").unwrap();
    let mut env = PegInHoleEnv::new(profile, task.clone(), vec![starts[start]]).unwrap();
    let mut agent = load_agent(&project_root().join(MODEL)).unwrap();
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
    for start in [0, 1] {
        let (plain, with) = (run(start, false), run(start, true));
        assert_eq!(
            plain.outcomes,
            vec![Some(Outcome::Success)],
            "start {start}"
        );
        assert_eq!(plain.lengths, with.lengths, "start {start}");
        assert_eq!(plain.returns, with.returns, "start {start}");
    }
}
