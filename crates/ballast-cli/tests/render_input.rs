//! `ballast render DIR` on damaged or cut-short saved files: exit code 2, one line on stderr
//! naming the file, the row and the field, and nothing written into the directory.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn ballast(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ballast"))
        .args(args)
        .output()
        .expect("run ballast")
}

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples")
}

/// Every file below `dir`, relative, sorted.
fn listing(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(d) = pending.pop() {
        for entry in std::fs::read_dir(&d).expect("read dir") {
            let path = entry.expect("entry").path();
            out.push(path.strip_prefix(dir).expect("below").to_path_buf());
            if path.is_dir() {
                pending.push(path);
            }
        }
    }
    out.sort();
    out
}

/// A run of the incline example (one block on a slope: quick), whose saved files the cases
/// damage one at a time.
fn incline_output(root: &Path) -> PathBuf {
    let out = root.join("incline");
    let scene = examples().join("incline.toml");
    let output = ballast(&[
        "run".as_ref(),
        scene.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
        "--duration".as_ref(),
        "0.05".as_ref(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    out
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for entry in std::fs::read_dir(from).expect("read dir") {
        let path = entry.expect("entry").path();
        let target = to.join(path.file_name().expect("name"));
        if path.is_dir() {
            copy_dir(&path, &target);
        } else {
            std::fs::copy(&path, &target).expect("copy");
        }
    }
}

/// Replaces the `field`-th comma-separated value of line `line` (from 1) of `path`.
fn damage_field(path: &Path, line: usize, field: usize, value: &str) {
    let text = std::fs::read_to_string(path).expect("read");
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let mut fields: Vec<&str> = lines[line - 1].split(',').collect();
    fields[field] = value;
    lines[line - 1] = fields.join(",");
    std::fs::write(path, lines.join("\n") + "\n").expect("write");
}

/// Cuts `path` after the third field of its last line (as a killed writer without atomic
/// writes would leave it).
fn cut_last_row(path: &Path) {
    let text = std::fs::read_to_string(path).expect("read");
    let last = text.trim_end().rfind('\n').expect("two lines") + 1;
    let third = text[last..].match_indices(',').nth(2).expect("three fields").0;
    std::fs::write(path, &text[..last + third]).expect("write");
}

#[test]
fn render_of_a_damaged_file_exits_2_naming_file_row_and_field_and_writes_nothing() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let good = incline_output(tmp.path());
    // The undamaged output renders (the force-chain picture of the final state).
    let fine = tmp.path().join("fine");
    copy_dir(&good, &fine);
    let output = ballast(&["render".as_ref(), fine.as_os_str()]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(fine.join("force_chains.png").exists());

    type Damage = Box<dyn Fn(&Path)>;
    let cases: Vec<(&str, Damage, &[&str])> = vec![
        (
            "a word for a number",
            Box::new(|d: &Path| damage_field(&d.join("final_state.csv"), 4, 2, "abc")),
            &["final_state.csv", "row 2 (line 4)", "field `y`", "not a number"],
        ),
        (
            "a state cut in the middle of a row",
            Box::new(|d: &Path| cut_last_row(&d.join("final_state.csv"))),
            &["final_state.csv", "row 2 (line 4)", "field `angle`", "cut short"],
        ),
        (
            "a shape with a broken vertex",
            Box::new(|d: &Path| damage_field(&d.join("shapes.csv"), 2, 4, "0 0;1 one;1 1")),
            &["shapes.csv", "row 1 (line 2)", "field `vertices`"],
        ),
        (
            "a contact to a body that does not exist",
            Box::new(|d: &Path| damage_field(&d.join("contacts.csv"), 2, 1, "99")),
            &["contacts.csv", "row 1 (line 2)", "field `to`"],
        ),
        (
            "a contact force that is not a number",
            Box::new(|d: &Path| damage_field(&d.join("contacts.csv"), 2, 2, "1.2.3")),
            &["contacts.csv", "row 1 (line 2)", "field `force`", "not a number"],
        ),
    ];
    let mut failures = Vec::new();
    for (k, (what, damage, expected)) in cases.iter().enumerate() {
        let dir = tmp.path().join(format!("case{k}"));
        copy_dir(&good, &dir);
        damage(&dir);
        let before = listing(&dir);
        let output = ballast(&["render".as_ref(), dir.as_os_str()]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        if output.status.code() != Some(2) {
            failures.push(format!("{what}: exit code {:?}: {stderr}", output.status.code()));
        }
        if stderr.lines().count() != 1 {
            failures.push(format!("{what}: not one line on stderr: {stderr}"));
        }
        for part in *expected {
            if !stderr.contains(part) {
                failures.push(format!("{what}: stderr lacks `{part}`: {stderr}"));
            }
        }
        if listing(&dir) != before {
            failures.push(format!(
                "{what}: render wrote into the directory: {:?}",
                listing(&dir)
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
