//! `cargo xtask fuzz --seconds N`: runs each cargo-fuzz target of `fuzz/` for N seconds (not in
//! CI). Needs `cargo install cargo-fuzz` and a nightly toolchain (`rustup toolchain install
//! nightly`): libFuzzer instrumentation uses `-Z` flags.
//!
//! Corpora: `fuzz/corpus/<target>/` (written by libFuzzer, not committed). The scene parser also
//! reads every scene of the repository (`tests/scenes`, `tests/bad-scenes`, `examples`) as seeds
//! and uses the dictionary `fuzz/scene.dict`; the polygon target is seeded with a few polygons
//! written here. A crash is saved by libFuzzer in `fuzz/artifacts/<target>/`; the task then
//! fails and names the file (reproduce with `cargo +nightly fuzz run -O -s none <target>
//! <file>`); `--keep-going` collects every crash of the run instead of stopping at the first.
//! Without libFuzzer the same checks run on stable as tests over the seeds and the saved
//! regressions: `cargo test --manifest-path fuzz/Cargo.toml`.

use anyhow::{Context, bail};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The fuzz targets of `fuzz/Cargo.toml`.
pub const TARGETS: [&str; 2] = ["scene_parser", "polygon"];

/// Options.
#[derive(clap::Args)]
pub struct Args {
    /// Seconds of fuzzing per target.
    #[arg(long, default_value_t = 60)]
    pub seconds: u64,
    /// Run only this target (`scene_parser` or `polygon`).
    #[arg(long)]
    pub target: Option<String>,
    /// Sanitizer passed to cargo-fuzz (`none`, `address`, ...). The crates are safe Rust, so
    /// `none` (the default) buys more executions per second for the panics being looked for.
    #[arg(long, default_value = "none")]
    pub sanitizer: String,
    /// Parallel fuzzing jobs per target (libFuzzer `-fork`); 1 runs in-process.
    #[arg(long, default_value_t = 1)]
    pub jobs: u32,
    /// Go on after a crash (libFuzzer `-fork` with `-ignore_crashes=1`): every crash is saved
    /// in `fuzz/artifacts/<target>/` and the task fails at the end if there was one. Useful
    /// while a known crash is not fixed yet.
    #[arg(long)]
    pub keep_going: bool,
}

/// Figures of one target's run, from libFuzzer's final statistics.
#[derive(Debug, Default)]
struct Stats {
    executions: u64,
    corpus: u64,
    peak_rss_mb: u64,
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Seeds of the polygon target: 16 bytes per vertex (x, y as little-endian f64), the encoding
/// of `ballast_fuzz::polygon_from_bytes`.
fn polygon_seeds() -> Vec<(&'static str, Vec<[f64; 2]>)> {
    vec![
        ("square", vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
        ("clockwise-triangle", vec![[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]]),
        (
            "l-shape",
            vec![
                [0.0, 0.0],
                [2.0, 0.0],
                [2.0, 1.0],
                [1.0, 1.0],
                [1.0, 2.0],
                [0.0, 2.0],
            ],
        ),
        ("bow-tie", vec![[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]),
        (
            "stone",
            vec![[0.02, 0.48], [0.05, 0.47], [0.06, 0.5], [0.03, 0.53], [0.0, 0.51]],
        ),
    ]
}

fn write_polygon_seeds(corpus: &Path) -> anyhow::Result<()> {
    for (name, vertices) in polygon_seeds() {
        let bytes: Vec<u8> = vertices
            .iter()
            .flat_map(|[x, y]| x.to_le_bytes().into_iter().chain(y.to_le_bytes()))
            .collect();
        let path = corpus.join(format!("seed-{name}"));
        std::fs::write(&path, bytes).with_context(|| path.display().to_string())?;
    }
    Ok(())
}

/// The crash, timeout and out-of-memory files libFuzzer saved for a target.
fn artifact_files(dir: &Path) -> Vec<String> {
    let mut files: Vec<String> = std::fs::read_dir(dir)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.path().display().to_string())
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    files
}

/// The number after `name:` in libFuzzer's `-print_final_stats=1` output.
fn final_stat(log: &str, name: &str) -> u64 {
    log.lines()
        .filter_map(|l| l.trim().strip_prefix(name))
        .filter_map(|rest| rest.trim_start_matches(':').trim().parse().ok())
        .next_back()
        .unwrap_or(0)
}

fn check_tools(root: &Path) -> anyhow::Result<()> {
    let probe = Command::new("cargo")
        .args(["+nightly", "fuzz", "--version"])
        .current_dir(root)
        .output();
    match probe {
        Ok(o) if o.status.success() => Ok(()),
        Ok(o) => bail!(
            "`cargo +nightly fuzz` does not run ({}): install cargo-fuzz (`cargo install cargo-fuzz`) and a \
             nightly toolchain (`rustup toolchain install nightly`); without them run the checks as tests: \
             `cargo test --manifest-path fuzz/Cargo.toml`",
            String::from_utf8_lossy(&o.stderr).trim()
        ),
        Err(e) => bail!("cannot run cargo: {e}"),
    }
}

fn fuzz_target(root: &Path, target: &str, args: &Args) -> anyhow::Result<Stats> {
    let corpus = root.join("fuzz/corpus").join(target);
    std::fs::create_dir_all(&corpus).with_context(|| corpus.display().to_string())?;
    let mut command = Command::new("cargo");
    command.current_dir(root).args([
        "+nightly",
        "fuzz",
        "run",
        "--release",
        "--sanitizer",
        &args.sanitizer,
        target,
    ]);
    command.arg(&corpus);
    let mut options = vec![
        format!("-max_total_time={}", args.seconds),
        "-print_final_stats=1".to_owned(),
        // A scene or polygon that takes a second is a hang worth reporting.
        "-timeout=10".to_owned(),
        "-rss_limit_mb=4096".to_owned(),
    ];
    match target {
        "scene_parser" => {
            for seeds in ["tests/scenes", "tests/bad-scenes", "examples"] {
                command.arg(root.join(seeds));
            }
            options.push(format!("-dict={}", root.join("fuzz/scene.dict").display()));
            options.push("-max_len=8192".to_owned());
        }
        "polygon" => {
            write_polygon_seeds(&corpus)?;
            // 64 vertices of 16 bytes.
            options.push("-max_len=1024".to_owned());
        }
        other => bail!(
            "unknown fuzz target `{other}`; the targets are {}",
            TARGETS.join(", ")
        ),
    }
    if args.jobs > 1 || args.keep_going {
        options.push(format!("-fork={}", args.jobs.max(1)));
    }
    if args.keep_going {
        options.push("-ignore_crashes=1".to_owned());
    }
    let artifacts = root.join("fuzz/artifacts").join(target);
    let before = artifact_files(&artifacts);
    command.arg("--").args(&options);
    println!("fuzz {target}: {} s ...", args.seconds);
    let output = command
        .output()
        .with_context(|| format!("running cargo fuzz for {target}"))?;
    let log = String::from_utf8_lossy(&output.stderr);
    let stats = Stats {
        executions: final_stat(&log, "stat::number_of_executed_units"),
        corpus: std::fs::read_dir(&corpus).map(|d| d.count() as u64).unwrap_or(0),
        peak_rss_mb: final_stat(&log, "stat::peak_rss_mb"),
    };
    let found: Vec<String> = artifact_files(&artifacts)
        .into_iter()
        .filter(|f| !before.contains(f))
        .collect();
    if !output.status.success() || !found.is_empty() {
        // The panic messages (libFuzzer's own output and the backtraces are long).
        let lines: Vec<&str> = log.lines().collect();
        let panics: Vec<String> = lines
            .iter()
            .enumerate()
            .filter(|(_, l)| l.contains("panicked at"))
            .map(|(i, l)| format!("{l} {}", lines.get(i + 1).unwrap_or(&"")))
            .collect();
        bail!(
            "fuzz target `{target}` failed (exit {:?}) after {} executions; new artifacts: {}\n{}",
            output.status.code(),
            stats.executions,
            if found.is_empty() {
                "none".to_owned()
            } else {
                found.join(", ")
            },
            panics.join("\n")
        );
    }
    Ok(stats)
}

/// Runs the task.
pub fn run(args: Args) -> anyhow::Result<()> {
    let root = repo_root();
    check_tools(&root)?;
    let targets: Vec<&str> = match &args.target {
        Some(t) => vec![t.as_str()],
        None => TARGETS.to_vec(),
    };
    let mut table = Vec::new();
    for target in targets {
        let stats = fuzz_target(&root, target, &args)?;
        table.push((target, stats));
    }
    println!("\n| target | seconds | executions | executions/s | corpus files | peak RSS, MB |");
    println!("|---|---:|---:|---:|---:|---:|");
    for (target, s) in &table {
        println!(
            "| {target} | {} | {} | {:.0} | {} | {} |",
            args.seconds,
            s.executions,
            s.executions as f64 / args.seconds.max(1) as f64,
            s.corpus,
            s.peak_rss_mb
        );
    }
    println!("no crash");
    Ok(())
}
