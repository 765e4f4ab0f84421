//! `porosity_local.png` shows what `porosity_local.csv` holds (issue 14, point 9): rows at their
//! own heights, a colour scale that is not clipped, the windows' size in the title, and windows
//! outside the bed left white.

use ballast_cli::chart::heatmap;
use ballast_cli::porosity_map::porosity_spec;
use ballast_cli::render::viridis;
use ballast_cli::rows::PorosityRow;

fn close(a: [u8; 3], b: [u8; 3], tolerance: u8) -> bool {
    a.iter().zip(&b).all(|(x, y)| x.abs_diff(*y) <= tolerance)
}

/// Two columns of windows 0.124 m wide and 0.12 m high, two full rows and a top row cut at
/// 0.317 m (0.077 m high); the top right window is outside the bed.
fn rows() -> Vec<PorosityRow> {
    let edges = [0.0, 0.12, 0.24, 0.317];
    let values = [[0.20, 0.22], [0.25, 0.849], [0.30, 0.02]];
    let mut rows = Vec::new();
    for (r, row_values) in values.iter().enumerate() {
        for (c, porosity) in row_values.iter().enumerate() {
            rows.push(PorosityRow {
                row: r,
                col: c,
                x_min: 0.124 * c as f64,
                y_min: edges[r],
                x_max: 0.124 * (c + 1) as f64,
                y_max: edges[r + 1],
                porosity: *porosity,
                in_bed: !(r == 2 && c == 1),
            });
        }
    }
    rows
}

#[test]
fn the_picture_agrees_with_the_file() {
    let rows = rows();
    let spec = porosity_spec(&rows, 1.0).expect("spec");
    assert!(spec.title.contains("windows of 124 x 120 mm"), "{}", spec.title);
    assert_eq!(spec.row_edges, vec![0.0, 0.12, 0.24, 0.317]);
    let (low, high) = spec.value_range.expect("range");
    assert!(low == 0.0 && high >= 0.849, "{high}");

    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("porosity_local.png");
    heatmap(&path, &spec).expect("heatmap");
    let image = image::open(&path).expect("decode").to_rgba8();
    // The pixels of a colour inside the map (left of the colour bar).
    let map_width = image.width() * 3 / 4;
    let pixels_of = |rgb: [u8; 3]| -> Vec<(u32, u32)> {
        image
            .enumerate_pixels()
            .filter(|(x, _, p)| *x < map_width && close([p[0], p[1], p[2]], rgb, 2))
            .map(|(x, y, _)| (x, y))
            .collect()
    };
    let height_of = |rgb: [u8; 3]| {
        let cells = pixels_of(rgb);
        assert!(cells.len() > 100, "colour {rgb:?}: {} pixels", cells.len());
        let (top, bottom) = cells
            .iter()
            .fold((u32::MAX, 0), |(t, b), p| (t.min(p.1), b.max(p.1)));
        f64::from(bottom - top + 1)
    };
    let colour = |value: f64| viridis((value - low) / (high - low));
    // The cut top row (0.077 m) against a full row (0.12 m).
    let ratio = height_of(colour(0.30)) / height_of(colour(0.20));
    assert!(
        (ratio - 0.077 / 0.12).abs() < 0.05,
        "top row / full row = {ratio}"
    );
    // 0.849 is drawn as 0.849, not as the top of a scale clipped lower.
    assert!(pixels_of(colour(0.849)).len() > 100);
    // The window outside the bed is white, not the colour of its 0.02.
    assert!(pixels_of(colour(0.02)).len() < 10);
    let top_row = pixels_of(colour(0.30));
    let (top, bottom) = top_row
        .iter()
        .fold((u32::MAX, 0), |(t, b), p| (t.min(p.1), b.max(p.1)));
    let left_end = top_row.iter().map(|p| p.0).max().unwrap_or(0);
    let white_right_of_it = pixels_of([255, 255, 255])
        .iter()
        .filter(|&&(x, y)| (top..=bottom).contains(&y) && x > left_end + 5 && x < left_end + 50)
        .count();
    assert!(
        white_right_of_it > 100,
        "{white_right_of_it} white pixels right of the top left window"
    );
}
