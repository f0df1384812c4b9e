//! Command-line interface: parse with clap, validate once, run one subcommand.
//!
//! `train`, `eval`, `study`, `robustness`, `bench`, `trace`, `render` and `pendulum`; every error reaches
//! `main` as one line.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use anyhow::{Result, bail};
use clap::{Args, Parser, Subcommand, ValueEnum};

use pegrl::config::{RobotProfile, TaskConfig, project_root};
use pegrl::env::Policy;
use pegrl::sac::checkpoint::read_meta;
use pegrl::sac::pool::{check_learner_threads, with_learner_threads};
use pegrl::sac::{Backend, DeterministicAgent};
use pegrl::sim::PegInHoleEnv;
use pegrl::sim::render::Shot;
use pegrl::sim::scripted::{ScriptParams, ScriptedPolicy};
use pegrl::study::driver::{RunSettings, StudyTraining, train_recipe};
use pegrl::study::escape::{Acting, StallEscape};
use pegrl::study::eval::EvalReport;
use pegrl::study::eval::{evaluate, validate};
use pegrl::study::recipe::{self, Recipe};
use pegrl::study::trace_plot::{TracePlotInfo, plot_trace};
use pegrl::study::{bench, media, robustness, scenarios, trace};
use pegrl::study::{collect, seeds};

#[derive(Debug, Parser)]
#[command(
    name = "pegrl",
    version,
    about = "SAC peg-in-hole insertion through a hybrid motion/force controller on simulated UR5e and Panda, with cross-robot transfer"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Train a SAC agent on one robot (from scratch, from a checkpoint, or resumed).
    Train(TrainArgs),
    /// Evaluate a checkpoint or a scripted policy on the fixed evaluation starts.
    Eval(EvalArgs),
    /// The paper's five transfer scenarios on the shipped checkpoints: table, JSON, charts.
    Study(StudyArgs),
    /// Every shipped agent and both scripted searches on variants of the cell
    /// (configs/robustness.toml): success with 95 % intervals, steps, failures, peak force.
    Robustness(RobustnessArgs),
    /// Performance figures: SAC gradient step, environment overhead, training steps/s.
    Bench(BenchArgs),
    /// Record one episode step by step as CSV (tip, goal, force, moment, action, reward).
    Trace(TraceArgs),
    /// Film one episode offscreen (MuJoCo's renderer): an animated GIF, one PNG or PNG frames.
    Render(RenderArgs),
    /// Learner sanity check on Pendulum (RL Zoo reports −157 ± 89 after 20k steps).
    Pendulum(PendulumArgs),
}

/// Every value but the files' places comes from `--recipe` (or the default recipe), each
/// overridden by its flag when given.
#[derive(Debug, Args)]
#[command(after_help = default_recipe_help())]
pub struct TrainArgs {
    /// The run's recipe (TOML, e.g. configs/recipes/ur5e.toml) [default: the default recipe
    /// below].
    #[arg(long)]
    pub recipe: Option<PathBuf>,
    /// Robot profile name (configs/robots/<name>.toml); needed without --recipe.
    #[arg(long)]
    pub robot: Option<String>,
    /// Start from this checkpoint's weights (fine-tuning); never overwritten.
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// Total environment steps.
    #[arg(long)]
    pub steps: Option<u64>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Checkpoint to write [default: runs/<robot>[_from_<init>].mpk]; the CSV log goes beside it.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// SAC hyperparameters (TOML) [default: configs/sac.toml].
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Task configuration (TOML) [default: configs/task.toml].
    #[arg(long)]
    pub task: Option<PathBuf>,
    /// Continue the run saved at --out (weights, optimizers, step count; appends to the log).
    #[arg(long)]
    pub resume: bool,
    /// With --init: keep the checkpoint's optimizer moments.
    #[arg(long)]
    pub keep_optimizer: bool,
    /// With --resume: continue even if --robot, --task, the schedule (--critic-only-until,
    /// --force-price-from, --actor-warmup) or the pick (--pick-gentlest-within,
    /// --validation-reflex-force) differ from the checkpoint's.
    #[arg(long)]
    pub accept_changes: bool,
    /// Periodic deterministic evaluation every N steps.
    #[arg(long)]
    pub eval_every: Option<u64>,
    /// Fixed starts per periodic evaluation.
    #[arg(long)]
    pub eval_episodes: Option<usize>,
    /// Training-distribution starts per validation, the pick of `<out>.best.mpk`
    /// (default: --eval-episodes).
    #[arg(long)]
    pub validation_episodes: Option<usize>,
    /// Checkpoint every N steps.
    #[arg(long)]
    pub checkpoint_every: Option<u64>,
    /// Episodes of the scripted search kept as demonstrations (from scratch and fine-tuning).
    #[arg(long)]
    pub demos: Option<usize>,
    /// Gaussian noise (std, in action units) added to the demonstrated actions.
    #[arg(long)]
    pub demo_noise: Option<f64>,
    /// The scripted search that demonstrates.
    #[arg(long, value_enum)]
    pub demonstrator: Option<Demonstrator>,
    /// Update only the critics up to this env step (the actor acts but does not learn); for
    /// fine-tuning, so the new robot's critic steers the actor. 0: off.
    #[arg(long)]
    pub critic_only_until: Option<u64>,
    /// Leave the price of contact force out of the rewards learned from before this env step
    /// (for fine-tuning: not while the actor relearns). 0: priced from the first step.
    #[arg(long)]
    pub force_price_from: Option<u64>,
    /// Raise the actor's learning rate linearly from 0 over this many env steps after
    /// --critic-only-until (0: full from its first update).
    #[arg(long)]
    pub actor_warmup: Option<u64>,
    /// Keep, of the validated agents within this many mean steps of the fastest, the one with
    /// the lowest mean peak force (0: the fastest).
    #[arg(long)]
    pub pick_gentlest_within: Option<f64>,
    /// Validate (the pick of `<out>.best.mpk`) in the training cells with this collision
    /// reflex, N: the evaluation cell's is 30 (0: the training task's own).
    #[arg(long)]
    pub validation_reflex_force: Option<f64>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Learner threads: 2 runs the two critics' products on both cores (one run alone on the
    /// machine); 1 leaves the other core to a second run.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Demonstrator {
    /// Spiral search around the given goal.
    Spiral,
    /// Moment-guided search (spiral where the moment says nothing).
    Moment,
}

impl From<Demonstrator> for recipe::Demonstrator {
    fn from(d: Demonstrator) -> Self {
        match d {
            Demonstrator::Spiral => Self::Spiral,
            Demonstrator::Moment => Self::Moment,
        }
    }
}

/// `pegrl train --help`'s last words: the values a run takes without `--recipe`.
fn default_recipe_help() -> String {
    format!(
        "Without --recipe, the default recipe (relative paths from the project root):\n{}",
        Recipe::default().to_toml_string()
    )
}

/// How a learned agent acts (`--acting`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ActingArg {
    /// tanh(mean), and a sample of the agent's own policy while the episode makes no progress
    /// (0.5 mm closer to the goal, or in contact 1 mm across, within 20 steps).
    Escape,
    /// tanh(mean) throughout.
    Mean,
}

impl From<ActingArg> for Acting {
    fn from(a: ActingArg) -> Self {
        match a {
            ActingArg::Escape => Acting::StallEscape,
            ActingArg::Mean => Acting::Mean,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PolicyKind {
    /// The SAC checkpoint given by --model (acting as --acting says).
    Model,
    /// The scripted spiral search (the baseline).
    Scripted,
    /// Straight descent onto the given goal, no search.
    Straight,
    /// The scripted search guided by the moment about the tip (spiral where there is none).
    Moment,
}

/// Which policy acts, on which arm, with which task.
#[derive(Debug, Args)]
pub struct PolicyArgs {
    /// Robot profile name (configs/robots/<name>.toml).
    #[arg(long, default_value = "ur5e")]
    pub robot: String,
    /// Checkpoint [default: checkpoints/<robot>.mpk].
    #[arg(long)]
    pub model: Option<PathBuf>,
    #[arg(long, value_enum, default_value_t = PolicyKind::Model)]
    pub policy: PolicyKind,
    /// Task configuration (TOML) [default: configs/task.toml].
    #[arg(long)]
    pub task: Option<PathBuf>,
    /// How a --policy model acts [default: escape].
    #[arg(long, value_enum)]
    pub acting: Option<ActingArg>,
}

impl PolicyArgs {
    fn model_path(&self) -> PathBuf {
        self.model.clone().unwrap_or_else(|| {
            project_root()
                .join("checkpoints")
                .join(format!("{}.mpk", self.robot))
        })
    }

    /// How the model acts (the stall escape unless --acting says otherwise).
    fn model_acting(&self) -> Acting {
        self.acting.map(Acting::from).unwrap_or_default()
    }

    fn describe(&self) -> String {
        match self.policy {
            PolicyKind::Model => match self.model_acting() {
                Acting::StallEscape => {
                    format!(
                        "model {} with the stall escape",
                        self.model_path().display()
                    )
                }
                Acting::Mean => format!("model {} on tanh(mean)", self.model_path().display()),
            },
            PolicyKind::Scripted => "scripted spiral search".into(),
            PolicyKind::Straight => "straight descent".into(),
            PolicyKind::Moment => "moment-guided search".into(),
        }
    }

    /// The environment and the policy, both validated.
    fn build(&self) -> Result<(PegInHoleEnv, Box<dyn Policy>)> {
        RobotProfile::by_name(&self.robot)?;
        let task = task_config(&self.task)?;
        if self.acting.is_some() && self.policy != PolicyKind::Model {
            bail!("--acting applies to --policy model only");
        }
        let agent = match self.policy {
            PolicyKind::Model => Some(scenarios::load_agent(&self.model_path())?),
            _ => None,
        };
        let task = match &agent {
            Some(agent) => scenarios::observing_as(&task, agent),
            None => task,
        };
        let env = PegInHoleEnv::by_name(&self.robot, task.clone())?;
        let policy: Box<dyn Policy> = match (agent, self.policy, self.model_acting()) {
            (Some(agent), _, Acting::StallEscape) => Box::new(StallEscape::<Backend, _>::new(
                agent,
                task.observation.clone(),
            )),
            (Some(agent), _, Acting::Mean) => Box::new(DeterministicAgent(agent)),
            (None, PolicyKind::Moment, _) => {
                Box::new(ScriptedPolicy::new(&task, ScriptParams::moment()))
            }
            (None, PolicyKind::Straight, _) => Box::new(ScriptedPolicy::straight(&task)),
            // --policy scripted (a model always has its agent).
            (None, _, _) => Box::new(ScriptedPolicy::spiral(&task)),
        };
        Ok((env, policy))
    }
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    #[command(flatten)]
    pub who: PolicyArgs,
    /// Number of fixed starts (the first N of configs/eval_starts.toml), or with --drawn of
    /// drawn ones.
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Instead of the fixed starts, draw each episode's start (and with a [randomize] table in
    /// the task, its cell) from the task's training distribution, episode i with seed SEED + i:
    /// starts no fixed evaluation shares.
    #[arg(long, value_name = "SEED")]
    pub drawn: Option<u64>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct StudyArgs {
    /// Retrain all three agents first (long; configs/recipes/{ur5e,panda,panda_from_ur5e}.toml),
    /// then evaluate them.
    #[arg(long)]
    pub train: bool,
    /// With --train: every run's seed [default: the recipes'].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Where checkpoints are read from [default: checkpoints; with --train:
    /// runs/study-seed<S>, where the runs go (in train/, resumable) and their best agents
    /// are shipped; the shipped checkpoints are never overwritten by default].
    #[arg(long)]
    pub checkpoints: Option<PathBuf>,
    /// Where the table, JSON and charts go [default: results; with --seeds or --collect: the
    /// runs' folder, beside the runs it reports on].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Fixed starts per scenario.
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// With --train: steps for UR5e, Panda and the fine-tuning [default: the recipes'].
    #[arg(long)]
    pub ur5e_steps: Option<u64>,
    #[arg(long)]
    pub panda_steps: Option<u64>,
    #[arg(long)]
    pub finetune_steps: Option<u64>,
    /// Task configuration (TOML) the scenarios are evaluated on, and with --train the runs
    /// trained on [default: configs/task.toml, the recipes'].
    #[arg(long)]
    pub task: Option<PathBuf>,
    /// With --train: SAC hyperparameters (TOML) of the runs [default: the recipes'].
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// With --train: several seeds (e.g. 0,1,2), every (recipe, seed) its own `pegrl train`
    /// process in --checkpoints [default: runs/seeds]/seed<S>/, resumed when rerun; then
    /// the report of --collect over them.
    #[arg(long, value_delimiter = ',')]
    pub seeds: Vec<u64>,
    /// With --seeds: the recipes to run [default: configs/recipes/{ur5e,panda,panda_from_ur5e}.toml];
    /// a fine-tuning recipe starts from the run whose recipe file stem is its init's.
    #[arg(long, value_delimiter = ',')]
    pub recipes: Vec<PathBuf>,
    /// With --seeds: runs at once (each takes one core).
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// The report over a folder of finished seed runs (seed<S>/<name>.{mpk,best.mpk,csv}):
    /// per-run rows, the spread over seeds, the evaluation curves; seeds.{md,json,png} in --out.
    #[arg(long, value_name = "DIR")]
    pub collect: Option<PathBuf>,
    /// With --collect: also every run's selected agent and both scripted searches on the
    /// robustness variants; robustness.{md,json,png} in --out (long: minutes per run).
    #[arg(long)]
    pub robustness: bool,
    /// With --robustness: the variants [default: configs/robustness.toml].
    #[arg(long)]
    pub variants: Option<PathBuf>,
    /// How the agents act (see `pegrl eval --help`).
    #[arg(long, value_enum, default_value_t = ActingArg::Escape)]
    pub acting: ActingArg,
    /// With --train: learner threads of every run, as `pegrl train --threads` (2 for one run
    /// alone on two cores; --jobs × --threads must not exceed the cores).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

#[derive(Debug, Args)]
pub struct RobustnessArgs {
    /// The variants [default: configs/robustness.toml].
    #[arg(long)]
    pub variants: Option<PathBuf>,
    /// Only the variants with these names (comma-separated) [default: all].
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// Folder of the agents (ur5e.mpk, panda.mpk, panda_from_ur5e.mpk).
    #[arg(long, default_value = "checkpoints")]
    pub checkpoints: PathBuf,
    /// Only these agents (comma-separated: ur5e, panda, panda_from_ur5e), with both searches
    /// on their arms; only their files need exist [default: all three].
    #[arg(long, value_delimiter = ',')]
    pub agents: Vec<String>,
    /// Nominal task the variants change [default: configs/task.toml].
    #[arg(long)]
    pub task: Option<PathBuf>,
    /// Where robustness.{md,json,png} go.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Worker threads (one evaluation each; 2 = both cores).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// How the agents act (see `pegrl eval --help`); on tanh(mean) their labels end "(mean)".
    #[arg(long, value_enum, default_value_t = ActingArg::Escape)]
    pub acting: ActingArg,
}

#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Gradient steps timed.
    #[arg(long, default_value_t = 200)]
    pub gradient_steps: usize,
    /// Environment learning steps timed per robot.
    #[arg(long, default_value_t = 2000)]
    pub env_steps: usize,
    /// Training steps timed per robot (end to end, after warm-up).
    #[arg(long, default_value_t = 1500)]
    pub train_steps: u64,
    /// SAC configuration timed [default: configs/sac.toml, the shipped one].
    #[arg(long)]
    pub sac: Option<PathBuf>,
    /// Learner threads, as `pegrl train --threads`.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

#[derive(Debug, Args)]
pub struct TraceArgs {
    #[command(flatten)]
    pub who: PolicyArgs,
    /// Index of the fixed evaluation start.
    #[arg(long, default_value_t = 0)]
    pub start: usize,
    /// CSV file to write [default: stdout].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also draw the episode as one figure (PNG): path from above, height, force, gains.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ShotKind {
    /// The peg and the hole, from the side.
    Close,
    /// The whole arm.
    Wide,
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    #[command(flatten)]
    pub who: PolicyArgs,
    /// Index of the fixed evaluation start.
    #[arg(long, default_value_t = 0)]
    pub start: usize,
    /// FILE.gif (the episode), FILE.png (one frame) or a folder (every frame as PNG).
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, value_enum, default_value_t = ShotKind::Close)]
    pub shot: ShotKind,
    /// Frame width and height (pixels).
    #[arg(long, default_value_t = 480)]
    pub width: usize,
    #[arg(long, default_value_t = 360)]
    pub height: usize,
    /// Film every n-th learning step (the first and last always).
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// With a .png: the learning step shown [default: the last].
    #[arg(long)]
    pub frame: Option<usize>,
}

#[derive(Debug, Args)]
pub struct PendulumArgs {
    #[arg(long, default_value_t = 20_000)]
    pub steps: u64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

fn task_config(path: &Option<PathBuf>) -> Result<TaskConfig> {
    let path = path.clone().unwrap_or_else(TaskConfig::default_path);
    Ok(TaskConfig::load(&path)?)
}

/// `--recipe`'s recipe (or the default one), each value given by a flag replaced; paths from
/// flags are taken from the current directory.
fn recipe_of(args: &TrainArgs) -> Result<Recipe> {
    let mut r = match &args.recipe {
        Some(path) => Recipe::load(path)?,
        None => Recipe::default(),
    };
    let here = |p: &PathBuf| std::path::absolute(p).unwrap_or_else(|_| p.clone());
    r.robot = args.robot.clone().unwrap_or(r.robot);
    r.init = args.init.as_ref().map(here).or(r.init);
    r.steps = args.steps.unwrap_or(r.steps);
    r.seed = args.seed.unwrap_or(r.seed);
    r.eval_every = args.eval_every.unwrap_or(r.eval_every);
    r.eval_episodes = args.eval_episodes.unwrap_or(r.eval_episodes);
    r.validation_episodes = args.validation_episodes.or(r.validation_episodes);
    r.checkpoint_every = args.checkpoint_every.unwrap_or(r.checkpoint_every);
    r.demonstrator = args.demonstrator.map_or(r.demonstrator, Into::into);
    r.demo_episodes = args.demos.unwrap_or(r.demo_episodes);
    r.demo_noise = args.demo_noise.unwrap_or(r.demo_noise);
    r.critic_only_until = args.critic_only_until.unwrap_or(r.critic_only_until);
    r.force_price_from = args.force_price_from.unwrap_or(r.force_price_from);
    r.actor_warmup = args.actor_warmup.unwrap_or(r.actor_warmup);
    r.pick_gentlest_within = args.pick_gentlest_within.unwrap_or(r.pick_gentlest_within);
    r.validation_reflex_force = args
        .validation_reflex_force
        .unwrap_or(r.validation_reflex_force);
    r.task = args.task.as_ref().map_or(r.task, here);
    r.sac = args.config.as_ref().map_or(r.sac, here);
    Ok(r)
}

/// `runs/<robot>.mpk`, or `runs/<robot>_from_<init>.mpk` when fine-tuning.
fn default_out(recipe: &Recipe) -> PathBuf {
    let name = match &recipe.init {
        Some(init) => format!(
            "{}_from_{}.mpk",
            recipe.robot,
            init.file_stem().and_then(|s| s.to_str()).unwrap_or("init")
        ),
        None => format!("{}.mpk", recipe.robot),
    };
    project_root().join("runs").join(name)
}

fn run_train(args: &TrainArgs) -> Result<()> {
    if args.resume && args.init.is_some() {
        bail!("--resume and --init cannot be combined (a resumed run continues its own weights)");
    }
    if args.robot.is_none() && args.recipe.is_none() {
        bail!("train needs --robot or --recipe");
    }
    let recipe = recipe_of(args)?;
    let out = args.out.clone().unwrap_or_else(|| default_out(&recipe));
    let run = RunSettings {
        out: out.clone(),
        resume: args.resume,
        keep_optimizer: args.keep_optimizer,
        accept_changes: args.accept_changes,
        progress: !args.quiet,
        stop: Some(stop_on_signals()?),
    };
    let summary = train_recipe(&recipe, &run).map_err(with_resume_command)?;
    let e = &summary.final_eval;
    // A resumed run that was already complete trains nothing: no rate to report.
    let rate = if summary.run_steps > 0 {
        format!(", {:.0} steps/s", summary.steps_per_second)
    } else {
        String::new()
    };
    println!(
        "trained {} for {} steps ({} this run{rate}): eval success {:.1}% over {} starts, mean steps {:.1}; checkpoint {}",
        recipe.robot,
        summary.steps,
        summary.run_steps,
        e.success_rate_pct,
        e.episodes,
        e.mean_steps,
        out.display()
    );
    Ok(())
}

/// SIGINT and SIGTERM set the returned flag (the training finishes its step, writes a
/// complete checkpoint set and stops); a second one ends the process at once, which leaves
/// the set on disk consistent too (every file of it is replaced by a rename).
fn stop_on_signals() -> Result<Arc<AtomicUsize>> {
    Ok(signal_flags()?.0)
}

/// The signal number once SIGINT or SIGTERM came (0 before), and the flag that makes the
/// next one end the process at once (128 + the signal). A first signal sets both.
fn signal_flags() -> Result<(Arc<AtomicUsize>, Arc<AtomicBool>)> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let which = Arc::new(AtomicUsize::new(0));
    let armed = Arc::new(AtomicBool::new(false));
    for signal in [SIGINT, SIGTERM] {
        // Registered first, so it sees `armed` as the previous signal left it.
        signal_hook::flag::register_conditional_shutdown(signal, 128 + signal, Arc::clone(&armed))?;
        signal_hook::flag::register_usize(signal, Arc::clone(&which), signal as usize)?;
        signal_hook::flag::register(signal, Arc::clone(&armed))?;
    }
    Ok((which, armed))
}

/// An interrupted run says how to continue: this very command line with `--resume`.
fn with_resume_command(err: pegrl::Error) -> pegrl::Error {
    match err {
        pegrl::Error::Interrupted {
            signal,
            signal_name,
            step,
            saved,
            resume,
        } if !resume.is_empty() && saved.contains("complete") => {
            let words = resume_words(std::env::args().collect());
            let quoted: Vec<String> = words.iter().map(|w| shell_word(w)).collect();
            pegrl::Error::Interrupted {
                signal,
                signal_name,
                step,
                saved,
                resume: format!("continue with: {}", quoted.join(" ")),
            }
        }
        other => other,
    }
}

/// The command line that continues a run: the same words with `--resume`, without `--init`
/// and `--keep-optimizer` (a resumed run continues its own weights and moments, and refuses them).
fn resume_words(words: Vec<String>) -> Vec<String> {
    let mut out = Vec::with_capacity(words.len() + 1);
    let mut words = words.into_iter();
    while let Some(w) = words.next() {
        match w.as_str() {
            "--init" => {
                words.next();
            }
            "--keep-optimizer" => {}
            _ if w.starts_with("--init=") => {}
            _ => out.push(w),
        }
    }
    if !out.iter().any(|w| w == "--resume") {
        out.push("--resume".into());
    }
    out
}

fn shell_word(w: &str) -> String {
    let plain = |c: char| c.is_ascii_alphanumeric() || "-_./=:+,@%".contains(c);
    if !w.is_empty() && w.chars().all(plain) {
        w.to_string()
    } else {
        format!("'{}'", w.replace('\'', "'\\''"))
    }
}

pub fn print_report(title: &str, r: &EvalReport) {
    println!("{title}");
    println!(
        "  success {:.1}% ({}/{})   mean steps {:.1} (successful: {})",
        r.success_rate_pct,
        r.successes,
        r.episodes,
        r.mean_steps,
        r.mean_steps_success
            .map_or("-".into(), |v| format!("{v:.1}"))
    );
    println!(
        "  collisions {}   timeouts {}   unstable {}   peak force mean {:.1} N, max {:.1} N   return {:.1} ± {:.1}",
        r.collisions,
        r.timeouts,
        r.unstable,
        r.mean_peak_force,
        r.max_peak_force,
        r.mean_return,
        r.std_return
    );
    if r.escaped > 0 {
        println!(
            "  the stall escape acted in {} of {} episodes",
            r.escaped, r.episodes
        );
    }
}

fn run_eval(args: &EvalArgs) -> Result<()> {
    let (mut env, mut policy) = args.who.build()?;
    let r = match args.drawn {
        Some(seed) => validate(&mut env, policy.as_mut(), args.episodes, seed)?,
        None => evaluate(&mut env, policy.as_mut(), args.episodes)?,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        let starts = match args.drawn {
            Some(seed) => format!("starts drawn from seed {seed}"),
            None => "fixed starts".into(),
        };
        let title = format!(
            "{} on {}, {} {starts}",
            args.who.describe(),
            args.who.robot,
            r.episodes
        );
        print_report(&title, &r);
        if args.who.policy == PolicyKind::Model
            && let Some(text) = read_meta(&args.who.model_path())?.recipe
        {
            println!("  recipe: {}", recipe::one_line(&text));
        }
    }
    Ok(())
}

/// "UR5e agent on the Panda, start 1": the caption of a picture of one episode.
fn episode_title(who: &PolicyArgs, start: usize) -> String {
    let actor = match who.policy {
        PolicyKind::Model => who
            .model_path()
            .file_name()
            .map_or("model".into(), |n| n.to_string_lossy().into_owned()),
        _ => who.describe(),
    };
    format!("{actor} on {}, start {start}", who.robot)
}

fn run_trace(args: &TraceArgs) -> Result<()> {
    let (mut env, mut policy) = args.who.build()?;
    let rows = trace::trace_episode(&mut env, policy.as_mut(), args.start)?;
    if let Some(plot) = &args.plot {
        let info = TracePlotInfo::new(episode_title(&args.who, args.start), env.task());
        plot_trace(plot, &rows, &info)?;
    }
    let csv = trace::to_csv(&rows);
    match &args.out {
        Some(path) => trace::write_trace(path, &csv)?,
        None if args.plot.is_none() => print!("{csv}"),
        None => {}
    }
    Ok(())
}

fn run_robustness(a: &RobustnessArgs) -> Result<()> {
    let task = task_config(&a.task)?;
    let path = a
        .variants
        .clone()
        .unwrap_or_else(|| project_root().join("configs/robustness.toml"));
    let mut variants = robustness::load_variants(&path, &task)?;
    if !a.only.is_empty() {
        if let Some(name) = a
            .only
            .iter()
            .find(|n| !variants.iter().any(|v| &v.name == *n))
        {
            bail!("no variant named '{name}' in {}", path.display());
        }
        variants.retain(|v| a.only.contains(&v.name));
    }
    if a.threads == 0 || a.threads > 64 {
        bail!("--threads {} must be in 1..=64", a.threads);
    }
    let acting = Acting::from(a.acting);
    let contenders: Vec<_> = robustness::contenders(&a.checkpoints, &a.agents)?
        .into_iter()
        .map(|c| c.acting(acting))
        .collect();
    for c in contenders.iter().filter_map(|c| c.model.as_ref()) {
        scenarios::load_agent(c)?;
    }
    let started = std::time::Instant::now();
    let cells = robustness::run(
        &contenders,
        &variants,
        &task,
        &pegrl::config::default_eval_starts_path(),
        a.threads,
    )?;
    robustness::write_report(&a.out, &variants, &contenders, &cells)?;
    println!("{}", robustness::markdown(&cells));
    println!(
        "wrote {}/robustness.{{md,json,png}} in {:.0} s",
        a.out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn run_render(args: &RenderArgs) -> Result<()> {
    let out = media::Output::from_path(&args.out)?;
    if args.frame.is_some() && !matches!(out, media::Output::Png(_)) {
        bail!(
            "--frame picks the step of a single .png; --out {} is not one",
            args.out.display()
        );
    }
    let (mut env, mut policy) = args.who.build()?;
    let opts = media::FilmOptions {
        width: args.width,
        height: args.height,
        shot: match args.shot {
            ShotKind::Close => Shot::Close,
            ShotKind::Wide => Shot::Wide,
        },
        every: args.every,
        frame: args.frame,
        title: episode_title(&args.who, args.start),
    };
    let s = media::film_episode(&mut env, policy.as_mut(), args.start, &opts, &out)?;
    println!(
        "{}: {} frames of {} steps ({}) in {:.1} s",
        args.out.display(),
        s.frames,
        s.steps,
        s.outcome
            .map_or("not finished".into(), |o| format!("{o:?}")),
        s.seconds
    );
    Ok(())
}

/// `pegrl study`: the training flags need `--train`; `--task` sets the evaluation's task too.
fn run_study(a: StudyArgs) -> Result<()> {
    if a.collect.is_some() && a.train {
        bail!("--collect reports on finished runs; it does not go with --train");
    }
    if !a.seeds.is_empty() && !a.train {
        bail!("--seeds sets the study's training runs; it needs --train");
    }
    if a.seeds.is_empty() && (a.jobs != 2 || !a.recipes.is_empty()) {
        bail!("--jobs and --recipes set the runs of --seeds; they need --seeds");
    }
    if a.collect.is_none() && (a.robustness || a.variants.is_some()) {
        bail!("--robustness and --variants report on finished runs; they need --collect");
    }
    if a.variants.is_some() && !a.robustness {
        bail!("--variants sets the variants of --robustness; it needs --robustness");
    }
    if a.threads != 1 && !a.train {
        bail!(
            "--threads {} sets the learner threads of training runs; it needs --train",
            a.threads
        );
    }
    if let Some(dir) = &a.collect {
        return collect_seeds(dir, &a);
    }
    if !a.seeds.is_empty() {
        return train_seeds(&a);
    }
    let train_only = [
        ("--seed", a.seed.is_some()),
        ("--config", a.config.is_some()),
        ("--ur5e-steps", a.ur5e_steps.is_some()),
        ("--panda-steps", a.panda_steps.is_some()),
        ("--finetune-steps", a.finetune_steps.is_some()),
    ];
    if let Some((flag, _)) = train_only.iter().find(|(_, given)| *given && !a.train) {
        bail!("{flag} sets the study's training runs; it needs --train");
    }
    let train = a.train.then(|| StudyTraining {
        seed: a.seed,
        steps: [a.ur5e_steps, a.panda_steps, a.finetune_steps],
        task: a.task.clone(),
        sac: a.config.clone(),
    });
    let checkpoints = match (a.checkpoints, a.train) {
        (Some(dir), _) => dir,
        (None, false) => project_root().join("checkpoints"),
        (None, true) => {
            let seed = match a.seed {
                Some(seed) => seed,
                None => Recipe::load(&Recipe::shipped_paths()[0])?.seed,
            };
            project_root().join(format!("runs/study-seed{seed}"))
        }
    };
    let options = scenarios::StudyOptions {
        train,
        checkpoints,
        out: a.out.unwrap_or_else(|| PathBuf::from("results")),
        episodes: a.episodes,
        task: a.task,
        acting: Acting::from(a.acting),
    };
    with_learner_threads(a.threads, || scenarios::run_study(&options))??;
    Ok(())
}

/// `pegrl study --train --seeds …`: every (recipe, seed) as its own process, then the report.
fn train_seeds(a: &StudyArgs) -> Result<()> {
    if a.seed.is_some() {
        bail!("--seed and --seeds: give the seeds with --seeds only");
    }
    if a.jobs == 0 {
        bail!("--jobs 0: at least one run must train at a time");
    }
    check_learner_threads(a.threads)?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if a.jobs * a.threads > cores {
        bail!(
            "--jobs {} × --threads {} needs {} cores, this machine has {cores}: \
             the learner threads would spin against each other",
            a.jobs,
            a.threads,
            a.jobs * a.threads
        );
    }
    let dir = a
        .checkpoints
        .clone()
        .unwrap_or_else(|| project_root().join("runs/seeds"));
    let steps = [a.ur5e_steps, a.panda_steps, a.finetune_steps];
    let shipped = Recipe::shipped_paths();
    let names: Vec<String> = shipped.iter().map(|p| Recipe::name(p)).collect();
    let recipes = if a.recipes.is_empty() {
        shipped.to_vec()
    } else {
        a.recipes.clone()
    };
    let args_for = |name: &str| {
        let mut args = Vec::new();
        if let Some(n) = names.iter().position(|x| x == name).and_then(|i| steps[i]) {
            args.extend(["--steps".to_string(), n.to_string()]);
        }
        for (flag, path) in [("--task", &a.task), ("--config", &a.config)] {
            if let Some(path) = path {
                args.extend([flag.to_string(), path.display().to_string()]);
            }
        }
        if a.threads != 1 {
            args.extend(["--threads".to_string(), a.threads.to_string()]);
        }
        args
    };
    let runs = seeds::plan(&recipes, &a.seeds, &args_for)?;
    let (stop, armed) = signal_flags()?;
    let exe = std::env::current_exe()?;
    let trained = seeds::run_all(&runs, &dir, a.jobs, &exe, Some(&stop));
    // Stopped: the report would be over unfinished runs; say how to go on instead.
    let signal = stop.load(Ordering::SeqCst) as i32;
    if signal != 0 {
        return Err(pegrl::Error::StudyInterrupted {
            signal,
            signal_name: pegrl::error::signal_name(signal),
            resume: std::env::args().collect::<Vec<_>>().join(" "),
        }
        .into());
    }
    trained?;
    // Nothing is left to save: a signal during the report ends the process at once.
    armed.store(true, Ordering::SeqCst);
    collect_seeds(&dir, a)
}

/// `pegrl study --collect DIR` (and the end of `--seeds`).
fn collect_seeds(dir: &Path, a: &StudyArgs) -> Result<()> {
    let task = task_config(&a.task)?;
    let out = a.out.clone().unwrap_or_else(|| dir.to_path_buf());
    // The variants are checked before the runs are evaluated, so a bad file fails at once.
    let variants = if a.robustness {
        let path = a
            .variants
            .clone()
            .unwrap_or_else(|| project_root().join("configs/robustness.toml"));
        Some(robustness::load_variants(&path, &task)?)
    } else {
        None
    };
    let acting = Acting::from(a.acting);
    let runs = collect::collect(dir, &out, &task, a.episodes, acting)?;
    println!(
        "{} runs of {}: report in {}",
        runs.len(),
        dir.display(),
        out.join("seeds.md").display()
    );
    if let Some(variants) = variants {
        let contenders = collect::robustness_contenders(&runs, acting);
        let cells = robustness::run(
            &contenders,
            &variants,
            &task,
            &pegrl::config::default_eval_starts_path(),
            2,
        )?;
        robustness::write_report(&out, &variants, &contenders, &cells)?;
        println!(
            "robustness per seed in {}",
            out.join("robustness.md").display()
        );
    }
    Ok(())
}

/// Every count of `bench` must be at least 1 (a median of nothing is no figure), and the
/// training rate, a difference of two timed runs, needs 100 steps to rise above the noise.
fn bench_counts(a: &BenchArgs) -> pegrl::Result<()> {
    for (flag, n, least) in [
        ("--gradient-steps", a.gradient_steps as u64, 1),
        ("--env-steps", a.env_steps as u64, 1),
        ("--train-steps", a.train_steps, 100),
    ] {
        if n < least {
            return Err(pegrl::Error::Invalid(format!(
                "{flag} {n}: must be at least {least}"
            )));
        }
    }
    Ok(())
}

pub fn run(cli: Cli) -> Result<()> {
    // Every command but the Pendulum check reads configs/: say at once where it was looked for.
    if !matches!(cli.command, Command::Pendulum(_)) {
        pegrl::config::find_project_root()?;
    }
    match cli.command {
        Command::Train(a) => with_learner_threads(a.threads, || run_train(&a))?,
        Command::Eval(a) => run_eval(&a),
        Command::Study(a) => run_study(a),
        Command::Robustness(a) => run_robustness(&a),
        Command::Bench(a) => with_learner_threads(a.threads, || {
            bench_counts(&a).and_then(|()| {
                bench::run_bench(
                    a.sac.as_deref(),
                    a.gradient_steps,
                    a.env_steps,
                    a.train_steps,
                )
            })
        })?
        .map(|_| ())
        .map_err(Into::into),
        Command::Trace(a) => run_trace(&a),
        Command::Render(a) => run_render(&a),
        Command::Pendulum(a) => {
            let r = pegrl::study::pendulum::pendulum_benchmark(a.steps, a.seed)?;
            println!("{}", serde_json::to_string_pretty(&r)?);
            Ok(())
        }
    }
}
