//! Issue 13: bad input never panics, aborts or hangs. Every case below, run through the
//! `pegrl` binary, must exit with code 2 and print one line that names the bad value. The
//! config cases are generated from the shipped `configs/task.toml` and `configs/sac.toml`:
//! every float set to NaN and to infinity, every bounded integer set to 10^12, every key
//! removed (task: no defaults but the optional `reward.step_cost` and
//! `physics.reflex_force`) and an unknown key added to every table; likewise for the shipped
//! recipe `configs/recipes/ur5e.toml` (every key required but `validation_episodes`). A case
//! still running after two minutes fails (an input accepted by mistake would train).

use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};
use std::time::{Duration, Instant};

use crate::cli_support::{pegrl, stderr, tiny_sac, tiny_train_args, tmp_dir};

/// One bad input: the arguments, and a text the error line must contain.
struct Case {
    args: Vec<String>,
    names: String,
}

fn case(args: &[&str], names: &str) -> Case {
    Case {
        args: args.iter().map(|s| s.to_string()).collect(),
        names: names.to_string(),
    }
}

/// Longest a bad input may take to be refused: far more than any check needs, so that an
/// input accepted by mistake (which then trains or evaluates) fails the test instead of
/// holding it for the length of a training run.
const REFUSAL_WITHIN: Duration = Duration::from_secs(120);

/// Run `args` to its end, or kill it after `REFUSAL_WITHIN` (`None`).
fn output_within(args: &[String]) -> Option<Output> {
    let mut child = pegrl()
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run pegrl");
    let started = Instant::now();
    while child.try_wait().expect("wait for pegrl").is_none() {
        if started.elapsed() > REFUSAL_WITHIN {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Some(child.wait_with_output().expect("read pegrl's output"))
}

/// Run every case; collect the failures so one run reports them all.
fn check_all(cases: &[Case]) -> Vec<String> {
    let mut failures = Vec::new();
    for c in cases {
        let Some(o) = output_within(&c.args) else {
            failures.push(format!(
                "pegrl {}: still running after {REFUSAL_WITHIN:?} (expected a refusal naming {:?})",
                c.args.join(" "),
                c.names
            ));
            continue;
        };
        let err = stderr(&o);
        let code = o.status.code();
        if code != Some(2) || err.lines().count() != 1 || !err.contains(&c.names) {
            failures.push(format!(
                "pegrl {}: exit {code:?}, stderr {err:?} (expected one line naming {:?})",
                c.args.join(" "),
                c.names
            ));
        }
    }
    failures
}

/// Every leaf of a TOML table, as (dotted key, path of keys and indices).
fn leaves(table: &toml::Table) -> Vec<(String, toml::Value)> {
    fn walk(prefix: String, v: &toml::Value, out: &mut Vec<(String, toml::Value)>) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(key, v, out);
                }
            }
            toml::Value::Array(items) if items.iter().all(|i| !i.is_table()) => {
                for (i, item) in items.iter().enumerate() {
                    walk(format!("{prefix}[{i}]"), item, out);
                }
            }
            _ => out.push((prefix, v.clone())),
        }
    }
    let mut out = Vec::new();
    walk(String::new(), &toml::Value::Table(table.clone()), &mut out);
    out
}

/// `table` with the leaf at `key` (dotted, with `[i]` indices) replaced, or removed if `None`.
fn with_leaf(table: &toml::Table, key: &str, value: Option<toml::Value>) -> toml::Table {
    let mut root = toml::Value::Table(table.clone());
    let (path, index) = match key.strip_suffix(']').and_then(|k| k.rsplit_once('[')) {
        Some((p, i)) => (p, Some(i.parse::<usize>().unwrap())),
        None => (key, None),
    };
    let mut parts: Vec<&str> = path.split('.').collect();
    let last = parts.pop().unwrap();
    let mut node = &mut root;
    for p in parts {
        node = node.get_mut(p).unwrap();
    }
    let t = node.as_table_mut().unwrap();
    match (index, value) {
        (Some(i), Some(v)) => t.get_mut(last).unwrap().as_array_mut().unwrap()[i] = v,
        (None, Some(v)) => {
            t.insert(last.to_string(), v);
        }
        (_, None) => {
            t.remove(last);
        }
    }
    match root {
        toml::Value::Table(t) => t,
        _ => unreachable!(),
    }
}

fn shipped(name: &str) -> toml::Table {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("configs")
        .join(name);
    std::fs::read_to_string(path).unwrap().parse().unwrap()
}

fn write(dir: &Path, name: &str, table: &toml::Table) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, toml::to_string(table).unwrap()).unwrap();
    p
}

/// Integer keys with a documented upper bound.
const BOUNDED_TASK: [&str; 4] = [
    "hole.sides",
    "physics.substeps",
    "physics.ticks_per_step",
    "reward.max_steps",
];
const BOUNDED_SAC: [&str; 4] = ["buffer_size", "batch_size", "gradient_steps", "n_step"];
const BOUNDED_RECIPE: [&str; 2] = ["demo_episodes", "validation_episodes"];
/// Keys with a default (a task's absent = off; a recipe's `validation_episodes` absent =
/// `eval_episodes`); removing one is not bad input.
const OPTIONAL_KEYS: [&str; 3] = [
    "reward.step_cost",
    "physics.reflex_force",
    "validation_episodes",
];

/// Cases generated from one shipped config; `command` runs a file in place of it.
fn generated(
    dir: &Path,
    file: &str,
    bounded: &[&str],
    require_all: bool,
    command: &dyn Fn(&Path) -> Vec<String>,
) -> Vec<Case> {
    let base = shipped(file);
    let mut cases = Vec::new();
    let mut add = |table: toml::Table, names: String| {
        let p = write(
            dir,
            &format!("{}-{}", cases.len(), file.replace('/', "-")),
            &table,
        );
        cases.push(Case {
            args: command(&p),
            names,
        });
    };
    for (key, value) in leaves(&base) {
        if value.is_float() {
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let names = format!("{key} = {bad} is not a finite number");
                add(with_leaf(&base, &key, Some(toml::Value::Float(bad))), names);
            }
        }
        if bounded.contains(&key.as_str()) {
            let names = format!("{key} = 1000000000000 exceeds its upper bound");
            add(
                with_leaf(&base, &key, Some(toml::Value::Integer(1_000_000_000_000))),
                names,
            );
        }
    }
    // Every key of configs/task.toml (arrays whole) removed: each is required but the optional.
    let keys: std::collections::BTreeSet<String> = leaves(&base)
        .into_iter()
        .map(|(k, _)| k.split('[').next().unwrap().to_string())
        .filter(|k| !OPTIONAL_KEYS.contains(&k.as_str()))
        .collect();
    for key in keys.iter().filter(|_| require_all) {
        let leaf = key.rsplit('.').next().unwrap();
        add(
            with_leaf(&base, key, None),
            format!("missing field `{leaf}`"),
        );
    }
    let tables: Vec<String> = base
        .iter()
        .filter(|(_, v)| v.is_table())
        .map(|(k, _)| format!("{k}.bogus"))
        .chain(["bogus".to_string()])
        .collect();
    for key in tables {
        add(
            with_leaf(&base, &key, Some(toml::Value::Integer(1))),
            "unknown field `bogus`".into(),
        );
    }
    cases
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|s| s.to_string()).collect()
}

/// One scripted episode on a task file: the task's own checks are what answer.
fn scripted_eval_on(task: &Path) -> Vec<String> {
    let task = task.display().to_string();
    strings(&[
        "eval",
        "--policy",
        "scripted",
        "--episodes",
        "1",
        "--task",
        &task,
    ])
}

/// Hand-written cases: sizes past their bounds, refused flag combinations, bad paths.
fn handwritten(dir: &Path) -> Vec<Case> {
    let d = dir.display().to_string();
    let out = |name: &str| format!("{d}/{name}");
    let drawn = |n| {
        [
            "eval",
            "--policy",
            "scripted",
            "--drawn",
            "3",
            "--episodes",
            n,
        ]
    };
    let folder = format!("{d}/folder.mpk");
    std::fs::create_dir_all(&folder).unwrap();
    let fifo = format!("{d}/fifo.mpk");
    let _ = std::process::Command::new("mkfifo").arg(&fifo).status();
    let existing = out("existing.mpk");
    std::fs::write(&existing, b"x").unwrap();
    std::fs::write(out("taken.candidates"), b"x").unwrap();
    let train = |extra: &[&str], o: &str| {
        let mut a = strings(&[
            "train", "--robot", "ur5e", "--steps", "10", "--quiet", "--out", o,
        ]);
        a.extend(strings(extra));
        a
    };
    let mut task = shipped("task.toml");
    let eval_on = |p: &Path, names: &str| Case {
        args: scripted_eval_on(p),
        names: names.to_string(),
    };
    let task_case = |key: &str, v: toml::Value, names: &str, cases: &mut Vec<Case>| {
        let p = write(
            dir,
            &format!("task-{key}.toml"),
            &with_leaf(&task, key, Some(v)),
        );
        cases.push(eval_on(&p, names));
    };
    let mut cases = vec![
        Case {
            args: train(&[], &out("x.csv")),
            names: "x.csv: must end in .mpk".into(),
        },
        Case {
            args: train(&[], &out("x.buffer")),
            names: "x.buffer: must end in .mpk".into(),
        },
        Case {
            args: train(&[], &out("x.demos")),
            names: "x.demos: must end in .mpk".into(),
        },
        Case {
            args: train(&[], &format!("{d}/sub/")),
            names: "sub/: is a folder".into(),
        },
        Case {
            args: train(&[], &folder),
            names: "folder.mpk: is a folder".into(),
        },
        Case {
            args: train(&[], &out("x.best.mpk")),
            names: "x.best.mpk: is the name".into(),
        },
        Case {
            args: train(&[], &out("taken.mpk")),
            names: "taken.candidates is a regular file, not the folder".into(),
        },
        Case {
            args: train(&[], "/proc/pegrl-no/x.mpk"),
            names: "cannot write /proc/pegrl-no".into(),
        },
        Case {
            args: train(&[], &existing),
            names: "existing.mpk exists: pass --resume".into(),
        },
        Case {
            args: train(&["--resume"], &out("never.mpk")),
            names: "nothing to resume: ".into(),
        },
        Case {
            args: train(&["--demos", "18446744073709551615"], &out("a.mpk")),
            names: "--demos 18446744073709551615 exceeds".into(),
        },
        Case {
            args: train(&["--demos", "1000000000"], &out("a.mpk")),
            names: "--demos 1000000000 exceeds".into(),
        },
        Case {
            args: train(&["--demo-noise", "1e30"], &out("a.mpk")),
            names: "--demo-noise 1000000000000000000000000000000 must be".into(),
        },
        Case {
            args: train(&["--demo-noise", "NaN"], &out("a.mpk")),
            names: "--demo-noise NaN".into(),
        },
        Case {
            args: train(&["--demo-noise=-0.5"], &out("a.mpk")),
            names: "--demo-noise -0.5".into(),
        },
        Case {
            args: train(&["--keep-optimizer"], &out("a.mpk")),
            names: "--keep-optimizer".into(),
        },
        Case {
            args: train(&["--threads", "3"], &out("a.mpk")),
            names: "--threads must be 1 or 2, got 3".into(),
        },
        Case {
            args: strings(&["bench", "--threads", "0"]),
            names: "--threads must be 1 or 2, got 0".into(),
        },
        Case {
            args: train(&["--eval-episodes", "0"], &out("a.mpk")),
            names: "eval_episodes 0".into(),
        },
        Case {
            args: train(&["--eval-episodes", "101"], &out("a.mpk")),
            names: "eval_episodes 101".into(),
        },
        Case {
            args: train(&["--validation-episodes", "0"], &out("a.mpk")),
            names: "validation_episodes 0 must be at least 1".into(),
        },
        Case {
            args: train(&["--init", &folder], &out("a.mpk")),
            names: "folder.mpk is a folder".into(),
        },
        Case {
            args: train(&["--init", &out("missing.mpk")], &out("a.mpk")),
            names: "missing.mpk not found".into(),
        },
        Case {
            args: strings(&["train", "--robot", "kuka", "--steps", "10"]),
            names: "unknown robot 'kuka'".into(),
        },
        case(
            &["eval", "--policy", "scripted", "--task", &fifo],
            "fifo.mpk is a FIFO, not a regular file",
        ),
        case(
            &["eval", "--policy", "scripted", "--task", &d],
            "is a folder, not a regular file",
        ),
        case(
            &["eval", "--model", &folder],
            "folder.mpk is a folder, not a regular file",
        ),
        case(
            &["eval", "--model", &fifo],
            "fifo.mpk is a FIFO, not a regular file",
        ),
        case(
            &["eval", "--model", &out("missing.mpk")],
            "missing.mpk: not found",
        ),
        case(
            &["eval", "--model", &existing],
            "existing.mpk: not a pegrl checkpoint",
        ),
        case(
            &["eval", "--policy", "scripted", "--episodes", "0"],
            "0 evaluation episodes",
        ),
        case(
            &["eval", "--policy", "scripted", "--episodes", "1000"],
            "1000 evaluation episodes",
        ),
        case(
            &drawn("0"),
            "asked for 0 episodes on drawn starts; they must be in 1..=10000",
        ),
        case(&drawn("20000"), "asked for 20000 episodes on drawn starts"),
        case(
            &["eval", "--policy", "scripted", "--drawn", "-3"],
            "unexpected argument '-3' found",
        ),
        case(
            &["eval", "--policy", "moment", "--acting", "mean"],
            "--acting applies to --policy model only",
        ),
        case(
            &["eval", "--acting", "sample"],
            "invalid value 'sample' for '--acting <ACTING>'",
        ),
        case(&["bench", "--train-steps", "0"], "--train-steps 0"),
        case(
            &["bench", "--train-steps", "1"],
            "--train-steps 1: must be at least 100",
        ),
        case(
            &["train", "--robot", "ur5e", "--steps", "many"],
            "invalid value 'many' for '--steps <STEPS>'",
        ),
        case(
            &["eval", "--policy", "best"],
            "invalid value 'best' for '--policy <POLICY>'",
        ),
        case(&["bench", "--gradient-steps", "0"], "--gradient-steps 0"),
        case(&["bench", "--env-steps", "0"], "--env-steps 0"),
        case(&["bench", "--sac", "no/such/sac.toml"], "no/such/sac.toml"),
        case(
            &["trace", "--policy", "scripted", "--start", "100"],
            "evaluation start 100",
        ),
        case(
            &["train", "--steps", "10"],
            "train needs --robot or --recipe",
        ),
        case(
            &["study", "--config", "configs/sac.toml"],
            "--config sets the study's training runs; it needs --train",
        ),
        case(
            &["study", "--threads", "2"],
            "--threads 2 sets the learner threads of training runs; it needs --train",
        ),
        case(
            &["study", "--train", "--seeds", "0", "--threads", "3"],
            "--threads must be 1 or 2, got 3",
        ),
        case(
            &[
                "study",
                "--train",
                "--seeds",
                "0",
                "--jobs",
                "64",
                "--threads",
                "2",
            ],
            "--jobs 64 × --threads 2 needs 128 cores",
        ),
        case(
            &["study", "--train", "--threads", "0"],
            "--threads must be 1 or 2, got 0",
        ),
        case(
            &["robustness", "--agents", "ur5e,kuka"],
            "no shipped agent named 'kuka' (one of ur5e, panda, panda_from_ur5e)",
        ),
        case(
            &["study", "--robustness"],
            "--robustness and --variants report on finished runs; they need --collect",
        ),
        case(
            &[
                "study",
                "--collect",
                "checkpoints/seeds",
                "--variants",
                "configs/robustness.toml",
            ],
            "--variants sets the variants of --robustness; it needs --robustness",
        ),
        Case {
            args: train(&["--resume", "--init", &existing], &out("a.mpk")),
            names: "--resume and --init cannot be combined".into(),
        },
        Case {
            args: train(&["--pick-gentlest-within", "nan"], &out("p.mpk")),
            names: "pick_gentlest_within NaN must be in [0, 50]".into(),
        },
        Case {
            args: train(&["--validation-reflex-force", "1e9"], &out("r.mpk")),
            names: "validation_reflex_force 1000000000 must be in [0, 1000] (N; 0: the task's own)"
                .into(),
        },
    ];
    let recipe = shipped("recipes/ur5e.toml");
    for (key, value, names) in [
        (
            "demonstrator",
            toml::Value::String("zigzag".into()),
            "unknown variant `zigzag`, expected `spiral` or `moment`",
        ),
        (
            "robot",
            toml::Value::String("kuka".into()),
            "robot = 'kuka' is not a known robot",
        ),
        (
            "steps",
            toml::Value::Integer(0),
            "steps = 0 must be at least 1",
        ),
        (
            "steps",
            toml::Value::Integer(-1),
            "invalid value: integer `-1`, expected u64",
        ),
        (
            "demo_noise",
            toml::Value::Float(2.0),
            "demo_noise = 2 must be in [0, 1]",
        ),
        (
            "validation_episodes",
            toml::Value::Integer(20_000),
            "validation_episodes = 20000 exceeds its upper bound 10000",
        ),
        (
            "pick_gentlest_within",
            toml::Value::Float(-1.0),
            "pick_gentlest_within = -1 must be in [0, 50] (mean validation steps)",
        ),
        (
            "validation_reflex_force",
            toml::Value::Float(-1.0),
            "validation_reflex_force = -1 must be in [0, 1000] (N; 0: the task's own)",
        ),
    ] {
        let p = write(
            dir,
            &format!("recipe-{}.toml", cases.len()),
            &with_leaf(&recipe, key, Some(value)),
        );
        cases.push(Case {
            args: strings(&[
                "train",
                "--quiet",
                "--out",
                &out("r.mpk"),
                "--recipe",
                &p.display().to_string(),
            ]),
            names: names.into(),
        });
    }
    // The task's shaping discount must be the learner's.
    let p = write(
        dir,
        "task-gamma.toml",
        &with_leaf(&task, "reward.shaping_gamma", Some(toml::Value::Float(0.9))),
    );
    cases.push(Case {
        args: train(&["--task", &p.display().to_string()], &out("g.mpk")),
        names: "reward.shaping_gamma = 0.9 in".into(),
    });
    let f = |x: f64| toml::Value::Float(x);
    task_case(
        "hole.clearance",
        f(0.03),
        "hole.clearance = 0.03 must be smaller than peg.diameter = 0.02",
        &mut cases,
    );
    task_case(
        "start.height",
        toml::Value::Array(vec![f(0.02), f(1e300)]),
        "start.height[1] = 1e300 m exceeds",
        &mut cases,
    );
    task_case(
        "start.off_axis",
        f(1e300),
        "start.off_axis = 1e300 m exceeds",
        &mut cases,
    );
    task_case(
        "hole.sides",
        toml::Value::Integer(1_000_000),
        "hole.sides = 1000000 exceeds",
        &mut cases,
    );
    task_case(
        "physics.substeps",
        toml::Value::Integer(100_000_000),
        "physics.substeps = 100000000 exceeds",
        &mut cases,
    );
    task_case(
        "reward.step_cost",
        f(-0.1),
        "reward.step_cost = -0.1 must be ≥ 0",
        &mut cases,
    );
    task_case(
        "physics.reflex_force",
        f(-1.0),
        "physics.reflex_force = -1 must be ≥ 0",
        &mut cases,
    );
    task_case(
        "physics.ft_noise",
        toml::Value::Array(vec![f(-1.0), f(0.0)]),
        "physics.ft_noise = [-1.0, 0.0] must be [force N, torque N·m], both ≥ 0",
        &mut cases,
    );
    let randomized = with_leaf(
        &shipped("task-randomized.toml"),
        "randomize.ft_noise",
        Some(toml::Value::Array(vec![
            toml::Value::Array(vec![f(1.0), f(0.0)]),
            toml::Value::Array(vec![f(0.5), f(0.0)]),
        ])),
    );
    let p = write(dir, "task-noise-range.toml", &randomized);
    cases.push(eval_on(
        &p,
        "randomize.ft_noise = [[1.0, 0.0], [0.5, 0.0]] must be [lo, hi]",
    ));
    let reflex_range = with_leaf(
        &shipped("task-randomized.toml"),
        "randomize.reflex_force",
        Some(toml::Value::Array(vec![f(60.0), f(30.0)])),
    );
    let p = write(dir, "task-reflex-range.toml", &reflex_range);
    cases.push(eval_on(
        &p,
        "randomize.reflex_force = [60.0, 30.0] must be [lo, hi] N with 0 ≤ lo ≤ hi ≤ 1000",
    ));
    task_case(
        "reward.alpha_force_excess",
        f(3.0),
        "reward.alpha_force_excess = 3 lets an episode's force cost reach 126",
        &mut cases,
    );
    task = with_leaf(&task, "physics.control_hz", Some(f(1e9)));
    let p = write(dir, "task-hz.toml", &task);
    cases.push(case(
        &[
            "eval",
            "--policy",
            "scripted",
            "--task",
            &p.display().to_string(),
        ],
        "physics.control_hz = 1000000000 exceeds",
    ));
    let sac = |text: &str, names: &str, cases: &mut Vec<Case>| {
        let p = dir.join(format!("sac-{}.toml", cases.len()));
        std::fs::write(&p, text).unwrap();
        cases.push(Case {
            args: train(&["--config", &p.display().to_string()], &out("b.mpk")),
            names: names.into(),
        });
    };
    sac(
        "batch_size = 100000000000\nbuffer_size = 100000000000\n",
        "buffer_size = 100000000000 exceeds",
        &mut cases,
    );
    sac(
        "actor_hidden = [100000000, 64]\n",
        "actor_hidden = [100000000, 64]: width 100000000 exceeds",
        &mut cases,
    );
    sac(
        "critic_hidden = [4096, 4096, 4096]\n",
        "critic [4096, 4096, 4096] have 67418900 parameters",
        &mut cases,
    );
    sac(
        "actor_lr = 1e400\n",
        "invalid floating-point number (line 1: `actor_lr = 1e400`)",
        &mut cases,
    );
    cases
}

#[test]
fn every_bad_input_is_one_line_naming_it_and_exit_2() {
    let dir = tmp_dir("bad-input");
    let sac_cmd = |p: &Path| {
        let o = dir.join("never.mpk").display().to_string();
        strings(&[
            "train",
            "--robot",
            "ur5e",
            "--steps",
            "10",
            "--quiet",
            "--out",
            &o,
            "--config",
            &p.display().to_string(),
        ])
    };
    let mut cases = generated(&dir, "task.toml", &BOUNDED_TASK, true, &scripted_eval_on);
    cases.extend(generated(&dir, "sac.toml", &BOUNDED_SAC, false, &sac_cmd));
    let recipe_cmd = |p: &Path| {
        let o = dir.join("never-recipe.mpk").display().to_string();
        strings(&[
            "train",
            "--quiet",
            "--out",
            &o,
            "--recipe",
            &p.display().to_string(),
        ])
    };
    cases.extend(generated(
        &dir,
        "recipes/ur5e.toml",
        &BOUNDED_RECIPE,
        true,
        &recipe_cmd,
    ));
    cases.extend(handwritten(&dir));
    let failures = check_all(&cases);
    eprintln!(
        "{} bad inputs tried, {} failed",
        cases.len(),
        failures.len()
    );
    assert!(
        failures.is_empty(),
        "{} of {} cases:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// A trained run's files, damaged in every way a resume or a load must refuse.
#[test]
fn damaged_runs_and_checkpoints_are_refused_naming_the_part() {
    let dir = tmp_dir("bad-run");
    let config = tiny_sac(&dir);
    let out = dir.join("run.mpk");
    let args = tiny_train_args(&out, &config, 200, 100);
    let o = pegrl().args(&args).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));

    // Each damage applied to a copy of the run in its own folder.
    let copy = |name: &str, damage: &dyn Fn(&Path)| -> PathBuf {
        let d = dir.join(name);
        std::fs::create_dir_all(&d).unwrap();
        for ext in ["mpk", "buffer", "demos", "csv"] {
            std::fs::copy(out.with_extension(ext), d.join("run").with_extension(ext)).unwrap();
        }
        damage(&d.join("run.mpk"));
        d.join("run.mpk")
    };
    let resume = |run: &Path, extra: &[&str]| {
        let mut a = tiny_train_args(run, &config, 300, 100);
        a.push("--resume".into());
        for pair in extra.chunks(2) {
            match a.iter().position(|w| w == pair[0]) {
                Some(i) => a[i + 1] = pair[1].to_string(),
                None => a.extend(strings(pair)),
            }
        }
        Case {
            args: a,
            names: String::new(),
        }
    };
    let with = |mut c: Case, names: &str| {
        c.names = names.into();
        c
    };
    let remove =
        |ext: &'static str| move |p: &Path| std::fs::remove_file(p.with_extension(ext)).unwrap();
    let mut task = shipped("task.toml");
    task = with_leaf(&task, "physics.substeps", Some(toml::Value::Integer(20)));
    let task20 = write(&dir, "task20.toml", &task);
    let other = copy("other", &|_| {});
    std::fs::write(other.with_extension("buffer"), b"PEGRLRB1 not this run's").unwrap();
    // The last byte of the record, before the 40-byte checksum trailer: still decodes.
    let flip = |p: &Path| {
        let mut b = std::fs::read(p).unwrap();
        let i = b.len() - 41;
        b[i] ^= 0x01;
        std::fs::write(p, b).unwrap();
    };
    let append = |p: &Path| {
        let mut b = std::fs::read(p).unwrap();
        b.extend_from_slice(b"more");
        std::fs::write(p, b).unwrap();
    };
    let cases = vec![
        with(
            resume(&copy("robot", &|_| {}), &["--robot", "panda"]),
            "was trained on 'ur5e', not 'panda' (pass --accept-changes",
        ),
        with(
            resume(
                &copy("task", &|_| {}),
                &["--task", &task20.display().to_string()],
            ),
            "physics.substeps: 10 stored, 20 given",
        ),
        with(
            resume(&copy("schedule", &|_| {}), &["--force-price-from", "150"]),
            "force_price_from: 0 stored, 150 given (pass --accept-changes",
        ),
        with(
            resume(&copy("pick", &|_| {}), &["--pick-gentlest-within", "2"]),
            "pick_gentlest_within: 0 stored, 2 given (pass --accept-changes",
        ),
        with(
            resume(
                &copy("reflex", &|_| {}),
                &["--validation-reflex-force", "30"],
            ),
            "validation_reflex_force: 0 stored, 30 given (pass --accept-changes",
        ),
        with(
            resume(&copy("nobuf", &remove("buffer")), &[]),
            "run.buffer is missing",
        ),
        with(
            resume(&copy("nodemos", &remove("demos")), &[]),
            "run.demos is missing",
        ),
        with(
            resume(&copy("nocsv", &remove("csv")), &[]),
            "run.csv is missing",
        ),
        with(
            resume(&other, &[]),
            "run.buffer does not match the checkpoint",
        ),
        with(resume(&copy("flip", &flip), &[]), "checksum mismatch"),
        case(
            &[
                "eval",
                "--model",
                &copy("append", &append).display().to_string(),
            ],
            "4 unexpected bytes after the checksum",
        ),
        case(
            &[
                "eval",
                "--model",
                &copy("flip2", &flip).display().to_string(),
            ],
            "checksum mismatch",
        ),
    ];
    let failures = check_all(&cases);
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // The refused resumes changed nothing: the intact copy still resumes.
    let run = copy("intact", &|_| {});
    let o = pegrl().args(&resume(&run, &[]).args).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

/// Robot profiles are chosen by name, so their bad values are checked through the library:
/// NaN `home`, infinite `mount_pos`, a joint listed twice (which once surfaced as "the
/// flange z axis must point down").
#[test]
fn robot_profiles_refuse_non_finite_values_and_repeated_joints() {
    let dir = tmp_dir("profile");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let base: toml::Table = std::fs::read_to_string(root.join("configs/robots/ur5e.toml"))
        .unwrap()
        .parse()
        .unwrap();
    let model = toml::Value::String(root.join("models/ur5e.xml").display().to_string());
    let base = with_leaf(&base, "model", Some(model));
    let joints = base["joints"].as_array().unwrap().clone();
    let mut twice = joints.clone();
    twice[1] = twice[0].clone();
    for (key, value, names) in [
        (
            "home[2]",
            toml::Value::Float(f64::NAN),
            "home[2] = NaN is not a finite number",
        ),
        (
            "mount_pos[0]",
            toml::Value::Float(f64::INFINITY),
            "mount_pos[0] = inf is not a finite number",
        ),
        (
            "joints",
            toml::Value::Array(twice),
            "joints lists 'shoulder_pan' twice",
        ),
    ] {
        let p = write(&dir, "robot.toml", &with_leaf(&base, key, Some(value)));
        let err = pegrl::config::RobotProfile::load(&p)
            .unwrap_err()
            .to_string();
        assert!(err.contains(names), "{key}: {err}");
    }
    let p = write(&dir, "robot.toml", &base);
    pegrl::config::RobotProfile::load(&p).unwrap();
}
