//! The shipped checkpoints are real policies: on the first ten fixed evaluation starts of its
//! arm (acting as `pegrl eval` does, on the same starts) each inserts the peg at least as
//! often as the 100-start figure of docs/results.md implies, allowing one start of slack for
//! floating-point differences between machines. Each also beats the scripted spiral search
//! on mean steps over the same starts.

use pegrl::config::{TaskConfig, project_root};
use pegrl::sim::scripted::ScriptParams;
use pegrl::study::escape::Acting;
use pegrl::study::scenarios::{self, evaluate_model, evaluate_script};

const STARTS: usize = 10;

fn check(robot: &str, model: &str, min_successes: usize) -> (f64, f64) {
    let task = TaskConfig::load(&TaskConfig::default_path()).unwrap();
    let path = project_root().join("checkpoints").join(model);
    let learned = evaluate_model(robot, &path, STARTS, &task, Acting::default()).unwrap();
    let script = evaluate_script(robot, ScriptParams::spiral(), STARTS, &task).unwrap();
    eprintln!(
        "{model} on {robot}: {}/{STARTS} in {:.1} steps (scripted search {}/{STARTS} in {:.1})",
        learned.successes, learned.mean_steps, script.successes, script.mean_steps
    );
    assert!(
        learned.successes >= min_successes,
        "{model} on {robot}: {}/{STARTS} successes, expected ≥ {min_successes}: {:?}",
        learned.successes,
        learned.outcomes
    );
    (learned.mean_steps, script.mean_steps)
}

/// ≥ 9 of the first ten starts, in fewer mean steps than the spiral search on them.
fn inserts_faster_than_the_script(robot: &str, model: &str) {
    let (learned, script) = check(robot, model, STARTS - 1);
    assert!(learned < script, "{learned} vs scripted {script} steps");
}

#[test]
fn shipped_ur5e_policy_inserts_faster_than_the_scripted_search() {
    inserts_faster_than_the_script("ur5e", scenarios::UR5E_MODEL);
}

#[test]
fn shipped_panda_policy_inserts_faster_than_the_scripted_search() {
    inserts_faster_than_the_script("panda", scenarios::PANDA_MODEL);
}

#[test]
fn shipped_fine_tuned_policy_inserts_on_the_panda_faster_than_the_scripted_search() {
    inserts_faster_than_the_script("panda", scenarios::FINETUNED_MODEL);
}

/// Gentle contact (docs/results.md): on the first twenty starts, each shipped agent's mean peak
/// contact force is at most the spiral search's on its arm and the same starts.
#[test]
fn shipped_agents_press_no_harder_than_the_scripted_search() {
    const GENTLE_STARTS: usize = 20;
    let task = TaskConfig::load(&TaskConfig::default_path()).unwrap();
    for (robot, model) in [
        ("ur5e", scenarios::UR5E_MODEL),
        ("panda", scenarios::PANDA_MODEL),
        ("panda", scenarios::FINETUNED_MODEL),
    ] {
        let path = project_root().join("checkpoints").join(model);
        let learned =
            evaluate_model(robot, &path, GENTLE_STARTS, &task, Acting::default()).unwrap();
        let script = evaluate_script(robot, ScriptParams::spiral(), GENTLE_STARTS, &task).unwrap();
        eprintln!(
            "{model} on {robot}: mean peak {:.1} N (scripted search {:.1} N)",
            learned.mean_peak_force, script.mean_peak_force
        );
        assert!(
            learned.mean_peak_force <= script.mean_peak_force,
            "{model} on {robot}: mean peak {:.1} N, the scripted search's {:.1} N",
            learned.mean_peak_force,
            script.mean_peak_force
        );
    }
}

/// Zero-shot transfer both ways (docs/results.md): each arm's agent inserts on the other arm,
/// which it never trained on, on at least nine of the first ten starts. The UR5e agent meets
/// the faster, stiffer Panda because it learned to land gently (an agent that presses
/// collides there).
#[test]
fn zero_shot_transfer_works_both_ways() {
    check("ur5e", scenarios::PANDA_MODEL, STARTS - 1);
    check("panda", scenarios::UR5E_MODEL, STARTS - 1);
}

/// A cell the shipped UR5e agent never trained in: the hole moved 10 cm within the
/// randomized range (`configs/robustness.toml`, "hole at 0.52 -0.08 0.10"), the first ten
/// fixed starts. It inserts on at least nine, and no episode presses past 100 N.
#[test]
fn shipped_ur5e_policy_inserts_where_the_hole_has_moved() {
    use pegrl::config::{RobotProfile, default_eval_starts_path, load_eval_starts};
    use pegrl::sac::Deterministic;
    use pegrl::sim::PegInHoleEnv;
    use pegrl::study::eval::evaluate;
    use pegrl::study::robustness::{Starts, Variant, variant_task};

    let nominal = TaskConfig::load(&TaskConfig::default_path()).unwrap();
    let variant = Variant {
        name: "hole at 0.52 -0.08 0.10".into(),
        set: [(
            "hole.position".to_string(),
            toml::Value::Array(vec![0.52.into(), (-0.08).into(), 0.10.into()]),
        )]
        .into(),
        starts: Starts::Fixed {
            goal_error_scale: 1.0,
        },
    };
    let task = variant_task(&nominal, &variant).unwrap();
    assert_eq!(task.hole.position, [0.52, -0.08, 0.10]);
    let starts = load_eval_starts(&default_eval_starts_path()).unwrap()[..STARTS].to_vec();
    let mut env = PegInHoleEnv::new(RobotProfile::by_name("ur5e").unwrap(), task, starts).unwrap();
    let path = project_root()
        .join("checkpoints")
        .join(scenarios::UR5E_MODEL);
    let mut agent = scenarios::load_agent(&path).unwrap();
    let r = evaluate(&mut env, &mut Deterministic(&mut agent), STARTS).unwrap();
    eprintln!(
        "UR5e agent with the hole moved: {}/{STARTS}, peak force max {:.1} N",
        r.successes, r.max_peak_force
    );
    assert!(r.successes >= STARTS - 1, "{:?}", r.outcomes);
    assert!(r.max_peak_force <= 100.0, "peak {:.1} N", r.max_peak_force);
}

/// `pegrl robustness --agents ur5e` over a folder that holds only the UR5e agent: the agent
/// and both searches on the UR5e, no Panda rows, on a variant of three fresh starts.
#[test]
fn robustness_of_one_agent_needs_only_its_file() {
    use crate::cli_support::{pegrl, stderr, tmp_dir};

    let dir = tmp_dir("robustness-agents");
    let folder = dir.join("agents");
    std::fs::create_dir_all(&folder).unwrap();
    let shipped = project_root().join("checkpoints");
    std::fs::copy(
        shipped.join(scenarios::UR5E_MODEL),
        folder.join(scenarios::UR5E_MODEL),
    )
    .unwrap();
    let variants = dir.join("variants.toml");
    std::fs::write(
        &variants,
        "[[variant]]\nname = \"three fresh\"\nstarts = { sample = { count = 3, seed = 5 } }\n",
    )
    .unwrap();
    let out = dir.join("out");
    let o = pegrl()
        .args(["robustness", "--agents", "ur5e", "--threads", "1"])
        .arg("--variants")
        .arg(&variants)
        .arg("--checkpoints")
        .arg(&folder)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("robustness.json")).unwrap())
            .unwrap();
    let labels: Vec<&str> = json["cells"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["contender"].as_str().unwrap())
        .collect();
    assert_eq!(labels, ["UR5e agent", "spiral, UR5e", "moment, UR5e"]);
    for cell in json["cells"].as_array().unwrap() {
        assert_eq!(cell["report"]["episodes"], 3, "{cell}");
        assert_eq!(cell["robot"], "ur5e");
    }
}
