//! Command-line interface: parse with clap, validate once, run one subcommand.
//!
//! `train`, `eval`, `study`, `bench` and `pendulum`; every error reaches `main` as one line.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize};

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand, ValueEnum};

use pegrl::config::{RobotProfile, TaskConfig, project_root};
use pegrl::env::Policy;
use pegrl::sac::SacConfig;
use pegrl::sac::{Backend, SacAgent};
use pegrl::sim::PegInHoleEnv;
use pegrl::sim::scripted::{ScriptParams, ScriptedPolicy};
use pegrl::study::eval::EvalReport;
use pegrl::study::eval::evaluate;
use pegrl::study::train::{DEMO_EPISODES, DEMO_NOISE, TrainOptions, train_with_demonstrator};
use pegrl::study::{bench, scenarios, trace};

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
    /// Performance figures: SAC gradient step, environment overhead, training steps/s.
    Bench(BenchArgs),
    /// Record one episode step by step as CSV (tip, goal, force, moment, action, reward).
    Trace(TraceArgs),
    /// Learner sanity check on Pendulum (RL Zoo reports −157 ± 89 after 20k steps).
    Pendulum(PendulumArgs),
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Robot profile name (configs/robots/<name>.toml).
    #[arg(long)]
    pub robot: String,
    /// Start from this checkpoint's weights (fine-tuning); never overwritten.
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// Total environment steps.
    #[arg(long, default_value_t = 200_000)]
    pub steps: u64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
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
    /// With --resume: continue even if --robot or --task differ from the checkpoint's.
    #[arg(long)]
    pub accept_changes: bool,
    /// Periodic deterministic evaluation every N steps.
    #[arg(long, default_value_t = 10_000)]
    pub eval_every: u64,
    /// Fixed starts per periodic evaluation.
    #[arg(long, default_value_t = 20)]
    pub eval_episodes: usize,
    /// Checkpoint every N steps.
    #[arg(long, default_value_t = 5_000)]
    pub checkpoint_every: u64,
    /// Episodes of the scripted search kept as demonstrations (from scratch and fine-tuning).
    #[arg(long, default_value_t = DEMO_EPISODES)]
    pub demos: usize,
    /// Gaussian noise (std, in action units) added to the demonstrated actions.
    #[arg(long, default_value_t = DEMO_NOISE)]
    pub demo_noise: f32,
    /// The scripted search that demonstrates.
    #[arg(long, value_enum, default_value_t = Demonstrator::Spiral)]
    pub demonstrator: Demonstrator,
    /// Update only the critics up to this env step (the actor acts but does not learn); for
    /// fine-tuning, so the new robot's critic steers the actor. 0: off.
    #[arg(long, default_value_t = 0)]
    pub critic_only_until: u64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Demonstrator {
    /// Spiral search around the given goal.
    Spiral,
    /// Moment-guided search (spiral where the moment says nothing).
    Moment,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PolicyKind {
    /// The SAC checkpoint given by --model (deterministic: tanh of the mean).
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
}

impl PolicyArgs {
    fn model_path(&self) -> PathBuf {
        self.model.clone().unwrap_or_else(|| {
            project_root()
                .join("checkpoints")
                .join(format!("{}.mpk", self.robot))
        })
    }

    fn describe(&self) -> String {
        match self.policy {
            PolicyKind::Model => format!("model {}", self.model_path().display()),
            PolicyKind::Scripted => "scripted spiral search".into(),
            PolicyKind::Straight => "straight descent".into(),
            PolicyKind::Moment => "moment-guided search".into(),
        }
    }

    /// The environment and the policy, both validated.
    fn build(&self) -> Result<(PegInHoleEnv, Box<dyn Policy>)> {
        RobotProfile::by_name(&self.robot)?;
        let task = task_config(&self.task)?;
        let env = PegInHoleEnv::by_name(&self.robot, task.clone())?;
        let policy: Box<dyn Policy> = match self.policy {
            PolicyKind::Model => Box::new(AgentPolicy(scenarios::load_agent(&self.model_path())?)),
            PolicyKind::Scripted => Box::new(ScriptedPolicy::spiral(&task)),
            PolicyKind::Moment => Box::new(ScriptedPolicy::new(&task, ScriptParams::moment())),
            PolicyKind::Straight => Box::new(ScriptedPolicy::straight(&task)),
        };
        Ok((env, policy))
    }
}

/// A loaded agent acting deterministically (tanh of the mean).
struct AgentPolicy(SacAgent<Backend>);

impl Policy for AgentPolicy {
    fn act(&mut self, observation: &[f32]) -> Vec<f32> {
        self.0.act(observation, true)
    }
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    #[command(flatten)]
    pub who: PolicyArgs,
    /// Number of fixed starts (the first N of configs/eval_starts.toml).
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct StudyArgs {
    /// Retrain all three agents from scratch first (long), then evaluate them.
    #[arg(long)]
    pub train: bool,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Where checkpoints are read from [default: checkpoints; with --train:
    /// runs/study-seed<S>, where the runs go (in train/, resumable) and their best agents
    /// are shipped; the shipped checkpoints are never overwritten by default].
    #[arg(long)]
    pub checkpoints: Option<PathBuf>,
    /// Where the table, JSON and charts go.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Fixed starts per scenario.
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// With --train: steps for UR5e, Panda and the fine-tuning (the shipped runs' lengths).
    #[arg(long, default_value_t = 110_000)]
    pub ur5e_steps: u64,
    #[arg(long, default_value_t = 150_000)]
    pub panda_steps: u64,
    #[arg(long, default_value_t = 90_000)]
    pub finetune_steps: u64,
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

fn sac_config(path: &Option<PathBuf>) -> Result<SacConfig> {
    let path = path
        .clone()
        .unwrap_or_else(|| project_root().join("configs/sac.toml"));
    Ok(SacConfig::load(&path)?)
}

fn default_out(args: &TrainArgs) -> PathBuf {
    let name = match &args.init {
        Some(init) => format!(
            "{}_from_{}.mpk",
            args.robot,
            init.file_stem().and_then(|s| s.to_str()).unwrap_or("init")
        ),
        None => format!("{}.mpk", args.robot),
    };
    project_root().join("runs").join(name)
}

fn run_train(args: &TrainArgs) -> Result<()> {
    let task = task_config(&args.task)?;
    let sac = sac_config(&args.config)?;
    let mut env = PegInHoleEnv::by_name(&args.robot, task.clone())?;
    let out = args.out.clone().unwrap_or_else(|| default_out(args));
    if let Some(init) = &args.init
        && !init.exists()
    {
        bail!("--init checkpoint {} not found", init.display());
    }
    // Whether `out` exists is checked under the run's lock, by the training itself.
    let mut opts = TrainOptions::new(args.steps, args.seed);
    opts.out = Some(out.clone());
    opts.eval_every = args.eval_every;
    opts.eval_episodes = args.eval_episodes;
    opts.checkpoint_every = args.checkpoint_every;
    opts.init = args.init.clone();
    opts.keep_optimizer = args.keep_optimizer;
    opts.keep_best = true;
    opts.critic_only_until = args.critic_only_until;
    opts.resume = args.resume;
    opts.env_name = args.robot.clone();
    opts.task_config = toml::to_string(&task).context("serialize task config")?;
    opts.progress = !args.quiet;
    opts.accept_changes = args.accept_changes;
    opts.stop = Some(stop_on_signals()?);
    opts.demo_episodes = args.demos;
    opts.demo_noise = args.demo_noise;
    let mut script = ScriptedPolicy::new(
        &task,
        match args.demonstrator {
            Demonstrator::Spiral => ScriptParams::spiral(),
            Demonstrator::Moment => ScriptParams::moment(),
        },
    );
    let summary = train_with_demonstrator(&mut env, &sac, &opts, Some(&mut script))
        .map_err(with_resume_command)?;
    let e = &summary.final_eval;
    println!(
        "trained {} for {} steps ({} this run, {:.0} steps/s): eval success {:.1}% over {} starts, mean steps {:.1}; checkpoint {}",
        args.robot,
        summary.steps,
        summary.run_steps,
        summary.steps_per_second,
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
    use signal_hook::consts::{SIGINT, SIGTERM};
    let which = Arc::new(AtomicUsize::new(0));
    let armed = Arc::new(AtomicBool::new(false));
    for signal in [SIGINT, SIGTERM] {
        // Registered first, so it sees `armed` as the previous signal left it.
        signal_hook::flag::register_conditional_shutdown(signal, 128 + signal, Arc::clone(&armed))?;
        signal_hook::flag::register_usize(signal, Arc::clone(&which), signal as usize)?;
        signal_hook::flag::register(signal, Arc::clone(&armed))?;
    }
    Ok(which)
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
            let mut words: Vec<String> = std::env::args().collect();
            if !words.iter().any(|w| w == "--resume") {
                words.push("--resume".into());
            }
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
}

fn run_eval(args: &EvalArgs) -> Result<()> {
    let (mut env, mut policy) = args.who.build()?;
    let r = evaluate(&mut env, policy.as_mut(), args.episodes)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        let title = format!(
            "{} on {}, {} fixed starts",
            args.who.describe(),
            args.who.robot,
            r.episodes
        );
        print_report(&title, &r);
    }
    Ok(())
}

fn run_trace(args: &TraceArgs) -> Result<()> {
    let (mut env, mut policy) = args.who.build()?;
    let csv = trace::trace_episode(&mut env, policy.as_mut(), args.start)?;
    match &args.out {
        Some(path) => trace::write_trace(path, &csv)?,
        None => print!("{csv}"),
    }
    Ok(())
}

/// Every count of `bench` must be at least 1 (a median of nothing is no figure).
fn bench_counts(a: &BenchArgs) -> pegrl::Result<()> {
    for (flag, n) in [
        ("--gradient-steps", a.gradient_steps as u64),
        ("--env-steps", a.env_steps as u64),
        ("--train-steps", a.train_steps),
    ] {
        if n == 0 {
            return Err(pegrl::Error::Invalid(format!(
                "{flag} 0: must be at least 1"
            )));
        }
    }
    Ok(())
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Train(a) => run_train(&a),
        Command::Eval(a) => run_eval(&a),
        Command::Study(a) => scenarios::run_study(&scenarios::StudyOptions {
            train: a.train,
            seed: a.seed,
            checkpoints: a.checkpoints.clone().unwrap_or_else(|| {
                if a.train {
                    project_root().join(format!("runs/study-seed{}", a.seed))
                } else {
                    project_root().join("checkpoints")
                }
            }),
            out: a.out,
            episodes: a.episodes,
            ur5e_steps: a.ur5e_steps,
            panda_steps: a.panda_steps,
            finetune_steps: a.finetune_steps,
        })
        .map(|_| ())
        .map_err(Into::into),
        Command::Bench(a) => bench_counts(&a)
            .and_then(|()| bench::run_bench(a.gradient_steps, a.env_steps, a.train_steps))
            .map(|_| ())
            .map_err(Into::into),
        Command::Trace(a) => run_trace(&a),
        Command::Pendulum(a) => {
            let r = pegrl::classic::pendulum_benchmark(a.steps, a.seed)?;
            println!("{}", serde_json::to_string_pretty(&r)?);
            Ok(())
        }
    }
}
