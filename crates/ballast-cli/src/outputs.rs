//! The files of a run's output directory, written atomically ([`crate::atomic`]): the shapes,
//! the state of each sample (with frames or VTK), the time series and, at the end, the final
//! bodies, contacts, state, local porosity and pictures. Every CSV goes through its row type in
//! [`crate::rows`].

use crate::atomic::write_atomic_from_vec;
use crate::build::Built;
use crate::measure;
use crate::porosity::local_porosity;
use crate::porosity_map;
use crate::rows::{self, BodyRow, ContactRow, Outline, ShapeRow, StateRow, write_table};
use crate::run::{RunError, Sample, output_error};
use crate::scene::{self, Scene};
use crate::vtk::{self, VtkBody};
use ballast_integrate::Evaluation;
use std::path::Path;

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

/// `shapes.csv`: scene id, role and body-frame vertices of every body (walls with id -1), so
/// that `ballast render` can redraw saved states.
pub fn write_shapes(out: &Path, built: &Built) -> Result<(), RunError> {
    let rows: Vec<ShapeRow> = built
        .world
        .bodies()
        .iter()
        .enumerate()
        .map(|(i, body)| ShapeRow {
            world_index: i,
            id: built.ids.scene_of_world[i].map_or(-1, i64::from),
            role: built.ids.role[i],
            fixed: matches!(body.kind, ballast_integrate::BodyKind::Fixed),
            driven: matches!(body.kind, ballast_integrate::BodyKind::Driven(_)),
            vertices: Outline(body.shape.vertices().to_vec()),
        })
        .collect();
    Ok(write_table(&out.join("shapes.csv"), "", &rows)?)
}

/// The rows of a state file: pose, velocity and contact force of every world body.
fn state_rows(built: &Built, evaluation: &Evaluation) -> Vec<StateRow> {
    let force = body_force_magnitudes(built, evaluation);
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
        })
        .collect()
}

/// `states/NNNNN.csv`: the state of every body at one sample.
pub fn write_state(out: &Path, built: &Built, evaluation: &Evaluation, index: usize) -> Result<(), RunError> {
    let dir = out.join("states");
    std::fs::create_dir_all(&dir).map_err(|e| output_error(&dir, e))?;
    let path = dir.join(format!("{index:05}.csv"));
    let rows = state_rows(built, evaluation);
    Ok(write_table(&path, &rows::time_line(built.world.time()), &rows)?)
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

/// `contacts.csv`: the active contacts of the final state, for the force-chain picture.
fn contact_rows(built: &Built, evaluation: &Evaluation) -> Vec<ContactRow> {
    built
        .world
        .elements()
        .as_slice()
        .iter()
        .zip(&evaluation.contact_forces)
        .filter(|(_, f)| f.normal_force > 0.0)
        .map(|(e, f)| {
            let point = built
                .world
                .pose(e.key.vertex_body as usize)
                .transform_point(e.geometry.vertex_local);
            ContactRow {
                from: e.key.vertex_body as usize,
                to: e.key.edge_body as usize,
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
    write_table(&out.join("contacts.csv"), "", &contact_rows(built, &evaluation))?;
    // `ballast render` lists `states/` even when no sample wrote a state there.
    let states = out.join("states");
    std::fs::create_dir_all(&states).map_err(|e| output_error(&states, e))?;
    write_table(
        &out.join("final_state.csv"),
        &rows::time_line(world.time()),
        &state_rows(built, &evaluation),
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
