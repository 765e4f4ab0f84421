//! `cargo xtask mutants`: mutation testing of the core crates with cargo-mutants (installed
//! with `cargo install cargo-mutants --locked` where missing), scoped so that it fits a small
//! machine: one cargo-mutants run per scope (a source file, or a crate's whole `src/`), each
//! testing only its own package's fast tests, with a per-mutant `--timeout`, in place (the
//! existing build directory is reused, so no second build of the dependencies), one mutant at a time
//! (cargo-mutants refuses `--jobs` in place).
//! Not in CI.
//!
//! Each scope's results go to `target/mutants/<scope>/mutants.out/` (cargo-mutants' own
//! `caught.txt`, `missed.txt`, `timeout.txt`, `unviable.txt`); the task then rewrites the
//! section between `<!-- mutants:begin -->` and `<!-- mutants:end -->` of `docs/testing.md`
//! with the caught / missed / timeout / unviable counts per file of every scope that has
//! results (earlier runs included, each with the date of its run), and the missed mutants.
//! `--report-only` rewrites the section from the saved results without running anything.
//!
//! `--in-place` mutates the working tree: do not edit the sources while it runs. cargo-mutants
//! restores each file after its mutant; a killed run can leave one mutated file behind, which
//! `git diff` shows.

use anyhow::{Context, bail};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The default scopes: (package, file or `src` directory relative to the repository root).
pub const CORE_SCOPES: [(&str, &str); 10] = [
    ("ballast-geom", "crates/ballast-geom/src"),
    ("ballast-contact", "crates/ballast-contact/src/force_law.rs"),
    ("ballast-contact", "crates/ballast-contact/src/near_level.rs"),
    ("ballast-contact", "crates/ballast-contact/src/far_level.rs"),
    ("ballast-contact", "crates/ballast-contact/src/elements.rs"),
    ("ballast-contact", "crates/ballast-contact/src/neighbour_list.rs"),
    ("ballast-integrate", "crates/ballast-integrate/src/park.rs"),
    ("ballast-integrate", "crates/ballast-integrate/src/newton.rs"),
    ("ballast-integrate", "crates/ballast-integrate/src/world.rs"),
    ("ballast-scene", "crates/ballast-scene/src/scene/validate.rs"),
];

/// Options.
#[derive(clap::Args)]
pub struct Args {
    /// Scopes to run, as paths (a file, or a crate's `src` directory); default: every core
    /// scope (see `CORE_SCOPES`), which takes several hours on two cores.
    #[arg(long = "scope")]
    pub scopes: Vec<String>,
    /// Seconds one mutant's tests may take before it counts as a timeout.
    #[arg(long, default_value_t = 120)]
    pub timeout: u64,
    /// Extra arguments for `cargo test` (after `--`), e.g. `--lib` to run only unit tests.
    #[arg(long = "test-arg", allow_hyphen_values = true)]
    pub test_args: Vec<String>,
    /// Run only this shard of each scope's mutants, `k/n` (cargo-mutants `--shard`, round
    /// robin): a sample that fits a short slot, recorded as such in the report.
    #[arg(long)]
    pub shard: Option<String>,
    /// Only rewrite docs/testing.md from the saved results.
    #[arg(long)]
    pub report_only: bool,
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Directory name of a scope's results.
fn scope_dir_name(scope: &str) -> String {
    scope.trim_end_matches('/').replace(['/', '.'], "_")
}

/// The package a scope belongs to.
fn package_of(scope: &str) -> anyhow::Result<String> {
    if let Some((package, _)) = CORE_SCOPES.iter().find(|(_, s)| *s == scope) {
        return Ok(package.to_string());
    }
    let rest = scope
        .strip_prefix("crates/")
        .with_context(|| format!("scope {scope}: expected a path under crates/"))?;
    Ok(rest.split('/').next().unwrap_or_default().to_string())
}

fn ensure_cargo_mutants() -> anyhow::Result<()> {
    let present = Command::new("cargo")
        .args(["mutants", "--version"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !present {
        println!("mutants: installing cargo-mutants (cargo install cargo-mutants --locked)");
        let status = Command::new("cargo")
            .args(["install", "cargo-mutants", "--locked"])
            .status()
            .context("running cargo install")?;
        if !status.success() {
            bail!("cargo install cargo-mutants failed");
        }
    }
    Ok(())
}

/// One cargo-mutants run over `scope`; returns its exit code (2 means some mutant was missed,
/// 3 a timeout: both are results, not failures of the task).
fn run_scope(root: &Path, scope: &str, args: &Args) -> anyhow::Result<i32> {
    let package = package_of(scope)?;
    let out = root.join("target/mutants").join(scope_dir_name(scope));
    std::fs::create_dir_all(&out).with_context(|| out.display().to_string())?;
    let file_glob = if scope.ends_with(".rs") {
        scope.to_string()
    } else {
        format!("{}/**/*.rs", scope.trim_end_matches('/'))
    };
    let mut command = Command::new("cargo");
    command
        .current_dir(root)
        .args(["mutants", "--in-place", "--no-shuffle", "--baseline", "skip"])
        .args(["--package", &package, "--file", &file_glob])
        .args(["--timeout", &args.timeout.to_string()])
        .arg("--output")
        .arg(&out);
    if let Some(shard) = &args.shard {
        command.args(["--shard", shard]);
    }
    if !args.test_args.is_empty() {
        command.arg("--").args(&args.test_args);
    }
    println!("mutants: {scope} ({package}) -> {}", out.display());
    let started = std::time::Instant::now();
    let status = command.status().context("running cargo mutants")?;
    let code = status.code().unwrap_or(-1);
    let note = format!(
        "scope = {scope}\npackage = {package}\nshard = {}\ntimeout_s = {}\ntest_args = {:?}\nexit = {code}\nwall_s = {:.0}\nfinished = {}\n",
        args.shard.as_deref().unwrap_or("all"),
        args.timeout,
        args.test_args,
        started.elapsed().as_secs_f64(),
        utc_now()
    );
    std::fs::write(out.join("run.txt"), note)?;
    match code {
        0 | 2 | 3 => Ok(code),
        _ => bail!("cargo mutants on {scope} exited with {code}"),
    }
}

/// The current UTC time, from `date` (no clock crate needed for one line of a report).
fn utc_now() -> String {
    Command::new("date")
        .args(["-u", "+%Y-%m-%d %H:%M UTC"])
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default()
}

/// Counts of one source file.
#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    caught: usize,
    missed: usize,
    timeout: usize,
    unviable: usize,
}

impl Counts {
    /// Share of the viable mutants (not unviable) that were caught or timed out.
    fn score(&self) -> Option<f64> {
        let viable = self.caught + self.missed + self.timeout;
        (viable > 0).then(|| (self.caught + self.timeout) as f64 / viable as f64)
    }
}

/// Lines of one of cargo-mutants' outcome lists (`path:line:column: description`).
fn outcome_lines(dir: &Path, name: &str) -> Vec<String> {
    std::fs::read_to_string(dir.join(name))
        .map(|t| {
            t.lines()
                .filter(|l| !l.trim().is_empty())
                .map(str::to_string)
                .collect()
        })
        .unwrap_or_default()
}

fn file_of(line: &str) -> String {
    line.split(':').next().unwrap_or_default().to_string()
}

/// The saved results of every scope: per file counts, missed mutants, and the run notes.
fn collect(root: &Path) -> (BTreeMap<String, Counts>, Vec<String>, Vec<String>) {
    let mut counts: BTreeMap<String, Counts> = BTreeMap::new();
    let (mut missed, mut runs) = (Vec::new(), Vec::new());
    let Ok(entries) = std::fs::read_dir(root.join("target/mutants")) else {
        return (counts, missed, runs);
    };
    let mut dirs: Vec<PathBuf> = entries.filter_map(Result::ok).map(|e| e.path()).collect();
    dirs.sort();
    for dir in dirs {
        let results = dir.join("mutants.out");
        if !results.is_dir() {
            continue;
        }
        for (name, field) in [
            ("caught.txt", 0),
            ("missed.txt", 1),
            ("timeout.txt", 2),
            ("unviable.txt", 3),
        ] {
            for line in outcome_lines(&results, name) {
                let c = counts.entry(file_of(&line)).or_default();
                match field {
                    0 => c.caught += 1,
                    1 => c.missed += 1,
                    2 => c.timeout += 1,
                    _ => c.unviable += 1,
                }
                if field == 1 {
                    missed.push(line);
                }
            }
        }
        if let Ok(note) = std::fs::read_to_string(dir.join("run.txt")) {
            let field = |key: &str| {
                note.lines()
                    .find_map(|l| l.strip_prefix(&format!("{key} = ")))
                    .unwrap_or("?")
                    .to_string()
            };
            runs.push(format!(
                "| `{}` | {} | {} | {} s | {} | {} s | {} |",
                field("scope"),
                field("shard"),
                field("finished"),
                field("timeout_s"),
                field("test_args"),
                field("wall_s"),
                field("exit")
            ));
        }
    }
    (counts, missed, runs)
}

fn crate_of(file: &str) -> String {
    file.split('/').nth(1).unwrap_or(file).to_string()
}

/// The generated section of docs/testing.md.
fn report(root: &Path) -> String {
    let (counts, missed, runs) = collect(root);
    let mut out = String::from(
        "Produced by `cargo xtask mutants` from the results saved in `target/mutants/`; only the scopes listed under \"Runs\" were mutated.\n\n",
    );
    out.push_str("Runs (one cargo-mutants run per scope, `--in-place --baseline skip`, one mutant at a time, tests of the scope's package):\n\n");
    out.push_str("| scope | mutants run (shard) | finished | timeout per mutant | extra test arguments | wall time | exit (0 all caught, 2 some missed, 3 some timeouts) |\n|---|---|---|---|---|---|---|\n");
    for r in &runs {
        out.push_str(r);
        out.push('\n');
    }
    out.push_str("\n| file | caught | missed | timeout | unviable | caught or timeout, of viable |\n|---|---|---|---|---|---|\n");
    let mut per_crate: BTreeMap<String, Counts> = BTreeMap::new();
    for (file, c) in &counts {
        let score = c.score().map_or("-".into(), |s| format!("{:.1} %", 100.0 * s));
        out.push_str(&format!(
            "| `{file}` | {} | {} | {} | {} | {score} |\n",
            c.caught, c.missed, c.timeout, c.unviable
        ));
        let t = per_crate.entry(crate_of(file)).or_default();
        t.caught += c.caught;
        t.missed += c.missed;
        t.timeout += c.timeout;
        t.unviable += c.unviable;
    }
    for (name, c) in &per_crate {
        let score = c.score().map_or("-".into(), |s| format!("{:.1} %", 100.0 * s));
        out.push_str(&format!(
            "| **{name}** (files run) | {} | {} | {} | {} | {score} |\n",
            c.caught, c.missed, c.timeout, c.unviable
        ));
    }
    out.push_str(&format!("\nMissed mutants ({}):\n\n", missed.len()));
    for m in &missed {
        out.push_str(&format!("- `{m}`\n"));
    }
    out
}

const BEGIN: &str = "<!-- mutants:begin -->";
const END: &str = "<!-- mutants:end -->";

/// Replaces the generated section of docs/testing.md.
fn write_report(root: &Path) -> anyhow::Result<()> {
    let path = root.join("docs/testing.md");
    let text = std::fs::read_to_string(&path).with_context(|| path.display().to_string())?;
    let (Some(start), Some(end)) = (text.find(BEGIN), text.find(END)) else {
        bail!("{} has no {BEGIN} ... {END} markers", path.display());
    };
    if end < start {
        bail!("{}: the mutants markers are out of order", path.display());
    }
    let updated = format!("{}{BEGIN}\n{}{}", &text[..start], report(root), &text[end..]);
    ballast_cli::atomic::write_atomic(&path, updated.as_bytes())
        .with_context(|| path.display().to_string())?;
    println!("mutants: wrote {}", path.display());
    Ok(())
}

/// Runs the task.
pub fn run(args: Args) -> anyhow::Result<()> {
    let root = repo_root();
    if !args.report_only {
        ensure_cargo_mutants()?;
        let scopes: Vec<String> = if args.scopes.is_empty() {
            CORE_SCOPES.iter().map(|(_, s)| s.to_string()).collect()
        } else {
            args.scopes.clone()
        };
        for scope in &scopes {
            if !root.join(scope).exists() {
                bail!("scope {scope} does not exist");
            }
            run_scope(&root, scope, &args)?;
        }
    }
    write_report(&root)
}
