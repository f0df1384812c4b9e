//! `pegrl robustness`: every shipped agent and both scripted searches on named variants of
//! the cell (`configs/robustness.toml`): other friction, clearance, hole positions,
//! hole-position errors, starts, and the arm's servo response. Success with its 95 % Wilson
//! interval, steps, failures and peak force, as Markdown, JSON and a heat map.
//!
//! A variant is data: dotted keys of `configs/task.toml` to set, and which starts to use.
//! Evaluation never randomizes: `[randomize]` is dropped from every variant.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

use crate::config::{EpisodeStart, RobotProfile, TaskConfig, load_eval_starts};
use crate::error::{Error, Result};
use crate::sim::PegInHoleEnv;
use crate::sim::scripted::{ScriptParams, ScriptedPolicy};
use crate::sim::task::sample_start;
use crate::study::escape::Acting;
use crate::study::eval::{EvalReport, evaluate};
use crate::study::scenarios::{FINETUNED_MODEL, PANDA_MODEL, UR5E_MODEL, load_agent, observing_as};
use crate::study::stats::wilson_interval;

/// Which starts a variant runs.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum Starts {
    /// The fixed evaluation starts, their hole-position errors scaled by `goal_error_scale`.
    Fixed { goal_error_scale: f64 },
    /// `count` starts drawn from the variant task's `[start]` with `seed`.
    Sample { count: usize, seed: u64 },
}

/// One named change of the cell.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    pub name: String,
    /// Dotted task keys and their values, e.g. `"physics.friction" = 0.8`.
    #[serde(default)]
    pub set: BTreeMap<String, toml::Value>,
    /// Default: the fixed evaluation starts as they are.
    #[serde(default = "fixed_starts")]
    pub starts: Starts,
}

fn fixed_starts() -> Starts {
    Starts::Fixed {
        goal_error_scale: 1.0,
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct VariantsFile {
    variant: Vec<Variant>,
}

/// Upper bound on the starts of one variant (keeps a typo from running for hours).
pub const MAX_STARTS: usize = 10_000;

/// Load and check the variants file: names unique, every key and value valid for the task.
pub fn load_variants(path: &Path, task: &TaskConfig) -> Result<Vec<Variant>> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |message: String| Error::Config {
        path: path.to_path_buf(),
        message,
    };
    let file: VariantsFile = toml::from_str(&text).map_err(|e| bad(e.message().to_string()))?;
    let mut names = std::collections::BTreeSet::new();
    for v in &file.variant {
        if !names.insert(v.name.clone()) {
            return Err(bad(format!("variant '{}' appears twice", v.name)));
        }
        match v.starts {
            Starts::Fixed { goal_error_scale } if !(0.0..=100.0).contains(&goal_error_scale) => {
                return Err(bad(format!(
                    "variant '{}': goal_error_scale = {goal_error_scale} must be in [0, 100]",
                    v.name
                )));
            }
            Starts::Sample { count, .. } if count == 0 || count > MAX_STARTS => {
                return Err(bad(format!(
                    "variant '{}': count = {count} must be in 1..={MAX_STARTS}",
                    v.name
                )));
            }
            _ => {}
        }
        variant_task(task, v).map_err(|e| bad(format!("variant '{}': {e}", v.name)))?;
    }
    if file.variant.is_empty() {
        return Err(bad("no [[variant]] entries".into()));
    }
    Ok(file.variant)
}

/// The task of a variant: `nominal` with the variant's keys set, never randomized.
pub fn variant_task(nominal: &TaskConfig, variant: &Variant) -> Result<TaskConfig> {
    let mut value =
        toml::Value::try_from(nominal).map_err(|e| Error::Invalid(format!("task as TOML: {e}")))?;
    for (key, new) in &variant.set {
        let slot = key
            .split('.')
            .try_fold(&mut value, |v, part| v.get_mut(part))
            .ok_or_else(|| Error::Invalid(format!("no task key '{key}'")))?;
        *slot = new.clone();
    }
    let mut task: TaskConfig = value
        .try_into()
        .map_err(|e: toml::de::Error| Error::Invalid(e.message().to_string()))?;
    task.randomize = None;
    task.validate(Path::new("<variant>"))?;
    Ok(task)
}

/// The starts of a variant on its task.
pub fn variant_starts(
    variant: &Variant,
    task: &TaskConfig,
    fixed: &[EpisodeStart],
) -> Vec<EpisodeStart> {
    match variant.starts {
        Starts::Fixed { goal_error_scale } => fixed
            .iter()
            .map(|s| EpisodeStart {
                tip: s.tip,
                goal_error: s.goal_error.map(|e| e * goal_error_scale),
            })
            .collect(),
        Starts::Sample { count, seed } => {
            let mut rng = StdRng::seed_from_u64(seed);
            (0..count)
                .map(|_| sample_start(&task.start, &mut rng))
                .collect()
        }
    }
}

/// Who acts: a shipped checkpoint or a scripted search, on one arm.
#[derive(Debug, Clone, Serialize)]
pub struct Contender {
    pub label: String,
    pub robot: String,
    /// Checkpoint file, or `None` for a script.
    pub model: Option<PathBuf>,
    #[serde(skip)]
    pub script: Option<ScriptParams>,
    /// How a model acts (scripts ignore it).
    pub acting: Acting,
}

impl Contender {
    /// The same contender acting so if it is a model; on `tanh(mean)` its label ends
    /// "(mean)".
    pub fn acting(mut self, acting: Acting) -> Self {
        if self.model.is_some() {
            if acting == Acting::Mean && self.acting != acting {
                self.label.push_str(" (mean)");
            }
            self.acting = acting;
        }
        self
    }
}

/// Both scripted searches on `robot`, labelled `spiral, ARM` and `moment, ARM`.
pub fn searches(robot: &str, arm: &str) -> [Contender; 2] {
    [
        ("spiral", ScriptParams::spiral()),
        ("moment", ScriptParams::moment()),
    ]
    .map(|(name, params)| Contender {
        label: format!("{name}, {arm}"),
        robot: robot.into(),
        model: None,
        script: Some(params),
        acting: Acting::default(),
    })
}

/// The shipped agents' names (`--agents`): their checkpoint files without `.mpk`.
pub const AGENT_NAMES: [&str; 3] = ["ur5e", "panda", "panda_from_ur5e"];

/// The named shipped agents (all three when `agents` is empty) on the arm each was made
/// for, then both searches on every arm those agents use.
pub fn contenders(checkpoints: &Path, agents: &[String]) -> Result<Vec<Contender>> {
    if let Some(bad) = agents.iter().find(|a| !AGENT_NAMES.contains(&a.as_str())) {
        return Err(Error::Invalid(format!(
            "no shipped agent named '{bad}' (one of {})",
            AGENT_NAMES.join(", ")
        )));
    }
    let wanted = |name: &str| agents.is_empty() || agents.iter().any(|a| a == name);
    let agent = |label: &str, robot: &str, file: &str| Contender {
        label: label.into(),
        robot: robot.into(),
        model: Some(checkpoints.join(file)),
        script: None,
        acting: Acting::default(),
    };
    let mut out = Vec::new();
    if wanted("ur5e") {
        out.push(agent("UR5e agent", "ur5e", UR5E_MODEL));
        out.extend(searches("ur5e", "UR5e"));
    }
    if wanted("panda") {
        out.push(agent("Panda agent", "panda", PANDA_MODEL));
    }
    if wanted("panda_from_ur5e") {
        out.push(agent("fine-tuned, Panda", "panda", FINETUNED_MODEL));
    }
    if wanted("panda") || wanted("panda_from_ur5e") {
        out.extend(searches("panda", "Panda"));
    }
    Ok(out)
}

/// One cell of the table.
#[derive(Debug, Clone, Serialize)]
pub struct RobustnessCell {
    pub variant: String,
    pub contender: String,
    pub robot: String,
    pub success_ci95_pct: [f64; 2],
    pub report: EvalReport,
}

/// Evaluate one contender on one variant.
pub fn evaluate_cell(
    contender: &Contender,
    variant: &Variant,
    nominal: &TaskConfig,
    fixed: &[EpisodeStart],
) -> Result<RobustnessCell> {
    let task = variant_task(nominal, variant)?;
    let starts = variant_starts(variant, &task, fixed);
    let n = starts.len();
    let profile = RobotProfile::by_name(&contender.robot)?;
    let report = match (&contender.model, &contender.script) {
        (Some(model), _) => {
            let mut agent = load_agent(model)?;
            let mut env = PegInHoleEnv::new(profile, observing_as(&task, &agent), starts)?;
            contender.acting.evaluate(&mut env, &mut agent, n)?
        }
        (None, Some(params)) => {
            let mut env = PegInHoleEnv::new(profile, task.clone(), starts)?;
            let mut policy = ScriptedPolicy::new(&task, params.clone());
            evaluate(&mut env, &mut policy, n)?
        }
        (None, None) => return Err(Error::Invalid(format!("{}: no policy", contender.label))),
    };
    let (lo, hi) = wilson_interval(report.successes, report.episodes);
    Ok(RobustnessCell {
        variant: variant.name.clone(),
        contender: contender.label.clone(),
        robot: contender.robot.clone(),
        success_ci95_pct: [100.0 * lo, 100.0 * hi],
        report,
    })
}

/// Every contender on every variant, the contenders split over `threads` worker threads.
pub fn run(
    contenders: &[Contender],
    variants: &[Variant],
    nominal: &TaskConfig,
    eval_starts: &Path,
    threads: usize,
) -> Result<Vec<RobustnessCell>> {
    let fixed = load_eval_starts(eval_starts)?;
    let jobs: Vec<(usize, usize)> = (0..variants.len())
        .flat_map(|v| (0..contenders.len()).map(move |c| (v, c)))
        .collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new((0..jobs.len()).map(|_| None).collect::<Vec<_>>());
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(&(v, c)) = jobs.get(k) else { break };
                    let cell = evaluate_cell(&contenders[c], &variants[v], nominal, &fixed);
                    results.lock().expect("no worker panics while holding it")[k] = Some(cell);
                }
            });
        }
    });
    results
        .into_inner()
        .expect("workers have ended")
        .into_iter()
        .map(|r| r.expect("every job ran"))
        .collect()
}

/// The Markdown table: one row per variant and contender.
pub fn markdown(cells: &[RobustnessCell]) -> String {
    let mut s = String::from(
        "| variant | policy | success % [95 % CI] | mean steps (successful) | collisions | timeouts | peak force mean / max (N) |\n\
         |---|---|---|---|---|---|---|\n",
    );
    for c in cells {
        let r = &c.report;
        s += &format!(
            "| {} | {} | {:.0} [{:.0}, {:.0}] | {} | {} | {} | {:.1} / {:.1} |\n",
            c.variant,
            c.contender,
            r.success_rate_pct,
            c.success_ci95_pct[0],
            c.success_ci95_pct[1],
            r.mean_steps_success
                .map_or("–".into(), |m| format!("{m:.1}")),
            r.collisions + r.unstable,
            r.timeouts,
            r.mean_peak_force,
            r.max_peak_force,
        );
    }
    s
}

/// Write `robustness.md`, `robustness.json` and `robustness.png` into `out`.
pub fn write_report(
    out: &Path,
    variants: &[Variant],
    contenders: &[Contender],
    cells: &[RobustnessCell],
) -> Result<()> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| Error::Io { path, source }
    };
    std::fs::create_dir_all(out).map_err(io(out))?;
    let md = out.join("robustness.md");
    std::fs::write(&md, markdown(cells)).map_err(io(&md))?;
    let json = out.join("robustness.json");
    let text = serde_json::to_string_pretty(&serde_json::json!({
        "variants": variants,
        "contenders": contenders,
        "cells": cells,
    }))
    .map_err(|e| Error::Invalid(format!("robustness JSON: {e}")))?;
    std::fs::write(&json, text).map_err(io(&json))?;
    let rows: Vec<String> = variants.iter().map(|v| v.name.clone()).collect();
    let cols: Vec<String> = contenders.iter().map(|c| c.label.clone()).collect();
    let success: Vec<Vec<f64>> = rows
        .iter()
        .map(|v| {
            cols.iter()
                .map(|c| {
                    cells
                        .iter()
                        .find(|x| &x.variant == v && &x.contender == c)
                        .map_or(f64::NAN, |x| x.report.success_rate_pct)
                })
                .collect()
        })
        .collect();
    crate::study::heatmap::success_heatmap(&out.join("robustness.png"), &rows, &cols, &success)
}
