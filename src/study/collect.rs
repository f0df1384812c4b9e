//! The report over a folder of finished seed runs (`pegrl study --collect DIR`, layout of
//! [`crate::study::seeds`]): every run's selected agent (`NAME.best.mpk`) and final agent
//! (`NAME.mpk`) on the fixed starts of its arm, the selected one also on the other arm; per
//! recipe the spread over seeds. Markdown, JSON and a chart of the evaluation curves (mean
//! over seeds and the min–max band); on request the robustness table per seed.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::config::TaskConfig;
use crate::durable::RunLock;
use crate::error::{Error, Result};
use crate::sac::checkpoint::read_meta;
use crate::study::escape::Acting;
use crate::study::eval::EvalReport;
use crate::study::plots::{self, SeedBand, TrainingCurve, read_training_csv};
use crate::study::recipe::stored_critic_only_until;
use crate::study::robustness::{Contender, searches};
use crate::study::scenarios::evaluate_model;
use crate::study::stats::wilson_interval;
use crate::study::train::best_path;

/// One agent's figures on the fixed starts.
#[derive(Debug, Clone, Serialize)]
pub struct AgentFigures {
    pub success_pct: f64,
    /// 95 % Wilson interval of the success rate, %.
    pub success_ci_pct: (f64, f64),
    pub mean_steps: f64,
    pub mean_peak_force: f64,
    pub max_peak_force: f64,
}

impl AgentFigures {
    fn of(r: &EvalReport) -> Self {
        let (lo, hi) = wilson_interval(r.successes, r.episodes);
        Self {
            success_pct: r.success_rate_pct,
            success_ci_pct: (100.0 * lo, 100.0 * hi),
            mean_steps: r.mean_steps,
            mean_peak_force: r.mean_peak_force,
            max_peak_force: r.max_peak_force,
        }
    }
}

/// One (recipe, seed) run.
#[derive(Debug, Clone, Serialize)]
pub struct RunResult {
    pub name: String,
    pub seed: u64,
    pub robot: String,
    pub env_steps: u64,
    /// The agent kept by validation.
    pub selected: AgentFigures,
    /// The agent at the end of the run.
    pub last: AgentFigures,
    /// The selected agent on the other arm, zero-shot.
    pub other_arm: AgentFigures,
    /// First periodic evaluation at ≥ 95 % success (env step), in the judged cell
    /// ([`TrainingCurve::judged`]), as every figure of the training below unless named.
    pub first_95: Option<f64>,
    /// First periodic evaluation at ≥ 95 % once the actor learns, i.e. after the critic-only
    /// phase of a fine-tuning (`critic_only_until`); `first_95` for a run without one. An
    /// agent that transfers zero-shot reaches 95 % before its actor has taken a step: this is
    /// when fine-tuning has (re)learned the skill.
    pub first_95_learning: Option<f64>,
    /// `first_95_learning` in the training task's nominal cell, when the run trains on another
    /// task than the judged one (logs that have "eval_cell" rows).
    pub first_95_learning_training_cell: Option<f64>,
    /// Lowest periodic evaluation after `first_95`, %.
    pub min_after_95: Option<f64>,
    /// Lowest periodic evaluation after `first_95_learning`, %: a fine-tune's drop when its
    /// actor starts is left out here and counted in `min_after_95`.
    pub min_after_95_learning: Option<f64>,
    /// How the agent acts in the judged periodic evaluations: with the stall escape when
    /// every collected log has its rows, else on `tanh(mean)`.
    pub judged_acting: Acting,
    /// Lowest periodic evaluation after `first_95` of the agent acting the other way, % (where
    /// the log has those rows).
    pub min_after_95_beside: Option<f64>,
    /// Lowest periodic evaluation in the training task's nominal cell after `first_95`, % (logs
    /// that have "eval_cell" rows: runs that train on another task than the judged one), and
    /// the same acting the other way.
    pub min_after_95_training_cell: Option<f64>,
    pub min_after_95_training_cell_beside: Option<f64>,
    /// The run started from another agent (its recipe has an `init`).
    pub fine_tuned: bool,
    #[serde(skip)]
    pub curve: TrainingCurve,
    /// The run's checkpoint (its selected agent is beside it).
    #[serde(skip)]
    pub out: PathBuf,
}

fn other_arm(robot: &str) -> &'static str {
    if robot == "panda" { "ur5e" } else { "panda" }
}

/// Every finished run under `dir/seed*/` (a log and a checkpoint, and no `pegrl train` holding
/// its lock), by recipe then seed. A run still training is left out, with a line saying so.
pub fn find_runs(dir: &Path) -> Result<Vec<(String, u64, PathBuf)>> {
    let mut runs = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(Error::io_at(dir))? {
        let folder = entry.map_err(Error::io_at(dir))?.path();
        let seed = folder
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_prefix("seed"))
            .and_then(|s| s.parse::<u64>().ok());
        let Some(seed) = seed.filter(|_| folder.is_dir()) else {
            continue;
        };
        for file in std::fs::read_dir(&folder).map_err(Error::io_at(&folder))? {
            let csv = file.map_err(Error::io_at(&folder))?.path();
            let out = csv.with_extension("mpk");
            if csv.extension().is_some_and(|e| e == "csv") && out.exists() {
                let name: String = csv.file_stem().unwrap_or_default().to_string_lossy().into();
                match RunLock::holder(&out.with_extension("lock")) {
                    Some(holder) => {
                        eprintln!("{name} seed {seed}: still training ({holder}); left out")
                    }
                    None => runs.push((name, seed, out)),
                }
            }
        }
    }
    if runs.is_empty() {
        return Err(Error::Invalid(format!(
            "{}: no finished runs (expected seed<S>/<name>.csv with <name>.mpk beside it)",
            dir.display()
        )));
    }
    runs.sort_by(|a, b| (&a.0, a.1).cmp(&(&b.0, b.1)));
    Ok(runs)
}

/// Evaluate one run on `episodes` fixed starts of `task`; `curve` is its training log, with
/// the acting its periodic evaluations are judged by.
pub fn evaluate_run(
    (name, seed, out): (&str, u64, &Path),
    curve: TrainingCurve,
    task: &TaskConfig,
    episodes: usize,
    acting: Acting,
) -> Result<RunResult> {
    let meta = read_meta(out)?;
    let robot = meta.env_name.clone();
    let recipe = (meta.recipe.as_deref()).and_then(|r| r.parse::<toml::Table>().ok());
    let fine_tuned = recipe.as_ref().is_some_and(|r| r.contains_key("init"));
    let critic_only_until = stored_critic_only_until(recipe.as_ref());
    let best = best_path(out);
    let selected = evaluate_model(&robot, &best, episodes, task, acting)?;
    let last = evaluate_model(&robot, out, episodes, task, acting)?;
    let other = evaluate_model(other_arm(&robot), &best, episodes, task, acting)?;
    let judged_acting = curve.judged_acting();
    let first_95 = curve.first_reaching(95.0);
    let first_95_learning = curve.first_reaching_after(95.0, critic_only_until as f64);
    let lowest =
        |points: &[(f64, f64)]| first_95.and_then(|from| TrainingCurve::lowest_after(points, from));
    let min_after_95 = lowest(curve.judged());
    let min_after_95_beside = curve.in_judged_cell(judged_acting.other()).and_then(lowest);
    let min_after_95_training_cell = curve.in_training_cell().and_then(lowest);
    let min_after_95_training_cell_beside =
        (curve.in_training_cell_acting(judged_acting.other())).and_then(lowest);
    let min_after_95_learning =
        first_95_learning.and_then(|from| TrainingCurve::lowest_after(curve.judged(), from));
    let first_95_learning_training_cell = (curve.in_training_cell())
        .and_then(|points| TrainingCurve::first_after(points, 95.0, critic_only_until as f64));
    Ok(RunResult {
        name: name.to_string(),
        seed,
        robot,
        env_steps: meta.env_steps,
        selected: AgentFigures::of(&selected),
        last: AgentFigures::of(&last),
        other_arm: AgentFigures::of(&other),
        first_95,
        first_95_learning,
        first_95_learning_training_cell,
        min_after_95,
        min_after_95_learning,
        judged_acting,
        min_after_95_beside,
        min_after_95_training_cell,
        min_after_95_training_cell_beside,
        fine_tuned,
        curve,
        out: out.to_path_buf(),
    })
}

/// Mean, population standard deviation, median, minimum and maximum.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Spread {
    pub mean: f64,
    pub std: f64,
    pub median: f64,
    pub min: f64,
    pub max: f64,
}

impl Spread {
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let half = sorted.len() / 2;
        let median = if sorted.len() % 2 == 1 {
            sorted[half]
        } else {
            (sorted[half - 1] + sorted[half]) / 2.0
        };
        Some(Self {
            mean,
            std: var.sqrt(),
            median,
            min: values.iter().copied().fold(f64::INFINITY, f64::min),
            max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

/// One recipe over its seeds.
#[derive(Debug, Clone, Serialize)]
pub struct RecipeSpread {
    pub name: String,
    pub seeds: usize,
    /// How its seeds' periodic evaluations are judged (the same for every seed of a recipe).
    pub judged_acting: Acting,
    pub selected_success: Option<Spread>,
    pub last_success: Option<Spread>,
    pub selected_steps: Option<Spread>,
    pub selected_peak_force: Option<Spread>,
    pub other_arm_success: Option<Spread>,
    /// Over the seeds that reached 95 %.
    pub first_95: Option<Spread>,
    pub seeds_reaching_95: usize,
    /// Lowest evaluation after first reaching 95 %, over those seeds.
    pub min_after_95: Option<f64>,
    /// The same after each seed's first 95 % once its actor learns.
    pub min_after_95_learning: Option<f64>,
    /// The same acting the other way, over the seeds whose logs have it.
    pub min_after_95_beside: Option<f64>,
    /// The same in the training task's nominal cell, over the seeds whose logs have it, and
    /// acting the other way.
    pub min_after_95_training_cell: Option<f64>,
    pub min_after_95_training_cell_beside: Option<f64>,
    /// For a fine-tuning recipe: per seed, its first 95 % over that of the run from scratch on
    /// the same arm and seed (the seeds where both reached it), in seed order, and their spread.
    pub first_95_vs_scratch_per_seed: Vec<f64>,
    pub first_95_vs_scratch: Option<Spread>,
    /// The same with the fine-tuning's first 95 % once its actor learns (`first_95_learning`).
    pub first_95_learning_vs_scratch_per_seed: Vec<f64>,
    pub first_95_learning_vs_scratch: Option<Spread>,
    /// The same with that first 95 % in the training task's nominal cell
    /// (`first_95_learning_training_cell`).
    pub first_95_learning_training_cell_vs_scratch_per_seed: Vec<f64>,
    pub first_95_learning_training_cell_vs_scratch: Option<Spread>,
}

/// A fine-tuning run's `first` 95 % over the first 95 % of the run from scratch on its arm
/// and seed, judged as the fine-tuning is (in the judged cell, acting the same way) where the
/// scratch run's log has those evaluations.
fn ratio_to_scratch(
    run: &RunResult,
    first: fn(&RunResult) -> Option<f64>,
    runs: &[RunResult],
) -> Option<f64> {
    let scratch = runs
        .iter()
        .find(|r| !r.fine_tuned && r.robot == run.robot && r.seed == run.seed)?;
    let judged_alike = (scratch.curve.in_judged_cell(run.judged_acting)).filter(|p| !p.is_empty());
    let scratch_first = match judged_alike {
        Some(points) => TrainingCurve::first_after(points, 95.0, f64::NEG_INFINITY),
        None => scratch.first_95,
    };
    Some(first(run)? / scratch_first?)
}

/// Per recipe, in the order the runs come.
pub fn spreads(runs: &[RunResult]) -> Vec<RecipeSpread> {
    let mut names: Vec<&str> = Vec::new();
    for r in runs {
        if !names.contains(&r.name.as_str()) {
            names.push(&r.name);
        }
    }
    names
        .into_iter()
        .map(|name| {
            let mine: Vec<&RunResult> = runs.iter().filter(|r| r.name == name).collect();
            let lowest = |f: fn(&RunResult) -> Option<f64>| {
                mine.iter().filter_map(|r| f(r)).reduce(f64::min)
            };
            let of = |f: &dyn Fn(&RunResult) -> f64| {
                Spread::of(&mine.iter().map(|r| f(r)).collect::<Vec<_>>())
            };
            let first: Vec<f64> = mine.iter().filter_map(|r| r.first_95).collect();
            let ratios = |first: fn(&RunResult) -> Option<f64>| -> Vec<f64> {
                (mine.iter())
                    .filter(|r| r.fine_tuned)
                    .filter_map(|r| ratio_to_scratch(r, first, runs))
                    .collect()
            };
            let from_start = ratios(|r| r.first_95);
            let learning = ratios(|r| r.first_95_learning);
            let learning_cell = ratios(|r| r.first_95_learning_training_cell);
            RecipeSpread {
                name: name.to_string(),
                seeds: mine.len(),
                judged_acting: mine.first().map_or(Acting::Mean, |r| r.judged_acting),
                selected_success: of(&|r| r.selected.success_pct),
                last_success: of(&|r| r.last.success_pct),
                selected_steps: of(&|r| r.selected.mean_steps),
                selected_peak_force: of(&|r| r.selected.mean_peak_force),
                other_arm_success: of(&|r| r.other_arm.success_pct),
                first_95: Spread::of(&first),
                seeds_reaching_95: first.len(),
                min_after_95: lowest(|r| r.min_after_95),
                min_after_95_learning: lowest(|r| r.min_after_95_learning),
                min_after_95_beside: lowest(|r| r.min_after_95_beside),
                min_after_95_training_cell: lowest(|r| r.min_after_95_training_cell),
                min_after_95_training_cell_beside: lowest(|r| r.min_after_95_training_cell_beside),
                first_95_vs_scratch: Spread::of(&from_start),
                first_95_vs_scratch_per_seed: from_start,
                first_95_learning_vs_scratch: Spread::of(&learning),
                first_95_learning_vs_scratch_per_seed: learning,
                first_95_learning_training_cell_vs_scratch: Spread::of(&learning_cell),
                first_95_learning_training_cell_vs_scratch_per_seed: learning_cell,
            }
        })
        .collect()
}

/// The whole report: per-run rows, then the spread per recipe.
pub fn markdown(runs: &[RunResult], spreads: &[RecipeSpread], episodes: usize) -> String {
    let mut s = format!(
        "# Seeds\n\nEvery run's agent kept by validation (selected) and its last agent, each on \
         {episodes} fixed starts of its arm; the selected one also on the other arm (zero-shot). \
         Success with its 95 % Wilson interval.\n\n\
         | run | seed | steps | selected: success | steps | peak force (N) | last: success | other arm | first 95 % | min eval after |\n\
         |---|---|---|---|---|---|---|---|---|---|\n"
    );
    for r in runs {
        let (lo, hi) = r.selected.success_ci_pct;
        s += &format!(
            "| {} | {} | {} | {:.0} % [{lo:.0}, {hi:.0}] | {:.1} | {:.1} (max {:.0}) | {:.0} % | {:.0} % | {} | {} |\n",
            r.name,
            r.seed,
            r.env_steps,
            r.selected.success_pct,
            r.selected.mean_steps,
            r.selected.mean_peak_force,
            r.selected.max_peak_force,
            r.last.success_pct,
            r.other_arm.success_pct,
            first_95_cell(r),
            lowest_cells(
                [r.min_after_95, r.min_after_95_beside],
                r.min_after_95_learning,
                [
                    r.min_after_95_training_cell,
                    r.min_after_95_training_cell_beside
                ],
                r.judged_acting.other().label(),
            ),
        );
    }
    s += &spread_notes(runs, spreads);
    s += "\n\n\
          | recipe | seeds | selected: success | last: success | mean steps | peak force (N) | other arm | first 95 % (reached) | min eval after 95 % | first 95 % vs scratch |\n\
          |---|---|---|---|---|---|---|---|---|---|\n";
    let sp = |v: &Option<Spread>, digits: usize, lowest_is_worst: bool| {
        v.map_or("–".into(), |v| {
            let worst = if lowest_is_worst { v.min } else { v.max };
            format!("{:.d$} ± {:.d$} ({:.d$})", v.mean, v.std, worst, d = digits)
        })
    };
    for r in spreads {
        let ratio = ratios_cell(r);
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} ({}/{}) | {} | {} |\n",
            r.name,
            r.seeds,
            sp(&r.selected_success, 1, true),
            sp(&r.last_success, 1, true),
            sp(&r.selected_steps, 1, false),
            sp(&r.selected_peak_force, 1, false),
            sp(&r.other_arm_success, 1, true),
            sp(&r.first_95, 0, false),
            r.seeds_reaching_95,
            r.seeds,
            lowest_cells(
                [r.min_after_95, r.min_after_95_beside],
                r.min_after_95_learning,
                [
                    r.min_after_95_training_cell,
                    r.min_after_95_training_cell_beside
                ],
                r.judged_acting.other().label(),
            ),
            ratio,
        );
    }
    s
}

/// `first_95`, and `first_95_learning` beside it when they differ.
fn first_95_cell(r: &RunResult) -> String {
    match (r.first_95, r.first_95_learning) {
        (None, _) => "–".into(),
        (Some(a), Some(b)) if a != b => format!("{a:.0} (learning {b:.0})"),
        (Some(a), None) => format!("{a:.0} (learning –)"),
        (Some(a), _) => format!("{a:.0}"),
    }
}

/// What the spread table's columns mean, and how each recipe's periodic evaluations were judged.
fn spread_notes(runs: &[RunResult], spreads: &[RecipeSpread]) -> String {
    let mut s = String::new();
    s += "\nAcross seeds: mean ± std (worst seed: the lowest success, the most steps and force, \
          the latest first 95 %). For a fine-tuning recipe, its first 95 % over the run from \
          scratch on the same arm and seed: median (per seed); \"learning\" counts a fine-tuning's \
          first 95 % after its critic-only phase, when its own actor has learned the skill.";
    s += " Periodic evaluations are those in the evaluation cell (`configs/task.toml`), where \
          the log has them, ";
    let judged_so = |acting: Acting| -> Vec<&str> {
        (spreads.iter())
            .filter(|r| r.judged_acting == acting)
            .map(|r| r.name.as_str())
            .collect()
    };
    let (escape, mean) = (judged_so(Acting::StallEscape), judged_so(Acting::Mean));
    s += &match (escape.is_empty(), mean.is_empty()) {
        (false, true) => "of the agent acting with the stall escape (beside: on tanh(mean), \
                          after the same first 95 %)."
            .to_string(),
        (true, _) => "of the agent acting on tanh(mean) (beside, where logged: with the stall \
                      escape, after the same first 95 %)."
            .to_string(),
        (false, false) => format!(
            "per recipe: acting with the stall escape for {} (beside: on tanh(mean), after the \
             same first 95 %), on tanh(mean) for {}, whose logs lack the escape's evaluations \
             there (beside, where logged: with the stall escape). A fine-tuning's first 95 % is \
             set over its scratch run's judged the same way.",
            escape.join(", "),
            mean.join(", ")
        ),
    };
    if runs.iter().any(|r| r.min_after_95_training_cell.is_some()) {
        s += " \"training cell\": the lowest on the same starts in the nominal cell of the \
              run's training task, for runs that train on another task; \"learning, training \
              cell\": a fine-tuning's first 95 % after its critic-only phase there.";
    }
    s
}

/// The lowest evaluation after the first 95 %, `98 %`, with the one acting the other way
/// beside it when the log has one: `98 % (mean 70 %)`.
fn lowest_cell([judged, other]: [Option<f64>; 2], beside: &str) -> String {
    match (judged, other) {
        (Some(m), Some(e)) => format!("{m:.0} % ({beside} {e:.0} %)"),
        (Some(m), None) => format!("{m:.0} %"),
        (None, _) => "–".into(),
    }
}

/// The lowest judged evaluation after the first 95 %, the lowest after the first 95 % once
/// the actor learns beside it when that differs (a fine-tune's drop when its actor starts),
/// and the lowest in the training task's nominal cell when the run trains on another task;
/// each cell's with the other acting (`beside`) next to it:
/// `100 % (mean 96 %); learning 98 %; training cell 10 % (mean 12 %)`.
fn lowest_cells(
    judged: [Option<f64>; 2],
    learning: Option<f64>,
    in_training_cell: [Option<f64>; 2],
    beside: &str,
) -> String {
    let mut cell = lowest_cell(judged, beside);
    if let Some(l) = learning.filter(|&l| Some(l) != judged[0]) {
        cell += &format!("; learning {l:.0} %");
    }
    if in_training_cell[0].is_some() {
        cell += &format!("; training cell {}", lowest_cell(in_training_cell, beside));
    }
    cell
}

/// A fine-tuning recipe's first 95 % over scratch: from step 0, once its actor learns (where
/// that differs), and once its actor learns in the training task's nominal cell (where logged).
fn ratios_cell(r: &RecipeSpread) -> String {
    let mut ratio = ratio_cell(&r.first_95_vs_scratch, &r.first_95_vs_scratch_per_seed);
    if r.first_95_learning_vs_scratch_per_seed != r.first_95_vs_scratch_per_seed {
        let learning = &r.first_95_learning_vs_scratch;
        ratio += &format!(
            "; learning {}",
            ratio_cell(learning, &r.first_95_learning_vs_scratch_per_seed)
        );
    }
    if !r
        .first_95_learning_training_cell_vs_scratch_per_seed
        .is_empty()
    {
        let cell = &r.first_95_learning_training_cell_vs_scratch;
        ratio += &format!(
            "; learning, training cell {}",
            ratio_cell(cell, &r.first_95_learning_training_cell_vs_scratch_per_seed)
        );
    }
    ratio
}

/// The median ratio and the per-seed ones, `0.53 (0.25, 0.80)`.
fn ratio_cell(spread: &Option<Spread>, per_seed: &[f64]) -> String {
    spread.map_or("–".into(), |v| {
        let seeds: Vec<String> = per_seed.iter().map(|x| format!("{x:.2}")).collect();
        format!("{:.2} ({})", v.median, seeds.join(", "))
    })
}

/// How the report judges each recipe's periodic evaluations: as the agents act, if every log
/// of that recipe has those evaluations in its judged cell, else all of its seeds on
/// `tanh(mean)` (one way for every seed of a recipe). `names[i]` is the recipe of `curves[i]`.
fn judge(curves: &mut [TrainingCurve], names: &[&str], acting: Acting) {
    for c in curves.iter_mut() {
        c.acting = acting;
    }
    let lacking: Vec<&str> = (names.iter().zip(curves.iter()))
        .filter(|(_, c)| c.judged_acting() != acting)
        .map(|(name, _)| *name)
        .collect();
    for (name, c) in names.iter().zip(curves.iter_mut()) {
        if lacking.contains(name) {
            c.acting = Acting::Mean;
        }
    }
}

/// Evaluate every run under `dir` and write `seeds.{md,json,png}` into `out`.
pub fn collect(
    dir: &Path,
    out: &Path,
    task: &TaskConfig,
    episodes: usize,
    acting: Acting,
) -> Result<Vec<RunResult>> {
    let found = find_runs(dir)?;
    let mut curves = (found.iter())
        .map(|(name, _, out)| read_training_csv(&out.with_extension("csv"), name))
        .collect::<Result<Vec<_>>>()?;
    let names: Vec<&str> = found.iter().map(|(name, _, _)| name.as_str()).collect();
    judge(&mut curves, &names, acting);
    let mut runs = Vec::new();
    for ((name, seed, path), curve) in found.iter().zip(curves) {
        eprintln!("{name} seed {seed}: evaluating {}", path.display());
        runs.push(evaluate_run(
            (name, *seed, path),
            curve,
            task,
            episodes,
            acting,
        )?);
    }
    let spreads = spreads(&runs);
    std::fs::create_dir_all(out).map_err(Error::io_at(out))?;
    let md = out.join("seeds.md");
    std::fs::write(&md, markdown(&runs, &spreads, episodes)).map_err(Error::io_at(&md))?;
    let json = out.join("seeds.json");
    let body = serde_json::json!({
        "episodes": episodes,
        "acting": acting,
        "runs": runs,
        "recipes": spreads
    });
    let text = serde_json::to_string_pretty(&body).map_err(|e| Error::Invalid(e.to_string()))?;
    std::fs::write(&json, text).map_err(Error::io_at(&json))?;
    plots::seed_bands(&out.join("seeds.png"), &bands(&runs))?;
    Ok(runs)
}

/// The robustness contenders of collected runs: every run's selected agent on its arm
/// (labelled `NAME seed S`), then both scripted searches on every arm the runs use.
pub fn robustness_contenders(runs: &[RunResult], acting: Acting) -> Vec<Contender> {
    let mut contenders = Vec::new();
    let mut arms: Vec<String> = Vec::new();
    for run in runs {
        if !arms.contains(&run.robot) {
            arms.push(run.robot.clone());
        }
        contenders.push(
            Contender {
                label: format!("{} seed {}", run.name, run.seed),
                robot: run.robot.clone(),
                model: Some(best_path(&run.out)),
                script: None,
                acting: Acting::default(),
            }
            .acting(acting),
        );
    }
    for robot in arms {
        contenders.extend(searches(&robot, &robot));
    }
    contenders
}

/// Per recipe: (step, mean, min, max) of the judged periodic evaluations across seeds. Evaluations
/// fall at the first episode end after each interval, so the k-th of every seed are taken
/// together, at their mean step.
pub fn bands(runs: &[RunResult]) -> Vec<SeedBand> {
    spreads(runs)
        .into_iter()
        .map(|r| {
            let curves: Vec<&[(f64, f64)]> = runs
                .iter()
                .filter(|x| x.name == r.name)
                .map(|x| x.curve.judged())
                .collect();
            let count = curves.iter().map(|c| c.len()).min().unwrap_or(0);
            let points = (0..count)
                .filter_map(|k| {
                    let step = curves.iter().map(|c| c[k].0).sum::<f64>() / curves.len() as f64;
                    let s = Spread::of(&curves.iter().map(|c| c[k].1).collect::<Vec<_>>())?;
                    Some((step, s.mean, s.min, s.max))
                })
                .collect();
            SeedBand {
                label: r.name,
                points,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(name: &str, seed: u64, fine_tuned: bool, first_95: Option<f64>) -> RunResult {
        let figures = AgentFigures {
            success_pct: 100.0,
            success_ci_pct: (96.0, 100.0),
            mean_steps: 50.0,
            mean_peak_force: 10.0,
            max_peak_force: 20.0,
        };
        RunResult {
            name: name.into(),
            seed,
            robot: "panda".into(),
            env_steps: 1000,
            selected: figures.clone(),
            last: figures.clone(),
            other_arm: figures,
            first_95,
            first_95_learning: first_95,
            first_95_learning_training_cell: None,
            min_after_95: None,
            min_after_95_learning: None,
            judged_acting: Acting::Mean,
            min_after_95_beside: None,
            min_after_95_training_cell: None,
            min_after_95_training_cell_beside: None,
            fine_tuned,
            curve: TrainingCurve::default(),
            out: PathBuf::from(format!("seed{seed}/{name}.mpk")),
        }
    }

    /// A run whose lock a `pegrl train` holds is still training: the report leaves it out.
    #[test]
    fn runs_still_training_are_left_out() {
        let dir = std::env::temp_dir().join(format!("pegrl-collect-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let seed = dir.join("seed0");
        std::fs::create_dir_all(&seed).unwrap();
        for name in ["done", "busy"] {
            for ext in ["csv", "mpk"] {
                std::fs::write(seed.join(format!("{name}.{ext}")), "").unwrap();
            }
        }
        // A stale lock file (its holder was killed) does not count as training.
        std::fs::write(seed.join("done.lock"), "999999\n").unwrap();
        let busy = seed.join("busy.mpk");
        let lock = RunLock::acquire(&busy.with_extension("lock"), &busy).unwrap();
        let names = |runs: Vec<(String, u64, PathBuf)>| -> Vec<String> {
            runs.into_iter().map(|r| r.0).collect()
        };
        assert_eq!(names(find_runs(&dir).unwrap()), ["done"]);
        drop(lock);
        assert_eq!(names(find_runs(&dir).unwrap()), ["busy", "done"]);
    }

    /// Each fine-tuning seed is set against the scratch run of its own seed; a seed where
    /// either run never reached 95 % gives no ratio.
    #[test]
    fn fine_tuning_is_compared_with_the_scratch_run_of_its_seed() {
        let runs = [
            run("panda", 0, false, Some(40_000.0)),
            run("panda", 1, false, Some(50_000.0)),
            run("panda", 2, false, None),
            run("panda_from_ur5e", 0, true, Some(10_000.0)),
            run("panda_from_ur5e", 1, true, Some(40_000.0)),
            run("panda_from_ur5e", 2, true, Some(5_000.0)),
        ];
        let spreads = spreads(&runs);
        assert!(spreads[0].first_95_vs_scratch.is_none());
        let ratio = spreads[1].first_95_vs_scratch.unwrap();
        assert_eq!((ratio.min, ratio.max, ratio.median), (0.25, 0.8, 0.525));
        let md = markdown(&runs, &spreads, 100);
        assert!(md.contains("| 0.53 (0.25, 0.80) |"), "{md}");
    }

    /// A fine-tuning that inserts zero-shot reaches 95 % in its critic-only phase; the report
    /// also sets its first 95 % once the actor learns against the scratch run.
    #[test]
    fn fine_tuning_is_also_counted_once_its_actor_learns() {
        let mut runs = vec![
            run("panda", 0, false, Some(40_000.0)),
            run("panda", 1, false, Some(60_000.0)),
            run("panda_from_ur5e", 0, true, Some(2_500.0)),
            run("panda_from_ur5e", 1, true, Some(30_000.0)),
        ];
        runs[2].first_95_learning = Some(20_000.0);
        runs[2].first_95_learning_training_cell = Some(10_000.0);
        runs[3].first_95_learning_training_cell = Some(21_000.0);
        let spreads = spreads(&runs);
        assert_eq!(spreads[1].first_95_vs_scratch_per_seed, [0.0625, 0.5]);
        assert_eq!(spreads[1].first_95_learning_vs_scratch_per_seed, [0.5, 0.5]);
        assert_eq!(
            spreads[1].first_95_learning_training_cell_vs_scratch_per_seed,
            [0.25, 0.35]
        );
        assert!(
            spreads[0]
                .first_95_learning_training_cell_vs_scratch_per_seed
                .is_empty()
        );
        let md = markdown(&runs, &spreads, 100);
        assert!(md.contains("| 2500 (learning 20000) |"), "{md}");
        assert!(
            md.contains("| 0.28 (0.06, 0.50); learning 0.50 (0.50, 0.50); learning, training cell 0.30 (0.25, 0.35) |"),
            "{md}"
        );
        // Where the two counts agree, one figure.
        assert!(
            md.contains("| 30000 |") && !md.contains("learning 30000"),
            "{md}"
        );
    }

    /// A run's curve: its first 95 % after a step skips evaluations up to that step.
    #[test]
    fn first_reaching_after_skips_earlier_evaluations() {
        let mut curve = TrainingCurve {
            eval_success: vec![(2_500.0, 98.0), (10_000.0, 2.0), (12_500.0, 96.0)],
            ..TrainingCurve::default()
        };
        assert_eq!(curve.first_reaching(95.0), Some(2_500.0));
        assert_eq!(curve.first_reaching_after(95.0, 10_000.0), Some(12_500.0));
        assert_eq!(curve.first_reaching_after(99.0, 0.0), None);
        // With evaluation-cell rows, those are the ones counted.
        curve.cell_success = vec![(2_500.0, 90.0), (10_000.0, 99.0), (12_500.0, 100.0)];
        assert_eq!(curve.first_reaching(95.0), Some(10_000.0));
        assert_eq!(curve.first_reaching_after(99.5, 0.0), Some(12_500.0));
    }

    #[test]
    fn the_lowest_evaluation_shows_the_escape_beside_it_when_logged() {
        assert_eq!(
            lowest_cell([Some(0.0), Some(96.0)], "escape"),
            "0 % (escape 96 %)"
        );
        assert_eq!(
            lowest_cell([Some(98.0), Some(70.0)], "mean"),
            "98 % (mean 70 %)"
        );
        assert_eq!(lowest_cell([Some(74.0), None], "escape"), "74 %");
        assert_eq!(lowest_cell([None, Some(96.0)], "escape"), "–");
    }

    /// A fine-tune at 98 % zero-shot, 10 % when its actor starts, 96 % after: both lowest
    /// evaluations are reported, per run and per recipe.
    #[test]
    fn a_fine_tunes_drop_when_its_actor_starts_is_reported_beside_the_lowest_after_it() {
        let curve = TrainingCurve {
            eval_success: vec![
                (5_000.0, 98.0),
                (10_000.0, 10.0),
                (15_000.0, 96.0),
                (20_000.0, 98.0),
            ],
            ..TrainingCurve::default()
        };
        let mut tune = run("panda_from_ur5e", 0, true, curve.first_reaching(95.0));
        tune.first_95_learning = curve.first_reaching_after(95.0, 10_000.0);
        tune.min_after_95 = TrainingCurve::lowest_after(&curve.eval_success, 5_000.0);
        tune.min_after_95_learning = TrainingCurve::lowest_after(&curve.eval_success, 15_000.0);
        assert_eq!(
            (tune.min_after_95, tune.min_after_95_learning),
            (Some(10.0), Some(98.0))
        );
        let mut runs = [run("panda", 0, false, Some(40_000.0)), tune];
        let spreads = super::spreads(&runs);
        assert_eq!(spreads[1].min_after_95_learning, Some(98.0));
        let md = markdown(&runs, &spreads, 100);
        assert_eq!(md.matches("| 10 %; learning 98 % |").count(), 2, "{md}");
        assert!(!md.contains("training cell"), "{md}");
        // A run that trains on another task adds the lowest in its training task's nominal
        // cell, and says what it is.
        runs[1].min_after_95_training_cell = Some(80.0);
        let spreads = super::spreads(&runs);
        assert_eq!(spreads[1].min_after_95_training_cell, Some(80.0));
        let md = markdown(&runs, &spreads, 100);
        let cell = "| 10 %; learning 98 %; training cell 80 % |";
        assert_eq!(md.matches(cell).count(), 2, "{md}");
        assert!(md.contains("\"training cell\": the lowest"), "{md}");
        let none = [None, None];
        assert_eq!(
            lowest_cells([Some(70.0), None], Some(70.0), none, "escape"),
            "70 %"
        );
        // Each cell's figure has the other acting's beside it.
        assert_eq!(
            lowest_cells([Some(10.0), Some(12.0)], Some(98.0), none, "escape"),
            "10 % (escape 12 %); learning 98 %"
        );
        assert_eq!(
            lowest_cells(
                [Some(100.0), Some(96.0)],
                Some(98.0),
                [Some(10.0), Some(12.0)],
                "mean"
            ),
            "100 % (mean 96 %); learning 98 %; training cell 10 % (mean 12 %)"
        );
    }

    /// Runs judged with the stall escape show its lowest evaluation first, the mean's beside
    /// it, per run and per recipe, and the report says how they were judged.
    #[test]
    fn runs_judged_with_the_escape_show_the_mean_beside() {
        let mut runs = vec![
            run("arm", 0, false, Some(60_000.0)),
            run("arm", 1, false, Some(65_000.0)),
        ];
        for (r, (escape, mean)) in runs.iter_mut().zip([(98.0, 70.0), (92.0, 94.0)]) {
            r.judged_acting = Acting::StallEscape;
            (r.min_after_95, r.min_after_95_beside) = (Some(escape), Some(mean));
            r.min_after_95_learning = Some(escape);
        }
        let spreads = super::spreads(&runs);
        assert_eq!(spreads[0].min_after_95, Some(92.0));
        assert_eq!(spreads[0].min_after_95_beside, Some(70.0));
        let md = markdown(&runs, &spreads, 100);
        assert!(md.contains("| 98 % (mean 70 %) |"), "{md}");
        assert!(md.contains("| 92 % (mean 94 %) |"), "{md}");
        assert!(md.contains("| 92 % (mean 70 %) |"), "{md}");
        assert!(
            md.contains("acting with the stall escape (beside: on tanh(mean), after the same"),
            "{md}"
        );
    }

    /// A recipe is judged with the escape only if every one of its logs has the escape's
    /// evaluations in the judged cell; another recipe's missing rows do not change it.
    #[test]
    fn each_recipe_is_judged_with_the_escape_only_if_all_its_logs_have_it() {
        let with_rows = || TrainingCurve {
            eval_success: vec![(5000.0, 90.0)],
            cell_escape_success: vec![(5000.0, 96.0)],
            ..Default::default()
        };
        let without = TrainingCurve {
            eval_success: vec![(5000.0, 90.0)],
            ..Default::default()
        };
        let mut curves = vec![with_rows(), with_rows(), with_rows(), without];
        let names = ["panda", "panda", "ur5e", "ur5e"];
        judge(&mut curves, &names, Acting::StallEscape);
        let judged: Vec<Acting> = curves.iter().map(TrainingCurve::judged_acting).collect();
        assert_eq!(
            judged,
            [
                Acting::StallEscape,
                Acting::StallEscape,
                Acting::Mean,
                Acting::Mean
            ]
        );
        judge(&mut curves, &names, Acting::Mean);
        assert!(curves.iter().all(|c| c.judged_acting() == Acting::Mean));
    }

    /// With recipes judged both ways, the report names which is which, and a fine-tuning's
    /// first 95 % is set over its scratch run's judged as the fine-tuning is.
    #[test]
    fn mixed_judging_is_named_and_the_ratio_is_judged_alike() {
        let mut scratch = run("panda", 0, false, Some(40_000.0));
        scratch.judged_acting = Acting::StallEscape;
        scratch.curve = TrainingCurve {
            eval_success: vec![(40_000.0, 90.0), (50_000.0, 100.0)],
            cell_escape_success: vec![(40_000.0, 96.0), (50_000.0, 100.0)],
            acting: Acting::StallEscape,
            ..Default::default()
        };
        let tuned = run("panda_from_ur5e", 0, true, Some(10_000.0));
        let runs = vec![scratch, tuned];
        let spreads = super::spreads(&runs);
        assert_eq!(spreads[1].first_95_vs_scratch_per_seed, [0.2]);
        let md = markdown(&runs, &spreads, 100);
        assert!(
            md.contains("per recipe: acting with the stall escape for panda (beside"),
            "{md}"
        );
        assert!(
            md.contains("on tanh(mean) for panda_from_ur5e, whose"),
            "{md}"
        );
    }

    #[test]
    fn spread_is_mean_population_std_and_range() {
        let s = Spread::of(&[90.0, 100.0, 95.0]).unwrap();
        assert!((s.mean - 95.0).abs() < 1e-12);
        assert!((s.std - (50.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!((s.median, s.min, s.max), (95.0, 90.0, 100.0));
        assert_eq!(Spread::of(&[4.0, 1.0, 3.0, 2.0]).unwrap().median, 2.5);
        assert_eq!(Spread::of(&[]), None);
    }
}
