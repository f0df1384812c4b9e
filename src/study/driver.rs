//! Running recipes: one training run from a [`Recipe`] (`pegrl train`), and the study's three
//! runs with their best agents shipped beside them (`pegrl study --train`).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicUsize;

use crate::config::TaskConfig;
use crate::env::Environment;
use crate::error::{Error, Result};
use crate::sac::SacConfig;
use crate::sim::PegInHoleEnv;
use crate::sim::scripted::ScriptedPolicy;
use crate::study::recipe::{Recipe, validation_reflex_error};
use crate::study::train::{
    JudgingCells, TrainOptions, TrainSummary, best_path, in_eval_cell, train_with_demonstrator,
};

/// Where a run's files go and how it starts; everything else is the recipe's.
#[derive(Debug, Clone, Default)]
pub struct RunSettings {
    pub out: PathBuf,
    /// Continue the run saved at `out` (the recipe's `init` is then ignored).
    pub resume: bool,
    /// With `init`: keep the checkpoint's optimizer moments.
    pub keep_optimizer: bool,
    /// With `resume`: continue even if the robot or the task differ from the checkpoint's.
    pub accept_changes: bool,
    pub progress: bool,
    /// Set to a signal number to stop after the current step (see [`TrainOptions::stop`]).
    pub stop: Option<Arc<AtomicUsize>>,
}

/// The shaping term γ·Φ(s′) − Φ(s) leaves the optimal policy unchanged only with the learner's
/// discount; the two files must agree.
pub fn check_discounts(
    task: &TaskConfig,
    task_path: &Path,
    sac: &SacConfig,
    sac_path: &Path,
) -> Result<()> {
    if (task.reward.shaping_gamma - f64::from(sac.gamma)).abs() > 1e-6 {
        return Err(Error::Invalid(format!(
            "reward.shaping_gamma = {} in {} must equal gamma = {} in {} (the shaping term must discount as the learner does)",
            task.reward.shaping_gamma,
            task_path.display(),
            sac.gamma,
            sac_path.display()
        )));
    }
    Ok(())
}

/// Train `recipe` into `run.out` with its demonstrator; the checkpoints store the recipe.
pub fn train_recipe(recipe: &Recipe, run: &RunSettings) -> Result<TrainSummary> {
    let (task_path, sac_path) = (Recipe::resolve(&recipe.task), Recipe::resolve(&recipe.sac));
    let task = TaskConfig::load(&task_path)?;
    let sac = SacConfig::load(&sac_path)?;
    check_discounts(&task, &task_path, &sac, &sac_path)?;
    let mut env = PegInHoleEnv::by_name(&recipe.robot, task.clone())?;
    let init = recipe
        .init
        .as_deref()
        .filter(|_| !run.resume)
        .map(Recipe::resolve);
    if let Some(init) = &init
        && !init.exists()
    {
        return Err(Error::Invalid(format!(
            "init checkpoint {} not found",
            init.display()
        )));
    }
    // Whether `out` exists is checked under the run's lock, by the training itself.
    let mut opts = TrainOptions::from_recipe(recipe);
    opts.out = Some(run.out.clone());
    opts.init = init;
    opts.resume = run.resume;
    opts.keep_optimizer = run.keep_optimizer;
    opts.accept_changes = run.accept_changes;
    opts.progress = run.progress;
    opts.stop = run.stop.clone();
    opts.keep_best = true;
    opts.eval_escape = Some(task.observation.clone());
    opts.env_name = recipe.robot.clone();
    opts.task_config = task_text(&task)?;
    opts.recipe = Some(recipe.to_toml_string());
    let mut script = ScriptedPolicy::new(&task, recipe.demonstrator.params());
    let mut eval = evaluation_cell(&recipe.robot, &task)?;
    let mut validation = validation_cell(recipe, &task)?;
    let cells = JudgingCells {
        eval: eval.as_mut().map(|c| c as &mut dyn Environment),
        validation: validation.as_mut().map(|c| c as &mut dyn Environment),
    };
    train_with_demonstrator(&mut env, &sac, &opts, Some(&mut script), cells)
}

/// The training cells with the recipe's `validation_reflex_force`, when it sets one.
fn validation_cell(recipe: &Recipe, task: &TaskConfig) -> Result<Option<PegInHoleEnv>> {
    let force = recipe.validation_reflex_force;
    if let Some(e) = validation_reflex_error(force) {
        return Err(Error::Invalid(format!("validation_reflex_force {e}")));
    }
    if force == 0.0 {
        return Ok(None);
    }
    let mut task = task.clone();
    task.physics.reflex_force = force;
    PegInHoleEnv::by_name(&recipe.robot, task).map(Some)
}

/// The cell `pegrl eval` judges agents in (`configs/task.toml`, observed as the run observes),
/// unless the run trains in it: its periodic evaluations are then the ones of the training
/// environment.
fn evaluation_cell(robot: &str, training: &TaskConfig) -> Result<Option<PegInHoleEnv>> {
    let training_task = task_text(training)?;
    let mut task = TaskConfig::load(&TaskConfig::default_path())?;
    task.observation.time = training.observation.time;
    if task_text(&task)? == training_task {
        return Ok(None);
    }
    PegInHoleEnv::by_name(robot, task)
        .map(Some)
        .map_err(in_eval_cell)
}

/// A task as the checkpoints store it.
fn task_text(task: &TaskConfig) -> Result<String> {
    toml::to_string(task).map_err(|e| Error::Invalid(format!("task config: {e}")))
}

/// What `pegrl study --train` changes in the shipped recipes.
#[derive(Debug, Clone, Default)]
pub struct StudyTraining {
    /// Every run's seed.
    pub seed: Option<u64>,
    /// Steps of the UR5e, Panda and fine-tuning runs, in that order.
    pub steps: [Option<u64>; 3],
    pub task: Option<PathBuf>,
    pub sac: Option<PathBuf>,
}

/// The shipped recipes with the study's changes, each with the name it is shipped as.
pub fn study_recipes(changes: &StudyTraining) -> Result<Vec<(String, Recipe)>> {
    Recipe::shipped_paths()
        .iter()
        .zip(changes.steps)
        .map(|(path, steps)| {
            let mut recipe = Recipe::load(path)?;
            recipe.seed = changes.seed.unwrap_or(recipe.seed);
            recipe.steps = steps.unwrap_or(recipe.steps);
            recipe.task = changes.task.clone().unwrap_or(recipe.task);
            recipe.sac = changes.sac.clone().unwrap_or(recipe.sac);
            Ok((Recipe::name(path), recipe))
        })
        .collect()
}

/// Train every study recipe into `dir/train/`, resuming a stopped run, and ship each run's
/// best agent (by validation) and its log as `dir/<name>.mpk` and `dir/<name>.csv`. A
/// fine-tuning recipe starts from the agent of its `init`'s file name in `dir`.
pub fn train_study(dir: &Path, changes: &StudyTraining) -> Result<()> {
    for (name, mut recipe) in study_recipes(changes)? {
        recipe.init = recipe
            .init
            .as_deref()
            .and_then(Path::file_name)
            .map(|file| dir.join(file));
        train_and_ship(&recipe, &name, dir)?;
    }
    Ok(())
}

fn train_and_ship(recipe: &Recipe, name: &str, dir: &Path) -> Result<()> {
    let runs = dir.join("train");
    std::fs::create_dir_all(&runs).map_err(Error::io_at(&runs))?;
    let out = runs.join(format!("{name}.mpk"));
    eprintln!(
        "training {} for {} steps → {}",
        recipe.robot,
        recipe.steps,
        out.display()
    );
    let run = RunSettings {
        resume: out.exists(),
        out: out.clone(),
        progress: true,
        ..RunSettings::default()
    };
    train_recipe(recipe, &run)?;
    let shipped = dir.join(format!("{name}.mpk"));
    for (from, to) in [
        (best_path(&out), shipped.clone()),
        (out.with_extension("csv"), shipped.with_extension("csv")),
    ] {
        let tmp = to.with_extension("tmp");
        std::fs::copy(&from, &tmp).map_err(Error::io_at(&from))?;
        std::fs::rename(&tmp, &to).map_err(Error::io_at(&to))?;
    }
    Ok(())
}
