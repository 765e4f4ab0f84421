//! One `ballast study` at a time in an output directory: a second one on a directory that a
//! running study holds would start the same runs in the same folders. The holder keeps an
//! exclusive OS lock (`flock` on Unix, through `fs4`, as `std::fs::File::try_lock` is newer
//! than the workspace's rust-version) on
//! `DIR/study.lock`; the OS releases it when the process exits in any way, killed included, so
//! no stale lock is ever left behind (the file itself stays, empty). The runs' child processes
//! do not inherit it (Rust opens files close-on-exec).

use super::{StudyError, io_error};
use fs4::FileExt;
use fs4::TryLockError;
use std::fs::File;
use std::path::Path;

/// File name of the lock in the study's output directory.
pub const LOCK_FILE: &str = "study.lock";

/// The lock of a study's output directory, held while it lives.
#[derive(Debug)]
pub struct StudyLock {
    _file: File,
}

/// Takes the lock of the existing directory `dir`, or refuses (bad input, exit 2) when
/// another process holds it.
pub fn hold(dir: &Path) -> Result<StudyLock, StudyError> {
    let path = dir.join(LOCK_FILE);
    let file = File::options()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|e| io_error(&path, e))?;
    // The trait's method by name: std's inherent `File::try_lock` would shadow it.
    match FileExt::try_lock(&file) {
        Ok(()) => Ok(StudyLock { _file: file }),
        Err(TryLockError::WouldBlock) => Err(StudyError::Input(format!(
            "{}: another `ballast study` is running in this directory (it holds {LOCK_FILE}); \
             wait for it to finish, stop it, or use another --out",
            dir.display()
        ))),
        Err(TryLockError::Error(e)) => Err(io_error(&path, e)),
    }
}
