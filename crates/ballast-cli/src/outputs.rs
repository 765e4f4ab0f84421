//! The files of a run's output directory, written atomically ([`crate::atomic`]): the shapes,
//! the state of each sample (with frames or VTK), the time series and, at the end, the final
//! bodies, contacts, state, local porosity and pictures. Every CSV goes through its row type in
//! [`crate::rows`].

use crate::atomic::write_atomic_from_vec;
use crate::build::Built;
use crate::measure;
use crate::porosity::local_porosity;
use crate::porosity_map;
use crate::rows::{self, BodyRef, BodyRow, ContactRow, Outline, ShapeRow, StateRow, write_table};
use crate::run::{RunError, Sample, output_error};
use crate::scene::{self, Scene};
use crate::vtk::{self, VtkBody};
use ballast_integrate::Evaluation;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Sum of contact force magnitudes on each world body (the paper's "contact power factor").
pub fn body_force_magnitudes(built: &Built, evaluation: &Evaluation) -> Vec<f64> {
    let mut force = vec![0.0; built.world.bodies().len()];
    for (e, f) in built
        .world
        .elements()
        .as_slice()
        .iter()
        .zip(&evaluation.contact_forces)
    {
        let m = f.force.length();
        force[e.key.vertex_body as usize] += m;
        force[e.key.edge_body as usize] += m;
    }
    force
}

/// The contact forces of the current elements at the current states.
pub fn current_evaluation(built: &Built, h: f64) -> Evaluation {
    let mut evaluation = Evaluation::default();
    built.world.evaluate(
        built.world.states(),
        built.world.time(),
        h,
        ballast_integrate::Jacobians::ForcesOnly,
        &mut evaluation,
    );
    evaluation
}

/// How the output files name each world body: its scene id, or for a wall its name (the k-th
/// wall of the world is the k-th of `container.walls`).
pub fn body_refs(scene: &Scene, built: &Built) -> Vec<BodyRef> {
    let mut walls = scene
        .container
        .iter()
        .flat_map(|c| c.walls.iter().map(|w| w.name));
    built
        .ids
        .scene_of_world
        .iter()
        .map(|id| match id {
            Some(id) => BodyRef::Body(*id),
            None => BodyRef::Wall(walls.next().unwrap_or("wall").to_owned()),
        })
        .collect()
}

/// `shapes.csv`: scene id (walls by name), role and body-frame vertices of every body, so that
/// `ballast render` can redraw saved states.
pub fn write_shapes(out: &Path, scene: &Scene, built: &Built) -> Result<(), RunError> {
    let refs = body_refs(scene, built);
    let rows: Vec<ShapeRow> = built
        .world
        .bodies()
        .iter()
        .enumerate()
        .map(|(i, body)| ShapeRow {
            world_index: i,
            id: refs[i].clone(),
            role: built.ids.role[i],
            fixed: matches!(body.kind, ballast_integrate::BodyKind::Fixed),
            driven: matches!(body.kind, ballast_integrate::BodyKind::Driven(_)),
            vertices: Outline(body.shape.vertices().to_vec()),
        })
        .collect();
    Ok(write_table(&out.join("shapes.csv"), "", &rows)?)
}

/// The rows of a state file: pose, velocity and contact force of every world body.
fn state_rows(scene: &Scene, built: &Built, evaluation: &Evaluation) -> Vec<StateRow> {
    let force = body_force_magnitudes(built, evaluation);
    let refs = body_refs(scene, built);
    built
        .world
        .states()
        .iter()
        .enumerate()
        .map(|(i, s)| StateRow {
            world_index: i,
            x: s.position.x,
            y: s.position.y,
            angle: s.angle,
            vx: s.velocity.x,
            vy: s.velocity.y,
            omega: s.angular_velocity,
            force: force[i],
            id: refs[i].clone(),
        })
        .collect()
}

/// `states/NNNNN.csv`: the state of every body at one sample.
pub fn write_state(
    out: &Path,
    scene: &Scene,
    built: &Built,
    evaluation: &Evaluation,
    index: usize,
) -> Result<(), RunError> {
    let dir = out.join("states");
    std::fs::create_dir_all(&dir).map_err(|e| output_error(&dir, e))?;
    let path = dir.join(format!("{index:05}.csv"));
    let rows = state_rows(scene, built, evaluation);
    Ok(write_table(&path, &rows::time_line(built.world.time()), &rows)?)
}

/// Adds `shift`, s, to the time line of the state files `states/00000.csv` up to (not
/// including) `count` that exist (the fill's, once its end fixes the clock).
pub fn restamp_states(out: &Path, count: usize, shift: f64) -> Result<(), RunError> {
    for index in 0..count {
        let path = out.join("states").join(format!("{index:05}.csv"));
        if !path.exists() {
            continue;
        }
        let text = std::fs::read_to_string(&path).map_err(|e| output_error(&path, e))?;
        let (first, rest) = text.split_once('\n').unwrap_or((&text, ""));
        let t: f64 = first
            .strip_prefix(rows::TIME_PREFIX)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| output_error(&path, "line 1: missing time header `# t = T`"))?;
        let mut bytes = rows::time_line(t + shift).into_bytes();
        bytes.extend_from_slice(rest.as_bytes());
        crate::atomic::write_atomic(&path, &bytes).map_err(|e| output_error(&path, e))?;
    }
    Ok(())
}

/// `vtk/NNNNN.vtp` of one sample; returns its name relative to `out` for the collection.
pub fn write_vtk_frame(
    out: &Path,
    built: &Built,
    evaluation: &Evaluation,
    index: usize,
) -> Result<String, RunError> {
    let world = &built.world;
    let name = format!("vtk/{index:05}.vtp");
    let path = out.join(&name);
    std::fs::create_dir_all(out.join("vtk")).map_err(|e| output_error(&path, e))?;
    let force = body_force_magnitudes(built, evaluation);
    let bodies: Vec<VtkBody> = (0..world.bodies().len())
        .filter_map(|i| {
            let id = built.ids.scene_of_world[i]?;
            let mut v = Vec::new();
            world.world_vertices(i, &mut v);
            let s = &world.states()[i];
            Some(VtkBody {
                vertices: v,
                id: id as u64,
                velocity: s.velocity,
                angular_velocity: s.angular_velocity,
                force: force[i],
            })
        })
        .collect();
    let walls: Vec<vtk::VtkWall> = (0..world.bodies().len())
        .filter(|&i| built.ids.role[i] == crate::build::Role::Wall)
        .map(|i| {
            let mut vertices = Vec::new();
            world.world_vertices(i, &mut vertices);
            vtk::VtkWall {
                vertices,
                velocity: world.states()[i].velocity,
            }
        })
        .collect();
    vtk::write_vtp_with_walls(&path, &bodies, &walls).map_err(|e| output_error(&path, e))?;
    Ok(name)
}

/// `timeseries.csv`: one row per sample so far.
pub fn write_timeseries(out: &Path, samples: &[Sample]) -> Result<(), RunError> {
    let path = out.join("timeseries.csv");
    write_atomic_from_vec(&path, |buffer| -> Result<(), std::io::Error> {
        let mut w = csv::Writer::from_writer(buffer);
        for s in samples {
            w.serialize(s).map_err(std::io::Error::other)?;
        }
        w.flush()?;
        Ok(())
    })
    .map_err(|e| output_error(&path, e))
}

/// `bodies.csv`: the final state of every body with a scene id, by id.
fn body_rows(built: &Built) -> Vec<BodyRow> {
    let world = &built.world;
    let mut ids: Vec<(u32, usize)> = built
        .ids
        .scene_of_world
        .iter()
        .enumerate()
        .filter_map(|(i, s)| s.map(|s| (s, i)))
        .collect();
    ids.sort_unstable();
    ids.into_iter()
        .map(|(id, i)| {
            let s = &world.states()[i];
            BodyRow {
                id,
                x: s.position.x,
                y: s.position.y,
                angle: s.angle,
                vx: s.velocity.x,
                vy: s.velocity.y,
                omega: s.angular_velocity,
                area: world.bodies()[i].shape.area(),
            }
        })
        .collect()
}

/// `contacts.csv`: the active contacts of the final state, for the force-chain picture: the
/// bodies by id (walls by name) and the contact point (the vertex).
fn contact_rows(scene: &Scene, built: &Built, evaluation: &Evaluation) -> Vec<ContactRow> {
    let refs = body_refs(scene, built);
    let world = &built.world;
    built
        .world
        .elements()
        .as_slice()
        .iter()
        .zip(&evaluation.contact_forces)
        .filter(|(_, f)| f.normal_force > 0.0)
        .map(|(e, f)| {
            let body = e.key.vertex_body as usize;
            let vertex = world.bodies()[body].shape.vertices()[e.key.vertex as usize];
            let point = world.pose(body).transform_point(vertex);
            ContactRow {
                from: refs[body].clone(),
                to: refs[e.key.edge_body as usize].clone(),
                force: f.force.length(),
                x: point.x,
                y: point.y,
            }
        })
        .collect()
}

/// The outputs of the end of a run, from the final state: time series, bodies, track,
/// contacts, final state, local porosity (with a fill) and the pictures.
pub fn write_final_outputs(
    scene: &Scene,
    built: &Built,
    samples: &[Sample],
    track: &[rows::TrackRow],
    pvd: &[(f64, String)],
    out: &Path,
) -> Result<(), RunError> {
    write_timeseries(out, samples)?;
    let world = &built.world;
    write_table(&out.join("bodies.csv"), "", &body_rows(built))?;
    if !scene.output.track.is_empty() {
        write_table(&out.join("track.csv"), "", track)?;
    }
    let evaluation = current_evaluation(built, scene.simulation.dt);
    write_table(
        &out.join("contacts.csv"),
        "",
        &contact_rows(scene, built, &evaluation),
    )?;
    // `ballast render` lists `states/` even when no sample wrote a state there.
    let states = out.join("states");
    std::fs::create_dir_all(&states).map_err(|e| output_error(&states, e))?;
    write_table(
        &out.join("final_state.csv"),
        &rows::time_line(world.time()),
        &state_rows(scene, built, &evaluation),
    )?;
    if scene.fill.is_some() {
        let (_, height) = measure::bed_region(scene, built);
        let region = measure::bed_box(scene, built, height);
        let window = scene.output.porosity_window;
        let local = local_porosity(&region, window, &measure::stone_vertices(built));
        let (mean, width) = measure::surface_scales(scene);
        let tops = measure::column_tops(built, mean, width);
        let surface = porosity_map::surface_columns(&tops, region.min.x, width, region.min.y);
        let porosity_rows = porosity_map::porosity_rows(&region, &local, &surface);
        write_table(&out.join("porosity_local.csv"), "", &porosity_rows)?;
        let path = out.join("porosity_local.png");
        if !(region.size().y > 0.0 && region.size().x > 0.0) {
            // No bed (every stone lost, or none settled on the floor): the CSV has no windows
            // and there is no picture to draw.
            return write_rest_of_outputs(scene, pvd, out);
        }
        porosity_map::write_porosity_map(&path, &porosity_rows, world.time())
            .map_err(|e| output_error(&path, e))?;
    }
    write_rest_of_outputs(scene, pvd, out)
}

/// The VTK collection and the pictures: last, since they are made from files already written.
fn write_rest_of_outputs(scene: &Scene, pvd: &[(f64, String)], out: &Path) -> Result<(), RunError> {
    if scene.output.vtk {
        let path = out.join("ballast.pvd");
        vtk::write_pvd(&path, pvd).map_err(|e| output_error(&path, e))?;
    }
    if scene.output.frames {
        crate::replay::render_directory(out, scene.output.color == scene::ColorBy::Force, scene.output.gif)?;
    }
    Ok(())
}

/// The files the program writes at the top of an output directory. `timeseries.png` and
/// `report.html` are listed ahead of the pictures that will write them, so that a folder
/// holding them counts as another run's.
pub const OUTPUT_FILES: &[&str] = &[
    "summary.json",
    "timeseries.csv",
    "bodies.csv",
    "track.csv",
    "contacts.csv",
    "final_state.csv",
    "shapes.csv",
    "porosity_local.csv",
    "porosity_local.png",
    "force_chains.png",
    "animation.gif",
    "timeseries.png",
    "report.html",
    "settings.json",
    "ballast.pvd",
    crate::run::CHECKPOINT_FILE,
];

/// The folders the program writes numbered files into (`NNNNN.EXT`).
pub const OUTPUT_FOLDERS: &[(&str, &str)] = &[("states", "csv"), ("frames", "png"), ("vtk", "vtp")];

/// Why an output directory cannot be used.
#[derive(Debug, Error)]
pub enum OutputDirError {
    /// The path exists and is not a directory.
    #[error("{}: --out is a file, not a directory", path.display())]
    NotADirectory {
        /// The user's `--out`.
        path: PathBuf,
    },
    /// The directory could not be created.
    #[error("{}: cannot create the output directory: {message}", path.display())]
    Create {
        /// The user's `--out`.
        path: PathBuf,
        /// The system's reason.
        message: String,
    },
    /// The directory cannot be written into.
    #[error("{}: the output directory is not writable: {message}", path.display())]
    NotWritable {
        /// The user's `--out`.
        path: PathBuf,
        /// The system's reason.
        message: String,
    },
    /// The directory holds another run's outputs.
    #[error(
        "{}: holds the outputs of another run ({}); choose another --out, or add --force to clear them",
        path.display(), listed(found)
    )]
    OtherRun {
        /// The user's `--out`.
        path: PathBuf,
        /// Some of the outputs found, relative to `path`.
        found: Vec<String>,
    },
    /// An output of the other run could not be removed (with `--force`).
    #[error("{}: cannot remove the other run's output: {message}", path.display())]
    Clear {
        /// The file.
        path: PathBuf,
        /// The system's reason.
        message: String,
    },
}

/// The first few of `found`, and how many more.
fn listed(found: &[String]) -> String {
    const SHOWN: usize = 3;
    let mut text = found.iter().take(SHOWN).cloned().collect::<Vec<_>>().join(", ");
    if found.len() > SHOWN {
        text.push_str(&format!(" and {} more", found.len() - SHOWN));
    }
    text
}

/// Whether `name` is a file the program writes in the folder `folder` (`None`: the top of the
/// output directory): a listed output, a numbered file of an output folder, or the temporary
/// file of an atomic write of one.
fn is_program_output(folder: Option<&str>, name: &str) -> bool {
    let target = name
        .strip_prefix(crate::atomic::TEMP_PREFIX)
        .and_then(|rest| rest.split_once(crate::atomic::TEMP_MARKER))
        .map_or(name, |(target, _)| target);
    match folder {
        None => OUTPUT_FILES.contains(&target),
        Some(folder) => OUTPUT_FOLDERS.iter().any(|(f, ext)| {
            *f == folder
                && target
                    .strip_suffix(ext)
                    .and_then(|s| s.strip_suffix('.'))
                    .is_some_and(|stem| !stem.is_empty() && stem.bytes().all(|b| b.is_ascii_digit()))
        }),
    }
}

/// The program's outputs in `dir`, relative to it, sorted (files of the output folders after
/// the top-level ones).
pub fn program_outputs(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut found = Vec::new();
    let names = |folder: &Path| -> std::io::Result<Vec<String>> {
        let mut names: Vec<String> = std::fs::read_dir(folder)?
            .filter_map(|e| e.ok())
            .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        Ok(names)
    };
    for name in names(dir)? {
        if is_program_output(None, &name) {
            found.push(PathBuf::from(name));
        }
    }
    for (folder, _) in OUTPUT_FOLDERS {
        let path = dir.join(folder);
        if path.is_dir() {
            for name in names(&path)? {
                if is_program_output(Some(folder), &name) {
                    found.push(Path::new(folder).join(name));
                }
            }
        }
    }
    Ok(found)
}

/// Makes `dir` the output directory of a new run: creates it, or, if it exists, checks that it
/// is a writable directory holding no other run's outputs. With `force`, another run's outputs
/// are removed first: only the files the program writes ([`OUTPUT_FILES`], the numbered files of
/// [`OUTPUT_FOLDERS`] and their temporary files), and those folders once empty; anything else
/// in the directory is left alone.
pub fn claim_output_dir(dir: &Path, force: bool) -> Result<(), OutputDirError> {
    let path = dir.to_path_buf();
    if dir.exists() && !dir.is_dir() {
        return Err(OutputDirError::NotADirectory { path });
    }
    if !dir.exists() {
        std::fs::create_dir_all(dir).map_err(|e| OutputDirError::Create {
            path: path.clone(),
            message: e.to_string(),
        })?;
    }
    let not_writable = |e: std::io::Error| OutputDirError::NotWritable {
        path: path.clone(),
        message: e.to_string(),
    };
    let found = program_outputs(dir).map_err(not_writable)?;
    if !found.is_empty() {
        if !force {
            return Err(OutputDirError::OtherRun {
                path,
                found: found.iter().map(|p| p.display().to_string()).collect(),
            });
        }
        for file in &found {
            let file = dir.join(file);
            std::fs::remove_file(&file).map_err(|e| OutputDirError::Clear {
                path: file.clone(),
                message: e.to_string(),
            })?;
        }
        for (folder, _) in OUTPUT_FOLDERS {
            // Only when empty: a folder that holds the user's own files stays.
            let _ = std::fs::remove_dir(dir.join(folder));
        }
    }
    // Writable? (A read-only directory would otherwise fail at the first output, naming an
    // internal temporary file.)
    let probe = dir.join(format!(".ballast-probe.{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(not_writable)?;
    std::fs::remove_file(&probe).map_err(not_writable)?;
    Ok(())
}

/// What a run of a scene is expected to write: `ballast check` prints it, and `ballast run`
/// refuses a scene whose [`OutputEstimate::bytes`] exceed `output.max_bytes` (or
/// `--max-output`), so that a small `output.every` with frames on cannot fill a disk by
/// accident. The counts are upper bounds (a fill may settle before its allowance); the bytes
/// are approximate, from the sizes per row and per picture measured on the examples
/// (`docs/outputs.md`, "How much a run writes").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputEstimate {
    /// Samples, rows of `timeseries.csv`: the fill's at most, plus the main phase's.
    pub samples: u64,
    /// Rows of `track.csv`.
    pub track_rows: u64,
    /// Files of `states/` (with frames or VTK).
    pub state_files: u64,
    /// Pictures of `frames/`.
    pub frames: u64,
    /// Files of `vtk/`.
    pub vtk_files: u64,
    /// Frames of `animation.gif`.
    pub gif_frames: u64,
    /// Bodies of the world, walls included (the fill's estimated stones).
    pub bodies: u64,
    /// Approximate bytes of every output together, B.
    pub bytes: f64,
}

/// Bytes of one row of `timeseries.csv` (measured: 17 columns, 180 to 260 B).
const TIMESERIES_ROW_BYTES: f64 = 260.0;
/// Bytes of one row of `track.csv` (8 columns).
const TRACK_ROW_BYTES: f64 = 150.0;
/// Bytes of one body's row of a state file (9 columns).
const STATE_ROW_BYTES: f64 = 170.0;
/// Bytes per vertex of a body in a VTK file (three coordinates, connectivity) and per body
/// (its fields).
const VTK_VERTEX_BYTES: f64 = 60.0;
const VTK_BODY_BYTES: f64 = 200.0;
/// Bytes per pixel of a frame (PNG of flat-coloured polygons; the frames are
/// [`FRAME_WIDTH_PX`] wide).
const FRAME_BYTES_PER_PIXEL: f64 = 0.25;
/// Width of the frames, px (`crate::replay`).
const FRAME_WIDTH_PX: f64 = 800.0;
/// Bytes per pixel of a frame of the GIF after the first (only the changed rectangle is
/// stored; measured 3.6 MB for 101 frames of 560 x 883 px).
const GIF_BYTES_PER_PIXEL: f64 = 0.08;
/// Bytes of a checkpoint per body (state, Park's history, contacts), and of the fixed
/// outputs (shapes, pictures of the end, the report), B.
const CHECKPOINT_BODY_BYTES: f64 = 2000.0;
const FIXED_BYTES: f64 = 5e5;

/// The outputs a run of `scene` would write, its fill capped at `max_fill_time` s (the
/// command line's `--max-fill-time`).
pub fn estimate_output(scene: &Scene, max_fill_time: Option<f64>) -> OutputEstimate {
    let every = scene.output.every;
    // One sample per `every`, at least a step apart (crate::run samples at `every.max(h)`).
    // (The relative 1e-9 keeps 0.3 / 0.02 = 14.999999999999998 from losing a sample.)
    let count = |span: f64, h: f64| (span / every.max(h) * (1.0 + 1e-9)).floor() as u64 + 1;
    let fill_samples = scene.fill.as_ref().map_or(0, |f| {
        let allowance = max_fill_time.map_or(f.settle_max_time, |cap| cap.min(f.settle_max_time));
        count(allowance, f.dt)
    });
    let samples = fill_samples + count(scene.simulation.duration, scene.simulation.dt);
    let stones = scene.fill.as_ref().map_or(0, |f| f.estimated_count) as u64;
    let walls = scene.container.as_ref().map_or(0, |c| c.walls.len()) as u64;
    let bodies = stones + (scene.bodies.len() + scene.sleepers.len()) as u64 + walls;
    let mean_vertices = scene.fill.as_ref().map_or(8.0, |f| {
        (f.shape.min_vertices + f.shape.max_vertices) as f64 / 2.0
    });
    let pictured = scene.output.frames || scene.output.vtk;
    let state_files = if pictured { samples } else { 0 };
    let frames = if scene.output.frames { samples } else { 0 };
    let vtk_files = if scene.output.vtk { samples } else { 0 };
    let gif_frames = if scene.output.frames && scene.output.gif {
        samples.div_ceil(scene.output.gif_frame_step as u64)
    } else {
        0
    };
    // The pictures' height from the box's aspect (a square without a box).
    let aspect = scene
        .container
        .as_ref()
        .map_or(1.0, |c| (c.height / c.width).clamp(0.1, 10.0));
    let frame_pixels = FRAME_WIDTH_PX * (FRAME_WIDTH_PX * aspect + 80.0);
    let gif_width = f64::from(scene.output.gif_width).min(FRAME_WIDTH_PX);
    let gif_pixels = gif_width * gif_width * aspect;
    let track_rows = samples * scene.output.track.len() as u64;
    let n = bodies as f64;
    let bytes = FIXED_BYTES
        + samples as f64 * TIMESERIES_ROW_BYTES
        + track_rows as f64 * TRACK_ROW_BYTES
        + (state_files + 1) as f64 * n * STATE_ROW_BYTES
        + vtk_files as f64 * n * (mean_vertices * VTK_VERTEX_BYTES + VTK_BODY_BYTES)
        + frames as f64 * frame_pixels * FRAME_BYTES_PER_PIXEL
        + gif_frames as f64 * gif_pixels * GIF_BYTES_PER_PIXEL
        + n * CHECKPOINT_BODY_BYTES;
    OutputEstimate {
        samples,
        track_rows,
        state_files,
        frames,
        vtk_files,
        gif_frames,
        bodies,
        bytes,
    }
}

/// `bytes` in decimal units: `812 kB`, `1.3 GB`.
pub fn human_bytes(bytes: f64) -> String {
    const UNITS: [&str; 5] = ["B", "kB", "MB", "GB", "TB"];
    let mut value = bytes;
    let mut unit = 0;
    while value >= 1000.0 && unit + 1 < UNITS.len() {
        value /= 1000.0;
        unit += 1;
    }
    if unit == 0 || value >= 100.0 {
        format!("{value:.0} {}", UNITS[unit])
    } else {
        format!("{value:.1} {}", UNITS[unit])
    }
}

impl OutputEstimate {
    /// One phrase: `101 samples (101 state files, 101 frames, 0 VTK files, 101 GIF frames,
    /// 303 track rows), about 35 MB`.
    pub fn describe(&self) -> String {
        format!(
            "{} samples ({} state files, {} frames, {} VTK files, {} GIF frames, {} track rows) of {} bodies, about {}",
            self.samples,
            self.state_files,
            self.frames,
            self.vtk_files,
            self.gif_frames,
            self.track_rows,
            self.bodies,
            human_bytes(self.bytes)
        )
    }
}
