//! The files of one training run, kept as one consistent set.
//!
//! A run at `--out x.mpk` owns `x.mpk` (the checkpoint), `x.buffer` (replay buffer),
//! `x.demos` (demonstrations), `x.csv` (log), `x.best.mpk` / `x.best.json` (best agent by
//! validation), `x.candidates/` (the agents that could still become the best:
//! [`crate::study::pick`]) and `x.lock` (held for the run's whole life; it names the holder's pid).
//!
//! A checkpoint set is written so that a kill at any instant leaves a set that resumes
//! (issue 13): every new file is staged and fsynced first; then the buffer and demonstrations
//! the current checkpoint names are kept as `x.buffer.prev` / `x.demos.prev` while the new
//! ones are renamed into place; the checkpoint, whose metadata records each companion's
//! transition count and SHA-256 (and the log's length), is renamed last; the folder is fsynced
//! between the steps. On resume the companion that matches the checkpoint's digest is used
//! (rolling a `.prev` back into place if the kill came between the renames), a missing or
//! foreign one is refused, and log rows written after the checkpoint's step are cut off.
//!
//! Used by `train.rs`; the atomic primitives and the lock are in `durable.rs`.

use std::path::{Path, PathBuf};

use crate::durable::{self, RunLock};
use crate::error::{Error, Result};
use crate::sac::checkpoint::{CheckpointInfo, CheckpointMeta, Companion, Companions};
use crate::sac::{Backend, ReplayBuffer, SacAgent};

/// The paths of one run, validated before its first step.
#[derive(Debug, Clone)]
pub struct RunFiles {
    pub out: PathBuf,
    pub log: PathBuf,
    pub buffer: PathBuf,
    pub demos: PathBuf,
    pub best: PathBuf,
    pub best_json: PathBuf,
    /// Folder of the agents that could still become the best, one `<step>.mpk` each.
    pub candidates: PathBuf,
    pub lock: PathBuf,
}

fn invalid_out(out: &Path, why: &str) -> Error {
    Error::Invalid(format!("--out {}: {why}", out.display()))
}

fn prev(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".prev");
    PathBuf::from(name)
}

impl RunFiles {
    /// The run at `out` (its log at `log`, default `out` with `.csv`). Refuses an `out` that
    /// is a folder, does not end in `.mpk`, is another run's best agent, or collides with one
    /// of its own files, and any existing file of the set that is not a regular file.
    pub fn new(out: &Path, log: Option<PathBuf>) -> Result<Self> {
        if out.as_os_str().to_string_lossy().ends_with('/') || out.is_dir() {
            return Err(invalid_out(
                out,
                "is a folder; give a file such as <folder>/run.mpk",
            ));
        }
        let name = out.file_name().map(|n| n.to_string_lossy().into_owned());
        let name = name.unwrap_or_default();
        if out.extension().is_none_or(|e| e != "mpk") {
            return Err(invalid_out(
                out,
                "must end in .mpk (its log, buffer and demonstrations go beside it as .csv, .buffer, .demos)",
            ));
        }
        if name.ends_with(".best.mpk") {
            return Err(invalid_out(
                out,
                "is the name under which a run keeps its best agent; choose another name",
            ));
        }
        let files = Self {
            log: log.unwrap_or_else(|| out.with_extension("csv")),
            buffer: out.with_extension("buffer"),
            demos: out.with_extension("demos"),
            best: out.with_extension("best.mpk"),
            best_json: out.with_extension("best.json"),
            candidates: out.with_extension("candidates"),
            lock: out.with_extension("lock"),
            out: out.to_path_buf(),
        };
        files.check_distinct_regular()?;
        if let Ok(meta) = std::fs::symlink_metadata(&files.candidates)
            && !meta.is_dir()
        {
            return Err(invalid_out(
                out,
                &format!(
                    "{} is {}, not the folder of the run's candidate agents",
                    files.candidates.display(),
                    durable::kind_of(&meta)
                ),
            ));
        }
        Ok(files)
    }

    /// Where the candidate agent validated at `step` is kept.
    pub fn candidate(&self, step: u64) -> PathBuf {
        self.candidates.join(format!("{step}.mpk"))
    }

    fn all(&self) -> [&Path; 7] {
        [
            &self.out,
            &self.log,
            &self.buffer,
            &self.demos,
            &self.best,
            &self.best_json,
            &self.lock,
        ]
    }

    fn check_distinct_regular(&self) -> Result<()> {
        let all = self.all();
        for (i, a) in all.iter().enumerate() {
            if all[..i].contains(a) {
                return Err(invalid_out(
                    &self.out,
                    &format!("{} would be two files of the run at once", a.display()),
                ));
            }
            if let Ok(meta) = std::fs::symlink_metadata(a)
                && !meta.is_file()
            {
                return Err(Error::NotAFile {
                    path: a.to_path_buf(),
                    kind: durable::kind_of(&meta),
                });
            }
        }
        Ok(())
    }

    /// Take the run's lock (creating the folder): proves the folder writable before the
    /// first step, and makes a second run on the same `--out` fail at once, naming the pid.
    pub fn lock(&self) -> Result<RunLock> {
        let dir = durable::folder_of(&self.out);
        std::fs::create_dir_all(&dir).map_err(|source| Error::Write {
            path: dir.clone(),
            source,
        })?;
        RunLock::acquire(&self.lock, &self.out)
    }

    /// Temporary files that killed processes left behind (only under the lock).
    pub fn remove_stale_partials(&self) -> Result<usize> {
        let mut removed = durable::remove_stale_partials(&self.all())?;
        for (name, path) in self.candidate_files() {
            let stale = name.starts_with('.') && name.ends_with(".partial");
            if stale && std::fs::remove_file(&path).is_ok() {
                removed += 1;
            }
        }
        Ok(removed)
    }

    /// Names and paths of the files in the candidates folder (none if it does not exist).
    pub fn candidate_files(&self) -> Vec<(String, PathBuf)> {
        let Ok(entries) = std::fs::read_dir(&self.candidates) else {
            return Vec::new();
        };
        entries
            .flatten()
            .map(|e| (e.file_name().to_string_lossy().into_owned(), e.path()))
            .collect()
    }

    /// Before a run from scratch at an `out` that does not exist: the buffer, demonstrations
    /// and best agent of an earlier run that never wrote its checkpoint belong to no set.
    pub fn remove_orphans(&self) -> Result<()> {
        for p in [&self.buffer, &self.demos, &self.best, &self.best_json] {
            durable::remove_if_present(p)?;
            durable::remove_if_present(&prev(p))?;
        }
        match std::fs::remove_dir_all(&self.candidates) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::Write {
                path: self.candidates.clone(),
                source: e,
            }),
            _ => Ok(()),
        }
    }
}

/// What the set on disk holds, so a save skips rewriting demonstrations that did not change.
#[derive(Debug, Clone, Default)]
pub struct SetState {
    demos_on_disk: Option<Companion>,
}

/// One file to stage: target, bytes, and whether the current set already holds these bytes.
struct Part<'a> {
    target: &'a Path,
    bytes: Vec<u8>,
    unchanged: bool,
}

impl RunFiles {
    /// Write `agent`, `buffer` and `demos` (none if empty) as the run's checkpoint set at
    /// `info.env_steps`; `log_bytes` is the log's synced length. See the module doc for the
    /// order; an error leaves the previous set whole.
    pub fn save_set(
        &self,
        agent: &SacAgent<Backend>,
        info: &CheckpointInfo,
        buffer: &ReplayBuffer,
        demos: &ReplayBuffer,
        log_bytes: Option<u64>,
        state: &mut SetState,
    ) -> Result<()> {
        let buffer_bytes = buffer.to_bytes();
        let buffer_digest = Companion::of(&buffer_bytes, buffer.len());
        let demos_bytes = (!demos.is_empty()).then(|| demos.to_bytes());
        let demos_digest = demos_bytes.as_ref().map(|b| Companion::of(b, demos.len()));
        let companions = Companions {
            buffer: Some(buffer_digest),
            demos: demos_digest.clone(),
            log_bytes,
        };
        let (mpk, _meta) =
            agent
                .encode(info, Some(companions))
                .map_err(|message| Error::Checkpoint {
                    path: self.out.clone(),
                    message,
                })?;
        let mut parts = vec![Part {
            target: &self.buffer,
            bytes: buffer_bytes,
            unchanged: false,
        }];
        if let Some(bytes) = demos_bytes {
            parts.push(Part {
                target: &self.demos,
                unchanged: state.demos_on_disk == demos_digest,
                bytes,
            });
        }
        self.write_set(&parts, &mpk)?;
        state.demos_on_disk = demos_digest;
        Ok(())
    }

    fn write_set(&self, parts: &[Part<'_>], mpk: &[u8]) -> Result<()> {
        let mut staged: Vec<(PathBuf, &Path)> = Vec::new();
        let result = (|| {
            for p in parts.iter().filter(|p| !p.unchanged) {
                staged.push((durable::stage(p.target, &p.bytes)?, p.target));
            }
            let staged_mpk = durable::stage(&self.out, mpk)?;
            staged.push((staged_mpk.clone(), &self.out));
            let dir = durable::folder_of(&self.out);
            for (tmp, target) in &staged[..staged.len() - 1] {
                // The file the current checkpoint names stays reachable until it is replaced.
                if target.exists() {
                    rename(target, &prev(target))?;
                }
                rename(tmp, target)?;
            }
            durable::sync_folder(&dir)?;
            durable::commit(&staged_mpk, &self.out)
        })();
        if result.is_err() {
            for (tmp, _) in &staged {
                let _ = std::fs::remove_file(tmp);
            }
            return result;
        }
        for p in parts {
            let _ = std::fs::remove_file(prev(p.target));
        }
        Ok(())
    }
}

fn rename(from: &Path, to: &Path) -> Result<()> {
    std::fs::rename(from, to).map_err(|source| Error::Write {
        path: to.to_path_buf(),
        source,
    })
}

/// The replay memory of a resumed run, as its checkpoint names it.
pub struct Restored {
    pub buffer: ReplayBuffer,
    pub demos: Option<ReplayBuffer>,
    pub state: SetState,
}

impl RunFiles {
    /// The buffer and demonstrations that belong to the checkpoint `meta` (verified by
    /// digest, a `.prev` rolled back into place when the set was cut between its renames), and
    /// the log cut back to the checkpoint's step. Any missing or foreign part is an error.
    pub fn restore(&self, meta: &CheckpointMeta, sizes: (usize, usize)) -> Result<Restored> {
        let step = meta.env_steps;
        let Some(c) = &meta.companions else {
            return self.restore_unverified(step, sizes);
        };
        let buffer = match &c.buffer {
            Some(d) => self.restore_part(&self.buffer, d, step, "replay buffer", sizes)?,
            None => return Err(self.missing(&self.buffer, step, "replay buffer")),
        };
        let demos = match &c.demos {
            Some(d) => Some(self.restore_part(&self.demos, d, step, "demonstrations", sizes)?),
            None => None,
        };
        match c.log_bytes {
            Some(n) => self.cut_log(n, step)?,
            None => self.require_log(step)?,
        }
        Ok(Restored {
            buffer,
            demos,
            state: SetState {
                demos_on_disk: c.demos.clone(),
            },
        })
    }

    /// A version-1 checkpoint records no digests: the files are taken as they are, but a
    /// missing buffer or log is still refused.
    fn restore_unverified(&self, step: u64, sizes: (usize, usize)) -> Result<Restored> {
        if !self.buffer.is_file() {
            return Err(self.missing(&self.buffer, step, "replay buffer"));
        }
        self.require_log(step)?;
        let buffer = decode_buffer(&self.buffer, &durable::read_regular(&self.buffer)?, sizes)?;
        let demos = match self.demos.is_file() {
            true => Some(decode_buffer(
                &self.demos,
                &durable::read_regular(&self.demos)?,
                sizes,
            )?),
            false => None,
        };
        Ok(Restored {
            buffer,
            demos,
            state: SetState::default(),
        })
    }

    fn missing(&self, path: &Path, step: u64, what: &str) -> Error {
        Error::Invalid(format!(
            "cannot resume: {} is missing (the checkpoint {} at step {step} needs its {what}); start a new run from its weights with --init instead",
            path.display(),
            self.out.display()
        ))
    }

    fn restore_part(
        &self,
        path: &Path,
        digest: &Companion,
        step: u64,
        what: &str,
        sizes: (usize, usize),
    ) -> Result<ReplayBuffer> {
        let read = |p: &Path| p.is_file().then(|| durable::read_regular(p)).transpose();
        let (current, previous) = (read(path)?, read(&prev(path))?);
        let bytes = if current.as_deref().is_some_and(|b| digest.matches(b)) {
            let _ = std::fs::remove_file(prev(path));
            current
        } else if previous.as_deref().is_some_and(|b| digest.matches(b)) {
            // Killed between the renames of a save: the checkpoint still names this one.
            rename(&prev(path), path)?;
            durable::sync_folder(&durable::folder_of(path))?;
            previous
        } else if current.is_none() && previous.is_none() {
            return Err(self.missing(path, step, what));
        } else {
            return Err(Error::Invalid(format!(
                "cannot resume: {} does not match the checkpoint {} at step {step} ({} transitions, SHA-256 {}…); it was changed or replaced",
                path.display(),
                self.out.display(),
                digest.transitions,
                &digest.sha256[..12]
            )));
        };
        let buffer = decode_buffer(path, bytes.as_deref().unwrap_or_default(), sizes)?;
        if buffer.len() != digest.transitions {
            return Err(Error::Invalid(format!(
                "{}: holds {} transitions, its checkpoint says {}",
                path.display(),
                buffer.len(),
                digest.transitions
            )));
        }
        Ok(buffer)
    }

    fn require_log(&self, step: u64) -> Result<()> {
        if self.log.is_file() {
            Ok(())
        } else {
            Err(Error::Invalid(format!(
                "cannot resume: the log {} is missing (the checkpoint {} at step {step} continues it)",
                self.log.display(),
                self.out.display()
            )))
        }
    }

    /// Cut the log back to `bytes` (rows logged after the checkpoint describe steps that the
    /// resumed run takes again); a log shorter than that lost rows and is refused.
    fn cut_log(&self, bytes: u64, step: u64) -> Result<()> {
        self.require_log(step)?;
        let len = std::fs::metadata(&self.log)
            .map_err(|source| Error::Io {
                path: self.log.clone(),
                source,
            })?
            .len();
        if len < bytes {
            return Err(Error::Invalid(format!(
                "cannot resume: the log {} has {len} bytes, fewer than the {bytes} it had at the checkpoint's step {step}",
                self.log.display()
            )));
        }
        if len > bytes {
            let file = std::fs::OpenOptions::new().write(true).open(&self.log);
            file.and_then(|f| f.set_len(bytes).and_then(|_| f.sync_all()))
                .map_err(|source| Error::Write {
                    path: self.log.clone(),
                    source,
                })?;
            eprintln!(
                "resume: {}: dropped {} bytes logged after step {step}, the checkpoint's",
                self.log.display(),
                len - bytes
            );
        }
        Ok(())
    }
}

/// A replay buffer file of the run, for an environment of `sizes` (observation, action).
pub fn decode_buffer(path: &Path, bytes: &[u8], sizes: (usize, usize)) -> Result<ReplayBuffer> {
    let buffer = ReplayBuffer::from_bytes(bytes)
        .map_err(|e| Error::Invalid(format!("{}: {e}", path.display())))?;
    if buffer.sizes() != sizes {
        return Err(Error::Invalid(format!(
            "{}: replay buffer holds sizes {:?}, the environment has {sizes:?}",
            path.display(),
            buffer.sizes()
        )));
    }
    Ok(buffer)
}
