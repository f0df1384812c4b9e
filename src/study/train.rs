//! The training loop: SAC on any [`Environment`] with random warm-up, periodic deterministic
//! evaluation, a CSV log, periodic atomic checkpoints, fine-tuning from a checkpoint and resume.
//!
//! Follows SB3 `common/off_policy_algorithm.py` (`collect_rollouts`, `_store_transition`):
//! one env step, store `(s, a, r, s', terminated, truncated)`, then `gradient_steps` updates once
//! past `learning_starts`. Evaluation uses the same environment, so it runs at the next episode
//! boundary after it falls due, never in the middle of a training episode.

use std::collections::VecDeque;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::eval::{Deterministic, EvalReport, evaluate, validate};
use crate::env::{Environment, Outcome, Policy};
use crate::error::{Error, Result};
use crate::sac::checkpoint::CheckpointInfo;
use crate::sac::{
    Backend, Batch, LoadOptions, ReplayBuffer, SacAgent, SacConfig, Transition, UpdateStats,
};

/// Default demonstrations for a run from scratch on the peg-in-hole task: 50 scripted
/// episodes (≈ 5k transitions) with action noise of std 0.1.
pub const DEMO_EPISODES: usize = 50;
pub const DEMO_NOISE: f32 = 0.1;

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
    /// Show an indicatif progress bar.
    pub progress: bool,
    /// Not on resume: episodes of the demonstrator (see [`train_with_demonstrator`]) put in
    /// their own buffer before the first step. They count as environment steps.
    pub demo_episodes: usize,
    /// Standard deviation of the Gaussian noise added to each demonstrated action component.
    pub demo_noise: f32,
    /// At each periodic evaluation also run `eval_episodes` validation episodes (fixed
    /// training-distribution starts, not the test starts) and keep the agent that did best
    /// there as `<out>.best.mpk` (success first, then fewer steps). SB3's EvalCallback keeps
    /// a best model the same way; SAC's evaluation success swings by tens of points between
    /// checkpoints here.
    pub keep_best: bool,
    /// Gradient steps taken at env steps up to this one update the critics only (actor and
    /// entropy coefficient frozen). For fine-tuning: the other robot's critic is fitted to the
    /// new robot before it steers the actor (and filters the demonstrations to clone).
    pub critic_only_until: u64,
}

/// Seed of the first validation start (`validate`); far from any training seed's stream.
pub const VALIDATION_SEED: u64 = 0x5EED_0000_0000;

/// The best validation result so far, kept beside the best checkpoint so a resumed run
/// knows what to beat.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct BestRecord {
    pub step: u64,
    pub success_pct: f64,
    pub mean_steps: f64,
}

impl BestRecord {
    fn beaten_by(&self, r: &EvalReport) -> bool {
        r.success_rate_pct > self.success_pct
            || (r.success_rate_pct == self.success_pct && r.mean_steps < self.mean_steps)
    }
}

/// Where the best agent of a run is kept.
pub fn best_path(out: &Path) -> PathBuf {
    out.with_extension("best.mpk")
}

impl TrainOptions {
    pub fn new(steps: u64, seed: u64) -> Self {
        Self {
            steps,
            seed,
            out: None,
            log: None,
            eval_every: 10_000,
            eval_episodes: 10,
            checkpoint_every: 50_000,
            init: None,
            keep_optimizer: false,
            resume: false,
            env_name: String::new(),
            task_config: String::new(),
            progress: true,
            demo_episodes: 0,
            demo_noise: 0.0,
            keep_best: false,
            critic_only_until: 0,
        }
    }

    fn log_path(&self) -> Option<PathBuf> {
        self.log
            .clone()
            .or_else(|| self.out.as_ref().map(|p| p.with_extension("csv")))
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

struct CsvLog {
    path: PathBuf,
    file: BufWriter<File>,
}

impl CsvLog {
    fn open(path: &Path, append: bool) -> Result<Self> {
        let io = |source| Error::Io {
            path: path.to_path_buf(),
            source,
        };
        if let Some(dir) = path.parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let existed = append && path.exists();
        let file = if append {
            OpenOptions::new()
                .create(true)
                .append(true)
                .open(path)
                .map_err(io)?
        } else {
            File::create(path).map_err(io)?
        };
        let mut log = Self {
            path: path.to_path_buf(),
            file: BufWriter::new(file),
        };
        if !existed {
            log.line(CSV_HEADER)?;
        }
        Ok(log)
    }
    fn line(&mut self, s: &str) -> Result<()> {
        writeln!(self.file, "{s}")
            .and_then(|_| self.file.flush())
            .map_err(|source| Error::Io {
                path: self.path.clone(),
                source,
            })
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
    train_with_demonstrator(env, config, opts, None)
}

/// [`train`], seeding the replay buffer of a run from scratch with `opts.demo_episodes`
/// episodes of `demonstrator` (noisy actions, stored like any other transition; SAC is
/// off-policy, so it learns from them as from its own). Without them the agent must stumble on
/// the hole by chance before the success bonus reaches its critic: without them no run
/// inserted once in 150k steps (docs/experiments.md). Fine-tuned runs take them too (on the new robot, so
/// scratch and fine-tuned runs see the same demonstrations and differ only in the initial
/// agent); resumed runs take none, their demonstrations are reloaded from `<out>.demos`.
pub fn train_with_demonstrator(
    env: &mut dyn Environment,
    config: &SacConfig,
    opts: &TrainOptions,
    demonstrator: Option<&mut dyn Policy>,
) -> Result<TrainSummary> {
    config.validate().map_err(Error::Invalid)?;
    let (obs_size, act_size) = (env.observation_size(), env.action_size());
    if opts.eval_episodes == 0 || opts.eval_episodes > env.eval_starts() {
        return Err(Error::Invalid(format!(
            "eval_episodes {} must be in 1..={} (the environment's fixed starts)",
            opts.eval_episodes,
            env.eval_starts()
        )));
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
    let (mut agent, start_step, warmup) = if opts.resume {
        let out = opts
            .out
            .as_ref()
            .ok_or_else(|| Error::Invalid("resume needs the checkpoint path (out)".into()))?;
        let (mut agent, meta) = load(out, true)?;
        agent.set_learning_config(merge_sizes(config, &meta.sac))?;
        (agent, meta.env_steps, false)
    } else if let Some(init) = &opts.init {
        let (mut agent, _meta) = load(init, opts.keep_optimizer)?;
        agent.set_learning_config(merge_sizes(config, agent.config()))?;
        (agent, 0, false)
    } else {
        (
            SacAgent::<Backend>::new(config.clone(), obs_size, act_size, opts.seed, &device)?,
            0,
            true,
        )
    };
    let cfg = agent.config().clone();
    // Reseed from seed and step so a resumed run does not replay the first run's noise.
    let mut rng =
        StdRng::seed_from_u64(opts.seed.wrapping_mul(0x9E37_79B9).wrapping_add(start_step));
    agent.reseed(opts.seed.wrapping_add(start_step).wrapping_add(1));

    let run_steps = opts.steps.saturating_sub(start_step);
    let capacity = cfg
        .buffer_size
        .min(opts.steps.max(1) as usize)
        .max(cfg.batch_size);
    let buffer_file = opts.out.as_ref().map(|p| p.with_extension("buffer"));
    let demos_file = opts.out.as_ref().map(|p| p.with_extension("demos"));
    let mut buffer = match (&buffer_file, opts.resume) {
        (Some(path), true) if path.is_file() => {
            load_buffer(path, obs_size, act_size)?.resized(capacity)?
        }
        _ => ReplayBuffer::new(capacity, obs_size, act_size)?,
    };
    // Demonstrations live apart so that they are never overwritten and can be cloned.
    let demo_capacity = (opts.demo_episodes * 1000).max(1);
    let mut demos = match (&demos_file, opts.resume) {
        (Some(path), true) if path.is_file() => load_buffer(path, obs_size, act_size)?,
        _ => ReplayBuffer::new(demo_capacity, obs_size, act_size)?,
    };
    let demo_rows = (cfg.demo_fraction * cfg.batch_size as f32).round() as usize;
    let mut log = match opts.log_path() {
        Some(p) => Some(CsvLog::open(&p, opts.resume)?),
        None => None,
    };
    let info = |steps: u64| CheckpointInfo {
        env_name: opts.env_name.clone(),
        env_steps: steps,
        task_config: opts.task_config.clone(),
    };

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

    let started = Instant::now();
    let mut batch = Batch::default();
    let mut last: Option<UpdateStats> = None;
    let mut recent: VecDeque<(f64, bool)> = VecDeque::new();
    let mut evaluations = Vec::new();
    let mut eval_due = false;
    let mut episodes = 0u64;
    let mut random_action = vec![0.0f32; act_size];

    let mut demo_steps = 0u64;
    if let (false, Some(demo)) = (opts.resume, demonstrator) {
        let noise = Normal::new(0.0f32, opts.demo_noise.max(0.0))
            .map_err(|e| Error::Invalid(format!("demo noise: {e}")))?;
        for _ in 0..opts.demo_episodes {
            if demo_steps >= run_steps {
                break;
            }
            demo.begin_episode();
            let mut obs = env.reset(&mut rng)?;
            let (mut ret, mut len) = (0.0f64, 0u64);
            loop {
                let mut action = demo.act(&obs);
                for x in action.iter_mut() {
                    *x = (*x + noise.sample(&mut rng)).clamp(-1.0, 1.0);
                }
                let s = env.step(&action);
                demos.push(Transition {
                    obs: &obs,
                    action: &action,
                    reward: s.reward,
                    next_obs: &s.observation,
                    terminated: s.terminated,
                    truncated: s.truncated,
                });
                ret += s.reward as f64;
                len += 1;
                demo_steps += 1;
                if s.done() {
                    episodes += 1;
                    if let Some(log) = log.as_mut() {
                        log.line(&format!(
                            "demo,{},{episodes},{ret:.4},{len},{},{},,,,,,,",
                            start_step + demo_steps,
                            (s.outcome == Some(Outcome::Success)) as u8,
                            outcome_name(s.outcome)
                        ))?;
                    }
                    break;
                }
                if demo_steps >= run_steps {
                    break;
                }
                obs = s.observation;
            }
        }
        bar.set_position(start_step + demo_steps);
    }
    // `learning_starts` random steps follow the demonstrations, so the critic also sees
    // what bad actions lead to.
    let first_step = start_step + demo_steps + 1;

    let mut best = match &opts.out {
        Some(out) if opts.resume && best_json_path(out).is_file() => Some(read_best(out)?),
        _ => None,
    };
    let mut obs = env.reset(&mut rng)?;
    let (mut ep_return, mut ep_len) = (0.0f64, 0u64);

    for step in first_step..=opts.steps {
        let action = if warmup && step <= start_step + demo_steps + cfg.learning_starts {
            for x in random_action.iter_mut() {
                *x = rng.gen_range(-1.0..=1.0);
            }
            random_action.clone()
        } else {
            agent.act(&obs, false)
        };
        let s = env.step(&action);
        buffer.push(Transition {
            obs: &obs,
            action: &action,
            reward: s.reward,
            next_obs: &s.observation,
            terminated: s.terminated,
            truncated: s.truncated,
        });
        ep_return += s.reward as f64;
        ep_len += 1;

        // From scratch: learn after `learning_starts` (SB3: `num_timesteps > learning_starts`).
        // From a checkpoint: as soon as the fresh buffer holds one batch.
        let ready = if warmup {
            step > start_step + demo_steps + cfg.learning_starts
        } else {
            buffer.len() >= cfg.batch_size
        };
        if ready {
            for _ in 0..cfg.gradient_steps {
                if demos.is_empty() {
                    buffer.sample_into(cfg.batch_size, &mut rng, &mut batch);
                } else {
                    buffer.sample_mixed_into(
                        &demos,
                        demo_rows,
                        cfg.batch_size,
                        &mut rng,
                        &mut batch,
                    );
                }
                last = Some(if step <= opts.critic_only_until {
                    agent.update_critic(&batch)
                } else {
                    agent.update(&batch)
                });
            }
        }
        if opts.eval_every > 0 && step % opts.eval_every == 0 {
            eval_due = true;
        }

        if s.done() {
            episodes += 1;
            let success = s.outcome == Some(Outcome::Success);
            recent.push_back((ep_return, success));
            if recent.len() > 100 {
                recent.pop_front();
            }
            let sps = (step - start_step) as f64 / started.elapsed().as_secs_f64().max(1e-9);
            if let Some(log) = log.as_mut() {
                let (c, a, al) = last.map_or((f32::NAN, f32::NAN, agent.alpha()), |u| {
                    (u.critic_loss, u.actor_loss, u.alpha)
                });
                log.line(&format!(
                    "episode,{step},{episodes},{ep_return:.4},{ep_len},{},{},{c:.6},{a:.6},{al:.6},{sps:.1},,,",
                    success as u8,
                    outcome_name(s.outcome)
                ))?;
            }
            let n = recent.len() as f64;
            let mean_ret = recent.iter().map(|r| r.0).sum::<f64>() / n;
            let succ = 100.0 * recent.iter().filter(|r| r.1).count() as f64 / n;
            bar.set_message(format!(
                "success {succ:.0}% return {mean_ret:.1} α {:.3}",
                agent.alpha()
            ));
            if eval_due {
                eval_due = false;
                let report = evaluate(env, &mut Deterministic(&mut agent), opts.eval_episodes)?;
                log_eval(log.as_mut(), "eval", step, episodes, &report, sps)?;
                evaluations.push((step, report));
                if let (true, Some(out)) = (opts.keep_best, &opts.out) {
                    let v = validate(
                        env,
                        &mut Deterministic(&mut agent),
                        opts.eval_episodes,
                        VALIDATION_SEED,
                    )?;
                    log_eval(log.as_mut(), "valid", step, episodes, &v, sps)?;
                    keep_if_best(&mut best, &v, &agent, out, &info(step))?;
                }
            }
            obs = env.reset(&mut rng)?;
            ep_return = 0.0;
            ep_len = 0;
        } else {
            obs = s.observation;
        }

        if opts.checkpoint_every > 0
            && step % opts.checkpoint_every == 0
            && let Some(out) = &opts.out
        {
            save_buffer(&buffer, buffer_file.as_deref())?;
            if !demos.is_empty() {
                save_buffer(&demos, demos_file.as_deref())?;
            }
            agent.save(out, &info(step))?;
        }
        bar.set_position(step);
    }
    bar.finish_and_clear();

    let elapsed = started.elapsed().as_secs_f64().max(1e-9);
    let sps = run_steps as f64 / elapsed;
    let final_eval = evaluate(env, &mut Deterministic(&mut agent), opts.eval_episodes)?;
    log_eval(
        log.as_mut(),
        "eval",
        opts.steps.max(start_step),
        episodes,
        &final_eval,
        sps,
    )?;
    let end_step = opts.steps.max(start_step);
    if let (true, Some(out)) = (opts.keep_best, &opts.out) {
        let v = validate(
            env,
            &mut Deterministic(&mut agent),
            opts.eval_episodes,
            VALIDATION_SEED,
        )?;
        log_eval(log.as_mut(), "valid", end_step, episodes, &v, sps)?;
        keep_if_best(&mut best, &v, &agent, out, &info(end_step))?;
    }
    if let Some(out) = &opts.out {
        save_buffer(&buffer, buffer_file.as_deref())?;
        if !demos.is_empty() {
            save_buffer(&demos, demos_file.as_deref())?;
        }
        agent.save(out, &info(opts.steps.max(start_step)))?;
    }
    Ok(TrainSummary {
        steps: opts.steps.max(start_step),
        run_steps,
        episodes,
        steps_per_second: sps,
        final_eval,
        evaluations,
        checkpoint: opts.out.clone(),
        last_update: last,
    })
}

/// The replay buffer saved beside a checkpoint (`<out>.buffer`), for exact resumes.
fn load_buffer(path: &Path, obs_size: usize, act_size: usize) -> Result<ReplayBuffer> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let buffer = ReplayBuffer::from_bytes(&bytes)
        .map_err(|e| Error::Invalid(format!("{}: {e}", path.display())))?;
    if buffer.sizes() != (obs_size, act_size) {
        return Err(Error::Invalid(format!(
            "{}: replay buffer holds sizes {:?}, the environment has ({obs_size}, {act_size})",
            path.display(),
            buffer.sizes()
        )));
    }
    Ok(buffer)
}

fn save_buffer(buffer: &ReplayBuffer, path: Option<&Path>) -> Result<()> {
    match path {
        Some(p) => crate::sac::checkpoint::write_atomic(p, &buffer.to_bytes()),
        None => Ok(()),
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

/// Save `agent` as the run's best when its validation `v` beats the record so far.
fn keep_if_best(
    best: &mut Option<BestRecord>,
    v: &EvalReport,
    agent: &SacAgent<Backend>,
    out: &Path,
    info: &CheckpointInfo,
) -> Result<()> {
    if best.is_some_and(|b| !b.beaten_by(v)) {
        return Ok(());
    }
    let record = BestRecord {
        step: info.env_steps,
        success_pct: v.success_rate_pct,
        mean_steps: v.mean_steps,
    };
    agent.save(&best_path(out), info)?;
    let json = serde_json::to_vec_pretty(&record)
        .map_err(|e| Error::Invalid(format!("best record: {e}")))?;
    crate::sac::checkpoint::write_atomic(&best_json_path(out), &json)?;
    *best = Some(record);
    Ok(())
}

fn best_json_path(out: &Path) -> PathBuf {
    out.with_extension("best.json")
}

fn read_best(out: &Path) -> Result<BestRecord> {
    let path = best_json_path(out);
    let text = std::fs::read_to_string(&path).map_err(|source| Error::Io {
        path: path.clone(),
        source,
    })?;
    serde_json::from_str(&text)
        .map_err(|e| Error::Invalid(format!("{}: unreadable best record: {e}", path.display())))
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
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn best_is_more_success_then_fewer_steps() {
        let record = BestRecord {
            step: 1,
            success_pct: 50.0,
            mean_steps: 100.0,
        };
        let report = |success_rate_pct, mean_steps| EvalReport {
            success_rate_pct,
            mean_steps,
            ..Default::default()
        };
        assert!(record.beaten_by(&report(55.0, 150.0)));
        assert!(record.beaten_by(&report(50.0, 90.0)));
        assert!(!record.beaten_by(&report(50.0, 100.0)));
        assert!(!record.beaten_by(&report(45.0, 10.0)));
    }
}
