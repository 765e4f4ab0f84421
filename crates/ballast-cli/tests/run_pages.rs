//! The pictures and pages of a run, on one short run of a small vibrated bed
//! (`tests/data/small-vibrated.toml`: 25 stones rained into a box that vibrates from 0.02 s to
//! 0.08 s; frames coloured by force, a GIF 200 px wide of every fourth frame, VTK):
//! `timeseries.png` (issue 14, point 13), the animation's options (point 15), `report.html`
//! (point 14, without a browser: `cargo xtask report-check` opens it in Chromium), and driven
//! bodies, the scene's colour and the box in VTK (point 10).

use ballast_cli::render::{DRIVEN_BODY_RGB, FIXED_BODY_RGB};
use ballast_cli::rows::{self, ShapeRow};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

fn ballast(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ballast"))
        .args(args)
        .output()
        .expect("run ballast")
}

/// The one run all tests read (run once per test binary, not quiet): its output folder and
/// what it printed on stderr.
fn the_run() -> &'static (tempfile::TempDir, PathBuf, String) {
    static RUN: OnceLock<(tempfile::TempDir, PathBuf, String)> = OnceLock::new();
    RUN.get_or_init(|| {
        let tmp = tempfile::tempdir().expect("temp dir");
        let out = tmp.path().join("out");
        let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/small-vibrated.toml");
        let run = ballast(&[
            "run".as_ref(),
            scene.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
        ]);
        let stderr = String::from_utf8_lossy(&run.stderr).into_owned();
        assert!(run.status.success(), "{stderr}");
        (tmp, out, stderr)
    })
}

/// The output folder of the one run all tests read.
fn run_dir() -> &'static Path {
    &the_run().1
}

/// A copy of the run's folder to change.
fn copy_of_run(name: &str) -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path().join(name);
    copy_dir(run_dir(), &dir);
    (tmp, dir)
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

fn rgba(path: &Path) -> image::RgbaImage {
    image::open(path).expect("decode").to_rgba8()
}

fn close(a: &[u8], b: [u8; 3], tolerance: u8) -> bool {
    a.iter().zip(&b).all(|(x, y)| x.abs_diff(*y) <= tolerance)
}

/// The x range of the columns holding at least 100 pixels of colour `rgb` (a band drawn down
/// every panel, not antialiased text or a line).
fn x_range_of(image: &image::RgbaImage, rgb: [u8; 3]) -> Option<(u32, u32)> {
    (0..image.width())
        .filter(|&x| {
            (0..image.height())
                .filter(|&y| close(&image.get_pixel(x, y).0, rgb, 2))
                .count()
                >= 100
        })
        .fold(None, |r, x| {
            Some(r.map_or((x, x), |(lo, hi): (u32, u32)| (lo.min(x), hi.max(x))))
        })
}

#[test]
fn timeseries_plot_shows_the_phases_and_render_redraws_it() {
    let dir = run_dir();
    let plot = rgba(&dir.join("timeseries.png"));
    // Five panels (no sleeper) of 170 px under a title.
    assert_eq!(plot.width(), 900);
    assert!(
        plot.height() > 5 * 170 && plot.height() < 6 * 170,
        "{}",
        plot.height()
    );
    // The fill (grey, t < 0) left of the vibration (orange, 0.02 s to 0.08 s): both bands
    // drawn at 18 % over white.
    let tint = |rgb: [u8; 3]| rgb.map(|c| (255.0 - 0.18 * (255.0 - f64::from(c))).round() as u8);
    let fill = x_range_of(&plot, tint([120, 120, 120])).expect("a fill band");
    let vibration = x_range_of(&plot, tint([255, 127, 14])).expect("a vibration band");
    assert!(fill.1 < vibration.0, "fill {fill:?}, vibration {vibration:?}");
    // The vibration lasts 0.06 s of the 0.4 s shown; the fill 0.3 s.
    let share = f64::from(vibration.1 - vibration.0) / f64::from(fill.1 - fill.0);
    assert!((share - 0.06 / 0.3).abs() < 0.03, "{share}");

    let samples = ballast_cli::timeseries_plot::read_samples(dir).expect("samples");
    let settings = ballast_cli::settings::RunSettings::read(dir).expect("settings");
    let spec = ballast_cli::timeseries_plot::timeseries_spec(&samples, settings.as_ref());
    let labels: Vec<&str> = spec.panels.iter().map(|p| p.y_label.as_str()).collect();
    assert_eq!(
        labels,
        [
            "porosity",
            "kinetic energy (J)",
            "bed height (mm)",
            "coordination",
            "sliding share"
        ]
    );
    assert!(spec.panels[1].log_y);
    // With a sleeper, its settlement is a sixth panel.
    let mut with_sleeper = samples.clone();
    for s in &mut with_sleeper {
        s.sleeper_settlement = Some(0.001 * s.t.max(0.0));
    }
    let spec = ballast_cli::timeseries_plot::timeseries_spec(&with_sleeper, settings.as_ref());
    assert_eq!(
        spec.panels.last().expect("panel").y_label,
        "sleeper settlement (mm)"
    );

    // `ballast render` draws it again (and the page).
    let (_tmp, copy) = copy_of_run("rendered");
    std::fs::remove_file(copy.join("timeseries.png")).expect("remove");
    std::fs::remove_file(copy.join("report.html")).expect("remove");
    let render = ballast(&["render".as_ref(), copy.as_os_str()]);
    assert!(
        render.status.success(),
        "{}",
        String::from_utf8_lossy(&render.stderr)
    );
    assert_eq!(
        std::fs::read(copy.join("timeseries.png")).expect("redrawn"),
        std::fs::read(dir.join("timeseries.png")).expect("first")
    );
    assert!(copy.join("report.html").exists());
}

#[test]
fn the_animation_follows_the_output_options() {
    let dir = run_dir();
    let frames = std::fs::read_dir(dir.join("frames")).expect("frames").count();
    let bytes = std::fs::read(dir.join("animation.gif")).expect("gif");
    let decoder = image::codecs::gif::GifDecoder::new(std::io::Cursor::new(&bytes)).expect("decoder");
    let decoded = image::AnimationDecoder::into_frames(decoder)
        .collect_frames()
        .expect("frames");
    // Every fourth frame and the last one, 200 px wide.
    let expected = (frames - 1) / 4 + 1 + usize::from(!(frames - 1).is_multiple_of(4));
    assert_eq!(decoded.len(), expected, "{frames} frames");
    assert!(decoded.iter().all(|f| f.buffer().width() == 200));
    // One palette of at most 64 colours plus transparency: the last frame composed from the
    // changed rectangles looks like the last PNG frame scaled down.
    let last_png = rgba(&dir.join("frames").join(format!("{:05}.png", frames - 1)));
    let scaled = image::imageops::resize(
        &last_png,
        200,
        decoded[0].buffer().height(),
        image::imageops::FilterType::Triangle,
    );
    let last_gif = decoded.last().expect("frame").buffer();
    let differing = scaled
        .pixels()
        .zip(last_gif.pixels())
        .filter(|(a, b)| a.0.iter().zip(&b.0).any(|(x, y)| x.abs_diff(*y) > 40))
        .count();
    assert!(
        differing * 50 < scaled.pixels().len(),
        "{differing} of {} pixels differ",
        scaled.pixels().len()
    );
}

#[test]
fn the_report_page_is_self_contained_and_complete() {
    let dir = run_dir();
    let html = std::fs::read_to_string(dir.join("report.html")).expect("report");
    for part in [
        "A small vibrated bed (25 stones)",
        "<h2>Warnings</h2>",
        "<h2>Settings</h2>",
        "vibration of box",
        "<h2>Summary</h2>",
        "final_porosity",
        "src=\"timeseries.png\"",
        "src=\"frames/00000.png\"",
        "src=\"animation.gif\"",
        "src=\"porosity_local.png\"",
        "src=\"force_chains.png\"",
    ] {
        assert!(html.contains(part), "the page lacks `{part}`");
    }
    // Nothing from elsewhere: every reference is a file of the folder.
    assert!(
        !html.contains("http:") && !html.contains("https:") && !html.contains("//"),
        "an outside reference"
    );
    let mut sources = 0;
    for chunk in html.split("src=\"").skip(1) {
        let file = &chunk[..chunk.find('"').expect("closing quote")];
        assert!(dir.join(file).is_file(), "{file} is not in the folder");
        sources += 1;
    }
    assert!(sources >= 6, "{sources} pictures");
}

#[test]
fn the_report_lists_what_a_user_should_see() {
    let summary = serde_json::json!({
        "status": "completed",
        "max_penetration": 0.0012,
        "retries": 3,
        "lost_bodies": 2,
        "fill_settled": false,
    });
    let settings_dir = run_dir();
    let settings = ballast_cli::settings::RunSettings::read(settings_dir)
        .expect("read")
        .expect("settings");
    let warnings = ballast_cli::report::run_warnings(Some(&summary), Some(&settings));
    let all = warnings.join("\n");
    for part in [
        "80 % of the depth of sensitivity d = 1.500 mm",
        "3 steps were retried",
        "2 stones left the box",
        "fill was cut short",
    ] {
        assert!(all.contains(part), "no `{part}` in {all}");
    }
    let calm =
        serde_json::json!({"status": "completed", "max_penetration": 0.0001, "retries": 0, "lost_bodies": 0});
    assert!(ballast_cli::report::run_warnings(Some(&calm), Some(&settings)).is_empty());
}

#[test]
fn driven_walls_the_scenes_colour_and_the_box_in_vtk() {
    let dir = run_dir();
    // The box vibrates: its walls are driven, not fixed, in shapes.csv and drawn so.
    let shapes: Vec<ShapeRow> = rows::read_table(&dir.join("shapes.csv")).expect("shapes");
    let walls: Vec<&ShapeRow> = shapes
        .iter()
        .filter(|s| matches!(s.id, ballast_cli::rows::BodyRef::Wall(_)))
        .collect();
    assert_eq!(walls.len(), 3);
    assert!(walls.iter().all(|w| w.driven && !w.fixed), "{walls:?}");
    let frame = rgba(&dir.join("frames/00000.png"));
    let count = |rgb: [u8; 3]| frame.pixels().filter(|p| close(&p.0, rgb, 1)).count();
    assert!(count(DRIVEN_BODY_RGB) > 1000, "{}", count(DRIVEN_BODY_RGB));
    assert!(count(FIXED_BODY_RGB) < 50, "{}", count(FIXED_BODY_RGB));

    // `ballast render` without `--force` colours by force, as the scene says: the frames come
    // out as the run drew them.
    let (_tmp, copy) = copy_of_run("recoloured");
    let before = std::fs::read(copy.join("frames/00005.png")).expect("frame");
    let render = ballast(&["render".as_ref(), copy.as_os_str()]);
    assert!(
        render.status.success(),
        "{}",
        String::from_utf8_lossy(&render.stderr)
    );
    assert_eq!(
        std::fs::read(copy.join("frames/00005.png")).expect("frame"),
        before
    );

    // The VTK files hold the three walls after the stones (id -1, wall 1).
    let vtp = std::fs::read_to_string(dir.join("vtk/00000.vtp")).expect("vtp");
    let array = |name: &str| -> Vec<i64> {
        let start = vtp.find(&format!("Name=\"{name}\"")).expect("array");
        let body = &vtp[start..];
        let body = &body[body.find('>').expect("tag end") + 1..body.find("</DataArray>").expect("end")];
        body.split_whitespace()
            .map(|v| v.parse().expect("integer"))
            .collect()
    };
    let (ids, wall) = (array("id"), array("wall"));
    assert_eq!(wall.iter().filter(|w| **w == 1).count(), 3);
    assert_eq!(ids.len(), wall.len());
    assert!(ids.iter().zip(&wall).all(|(id, w)| (*w == 1) == (*id == -1)));
    assert!(vtp.contains(&format!("NumberOfPolys=\"{}\"", shapes.len())));
}

/// `wall_time_s` covers writing the final outputs (issue 14, point 10): this run's frames, GIF,
/// VTK and plots take far longer than reading and building its scene, so a wall time taken
/// before them would fall short of the three phases' sum. A line on stderr (not only the bar,
/// which is drawn only on a terminal) says the outputs are being written.
#[test]
fn the_wall_time_includes_writing_the_outputs_and_the_run_says_it_writes_them() {
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run_dir().join("summary.json")).expect("summary"))
            .expect("json");
    let seconds = |key: &str| {
        summary[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{key} in {summary}"))
    };
    let (wall, fill, main, outputs) = (
        seconds("wall_time_s"),
        seconds("fill_wall_time_s"),
        seconds("main_wall_time_s"),
        seconds("output_wall_time_s"),
    );
    assert!(outputs > 0.0, "output_wall_time_s = {outputs}");
    assert!(
        wall >= fill + main + outputs,
        "wall {wall} s < fill {fill} s + main {main} s + outputs {outputs} s"
    );
    let stderr = &the_run().2;
    let line = stderr
        .lines()
        .find(|l| l.contains("writing the final outputs"))
        .unwrap_or_else(|| panic!("no line about the final outputs in {stderr:?}"));
    // The time reached is the scene's duration (0.1 s), to within the last step.
    let reached: f64 = line
        .strip_prefix("t = ")
        .and_then(|rest| rest.split(' ').next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no time in {line:?}"));
    assert!((reached - 0.1).abs() < 1e-4, "{line}");
}
