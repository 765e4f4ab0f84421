//! `cargo xtask report-check`: the run page `report.html` in a real browser (issue 14, point 14).
//!
//! Runs the main example (`examples/vibro-vertical.toml`) at CI's shortened duration (as
//! `cargo xtask golden` does) into `target/report-check/`, then opens its `report.html` in
//! headless Chromium twice: once for a screenshot (checked not blank: enough non-white pixels
//! and colours), once dumping the DOM after the page's load event, in which the page's inline
//! script has written how many of its pictures loaded (`data-images-loaded` against
//! `data-images-total` on `<body>`). Debian's `chromium` is installed with `apt-get` where no
//! Chromium is found; when it cannot be installed (no apt, not root, no network) the check says
//! so in one line and stops without failing.

use anyhow::{Context, bail, ensure};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Options.
#[derive(clap::Args)]
pub struct Args {
    /// Where the run writes (default `target/report-check`).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Width and height of the screenshot, px.
pub const WINDOW: (u32, u32) = (1100, 4000);
/// Share of the screenshot's pixels that must not be white.
pub const MIN_INKED_SHARE: f64 = 0.05;
/// Distinct colours the screenshot must have (text alone has a few dozen).
pub const MIN_COLOURS: usize = 200;

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives in the workspace")
        .to_path_buf()
}

/// A Chromium on the PATH.
fn find_chromium() -> Option<String> {
    [
        "chromium",
        "chromium-browser",
        "google-chrome",
        "google-chrome-stable",
    ]
    .into_iter()
    .find(|name| {
        Command::new(name)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    })
    .map(str::to_owned)
}

/// Installs Debian's `chromium` with apt-get; the reason when it cannot.
fn install_chromium() -> Result<(), String> {
    println!("report-check: no Chromium found; installing Debian's `chromium` with apt-get");
    let install = || {
        Command::new("apt-get")
            .args(["install", "-y", "--no-install-recommends", "chromium"])
            .env("DEBIAN_FRONTEND", "noninteractive")
            .status()
    };
    match install() {
        Err(e) => return Err(format!("apt-get cannot be run ({e})")),
        Ok(s) if s.success() => return Ok(()),
        Ok(_) => {}
    }
    // The package lists may be missing or stale.
    let update = Command::new("apt-get").args(["update"]).status();
    if !update.is_ok_and(|s| s.success()) {
        return Err("`apt-get update` failed (not root, or no network)".to_owned());
    }
    match install() {
        Ok(s) if s.success() => Ok(()),
        _ => Err("`apt-get install -y chromium` failed".to_owned()),
    }
}

/// The common arguments of a headless Chromium run (no sandbox: CI containers run as root).
fn headless(chromium: &str) -> Command {
    let mut command = Command::new(chromium);
    command.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--hide-scrollbars",
        "--allow-file-access-from-files",
        "--virtual-time-budget=15000",
    ]);
    command
}

/// Checks that the screenshot at `path` is not blank.
pub fn check_screenshot(path: &Path) -> anyhow::Result<(f64, usize)> {
    let image = image::open(path)
        .with_context(|| path.display().to_string())?
        .to_rgb8();
    let pixels = image.pixels().len().max(1);
    let inked = image.pixels().filter(|p| p.0.iter().any(|c| *c < 245)).count();
    let mut colours: Vec<[u8; 3]> = image.pixels().map(|p| p.0).collect();
    colours.sort_unstable();
    colours.dedup();
    let share = inked as f64 / pixels as f64;
    ensure!(
        share >= MIN_INKED_SHARE && colours.len() >= MIN_COLOURS,
        "{}: the screenshot looks blank ({:.1} % inked, {} colours)",
        path.display(),
        100.0 * share,
        colours.len()
    );
    Ok((share, colours.len()))
}

/// `(loaded, total)` from the dumped DOM's `<body data-images-loaded=.. data-images-total=..>`.
pub fn images_loaded(dom: &str) -> Option<(usize, usize)> {
    let number = |name: &str| -> Option<usize> {
        let start = dom.find(&format!("{name}=\""))? + name.len() + 2;
        dom[start..].split('"').next()?.parse().ok()
    };
    Some((number("data-images-loaded")?, number("data-images-total")?))
}

/// Runs the check.
pub fn run(args: Args) -> anyhow::Result<()> {
    let chromium = match find_chromium() {
        Some(c) => c,
        None => match install_chromium() {
            Ok(()) => find_chromium().context("chromium was installed but does not run")?,
            Err(reason) => {
                println!(
                    "report-check: SKIPPED: Chromium is not installed and could not be installed: {reason}"
                );
                return Ok(());
            }
        },
    };
    let out = args
        .out
        .unwrap_or_else(|| workspace_root().join("target/report-check"));
    let run_dir = out.join("vibro-vertical");
    println!(
        "report-check: running examples/vibro-vertical.toml (short) into {}",
        run_dir.display()
    );
    crate::golden::run_example(&workspace_root().join("examples/vibro-vertical.toml"), &run_dir)?;
    let page = run_dir.join(ballast_cli::report::REPORT_FILE).canonicalize()?;
    let url = format!("file://{}", page.display());

    let screenshot = out.join("report-screenshot.png");
    let shot = headless(&chromium)
        .arg(format!("--screenshot={}", screenshot.display()))
        .arg(format!("--window-size={},{}", WINDOW.0, WINDOW.1))
        .arg(&url)
        .output()
        .with_context(|| format!("running {chromium}"))?;
    if !shot.status.success() || !screenshot.exists() {
        bail!(
            "{chromium} took no screenshot: {}",
            String::from_utf8_lossy(&shot.stderr)
        );
    }
    let (share, colours) = check_screenshot(&screenshot)?;

    let dump = headless(&chromium)
        .arg("--dump-dom")
        .arg(&url)
        .output()
        .with_context(|| format!("running {chromium}"))?;
    let dom = String::from_utf8_lossy(&dump.stdout);
    let (loaded, total) = images_loaded(&dom).with_context(|| {
        format!(
            "the page's load script did not run: {}",
            String::from_utf8_lossy(&dump.stderr)
        )
    })?;
    ensure!(total >= 6, "the page shows {total} pictures, expected at least 6");
    ensure!(loaded == total, "{loaded} of the page's {total} pictures loaded");
    println!(
        "report-check: OK: {} in {chromium}: {loaded} of {total} pictures loaded; screenshot {} \
         ({:.0} % inked, {colours} colours)",
        page.display(),
        screenshot.display(),
        100.0 * share
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_counts_of_the_load_script() {
        let dom = r#"<html><body data-images-loaded="6" data-images-total="7"><h1>x</h1>"#;
        assert_eq!(images_loaded(dom), Some((6, 7)));
        assert_eq!(images_loaded("<body>"), None);
    }
}
