//! Atomic file output.
//!
//! Every output of the `ballast` program (CSV, JSON, PNG, GIF, VTK) goes through this module so
//! that a failed or killed run never leaves a half-written file under the final name: the bytes
//! are written to a temporary file in the *same directory* (so the final `rename` does not cross
//! a file-system boundary), flushed and `fsync`ed, and only then renamed over the target. POSIX
//! `rename(2)` replaces the target atomically, so a reader sees either the old complete file, or
//! no file, or the new complete file.
//!
//! A run killed while writing leaves at most a hidden temporary file named
//! `.<file name>.tmp.<pid>.<n>` next to the target; it never leaves a partial target.

use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Distinguishes temporary files of concurrent writers inside one process.
static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// The prefix every temporary file name starts with, followed by the target's file name.
pub const TEMP_PREFIX: &str = ".";
/// The marker between the target's file name and the process id in a temporary file name.
pub const TEMP_MARKER: &str = ".tmp.";

/// Writes `bytes` to `path` atomically: the target is either left untouched (on error) or
/// replaced by the complete new content.
///
/// The parent directory must exist. Errors are the underlying I/O errors (their kind kept, so a
/// full disk is still [`io::ErrorKind::StorageFull`]) with the target's path added to their
/// message; the temporary file's name is never shown ([`without_path_prefix`] drops the path
/// again for a caller that adds it itself).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_atomic_with(path, |writer| writer.write_all(bytes))
}

/// Streams output into `path` atomically through a [`BufWriter`].
///
/// `write` receives a buffered writer on a temporary file next to `path`. If it returns an
/// error (of any type convertible from [`io::Error`]), or if flushing, syncing or renaming
/// fails, the temporary file is removed and the target is left as it was. This is the helper to
/// use for large outputs (VTK, CSV) that should not be built in memory first; for outputs that
/// are built in memory (PNG, GIF), build a `Vec<u8>` and call [`write_atomic`].
pub fn write_atomic_with<F, E>(path: &Path, write: F) -> Result<(), E>
where
    F: FnOnce(&mut BufWriter<File>) -> Result<(), E>,
    E: From<io::Error>,
{
    let (temp_path, file) = create_temp_next_to(path)?;
    // From here on every failure must remove the temporary file.
    let outcome = write_and_commit(file, &temp_path, path, write);
    if outcome.is_err() {
        // Best effort: the error that matters is the one already in `outcome`.
        let _ = fs::remove_file(&temp_path);
    }
    outcome
}

/// Builds the output in memory with `build`, then writes it with [`write_atomic`].
///
/// Convenient when the producer only knows how to write into a `Vec<u8>` (image encoders,
/// `serde_json::to_writer`) and the output is small.
pub fn write_atomic_from_vec<F, E>(path: &Path, build: F) -> Result<(), E>
where
    F: FnOnce(&mut Vec<u8>) -> Result<(), E>,
    E: From<io::Error>,
{
    let mut buffer = Vec::new();
    build(&mut buffer)?;
    write_atomic(path, &buffer)?;
    Ok(())
}

/// Returns true if `file_name` looks like a temporary file left by this module for a target
/// named `target_name` (used by tests and by clean-up code).
pub fn is_temp_file_for(file_name: &str, target_name: &str) -> bool {
    file_name
        .strip_prefix(TEMP_PREFIX)
        .and_then(|rest| rest.strip_prefix(target_name))
        .is_some_and(|rest| rest.starts_with(TEMP_MARKER))
}

fn write_and_commit<F, E>(file: File, temp_path: &Path, path: &Path, write: F) -> Result<(), E>
where
    F: FnOnce(&mut BufWriter<File>) -> Result<(), E>,
    E: From<io::Error>,
{
    let mut writer = BufWriter::new(file);
    write(&mut writer)?;
    let file = writer
        .into_inner()
        .map_err(|error| with_path(error.into_error(), path))?;
    // fsync before rename: otherwise a crash after the rename can expose a renamed but empty
    // file on file systems that reorder metadata and data writes.
    file.sync_all().map_err(|error| with_path(error, path))?;
    drop(file);
    fs::rename(temp_path, path).map_err(|error| with_path(error, path))?;
    sync_directory(path);
    Ok(())
}

/// Creates a fresh temporary file in the directory of `path`.
fn create_temp_next_to(path: &Path) -> io::Result<(PathBuf, File)> {
    let file_name = path.file_name().ok_or_else(|| {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("output path {} has no file name", path.display()),
        )
    })?;
    let directory = parent_directory(path);
    let process_id = std::process::id();
    // A stale temporary file from a killed run may hold the same name (same pid after a pid
    // wrap-around); `create_new` refuses it and we move on to the next counter value.
    for _ in 0..64 {
        let serial = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut temp_name = std::ffi::OsString::from(TEMP_PREFIX);
        temp_name.push(file_name);
        temp_name.push(format!("{TEMP_MARKER}{process_id}.{serial}"));
        let temp_path = directory.join(temp_name);
        match OpenOptions::new().write(true).create_new(true).open(&temp_path) {
            Ok(file) => return Ok((temp_path, file)),
            Err(error) if error.kind() == io::ErrorKind::AlreadyExists => continue,
            // The target's name: the temporary one means nothing to the user.
            Err(error) => return Err(with_path(error, path)),
        }
    }
    Err(io::Error::new(
        io::ErrorKind::AlreadyExists,
        format!("could not create a temporary file next to {}", path.display()),
    ))
}

fn parent_directory(path: &Path) -> &Path {
    match path.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    }
}

/// Makes the rename durable. Failure is ignored: the data is already complete and visible, and
/// some platforms cannot open or sync a directory.
fn sync_directory(path: &Path) {
    if let Ok(directory) = File::open(parent_directory(path)) {
        let _ = directory.sync_all();
    }
}

fn with_path(error: io::Error, path: &Path) -> io::Error {
    io::Error::new(error.kind(), format!("{}: {error}", path.display()))
}

/// `message` without a leading `path: `, for a caller that names `path` itself (so that an
/// error of [`write_atomic`] does not name its file twice).
pub fn without_path_prefix(message: &str, path: &Path) -> String {
    let prefix = format!("{}: ", path.display());
    message.strip_prefix(&prefix).unwrap_or(message).to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names_in(directory: &Path) -> Vec<String> {
        let mut names: Vec<String> = fs::read_dir(directory)
            .expect("read test directory")
            .map(|entry| {
                entry
                    .expect("directory entry")
                    .file_name()
                    .to_string_lossy()
                    .into_owned()
            })
            .collect();
        names.sort();
        names
    }

    fn scratch_dir(name: &str) -> PathBuf {
        let directory = std::env::temp_dir().join(format!(
            "ballast-atomic-{name}-{}-{}",
            std::process::id(),
            TEMP_COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        fs::create_dir_all(&directory).expect("create scratch dir");
        directory
    }

    #[test]
    fn success_writes_complete_file_and_no_temp_remains() {
        let directory = scratch_dir("ok");
        let target = directory.join("out.txt");
        write_atomic(&target, b"hello ballast").expect("write");
        assert_eq!(fs::read(&target).expect("read"), b"hello ballast");
        assert_eq!(names_in(&directory), vec!["out.txt".to_string()]);
        fs::remove_dir_all(&directory).ok();
    }

    #[test]
    fn failing_closure_leaves_old_content_and_no_temp() {
        let directory = scratch_dir("fail");
        let target = directory.join("data.csv");
        write_atomic(&target, b"old,complete\n").expect("first write");
        let result: io::Result<()> = write_atomic_with(&target, |writer| {
            writer.write_all(b"new,partial")?;
            Err(io::Error::other("simulated failure mid-write"))
        });
        assert!(result.is_err());
        assert_eq!(fs::read(&target).expect("read"), b"old,complete\n");
        assert_eq!(names_in(&directory), vec!["data.csv".to_string()]);
        fs::remove_dir_all(&directory).ok();
    }

    #[test]
    fn failing_closure_on_absent_target_leaves_nothing() {
        let directory = scratch_dir("absent");
        let target = directory.join("never.json");
        let result: io::Result<()> = write_atomic_from_vec(&target, |buffer| {
            buffer.extend_from_slice(b"{\"partial\":");
            Err(io::Error::other("encoder failed"))
        });
        assert!(result.is_err());
        assert!(names_in(&directory).is_empty());
        fs::remove_dir_all(&directory).ok();
    }

    #[test]
    fn missing_directory_is_an_error_not_a_panic() {
        let target = std::env::temp_dir()
            .join("ballast-atomic-no-such-dir-7f3a")
            .join("x.txt");
        let error = write_atomic(&target, b"x").expect_err("must fail");
        assert_eq!(error.kind(), io::ErrorKind::NotFound);
    }

    #[test]
    fn an_error_names_the_target_not_the_temporary_file() {
        let directory = scratch_dir("error-name");
        let target = directory.join("data.csv");
        let result: io::Result<()> = write_atomic_with(&target, |writer| {
            writer.write_all(b"x")?;
            // A writer error surfacing at the flush, as a full disk does.
            Err(io::Error::new(
                io::ErrorKind::StorageFull,
                "no space left on device",
            ))
        });
        let error = result.expect_err("must fail");
        assert_eq!(error.kind(), io::ErrorKind::StorageFull);
        let blocked = directory.join("blocked").join("x.txt");
        fs::write(directory.join("blocked"), b"a file, not a directory").expect("write");
        let error = write_atomic(&blocked, b"x").expect_err("a file as the parent");
        let message = error.to_string();
        assert!(
            message.starts_with(&format!("{}: ", blocked.display())),
            "{message}"
        );
        assert!(!message.contains(TEMP_MARKER), "{message}");
        assert!(!without_path_prefix(&message, &blocked).contains(&*blocked.to_string_lossy()));
        fs::remove_dir_all(&directory).ok();
    }

    #[test]
    fn temp_name_recognised() {
        assert!(is_temp_file_for(".frame.png.tmp.12.3", "frame.png"));
        assert!(!is_temp_file_for("frame.png", "frame.png"));
        assert!(!is_temp_file_for(".frame.png", "frame.png"));
    }
}
