//! `ballast render DIR`: the pictures of a run redrawn from its saved files (`shapes.csv`,
//! `states/NNNNN.csv`, `final_state.csv`, `contacts.csv`).
//!
//! Every file is read and checked before anything is drawn, so a damaged or cut-short file
//! stops the command with one line naming the file, the row and the field, and leaves the
//! directory as it was.

use crate::build::Role;
use crate::render::{self, DrawnBody, FrameView};
use crate::rows::{self, BodyRef, ContactRow, ShapeRow, StateRow, TableError};
use crate::run::{RunError, output_error};
use ballast_geom::Vec2;
use rayon::prelude::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// One saved state: its time and one row per world body.
struct SavedState {
    t: f64,
    rows: Vec<StateRow>,
}

impl SavedState {
    /// Reads a state file whose rows must be the world bodies of `shapes` in order: all of
    /// them, or, for a state saved while filling, all but the sleepers (they are added, last,
    /// once the bed has settled).
    fn read(path: &Path, shapes: &[ShapeRow]) -> Result<Self, RunError> {
        let (t, rows) = rows::read_state_table(path)?;
        let before_sleepers = shapes.iter().filter(|s| s.role != Role::Sleeper).count();
        if rows.len() != shapes.len() && rows.len() != before_sleepers {
            return Err(TableError::Io {
                path: path.to_path_buf(),
                message: format!(
                    "{} rows, but shapes.csv has {} bodies (a cut-short or foreign file)",
                    rows.len(),
                    shapes.len()
                ),
            }
            .into());
        }
        if let Some(k) = rows.iter().enumerate().position(|(k, r)| r.world_index != k) {
            return Err(TableError::Row {
                path: path.to_path_buf(),
                row: k as u64 + 1,
                line: k as u64 + 3,
                field: "world_index".to_owned(),
                message: format!("expected {k}, found {}", rows[k].world_index),
            }
            .into());
        }
        Ok(Self { t, rows })
    }
}

fn speed(r: &StateRow) -> f64 {
    (r.vx * r.vx + r.vy * r.vy).sqrt()
}

/// The row of each body of a state, by the id (or wall name) the files give it.
fn rows_by_ref(rows: &[StateRow]) -> HashMap<&BodyRef, usize> {
    rows.iter().enumerate().map(|(k, r)| (&r.id, k)).collect()
}

/// Checks that every contact of `contacts.csv` joins two bodies of the final state.
fn check_contacts(
    path: &Path,
    contacts: &[ContactRow],
    bodies: &HashMap<&BodyRef, usize>,
) -> Result<(), RunError> {
    for (k, c) in contacts.iter().enumerate() {
        for (field, body) in [("from", &c.from), ("to", &c.to)] {
            if !bodies.contains_key(body) {
                return Err(TableError::Row {
                    path: path.to_path_buf(),
                    row: k as u64 + 1,
                    line: k as u64 + 2,
                    field: field.to_owned(),
                    message: format!("no body `{body}` in final_state.csv ({} bodies)", bodies.len()),
                }
                .into());
            }
        }
    }
    Ok(())
}

/// Width of the frames and of the force-chain picture, px.
const FRAME_WIDTH_PX: u32 = 800;

/// `ballast render DIR`: frames `frames/NNNNN.png` from the saved states (coloured by speed or
/// by contact force), the force-chain picture of the final state and, optionally, a GIF.
/// Returns the number of frames.
pub fn render_directory(dir: &Path, by_force: bool, gif: bool) -> Result<usize, RunError> {
    let settings = crate::settings::RunSettings::read(dir)?;
    // The scene's `color` unless the command line asks for force.
    let by_force = by_force || settings.as_ref().is_some_and(|s| s.color == "force");
    let shapes: Vec<ShapeRow> = rows::read_table(&dir.join("shapes.csv"))?;
    let mut states: Vec<PathBuf> = std::fs::read_dir(dir.join("states"))
        .map_err(|e| output_error(&dir.join("states"), e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    states.sort();
    // Read (and below drawn) in parallel; an error is the first file's in order.
    let loaded: Vec<SavedState> = states
        .par_iter()
        .map(|p| SavedState::read(p, &shapes))
        .collect::<Vec<_>>()
        .into_iter()
        .collect::<Result<_, _>>()?;
    let final_path = dir.join("final_state.csv");
    let final_state = if final_path.exists() {
        let state = SavedState::read(&final_path, &shapes)?;
        let contacts_path = dir.join("contacts.csv");
        let contacts: Vec<ContactRow> = if contacts_path.exists() {
            rows::read_table(&contacts_path)?
        } else {
            Vec::new()
        };
        check_contacts(&contacts_path, &contacts, &rows_by_ref(&state.rows))?;
        Some((state, contacts))
    } else {
        None
    };

    // Everything is read: draw.
    let frames_dir = dir.join("frames");
    std::fs::create_dir_all(&frames_dir).map_err(|e| output_error(&frames_dir, e))?;
    // One colour range for all frames so they compare.
    let value = |r: &StateRow| if by_force { r.force } else { speed(r) };
    let mut values: Vec<f64> = loaded
        .iter()
        .flat_map(|state| {
            state
                .rows
                .iter()
                .zip(&shapes)
                .filter(|(_, s)| !s.fixed && !s.driven)
                .map(|(r, _)| value(r))
        })
        .filter(|v| v.is_finite())
        .collect();
    values.sort_by(f64::total_cmp);
    let high = values
        .get(values.len().saturating_sub(1) * 99 / 100)
        .copied()
        .unwrap_or(1.0)
        .max(1e-9);
    let draw = |rows: &[StateRow]| -> Vec<DrawnBody> {
        shapes
            .iter()
            .zip(rows)
            .map(|(shape, r)| {
                let pose = ballast_geom::Pose::new(Vec2::new(r.x, r.y), r.angle);
                DrawnBody {
                    vertices: shape
                        .vertices
                        .0
                        .iter()
                        .map(|v| pose.transform_point(*v))
                        .collect(),
                    value: value(r),
                    fixed: shape.fixed || shape.driven,
                    driven: shape.driven,
                }
            })
            .collect()
    };
    let color = if by_force {
        render::ColorBy::Force
    } else {
        render::ColorBy::Velocity
    };
    // One view for all frames, fitted to the first; each frame is drawn and written on its own.
    let view = loaded
        .first()
        .and_then(|state| FrameView::fit(&draw(&state.rows), 0.03, FRAME_WIDTH_PX));
    let paths: Vec<PathBuf> = match view {
        None => Vec::new(),
        Some(v) => loaded
            .par_iter()
            .enumerate()
            .map(|(k, state)| {
                let path = frames_dir.join(format!("{k:05}.png"));
                render::render_frame(&draw(&state.rows), None, &v, color, (0.0, high), state.t, &path)
                    .map_err(|e| output_error(&path, e))?;
                Ok(path)
            })
            .collect::<Vec<Result<PathBuf, RunError>>>()
            .into_iter()
            .collect::<Result<_, _>>()?,
    };
    if gif && !paths.is_empty() {
        let path = dir.join("animation.gif");
        let options = settings.map(|s| s.gif).unwrap_or_default().options(80);
        // The animation's frames drawn at its own width from the states (no larger than the
        // frames'), in the same window, where that looks like the frames scaled; else the
        // frames drawn again at their width and scaled down.
        let gif_px = options.width_px.min(FRAME_WIDTH_PX);
        let direct = render::layouts_are_proportional(gif_px, FRAME_WIDTH_PX);
        let gif_view = if direct {
            loaded
                .first()
                .and_then(|state| FrameView::fit(&draw(&state.rows), 0.03, gif_px))
        } else {
            view
        };
        if let Some(gif_view) = gif_view {
            let frame = |k: usize| {
                let state = &loaded[k];
                render::draw_frame(&draw(&state.rows), None, &gif_view, color, (0.0, high), state.t)
                    .map(|f| render::scaled_to_width(f.into_image(), gif_px))
            };
            render::write_animation_from(loaded.len(), frame, &options, &path)
                .map_err(|e| output_error(&path, e))?;
        }
    }
    // Force chains of the final state.
    if let Some((state, contacts)) = final_state {
        let bodies = draw(&state.rows);
        let contacts = crate::force_chains::force_chain_segments(&shapes, &state.rows, &contacts);
        if let Some(v) = view.or_else(|| FrameView::fit(&bodies, 0.03, FRAME_WIDTH_PX)) {
            let path = dir.join("force_chains.png");
            render::render_force_chains(&bodies, &contacts, &v, state.t, &path)
                .map_err(|e| output_error(&path, e))?;
        }
    }
    Ok(paths.len())
}
