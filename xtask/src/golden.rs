//! `cargo xtask golden`: every example of `examples/` run at CI's shortened duration
//! (`--duration 0.05 --max-fill-time 0.1`, shorter for the examples of [`SHORTER`]; `.ci/run`
//! runs it), each output file compared byte
//! for byte, by its SHA-256 digest, with the digests recorded in `tests/golden/examples.sha256`.
//! `--record` writes that file instead.
//!
//! This is the check that a change meant to keep the results bitwise identical (a refactoring,
//! a new file format crate) did. Everything the run writes is compared except what depends on
//! the machine or the clock: in `summary.json` the keys [`UNSTABLE_SUMMARY_KEYS`] (wall-clock
//! time, the worker-thread count of `threads = 0`) are removed and the rest compared in a
//! canonical form (keys sorted). The pictures (frames, GIF, porosity map, force chains) are
//! included: they are drawn from the simulated state and time only.
//!
//! The examples run in this process through `ballast_cli::run::run`, in a thread pool of the
//! scene's size, exactly as `ballast run` runs them.

use anyhow::{Context, bail, ensure};
use ballast_cli::run::{self, RunOptions};
use ballast_scene::scene;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Options.
#[derive(clap::Args)]
pub struct Args {
    /// Write the digests of this run to the golden file instead of comparing.
    #[arg(long)]
    pub record: bool,
    /// Where the runs write (default `target/golden`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Digest the outputs already in this directory (one subdirectory per example, as `.ci/run`
    /// or another build of `ballast` wrote them at the same duration) instead of running.
    #[arg(long)]
    pub outputs: Option<PathBuf>,
}

/// CI's shortened main phase, s.
pub const DURATION: f64 = 0.05;
/// CI's cap on the fill's settling time, s.
pub const MAX_FILL_TIME: f64 = 0.1;

/// Examples CI runs shorter still, `(name, duration, max fill time)`: their stiff contacts
/// (k_n = 1e9 N/m) take explicit steps of about 1.4 us on 1000 stones, so CI's usual 0.15 s of
/// simulated time would be 100,000 steps each; these keep them near 30 s.
pub const SHORTER: [(&str, f64, f64); 2] = [("sleeper-cyclic", 0.01, 0.02), ("settle-stiff", 0.01, 0.02)];

/// CI's `(duration, max fill time)` for the example called `name`.
pub fn shortened(name: &str) -> (f64, f64) {
    SHORTER
        .iter()
        .find(|(n, _, _)| *n == name)
        .map_or((DURATION, MAX_FILL_TIME), |&(_, d, f)| (d, f))
}
/// Keys of `summary.json` that depend on the clock or the machine, not on the simulation.
pub const UNSTABLE_SUMMARY_KEYS: [&str; 7] = ballast_cli::report::MACHINE_KEYS;
/// The golden file, relative to the workspace root.
pub const GOLDEN_FILE: &str = "tests/golden/examples.sha256";

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives in the workspace")
        .to_path_buf()
}

/// Every file below `dir`, as paths relative to it with `/` separators, sorted.
fn files_below(dir: &Path) -> anyhow::Result<Vec<String>> {
    let mut out = Vec::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(d) = pending.pop() {
        for entry in std::fs::read_dir(&d).with_context(|| d.display().to_string())? {
            let path = entry?.path();
            if path.is_dir() {
                pending.push(path);
            } else {
                let relative = path.strip_prefix(dir).expect("below dir");
                let parts: Vec<String> = relative
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy().into_owned())
                    .collect();
                out.push(parts.join("/"));
            }
        }
    }
    out.sort();
    Ok(out)
}

/// The bytes of an output file as compared: `summary.json` without its unstable keys, in a
/// canonical form; every other file as it is.
pub fn comparable_bytes(name: &str, bytes: Vec<u8>) -> anyhow::Result<Vec<u8>> {
    if name != "summary.json" {
        return Ok(bytes);
    }
    let mut value: serde_json::Value = serde_json::from_slice(&bytes).context("summary.json")?;
    let object = value.as_object_mut().context("summary.json is not an object")?;
    for key in UNSTABLE_SUMMARY_KEYS {
        object.remove(key);
    }
    // serde_json's map is sorted by key: a canonical form whatever the field order.
    Ok(serde_json::to_vec_pretty(&value)?)
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The digest of every file below `out`, keyed by `NAME/relative/path`.
fn digests_of(name: &str, out: &Path) -> anyhow::Result<BTreeMap<String, String>> {
    let mut digests = BTreeMap::new();
    for file in files_below(out)? {
        let bytes = std::fs::read(out.join(&file)).with_context(|| file.clone())?;
        let bytes = comparable_bytes(&file, bytes)?;
        digests.insert(format!("{name}/{file}"), hex(&Sha256::digest(&bytes)));
    }
    Ok(digests)
}

/// Runs the example at `path` at CI's duration ([`shortened`]) into `out` (emptied first), in
/// this process.
pub fn run_example(path: &Path, out: &Path) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    let scene = scene::parse_scene(&text, &path.display().to_string()).map_err(|e| anyhow::anyhow!("{e}"))?;
    if out.exists() {
        std::fs::remove_dir_all(out).with_context(|| out.display().to_string())?;
    }
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let (duration, max_fill_time) = shortened(&name);
    let options = RunOptions {
        out_dir: out.to_path_buf(),
        quiet: true,
        duration: Some(duration),
        max_fill_time: Some(max_fill_time),
        checkpoint_every: None,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(scene.simulation.threads)
        .build()?;
    pool.install(|| run::run(&scene, path, &options))
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(())
}

/// Reads a digest file (`HEX  NAME/path` per line, as `sha256sum` writes).
fn read_golden(path: &Path) -> anyhow::Result<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: no golden digests; record them with --record", path.display()))?;
    let mut digests = BTreeMap::new();
    for (n, line) in text.lines().enumerate() {
        let (digest, file) = line
            .split_once("  ")
            .with_context(|| format!("{}:{}: expected `DIGEST  FILE`", path.display(), n + 1))?;
        digests.insert(file.to_owned(), digest.to_owned());
    }
    Ok(digests)
}

/// `cargo xtask golden`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let root = workspace_root();
    // Scene paths in the outputs (summary.json's `scene`) are relative to the workspace root.
    std::env::set_current_dir(&root)?;
    let out = args.out.unwrap_or_else(|| PathBuf::from("target/golden"));
    let mut examples: Vec<PathBuf> = std::fs::read_dir("examples")?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        // Study files and their base scene (`study-*.toml`, docs/studies.md) are not scenes
        // to run alone.
        .filter(|p| {
            !p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("study-"))
        })
        .collect();
    examples.sort();
    ensure!(!examples.is_empty(), "no examples in examples/");
    let mut digests = BTreeMap::new();
    for path in &examples {
        let name = path
            .file_stem()
            .context("example without a name")?
            .to_string_lossy()
            .into_owned();
        let dir = match &args.outputs {
            Some(outputs) => outputs.join(&name),
            None => {
                let path = PathBuf::from("examples").join(path.file_name().context("example file")?);
                run_example(&path, &out.join(&name))?;
                out.join(&name)
            }
        };
        digests.extend(digests_of(&name, &dir)?);
    }
    let golden = root.join(GOLDEN_FILE);
    if args.record {
        let text: String = digests.iter().map(|(file, d)| format!("{d}  {file}\n")).collect();
        std::fs::create_dir_all(golden.parent().expect("has a parent"))?;
        ballast_cli::atomic::write_atomic(&golden, text.as_bytes())?;
        println!(
            "golden: recorded {} files of {} examples in {GOLDEN_FILE}",
            digests.len(),
            examples.len()
        );
        return Ok(());
    }
    let expected = read_golden(&golden)?;
    let mut differences = Vec::new();
    for (file, digest) in &expected {
        match digests.get(file) {
            None => differences.push(format!("{file}: not written")),
            Some(d) if d != digest => differences.push(format!("{file}: differs")),
            Some(_) => {}
        }
    }
    for file in digests.keys().filter(|f| !expected.contains_key(*f)) {
        differences.push(format!("{file}: written but not in the golden set"));
    }
    if !differences.is_empty() {
        for d in &differences {
            println!("golden: {d}");
        }
        bail!(
            "{} of {} files differ from {GOLDEN_FILE} (outputs in {})",
            differences.len(),
            expected.len(),
            out.display()
        );
    }
    println!(
        "golden: {} files of {} examples identical to {GOLDEN_FILE}",
        expected.len(),
        examples.len()
    );
    Ok(())
}
