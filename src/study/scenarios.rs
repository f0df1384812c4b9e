//! The paper's Table 1 scenarios on the shipped checkpoints, beside the scripted baseline:
//! evaluation, the terminal and Markdown table, JSON, and the two charts.
//!
//! 1 UR5e model on UR5e, 2 Panda model on Panda, 3 UR5e model on Panda (zero-shot),
//! 4 Panda model on UR5e (zero-shot), 5 UR5e model fine-tuned on Panda, tested on Panda.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::config::{TaskConfig, project_root};
use crate::error::{Error, Result};
use crate::sac::{Backend, LoadOptions, SacAgent, SacConfig};
use crate::sim::PegInHoleEnv;
use crate::sim::controller::ACTION_SIZE;
use crate::sim::scripted::{ScriptParams, ScriptedPolicy};
use crate::sim::task::OBSERVATION_SIZE;
use crate::study::eval::{Deterministic, EvalReport, evaluate};
use crate::study::plots::{self, ScenarioBar};
use crate::study::train::{
    DEMO_EPISODES, DEMO_NOISE, TrainOptions, best_path, train_with_demonstrator,
};

/// Checkpoint file names inside the checkpoints folder.
pub const UR5E_MODEL: &str = "ur5e.mpk";
pub const PANDA_MODEL: &str = "panda.mpk";
pub const FINETUNED_MODEL: &str = "panda_from_ur5e.mpk";

/// One row of the paper's Table 1.
#[derive(Debug, Clone, Serialize)]
pub struct Scenario {
    pub id: u8,
    pub name: &'static str,
    /// Checkpoint file (in the checkpoints folder).
    pub model: &'static str,
    /// Robot it is tested on.
    pub robot: &'static str,
    pub paper_success_pct: Option<f64>,
    pub paper_mean_steps: Option<f64>,
}

/// The five scenarios with the paper's figures. Scenario 4 has none: the paper says only that
/// the UR5e's performance "is dropped relatively" with the Panda model.
pub fn scenarios() -> Vec<Scenario> {
    vec![
        Scenario {
            id: 1,
            name: "UR5e model on UR5e",
            model: UR5E_MODEL,
            robot: "ur5e",
            paper_success_pct: Some(100.0),
            paper_mean_steps: Some(126.0),
        },
        Scenario {
            id: 2,
            name: "Panda model on Panda",
            model: PANDA_MODEL,
            robot: "panda",
            paper_success_pct: Some(97.98),
            paper_mean_steps: Some(117.0),
        },
        Scenario {
            id: 3,
            name: "UR5e model on Panda, zero-shot",
            model: UR5E_MODEL,
            robot: "panda",
            paper_success_pct: Some(78.79),
            paper_mean_steps: Some(170.0),
        },
        Scenario {
            id: 4,
            name: "Panda model on UR5e, zero-shot",
            model: PANDA_MODEL,
            robot: "ur5e",
            paper_success_pct: None,
            paper_mean_steps: None,
        },
        Scenario {
            id: 5,
            name: "UR5e model fine-tuned on Panda",
            model: FINETUNED_MODEL,
            robot: "panda",
            paper_success_pct: Some(97.98),
            paper_mean_steps: Some(135.0),
        },
    ]
}

/// Load a checkpoint for acting on the peg-in-hole task (sizes checked before loading).
pub fn load_agent(path: &Path) -> Result<SacAgent<Backend>> {
    // A folder or FIFO exists: the loader names what it is.
    if !path.exists() {
        return Err(Error::Checkpoint {
            path: path.to_path_buf(),
            message: "not found".into(),
        });
    }
    let (agent, _meta) = SacAgent::<Backend>::load(
        path,
        &Default::default(),
        &LoadOptions {
            expect_observation_size: Some(OBSERVATION_SIZE),
            expect_action_size: Some(ACTION_SIZE),
            keep_optimizer: false,
            seed: 0,
        },
    )?;
    Ok(agent)
}

/// Deterministic evaluation of a checkpoint on a robot over the first `episodes` fixed starts.
pub fn evaluate_model(
    robot: &str,
    model: &Path,
    episodes: usize,
    task: &TaskConfig,
) -> Result<EvalReport> {
    let mut agent = load_agent(model)?;
    let mut env = PegInHoleEnv::by_name(robot, task.clone())?;
    evaluate(&mut env, &mut Deterministic(&mut agent), episodes)
}

/// A scripted policy (`ScriptParams::spiral()`, `moment()` or `straight()`).
pub fn evaluate_script(
    robot: &str,
    params: ScriptParams,
    episodes: usize,
    task: &TaskConfig,
) -> Result<EvalReport> {
    let mut env = PegInHoleEnv::by_name(robot, task.clone())?;
    let mut policy = ScriptedPolicy::new(task, params);
    evaluate(&mut env, &mut policy, episodes)
}

/// The scripted baselines of the study: name and parameters.
pub fn baselines() -> [(&'static str, ScriptParams); 2] {
    [
        ("spiral search", ScriptParams::spiral()),
        ("moment-guided search", ScriptParams::moment()),
    ]
}

/// One evaluated row of the study.
#[derive(Debug, Clone, Serialize)]
pub struct StudyRow {
    pub scenario: Option<Scenario>,
    pub label: String,
    /// Shorter label for the chart.
    pub short_label: String,
    pub robot: String,
    pub report: EvalReport,
}

/// Options of `pegrl study`.
#[derive(Debug, Clone)]
pub struct StudyOptions {
    pub train: bool,
    pub seed: u64,
    pub checkpoints: PathBuf,
    pub out: PathBuf,
    pub episodes: usize,
    pub ur5e_steps: u64,
    pub panda_steps: u64,
    pub finetune_steps: u64,
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("–".into(), |x| format!("{x:.digits$}"))
}

/// The Markdown table of the study.
pub fn markdown_table(rows: &[StudyRow]) -> String {
    let mut s = String::from(
        "| # | scenario | success % | mean steps | mean steps (successful) | peak force mean / max (N) | collisions | timeouts | paper success % | paper mean steps |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let e = &r.report;
        let (id, paper_s, paper_m) = match &r.scenario {
            Some(sc) => (sc.id.to_string(), sc.paper_success_pct, sc.paper_mean_steps),
            None => ("–".into(), None, None),
        };
        let paper_s = fmt_opt(paper_s, 2);
        s += &format!(
            "| {id} | {} | {:.0} | {:.1} | {} | {:.1} / {:.1} | {} | {} | {paper_s} | {} |\n",
            r.label,
            e.success_rate_pct,
            e.mean_steps,
            fmt_opt(e.mean_steps_success, 1),
            e.mean_peak_force,
            e.max_peak_force,
            e.collisions,
            e.timeouts,
            fmt_opt(paper_m, 0),
        );
    }
    s
}

/// How one of the study's three agents is trained (the shipped runs' settings).
#[derive(Debug, Clone)]
pub struct TrainRecipe {
    pub robot: &'static str,
    /// Checkpoint file name the result is shipped as.
    pub model: &'static str,
    /// Fine-tune from this shipped model (trained first).
    pub init: Option<&'static str>,
    pub steps: u64,
    pub eval_every: u64,
    /// Demonstrator: the scripted search with these parameters.
    pub demonstrator: ScriptParams,
    /// Critic-only gradient steps up to this env step (fine-tuning).
    pub critic_only_until: u64,
}

/// The three training runs of the study, in order.
pub fn recipes(opts: &StudyOptions) -> [TrainRecipe; 3] {
    [
        TrainRecipe {
            robot: "ur5e",
            model: UR5E_MODEL,
            init: None,
            steps: opts.ur5e_steps,
            eval_every: 5_000,
            demonstrator: ScriptParams::moment(),
            critic_only_until: 0,
        },
        TrainRecipe {
            robot: "panda",
            model: PANDA_MODEL,
            init: None,
            steps: opts.panda_steps,
            eval_every: 5_000,
            demonstrator: ScriptParams::moment(),
            critic_only_until: 0,
        },
        TrainRecipe {
            robot: "panda",
            model: FINETUNED_MODEL,
            init: Some(UR5E_MODEL),
            steps: opts.finetune_steps,
            eval_every: 2_500,
            demonstrator: ScriptParams::moment(),
            critic_only_until: FINETUNE_CRITIC_ONLY_UNTIL,
        },
    ]
}

/// Fine-tuning updates only the critics up to this env step (about 2.8k demonstration steps,
/// then about 7k steps of the other arm's policy acting on the new one).
pub const FINETUNE_CRITIC_ONLY_UNTIL: u64 = 10_000;

/// Train one recipe into `dir/train/`, resuming a stopped run, then ship its best agent
/// (by validation) and its log as `dir/<model>` and `dir/<model .csv>`, as the shipped
/// checkpoints were.
fn train_recipe(recipe: &TrainRecipe, seed: u64, dir: &Path, task: &TaskConfig) -> Result<()> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| Error::Io { path, source }
    };
    let runs = dir.join("train");
    std::fs::create_dir_all(&runs).map_err(io(&runs))?;
    let out = runs.join(recipe.model);
    let sac = SacConfig::load(&project_root().join("configs/sac.toml"))?;
    let mut env = PegInHoleEnv::by_name(recipe.robot, task.clone())?;
    let mut opts = TrainOptions::new(recipe.steps, seed);
    opts.out = Some(out.clone());
    opts.resume = out.exists();
    opts.init = match (opts.resume, recipe.init) {
        (false, Some(init)) => Some(dir.join(init)),
        _ => None,
    };
    opts.eval_every = recipe.eval_every;
    // Validation on randomized training-distribution cells swings more than on the nominal
    // one: 50 starts per evaluation.
    opts.eval_episodes = 50;
    opts.checkpoint_every = 5_000;
    opts.env_name = recipe.robot.to_string();
    opts.task_config = toml::to_string(task).unwrap_or_default();
    opts.keep_best = true;
    opts.demo_episodes = DEMO_EPISODES;
    opts.demo_noise = DEMO_NOISE;
    opts.critic_only_until = recipe.critic_only_until;
    let mut script = ScriptedPolicy::new(task, recipe.demonstrator.clone());
    eprintln!(
        "training {} for {} steps → {}",
        recipe.robot,
        recipe.steps,
        out.display()
    );
    train_with_demonstrator(&mut env, &sac, &opts, Some(&mut script))?;
    let best = best_path(&out);
    let shipped = dir.join(recipe.model);
    for (from, to) in [
        (best.clone(), shipped.clone()),
        (out.with_extension("csv"), shipped.with_extension("csv")),
    ] {
        let tmp = to.with_extension("tmp");
        std::fs::copy(&from, &tmp).map_err(io(&from))?;
        std::fs::rename(&tmp, &to).map_err(io(&to))?;
    }
    Ok(())
}

/// `pegrl study`: evaluate (optionally retrain first) and write the report.
pub fn run_study(opts: &StudyOptions) -> Result<Vec<StudyRow>> {
    let task = TaskConfig::load(&TaskConfig::default_path())?;
    let ck = |name: &str| opts.checkpoints.join(name);
    if opts.train {
        for recipe in recipes(opts) {
            train_recipe(&recipe, opts.seed, &opts.checkpoints, &task)?;
        }
    }
    let mut rows = Vec::new();
    for sc in scenarios() {
        eprintln!("scenario {}: {}", sc.id, sc.name);
        let report = evaluate_model(sc.robot, &ck(sc.model), opts.episodes, &task)?;
        rows.push(StudyRow {
            label: sc.name.to_string(),
            short_label: format!("{}: {}", sc.id, short_label(sc.id)),
            robot: sc.robot.to_string(),
            scenario: Some(sc),
            report,
        });
    }
    for (name, params) in baselines() {
        for robot in ["ur5e", "panda"] {
            eprintln!("scripted {name} on {robot}");
            let report = evaluate_script(robot, params.clone(), opts.episodes, &task)?;
            let label = format!(
                "scripted {name} on {}",
                if robot == "ur5e" { "UR5e" } else { "Panda" }
            );
            rows.push(StudyRow {
                scenario: None,
                label,
                short_label: format!("{} {robot}", name.split(' ').next().unwrap_or(name)),
                robot: robot.to_string(),
                report,
            });
        }
    }
    write_report(&opts.out, &opts.checkpoints, &rows)?;
    let mut arms = Vec::new();
    for robot in ["ur5e", "panda"] {
        arms.push(crate::study::dynamics::measure(robot, &task)?);
    }
    let mut s = String::from(
        "| arm | lateral target followed after 1 / 2 / 5 learning steps | contact stiffness (N per mm commanded) |\n|---|---|---|\n",
    );
    for a in &arms {
        s += &format!(
            "| {} | {:.0} % / {:.0} % / {:.0} % | {:.1} |\n",
            a.robot,
            100.0 * a.lateral_follow[0],
            100.0 * a.lateral_follow[1],
            100.0 * a.lateral_follow[2],
            a.contact_stiffness
        );
    }
    println!("{s}");
    let path = opts.out.join("arms.md");
    std::fs::write(&path, &s).map_err(|source| Error::Write {
        path: path.clone(),
        source,
    })?;
    Ok(rows)
}

/// Table (stdout + Markdown), JSON and both charts into `out`.
pub fn write_report(out: &Path, checkpoints: &Path, rows: &[StudyRow]) -> Result<()> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| Error::Write { path, source }
    };
    std::fs::create_dir_all(out).map_err(io(out))?;
    let table = markdown_table(rows);
    println!("{table}");
    let md = out.join("study.md");
    std::fs::write(&md, &table).map_err(io(&md))?;
    let json = out.join("study.json");
    let text = serde_json::to_string_pretty(rows).map_err(|e| Error::Invalid(e.to_string()))?;
    std::fs::write(&json, text).map_err(io(&json))?;
    let bars: Vec<ScenarioBar> = rows
        .iter()
        .map(|r| ScenarioBar {
            label: r.short_label.clone(),
            success_pct: r.report.success_rate_pct,
            mean_steps: r.report.mean_steps,
            paper_success_pct: r.scenario.as_ref().and_then(|s| s.paper_success_pct),
            paper_mean_steps: r.scenario.as_ref().and_then(|s| s.paper_mean_steps),
            scripted: r.scenario.is_none(),
        })
        .collect();
    plots::scenario_bars(&out.join("scenarios.png"), &bars)?;
    let mut curves = Vec::new();
    for (file, label) in [
        (UR5E_MODEL, "UR5e from scratch"),
        (PANDA_MODEL, "Panda from scratch"),
        (FINETUNED_MODEL, "Panda fine-tuned from UR5e"),
    ] {
        let csv = checkpoints.join(file).with_extension("csv");
        if csv.is_file() {
            curves.push(plots::read_training_csv(&csv, label)?);
        } else {
            eprintln!("no training log {} (curve skipped)", csv.display());
        }
    }
    let runs = training_table(&curves);
    println!("{runs}");
    let runs_md = out.join("training.md");
    std::fs::write(&runs_md, &runs).map_err(io(&runs_md))?;
    plots::training_curves(&out.join("training_curves.png"), &curves)?;
    eprintln!(
        "wrote {}, {}, scenarios.png and training_curves.png in {}",
        md.display(),
        json.display(),
        out.display()
    );
    Ok(())
}

/// Training runs: total steps, first step at which the periodic evaluation reached 95 % and
/// 99 %, and the last evaluation.
pub fn training_table(curves: &[plots::TrainingCurve]) -> String {
    let mut s = String::from(
        "| run | env steps | first periodic eval ≥ 95 % at step | first ≥ 99 % | last periodic eval success % | steps/s (last segment) |\n|---|---|---|---|---|---|\n",
    );
    for c in curves {
        let at = |p: f64| {
            c.first_reaching(p)
                .map_or("not reached".to_string(), |v| format!("{v:.0}"))
        };
        s += &format!(
            "| {} | {:.0} | {} | {} | {} | {} |\n",
            c.label,
            c.last_step(),
            at(95.0),
            at(99.0),
            c.eval_success
                .last()
                .map_or("–".into(), |p| format!("{:.0}", p.1)),
            c.steps_per_s.map_or("–".into(), |v| format!("{v:.0}")),
        );
    }
    s
}

fn short_label(id: u8) -> &'static str {
    match id {
        1 => "UR5e→UR5e",
        2 => "Panda→Panda",
        3 => "UR5e→Panda 0-shot",
        4 => "Panda→UR5e 0-shot",
        _ => "UR5e→Panda tuned",
    }
}
