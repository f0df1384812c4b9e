//! Issue 13: a run that nothing corrupts. A short UR5e training is killed (SIGKILL) at random
//! moments and at the moment a checkpoint file is being written, then resumed; a second run
//! on the same `--out` is refused while the first holds it; SIGINT ends a run with a complete
//! set and the command that continues it; a diverging run stops at the step it diverged and
//! keeps its last good checkpoint. After every stop the set on disk must resume, and the
//! finished run must hold every transition exactly once: its replay buffer and
//! demonstrations together hold one transition per env step (only the episode in flight at a
//! kill is lost, and it is taken again), and its log never repeats a step.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use pegrl::sac::checkpoint::read_meta;
use pegrl::study::run_files::RunFiles;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::cli_support::{pegrl, stderr, tiny_sac, tiny_train_args, tmp_dir};

/// Observation and action sizes of the arms.
const SIZES: (usize, usize) = (24, 9);

fn spawn(args: &[String]) -> Child {
    pegrl()
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn pegrl")
}

fn signal(child: &Child, name: &str) {
    let ok = Command::new("kill")
        .args([name, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
}

/// Wait for the run's first checkpoint at `out`, then stop it with SIGINT; its stderr.
fn interrupt_after_first_checkpoint(child: Child, out: &Path) -> (std::process::Output, String) {
    let t0 = Instant::now();
    while !out.exists() {
        assert!(t0.elapsed() < Duration::from_secs(120), "no checkpoint");
        std::thread::sleep(Duration::from_millis(20));
    }
    signal(&child, "-INT");
    let done = child.wait_with_output().unwrap();
    let err = stderr(&done);
    (done, err)
}

fn has_partial(dir: &Path) -> bool {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .any(|e| e.file_name().to_string_lossy().ends_with(".partial"))
}

/// Kill `child` after `delay`, or as soon as a checkpoint file is being written when `delay`
/// is `None`; `false` if it finished first.
fn kill_during(child: &mut Child, dir: &Path, delay: Option<Duration>) -> bool {
    let t0 = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        let due = match delay {
            Some(d) => t0.elapsed() >= d,
            None => has_partial(dir),
        };
        if due || t0.elapsed() > Duration::from_secs(120) {
            child.kill().unwrap();
            child.wait().unwrap();
            return true;
        }
        std::thread::sleep(Duration::from_micros(300));
    }
}

/// The set at `out` restores, and holds one transition per env step of its checkpoint.
fn assert_consistent(out: &Path) -> u64 {
    let meta = read_meta(out).unwrap();
    let files = RunFiles::new(out, None).unwrap();
    let restored = files.restore(&meta, SIZES).unwrap();
    let demos = restored.demos.as_ref().map_or(0, |d| d.len());
    assert_eq!(
        (restored.buffer.len() + demos) as u64,
        meta.env_steps,
        "transitions of the set at step {}",
        meta.env_steps
    );
    meta.env_steps
}

/// Episode rows of the log, by step: strictly increasing, so no step was logged twice.
fn assert_log_never_repeats(log: &Path) {
    let text = std::fs::read_to_string(log).unwrap();
    let steps: Vec<u64> = text
        .lines()
        .filter(|l| l.starts_with("episode,") || l.starts_with("demo,"))
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert!(!steps.is_empty());
    assert!(
        steps.windows(2).all(|w| w[0] < w[1]),
        "log steps not increasing: {steps:?}"
    );
    let cols = text.lines().next().unwrap().split(',').count();
    assert!(text.lines().all(|l| l.split(',').count() == cols));
    // Episodes are numbered on across resumes, demonstrations first.
    let episodes: Vec<u64> = text
        .lines()
        .filter(|l| l.starts_with("episode,") || l.starts_with("demo,"))
        .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
        .collect();
    assert!(
        episodes.windows(2).all(|w| w[0] < w[1]),
        "episode numbers not increasing: {episodes:?}"
    );
}

#[test]
fn killed_at_random_moments_it_resumes_from_a_consistent_set() {
    let dir = tmp_dir("crash");
    let config = tiny_sac(&dir);
    let out = dir.join("run.mpk");
    // Long enough (about 4 s here) that kills 0.15–1.5 s in land before the run ends.
    const STEPS: u64 = 4000;
    let mut rng = StdRng::seed_from_u64(13);
    let (mut kills, mut inside_writes, mut resumes) = (0, 0, 0);
    for round in 0..8 {
        let mut args = tiny_train_args(&out, &config, STEPS, 25);
        if out.exists() {
            assert_consistent(&out);
            args.push("--resume".into());
            resumes += 1;
        }
        let mut child = spawn(&args);
        // Odd rounds: the moment a file of the set is staged; even: any moment.
        let delay = (round % 2 == 0).then(|| Duration::from_millis(rng.gen_range(150..1500)));
        if kill_during(&mut child, &dir, delay) {
            kills += 1;
            inside_writes += delay.is_none() as usize;
        } else {
            break;
        }
    }
    eprintln!("{kills} kills ({inside_writes} inside a checkpoint write), {resumes} resumes");
    assert!(kills >= 4, "only {kills} kills landed");
    // Finish the run; the set is complete, nothing temporary is left.
    let mut args = tiny_train_args(&out, &config, STEPS, 25);
    if out.exists() {
        args.push("--resume".into());
    }
    let o = pegrl().args(&args).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(assert_consistent(&out), STEPS);
    assert_log_never_repeats(&out.with_extension("csv"));
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        !names
            .iter()
            .any(|n| n.contains("partial") || n.ends_with(".prev") || n.ends_with(".lock")),
        "{names:?}"
    );
}

/// A second run on a busy `--out` is refused naming the holder; SIGINT then stops the first
/// after its step with a complete set and the command that continues it, which does.
#[test]
fn a_second_run_is_refused_and_sigint_leaves_a_resumable_set() {
    let dir = tmp_dir("lock");
    let config = tiny_sac(&dir);
    let out = dir.join("run.mpk");
    let args = tiny_train_args(&out, &config, 100_000, 200);
    let first = spawn(&args);
    let lock = out.with_extension("lock");
    let t0 = Instant::now();
    while !std::fs::read_to_string(&lock).is_ok_and(|t| t.trim() == first.id().to_string()) {
        assert!(t0.elapsed() < Duration::from_secs(60), "no lock file");
        std::thread::sleep(Duration::from_millis(10));
    }
    let second = pegrl().args(&args).output().unwrap();
    let err = stderr(&second);
    assert_eq!(second.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains(&format!(
            "run.mpk is in use by another training (pid {})",
            first.id()
        )),
        "{err}"
    );

    // Past the first checkpoint, stop it.
    let (done, err) = interrupt_after_first_checkpoint(first, &out);
    assert_eq!(done.status.code(), Some(130), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("interrupted by SIGINT at step"), "{err}");
    assert!(err.contains("--resume"), "{err}");
    let step = assert_consistent(&out);
    let resume_cmd = err.split("continue with: ").nth(1).unwrap();
    assert!(
        resume_cmd.contains(&out.display().to_string()),
        "{resume_cmd}"
    );

    // It continues from that step, as the line says.
    let mut resumed = tiny_train_args(&out, &config, step + 100, 200);
    resumed.push("--resume".into());
    let o = pegrl().args(&resumed).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(assert_consistent(&out), step + 100);
    assert_log_never_repeats(&out.with_extension("csv"));
}

/// A critic learning rate of 1e30 (issue 13, item 6, there with the actor's: its weights
/// then grow huge but stay finite in a short run): the run stops at the update that went
/// non-finite, exits 3, says which quantity and which checkpoint is kept; that one evaluates.
#[test]
fn a_diverging_run_stops_and_keeps_the_last_good_checkpoint() {
    let dir = tmp_dir("nan");
    let config = dir.join("diverge.toml");
    std::fs::write(
        &config,
        format!("{}critic_lr = 1e30\n", crate::cli_support::TINY_SAC),
    )
    .unwrap();
    let out = dir.join("run.mpk");
    // Learning starts after the demonstration episode and 50 random steps.
    let args = tiny_train_args(&out, &config, 2000, 20);
    let o = pegrl().args(&args).output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("training diverged at step"), "{err}");
    assert!(err.contains("the last good checkpoint set (step"), "{err}");
    let kept = assert_consistent(&out);
    let step: u64 = err
        .split("diverged at step ")
        .nth(1)
        .and_then(|r| r.split(':').next())
        .unwrap()
        .parse()
        .unwrap();
    assert!(kept < step, "kept {kept}, diverged at {step}");
    let e = pegrl()
        .args([
            "eval",
            "--model",
            &out.display().to_string(),
            "--episodes",
            "1",
        ])
        .output()
        .unwrap();
    assert!(e.status.success(), "{}", stderr(&e));
}

/// The evaluation cell at a 2 Hz control step with one substep: unstable from its first step.
/// The force limit is lifted so that the protective stop does not end episodes before the
/// physics blows up.
fn unstable_task_text() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/task.toml"))
        .unwrap()
        .replace("control_hz = 60.0", "control_hz = 2.0")
        .replace("substeps = 10 ", "substeps = 1 ")
        .replace("force_limit = 50.0", "force_limit = 1e30")
}

/// MuJoCo's warnings of an unstable simulation (a 2 Hz control step) neither reach the
/// terminal nor write `MUJOCO_LOG.TXT` into the working directory; the episodes end unstable.
#[test]
fn mujoco_warnings_stay_out_of_the_terminal_and_the_working_directory() {
    let dir = tmp_dir("mjlog");
    let task = dir.join("unstable.toml");
    std::fs::write(&task, unstable_task_text()).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_pegrl"))
        .current_dir(&dir)
        .args(["eval", "--policy", "straight", "--episodes", "2", "--json"])
        .args(["--task", &task.display().to_string()])
        .output()
        .unwrap();
    let err = stderr(&o);
    assert!(!err.to_lowercase().contains("warning"), "{err}");
    assert!(!dir.join("MUJOCO_LOG.TXT").exists());
    if o.status.success() {
        let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(report["unstable"].as_u64(), Some(2), "{report}");
    } else {
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
    }
}

/// A training log notes MuJoCo's warnings where they were raised: a training episode's after
/// its row, an evaluation's after the evaluation's row, never one counted into the other.
#[test]
fn a_training_log_notes_the_warnings_of_episodes_and_evaluations_apart() {
    let dir = tmp_dir("mjlog-train");
    let task = dir.join("unstable.toml");
    std::fs::write(&task, unstable_task_text()).unwrap();
    let out = dir.join("run.mpk");
    let o = pegrl()
        .args([
            "train",
            "--robot",
            "ur5e",
            "--steps",
            "120",
            "--eval-every",
            "60",
        ])
        .args(["--eval-episodes", "2", "--demos", "0", "--quiet"])
        .args(["--task", &task.display().to_string()])
        .args(["--out", &out.display().to_string()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let log = std::fs::read_to_string(out.with_extension("csv")).unwrap();
    let rows: Vec<&str> = log.lines().collect();
    let mut notes_of_eval = 0;
    for (i, row) in rows
        .iter()
        .enumerate()
        .filter(|(_, r)| r.starts_with("warning,"))
    {
        let previous = rows[i - 1];
        match row
            .split(" evaluation;")
            .next()
            .and_then(|s| s.split("in the ").nth(1))
        {
            Some(kind) => {
                assert!(
                    previous.starts_with(&format!("{kind},")),
                    "{previous}\n{row}"
                );
                notes_of_eval += usize::from(kind == "eval");
            }
            None => {
                assert!(previous.starts_with("episode,"), "{previous}\n{row}");
                // One unstable step per episode: one warning, none carried over.
                assert!(row.contains("MuJoCo warned 1 times;"), "{row}");
            }
        }
    }
    let evaluations = rows.iter().filter(|r| r.starts_with("eval,")).count();
    assert!(evaluations >= 2, "{log}");
    assert_eq!(notes_of_eval, evaluations, "{log}");
}

/// The windows between the renames of a save, composed by hand from two saved sets: the
/// checkpoint of the first with the second's buffer in place (or none), the first's kept as
/// `.prev`. The resume takes the buffer the checkpoint names and rolls it back into place.
#[test]
fn a_set_cut_between_its_renames_restores_the_buffer_its_checkpoint_names() {
    use pegrl::sac::checkpoint::CheckpointInfo;
    use pegrl::sac::{Backend, ReplayBuffer, SacAgent, Transition};
    use pegrl::study::run_files::SetState;

    let dir = tmp_dir("windows");
    let agent = SacAgent::<Backend>::new(
        crate::sac_agent::small_config(),
        3,
        2,
        1,
        &Default::default(),
    )
    .unwrap();
    let mut buffer = ReplayBuffer::new(100, 3, 2).unwrap();
    let demos = ReplayBuffer::new(10, 3, 2).unwrap();
    let save = |name: &str, buffer: &ReplayBuffer, steps: u64| {
        let files = RunFiles::new(&dir.join(name).join("run.mpk"), None).unwrap();
        std::fs::create_dir_all(dir.join(name)).unwrap();
        std::fs::write(&files.log, "kind\n").unwrap();
        let info = CheckpointInfo {
            env_name: "toy".into(),
            env_steps: steps,
            task_config: String::new(),
            recipe: None,
            random_until: None,
        };
        files
            .save_set(
                &agent,
                &info,
                buffer,
                &demos,
                Some(5),
                &mut SetState::default(),
            )
            .unwrap();
        files
    };
    let push = |b: &mut ReplayBuffer, k: f32| {
        b.push(Transition {
            obs: &[k; 3],
            action: &[0.5; 2],
            reward: k,
            next_obs: &[k; 3],
            terminated: false,
            truncated: false,
        })
    };
    for k in 0..10 {
        push(&mut buffer, k as f32);
    }
    let old = save("old", &buffer, 10);
    for k in 10..15 {
        push(&mut buffer, k as f32);
    }
    let new = save("new", &buffer, 15);
    for (case, new_in_place) in [("renamed", true), ("kept only", false)] {
        let d = dir.join(case);
        std::fs::create_dir_all(&d).unwrap();
        let files = RunFiles::new(&d.join("run.mpk"), None).unwrap();
        std::fs::copy(&old.out, &files.out).unwrap();
        std::fs::copy(&old.log, &files.log).unwrap();
        std::fs::copy(&old.buffer, d.join("run.buffer.prev")).unwrap();
        if new_in_place {
            std::fs::copy(&new.buffer, &files.buffer).unwrap();
        }
        let restored = files
            .restore(&read_meta(&files.out).unwrap(), (3, 2))
            .unwrap();
        assert_eq!(restored.buffer.len(), 10, "{case}");
        assert!(!d.join("run.buffer.prev").exists(), "{case}");
        assert_eq!(
            std::fs::read(&files.buffer).unwrap(),
            std::fs::read(&old.buffer).unwrap()
        );
    }
}

/// A fine-tune stopped by SIGINT prints a command that continues it: without `--init` and
/// `--keep-optimizer`, which a resumed run refuses; run word for word, it does continue.
#[test]
fn a_stopped_fine_tune_prints_a_resume_command_that_runs() {
    let dir = tmp_dir("ft-resume");
    let config = tiny_sac(&dir);
    let init = dir.join("init.mpk");
    let o = pegrl()
        .args(tiny_train_args(&init, &config, 300, 300))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.join("ft.mpk");
    let mut args = tiny_train_args(&out, &config, 100_000, 200);
    let init_arg = init.display().to_string();
    args.extend(["--init".into(), init_arg.clone(), "--keep-optimizer".into()]);
    let (done, err) = interrupt_after_first_checkpoint(spawn(&args), &out);
    assert_eq!(done.status.code(), Some(130), "{err}");
    let step = assert_consistent(&out);
    let resume = err.split("continue with: ").nth(1).unwrap();
    assert!(
        !resume.contains("--init") && !resume.contains("--keep-optimizer"),
        "{resume}"
    );
    // The printed words (plain paths here, no quoting), with a nearer end.
    let mut words: Vec<String> = resume.split(' ').skip(1).map(String::from).collect();
    let at = words.iter().position(|w| w == "--steps").unwrap();
    words[at + 1] = (step + 100).to_string();
    let o = pegrl().args(&words).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(assert_consistent(&out), step + 100);
}

/// A reader that closes the pipe before pegrl writes (`pegrl eval | head -0`) ends it by
/// SIGPIPE, quietly: no panic, no backtrace.
#[test]
fn a_closed_stdout_ends_the_process_quietly() {
    use std::os::unix::process::ExitStatusExt;
    let mut child = pegrl()
        .args(["eval", "--policy", "straight", "--episodes", "1"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = stderr(&o);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(
        o.status.signal(),
        Some(libc::SIGPIPE),
        "{:?}: {err}",
        o.status
    );
}
