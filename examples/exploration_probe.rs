//! What a run explored, read from its saved replay buffer: per chunk of env steps, the
//! episode ends, how often and how close to the hole axis the tip came at the top face, how
//! deep it got, and the force it pressed with; with a checkpoint, the critic's value
//! Q(s, μ(s)) of the last chunk's near-face states by distance from the axis. Used to show why
//! plain SAC does not find the hole (docs/experiments.md, 2026-12-16).
//!
//! Positions come from the observation's goal error, so they are exact only on a task without
//! hole-position error (configs/task-paper.toml). Chunks count from the oldest transition the
//! buffer still holds (a run's buffer holds all of its steps up to `buffer_size`). A timeout is
//! an episode truncated at `max_steps`; a resumed run also truncates the episode it stopped in
//! (`ReplayBuffer::cut_episode`), which is not counted.
//!
//! cargo run --release --example exploration_probe -- TASK.toml RUN.buffer CHUNK [MODEL.mpk]

use std::path::Path;

use burn::module::AutodiffModule;
use burn::tensor::{Tensor, TensorData};
use pegrl::config::TaskConfig;
use pegrl::error::{Error, Result};
use pegrl::sac::buffer::{ReplayBuffer, Transition};
use pegrl::sim::task::OBSERVATION_SIZE;
use pegrl::study::scenarios::load_agent;

/// The tip is "at the face" below this height above the top face (m).
const NEAR_FACE: f64 = 0.002;
/// "Near the axis": within this of the hole axis (m).
const NEAR_AXIS: f64 = 0.001;
/// Rewards above this end an episode with the success bonus.
const SUCCESS_REWARD: f32 = 50.0;
/// Lateral buckets (m) of the value read-out.
const BUCKETS: [f64; 5] = [0.0005, 0.001, 0.002, 0.005, f64::INFINITY];

fn main() {
    if let Err(e) = run() {
        eprintln!("exploration_probe: {e}");
        std::process::exit(1);
    }
}

/// Tip position relative to the hole's top centre, and force, from one observation.
struct Seen {
    lateral: f64,
    height: f64,
    force: f64,
}

fn seen(task: &TaskConfig, obs: &[f32]) -> Seen {
    let e = |i: usize| f64::from(obs[i]) * task.observation.position;
    let f = |i: usize| f64::from(obs[9 + i]) * task.observation.force;
    Seen {
        lateral: e(0).hypot(e(1)),
        // error = goal − tip, the goal `goal_depth` below the face.
        height: -e(2) - task.reward.goal_depth,
        force: (f(0).powi(2) + f(1).powi(2) + f(2).powi(2)).sqrt(),
    }
}

fn run() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (task, buffer, chunk, model) = match args.as_slice() {
        [t, b, c] => (t, b, c, None),
        [t, b, c, m] => (t, b, c, Some(m)),
        _ => {
            return Err(Error::Invalid(
                "usage: exploration_probe TASK.toml RUN.buffer CHUNK [MODEL.mpk]".into(),
            ));
        }
    };
    let task = TaskConfig::load(Path::new(task))?;
    let chunk: usize = chunk
        .parse()
        .ok()
        .filter(|&c| c > 0)
        .ok_or_else(|| Error::Invalid(format!("CHUNK = {chunk:?} is not a positive number")))?;
    let bytes = std::fs::read(buffer).map_err(Error::io_at(Path::new(buffer)))?;
    let buffer = ReplayBuffer::from_bytes(&bytes)?;
    print_chunks(&task, &buffer, chunk);
    if let Some(model) = model {
        let from = buffer.len().saturating_sub(chunk);
        print_values(&task, &buffer, from, Path::new(model))?;
    }
    Ok(())
}

/// The `from`-th to `to`-th oldest stored transitions, in step order.
fn transitions(buffer: &ReplayBuffer, from: usize, to: usize) -> Vec<Transition<'_>> {
    let (oldest, n) = (buffer.oldest(), buffer.capacity());
    (from..to)
        .filter_map(|k| buffer.transition((oldest + k) % n))
        .collect()
}

/// For each stored transition in step order: does an episode time out there? A truncated row
/// is a timeout when its episode ran `max_steps` transitions; a resume's cut is shorter.
fn timeouts(buffer: &ReplayBuffer, max_steps: usize) -> Vec<bool> {
    let mut steps = 0;
    transitions(buffer, 0, buffer.len())
        .iter()
        .map(|t| {
            steps += 1;
            let timeout = t.truncated && steps == max_steps;
            if t.terminated || t.truncated {
                steps = 0;
            }
            timeout
        })
        .collect()
}

fn print_chunks(task: &TaskConfig, buffer: &ReplayBuffer, chunk: usize) {
    let gap = task.hole.clearance / 2.0;
    let timed_out = timeouts(buffer, task.reward.max_steps);
    println!(
        "| steps | episodes | successes | collisions | timeouts | at the face % | closest to the axis there (mm) | at the face within the gap % | deepest tip within 1 mm of the axis (mm) | mean force at the face (N) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for from in (0..buffer.len()).step_by(chunk) {
        let rows = transitions(buffer, from, (from + chunk).min(buffer.len()));
        let ends = |f: &dyn Fn(&Transition) -> bool| rows.iter().filter(|t| f(t)).count();
        let successes = ends(&|t| t.terminated && t.reward > SUCCESS_REWARD);
        let collisions = ends(&|t| t.terminated && t.reward <= SUCCESS_REWARD);
        let timeouts = timed_out[from..from + rows.len()]
            .iter()
            .filter(|&&t| t)
            .count();
        let face: Vec<Seen> = rows
            .iter()
            .map(|t| seen(task, t.obs))
            .filter(|s| s.height < NEAR_FACE)
            .collect();
        let closest = face.iter().map(|s| s.lateral).fold(f64::INFINITY, f64::min);
        let in_gap = face.iter().filter(|s| s.lateral < gap).count();
        // Only near the axis: beside the hole block the tip can go below the face level.
        let deepest = rows
            .iter()
            .map(|t| seen(task, t.next_obs))
            .filter(|s| s.lateral < NEAR_AXIS)
            .map(|s| s.height)
            .fold(f64::INFINITY, f64::min);
        let force = match face.len() {
            0 => "–".to_string(),
            n => format!(
                "{:.1}",
                face.iter().map(|s| s.force).sum::<f64>() / n as f64
            ),
        };
        println!(
            "| {}–{}k | {} | {successes} | {collisions} | {timeouts} | {:.1} | {} | {:.2} | {} | {force} |",
            from / 1000,
            (from + rows.len()) / 1000,
            successes + collisions + timeouts,
            100.0 * face.len() as f64 / rows.len() as f64,
            if face.is_empty() {
                "–".into()
            } else {
                format!("{:.2}", 1e3 * closest)
            },
            100.0 * in_gap as f64 / face.len().max(1) as f64,
            if deepest.is_finite() {
                format!("{:.2}", 1e3 * deepest)
            } else {
                "–".into()
            },
        );
    }
}

/// The critic's Q(s, μ(s)) over the near-face states from `from` on, by lateral bucket.
fn print_values(task: &TaskConfig, buffer: &ReplayBuffer, from: usize, model: &Path) -> Result<()> {
    let mut agent = load_agent(model)?;
    let rows = transitions(buffer, from, buffer.len());
    let mut buckets: Vec<(Vec<f32>, Vec<f32>)> = vec![(Vec::new(), Vec::new()); BUCKETS.len()];
    for t in &rows {
        let s = seen(task, t.obs);
        if s.height >= NEAR_FACE {
            continue;
        }
        let k = BUCKETS
            .iter()
            .position(|&b| s.lateral < b)
            .expect("last bucket is infinite");
        buckets[k].0.extend_from_slice(t.obs);
        buckets[k].1.extend(agent.act(t.obs, true));
    }
    let critic = agent.critic().valid();
    let device = Default::default();
    println!(
        "\n| distance from the axis at the face (mm) | states | Q(s, μ(s)) mean | min | max |"
    );
    println!("|---|---|---|---|---|");
    let mut lower = 0.0;
    for (k, (obs, act)) in buckets.into_iter().enumerate() {
        let n = obs.len() / OBSERVATION_SIZE;
        let label = format!(
            "{:.1}–{}",
            1e3 * lower,
            if BUCKETS[k].is_finite() {
                format!("{:.1}", 1e3 * BUCKETS[k])
            } else {
                "∞".into()
            }
        );
        lower = BUCKETS[k];
        if n == 0 {
            println!("| {label} | 0 | – | – | – |");
            continue;
        }
        let (o, a) = (obs.len() / n, act.len() / n);
        let obs = Tensor::from_data(TensorData::new(obs, [n, o]), &device);
        let act = Tensor::from_data(TensorData::new(act, [n, a]), &device);
        let q: Vec<f32> = critic
            .min_q(obs, act)
            .into_data()
            .to_vec()
            .map_err(|e| Error::Invalid(format!("{e:?}")))?;
        let mean = q.iter().sum::<f32>() / n as f32;
        let (lo, hi) = q
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &v| {
                (l.min(v), h.max(v))
            });
        println!("| {label} | {n} | {mean:.1} | {lo:.1} | {hi:.1} |");
    }
    Ok(())
}
