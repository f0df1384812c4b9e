//! The paper's Table 1 scenarios on the shipped checkpoints, beside the scripted baselines:
//! the scenario data, loading and evaluating the agents, and `pegrl study` (which trains
//! first with `--train`, through `driver`, and writes its report through `report`).
//!
//! 1 UR5e model on UR5e, 2 Panda model on Panda, 3 UR5e model on Panda (zero-shot),
//! 4 Panda model on UR5e (zero-shot), 5 UR5e model fine-tuned on Panda, tested on Panda.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::config::TaskConfig;
use crate::error::{Error, Result};
use crate::sac::checkpoint::read_meta;
use crate::sac::{Backend, LoadOptions, SacAgent};
use crate::sim::PegInHoleEnv;
use crate::sim::controller::ACTION_SIZE;
use crate::sim::scripted::{ScriptParams, ScriptedPolicy};
use crate::sim::task::OBSERVATION_SIZE;
use crate::study::driver::{StudyTraining, train_study};
use crate::study::escape::Acting;
use crate::study::eval::{EvalReport, evaluate};
use crate::study::report;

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
    // 24 inputs, or 25 for an agent trained with the time observed (`[observation] time`);
    // the cell it acts in is checked against it when it acts.
    let observed = read_meta(path)?.observation_size;
    let expected = if observed == OBSERVATION_SIZE + 1 {
        observed
    } else {
        OBSERVATION_SIZE
    };
    let (agent, _meta) = SacAgent::<Backend>::load(
        path,
        &Default::default(),
        &LoadOptions {
            expect_observation_size: Some(expected),
            expect_action_size: Some(ACTION_SIZE),
            keep_optimizer: false,
            seed: 0,
        },
    )?;
    Ok(agent)
}

/// `task` observed as `agent` observes: with the time when it was trained with it
/// (`[observation] time`). What an agent takes in is its own; the cell's physics, starts and
/// rules stay the task's.
pub fn observing_as(task: &TaskConfig, agent: &SacAgent<Backend>) -> TaskConfig {
    let mut task = task.clone();
    task.observation.time = agent.observation_size() == OBSERVATION_SIZE + 1;
    task
}

/// Evaluation of a checkpoint on a robot over the first `episodes` fixed starts, acting
/// deterministically (`Acting::Mean`) or with the stall escape.
pub fn evaluate_model(
    robot: &str,
    model: &Path,
    episodes: usize,
    task: &TaskConfig,
    acting: Acting,
) -> Result<EvalReport> {
    let mut agent = load_agent(model)?;
    let mut env = PegInHoleEnv::by_name(robot, observing_as(task, &agent))?;
    acting.evaluate(&mut env, &mut agent, episodes)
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
    /// Retrain the three agents into `checkpoints` first (the shipped recipes with these
    /// changes; their task and SAC files too).
    pub train: Option<StudyTraining>,
    pub checkpoints: PathBuf,
    pub out: PathBuf,
    pub episodes: usize,
    /// The task every scenario is evaluated on [default: configs/task.toml].
    pub task: Option<PathBuf>,
    /// How the agents act.
    pub acting: Acting,
}

/// `pegrl study`: evaluate (optionally retrain first) and write the report.
pub fn run_study(opts: &StudyOptions) -> Result<Vec<StudyRow>> {
    let task_path = opts.task.clone().unwrap_or_else(TaskConfig::default_path);
    let task = TaskConfig::load(&task_path)?;
    if let Some(changes) = &opts.train {
        train_study(&opts.checkpoints, changes)?;
    }
    let mut rows = scenario_rows(opts, &task)?;
    rows.extend(baseline_rows(opts.episodes, &task)?);
    report::write_report(&opts.out, &opts.checkpoints, &rows)?;
    let mut arms = Vec::new();
    for robot in ["ur5e", "panda"] {
        arms.push(crate::study::dynamics::measure(robot, &task)?);
    }
    report::write_arms(&opts.out, &arms)?;
    Ok(rows)
}

/// The five scenarios, each a shipped agent on an arm.
fn scenario_rows(opts: &StudyOptions, task: &TaskConfig) -> Result<Vec<StudyRow>> {
    let mut rows = Vec::new();
    for sc in scenarios() {
        eprintln!("scenario {}: {}", sc.id, sc.name);
        let model = opts.checkpoints.join(sc.model);
        let report = evaluate_model(sc.robot, &model, opts.episodes, task, opts.acting)?;
        rows.push(StudyRow {
            label: sc.name.to_string(),
            short_label: format!("{}: {}", sc.id, short_label(sc.id)),
            robot: sc.robot.to_string(),
            scenario: Some(sc),
            report,
        });
    }
    Ok(rows)
}

/// Both scripted searches on both arms.
fn baseline_rows(episodes: usize, task: &TaskConfig) -> Result<Vec<StudyRow>> {
    let mut rows = Vec::new();
    for (name, params) in baselines() {
        for robot in ["ur5e", "panda"] {
            eprintln!("scripted {name} on {robot}");
            let report = evaluate_script(robot, params.clone(), episodes, task)?;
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
    Ok(rows)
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
