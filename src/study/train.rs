//! The training loop: SAC on any [`Environment`] with random warm-up, periodic deterministic
//! evaluation, a CSV log, periodic checkpoint sets, fine-tuning from a checkpoint and resume.
//!
//! Follows SB3 `common/off_policy_algorithm.py` (`collect_rollouts`, `_store_transition`):
//! one env step, store `(s, a, r, s', terminated, truncated)`, then `gradient_steps` updates once
//! past `learning_starts`. Evaluation uses the same environment, so it runs at the next episode
//! boundary after it falls due, never in the middle of a training episode.
//!
//! Nothing corrupts a run (issue 13): it holds the lock on its `--out` for its whole life, its
//! files are written as one consistent set (`run_files.rs`), a resume refuses another robot or
//! task, a missing or foreign part, every loss is checked after every update and every
//! parameter before every checkpoint (a NaN stops the run at that step, the last good set
//! kept), and a stop flag (set by SIGINT/SIGTERM in the CLI) ends the run after the current
//! step with a complete set.

use std::collections::VecDeque;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::eval::{EvalReport, evaluate, validate};
use super::pick::{Front, Validation};
use super::recipe::{
    Recipe, demo_episodes_error, demo_noise_error, gentlest_within_error, stored_number,
    stored_step, validation_episodes_error,
};
use super::run_files::{RunFiles, SetState};
use crate::config::ObservationConfig;
use crate::durable::RunLock;
use crate::env::{Environment, Outcome, Policy, Step};
use crate::error::{Error, Result, signal_name};
use crate::sac::checkpoint::{CheckpointInfo, CheckpointMeta, read_meta};
use crate::sac::{
    Backend, Batch, Deterministic, LoadOptions, OnlineMean, ReplayBuffer, SacAgent, SacConfig,
    Transition, UpdateStats,
};
use crate::sim::task::OBSERVATION_SIZE;
use crate::study::escape::StallEscape;

/// Transitions reserved per demonstration episode (the arms' episodes end by 200).
const DEMO_EPISODE_CAPACITY: usize = 1000;
/// Smallest cloning store of a run with self-imitation (`clone_successes_below`), in
/// transitions: about 600 insertions of the shipped agents' length.
const SUCCESS_STORE_CAPACITY: usize = 50_000;

/// Options of one training run.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// Total environment steps of the agent at the end of the run (a resumed run continues
    /// from its checkpoint's count up to this).
    pub steps: u64,
    pub seed: u64,
    /// Checkpoint path (written every `checkpoint_every` steps and at the end). `None`: no file.
    pub out: Option<PathBuf>,
    /// CSV log path; `None` with `out` set means `out` with extension `.csv`.
    pub log: Option<PathBuf>,
    /// Deterministic evaluation every this many steps (0: only at the end).
    pub eval_every: u64,
    /// Number of fixed starts per evaluation.
    pub eval_episodes: usize,
    /// Peg-in-hole runs only (the escape reads the goal error and the force from the
    /// observation): its scales, to also evaluate the deterministic policy with the stall
    /// escape ([`crate::study::escape`]) on the same starts: "eval_cell_escape" rows in the
    /// judged cell (the evaluation cell, or the training one for a run that trains in it),
    /// "eval_escape" rows in the training task's nominal cell when that is another. Its noise
    /// is its own, so the run learns the same either way.
    pub eval_escape: Option<ObservationConfig>,
    /// Checkpoint every this many steps (0: only at the end).
    pub checkpoint_every: u64,
    /// Start from this checkpoint's weights (fine-tuning): no random warm-up, fresh buffer.
    pub init: Option<PathBuf>,
    /// With `init`: keep the checkpoint's optimizer moments instead of fresh ones.
    pub keep_optimizer: bool,
    /// Continue the run saved at `out` (weights, optimizer, step count); append to the log.
    pub resume: bool,
    /// Name stored in checkpoints (robot or task).
    pub env_name: String,
    /// Opaque task configuration stored in checkpoints.
    pub task_config: String,
    /// The run's recipe (TOML text), stored in checkpoints; `None` for a run without one.
    pub recipe: Option<String>,
    /// Show an indicatif progress bar.
    pub progress: bool,
    /// Not on resume: episodes of the demonstrator (see [`train_with_demonstrator`]) put in
    /// their own buffer before the first step. They count as environment steps.
    pub demo_episodes: usize,
    /// Standard deviation of the Gaussian noise added to each demonstrated action component.
    pub demo_noise: f32,
    /// Validation episodes per periodic evaluation when `keep_best`; `None`: `eval_episodes`.
    pub validation_episodes: Option<usize>,
    /// At each periodic evaluation also run validation episodes (fixed
    /// training-distribution starts, not the test starts) and keep the agent that did best
    /// there as `<out>.best.mpk` (success within 2 points of the run's best ties, then fewer
    /// steps: [`crate::study::pick`]). SB3's EvalCallback keeps a best model the same way;
    /// SAC's evaluation success swings by tens of points between checkpoints here.
    pub keep_best: bool,
    /// Gradient steps taken at env steps up to this one update the critics only (actor and
    /// entropy coefficient frozen). For fine-tuning: the other robot's critic is fitted to the
    /// new robot before it steers the actor (and filters the demonstrations to clone).
    pub critic_only_until: u64,
    /// Transitions of env steps before this one are stored without the price of contact
    /// force (`Step::force_cost`); 0: every transition carries it.
    pub force_price_from: u64,
    /// Env steps after `critic_only_until` over which the actor's learning rate rises
    /// linearly from 0 to its full value ([`actor_lr_scale`]); 0: full from the start.
    pub actor_warmup: u64,
    /// The pick keeps the gentlest agent within this many mean validation steps of the
    /// fastest (`Recipe::pick_gentlest_within`; 0: the fastest).
    pub pick_gentlest_within: f64,
    /// The validations' collision reflex (`Recipe::validation_reflex_force`; 0: the training
    /// task's own). The caller builds that cell ([`JudgingCells::validation`]); the run checks
    /// a resume against it.
    pub validation_reflex_force: f64,
    /// With `resume`: continue even if `env_name` or `task_config` differ from the
    /// checkpoint's (otherwise refused, naming the stored values).
    pub accept_changes: bool,
    /// Set to a signal number (SIGINT, SIGTERM) to stop after the current step with a
    /// complete checkpoint set; the run then returns [`Error::Interrupted`].
    pub stop: Option<Arc<AtomicUsize>>,
}

/// The share of `actor_lr` an actor update at env step `step` takes: rising linearly from
/// 0 after `actor_from` to 1 at `actor_from + warmup` (1 throughout without a warm-up).
pub fn actor_lr_scale(step: u64, actor_from: u64, warmup: u64) -> f64 {
    if warmup == 0 {
        return 1.0;
    }
    (step.saturating_sub(actor_from) as f64 / warmup as f64).min(1.0)
}

/// The reward a training step learns from: the step's own, without its price of contact force
/// before `force_price_from`.
fn training_reward(s: &Step, step: u64, force_price_from: u64) -> f32 {
    if step < force_price_from {
        s.reward - s.force_cost
    } else {
        s.reward
    }
}

/// The transition of one environment step from `obs` with `action` learning from `reward`
/// (SB3 `_store_transition`).
fn transition<'a>(obs: &'a [f32], action: &'a [f32], s: &'a Step, reward: f32) -> Transition<'a> {
    Transition {
        obs,
        action,
        reward,
        next_obs: &s.observation,
        terminated: s.terminated,
        truncated: s.truncated,
    }
}

/// Seed of the first validation start (`validate`); far from any training seed's stream.
pub const VALIDATION_SEED: u64 = 0x5EED_0000_0000;

/// The run's pick and the agents that could still become it ([`crate::study::pick`]),
/// kept beside the best checkpoint so a resumed run goes on choosing the same way. The pick's
/// own fields come first: earlier records hold only those.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BestRecord {
    #[serde(flatten)]
    pub pick: Validation,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub front: Option<Front>,
}

/// Where the best agent of a run is kept.
pub fn best_path(out: &Path) -> PathBuf {
    out.with_extension("best.mpk")
}

impl TrainOptions {
    /// A run of `steps` with the default recipe's intervals and demonstrations.
    pub fn new(steps: u64, seed: u64) -> Self {
        Self::from_recipe(&Recipe {
            steps,
            seed,
            ..Recipe::default()
        })
    }

    /// The options `recipe` fixes (its `init` included); the files, the environment's name
    /// and task text are the caller's.
    pub fn from_recipe(recipe: &Recipe) -> Self {
        Self {
            steps: recipe.steps,
            seed: recipe.seed,
            out: None,
            log: None,
            eval_every: recipe.eval_every,
            eval_episodes: recipe.eval_episodes,
            eval_escape: None,
            validation_episodes: recipe.validation_episodes,
            checkpoint_every: recipe.checkpoint_every,
            init: recipe.init.clone(),
            keep_optimizer: false,
            resume: false,
            env_name: String::new(),
            task_config: String::new(),
            recipe: None,
            progress: true,
            demo_episodes: recipe.demo_episodes,
            demo_noise: recipe.demo_noise as f32,
            keep_best: false,
            critic_only_until: recipe.critic_only_until,
            force_price_from: recipe.force_price_from,
            actor_warmup: recipe.actor_warmup,
            pick_gentlest_within: recipe.pick_gentlest_within,
            validation_reflex_force: recipe.validation_reflex_force,
            accept_changes: false,
            stop: None,
        }
    }

    /// The signal that asked the run to stop, if any.
    fn stop_signal(&self) -> Option<i32> {
        let signal = self.stop.as_ref()?.load(Ordering::SeqCst);
        (signal != 0).then_some(signal as i32)
    }
}

/// What a run produced.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainSummary {
    /// Agent's total env steps at the end.
    pub steps: u64,
    /// Steps taken in this run.
    pub run_steps: u64,
    pub episodes: u64,
    pub steps_per_second: f64,
    pub final_eval: EvalReport,
    pub evaluations: Vec<(u64, EvalReport)>,
    pub checkpoint: Option<PathBuf>,
    pub last_update: Option<UpdateStats>,
}

const CSV_HEADER: &str = "kind,step,episode,episode_return,episode_length,success,outcome,critic_loss,actor_loss,alpha,steps_per_s,eval_success_pct,eval_mean_steps,eval_mean_return";
const CSV_COLUMNS: usize = 14;

/// The run's CSV log; knows its length, which a checkpoint records.
struct CsvLog {
    path: PathBuf,
    file: BufWriter<File>,
    bytes: u64,
}

impl CsvLog {
    fn open(path: &Path, append: bool) -> Result<Self> {
        let io = |source| Error::Write {
            path: path.to_path_buf(),
            source,
        };
        if let Some(dir) = path.parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let file = if append {
            OpenOptions::new()
                .create(true)
                .append(true)
                .open(path)
                .map_err(io)?
        } else {
            File::create(path).map_err(io)?
        };
        let bytes = file.metadata().map_err(io)?.len();
        let mut log = Self {
            path: path.to_path_buf(),
            file: BufWriter::new(file),
            bytes,
        };
        if bytes == 0 {
            log.line(CSV_HEADER)?;
        }
        Ok(log)
    }

    /// The episode count the log has reached (its largest `episode` entry), where a resumed
    /// run goes on counting; 0 for an empty or unreadable log.
    fn episodes_so_far(&self) -> u64 {
        std::fs::read_to_string(&self.path).map_or(0, |text| last_episode(&text))
    }

    fn line(&mut self, s: &str) -> Result<()> {
        self.bytes += s.len() as u64 + 1;
        writeln!(self.file, "{s}")
            .and_then(|_| self.file.flush())
            .map_err(|source| Error::Write {
                path: self.path.clone(),
                source,
            })
    }

    /// A row with `kind`, `step`, `episode` and free text in the `outcome` column.
    fn note(&mut self, kind: &str, step: u64, episode: u64, text: &str) -> Result<()> {
        let text: String = text
            .chars()
            .map(|c| if c == ',' || c.is_control() { ' ' } else { c })
            .collect();
        let empty = ",".repeat(CSV_COLUMNS - 7);
        self.line(&format!("{kind},{step},{episode},,,,{text}{empty}"))
    }

    /// fsync, so the length a checkpoint records is on disk before the checkpoint is.
    fn sync(&mut self) -> Result<u64> {
        self.file
            .flush()
            .and_then(|_| self.file.get_ref().sync_data())
            .map_err(|source| Error::Write {
                path: self.path.clone(),
                source,
            })?;
        Ok(self.bytes)
    }
}

fn outcome_name(o: Option<Outcome>) -> &'static str {
    match o {
        Some(Outcome::Success) => "success",
        Some(Outcome::Collision) => "collision",
        Some(Outcome::Timeout) => "timeout",
        Some(Outcome::Unstable) => "unstable",
        None => "",
    }
}

/// Train a SAC agent on `env` with `config` (ignored for network sizes when resuming or
/// fine-tuning: those come from the checkpoint; learning rates etc. are taken from `config`).
pub fn train(
    env: &mut dyn Environment,
    config: &SacConfig,
    opts: &TrainOptions,
) -> Result<TrainSummary> {
    train_with_demonstrator(env, config, opts, None, JudgingCells::default())
}

/// The environments a run judges its agent in besides the training one (each `None`: the
/// training environment alone).
#[derive(Default)]
pub struct JudgingCells<'a> {
    /// The evaluation cell, when it is not the training one ("eval_cell" rows).
    pub eval: Option<&'a mut (dyn Environment + 'a)>,
    /// The validations' cells (the pick), when they are not the training environment's.
    pub validation: Option<&'a mut (dyn Environment + 'a)>,
}

/// [`train`], seeding the replay buffer of a run from scratch with `opts.demo_episodes`
/// episodes of `demonstrator` (noisy actions, stored like any other transition; SAC is
/// off-policy, so it learns from them as from its own). Without them the agent must stumble on
/// the hole by chance before the success bonus reaches its critic: without them no run
/// inserted once in 150k steps (docs/experiments.md). Fine-tuned runs take them too (on the new robot, so
/// scratch and fine-tuned runs see the same demonstrations and differ only in the initial
/// agent); resumed runs take none, their demonstrations are reloaded from `<out>.demos`.
///
/// With `cells.eval`, every periodic and the final evaluation also run the deterministic
/// policy on that environment's fixed starts ("eval_cell" rows): the cell the agent is judged
/// in, when it is not the one it trains in. With `cells.validation`, the validations run there
/// instead of in `env`. Neither draws from the run's random numbers, so the run learns the
/// same either way.
pub fn train_with_demonstrator<'a>(
    env: &mut dyn Environment,
    config: &SacConfig,
    opts: &'a TrainOptions,
    demonstrator: Option<&mut dyn Policy>,
    cells: JudgingCells<'a>,
) -> Result<TrainSummary> {
    check_options(env, config, opts)?;
    if let Some(cell) = &cells.eval {
        check_judging_cell(env, &**cell, "evaluation cell")?;
        check_eval_starts(&**cell, opts)?;
    }
    if let Some(cell) = &cells.validation {
        check_judging_cell(env, &**cell, "validation cell")?;
    }
    let files = match &opts.out {
        Some(out) => Some(RunFiles::new(out, opts.log.clone())?),
        None => None,
    };
    // Held until this function returns, whatever the outcome.
    let _lock = match &files {
        Some(f) => Some(prepare_files(f, opts)?),
        None => None,
    };
    let mut run = Run::open(env, config, opts, files)?;
    run.cells = cells;
    run.demonstrate(env, demonstrator)?;
    run.learn(env)?;
    run.finish(env)
}

/// Options checked before anything is opened: each error names the flag it comes from.
fn check_options(env: &dyn Environment, config: &SacConfig, opts: &TrainOptions) -> Result<()> {
    config.validate()?;
    if opts.eval_episodes == 0 || opts.eval_episodes > env.eval_starts() {
        return Err(Error::Invalid(format!(
            "eval_episodes {} must be in 1..={} (the environment's fixed starts)",
            opts.eval_episodes,
            env.eval_starts()
        )));
    }
    if let Some(e) = gentlest_within_error(opts.pick_gentlest_within) {
        return Err(Error::Invalid(format!("pick_gentlest_within {e}")));
    }
    if let Some(e) = opts.validation_episodes.and_then(validation_episodes_error) {
        return Err(Error::Invalid(format!("validation_episodes {e}")));
    }
    if let (Some(init), Some(out)) = (&opts.init, &opts.out)
        && (init == out
            || (out.exists()
                && std::fs::canonicalize(init).ok() == std::fs::canonicalize(out).ok()))
    {
        return Err(Error::Invalid(format!(
            "--init {} and --out are the same file; fine-tuning never overwrites its input",
            init.display()
        )));
    }
    if opts.resume && opts.init.is_some() {
        return Err(Error::Invalid("resume and init cannot be combined".into()));
    }
    // The escape reads the goal error and the force from a peg-in-hole observation (with or
    // without the time after them).
    let peg_sizes = OBSERVATION_SIZE..=OBSERVATION_SIZE + 1;
    if opts.eval_escape.is_some() && !peg_sizes.contains(&env.observation_size()) {
        return Err(Error::Invalid(format!(
            "the stall escape needs a peg-in-hole environment (observations of {OBSERVATION_SIZE}), not one of {}",
            env.observation_size()
        )));
    }
    if opts.resume && opts.out.is_none() {
        return Err(Error::Invalid(
            "resume needs the checkpoint path (out)".into(),
        ));
    }
    if opts.keep_optimizer && opts.init.is_none() {
        return Err(Error::Invalid(
            "--keep-optimizer keeps the optimizer of --init's checkpoint; it needs --init".into(),
        ));
    }
    if let Some(e) = demo_episodes_error(opts.demo_episodes) {
        return Err(Error::Invalid(format!("--demos {e}")));
    }
    if let Some(e) = demo_noise_error(opts.demo_noise) {
        return Err(Error::Invalid(format!("--demo-noise {e}")));
    }
    Ok(())
}

/// An error of the evaluation cell, said to be one.
pub fn in_eval_cell(e: Error) -> Error {
    Error::Invalid(format!("evaluation cell: {e}"))
}

/// A cell the agent is judged in (named `what` in the error) must take the training
/// environment's observations and actions.
fn check_judging_cell(env: &dyn Environment, cell: &dyn Environment, what: &str) -> Result<()> {
    let (train, judged) = (
        (env.observation_size(), env.action_size()),
        (cell.observation_size(), cell.action_size()),
    );
    if train != judged {
        return Err(Error::Invalid(format!(
            "the {what}'s (observations, actions) {judged:?} differ from the training environment's {train:?}"
        )));
    }
    Ok(())
}

/// The periodic evaluations in the evaluation cell run its first `eval_episodes` fixed starts.
fn check_eval_starts(cell: &dyn Environment, opts: &TrainOptions) -> Result<()> {
    if opts.eval_episodes > cell.eval_starts() {
        return Err(Error::Invalid(format!(
            "eval_episodes {} must be in 1..={} (the evaluation cell's fixed starts)",
            opts.eval_episodes,
            cell.eval_starts()
        )));
    }
    Ok(())
}

/// Lock the run, remove what killed processes left, and check that `out` exists exactly when
/// resuming (after the lock: checked before it, two runs could both see no file).
fn prepare_files(files: &RunFiles, opts: &TrainOptions) -> Result<RunLock> {
    let lock = files.lock()?;
    files.remove_stale_partials()?;
    let exists = files.out.exists();
    if opts.resume && !exists {
        return Err(Error::Invalid(format!(
            "nothing to resume: {} does not exist",
            files.out.display()
        )));
    }
    if !opts.resume && exists {
        return Err(Error::Invalid(format!(
            "{} exists: pass --resume to continue it, or choose another --out",
            files.out.display()
        )));
    }
    if !opts.resume {
        files.remove_orphans()?;
    }
    Ok(lock)
}

/// A resumed run must continue on the robot and task its checkpoint was trained on.
fn check_same_run(meta: &CheckpointMeta, opts: &TrainOptions, out: &Path) -> Result<()> {
    if opts.accept_changes {
        return Ok(());
    }
    let hint = "pass --accept-changes to continue it anyway";
    if meta.env_name != opts.env_name {
        return Err(Error::Invalid(format!(
            "cannot resume: {} was trained on '{}', not '{}' ({hint})",
            out.display(),
            meta.env_name,
            opts.env_name
        )));
    }
    let (stored, given) = (
        canonical_task(&meta.task_config),
        canonical_task(&opts.task_config),
    );
    if let Some(diff) = first_difference(&stored, &given) {
        return Err(Error::Invalid(format!(
            "cannot resume: the task differs from the one {} was trained with: {diff} ({hint})",
            out.display()
        )));
    }
    if let Some(diff) = schedule_difference(meta.recipe.as_deref(), opts) {
        return Err(Error::Invalid(format!(
            "cannot resume: the schedule differs from the one {} was trained with: {diff} ({hint})",
            out.display()
        )));
    }
    let table = meta
        .recipe
        .as_deref()
        .and_then(|s| toml::from_str::<toml::Table>(s).ok());
    // The front of one rule or validation may have dropped the agent the other would pick.
    for (key, given) in [
        ("pick_gentlest_within", opts.pick_gentlest_within),
        ("validation_reflex_force", opts.validation_reflex_force),
    ] {
        let stored = stored_number(table.as_ref(), key);
        if stored != given {
            return Err(Error::Invalid(format!(
                "cannot resume: the pick differs from the one {} was trained with: \
                 {key}: {stored} stored, {given} given ({hint})",
                out.display(),
            )));
        }
    }
    Ok(())
}

/// The first learning-schedule step that differs between a stored recipe and the run's
/// options, as "force_price_from: 15000 stored, 0 given"; `None` without a stored recipe.
/// Changed mid-run, either would relabel steps already taken under the other value.
fn schedule_difference(stored: Option<&str>, opts: &TrainOptions) -> Option<String> {
    let table = toml::from_str::<toml::Table>(stored?).ok()?;
    [
        ("critic_only_until", opts.critic_only_until),
        ("force_price_from", opts.force_price_from),
        ("actor_warmup", opts.actor_warmup),
    ]
    .into_iter()
    .find_map(|(key, given)| {
        let stored = stored_step(Some(&table), key);
        (stored != given).then(|| format!("{key}: {stored} stored, {given} given"))
    })
}

/// A task text as this build writes it, when it is one: a run recorded before an optional
/// key existed (e.g. `reward.step_cost`) reads as that key at its default, not as a change.
fn canonical_task(text: &str) -> String {
    toml::from_str::<crate::config::TaskConfig>(text)
        .ok()
        .and_then(|task| toml::to_string(&task).ok())
        .unwrap_or_else(|| text.to_string())
}

/// The first key at which two TOML documents differ, as "physics.substeps: 10 stored, 20
/// given"; `None` when equal. Texts that are not TOML are compared as text.
fn first_difference(stored: &str, given: &str) -> Option<String> {
    fn walk(key: &str, a: Option<&toml::Value>, b: Option<&toml::Value>) -> Option<String> {
        let show = |v: Option<&toml::Value>| v.map_or("absent".into(), |v| v.to_string());
        match (a, b) {
            (Some(toml::Value::Table(x)), Some(toml::Value::Table(y))) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                keys.into_iter().find_map(|k| {
                    let path = if key.is_empty() {
                        k.clone()
                    } else {
                        format!("{key}.{k}")
                    };
                    walk(&path, x.get(k), y.get(k))
                })
            }
            (a, b) if a == b => None,
            (a, b) => Some(format!("{key}: {} stored, {} given", show(a), show(b))),
        }
    }
    if stored == given {
        return None;
    }
    match (stored.parse::<toml::Table>(), given.parse::<toml::Table>()) {
        (Ok(a), Ok(b)) => walk("", Some(&a.into()), Some(&b.into())),
        _ => Some("the stored task text differs".into()),
    }
}

/// The state of one training run between its steps.
struct Run<'a> {
    opts: &'a TrainOptions,
    files: Option<RunFiles>,
    agent: SacAgent<Backend>,
    cfg: SacConfig,
    rng: StdRng,
    start_step: u64,
    /// From scratch: random actions for `learning_starts` steps after the demonstrations.
    warmup: bool,
    /// The last step of that random warm-up: set when the demonstrations end, or from the
    /// checkpoint on resume (so a run stopped inside its warm-up finishes it).
    random_until: Option<u64>,
    run_steps: u64,
    buffer: ReplayBuffer,
    demos: ReplayBuffer,
    demo_rows: usize,
    demo_steps: u64,
    log: Option<CsvLog>,
    bar: ProgressBar,
    started: Instant,
    batch: Batch,
    last: Option<UpdateStats>,
    recent: VecDeque<(f64, bool)>,
    evaluations: Vec<(u64, EvalReport)>,
    eval_due: bool,
    episodes: u64,
    random_action: Vec<f32>,
    front: Front,
    set_state: SetState,
    /// Env step of the newest complete checkpoint set on disk.
    last_saved: Option<u64>,
    /// Where the agent is evaluated and validated besides the training environment.
    cells: JudgingCells<'a>,
}

/// The agent a run starts from, its step count, and (resume) its checkpoint's metadata.
struct Start {
    agent: SacAgent<Backend>,
    step: u64,
    warmup: bool,
    meta: Option<CheckpointMeta>,
}

fn load_start(env: &dyn Environment, config: &SacConfig, opts: &TrainOptions) -> Result<Start> {
    let (obs_size, act_size) = (env.observation_size(), env.action_size());
    let device = Default::default();
    let load = |path: &Path, keep: bool| {
        SacAgent::<Backend>::load(
            path,
            &device,
            &LoadOptions {
                expect_observation_size: Some(obs_size),
                expect_action_size: Some(act_size),
                keep_optimizer: keep,
                seed: opts.seed,
            },
        )
    };
    match (&opts.out, opts.resume, &opts.init) {
        (Some(out), true, _) => {
            check_same_run(&read_meta(out)?, opts, out)?;
            let (mut agent, meta) = load(out, true)?;
            agent.set_learning_config(merge_sizes(config, &meta.sac))?;
            let step = meta.env_steps;
            Ok(Start {
                agent,
                step,
                warmup: false,
                meta: Some(meta),
            })
        }
        (_, _, Some(init)) => {
            let (mut agent, _meta) = load(init, opts.keep_optimizer)?;
            agent.set_learning_config(merge_sizes(config, agent.config()))?;
            Ok(Start {
                agent,
                step: 0,
                warmup: false,
                meta: None,
            })
        }
        _ => {
            let agent =
                SacAgent::<Backend>::new(config.clone(), obs_size, act_size, opts.seed, &device)?;
            Ok(Start {
                agent,
                step: 0,
                warmup: true,
                meta: None,
            })
        }
    }
}

fn progress_bar(opts: &TrainOptions, start_step: u64) -> ProgressBar {
    let bar = if opts.progress {
        ProgressBar::new(opts.steps)
    } else {
        ProgressBar::with_draw_target(Some(opts.steps), ProgressDrawTarget::hidden())
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps {per_sec} eta {eta} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(start_step);
    bar
}

/// The replay buffer, the demonstrations and the checkpoint-set state: restored from the run
/// files when resuming, else empty.
fn open_buffers(
    files: Option<&RunFiles>,
    meta: Option<&CheckpointMeta>,
    sizes: (usize, usize),
    capacity: usize,
    cloned_successes: usize,
    opts: &TrainOptions,
) -> Result<(ReplayBuffer, ReplayBuffer, SetState)> {
    let restored = match (files, meta) {
        (Some(f), Some(meta)) => Some(f.restore(meta, sizes)?),
        _ => None,
    };
    let (buffer, demos, set_state) = match restored {
        Some(r) => {
            let mut buffer = r.buffer.resized(capacity)?;
            // The stopped run's last episode ends here: the resumed one resets its env.
            buffer.cut_episode();
            (buffer, r.demos, r.state)
        }
        None => (
            ReplayBuffer::new(capacity, sizes.0, sizes.1)?,
            None,
            SetState::default(),
        ),
    };
    // Demonstrations live apart from the replay so that they can be cloned. With
    // self-imitation the run's own successes follow them, the oldest overwritten when full.
    let demos = match demos {
        Some(d) => d,
        None => ReplayBuffer::new(
            (opts.demo_episodes * DEMO_EPISODE_CAPACITY).max(cloned_successes),
            sizes.0,
            sizes.1,
        )?,
    };
    Ok((buffer, demos, set_state))
}

impl<'a> Run<'a> {
    fn open(
        env: &dyn Environment,
        config: &SacConfig,
        opts: &'a TrainOptions,
        files: Option<RunFiles>,
    ) -> Result<Self> {
        let sizes = (env.observation_size(), env.action_size());
        let Start {
            mut agent,
            step: start_step,
            warmup,
            meta,
        } = load_start(env, config, opts)?;
        let cfg = agent.config().clone();
        // Reseed from seed and step so a resumed run does not replay the first run's noise.
        let rng =
            StdRng::seed_from_u64(opts.seed.wrapping_mul(0x9E37_79B9).wrapping_add(start_step));
        agent.reseed(opts.seed.wrapping_add(start_step).wrapping_add(1));
        let capacity = cfg
            .buffer_size
            .min(opts.steps.max(1) as usize)
            .max(cfg.batch_size);
        let cloned_successes = match cfg.clone_successes_below {
            Some(_) => SUCCESS_STORE_CAPACITY,
            None => 1,
        };
        let (mut buffer, mut demos, set_state) = open_buffers(
            files.as_ref(),
            meta.as_ref(),
            sizes,
            capacity,
            cloned_successes,
            opts,
        )?;
        buffer.set_horizon(cfg.horizon());
        demos.set_horizon(cfg.horizon());
        let log = match &files {
            Some(f) => Some(CsvLog::open(&f.log, opts.resume)?),
            None => opts
                .log
                .as_deref()
                .map(|p| CsvLog::open(p, opts.resume))
                .transpose()?,
        };
        let front = match &files {
            Some(f) if opts.resume && f.best_json.is_file() => {
                resume_front(f, start_step, opts.pick_gentlest_within)?
            }
            _ => Front::new(opts.pick_gentlest_within),
        };
        // A resumed run numbers its episodes on from the log's, demonstrations included.
        let episodes = match &log {
            Some(log) if opts.resume => log.episodes_so_far(),
            _ => 0,
        };
        Ok(Self {
            demo_rows: (cfg.demo_fraction * cfg.batch_size as f32).round() as usize,
            run_steps: opts.steps.saturating_sub(start_step),
            bar: progress_bar(opts, start_step),
            last_saved: meta.as_ref().map(|m| m.env_steps),
            cells: JudgingCells::default(),
            random_action: vec![0.0f32; sizes.1],
            opts,
            files,
            agent,
            cfg,
            rng,
            start_step,
            warmup,
            random_until: meta.as_ref().and_then(|m| m.random_until),
            buffer,
            demos,
            demo_steps: 0,
            log,
            started: Instant::now(),
            batch: Batch::default(),
            last: None,
            recent: VecDeque::new(),
            evaluations: Vec::new(),
            eval_due: false,
            episodes,
            front,
            set_state,
        })
    }

    fn info(&self, steps: u64) -> CheckpointInfo {
        CheckpointInfo {
            env_name: self.opts.env_name.clone(),
            env_steps: steps,
            task_config: self.opts.task_config.clone(),
            recipe: self.opts.recipe.clone(),
            random_until: self.random_until,
        }
    }

    /// Not on resume: the demonstrator's episodes into their own buffer. A stop signal here
    /// saves nothing (learning has not begun; the run is started again from scratch).
    fn demonstrate(
        &mut self,
        env: &mut dyn Environment,
        demonstrator: Option<&mut dyn Policy>,
    ) -> Result<()> {
        let Some(demo) = demonstrator.filter(|_| !self.opts.resume) else {
            return Ok(());
        };
        let noise = Normal::new(0.0f32, self.opts.demo_noise.max(0.0))
            .map_err(|e| Error::Invalid(format!("demo noise: {e}")))?;
        for _ in 0..self.opts.demo_episodes {
            if self.demo_steps >= self.run_steps {
                break;
            }
            self.demo_episode(env, demo, &noise)?;
        }
        self.bar.set_position(self.start_step + self.demo_steps);
        Ok(())
    }

    fn demo_episode(
        &mut self,
        env: &mut dyn Environment,
        demo: &mut dyn Policy,
        noise: &Normal<f32>,
    ) -> Result<()> {
        demo.begin_episode();
        let mut obs = env.reset(&mut self.rng)?;
        let (mut ret, mut len) = (0.0f64, 0u64);
        loop {
            if let Some(signal) = self.opts.stop_signal() {
                return Err(self.interrupted(signal, self.start_step + self.demo_steps, None));
            }
            let mut action = demo.act(&obs);
            for x in action.iter_mut() {
                *x = (*x + noise.sample(&mut self.rng)).clamp(-1.0, 1.0);
            }
            let s = env.step(&action);
            let step = self.start_step + self.demo_steps + 1;
            check_finite_step(&obs, &s, step)?;
            let reward = training_reward(&s, step, self.opts.force_price_from);
            self.demos.push(transition(&obs, &action, &s, reward));
            ret += reward as f64;
            len += 1;
            self.demo_steps += 1;
            if s.done() {
                self.episodes += 1;
                if let Some(log) = self.log.as_mut() {
                    log.line(&format!(
                        "demo,{step},{},{ret:.4},{len},{},{},,,,,,,",
                        self.episodes,
                        (s.outcome == Some(Outcome::Success)) as u8,
                        outcome_name(s.outcome)
                    ))?;
                }
                return Ok(());
            }
            if self.demo_steps >= self.run_steps {
                return Ok(());
            }
            obs = s.observation;
        }
    }

    /// The env steps after the demonstrations, up to `opts.steps`.
    fn learn(&mut self, env: &mut dyn Environment) -> Result<()> {
        // `learning_starts` random steps follow the demonstrations, so the critic also sees
        // what bad actions lead to.
        let first_step = self.start_step + self.demo_steps + 1;
        if self.warmup {
            self.random_until = Some(first_step - 1 + self.cfg.learning_starts);
        }
        let mut episode = Episode {
            obs: env.reset(&mut self.rng)?,
            ret: 0.0,
            len: 0,
            peak: 0.0,
        };
        for step in first_step..=self.opts.steps {
            self.step(env, step, &mut episode)?;
            if let Some(signal) = self.opts.stop_signal() {
                self.save_set(step)?;
                return Err(self.interrupted(signal, step, self.files.as_ref()));
            }
        }
        Ok(())
    }

    fn step(&mut self, env: &mut dyn Environment, step: u64, ep: &mut Episode) -> Result<()> {
        let warming_up = self.random_until.is_some_and(|last| step <= last);
        let action = if warming_up {
            for x in self.random_action.iter_mut() {
                *x = self.rng.gen_range(-1.0..=1.0);
            }
            self.random_action.clone()
        } else {
            self.agent.act(&ep.obs, false)
        };
        let s = env.step(&action);
        check_finite_step(&ep.obs, &s, step)?;
        let reward = training_reward(&s, step, self.opts.force_price_from);
        self.buffer.push(transition(&ep.obs, &action, &s, reward));
        ep.ret += reward as f64;
        ep.len += 1;
        ep.peak = ep.peak.max(s.peak_force);

        // From scratch: learn after `learning_starts` (SB3: `num_timesteps > learning_starts`).
        // From a checkpoint: as soon as the fresh buffer holds one batch.
        let ready = match self.random_until {
            Some(_) => !warming_up,
            None => self.buffer.len() >= self.cfg.batch_size,
        };
        if ready {
            self.update(step)?;
        }
        if self.opts.eval_every > 0 && step.is_multiple_of(self.opts.eval_every) {
            self.eval_due = true;
        }
        if s.done() {
            self.end_episode(env, step, &s, ep)?;
            ep.obs = env.reset(&mut self.rng)?;
            ep.ret = 0.0;
            ep.len = 0;
            ep.peak = 0.0;
        } else {
            ep.obs = s.observation;
        }
        if self.opts.checkpoint_every > 0 && step.is_multiple_of(self.opts.checkpoint_every) {
            self.save_set(step)?;
        }
        self.bar.set_position(step);
        Ok(())
    }

    /// `gradient_steps` updates, each checked: a NaN or infinite loss stops the run here.
    fn update(&mut self, step: u64) -> Result<()> {
        let critic_only = step <= self.opts.critic_only_until;
        let (from, warmup) = (self.opts.critic_only_until, self.opts.actor_warmup);
        self.agent
            .set_actor_lr_scale(actor_lr_scale(step, from, warmup));
        for _ in 0..self.cfg.gradient_steps {
            if self.demos.is_empty() {
                self.buffer
                    .sample_into(self.cfg.batch_size, &mut self.rng, &mut self.batch);
            } else {
                self.buffer.sample_mixed_into(
                    &self.demos,
                    self.demo_rows,
                    self.cfg.batch_size,
                    &mut self.rng,
                    &mut self.batch,
                );
            }
            let stats = if critic_only {
                self.agent.update_critic(&self.batch)
            } else {
                self.agent.update(&self.batch)
            };
            if let Some(what) = non_finite_loss(&stats, critic_only) {
                return Err(self.diverged(step, what));
            }
            self.last = Some(stats);
        }
        Ok(())
    }

    fn end_episode(
        &mut self,
        env: &mut dyn Environment,
        step: u64,
        s: &crate::env::Step,
        ep: &Episode,
    ) -> Result<()> {
        self.episodes += 1;
        let success = s.outcome == Some(Outcome::Success);
        if success
            && self
                .cfg
                .clone_successes_below
                .is_some_and(|bound| ep.peak <= bound)
        {
            self.buffer
                .copy_newest_into(ep.len as usize, &mut self.demos);
        }
        self.recent.push_back((ep.ret, success));
        if self.recent.len() > 100 {
            self.recent.pop_front();
        }
        let sps = self.steps_per_second(step);
        let (c, a, al) = self
            .last
            .map_or((f32::NAN, f32::NAN, self.agent.alpha()), |u| {
                (u.critic_loss, u.actor_loss, u.alpha)
            });
        if let Some(log) = self.log.as_mut() {
            log.line(&format!(
                "episode,{step},{},{:.4},{},{},{},{c:.6},{a:.6},{al:.6},{sps:.1},,,",
                self.episodes,
                ep.ret,
                ep.len,
                success as u8,
                outcome_name(s.outcome)
            ))?;
            if let Some((count, first)) = crate::sim::mjlog::take_warnings() {
                log.note(
                    "warning",
                    step,
                    self.episodes,
                    &format!("MuJoCo warned {count} times; first: {first}"),
                )?;
            }
        }
        let n = self.recent.len() as f64;
        let mean_ret = self.recent.iter().map(|r| r.0).sum::<f64>() / n;
        let succ = 100.0 * self.recent.iter().filter(|r| r.1).count() as f64 / n;
        self.bar.set_message(format!(
            "success {succ:.0}% return {mean_ret:.1} α {:.3}",
            self.agent.alpha()
        ));
        if self.eval_due {
            self.eval_due = false;
            self.periodic_eval(env, step, sps)?;
        }
        Ok(())
    }

    fn steps_per_second(&self, step: u64) -> f64 {
        (step - self.start_step) as f64 / self.started.elapsed().as_secs_f64().max(1e-9)
    }

    /// The evaluation and validation of `step`. A stop signal abandons them before their next
    /// episode (nothing is logged); the caller then writes the set and stops.
    fn periodic_eval(&mut self, env: &mut dyn Environment, step: u64, sps: f64) -> Result<()> {
        let opts = self.opts;
        let episodes = opts.eval_episodes;
        let mut env = StopBetweenEpisodes {
            env,
            stop: opts.stop.as_deref(),
        };
        let Some(report) = self.logged_eval("eval", step, sps, |agent| {
            evaluate(&mut env, &mut Deterministic(agent), episodes)
        })?
        else {
            return Ok(());
        };
        self.evaluations.push((step, report));
        if self.logged_cell_eval(step, sps)?.is_none() {
            return Ok(());
        }
        // With an averaged actor, the policy it smooths on the same starts ("eval_online" rows).
        if self.agent.average_actor().is_some() {
            let online = self.logged_eval("eval_online", step, sps, |agent| {
                evaluate(&mut env, &mut OnlineMean(agent), episodes)
            })?;
            if online.is_none() {
                return Ok(());
            }
        }
        if let Some(observation) = opts.eval_escape.clone() {
            let kind = self.training_cell_escape_kind();
            let escaped = self.logged_eval(kind, step, sps, |agent| {
                evaluate(
                    &mut env,
                    &mut StallEscape::new(agent, observation),
                    episodes,
                )
            })?;
            if escaped.is_none() {
                return Ok(());
            }
        }
        self.validate_and_keep_best(&mut env, step, sps)
    }

    /// The row kind of the stall escape's evaluations in the training task's nominal cell:
    /// "eval_escape" when the run has an evaluation cell of its own, else "eval_cell_escape"
    /// (the training cell is then the judged one, so the escape's judged rows always carry that
    /// kind; "eval_escape" rows written before 2026-12-25 use the escape's earlier rule).
    fn training_cell_escape_kind(&self) -> &'static str {
        if self.cells.eval.is_some() {
            "eval_escape"
        } else {
            "eval_cell_escape"
        }
    }

    /// The deterministic policy in the evaluation cell, logged as an "eval_cell" row, and with
    /// `opts.eval_escape` the stall escape there too ("eval_cell_escape" rows); `Some(())` also
    /// for a run without a cell, `None` when a stop signal came during them.
    fn logged_cell_eval(&mut self, step: u64, sps: f64) -> Result<Option<()>> {
        let Some(cell) = self.cells.eval.take() else {
            return Ok(Some(()));
        };
        let (episodes, stop) = (self.opts.eval_episodes, self.opts.stop.clone());
        let escape = self.opts.eval_escape.clone();
        let mut report = self.logged_eval("eval_cell", step, sps, |agent| {
            let mut env = StopBetweenEpisodes {
                env: &mut *cell,
                stop: stop.as_deref(),
            };
            evaluate(&mut env, &mut Deterministic(agent), episodes).map_err(in_eval_cell)
        });
        if let (Ok(Some(_)), Some(observation)) = (&report, escape) {
            report = self.logged_eval("eval_cell_escape", step, sps, |agent| {
                let mut env = StopBetweenEpisodes {
                    env: &mut *cell,
                    stop: stop.as_deref(),
                };
                let mut policy = StallEscape::new(agent, observation);
                evaluate(&mut env, &mut policy, episodes).map_err(in_eval_cell)
            });
        }
        self.cells.eval = Some(cell);
        Ok(report?.map(|_| ()))
    }

    /// The final evaluation in the evaluation cell, if the run has one: like the final `eval`,
    /// it runs to its end whatever signal comes, so a finished run's log is complete.
    fn log_final_cell_eval(&mut self, step: u64, sps: f64) -> Result<()> {
        let Some(cell) = self.cells.eval.as_deref_mut() else {
            return Ok(());
        };
        let mut policy = Deterministic(&mut self.agent);
        let report = evaluate(cell, &mut policy, self.opts.eval_episodes).map_err(in_eval_cell)?;
        let log = self.log.as_mut();
        log_eval(log, "eval_cell", step, self.episodes, &report, sps)?;
        let Some(observation) = self.opts.eval_escape.clone() else {
            return Ok(());
        };
        let mut policy = StallEscape::new(&mut self.agent, observation);
        let report = evaluate(cell, &mut policy, self.opts.eval_episodes).map_err(in_eval_cell)?;
        let log = self.log.as_mut();
        log_eval(log, "eval_cell_escape", step, self.episodes, &report, sps)
    }

    /// Run one evaluation of the agent and log its report as a `kind` row; `None` when a stop
    /// signal came during it (then nothing is logged).
    fn logged_eval(
        &mut self,
        kind: &str,
        step: u64,
        sps: f64,
        run: impl FnOnce(&mut SacAgent<Backend>) -> Result<EvalReport>,
    ) -> Result<Option<EvalReport>> {
        let report = run(&mut self.agent);
        if self.opts.stop_signal().is_some() {
            return Ok(None);
        }
        let report = report?;
        log_eval(self.log.as_mut(), kind, step, self.episodes, &report, sps)?;
        Ok(Some(report))
    }

    fn validate_and_keep_best(
        &mut self,
        env: &mut dyn Environment,
        step: u64,
        sps: f64,
    ) -> Result<()> {
        if self.files.is_none() || !self.opts.keep_best {
            return Ok(());
        }
        let episodes = self
            .opts
            .validation_episodes
            .unwrap_or(self.opts.eval_episodes);
        let mut cell = self.cells.validation.take();
        let judged: &mut dyn Environment = match cell.as_deref_mut() {
            Some(cell) => cell,
            None => env,
        };
        let v = self.logged_eval("valid", step, sps, |agent| {
            validate(judged, &mut Deterministic(agent), episodes, VALIDATION_SEED)
        });
        self.cells.validation = cell;
        let Some(v) = v? else {
            return Ok(());
        };
        if self.agent.non_finite().is_some() {
            return Ok(()); // the next checkpoint reports it; never keep it as the best
        }
        let info = self.info(step);
        let Some(files) = self.files.as_ref() else {
            return Ok(());
        };
        keep_if_picked(&mut self.front, &v, &self.agent, files, &info)
    }

    /// Write the checkpoint set at `step` unless this step's set is already written.
    fn save_set(&mut self, step: u64) -> Result<()> {
        if self.last_saved == Some(step) {
            return Ok(());
        }
        self.write_set(step)
    }

    /// Write the checkpoint set at `step`, refusing a non-finite agent.
    fn write_set(&mut self, step: u64) -> Result<()> {
        if self.files.is_none() {
            return Ok(());
        }
        if let Some(name) = self.agent.non_finite() {
            return Err(self.diverged(step, format!("{name} is not finite")));
        }
        let log_bytes = self.log.as_mut().map(CsvLog::sync).transpose()?;
        let info = self.info(step);
        if let Some(files) = &self.files {
            files.save_set(
                &self.agent,
                &info,
                &self.buffer,
                &self.demos,
                log_bytes,
                &mut self.set_state,
            )?;
        }
        self.last_saved = Some(step);
        Ok(())
    }

    fn diverged(&mut self, step: u64, what: String) -> Error {
        if let Some(log) = self.log.as_mut() {
            let _ = log.note("diverged", step, self.episodes, &what);
        }
        let kept = match (&self.files, self.last_saved) {
            (Some(f), Some(saved)) => format!(
                "the last good checkpoint set (step {saved}) is kept at {}",
                f.out.display()
            ),
            (Some(_), None) => "no checkpoint was written".into(),
            (None, _) => "nothing was saved (no --out)".into(),
        };
        Error::Diverged { step, what, kept }
    }

    fn interrupted(&self, signal: i32, step: u64, files: Option<&RunFiles>) -> Error {
        let (saved, resume) = match files {
            Some(f) => (
                format!("the checkpoint set at {} is complete", f.out.display()),
                "continue with the same command and --resume".to_string(),
            ),
            None if self.opts.out.is_some() => (
                "stopped during the demonstrations, before learning: nothing saved".into(),
                "start the run again without --resume".into(),
            ),
            None => ("nothing was saved (no --out)".into(), String::new()),
        };
        Error::Interrupted {
            signal,
            signal_name: signal_name(signal),
            step,
            saved,
            resume,
        }
    }

    /// The final evaluation, validation and checkpoint set.
    fn finish(mut self, env: &mut dyn Environment) -> Result<TrainSummary> {
        self.bar.finish_and_clear();
        let end_step = self.opts.steps.max(self.start_step);
        if let Some(signal) = self.opts.stop_signal() {
            self.save_set(end_step)?;
            return Err(self.interrupted(signal, end_step, self.files.as_ref()));
        }
        let elapsed = self.started.elapsed().as_secs_f64().max(1e-9);
        let sps = self.run_steps as f64 / elapsed;
        let final_eval = evaluate(
            env,
            &mut Deterministic(&mut self.agent),
            self.opts.eval_episodes,
        )?;
        // A resumed run that had finished: its final rows and set are on disk already.
        let finished_before = self.run_steps == 0
            && self
                .files
                .as_ref()
                .is_some_and(|f| log_ends_at(&f.log, end_step));
        if !finished_before {
            log_eval(
                self.log.as_mut(),
                "eval",
                end_step,
                self.episodes,
                &final_eval,
                sps,
            )?;
            self.log_final_cell_eval(end_step, sps)?;
            if let Some(observation) = self.opts.eval_escape.clone() {
                let kind = self.training_cell_escape_kind();
                let mut policy = StallEscape::new(&mut self.agent, observation);
                let escaped = evaluate(env, &mut policy, self.opts.eval_episodes)?;
                log_eval(
                    self.log.as_mut(),
                    kind,
                    end_step,
                    self.episodes,
                    &escaped,
                    sps,
                )?;
            }
            self.validate_and_keep_best(env, end_step, sps)?;
            // Written even if the last step wrote one: the final rows are logged after it.
            self.write_set(end_step)?;
        }
        Ok(TrainSummary {
            steps: end_step,
            run_steps: self.run_steps,
            episodes: self.episodes,
            steps_per_second: sps,
            final_eval,
            evaluations: std::mem::take(&mut self.evaluations),
            checkpoint: self.opts.out.clone(),
            last_update: self.last,
        })
    }
}

/// The largest value of the `episode` column (the third) over a log's rows.
fn last_episode(text: &str) -> u64 {
    text.lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(2)?.parse::<u64>().ok())
        .max()
        .unwrap_or(0)
}

/// Whether the log's last row is an evaluation or validation at `step`.
fn log_ends_at(log: &Path, step: u64) -> bool {
    let Ok(text) = std::fs::read_to_string(log) else {
        return false;
    };
    let last = text.lines().rev().find(|l| !l.is_empty()).unwrap_or("");
    [
        "eval",
        "eval_cell",
        "eval_cell_escape",
        "eval_online",
        "eval_escape",
        "valid",
    ]
    .iter()
    .any(|kind| last.starts_with(&format!("{kind},{step},")))
}

impl Drop for Run<'_> {
    /// Also on an error: the bar must not stay on the terminal above the error line.
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}

/// The episode in flight.
struct Episode {
    obs: Vec<f32>,
    ret: f64,
    len: u64,
    /// The largest contact force of the episode so far (N).
    peak: f32,
}

/// The first loss of `stats` that is NaN or infinite (the actor's and the entropy
/// coefficient's are NaN by design in a critic-only step: neither is computed).
fn non_finite_loss(stats: &UpdateStats, critic_only: bool) -> Option<String> {
    let skipped = |loss: f32| if critic_only { 0.0 } else { loss };
    let losses = [
        ("critic loss", stats.critic_loss),
        ("actor loss", skipped(stats.actor_loss)),
        ("entropy coefficient loss", skipped(stats.entropy_coef_loss)),
        ("entropy coefficient α", stats.alpha),
    ];
    losses
        .into_iter()
        .find(|(_, v)| !v.is_finite())
        .map(|(name, v)| format!("{name} is {v}"))
}

/// An environment must hand out finite numbers; one NaN in the buffer poisons every batch
/// that samples it.
fn check_finite_step(obs: &[f32], s: &crate::env::Step, step: u64) -> Result<()> {
    let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
    if finite(obs) && finite(&s.observation) && s.reward.is_finite() && s.force_cost.is_finite() {
        Ok(())
    } else {
        Err(Error::Simulation(format!(
            "step {step}: the environment returned a non-finite observation or reward"
        )))
    }
}

/// `config` with the network sizes (which a checkpoint fixes) taken from `stored`.
fn merge_sizes(config: &SacConfig, stored: &SacConfig) -> SacConfig {
    SacConfig {
        actor_hidden: stored.actor_hidden.clone(),
        critic_hidden: stored.critic_hidden.clone(),
        ..config.clone()
    }
}

/// An environment whose episode starts fail once a stop signal is set, so that an evaluation
/// inside a training run ends at the next episode instead of running all of them.
struct StopBetweenEpisodes<'a> {
    env: &'a mut dyn Environment,
    stop: Option<&'a AtomicUsize>,
}

impl StopBetweenEpisodes<'_> {
    fn check(&self) -> Result<()> {
        match self.stop.map(|s| s.load(Ordering::SeqCst)) {
            Some(signal) if signal != 0 => Err(Error::Invalid(format!(
                "evaluation abandoned: signal {signal}"
            ))),
            _ => Ok(()),
        }
    }
}

impl Environment for StopBetweenEpisodes<'_> {
    fn observation_size(&self) -> usize {
        self.env.observation_size()
    }
    fn action_size(&self) -> usize {
        self.env.action_size()
    }
    fn reset(&mut self, rng: &mut StdRng) -> Result<Vec<f32>> {
        self.check()?;
        self.env.reset(rng)
    }
    fn eval_starts(&self) -> usize {
        self.env.eval_starts()
    }
    fn reset_eval(&mut self, index: usize) -> Result<Vec<f32>> {
        self.check()?;
        self.env.reset_eval(index)
    }
    fn step(&mut self, action: &[f32]) -> Step {
        self.env.step(action)
    }
}

/// Offer the agent validated by `v` to the run's front; keep its weights while it could become
/// the pick, and write `<out>.best.mpk` whenever the pick changes. The best record is written
/// after the files it names and before dropped ones are removed, so a kill leaves it whole.
fn keep_if_picked(
    front: &mut Front,
    v: &EvalReport,
    agent: &SacAgent<Backend>,
    files: &RunFiles,
    info: &CheckpointInfo,
) -> Result<()> {
    let before = front.pick().map(|p| p.step);
    let offer = front.offer(Validation {
        step: info.env_steps,
        success_pct: v.success_rate_pct,
        mean_steps: v.mean_steps,
        collisions: Some(v.collisions),
        mean_peak_force: Some(v.mean_peak_force),
    });
    if offer.keep_new {
        agent.save(&files.candidate(info.env_steps), info)?; // creates the folder
    }
    let Some(&pick) = front.pick() else {
        return Ok(());
    };
    if before != Some(pick.step) {
        let bytes = crate::durable::read_regular(&files.candidate(pick.step))?;
        crate::durable::write_atomic(&files.best, &bytes)?;
    }
    write_best_record(files, front, pick)?;
    for step in offer.dropped {
        crate::durable::remove_if_present(&files.candidate(step))?;
    }
    Ok(())
}

fn write_best_record(files: &RunFiles, front: &Front, pick: Validation) -> Result<()> {
    let record = BestRecord {
        pick,
        front: Some(front.clone()),
    };
    let json = serde_json::to_vec_pretty(&record)
        .map_err(|e| Error::Invalid(format!("best record: {e}")))?;
    crate::durable::write_atomic(&files.best_json, &json)
}

fn read_best(path: &Path) -> Result<BestRecord> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text)
        .map_err(|e| Error::Invalid(format!("{}: unreadable best record: {e}", path.display())))
}

/// The front of a run resumed at env step `resumed_at`, matched to the candidate files on
/// disk. A record from before fronts were kept holds only its pick. The pick's weights are
/// always `<out>.best.mpk`; a kept agent whose file is gone can no longer be chosen, and one
/// validated after the checkpoint is validated again, so both leave the front. The pick
/// follows the resumed run's `gentlest_within` (changed only with `--accept-changes`).
fn resume_front(files: &RunFiles, resumed_at: u64, gentlest_within: f64) -> Result<Front> {
    let record = read_best(&files.best_json)?;
    let mut front = record.front.unwrap_or_else(|| Front::of(record.pick));
    front.gentlest_within = gentlest_within;
    let pick_file = files.candidate(record.pick.step);
    if !pick_file.is_file() {
        let bytes = crate::durable::read_regular(&files.best)?;
        crate::durable::write_atomic(&pick_file, &bytes)?;
    }
    front
        .members
        .retain(|m| m.step <= resumed_at && files.candidate(m.step).is_file());
    if let Some(&p) = front.pick()
        && p.step != record.pick.step
    {
        let bytes = crate::durable::read_regular(&files.candidate(p.step))?;
        crate::durable::write_atomic(&files.best, &bytes)?;
        write_best_record(files, &front, p)?; // the record names the weights it now holds
    }
    // A kill between saving a candidate and recording it leaves a file no front names.
    let named: Vec<PathBuf> = front
        .members
        .iter()
        .map(|m| files.candidate(m.step))
        .collect();
    for (name, path) in files.candidate_files() {
        if name.ends_with(".mpk") && !named.contains(&path) {
            crate::durable::remove_if_present(&path)?;
        }
    }
    Ok(front)
}

fn log_eval(
    log: Option<&mut CsvLog>,
    kind: &str,
    step: u64,
    episodes: u64,
    r: &EvalReport,
    sps: f64,
) -> Result<()> {
    if let Some(log) = log {
        log.line(&format!(
            "{kind},{step},{episodes},,,,,,,,{sps:.1},{:.2},{:.2},{:.4}",
            r.success_rate_pct, r.mean_steps, r.mean_return
        ))?;
        // Its own warnings, so the next training episode's note counts only that episode's.
        if let Some((count, first)) = crate::sim::mjlog::take_warnings() {
            let text =
                format!("MuJoCo warned {count} times in the {kind} evaluation; first: {first}");
            log.note("warning", step, episodes, &text)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_actor_warm_up_rises_linearly_after_the_critic_only_phase() {
        assert_eq!(actor_lr_scale(12_345, 10_000, 0), 1.0);
        assert_eq!(actor_lr_scale(10_000, 10_000, 5_000), 0.0);
        assert_eq!(actor_lr_scale(10_001, 10_000, 5_000), 0.0002);
        assert_eq!(actor_lr_scale(12_500, 10_000, 5_000), 0.5);
        assert_eq!(actor_lr_scale(15_000, 10_000, 5_000), 1.0);
        assert_eq!(actor_lr_scale(90_000, 10_000, 5_000), 1.0);
        assert_eq!(actor_lr_scale(3, 0, 4), 0.75);
    }

    #[test]
    fn a_resumed_log_counts_on_from_its_largest_episode() {
        let log = format!(
            "{CSV_HEADER}\ndemo,100,1,96.1,100,1,success,,,,,,,\nepisode,300,2,-5.0,200,0,timeout,1,2,0.5,90.0,,,\neval,400,2,,,,,,,,88.0,50.00,120.00,10.0\n"
        );
        assert_eq!(last_episode(&log), 2);
        assert_eq!(last_episode(CSV_HEADER), 0);
    }

    #[test]
    fn the_stall_escape_is_refused_on_an_environment_without_peg_observations() {
        let env = crate::classic::pendulum::Pendulum::new(2);
        let task = crate::config::TaskConfig::load(&crate::config::TaskConfig::default_path());
        let opts = TrainOptions {
            eval_escape: Some(task.unwrap().observation),
            eval_episodes: 1,
            ..TrainOptions::new(10, 0)
        };
        let err = check_options(&env, &SacConfig::default(), &opts).unwrap_err();
        assert!(err.to_string().contains("not one of 3"), "{err}");
        let plain = TrainOptions {
            eval_escape: None,
            ..opts
        };
        assert!(check_options(&env, &SacConfig::default(), &plain).is_ok());
    }

    #[test]
    fn task_differences_name_the_first_key() {
        let a = "[physics]\nsubsteps = 10\nfriction = 0.5\n[peg]\nmass = 0.1\n";
        let b = "[physics]\nsubsteps = 20\nfriction = 0.5\n[peg]\nmass = 0.1\n";
        assert_eq!(first_difference(a, a), None);
        assert_eq!(
            first_difference(a, b).as_deref(),
            Some("physics.substeps: 10 stored, 20 given")
        );
        let c = "[physics]\nsubsteps = 10\nfriction = 0.5\n";
        assert_eq!(
            first_difference(a, c).as_deref(),
            Some("peg: { mass = 0.1 } stored, absent given")
        );
    }

    #[test]
    fn a_task_recorded_before_an_optional_key_resumes_and_a_real_change_does_not() {
        let task =
            crate::config::TaskConfig::load(&crate::config::TaskConfig::default_path()).unwrap();
        let now = toml::to_string(&task).unwrap();
        assert!(now.contains("step_cost"), "{now}");
        let before: String = now
            .lines()
            .filter(|l| !l.starts_with("step_cost"))
            .map(|l| format!("{l}\n"))
            .collect();
        assert_ne!(before, now);
        assert_eq!(
            first_difference(&canonical_task(&before), &canonical_task(&now)),
            None
        );
        let changed = now.replace("substeps = 10", "substeps = 20");
        assert_eq!(
            first_difference(&canonical_task(&now), &canonical_task(&changed)).as_deref(),
            Some("physics.substeps: 10 stored, 20 given")
        );
    }
}
