//! The study's report: the scenario table (terminal and Markdown), JSON, the training-runs
//! table, the arm-dynamics table and both charts.

use std::path::Path;

use crate::error::{Error, Result};
use crate::sac::checkpoint::read_meta;
use crate::study::dynamics::ArmResponse;
use crate::study::plots::{self, ScenarioBar};
use crate::study::recipe::stored_critic_only_until;
use crate::study::scenarios::{FINETUNED_MODEL, PANDA_MODEL, StudyRow, UR5E_MODEL};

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
            let recipe = (read_meta(&checkpoints.join(file)).ok())
                .and_then(|m| m.recipe?.parse::<toml::Table>().ok());
            let actor_from = stored_critic_only_until(recipe.as_ref());
            curves.push((plots::read_training_csv(&csv, label)?, actor_from));
        } else {
            eprintln!("no training log {} (curve skipped)", csv.display());
        }
    }
    let runs = training_table(&curves);
    println!("{runs}");
    let runs_md = out.join("training.md");
    std::fs::write(&runs_md, &runs).map_err(io(&runs_md))?;
    let curves: Vec<plots::TrainingCurve> = curves.into_iter().map(|c| c.0).collect();
    plots::training_curves(&out.join("training_curves.png"), &curves)?;
    eprintln!(
        "wrote {}, {}, scenarios.png and training_curves.png in {}",
        md.display(),
        json.display(),
        out.display()
    );
    Ok(())
}

/// Training runs, each with the env step up to which only its critics learned: total steps,
/// first step at which the periodic evaluation (in the evaluation cell where the log has it:
/// [`plots::TrainingCurve::judged`]) reached 95 % and 99 %, the first 95 % once the
/// actor learns (a fine-tune that transfers zero-shot reaches 95 % before), and the last
/// evaluation.
pub fn training_table(curves: &[(plots::TrainingCurve, u64)]) -> String {
    let mut s = String::from(
        "| run | env steps | first periodic eval ≥ 95 % at step | first ≥ 99 % | first ≥ 95 % once the actor learns | last periodic eval success % | steps/s (last segment) |\n|---|---|---|---|---|---|---|\n",
    );
    for (c, actor_from) in curves {
        let reached = |v: Option<f64>| v.map_or("not reached".to_string(), |v| format!("{v:.0}"));
        let at = |p: f64| reached(c.first_reaching(p));
        s += &format!(
            "| {} | {:.0} | {} | {} | {} | {} | {} |\n",
            c.label,
            c.last_step(),
            at(95.0),
            at(99.0),
            reached(c.first_reaching_after(95.0, *actor_from as f64)),
            c.judged()
                .last()
                .map_or("–".into(), |p| format!("{:.0}", p.1)),
            c.steps_per_s.map_or("–".into(), |v| format!("{v:.0}")),
        );
    }
    s
}

/// The arms' measured responses as a Markdown table, printed and written to `out/arms.md`.
pub fn write_arms(out: &Path, arms: &[ArmResponse]) -> Result<()> {
    let s = arms_table(arms);
    println!("{s}");
    let path = out.join("arms.md");
    std::fs::write(&path, &s).map_err(|source| Error::Write {
        path: path.clone(),
        source,
    })
}

/// How far each arm follows a lateral target and how stiff it is in contact.
pub fn arms_table(arms: &[ArmResponse]) -> String {
    let mut s = String::from(
        "| arm | lateral target followed after 1 / 2 / 5 learning steps | contact stiffness (N per mm commanded) |\n|---|---|---|\n",
    );
    for a in arms {
        s += &format!(
            "| {} | {:.0} % / {:.0} % / {:.0} % | {:.1} |\n",
            a.robot,
            100.0 * a.lateral_follow[0],
            100.0 * a.lateral_follow[1],
            100.0 * a.lateral_follow[2],
            a.contact_stiffness
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fine-tune at 95 % in its critic-only phase gets a second count from when its actor
    /// learns; a run from scratch gets the same figure in both.
    #[test]
    fn the_training_table_counts_a_fine_tune_once_its_actor_learns() {
        let curve = |label: &str, eval_success: Vec<(f64, f64)>| plots::TrainingCurve {
            label: label.into(),
            eval_success,
            ..plots::TrainingCurve::default()
        };
        let scratch = curve("scratch", vec![(5_000.0, 40.0), (10_000.0, 96.0)]);
        let tuned = curve(
            "tuned",
            vec![(5_000.0, 98.0), (10_000.0, 8.0), (15_000.0, 97.0)],
        );
        let table = training_table(&[(scratch, 0), (tuned, 10_000)]);
        assert!(
            table.contains("| scratch | 10000 | 10000 | not reached | 10000 | 96 |"),
            "{table}"
        );
        assert!(
            table.contains("| tuned | 15000 | 5000 | not reached | 15000 | 97 |"),
            "{table}"
        );
    }
}
