//! `pegrl study --train --seeds` and `--collect` on tiny recipes: two seeds of a UR5e run and
//! a fine-tuning run from it, two processes at once, the report over the four runs, and a
//! rerun that resumes rather than retrains, and the robustness table per seed.

use std::path::Path;

use crate::cli_support::{pegrl, stderr, tiny_sac, tmp_dir};

fn tiny_recipe(dir: &Path, name: &str, robot: &str, init: Option<&str>, task: &str, sac: &Path) {
    let init = init.map_or(String::new(), |i| format!("init = \"{i}\"\n"));
    let text = format!(
        "robot = \"{robot}\"\n{init}steps = 400\nseed = 0\neval_every = 200\neval_episodes = 2\n\
         checkpoint_every = 200\ndemonstrator = \"spiral\"\ndemo_episodes = 1\ndemo_noise = 0.1\n\
         critic_only_until = 0\ntask = \"{task}\"\nsac = \"{}\"\n",
        sac.display()
    );
    std::fs::write(dir.join(format!("{name}.toml")), text).unwrap();
}

/// The env steps of a training log's rows of `kind`.
fn steps_of_rows<'a>(log: &'a str, kind: &str) -> Vec<&'a str> {
    let prefix = format!("{kind},");
    (log.lines().filter(|l| l.starts_with(&prefix)))
        .map(|l| l.split(',').nth(1).unwrap())
        .collect()
}

#[test]
fn seeds_train_as_processes_and_collect_reports_every_run() {
    let dir = tmp_dir("seeds");
    let sac = tiny_sac(&dir);
    tiny_recipe(&dir, "arm", "ur5e", None, "configs/task.toml", &sac);
    // Trained in a randomized cell, judged also in the evaluation cell ("eval_cell" rows).
    let randomized = "configs/task-randomized-panda-disk.toml";
    tiny_recipe(
        &dir,
        "tuned",
        "panda",
        Some("checkpoints/arm.mpk"),
        randomized,
        &sac,
    );
    let runs = dir.join("runs");
    let out = dir.join("results");
    let recipes = format!(
        "{},{}",
        dir.join("arm.toml").display(),
        dir.join("tuned.toml").display()
    );
    let study = || {
        pegrl()
            .args([
                "study",
                "--train",
                "--seeds",
                "3,4",
                "--jobs",
                "2",
                "--episodes",
                "2",
            ])
            .args(["--recipes", &recipes])
            .arg("--checkpoints")
            .arg(&runs)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap()
    };
    let o = study();
    assert!(o.status.success(), "{}", stderr(&o));
    for seed in [3, 4] {
        let folder = runs.join(format!("seed{seed}"));
        for file in [
            "arm.mpk",
            "arm.best.mpk",
            "arm.csv",
            "tuned.mpk",
            "tuned.best.mpk",
        ] {
            assert!(folder.join(file).exists(), "{}/{file}", folder.display());
        }
        // The fine-tuning started from its own seed's selected UR5e agent.
        let log = std::fs::read_to_string(folder.join("tuned.log")).unwrap_or_default();
        let err = stderr(&o);
        let started = format!("--init {}", folder.join("arm.best.mpk").display());
        assert!(err.contains(&started), "{err}\n{log}");
    }
    let md = std::fs::read_to_string(out.join("seeds.md")).unwrap();
    for row in [
        "| arm | 3 |",
        "| arm | 4 |",
        "| tuned | 3 |",
        "| tuned | 4 |",
    ] {
        assert!(md.contains(row), "{row} missing:\n{md}");
    }
    assert!(
        md.contains("| arm | 2 |"),
        "the spread over two seeds:\n{md}"
    );
    assert!(std::fs::metadata(out.join("seeds.png")).unwrap().len() > 1000);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("seeds.json")).unwrap()).unwrap();
    assert_eq!(json["runs"].as_array().unwrap().len(), 4);

    // Every periodic evaluation is also logged with the stall escape, at the same step, in
    // the judged cell ("eval_cell_escape") and, for a run trained elsewhere, in its training
    // cell ("eval_escape").
    let log = runs.join("seed3/arm.csv");
    let text = std::fs::read_to_string(&log).unwrap();
    let steps_of = |kind: &str| steps_of_rows(&text, kind);
    assert!(!steps_of("eval").is_empty(), "{text}");
    assert_eq!(steps_of("eval"), steps_of("eval_cell_escape"), "{text}");
    assert!(
        steps_of("eval_cell").is_empty() && steps_of("eval_escape").is_empty(),
        "it trains in the evaluation cell: {text}"
    );
    let tuned = std::fs::read_to_string(runs.join("seed3/tuned.csv")).unwrap();
    let tuned_steps = |kind: &str| steps_of_rows(&tuned, kind);
    assert!(!tuned_steps("eval").is_empty(), "{tuned}");
    for kind in ["eval_cell", "eval_cell_escape", "eval_escape"] {
        assert_eq!(tuned_steps("eval"), tuned_steps(kind), "{kind}: {tuned}");
    }

    // A rerun resumes every finished run to no steps: the logs keep their length.
    let before = std::fs::read_to_string(&log).unwrap().lines().count();
    let again = study();
    assert!(again.status.success(), "{}", stderr(&again));
    assert!(stderr(&again).contains("--resume"), "{}", stderr(&again));
    assert_eq!(
        std::fs::read_to_string(&log).unwrap().lines().count(),
        before
    );

    // The robustness table per seed: every run's selected agent and both searches per arm,
    // written beside the runs when no --out is given.
    let variants = dir.join("variants.toml");
    std::fs::write(
        &variants,
        "[[variant]]\nname = \"friction 0.8\"\nset = { \"physics.friction\" = 0.8 }\n\
         starts = { sample = { count = 2, seed = 5 } }\n",
    )
    .unwrap();
    let o = pegrl()
        .args(["study", "--episodes", "2", "--robustness", "--collect"])
        .arg(&runs)
        .arg("--variants")
        .arg(&variants)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!out.join("robustness.md").exists());
    assert!(runs.join("seeds.md").exists());
    let md = std::fs::read_to_string(runs.join("robustness.md")).unwrap();
    for row in [
        "| friction 0.8 | arm seed 3 |",
        "| friction 0.8 | tuned seed 4 |",
        "| friction 0.8 | spiral, ur5e |",
        "| friction 0.8 | moment, panda |",
    ] {
        assert!(md.contains(row), "{row} missing:\n{md}");
    }
    assert_eq!(md.lines().count(), 2 + 4 + 4, "{md}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// SIGTERM to the study: its running training stops with a complete set, the study exits
/// 143 with one line that says how to go on, and writes no report over the unfinished run.
#[test]
fn a_stopped_study_writes_no_report_and_says_how_to_continue() {
    let dir = tmp_dir("seeds-stop");
    let sac = tiny_sac(&dir);
    tiny_recipe(&dir, "arm", "ur5e", None, "configs/task.toml", &sac);
    let recipe = dir.join("arm.toml");
    let text = std::fs::read_to_string(&recipe).unwrap();
    std::fs::write(&recipe, text.replace("steps = 400", "steps = 1000000")).unwrap();
    let (runs, out) = (dir.join("runs"), dir.join("results"));
    let study = pegrl()
        .args(["study", "--train", "--seeds", "5", "--episodes", "2"])
        .arg("--recipes")
        .arg(&recipe)
        .arg("--checkpoints")
        .arg(&runs)
        .arg("--out")
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Past the training's first checkpoint (every 200 steps), stop the study.
    let checkpoint = runs.join("seed5/arm.mpk");
    let t0 = std::time::Instant::now();
    while !checkpoint.exists() {
        assert!(t0.elapsed().as_secs() < 120, "no checkpoint");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let kill = std::process::Command::new("kill")
        .args(["-TERM", &study.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = study.wait_with_output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(143), "{err}");
    let last = err.lines().last().unwrap_or_default();
    assert!(
        last.contains("interrupted by SIGTERM") && last.contains("continue with: "),
        "{err}"
    );
    assert!(
        !out.join("seeds.md").exists(),
        "a report over an unfinished run"
    );
    let log = std::fs::read_to_string(runs.join("seed5/arm.log")).unwrap();
    assert!(log.contains("interrupted by SIGTERM at step"), "{log}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn collect_names_a_folder_without_runs() {
    let dir = tmp_dir("collect-empty");
    let o = pegrl()
        .args(["study", "--collect"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("no finished runs"), "{}", stderr(&o));
}
