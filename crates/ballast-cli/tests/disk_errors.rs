//! A full disk or an output folder that becomes unwritable (issue 12, "Runs that survive being
//! stopped"): the run stops with exit code 1 and one line naming the file, and the last
//! checkpoint stays intact (it resumes, copied to a writable folder, to bitwise the outputs of
//! the uninterrupted run).
//!
//! The full disk and the read-only folder are real: a small tmpfs mounted by the test, filled
//! or remounted read-only after the run's first checkpoint. Mounting needs root (the tests run
//! as root here and in CI); where `mount` is refused those two tests print why and return. The
//! folder replaced by a file runs anywhere.

mod common;

use common::{assert_same_outputs, binary, run_args, succeeds};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// A tmpfs of `size` mounted on `at`, unmounted when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    /// `None` (with the reason printed) where mounting is not allowed.
    fn mount(at: &Path, size: &str) -> Option<Tmpfs> {
        std::fs::create_dir_all(at).unwrap();
        let output = Command::new("mount")
            .args([
                "-t",
                "tmpfs",
                "-o",
                &format!("size={size}"),
                "tmpfs",
                at.to_str().unwrap(),
            ])
            .output();
        match output {
            Ok(o) if o.status.success() => Some(Tmpfs(at.to_path_buf())),
            Ok(o) => {
                eprintln!(
                    "cannot mount a tmpfs here ({}); test not run",
                    String::from_utf8_lossy(&o.stderr).trim()
                );
                None
            }
            Err(e) => {
                eprintln!("no mount command ({e}); test not run");
                None
            }
        }
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

/// Starts the run into `out` with checkpoints every 0.05 s and returns once its first
/// checkpoint exists. Fails if the run ends first.
fn start_until_first_checkpoint(out: &Path) -> Child {
    let mut child = Command::new(binary())
        .args(run_args(out, Some("0.05")))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    while !out.join("checkpoint.bin").exists() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the run ended ({status}) before its first checkpoint");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    child
}

/// The stopped run's exit code and line: 1, one `error:` line naming a file of `out` and what
/// the system said, and saying whether the checkpoint is intact.
fn assert_stopped_on_a_write(child: Child, out: &Path, reason: &str, checkpoint_said: &str) {
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "exit code; stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    // The scene's own notes and warnings aside.
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| !l.starts_with("note: ") && !l.starts_with("warning: "))
        .collect();
    assert_eq!(lines.len(), 1, "one line: {stderr}");
    let line = lines[0];
    assert!(line.starts_with("error: "), "{line}");
    assert!(
        line.contains(&format!("{}/", out.display())),
        "the line names a file of the folder: {line}"
    );
    assert!(line.contains(reason), "the line says why ({reason}): {line}");
    assert!(
        line.contains(checkpoint_said),
        "the line says {checkpoint_said:?}: {line}"
    );
    assert!(!line.contains(".tmp."), "the line names a temporary file: {line}");
}

/// The files of `from` copied into a new folder `to`, where `ballast resume` must give the
/// reference's outputs bitwise.
fn assert_resumes_bitwise(from: &Path, to: &Path, reference: &Path) {
    std::fs::create_dir(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let name = entry.file_name();
        if entry.file_type().unwrap().is_file() && name != "filler" {
            std::fs::copy(entry.path(), to.join(&name)).unwrap();
        }
    }
    succeeds(&["resume", to.to_str().unwrap(), "--quiet"]);
    assert_same_outputs(reference, to, "resumed after the failed write");
}

fn reference(temp: &Path) -> PathBuf {
    let reference = temp.join("reference");
    succeeds(&run_args(&reference, None));
    reference
}

/// Fills the file system of `dir` with one file until it is full.
fn fill_up(dir: &Path) {
    use std::io::Write;
    let mut filler = std::fs::File::create(dir.join("filler")).unwrap();
    let block = vec![0u8; 64 * 1024];
    loop {
        if let Err(e) = filler.write_all(&block) {
            assert_eq!(e.kind(), std::io::ErrorKind::StorageFull, "{e}");
            break;
        }
    }
    // The last partial block may sit in no buffer: write byte by byte to the last page.
    while filler.write_all(&[0]).is_ok() {}
}

#[test]
fn a_full_disk_stops_the_run_in_one_line_and_keeps_the_checkpoint() {
    let temp = tempfile::tempdir().unwrap();
    let Some(disk) = Tmpfs::mount(&temp.path().join("disk"), "16m") else {
        return;
    };
    let reference = reference(temp.path());
    let out = disk.0.join("run");
    let child = start_until_first_checkpoint(&out);
    fill_up(&disk.0);
    assert_stopped_on_a_write(child, &out, "No space left on device", "is intact");
    assert_resumes_bitwise(&out, &temp.path().join("resumed"), &reference);
}

#[test]
fn an_output_folder_remounted_read_only_stops_the_run_and_keeps_the_checkpoint() {
    let temp = tempfile::tempdir().unwrap();
    let Some(disk) = Tmpfs::mount(&temp.path().join("disk"), "16m") else {
        return;
    };
    let reference = reference(temp.path());
    let out = disk.0.join("run");
    let mut child = start_until_first_checkpoint(&out);
    // A remount fails (busy) while a file is open for writing: try again until it takes.
    let mut remounted = false;
    for _ in 0..1000 {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before the remount"
        );
        let status = Command::new("mount")
            .args(["-o", "remount,ro", disk.0.to_str().unwrap()])
            .stderr(Stdio::null())
            .status()
            .unwrap();
        if status.success() {
            remounted = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(remounted, "the tmpfs could not be remounted read-only");
    assert_stopped_on_a_write(child, &out, "Read-only file system", "is intact");
    assert_resumes_bitwise(&out, &temp.path().join("resumed"), &reference);
}

/// The output folder moved away and a file put in its place: every write fails (not a
/// directory); the checkpoint, in the moved folder, resumes.
#[test]
fn an_output_folder_replaced_by_a_file_stops_the_run_in_one_line() {
    let temp = tempfile::tempdir().unwrap();
    let reference = reference(temp.path());
    let out = temp.path().join("run");
    let child = start_until_first_checkpoint(&out);
    let moved = temp.path().join("moved");
    // The run is paused across the swap, so that it never sees the moment between the rename
    // and the file (where a write fails with "No such file or directory" and no checkpoint is
    // found: a race this test lost once on a loaded machine).
    signal(&child, "STOP");
    std::fs::rename(&out, &moved).unwrap();
    std::fs::write(&out, b"not a folder").unwrap();
    signal(&child, "CONT");
    assert_stopped_on_a_write(child, &out, "Not a directory", "no checkpoint could be read");
    assert_resumes_bitwise(&moved, &temp.path().join("resumed"), &reference);
}

/// Sends `SIG<name>` to the child (the shell's builtin `kill`, which every machine has).
fn signal(child: &Child, name: &str) {
    let status = Command::new("sh")
        .arg("-c")
        .arg(format!("kill -{name} {}", child.id()))
        .status()
        .expect("sh runs");
    assert!(status.success(), "kill -{name} {}", child.id());
}
