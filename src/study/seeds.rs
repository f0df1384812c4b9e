//! Several seeds per recipe (`pegrl study --train --seeds 0,1,2 --jobs 2`): every (recipe,
//! seed) is an independent `pegrl train` process, at most `jobs` at once, a fine-tuning run
//! started when its seed's run of the recipe it starts from has finished. Rerunning the
//! command resumes every unfinished run (a finished one resumes to no steps at all).
//!
//! The layout is fixed, so that any scheduler can run the same commands
//! (`deploy/slurm/`): run `NAME` of seed `S` is `DIR/seedS/NAME.mpk` with its
//! `NAME.best.mpk` (the agent kept by validation), `NAME.csv` (the log) and `NAME.log` (the
//! process's output); a fine-tuning run starts from `DIR/seedS/<init>.best.mpk`.

use std::fs::OpenOptions;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use crate::error::{Error, Result};
use crate::study::plots::read_training_csv;
use crate::study::recipe::Recipe;
use crate::study::train::best_path;

/// How often the scheduler prints where its running runs are.
const STATUS_EVERY: Duration = Duration::from_secs(300);

/// One (recipe, seed) run of a seeds study.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedRun {
    /// The recipe's file stem: `ur5e`, `panda`, `panda_from_ur5e`.
    pub name: String,
    pub recipe: PathBuf,
    pub seed: u64,
    /// The run of the same seed whose selected agent this one starts from.
    pub init: Option<String>,
    /// Flags passed on to `pegrl train` (overrides of the recipe).
    pub args: Vec<String>,
}

/// The folder of seed `seed`'s runs.
pub fn seed_dir(dir: &Path, seed: u64) -> PathBuf {
    dir.join(format!("seed{seed}"))
}

impl SeedRun {
    pub fn out(&self, dir: &Path) -> PathBuf {
        seed_dir(dir, self.seed).join(format!("{}.mpk", self.name))
    }

    fn label(&self) -> String {
        format!("{} seed {}", self.name, self.seed)
    }

    /// The `pegrl train` arguments of this run, resuming if its checkpoint set exists.
    pub fn train_args(&self, dir: &Path) -> Vec<String> {
        let out = self.out(dir);
        let mut args: Vec<String> = vec![
            "train".into(),
            "--recipe".into(),
            self.recipe.display().to_string(),
            "--seed".into(),
            self.seed.to_string(),
            "--out".into(),
            out.display().to_string(),
            "--quiet".into(),
        ];
        args.extend(self.args.iter().cloned());
        if out.exists() {
            args.push("--resume".into());
        } else if let Some(init) = &self.init {
            let from = seed_dir(dir, self.seed).join(format!("{init}.mpk"));
            args.extend(["--init".into(), best_path(&from).display().to_string()]);
        }
        args
    }
}

/// Every (recipe, seed): the recipes in order, each fine-tuning recipe after the one its
/// `init` names (by file stem). `args_for` gives each recipe's extra `pegrl train` flags.
pub fn plan(
    recipes: &[PathBuf],
    seeds: &[u64],
    args_for: &dyn Fn(&str) -> Vec<String>,
) -> Result<Vec<SeedRun>> {
    let mut runs = Vec::new();
    let names: Vec<String> = recipes.iter().map(|p| Recipe::name(p)).collect();
    for (path, name) in recipes.iter().zip(&names) {
        let recipe = Recipe::load(path)?;
        let init = recipe.init.as_deref().map(Recipe::name);
        if let Some(init) = &init
            && !names.contains(init)
        {
            return Err(Error::Invalid(format!(
                "recipe {} starts from {init}, which is not among the study's recipes ({})",
                path.display(),
                names.join(", ")
            )));
        }
        for &seed in seeds {
            runs.push(SeedRun {
                name: name.clone(),
                recipe: path.clone(),
                seed,
                init: init.clone(),
                args: args_for(name),
            });
        }
    }
    Ok(runs)
}

#[derive(Debug)]
enum State {
    Waiting,
    Running(Child, Instant),
    Finished,
    Failed(String),
}

/// Run `runs` as child processes of `exe` (the `pegrl` binary), at most `jobs` at once. `stop` (set by
/// SIGINT/SIGTERM) is passed on to the running children as SIGTERM, so each writes a
/// complete checkpoint set; no new run starts after it.
pub fn run_all(
    runs: &[SeedRun],
    dir: &Path,
    jobs: usize,
    exe: &Path,
    stop: Option<&Arc<AtomicUsize>>,
) -> Result<()> {
    let mut states: Vec<State> = runs.iter().map(|_| State::Waiting).collect();
    let (mut last_status, mut forwarded) = (Instant::now(), false);
    loop {
        reap(runs, &mut states);
        let stopping = stop.is_some_and(|s| s.load(Ordering::SeqCst) != 0);
        if stopping && !forwarded {
            forward_stop(&mut states);
            forwarded = true;
        }
        if !stopping {
            start_ready(runs, &mut states, dir, jobs, exe)?;
        }
        let running = states.iter().any(|s| matches!(s, State::Running(..)));
        if !running && (stopping || !states.iter().any(|s| matches!(s, State::Waiting))) {
            break;
        }
        if last_status.elapsed() >= STATUS_EVERY {
            print_status(runs, &states, dir);
            last_status = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    summarize(runs, &states, dir)
}

/// Collect finished children.
fn reap(runs: &[SeedRun], states: &mut [State]) {
    for (run, state) in runs.iter().zip(states.iter_mut()) {
        let State::Running(child, started) = state else {
            continue;
        };
        let minutes = started.elapsed().as_secs_f64() / 60.0;
        match child.try_wait() {
            Ok(None) => {}
            Ok(Some(status)) if status.success() => {
                eprintln!("{}: finished ({minutes:.0} min)", run.label());
                *state = State::Finished;
            }
            Ok(Some(status)) => {
                eprintln!("{}: stopped, {status} ({minutes:.0} min)", run.label());
                *state = State::Failed(status.to_string());
            }
            Err(e) => *state = State::Failed(e.to_string()),
        }
    }
}

/// Start waiting runs whose dependency finished, up to `jobs` running; a run whose
/// dependency failed fails too.
fn start_ready(
    runs: &[SeedRun],
    states: &mut [State],
    dir: &Path,
    jobs: usize,
    exe: &Path,
) -> Result<()> {
    for i in 0..runs.len() {
        let running = states
            .iter()
            .filter(|s| matches!(s, State::Running(..)))
            .count();
        if running >= jobs {
            break;
        }
        if !matches!(states[i], State::Waiting) {
            continue;
        }
        let dependency = runs[i].init.as_ref().and_then(|init| {
            runs.iter()
                .position(|r| &r.name == init && r.seed == runs[i].seed)
        });
        match dependency.map(|d| &states[d]) {
            Some(State::Waiting | State::Running(..)) => continue,
            Some(State::Failed(_)) => {
                eprintln!(
                    "{}: not started, its initial agent's run failed",
                    runs[i].label()
                );
                states[i] = State::Failed("initial agent's run failed".into());
            }
            Some(State::Finished) | None => {
                states[i] = State::Running(spawn(&runs[i], dir, exe)?, Instant::now());
            }
        }
    }
    Ok(())
}

fn spawn(run: &SeedRun, dir: &Path, exe: &Path) -> Result<Child> {
    let out = run.out(dir);
    let folder = seed_dir(dir, run.seed);
    std::fs::create_dir_all(&folder).map_err(Error::io_at(&folder))?;
    let log_path = out.with_extension("log");
    let log = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .map_err(Error::io_at(&log_path))?;
    let err = log.try_clone().map_err(Error::io_at(&log_path))?;
    let args = run.train_args(dir);
    eprintln!(
        "{}: started (output in {}): pegrl {}",
        run.label(),
        log_path.display(),
        args.join(" ")
    );
    Command::new(exe)
        .args(&args)
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err)
        .spawn()
        .map_err(Error::io_at(exe))
}

/// SIGTERM to every running child: each finishes its step and saves a complete set.
fn forward_stop(states: &mut [State]) {
    for state in states.iter_mut() {
        if let State::Running(child, _) = state {
            // SAFETY: kill(2) with a child's pid and a valid signal number has no memory effects.
            unsafe {
                libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
            }
        }
    }
    eprintln!("stopping: the running trainings save their checkpoint sets");
}

fn print_status(runs: &[SeedRun], states: &[State], dir: &Path) {
    for (run, state) in runs.iter().zip(states) {
        if let State::Running(..) = state {
            eprintln!("{}: {}", run.label(), progress(run, dir));
        }
    }
}

/// "step 35000, last evaluation 85 %" from the run's log.
fn progress(run: &SeedRun, dir: &Path) -> String {
    match read_training_csv(&run.out(dir).with_extension("csv"), &run.name) {
        Ok(c) => match c.judged().last() {
            Some(&(step, pct)) => format!(
                "step {:.0}, evaluation at {step:.0}: {pct:.0} %",
                c.last_step()
            ),
            None => format!("step {:.0}", c.last_step()),
        },
        Err(_) => "starting".into(),
    }
}

/// Ok when every run finished; otherwise the runs that did not, and how to go on.
fn summarize(runs: &[SeedRun], states: &[State], dir: &Path) -> Result<()> {
    let unfinished: Vec<String> = runs
        .iter()
        .zip(states)
        .filter_map(|(run, state)| match state {
            State::Finished => None,
            State::Failed(why) => Some(format!(
                "{} ({why}; see {})",
                run.label(),
                run.out(dir).with_extension("log").display()
            )),
            _ => Some(format!("{} (not started)", run.label())),
        })
        .collect();
    if unfinished.is_empty() {
        return Ok(());
    }
    Err(Error::Invalid(format!(
        "{} of {} runs did not finish: {}; the same command resumes them",
        unfinished.len(),
        runs.len(),
        unfinished.join(", ")
    )))
}
