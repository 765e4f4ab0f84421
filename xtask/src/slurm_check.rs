//! `cargo xtask slurm-check`: `ballast study --slurm` on a real one-node Slurm cluster (issue 12).
//!
//! Builds the release `ballast` (`cargo build --release -p ballast-cli`, as CI does) and runs
//! `tests/slurm/run.sh` with it: the script installs Debian's `slurm-wlm` and `munge` where
//! missing, starts a private munged, slurmctld and slurmd on this machine, submits a 4-run
//! study as a job array, waits for it, and checks that its `study.csv` equals that of the same
//! study run here with `--jobs 2` (docs/studies.md). Needs root; not part of `.ci/run`.

use anyhow::{Context, ensure};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Options.
#[derive(clap::Args)]
pub struct Args {
    /// Use this `ballast` binary instead of building the release one.
    #[arg(long)]
    pub ballast: Option<PathBuf>,
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives in the workspace")
        .to_path_buf()
}

/// The release `ballast` of this workspace's target folder (`CARGO_TARGET_DIR`, else `target`).
fn release_binary() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("target"))
        .join("release")
        .join("ballast")
}

/// Runs the check.
pub fn run(args: Args) -> anyhow::Result<()> {
    let root = workspace_root();
    let ballast = match args.ballast {
        Some(path) => path,
        None => {
            let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
            println!("slurm-check: cargo build --release -p ballast-cli");
            let status = Command::new(cargo)
                .args(["build", "--release", "-p", "ballast-cli"])
                .current_dir(&root)
                .status()
                .context("running cargo build")?;
            ensure!(status.success(), "cargo build --release -p ballast-cli failed");
            release_binary()
        }
    };
    ensure!(ballast.is_file(), "{}: no ballast binary", ballast.display());
    let script = root.join("tests/slurm/run.sh");
    let status = Command::new("bash")
        .arg(&script)
        .arg(&ballast)
        .current_dir(&root)
        .status()
        .with_context(|| format!("running {}", script.display()))?;
    ensure!(status.success(), "{} failed ({status})", script.display());
    Ok(())
}
