//! Two outputs a person looks at outside the run (issue 14, point 10): `ballast render` colours
//! the frames as the scene's `output.color` says, and the VTK files hold the box's walls, so
//! the box is visible in ParaView.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scene_text() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scenes/determinism.toml");
    std::fs::read_to_string(path).unwrap()
}

/// The determinism scene (a vibrated box of 40 stones) with `output` lines added.
fn scene_with_output(dir: &Path, name: &str, lines: &str) -> PathBuf {
    let text = scene_text().replace(
        "[output]\nevery = 0.01\n",
        &format!("[output]\nevery = 0.01\n{lines}\n"),
    );
    assert!(text.contains(lines));
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn ballast(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ballast"))
        .args(args)
        .output()
        .unwrap()
}

fn run(scene: &Path, out: &Path) {
    let output = ballast(&[
        "run".as_ref(),
        scene.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
        "--duration".as_ref(),
        "0.03".as_ref(),
        "--max-fill-time".as_ref(),
        "0.05".as_ref(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// Renders `out` again with `ballast render` and returns its last frame's pixels.
fn rendered_last_frame(out: &Path) -> Vec<u8> {
    std::fs::remove_dir_all(out.join("frames")).expect("the run made frames");
    let output = ballast(&["render".as_ref(), out.as_os_str()]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let mut frames: Vec<PathBuf> = std::fs::read_dir(out.join("frames"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    frames.sort();
    image::open(frames.last().expect("frames"))
        .unwrap()
        .to_rgb8()
        .into_raw()
}

#[test]
fn render_colours_the_frames_as_the_scene_says() {
    let tmp = tempfile::tempdir().unwrap();
    let mut pictures = Vec::new();
    for color in ["velocity", "force"] {
        let scene = scene_with_output(
            tmp.path(),
            &format!("{color}.toml"),
            &format!("frames = true\ncolor = \"{color}\""),
        );
        let out = tmp.path().join(color);
        run(&scene, &out);
        pictures.push(rendered_last_frame(&out));
    }
    // The runs are the same but for the colour: a render that ignored the scene's colour would
    // draw both by velocity, pixel for pixel alike.
    assert_eq!(pictures[0].len(), pictures[1].len());
    let differing = pictures[0]
        .chunks(3)
        .zip(pictures[1].chunks(3))
        .filter(|(a, b)| a != b)
        .count();
    assert!(
        differing > 1000,
        "only {differing} pixels differ between the velocity and force renders"
    );
}

#[test]
fn the_vtk_files_hold_the_walls_of_the_box() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = scene_with_output(tmp.path(), "vtk.toml", "vtk = true");
    let out = tmp.path().join("out");
    run(&scene, &out);
    let mut files: Vec<PathBuf> = std::fs::read_dir(out.join("vtk"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "vtp"))
        .collect();
    files.sort();
    let last = std::fs::read_to_string(files.last().expect("vtp files")).unwrap();
    // The `wall` cell array: one value per polygon, 1 for a wall of the box.
    let start = last.find("Name=\"wall\"").expect("a wall array");
    let values = &last[start..];
    let values = &values[values.find('>').unwrap() + 1..values.find("</DataArray>").unwrap()];
    let walls = values.split_whitespace().filter(|v| *v == "1").count();
    let stones = values.split_whitespace().filter(|v| *v == "0").count();
    // The container: a floor and two side walls; the 40 stones of the fill.
    assert_eq!(walls, 3, "wall flags: {values}");
    assert_eq!(stones, 40, "wall flags: {values}");
}
