//! `cargo xtask mutants`: mutation testing of the core crates with cargo-mutants (installed
//! with `cargo install cargo-mutants --locked` where missing), scoped so that it fits a small
//! machine: one cargo-mutants run per scope (a crate's whole `src/`, or one source file), each
//! testing only its own package's fast tests (the slow ones of `SLOW_TESTS` skipped), with a
//! per-mutant `--timeout`, in place (the existing build directory is reused, so no second build
//! of the dependencies), one mutant at a time (cargo-mutants refuses `--jobs` in place).
//! Not in CI.
//!
//! A whole crate is several hours on two cores, so a scope is usually sampled: `--sample N`
//! runs about N of its mutants, every n-th one of cargo-mutants' list (`--shard 1/n
//! --sharding round-robin`), so that the sample is spread over every file of the scope in
//! proportion to its mutants (the default `slice` sharding takes a contiguous run, which for a
//! crate means one or two files). The report gives each crate's catch rate with the sample size
//! and a 95 % Wilson interval, treating the every-n-th sample as a random one.
//!
//! Each run's results go to `target/mutants/<scope>/<shard_k_of_n or all>/mutants.out/`
//! (cargo-mutants' own `caught.txt`, `missed.txt`, `timeout.txt`, `unviable.txt`), so that
//! several samples of one scope add up; `--rerun-missed` re-tests only the mutants the scope's
//! samples missed (after new tests were written) into `target/mutants/<scope>/rerun/`, and a
//! re-run's outcome replaces the sample's. The task then
//! rewrites the section between `<!-- mutants:begin -->` and `<!-- mutants:end -->` of
//! `docs/testing.md` with the counts per file and per crate of every scope that has results
//! (earlier runs included, each with the date of its run), and the mutants still missed.
//! `--report-only` rewrites the section from the saved results without running anything.
//!
//! `--in-place` mutates the working tree: do not edit the sources while it runs. cargo-mutants
//! restores each file after its mutant; a killed run can leave one mutated file behind, which
//! `git diff` shows.

use anyhow::{Context, bail};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The default scopes: (package, crate `src` directory or file, relative to the repository root).
pub const CORE_SCOPES: [(&str, &str); 4] = [
    ("ballast-geom", "crates/ballast-geom/src"),
    ("ballast-contact", "crates/ballast-contact/src"),
    ("ballast-integrate", "crates/ballast-integrate/src"),
    ("ballast-scene", "crates/ballast-scene/src/scene/validate.rs"),
];

/// Tests left out of every mutant's run unless `--all-tests` (package, `--skip` filter, why):
/// each would be most of a mutant's test time and is covered by faster tests of the same code.
pub const SLOW_TESTS: [(&str, &str, &str); 1] = [(
    "ballast-integrate",
    "bitwise_the_same_in_pools",
    "determinism_large.rs: 2,100 stones in three pools, about 11 s in debug",
)];

/// Options.
#[derive(clap::Args)]
pub struct Args {
    /// Scopes to run, as paths (a file, or a crate's `src` directory); default: every core
    /// scope (see `CORE_SCOPES`), which in full takes many hours on two cores (use `--sample`).
    #[arg(long = "scope")]
    pub scopes: Vec<String>,
    /// Seconds one mutant's tests may take before it counts as a timeout.
    #[arg(long, default_value_t = 60)]
    pub timeout: u64,
    /// Extra arguments for the test binaries (after `--`), e.g. `--skip NAME`.
    #[arg(long = "test-arg", allow_hyphen_values = true)]
    pub test_args: Vec<String>,
    /// Also run the slow tests of `SLOW_TESTS`.
    #[arg(long)]
    pub all_tests: bool,
    /// Run about this many mutants of each scope, every n-th one of its list (round robin),
    /// so that the sample spreads over all its files.
    #[arg(long, conflicts_with = "shard")]
    pub sample: Option<usize>,
    /// Run only this shard of each scope's mutants, `k/n` (cargo-mutants `--shard` with
    /// `--sharding round-robin`): a sample that fits a short slot, recorded as such in the report.
    #[arg(long)]
    pub shard: Option<String>,
    /// Re-test only the mutants that each scope's samples missed, into `<scope>/rerun/`.
    #[arg(long, conflicts_with_all = ["sample", "shard"])]
    pub rerun_missed: bool,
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

/// A cargo-mutants command selecting the mutants of `scope` (package and file glob).
fn mutants_command(root: &Path, scope: &str, package: &str) -> Command {
    let file_glob = if scope.ends_with(".rs") {
        scope.to_string()
    } else {
        format!("{}/**/*.rs", scope.trim_end_matches('/'))
    };
    let mut command = Command::new("cargo");
    command
        .current_dir(root)
        .arg("mutants")
        .args(["--package", package, "--file", &file_glob]);
    command
}

/// How many mutants cargo-mutants generates in `scope`.
fn mutant_count(root: &Path, scope: &str, package: &str) -> anyhow::Result<usize> {
    let output = mutants_command(root, scope, package)
        .arg("--list")
        .output()
        .context("running cargo mutants --list")?;
    if !output.status.success() {
        bail!(
            "cargo mutants --list on {scope} failed: {}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
    Ok(String::from_utf8_lossy(&output.stdout)
        .lines()
        .filter(|l| !l.trim().is_empty())
        .count())
}

/// The shard `1/n` whose round-robin share of `total` mutants is closest to `sample`.
fn shard_for_sample(total: usize, sample: usize) -> String {
    let n = ((total as f64 / sample.max(1) as f64).round() as usize).max(1);
    format!("1/{n}")
}

/// A regular expression matching exactly one mutant name of `--list`.
fn exact_name_re(name: &str) -> String {
    let mut re = String::from("^");
    for ch in name.chars() {
        if "\\.+*?()|[]{}^$#&-~".contains(ch) {
            re.push('\\');
        }
        re.push(ch);
    }
    re.push('$');
    re
}

/// The test binaries' arguments of every mutant of `package`: the user's, then a `--skip`
/// for each slow test of the package.
fn test_args_for(package: &str, args: &Args) -> Vec<String> {
    let mut test_args = args.test_args.clone();
    if !args.all_tests {
        for (slow_package, filter, _) in SLOW_TESTS {
            if slow_package == package {
                test_args.extend(["--skip".to_string(), filter.to_string()]);
            }
        }
    }
    test_args
}

/// The run directories of a scope (one per sample, e.g. `shard_1_of_21`, or `all`), without
/// its re-run, in name order.
fn selection_dirs(scope_out: &Path) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(scope_out)
        .map(|entries| {
            entries
                .filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.join("mutants.out").is_dir() && !p.ends_with(RERUN))
                .collect()
        })
        .unwrap_or_default();
    dirs.sort();
    dirs
}

/// Name of a scope's re-run directory.
const RERUN: &str = "rerun";

/// One cargo-mutants run over `scope`; returns its exit code (2 means some mutant was missed,
/// 3 a timeout: both are results, not failures of the task).
fn run_scope(root: &Path, scope: &str, args: &Args) -> anyhow::Result<i32> {
    let package = package_of(scope)?;
    let scope_out = root.join("target/mutants").join(scope_dir_name(scope));
    let total = mutant_count(root, scope, &package)?;
    let mut command = mutants_command(root, scope, &package);
    let (out, selection) = if args.rerun_missed {
        // Every mutant any sample of the scope missed, also those an earlier re-run caught:
        // this re-run's results replace the earlier one's.
        let missed: Vec<String> = selection_dirs(&scope_out)
            .iter()
            .flat_map(|d| outcome_lines(&d.join("mutants.out"), "missed.txt"))
            .collect();
        if missed.is_empty() {
            println!("mutants: {scope}: no missed mutants saved, nothing to re-run");
            return Ok(0);
        }
        for name in &missed {
            command.args(["--re", &exact_name_re(name)]);
        }
        (
            scope_out.join(RERUN),
            format!("re-run of {} missed", missed.len()),
        )
    } else {
        let shard = match (&args.shard, args.sample) {
            (Some(shard), _) => Some(shard.clone()),
            (None, Some(sample)) => Some(shard_for_sample(total, sample)),
            (None, None) => None,
        };
        if let Some(shard) = &shard {
            command.args(["--shard", shard, "--sharding", "round-robin"]);
        }
        let dir = shard
            .as_deref()
            .map_or("all".to_string(), |s| format!("shard_{}", s.replace('/', "_of_")));
        let selection = shard.map_or("all".to_string(), |s| format!("{s} round robin"));
        (scope_out.join(dir), selection)
    };
    std::fs::create_dir_all(&out).with_context(|| out.display().to_string())?;
    let test_args = test_args_for(&package, args);
    // A mutant that fails a property test must not write the case it found into the
    // `*.proptest-regressions` files of the tree, nor spend its timeout shrinking it.
    command
        .env("PROPTEST_DISABLE_FAILURE_PERSISTENCE", "1")
        .env("PROPTEST_MAX_SHRINK_ITERS", "0");
    command
        .args(["--in-place", "--no-shuffle", "--baseline", "skip"])
        .args(["--timeout", &args.timeout.to_string()])
        .arg("--output")
        .arg(&out);
    if !test_args.is_empty() {
        command.arg("--").args(&test_args);
    }
    println!(
        "mutants: {scope} ({package}, {selection} of {total}) -> {}",
        out.display()
    );
    let started = std::time::Instant::now();
    let status = command.status().context("running cargo mutants")?;
    let code = status.code().unwrap_or(-1);
    let note = format!(
        "scope = {scope}\npackage = {package}\nselection = {selection}\ntotal = {total}\ntimeout_s = {}\ntest_args = {}\nexit = {code}\nwall_s = {:.0}\nfinished = {}\n",
        args.timeout,
        test_args.join(" "),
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

/// What became of one mutant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Outcome {
    Caught,
    Missed,
    Timeout,
    Unviable,
}

/// Counts of one source file or crate.
#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    caught: usize,
    missed: usize,
    timeout: usize,
    unviable: usize,
}

impl Counts {
    fn add(&mut self, outcome: Outcome) {
        match outcome {
            Outcome::Caught => self.caught += 1,
            Outcome::Missed => self.missed += 1,
            Outcome::Timeout => self.timeout += 1,
            Outcome::Unviable => self.unviable += 1,
        }
    }

    /// Viable mutants: those that built.
    fn viable(&self) -> usize {
        self.caught + self.missed + self.timeout
    }

    /// Share of the viable mutants that were caught or timed out (a mutant that makes the
    /// tests hang is noticed too).
    fn score(&self) -> Option<f64> {
        let viable = self.viable();
        (viable > 0).then(|| (self.caught + self.timeout) as f64 / viable as f64)
    }
}

/// The 95 % Wilson score interval of a proportion of `successes` in `trials` (Wilson 1927):
/// unlike the normal approximation it stays inside [0, 1] and is usable at 100 % of a small
/// sample.
fn wilson_95(successes: usize, trials: usize) -> (f64, f64) {
    const Z: f64 = 1.96;
    let n = trials as f64;
    let p = successes as f64 / n;
    let denominator = 1.0 + Z * Z / n;
    let centre = (p + Z * Z / (2.0 * n)) / denominator;
    let half = Z / denominator * (p * (1.0 - p) / n + Z * Z / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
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

/// The outcome of every mutant of one results directory.
fn outcomes(results: &Path) -> Vec<(String, Outcome)> {
    let mut all = Vec::new();
    for (name, outcome) in [
        ("caught.txt", Outcome::Caught),
        ("missed.txt", Outcome::Missed),
        ("timeout.txt", Outcome::Timeout),
        ("unviable.txt", Outcome::Unviable),
    ] {
        all.extend(outcome_lines(results, name).into_iter().map(|l| (l, outcome)));
    }
    all
}

/// One row of the runs table, from a run's `run.txt`.
fn run_row(note: &str) -> String {
    let field = |key: &str| {
        note.lines()
            .find_map(|l| l.strip_prefix(&format!("{key} = ")))
            .unwrap_or("?")
            .to_string()
    };
    let test_args = field("test_args");
    format!(
        "| `{}` | {} of {} | {} | {} s | {} | {} s | {} |",
        field("scope"),
        field("selection"),
        field("total"),
        field("finished"),
        field("timeout_s"),
        if test_args.is_empty() {
            "-".to_string()
        } else {
            format!("`{test_args}`")
        },
        field("wall_s"),
        field("exit")
    )
}

/// The saved results of every scope.
#[derive(Default)]
struct Collected {
    /// Each sampled mutant's outcome in its sample.
    first: BTreeMap<String, Outcome>,
    /// Each sampled mutant's last outcome (a re-run's replaces the sample's).
    last: BTreeMap<String, Outcome>,
    /// Rows of the runs table.
    runs: Vec<String>,
}

/// Reads every scope's runs from `target/mutants/`.
fn collect(root: &Path) -> Collected {
    let mut collected = Collected::default();
    let Ok(entries) = std::fs::read_dir(root.join("target/mutants")) else {
        return collected;
    };
    let mut scopes: Vec<PathBuf> = entries.filter_map(Result::ok).map(|e| e.path()).collect();
    scopes.sort();
    for scope in scopes {
        let rerun = scope.join(RERUN);
        let mut run_dirs = selection_dirs(&scope);
        run_dirs.push(rerun.clone());
        for run_dir in run_dirs {
            let results = run_dir.join("mutants.out");
            if !results.is_dir() {
                continue;
            }
            for (name, outcome) in outcomes(&results) {
                if run_dir != rerun {
                    collected.first.insert(name.clone(), outcome);
                    collected.last.insert(name, outcome);
                } else if collected.last.contains_key(&name) {
                    // A re-run only replaces outcomes of sampled mutants: cargo-mutants' `--re`
                    // does not filter its "delete field" mutants, so a re-run tests those too.
                    collected.last.insert(name, outcome);
                }
            }
            if let Ok(note) = std::fs::read_to_string(run_dir.join("run.txt")) {
                collected.runs.push(run_row(&note));
            }
        }
    }
    collected
}

/// Counts per file and per crate of a set of outcomes.
fn tally(outcomes: &BTreeMap<String, Outcome>) -> (BTreeMap<String, Counts>, BTreeMap<String, Counts>) {
    let mut per_file: BTreeMap<String, Counts> = BTreeMap::new();
    for (name, outcome) in outcomes {
        per_file.entry(file_of(name)).or_default().add(*outcome);
    }
    let mut per_crate: BTreeMap<String, Counts> = BTreeMap::new();
    for (file, c) in &per_file {
        let t = per_crate.entry(crate_of(file)).or_default();
        t.caught += c.caught;
        t.missed += c.missed;
        t.timeout += c.timeout;
        t.unviable += c.unviable;
    }
    (per_file, per_crate)
}

/// A detection rate with its 95 % Wilson interval, e.g. `91.8 % (82 - 96 %)`.
fn rate_with_interval(c: &Counts) -> String {
    if c.viable() == 0 {
        return "-".to_string();
    }
    let (lo, hi) = wilson_95(c.caught + c.timeout, c.viable());
    format!("{} ({:.0} - {:.0} %)", percent(c.score()), 100.0 * lo, 100.0 * hi)
}

fn crate_of(file: &str) -> String {
    file.split('/').nth(1).unwrap_or(file).to_string()
}

fn percent(score: Option<f64>) -> String {
    score.map_or("-".into(), |s| format!("{:.1} %", 100.0 * s))
}

/// The generated section of docs/testing.md.
fn report(root: &Path) -> String {
    let Collected { first, last, runs } = collect(root);
    let mut out = String::from(
        "Produced by `cargo xtask mutants` from the results saved in `target/mutants/`; only the runs listed here were made.\n\n",
    );
    out.push_str("Runs (one cargo-mutants run per scope, `--in-place --baseline skip`, one mutant at a time, the tests of the scope's package; a sample `1/n round robin` is every n-th mutant of the scope's list, so it spreads over all its files; a re-run tests again only the mutants the scope's run missed, after new tests, and its outcome replaces the first):\n\n");
    out.push_str("| scope | mutants run, of the scope's | finished | timeout per mutant | test binaries' arguments | wall time | exit (0 all caught, 2 some missed, 3 some timeouts) |\n|---|---|---|---|---|---|---|\n");
    for r in &runs {
        out.push_str(r);
        out.push('\n');
    }
    out.push_str("\nSlow tests skipped in every mutant's run (`--skip`, unless `--all-tests`):\n\n");
    for (package, filter, why) in SLOW_TESTS {
        out.push_str(&format!("- {package}: `{filter}` ({why})\n"));
    }
    let (_, first_per_crate) = tally(&first);
    let (per_file, per_crate) = tally(&last);
    out.push_str("\nPer crate: the sample as first run is the estimate of the whole crate's rate with the suite as it was; after the re-runs the new tests written for the sample's own missed mutants count, which overstates the crate's rate (a fresh shard would measure it without that bias). The interval is the 95 % Wilson interval of a binomial proportion, reading the every-n-th sample as a random one.\n\n");
    out.push_str("| crate | mutants tested | caught, after the re-runs | missed, after the re-runs | timeout | unviable | caught or timeout, of viable, as first run (95 % interval) | after the re-runs (95 % interval) |\n|---|---|---|---|---|---|---|---|\n");
    for (name, c) in &per_crate {
        let before = first_per_crate.get(name).copied().unwrap_or_default();
        out.push_str(&format!(
            "| **{name}** | {} | {} | {} | {} | {} | {} of {}: {} | {} |\n",
            c.viable() + c.unviable,
            c.caught,
            c.missed,
            c.timeout,
            c.unviable,
            before.caught + before.timeout,
            before.viable(),
            rate_with_interval(&before),
            rate_with_interval(c)
        ));
    }
    out.push_str("\nPer file (samples of a few mutants per file say little about the file alone):\n\n| file | caught | missed | timeout | unviable | caught or timeout, of viable |\n|---|---|---|---|---|---|\n");
    for (file, c) in &per_file {
        out.push_str(&format!(
            "| `{file}` | {} | {} | {} | {} | {} |\n",
            c.caught,
            c.missed,
            c.timeout,
            c.unviable,
            percent(c.score())
        ));
    }
    let missed: Vec<&String> = last
        .iter()
        .filter(|(_, o)| **o == Outcome::Missed)
        .map(|(name, _)| name)
        .collect();
    out.push_str(&format!(
        "\nMissed mutants, still missed after the re-runs ({}):\n\n",
        missed.len()
    ));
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval_matches_the_textbook_values() {
        let (lo, hi) = wilson_95(45, 50);
        assert!((lo - 0.7864).abs() < 1e-4 && (hi - 0.9565).abs() < 1e-4);
        let (lo, hi) = wilson_95(50, 50);
        assert!((lo - 0.9286).abs() < 1e-4 && hi == 1.0);
    }

    #[test]
    fn a_sample_picks_the_nearest_round_robin_shard() {
        assert_eq!(shard_for_sample(1179, 55), "1/21");
        assert_eq!(shard_for_sample(30, 55), "1/1");
    }

    #[test]
    fn a_rerun_replaces_only_the_outcomes_of_sampled_mutants() {
        let root = std::env::temp_dir().join(format!("mutants-collect-{}", std::process::id()));
        let scope = root.join("target/mutants/crates_x_src");
        let write = |dir: &str, name: &str, lines: &str| {
            let out = scope.join(dir).join("mutants.out");
            std::fs::create_dir_all(&out).unwrap();
            std::fs::write(out.join(name), lines).unwrap();
        };
        write("shard_1_of_2", "caught.txt", "crates/x/src/a.rs:1:1: one\n");
        write(
            "shard_1_of_2",
            "missed.txt",
            "crates/x/src/a.rs:2:1: two\ncrates/x/src/b.rs:3:1: three\n",
        );
        write(
            RERUN,
            "caught.txt",
            "crates/x/src/a.rs:2:1: two\ncrates/x/src/a.rs:9:1: not sampled\n",
        );
        write(RERUN, "missed.txt", "crates/x/src/b.rs:3:1: three\n");
        let collected = collect(&root);
        std::fs::remove_dir_all(&root).unwrap();
        assert_eq!(collected.first.len(), 3);
        assert_eq!(collected.last.len(), 3, "{:?}", collected.last);
        assert_eq!(collected.first["crates/x/src/a.rs:2:1: two"], Outcome::Missed);
        assert_eq!(collected.last["crates/x/src/a.rs:2:1: two"], Outcome::Caught);
        assert_eq!(collected.last["crates/x/src/b.rs:3:1: three"], Outcome::Missed);
        let (_, per_crate) = tally(&collected.last);
        assert_eq!((per_crate["x"].caught, per_crate["x"].missed), (2, 1));
    }

    #[test]
    fn a_mutant_name_becomes_an_exact_pattern() {
        assert_eq!(
            exact_name_re("a/b.rs:3:4: replace > with >= in f"),
            "^a/b\\.rs:3:4: replace > with >= in f$"
        );
        assert_eq!(exact_name_re("x -> &[f64]"), "^x \\-> \\&\\[f64\\]$");
    }
}
