//! Tests of the output writers: atomic files, rendered frames, force chains, GIFs, charts and
//! VTK files (the VTK files are read back by VTK itself through `tests/read_vtk.py`).

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use ballast_cli::atomic::{is_temp_file_for, write_atomic, write_atomic_with};
use ballast_cli::chart::{ChartError, ChartSpec, HeatmapSpec, Series, SeriesStyle, heatmap, line_chart};
use ballast_cli::render::{
    ColorBy, DrawnBody, DrawnContact, FIXED_BODY_RGB, FrameView, PictureKind, RenderError, RgbaFrame,
    draw_frame, picture_geometry, render_force_chains, render_frame, viridis, write_gif,
    write_gif_from_files,
};
use ballast_cli::vtk::{VtkBody, write_pvd, write_vtp};
use ballast_geom::Vec2;
use image::{AnimationDecoder, GenericImageView};

// ---------------------------------------------------------------------------------------------
// Helpers

fn square(center: Vec2, half: f64) -> Vec<Vec2> {
    vec![
        center + Vec2::new(-half, -half),
        center + Vec2::new(half, -half),
        center + Vec2::new(half, half),
        center + Vec2::new(-half, half),
    ]
}

fn regular_polygon(center: Vec2, radius: f64, sides: usize, phase: f64) -> Vec<Vec2> {
    (0..sides)
        .map(|k| {
            let angle = phase + std::f64::consts::TAU * k as f64 / sides as f64;
            center + radius * Vec2::new(angle.cos(), angle.sin())
        })
        .collect()
}

fn rgb_at(image: &image::RgbaImage, (x, y): (f64, f64)) -> [u8; 3] {
    let pixel = image.get_pixel(x.round() as u32, y.round() as u32).0;
    [pixel[0], pixel[1], pixel[2]]
}

fn close(a: [u8; 3], b: [u8; 3], tolerance: i32) -> bool {
    a.iter()
        .zip(b.iter())
        .all(|(x, y)| (i32::from(*x) - i32::from(*y)).abs() <= tolerance)
}

fn is_dark(pixel: [u8; 3]) -> bool {
    pixel.iter().all(|channel| *channel < 90)
}

/// A small scene: a floor (fixed), a slow and a fast square stone, and a hexagon.
fn scene() -> (Vec<DrawnBody>, FrameView) {
    let bodies = vec![
        DrawnBody {
            vertices: vec![
                Vec2::new(-0.05, -0.05),
                Vec2::new(1.05, -0.05),
                Vec2::new(1.05, 0.0),
                Vec2::new(-0.05, 0.0),
            ],
            value: 0.0,
            fixed: true,
            driven: false,
        },
        DrawnBody {
            vertices: square(Vec2::new(0.2, 0.1), 0.1),
            value: 0.0,
            fixed: false,
            driven: false,
        },
        DrawnBody {
            vertices: square(Vec2::new(0.5, 0.1), 0.1),
            value: 2.0,
            fixed: false,
            driven: false,
        },
        DrawnBody {
            vertices: regular_polygon(Vec2::new(0.8, 0.12), 0.12, 6, 0.2),
            value: 1.0,
            fixed: false,
            driven: false,
        },
    ];
    let view = FrameView::new(Vec2::new(-0.05, -0.05), Vec2::new(1.05, 0.5), 660);
    (bodies, view)
}

fn scratch() -> tempfile::TempDir {
    tempfile::tempdir().expect("temporary directory")
}

// ---------------------------------------------------------------------------------------------
// Atomic writes

/// Not a test but the child process of `kill_writer_midway`, which starts this executable
/// with `--ignored --exact atomic_child_writer` and the environment variable set: it writes
/// slowly into the target until it is killed. Ignored, so a plain `cargo test` neither runs
/// it nor counts it as a passing test; run by hand without the variable it fails.
#[test]
#[ignore = "child process of the killed-writer tests, started by kill_writer_midway"]
fn atomic_child_writer() {
    let target = std::env::var("BALLAST_ATOMIC_CHILD_TARGET")
        .expect("atomic_child_writer runs only as the child of kill_writer_midway");
    let result: std::io::Result<()> = write_atomic_with(Path::new(&target), |writer| {
        for line in 0..200_000 {
            writeln!(writer, "row {line}, partial content that must never be seen")?;
            writer.flush()?;
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(())
    });
    result.expect("child writer");
}

fn temp_files_for(directory: &Path, target_name: &str) -> Vec<PathBuf> {
    fs::read_dir(directory)
        .expect("read directory")
        .filter_map(Result::ok)
        .filter(|entry| is_temp_file_for(&entry.file_name().to_string_lossy(), target_name))
        .map(|entry| entry.path())
        .collect()
}

fn kill_writer_midway(directory: &Path, target: &Path) {
    let mut child = Command::new(std::env::current_exe().expect("test executable"))
        .args([
            "--ignored",
            "--exact",
            "atomic_child_writer",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("BALLAST_ATOMIC_CHILD_TARGET", target)
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("spawn child writer");
    let target_name = target.file_name().expect("name").to_string_lossy().into_owned();
    let started = Instant::now();
    // Wait until the child has written a good part of its data, so the kill lands mid-write.
    loop {
        let written: u64 = temp_files_for(directory, &target_name)
            .iter()
            .filter_map(|path| fs::metadata(path).ok())
            .map(|metadata| metadata.len())
            .sum();
        if written > 4_000 {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "child writer produced no temporary file"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().expect("kill child");
    child.wait().expect("reap child");
}

#[test]
fn killed_writer_leaves_no_partial_target() {
    let directory = scratch();
    let fresh = directory.path().join("fresh.csv");
    kill_writer_midway(directory.path(), &fresh);
    assert!(!fresh.exists(), "a killed writer exposed a partial file");

    let existing = directory.path().join("existing.csv");
    write_atomic(&existing, b"complete old content\n").expect("write old");
    kill_writer_midway(directory.path(), &existing);
    assert_eq!(
        fs::read(&existing).expect("read old"),
        b"complete old content\n",
        "a killed writer damaged the previous complete file"
    );
}

#[test]
fn failed_render_leaves_no_file() {
    let directory = scratch();
    let target = directory.path().join("frame.png");
    let (mut bodies, view) = scene();
    bodies[2].vertices[1].x = f64::NAN;
    let result = render_frame(&bodies, None, &view, ColorBy::Velocity, (0.0, 2.0), 0.0, &target);
    assert!(matches!(result, Err(RenderError::NonFiniteVertex { body: 2 })));
    let result = render_frame(
        &[DrawnBody {
            vertices: vec![Vec2::ZERO],
            value: 0.0,
            fixed: false,
            driven: false,
        }],
        None,
        &view,
        ColorBy::Velocity,
        (0.0, 2.0),
        0.0,
        &target,
    );
    assert!(matches!(result, Err(RenderError::DegenerateBody { .. })));
    let result = render_frame(&[], None, &view, ColorBy::Velocity, (1.0, 0.0), 0.0, &target);
    assert!(matches!(result, Err(RenderError::InvalidValueRange { .. })));
    assert_eq!(fs::read_dir(directory.path()).expect("dir").count(), 0);
}

// ---------------------------------------------------------------------------------------------
// Frames

#[test]
fn frame_colours_aspect_and_text() {
    let directory = scratch();
    let path = directory.path().join("frame.png");
    let (bodies, view) = scene();
    render_frame(&bodies, None, &view, ColorBy::Velocity, (0.0, 2.0), 0.125, &path).expect("render");
    let image = image::open(&path).expect("decode PNG").to_rgba8();
    let geometry = picture_geometry(&view, PictureKind::Frame).expect("geometry");
    assert_eq!(image.dimensions(), (geometry.width_px, geometry.height_px));
    assert_eq!(geometry.width_px, 660);
    // World strip: 0.55 m tall at 600 px/m.
    assert_eq!(geometry.world_height_px, 330);
    assert!(geometry.header_px > 10 && geometry.footer_px > 40);

    // Stone colours: value 0 -> viridis(0), 2 -> viridis(1), 1 -> viridis(0.5); floor grey.
    let at = |point: Vec2| rgb_at(&image, geometry.to_pixel(point));
    assert!(close(at(Vec2::new(0.2, 0.1)), viridis(0.0), 2));
    assert!(close(at(Vec2::new(0.5, 0.1)), viridis(1.0), 2));
    assert!(close(at(Vec2::new(0.8, 0.12)), viridis(0.5), 2));
    assert!(close(at(Vec2::new(0.6, -0.025)), FIXED_BODY_RGB, 2));
    // Empty space stays white.
    assert_eq!(at(Vec2::new(0.5, 0.4)), [255, 255, 255]);

    // Aspect: the 0.2 m square is as wide as it is tall in pixels (y flipped, same scale).
    let target = viridis(1.0);
    let (cx, cy) = geometry.to_pixel(Vec2::new(0.5, 0.1));
    let run = |dx: i32, dy: i32| {
        let mut length = 0;
        for step in -90..=90 {
            let x = f64::from(cx as i32 + step * dx);
            let y = f64::from(cy as i32 + step * dy);
            if close(rgb_at(&image, (x, y)), target, 6) {
                length += 1;
            }
        }
        length
    };
    let (horizontal, vertical) = (run(1, 0), run(0, 1));
    assert!((horizontal - 120i32).abs() <= 3, "width {horizontal} px");
    assert!((horizontal - vertical).abs() <= 2, "{horizontal} x {vertical}");
    // The top of the square is up in the image: the pixel 0.08 m above the centre is inside,
    // the pixel 0.12 m above is not.
    assert!(close(at(Vec2::new(0.5, 0.18)), target, 2));
    assert!(!close(at(Vec2::new(0.5, 0.22)), target, 30));

    // Time text in the header: dark pixels there, and none in a blank header column far right.
    let header_dark = (0..geometry.header_px)
        .flat_map(|y| (0..geometry.width_px / 3).map(move |x| (x, y)))
        .filter(|&(x, y)| is_dark(rgb_at(&image, (f64::from(x), f64::from(y)))))
        .count();
    assert!(header_dark > 40, "only {header_dark} text pixels in the header");

    // Colour bar in the footer: both ends of the colormap appear on one row.
    let bar_row = (geometry.header_px + geometry.world_height_px) as usize;
    let rows: Vec<u32> = (bar_row..geometry.height_px as usize).map(|y| y as u32).collect();
    let row_with_bar = rows
        .iter()
        .find(|&&y| {
            let row: Vec<[u8; 3]> = (0..geometry.width_px)
                .map(|x| rgb_at(&image, (f64::from(x), f64::from(y))))
                .collect();
            row.iter().any(|p| close(*p, viridis(0.0), 8)) && row.iter().any(|p| close(*p, viridis(1.0), 8))
        })
        .copied();
    let row_with_bar = row_with_bar.expect("no colour bar row in the footer");
    // Text below the bar (tick labels and the quantity name).
    let text_below = (row_with_bar + 1..geometry.height_px)
        .flat_map(|y| (0..geometry.width_px).map(move |x| (x, y)))
        .filter(|&(x, y)| is_dark(rgb_at(&image, (f64::from(x), f64::from(y)))))
        .count();
    assert!(text_below > 150, "only {text_below} label pixels under the bar");
}

#[test]
fn frame_with_contact_overlay_draws_haloed_segments() {
    let (bodies, view) = scene();
    let contacts = [DrawnContact {
        from: Vec2::new(0.2, 0.1),
        to: Vec2::new(0.5, 0.1),
        force: 10.0,
    }];
    let plain = draw_frame(&bodies, None, &view, ColorBy::Force, (0.0, 2.0), 0.0).expect("plain");
    let overlay = draw_frame(&bodies, Some(&contacts), &view, ColorBy::Force, (0.0, 2.0), 0.0).expect("o");
    let geometry = picture_geometry(&view, PictureKind::Frame).expect("geometry");
    let (x, y) = geometry.to_pixel(Vec2::new(0.35, 0.1));
    let pixel = |frame: &RgbaFrame| {
        let [r, g, b, _] = frame.pixel(x as u32, y as u32).expect("inside");
        [r, g, b]
    };
    // On the line: the light core; on the gap between stones the background was white.
    assert!(
        close(pixel(&overlay), [250, 250, 250], 3),
        "{:?}",
        pixel(&overlay)
    );
    // Just inside the dark stone the line passes over, the core replaces viridis(0).
    let (sx, sy) = geometry.to_pixel(Vec2::new(0.25, 0.1));
    let at = |frame: &RgbaFrame, x: f64, y: f64| {
        let [r, g, b, _] = frame.pixel(x as u32, y as u32).expect("inside");
        [r, g, b]
    };
    assert!(close(at(&plain, sx, sy), viridis(0.0), 2));
    assert!(close(at(&overlay, sx, sy), [250, 250, 250], 3));
    // The halo: a few pixels off the line it is dark over the white gap.
    let halo_found = (1..40).any(|dy| is_dark(at(&overlay, x, y + f64::from(dy))));
    let column: Vec<[u8; 3]> = (0..40).map(|dy| at(&overlay, x, y + f64::from(dy))).collect();
    assert!(halo_found, "{column:?}");
    assert!(!is_dark(pixel(&plain)));
}

#[test]
fn force_chain_widths_scale_with_force() {
    let directory = scratch();
    let path = directory.path().join("chains.png");
    let bodies: Vec<DrawnBody> = (0..3)
        .flat_map(|row| {
            (0..3).map(move |col| DrawnBody {
                vertices: square(Vec2::new(0.1 + 0.2 * col as f64, 0.1 + 0.2 * row as f64), 0.1),
                value: 0.0,
                fixed: false,
                driven: false,
            })
        })
        .collect();
    let centre = |col: usize, row: usize| Vec2::new(0.1 + 0.2 * col as f64, 0.1 + 0.2 * row as f64);
    let contacts = [
        DrawnContact {
            from: centre(0, 0),
            to: centre(1, 0),
            force: 100.0,
        },
        DrawnContact {
            from: centre(0, 2),
            to: centre(1, 2),
            force: 50.0,
        },
        DrawnContact {
            from: centre(2, 0),
            to: centre(2, 1),
            force: 0.0,
        },
    ];
    let view = FrameView::new(Vec2::ZERO, Vec2::new(0.6, 0.6), 600);
    render_force_chains(&bodies, &contacts, &view, 1.5, &path).expect("render");
    let image = image::open(&path).expect("decode").to_rgba8();
    let geometry = picture_geometry(&view, PictureKind::ForceChains).expect("geometry");
    assert_eq!(image.dimensions(), (geometry.width_px, geometry.height_px));
    assert_eq!(geometry.footer_px, 0);

    let thickness = |at: Vec2| {
        let (x, y) = geometry.to_pixel(at);
        (-60..=60)
            .filter(|dy| is_dark(rgb_at(&image, (x, y + f64::from(*dy)))))
            .count() as f64
    };
    let strong = thickness(Vec2::new(0.2, 0.1));
    let weak = thickness(Vec2::new(0.2, 0.5));
    // Mean stone size: equivalent diameter of a 0.2 m square = 0.2257 m = 225.7 px; the
    // strongest segment is 0.4 of that.
    let expected_strong = 0.4 * 2.0 * (0.04 / std::f64::consts::PI).sqrt() * 1000.0;
    assert!(
        (strong - expected_strong).abs() <= 3.0,
        "strong {strong} vs {expected_strong}"
    );
    assert!(
        (weak - strong / 2.0).abs() <= 3.0,
        "weak {weak} vs strong {strong}"
    );
    // A zero force draws nothing.
    assert_eq!(thickness(Vec2::new(0.5, 0.2)) as u32, 0);
    // Stones are light grey outlines: a stone interior far from chains is light.
    let interior = rgb_at(&image, geometry.to_pixel(Vec2::new(0.5, 0.5)));
    assert!(interior.iter().all(|c| *c > 200), "{interior:?}");
}

// ---------------------------------------------------------------------------------------------
// GIF

#[test]
fn gif_has_all_frames_loops_and_rejects_size_mismatch() {
    let directory = scratch();
    let (bodies, view) = scene();
    let frames: Vec<RgbaFrame> = (0..3)
        .map(|k| {
            let mut moved = bodies.clone();
            for vertex in &mut moved[2].vertices {
                vertex.y += 0.05 * k as f64;
            }
            draw_frame(&moved, None, &view, ColorBy::Velocity, (0.0, 2.0), 0.1 * k as f64).expect("frame")
        })
        .collect();
    let path = directory.path().join("run.gif");
    write_gif(&frames, 120, &path).expect("gif");
    let bytes = fs::read(&path).expect("read gif");
    assert!(bytes.starts_with(b"GIF89a"));
    // Infinite repeat is the NETSCAPE2.0 application extension with loop count 0.
    let netscape = bytes
        .windows(11)
        .position(|window| window == b"NETSCAPE2.0")
        .expect("looping extension");
    assert_eq!(&bytes[netscape + 11..netscape + 15], &[3, 1, 0, 0]);
    let decoder = image::codecs::gif::GifDecoder::new(std::io::Cursor::new(&bytes)).expect("dec");
    let decoded = decoder.into_frames().collect_frames().expect("frames");
    assert_eq!(decoded.len(), 3);
    for frame in &decoded {
        assert_eq!(frame.delay().numer_denom_ms(), (120, 1));
        assert_eq!(frame.buffer().dimensions(), (frames[0].width, frames[0].height));
    }
    // Frames differ (the stone moved).
    assert_ne!(decoded[0].buffer().as_raw(), decoded[2].buffer().as_raw());

    // From PNG files, streaming.
    let mut paths = Vec::new();
    for (index, frame) in frames.iter().enumerate() {
        let frame_path = directory.path().join(format!("frame_{index:04}.png"));
        frame.write_png(&frame_path).expect("png");
        paths.push(frame_path);
    }
    let from_files = directory.path().join("from_files.gif");
    write_gif_from_files(&paths, 50, &from_files).expect("gif from files");
    let decoded = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
        fs::File::open(&from_files).expect("open"),
    ))
    .expect("decoder")
    .into_frames()
    .collect_frames()
    .expect("frames");
    assert_eq!(decoded.len(), 3);

    // Mismatched sizes and empty input are errors and write nothing.
    let small = draw_frame(
        &bodies,
        None,
        &FrameView::new(view.world_min, view.world_max, 200),
        ColorBy::Velocity,
        (0.0, 2.0),
        0.0,
    )
    .expect("small frame");
    let bad = directory.path().join("bad.gif");
    let result = write_gif(&[frames[0].clone(), small], 100, &bad);
    assert!(matches!(
        result,
        Err(RenderError::FrameSizeMismatch { index: 1, .. })
    ));
    assert!(matches!(write_gif(&[], 100, &bad), Err(RenderError::NoFrames)));
    assert!(!bad.exists());
}

// ---------------------------------------------------------------------------------------------
// Charts

fn background_fraction(image: &image::DynamicImage) -> f64 {
    let (width, height) = image.dimensions();
    let white = image
        .pixels()
        .filter(|(_, _, pixel)| pixel.0[..3] == [255, 255, 255])
        .count();
    white as f64 / f64::from(width * height)
}

fn contains_colour(image: &image::DynamicImage, rgb: [u8; 3], tolerance: i32) -> usize {
    image
        .pixels()
        .filter(|(_, _, pixel)| close([pixel.0[0], pixel.0[1], pixel.0[2]], rgb, tolerance))
        .count()
}

fn grading_spec() -> ChartSpec {
    let mut spec = ChartSpec::new("Grading curve", "sieve size (mm)", "passing (%)");
    spec.log_x = true;
    spec.series = vec![
        Series::line(
            "target",
            vec![
                (22.4, 0.0),
                (31.5, 15.0),
                (40.0, 45.0),
                (50.0, 80.0),
                (63.0, 100.0),
            ],
        ),
        Series {
            name: "generated".into(),
            points: vec![
                (22.4, 1.0),
                (31.5, 17.0),
                (40.0, 43.0),
                (50.0, 79.0),
                (63.0, 100.0),
            ],
            style: SeriesStyle::Markers,
            color: Some([214, 39, 40]),
        },
    ];
    spec
}

#[test]
fn line_chart_png_and_svg() {
    let directory = scratch();
    let png = directory.path().join("grading.png");
    let spec = grading_spec();
    line_chart(&png, &spec).expect("png chart");
    let image = image::open(&png).expect("decode");
    assert_eq!(image.dimensions(), spec.size_px);
    assert!(fs::metadata(&png).expect("meta").len() > 10_000);
    let background = background_fraction(&image);
    assert!(background > 0.5 && background < 0.99, "background {background}");
    // Palette blue line and the explicit red markers are drawn.
    assert!(contains_colour(&image, [31, 119, 180], 10) > 300);
    assert!(contains_colour(&image, [214, 39, 40], 10) > 100);

    let svg = directory.path().join("porosity.svg");
    let mut spec = ChartSpec::new("Porosity", "time (s)", "porosity (-)");
    spec.log_y = true;
    spec.series = vec![Series::line(
        "",
        (0..50)
            .map(|k| (k as f64 * 0.1, 0.4 - 0.002 * k as f64))
            .collect(),
    )];
    line_chart(&svg, &spec).expect("svg chart");
    let text = fs::read_to_string(&svg).expect("read svg");
    assert!(text.starts_with("<svg"));
    assert!(text.contains("Porosity") && text.contains("time (s)"));
    assert!(text.contains("<polyline"));

    // No data, bad extension: errors, nothing written.
    let mut empty = ChartSpec::new("e", "x", "y");
    empty.log_x = true;
    empty.series = vec![Series::line("neg", vec![(-1.0, 1.0), (0.0, 2.0)])];
    let never = directory.path().join("never.png");
    assert!(matches!(line_chart(&never, &empty), Err(ChartError::NoData)));
    let wrong = directory.path().join("chart.bmp");
    assert!(matches!(
        line_chart(&wrong, &grading_spec()),
        Err(ChartError::UnsupportedFormat(_))
    ));
    assert!(!never.exists() && !wrong.exists());
}

#[test]
fn heatmap_orientation_and_colour_bar() {
    let directory = scratch();
    let path = directory.path().join("porosity_map.png");
    let (rows, cols) = (8, 16);
    // Porosity rising with height; one cell without data.
    let mut values: Vec<f64> = (0..rows * cols)
        .map(|index| 0.30 + 0.1 * (index / cols) as f64 / (rows - 1) as f64)
        .collect();
    values[3] = f64::NAN;
    let spec = HeatmapSpec {
        title: "Local porosity".into(),
        value_label: "porosity (-)".into(),
        rows,
        cols,
        values,
        world_min: Vec2::new(0.0, 0.0),
        world_max: Vec2::new(2.0, 1.0),
        value_range: None,
        width_px: 900,
        row_edges: Vec::new(),
        masked: Vec::new(),
        masked_label: None,
    };
    heatmap(&path, &spec).expect("heatmap");
    let image = image::open(&path).expect("decode").to_rgba8();
    assert_eq!(image.width(), 900);
    assert!(image.height() > 300 && image.height() < 700, "{}", image.height());
    let low = viridis(0.0);
    let high = viridis(1.0);
    let mean_row = |rgb: [u8; 3]| {
        let rows: Vec<u32> = image
            .enumerate_pixels()
            .filter(|(x, _, pixel)| *x < 700 && close([pixel[0], pixel[1], pixel[2]], rgb, 3))
            .map(|(_, y, _)| y)
            .collect();
        assert!(rows.len() > 500, "colour {rgb:?} covers {} pixels", rows.len());
        rows.iter().map(|y| f64::from(*y)).sum::<f64>() / rows.len() as f64
    };
    // Row 0 is the bottom: the low values are drawn below the high values.
    assert!(mean_row(low) > mean_row(high) + 100.0);
    // Aspect: the high-value band (top row, 2 m x 0.125 m) is 16 times wider than tall.
    let band: Vec<(u32, u32)> = image
        .enumerate_pixels()
        .filter(|(x, _, pixel)| *x < 700 && close([pixel[0], pixel[1], pixel[2]], high, 3))
        .map(|(x, y, _)| (x, y))
        .collect();
    let (min_x, max_x) = band
        .iter()
        .fold((u32::MAX, 0), |(lo, hi), p| (lo.min(p.0), hi.max(p.0)));
    let (min_y, max_y) = band
        .iter()
        .fold((u32::MAX, 0), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
    let ratio = f64::from(max_x - min_x + 1) / f64::from(max_y - min_y + 1);
    assert!((ratio - 16.0).abs() < 1.0, "band aspect {ratio}");
    // The colour bar on the right shows the whole map.
    let right_panel_has = |rgb: [u8; 3]| {
        image
            .enumerate_pixels()
            .any(|(x, _, pixel)| x > 720 && close([pixel[0], pixel[1], pixel[2]], rgb, 3))
    };
    assert!(right_panel_has(low) && right_panel_has(viridis(0.5)) && right_panel_has(high));

    let bad = HeatmapSpec {
        values: vec![0.0; 3],
        ..spec
    };
    assert!(matches!(
        heatmap(&directory.path().join("bad.png"), &bad),
        Err(ChartError::InvalidGrid(_))
    ));
}

// ---------------------------------------------------------------------------------------------
// VTK

/// Installs VTK's Python package once if missing; panics with a clear message if impossible.
fn python_with_vtk() {
    static CHECKED: Mutex<bool> = Mutex::new(false);
    let mut checked = CHECKED.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    if *checked {
        return;
    }
    let importable = || {
        Command::new("python3")
            .args(["-c", "import vtkmodules.vtkIOXML, vtkmodules.util.numpy_support"])
            .output()
            .map(|output| output.status.success())
            .unwrap_or(false)
    };
    if !importable() {
        let install = Command::new("python3")
            .args(["-m", "pip", "install", "--quiet", "vtk"])
            .output();
        assert!(
            importable(),
            "the VTK round-trip test needs python3 with the `vtk` package (VTK's own XML \
             reader; meshio cannot read PolyData). `python3 -m pip install --quiet vtk` did not \
             make it importable: {install:?}"
        );
    }
    *checked = true;
}

fn read_vtk_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_vtk.py")
}

fn vtk_bodies(step: usize) -> Vec<VtkBody> {
    // Mixed polygon sizes (3, 4, 5, 7), awkward decimals, a large id, negative values.
    let sides = [3usize, 4, 5, 7];
    sides
        .iter()
        .enumerate()
        .map(|(index, &count)| VtkBody {
            vertices: regular_polygon(
                Vec2::new(0.1 * index as f64 + 0.01 * step as f64, 0.3),
                0.025 + 0.001 * index as f64,
                count,
                0.1 + 0.3 * index as f64,
            ),
            id: if index == 3 {
                9_007_199_254_740_993
            } else {
                index as u64 * 10
            },
            velocity: Vec2::new(0.1 + 0.2 * index as f64, -1.0 / 3.0),
            angular_velocity: -2.5e-7 * (index as f64 + 1.0),
            force: 1234.5678 * index as f64 + 1e-300,
        })
        .collect()
}

fn expected_json(bodies: &[VtkBody]) -> serde_json::Value {
    let mut points = Vec::new();
    let mut cells = Vec::new();
    for body in bodies {
        let start = points.len();
        points.extend(body.vertices.iter().map(|v| serde_json::json!([v.x, v.y])));
        cells.push((start..points.len()).collect::<Vec<_>>());
    }
    serde_json::json!({
        "points": points,
        "cells": cells,
        "id": bodies.iter().map(|b| b.id).collect::<Vec<_>>(),
        "velocity": bodies.iter().map(|b| [b.velocity.x, b.velocity.y]).collect::<Vec<_>>(),
        "angular_velocity": bodies.iter().map(|b| b.angular_velocity).collect::<Vec<_>>(),
        "force": bodies.iter().map(|b| b.force).collect::<Vec<_>>(),
    })
}

fn run_reader(file: &Path, expected: &Path) -> std::process::Output {
    Command::new("python3")
        .arg(read_vtk_script())
        .arg(file)
        .arg(expected)
        .output()
        .expect("run python3 read_vtk.py")
}

#[test]
fn vtk_files_read_back_by_vtk() {
    python_with_vtk();
    let directory = scratch();
    let frames_dir = directory.path().join("vtk");
    fs::create_dir(&frames_dir).expect("mkdir");
    let mut files = serde_json::Map::new();
    let mut collection = Vec::new();
    let mut entries = Vec::new();
    for step in 0..2 {
        let bodies = vtk_bodies(step);
        let name = format!("bodies_{step:04}.vtp");
        write_vtp(&frames_dir.join(&name), &bodies).expect("write vtp");
        files.insert(name.clone(), expected_json(&bodies));
        let time = 0.1 * step as f64 + 1.0 / 3.0;
        let relative = format!("vtk/{name}");
        collection.push(serde_json::json!({"time": time, "file": relative}));
        entries.push((time, relative));
    }
    let pvd = directory.path().join("run.pvd");
    write_pvd(&pvd, &entries).expect("write pvd");
    let expected = directory.path().join("expected.json");
    let expectation = serde_json::json!({"files": files, "collection": collection});
    fs::write(&expected, expectation.to_string()).expect("write expectation");

    let output = run_reader(&pvd, &expected);
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "read_vtk.py failed:\n{stdout}\n{stderr}");
    assert!(stdout.contains("vertex_counts=[3, 4, 5, 7]"), "{stdout}");
    assert!(stdout.contains("points=19 cells=4 polys=4"), "{stdout}");
    assert!(stdout.trim_end().ends_with("OK"));

    // The checker can fail: a wrong expected force is reported.
    let mut wrong = expectation.clone();
    wrong["files"]["bodies_0001.vtp"]["force"][2] = serde_json::json!(1.0);
    fs::write(&expected, wrong.to_string()).expect("write wrong expectation");
    let output = run_reader(&pvd, &expected);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("force"));
}

#[test]
fn pvd_escapes_names_and_rejects_bad_times() {
    let directory = scratch();
    let pvd = directory.path().join("a.pvd");
    write_pvd(&pvd, &[(0.5, "r&d <1>.vtp".to_string())]).expect("pvd");
    let text = fs::read_to_string(&pvd).expect("read");
    assert!(text.contains(r#"file="r&amp;d &lt;1&gt;.vtp""#), "{text}");
    assert!(text.contains(r#"timestep="5e-1""#), "{text}");
    let bad = directory.path().join("b.pvd");
    assert!(write_pvd(&bad, &[(f64::NAN, "x.vtp".into())]).is_err());
    assert!(!bad.exists());
}
