//! Helpers for the tests that run the `pegrl` binary itself (the release binary cargo built
//! for this test run): a temporary folder, one invocation, and a tiny training recipe.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pegrl-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `pegrl <args>` from the project root (where `configs/` is found).
pub fn pegrl() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_pegrl"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).trim_end().to_string()
}

/// Networks and batches small enough that a UR5e run of a few hundred steps takes a second.
pub const TINY_SAC: &str = "actor_hidden = [16]\ncritic_hidden = [16, 16]\nbatch_size = 32\nlearning_starts = 50\nbuffer_size = 100000\nbc_weight = 0.4\n";

pub fn tiny_sac(dir: &Path) -> PathBuf {
    let p = dir.join("tiny-sac.toml");
    std::fs::write(&p, TINY_SAC).unwrap();
    p
}

/// The arguments of a tiny UR5e training to `out` (one demonstration episode, a checkpoint
/// every `every` steps, no periodic evaluation).
pub fn tiny_train_args(out: &Path, config: &Path, steps: u64, every: u64) -> Vec<String> {
    [
        "train",
        "--robot",
        "ur5e",
        "--seed",
        "1",
        "--demos",
        "1",
        "--eval-every",
        "0",
        "--eval-episodes",
        "1",
        "--quiet",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([
        "--steps".into(),
        steps.to_string(),
        "--checkpoint-every".into(),
        every.to_string(),
        "--out".into(),
        out.display().to_string(),
        "--config".into(),
        config.display().to_string(),
    ])
    .collect()
}
