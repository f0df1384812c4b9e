//! Files that survive a crash: atomic replacement (a temporary file in the target's folder,
//! fsync, rename, fsync of the folder), SHA-256 content digests, and the exclusive lock a
//! training run holds on its `--out` for its whole life.
//!
//! Used by `sac/checkpoint.rs` (one checkpoint file) and `study/run_files.rs` (the set of files
//! of one run). Temporary files are named `.<target name>.<pid>.partial`, so the owner of a
//! target can find and remove those a killed process left behind.

use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use crate::error::{Error, Result};

fn write_err(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Write {
        path: path.to_path_buf(),
        source,
    }
}

fn read_err(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The folder a file lives in (`.` for a bare name).
pub fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

fn file_name(path: &Path) -> Result<String> {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| Error::Invalid(format!("{} is not a file path", path.display())))
}

/// Prefix of every temporary file written for `target` (any process).
fn partial_prefix(target: &Path) -> Result<String> {
    Ok(format!(".{}.", file_name(target)?))
}

/// Write `bytes` to a fresh temporary file beside `target` and fsync it; the caller renames
/// it with [`commit`]. On failure the temporary file is removed and the error names `target`.
pub fn stage(target: &Path, bytes: &[u8]) -> Result<PathBuf> {
    let dir = folder_of(target);
    std::fs::create_dir_all(&dir).map_err(write_err(&dir))?;
    let tmp = dir.join(format!(
        "{}{}.partial",
        partial_prefix(target)?,
        std::process::id()
    ));
    let written = File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_all()
    });
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(write_err(target)(e));
    }
    Ok(tmp)
}

/// Rename a staged file over `target` and make the rename durable (fsync of the folder).
pub fn commit(staged: &Path, target: &Path) -> Result<()> {
    if let Err(e) = std::fs::rename(staged, target) {
        let _ = std::fs::remove_file(staged);
        return Err(write_err(target)(e));
    }
    sync_folder(&folder_of(target))
}

/// Replace `target` by `bytes` atomically: readers see the old file or the new one, never a
/// mix, even if the process dies or the machine loses power half-way.
pub fn write_atomic(target: &Path, bytes: &[u8]) -> Result<()> {
    let staged = stage(target, bytes)?;
    commit(&staged, target)
}

/// Remove the file at `path`; one that is already gone is no error.
pub fn remove_if_present(path: &Path) -> Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(write_err(path)(e)),
        _ => Ok(()),
    }
}

/// fsync a folder, so renames and removals inside it reach the disk in order.
pub fn sync_folder(dir: &Path) -> Result<()> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(write_err(dir))
}

/// Temporary files of `targets` left by processes that died while writing them. Only the
/// holder of the run's lock may call this: nobody else writes these targets.
pub fn remove_stale_partials(targets: &[&Path]) -> Result<usize> {
    let mut removed = 0;
    for target in targets {
        let dir = folder_of(target);
        let prefix = partial_prefix(target)?;
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            // `.partial.mpk`: the name checkpoints had while the file recorder wrote them.
            let stale = name.starts_with(&prefix)
                && (name.ends_with(".partial") || name.ends_with(".partial.mpk"));
            if stale && std::fs::remove_file(entry.path()).is_ok() {
                removed += 1;
            }
        }
    }
    Ok(removed)
}

/// Lowercase hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// SHA-256 of `bytes`.
pub fn sha256(bytes: &[u8]) -> [u8; 32] {
    Sha256::digest(bytes).into()
}

/// Read a whole regular file; a folder, FIFO or device is refused before it is opened (a FIFO
/// would block forever, a folder gives a confusing OS error).
pub fn read_regular(path: &Path) -> Result<Vec<u8>> {
    let meta = std::fs::metadata(path).map_err(read_err(path))?;
    if !meta.is_file() {
        return Err(Error::NotAFile {
            path: path.to_path_buf(),
            kind: kind_of(&meta),
        });
    }
    let mut bytes = Vec::new();
    File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(read_err(path))?;
    Ok(bytes)
}

/// "a folder", "a FIFO", … for messages.
pub fn kind_of(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    if t.is_dir() {
        "a folder"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else if t.is_block_device() || t.is_char_device() {
        "a device"
    } else if t.is_symlink() {
        "a symbolic link"
    } else {
        "a regular file"
    }
}

/// An exclusive lock (flock semantics, through `std::fs::File::try_lock`) on a lock file,
/// held until drop. The holder's pid is written into the file, so a second process can say
/// who holds it. On drop the file is removed, then unlocked.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
    file: File,
}

impl RunLock {
    /// Take the lock at `path` (created if absent) or fail at once with [`Error::Locked`]
    /// naming `what` (the resource the lock guards) and the holder's pid.
    pub fn acquire(path: &Path, what: &Path) -> Result<Self> {
        // A holder removes the file before unlocking: a lock won on a removed file guards
        // nothing, so retry on the path's current file (a bounded number of times).
        for _ in 0..16 {
            let file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(path)
                .map_err(write_err(path))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    return Err(Error::Locked {
                        path: what.to_path_buf(),
                        holder: holder_of(path),
                    });
                }
                Err(std::fs::TryLockError::Error(e)) => return Err(write_err(path)(e)),
            }
            if same_file(&file, path) {
                let mut lock = Self {
                    path: path.to_path_buf(),
                    file,
                };
                lock.write_pid()?;
                return Ok(lock);
            }
        }
        Err(Error::Locked {
            path: what.to_path_buf(),
            holder: "its lock file keeps changing".into(),
        })
    }

    /// Who holds the lock at `path` now (`None` when there is no lock file, or only a stale
    /// one a killed process left). Only reads: a folder without write access is fine.
    pub fn holder(path: &Path) -> Option<String> {
        let file = File::open(path).ok()?;
        match file.try_lock() {
            Err(std::fs::TryLockError::WouldBlock) => Some(holder_of(path)),
            _ => None,
        }
    }

    fn write_pid(&mut self) -> Result<()> {
        self.file
            .set_len(0)
            .and_then(|_| writeln!(self.file, "{}", std::process::id()))
            .and_then(|_| self.file.sync_all())
            .map_err(write_err(&self.path))
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

fn holder_of(path: &Path) -> String {
    match std::fs::read_to_string(path) {
        Ok(text) if !text.trim().is_empty() => format!("pid {}", text.trim()),
        _ => "pid not yet written".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("pegrl-durable-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn second_lock_names_the_holder_and_the_lock_is_free_after_drop() {
        let d = dir("lock");
        let (lock_path, out) = (d.join("run.lock"), d.join("run.mpk"));
        let first = RunLock::acquire(&lock_path, &out).unwrap();
        let err = RunLock::acquire(&lock_path, &out).unwrap_err();
        let text = err.to_string();
        assert!(matches!(err, Error::Locked { .. }), "{text}");
        assert!(
            text.contains(&format!("pid {}", std::process::id())),
            "{text}"
        );
        assert!(text.contains("run.mpk"), "{text}");
        assert_eq!(
            RunLock::holder(&lock_path),
            Some(format!("pid {}", std::process::id()))
        );
        drop(first);
        assert!(!lock_path.exists());
        assert_eq!(RunLock::holder(&lock_path), None);
        // A stale lock file (its holder was killed) is held by no one.
        std::fs::write(&lock_path, "999999\n").unwrap();
        assert_eq!(RunLock::holder(&lock_path), None);
        RunLock::acquire(&lock_path, &out).unwrap();
    }

    #[test]
    fn staged_files_are_stale_until_committed() {
        let d = dir("stage");
        let target = d.join("a.buffer");
        write_atomic(&target, b"old").unwrap();
        let staged = stage(&target, b"new").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"old");
        assert_eq!(remove_stale_partials(&[&target]).unwrap(), 1);
        assert!(!staged.exists());
        let staged = stage(&target, b"new").unwrap();
        commit(&staged, &target).unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"new");
        assert_eq!(remove_stale_partials(&[&target]).unwrap(), 0);
    }

    #[test]
    fn a_folder_is_not_read_as_a_file() {
        let d = dir("regular");
        let err = read_regular(&d).unwrap_err().to_string();
        assert!(err.ends_with("is a folder, not a regular file"), "{err}");
    }
}
