//! The validation pass: raw file structs in, a [`Scene`] out, or the first defect found with the
//! key path it concerns. Sections are checked in file-format order (simulation, materials,
//! container, bodies, sleepers, fill, output), then the checks that need several sections
//! (depths of sensitivity, initial overlaps, the explicit time step).

use ballast_contact::material::{
    DASHPOT_CAP, LARGEST_CAPPED_DAMPING_RATIO, damping_ratio_for_restitution, smallest_fitted_restitution,
};
use ballast_contact::{CellParams, NormalDamping, detect_pair};
use ballast_geom::{Polygon, Pose, Vec2, cross};

use super::error::ErrorKind;
use super::locate::{KeyPath, nearest};
use super::model::{
    ColorBy, Container, Drive, Fill, FillMethod, FillTarget, Grading, Integrator, Jacobian, Material, Motion,
    Output, Scene, Simulation, Sleeper, SleeperDrive, SleeperGuidance, StoneShape, Vibration, VibrationMode,
    Wall,
};
use super::raw::{
    Pair, RawBody, RawContainer, RawFill, RawGuidance, RawLoadCycle, RawMaterial, RawMotion, RawOutput,
    RawScene, RawSimulation, RawSleeper, RawTimeStep, RawVibration,
};
use super::stability;

/// Area of a stone of the mean size `d`, as a multiple of `d^2` (a 40 mm ballast stone has an
/// area of about `0.8 d^2`).
pub const MEAN_STONE_AREA_FACTOR: f64 = 0.8;
/// Share of a settled bed's area covered by stones, for estimating how many stones a target
/// height takes (2D packings of polygons and discs settle at about 0.8).
pub const BED_AREA_FRACTION: f64 = 0.8;
/// Mean stone speed at which a fill counts as settled, for the default of
/// `settle_kinetic_energy`, m/s.
pub const SETTLE_SPEED: f64 = 0.01;
/// Default `settle_max_time`, s.
pub const DEFAULT_SETTLE_MAX_TIME: f64 = 10.0;
/// Default depth of sensitivity as a fraction of the smallest body of the material.
pub const DEFAULT_DEPTH_FRACTION: f64 = 0.1;
/// Default depth of sensitivity of a material no body is made of, m.
pub const DEFAULT_DEPTH: f64 = 0.005;
/// Default porosity window, in mean stone sizes.
pub const POROSITY_WINDOW_STONES: f64 = 3.0;
/// Park with a fixed `dt` warns above this `h omega` of the stiffest contact.
pub const PARK_UNRESOLVED_STEP_TIMES_OMEGA: f64 = 10.0;

/// A defect found during validation: where (key path), what kind, and the message.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Problem {
    pub path: KeyPath,
    pub kind: ErrorKind,
    pub message: String,
}

type Check<T> = Result<T, Problem>;

fn problem(path: &KeyPath, kind: ErrorKind, message: impl Into<String>) -> Problem {
    Problem {
        path: path.clone(),
        kind,
        message: message.into(),
    }
}

/// A number as TOML spells it (`nan`, `inf`), otherwise Rust's shortest round-trip form.
fn show(value: f64) -> String {
    if value.is_nan() {
        "nan".to_owned()
    } else if value.is_infinite() {
        if value > 0.0 { "inf" } else { "-inf" }.to_owned()
    } else {
        format!("{value}")
    }
}

/// A computed number to 6 significant digits, without trailing zeros (`0.005`, not
/// `0.005000000000000001`).
fn approx(value: f64) -> String {
    if value == 0.0 || !value.is_finite() {
        return show(value);
    }
    let magnitude = value.abs().log10().floor() as i32;
    if (-4..=6).contains(&magnitude) {
        let decimals = (5 - magnitude).max(0) as usize;
        let text = format!("{value:.decimals$}");
        if text.contains('.') {
            text.trim_end_matches('0').trim_end_matches('.').to_owned()
        } else {
            text
        }
    } else {
        format!("{value:.5e}")
    }
}

fn finite(path: &KeyPath, value: f64) -> Check<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(problem(
            path,
            ErrorKind::InvalidValue,
            format!("must be a finite number, got {}", show(value)),
        ))
    }
}

fn positive(path: &KeyPath, value: f64) -> Check<f64> {
    let value = finite(path, value)?;
    if value > 0.0 {
        Ok(value)
    } else {
        Err(problem(
            path,
            ErrorKind::InvalidValue,
            format!("must be positive, got {}", show(value)),
        ))
    }
}

fn non_negative(path: &KeyPath, value: f64) -> Check<f64> {
    let value = finite(path, value)?;
    if value >= 0.0 {
        Ok(value)
    } else {
        Err(problem(
            path,
            ErrorKind::InvalidValue,
            format!("must not be negative, got {}", show(value)),
        ))
    }
}

fn vector(path: &KeyPath, pair: Pair<f64>) -> Check<Vec2> {
    Ok(Vec2::new(
        finite(&path.index(0), pair.0)?,
        finite(&path.index(1), pair.1)?,
    ))
}

fn conflict(path: &KeyPath, message: impl Into<String>) -> Problem {
    problem(path, ErrorKind::Conflict, message)
}

/// The smallest body size made of each material (`4 A / P`, the width of a square, the
/// diameter of a disc), for the default depth of sensitivity.
struct SizeByMaterial(Vec<f64>);

impl SizeByMaterial {
    fn note(&mut self, material: usize, size: f64) {
        let slot = &mut self.0[material];
        *slot = slot.min(size);
    }
}

/// `4 A / P`: the characteristic width of a polygon.
fn hydraulic_width(polygon: &Polygon) -> f64 {
    let perimeter: f64 = (0..polygon.len()).map(|j| polygon.edge_length(j)).sum();
    4.0 * polygon.area() / perimeter
}

/// Materials by name, and which of them are used.
struct Names {
    names: Vec<String>,
    used: Vec<bool>,
}

impl Names {
    /// Resolves the `material` key at `path` (absent: the only material, if there is one).
    fn resolve(&mut self, path: &KeyPath, given: Option<&str>) -> Check<usize> {
        let index = match given {
            None => match self.names.len() {
                1 => 0,
                0 => {
                    return Err(problem(
                        path,
                        ErrorKind::MissingKey,
                        "no [[material]] is defined: add one (and name it here)",
                    ));
                }
                _ => {
                    return Err(problem(
                        path,
                        ErrorKind::MissingKey,
                        format!(
                            "required when the scene defines more than one material ({})",
                            self.listed()
                        ),
                    ));
                }
            },
            Some(name) => match self.names.iter().position(|n| n == name) {
                Some(i) => i,
                None => {
                    let candidates: Vec<&str> = self.names.iter().map(String::as_str).collect();
                    let message = match (nearest(name, &candidates), candidates.is_empty()) {
                        (_, true) => {
                            format!("unknown material `{name}`: no [[material]] is defined")
                        }
                        (Some(near), _) => {
                            format!("unknown material `{name}`; did you mean `{near}`?")
                        }
                        (None, _) => {
                            format!("unknown material `{name}`; defined: {}", self.listed())
                        }
                    };
                    return Err(problem(path, ErrorKind::UnknownName, message));
                }
            },
        };
        self.used[index] = true;
        Ok(index)
    }

    fn listed(&self) -> String {
        let quoted: Vec<String> = self.names.iter().map(|n| format!("`{n}`")).collect();
        quoted.join(", ")
    }
}

/// Validates a parsed scene.
pub(crate) fn validate(raw: RawScene) -> Check<Scene> {
    let root = KeyPath::root();
    let mut warnings = Vec::new();

    let Some(raw_simulation) = &raw.simulation else {
        return Err(problem(
            &root.key("simulation"),
            ErrorKind::MissingKey,
            "the scene needs a [simulation] section with at least `duration`",
        ));
    };
    let (mut simulation, given_dt) = simulation(&root.key("simulation"), raw_simulation, &mut warnings)?;
    let duration = simulation.duration;

    let (mut materials, given_depths) = materials(&root.key("material"), &raw.material)?;
    let mut names = Names {
        names: materials.iter().map(|m| m.name.clone()).collect(),
        used: vec![false; materials.len()],
    };
    let mut sizes = SizeByMaterial(vec![f64::INFINITY; materials.len()]);

    let container = match &raw.container {
        None => None,
        Some(c) => Some(container(
            &root.key("container"),
            c,
            &mut names,
            duration,
            &mut warnings,
        )?),
    };
    if let Some(c) = &container {
        sizes.note(c.material, c.wall_thickness);
    }

    let mut bodies = Vec::with_capacity(raw.body.len());
    for (i, raw_body) in raw.body.iter().enumerate() {
        let path = root.key("body").index(i);
        let body = body(
            &path,
            i,
            raw_body,
            &mut names,
            &materials,
            duration,
            &mut warnings,
        )?;
        sizes.note(body.material, hydraulic_width(&body.shape));
        bodies.push(body);
    }

    let mut sleepers: Vec<Sleeper> = Vec::with_capacity(raw.sleeper.len());
    for (i, raw_sleeper) in raw.sleeper.iter().enumerate() {
        let path = root.key("sleeper").index(i);
        let sleeper = sleeper(
            &path,
            bodies.len() + i,
            raw_sleeper,
            container.as_ref(),
            &mut names,
            &materials,
            duration,
            &mut warnings,
        )?;
        for (j, other) in sleepers.iter().enumerate() {
            if (sleeper.x - other.x).abs() < 0.5 * (sleeper.width + other.width) {
                return Err(problem(
                    &path.key("x"),
                    ErrorKind::DoesNotFit,
                    format!(
                        "the sleeper (x = {} to {} m) overlaps sleeper[{j}] (x = {} to {} m)",
                        approx(sleeper.x - 0.5 * sleeper.width),
                        approx(sleeper.x + 0.5 * sleeper.width),
                        approx(other.x - 0.5 * other.width),
                        approx(other.x + 0.5 * other.width),
                    ),
                ));
            }
        }
        sizes.note(sleeper.material, hydraulic_width(&sleeper.shape));
        sleepers.push(sleeper);
    }

    let fill = match &raw.fill {
        None => None,
        Some(f) => Some(fill(
            &root.key("fill"),
            f,
            container.as_ref(),
            &mut names,
            &materials,
        )?),
    };
    if let Some(f) = &fill {
        sizes.note(f.material, f.grading.smallest());
    }

    // Depths of sensitivity, now that the sizes of all bodies are known.
    for (i, material) in materials.iter_mut().enumerate() {
        let size = sizes.0[i];
        material.sensitivity_depth = match given_depths[i] {
            Some(d) => {
                if size.is_finite() && d > 0.25 * size {
                    warnings.push(format!(
                        "key `material[{i}].sensitivity_depth`: {} m is more than a quarter of \
                         the smallest body made of `{}` ({} m wide): cells of opposite edges \
                         may overlap",
                        show(d),
                        material.name,
                        show(size)
                    ));
                }
                d
            }
            None if size.is_finite() => DEFAULT_DEPTH_FRACTION * size,
            None => DEFAULT_DEPTH,
        };
    }

    let output = output(
        &root.key("output"),
        raw.output.as_ref(),
        duration,
        &bodies,
        &sleepers,
        fill.as_ref(),
        container.as_ref(),
    )?;

    check_initial_overlaps(&root, &bodies, container.as_ref(), &materials)?;

    for (i, used) in names.used.iter().enumerate() {
        if !used {
            warnings.push(format!(
                "key `material[{i}]`: material `{}` is not used by anything",
                materials[i].name
            ));
        }
    }
    for (i, m) in materials.iter().enumerate() {
        if m.normal_damping == NormalDamping::Coefficient(0.0) && raw.material[i].normal_damping.is_none() {
            warnings.push(format!(
                "key `material[{i}]`: neither `normal_damping` nor `restitution` is given: \
                 contacts of `{}` are perfectly elastic",
                m.name
            ));
        }
    }

    let mut scene = Scene {
        description: raw.description.clone(),
        simulation: simulation.clone(),
        output,
        materials,
        container,
        bodies,
        fill,
        sleepers,
        warnings: Vec::new(),
    };

    // The time step needs the whole scene (masses, materials, vibrations).
    let stiffest = stability::stiffest_contact(&scene);
    let dt_path = root.key("simulation").key("dt");
    match given_dt {
        None => simulation.dt = stability::auto_time_step(&scene),
        Some(dt) => check_given_step(
            &dt_path,
            dt,
            simulation.integrator,
            stiffest.as_ref(),
            &mut warnings,
        )?,
    }
    // The fill's method and step (docs/scene-format.md, `[fill]`), its frequencies with its own
    // inertia.
    let fill_stiffest = match scene.fill.as_ref() {
        Some(fill) if fill.density_scaling != simulation.density_scaling => {
            stability::stiffest_contact_with_scaling(&scene, fill.density_scaling)
        }
        _ => stiffest.clone(),
    };
    let quasi_static_auto = given_dt.is_none()
        && simulation.integrator == Integrator::Park
        && stability::step_regime(&scene) == stability::StepRegime::QuasiStatic;
    if let (Some(fill), Some(raw_fill)) = (scene.fill.as_mut(), raw.fill.as_ref()) {
        let fill_path = root.key("fill");
        fill.integrator = raw_fill.integrator.unwrap_or(simulation.integrator);
        fill.jacobian = raw_fill.jacobian.unwrap_or(simulation.jacobian);
        let same_method = fill.integrator == simulation.integrator && fill.jacobian == simulation.jacobian;
        let same_inertia = fill.density_scaling == simulation.density_scaling;
        match raw_fill.dt {
            Some(RawTimeStep::Seconds(dt)) => {
                let dt = positive(&fill_path.key("dt"), dt)?;
                check_given_step(
                    &fill_path.key("dt"),
                    dt,
                    fill.integrator,
                    fill_stiffest.as_ref(),
                    &mut warnings,
                )?;
                (fill.dt, fill.dt_is_auto) = (dt, false);
            }
            // The scene's step as given (checked against the fill's own inertia), or its
            // automatic one when the inertia is the same too.
            // Not when the scene's automatic step is quasi-static Park's: a fill is impacts.
            None if same_method && (given_dt.is_some() || (same_inertia && !quasi_static_auto)) => {
                if !same_inertia {
                    check_given_step(
                        &dt_path,
                        simulation.dt,
                        fill.integrator,
                        fill_stiffest.as_ref(),
                        &mut warnings,
                    )?;
                }
                (fill.dt, fill.dt_is_auto) = (simulation.dt, given_dt.is_none());
            }
            // The box is at rest while it is filled: no vibration limits the step.
            _ => {
                fill.dt = stability::auto_time_step_of(
                    fill_stiffest.as_ref(),
                    fill.integrator,
                    None,
                    fill.settle_max_time,
                );
                fill.dt_is_auto = true;
            }
        }
    }
    if scene.output.every < simulation.dt {
        warnings.push(format!(
            "key `output.every`: {} s is shorter than the time step {:.4e} s: every step is a \
             sample",
            show(scene.output.every),
            simulation.dt
        ));
    }
    scene.simulation = simulation;
    scene.warnings = warnings;
    Ok(scene)
}

fn simulation(
    path: &KeyPath,
    raw: &RawSimulation,
    warnings: &mut Vec<String>,
) -> Check<(Simulation, Option<f64>)> {
    let duration = positive(&path.key("duration"), raw.duration)?;
    let given_dt = match raw.dt {
        None | Some(RawTimeStep::Auto) => None,
        Some(RawTimeStep::Seconds(dt)) => {
            let dt = positive(&path.key("dt"), dt)?;
            if dt > duration {
                return Err(problem(
                    &path.key("dt"),
                    ErrorKind::InvalidValue,
                    format!(
                        "dt = {} s is longer than the duration {} s",
                        show(dt),
                        show(duration)
                    ),
                ));
            }
            Some(dt)
        }
    };
    let integrator = raw.integrator.unwrap_or(Integrator::Park);
    if integrator == Integrator::Explicit && raw.jacobian.is_some() {
        warnings.push("key `simulation.jacobian`: the explicit integrator uses no Jacobian".to_owned());
    }
    let gravity = match raw.gravity {
        None => Vec2::new(0.0, -9.81),
        Some(g) => vector(&path.key("gravity"), g)?,
    };
    let max_newton_iterations = raw.max_newton_iterations.unwrap_or(50);
    if max_newton_iterations == 0 {
        return Err(problem(
            &path.key("max_newton_iterations"),
            ErrorKind::InvalidValue,
            "must be at least 1",
        ));
    }
    let density_scaling = density_scaling_at(&path.key("density_scaling"), raw.density_scaling)?;
    let max_halvings = raw.max_halvings.unwrap_or(3);
    if max_halvings > MAX_HALVINGS {
        return Err(problem(
            &path.key("max_halvings"),
            ErrorKind::InvalidValue,
            format!("{max_halvings} is more than {MAX_HALVINGS} (a step of dt / 2^{MAX_HALVINGS})"),
        ));
    }
    let simulation = Simulation {
        duration,
        dt: given_dt.unwrap_or(f64::NAN),
        dt_is_auto: given_dt.is_none(),
        integrator,
        jacobian: raw.jacobian.unwrap_or(Jacobian::Block),
        gravity,
        seed: raw.seed.unwrap_or(0),
        threads: raw.threads.unwrap_or(0),
        newton_tolerance: positive(
            &path.key("newton_tolerance"),
            raw.newton_tolerance.unwrap_or(1e-3),
        )?,
        newton_increment_tolerance: positive(
            &path.key("newton_increment_tolerance"),
            raw.newton_increment_tolerance.unwrap_or(1e-9),
        )?,
        max_newton_iterations,
        density_scaling,
        step_control: raw.step_control.unwrap_or_default(),
        max_halvings,
    };
    Ok((simulation, given_dt))
}

/// The materials, with the depth of sensitivity still to be resolved (NaN), and the depths
/// given.
fn materials(path: &KeyPath, raw: &[RawMaterial]) -> Check<(Vec<Material>, Vec<Option<f64>>)> {
    let mut out: Vec<Material> = Vec::with_capacity(raw.len());
    let mut depths = Vec::with_capacity(raw.len());
    for (i, m) in raw.iter().enumerate() {
        let path = path.index(i);
        let name = m.name.trim().to_owned();
        if name.is_empty() {
            return Err(problem(
                &path.key("name"),
                ErrorKind::InvalidValue,
                "must not be empty",
            ));
        }
        if let Some(j) = out.iter().position(|o| o.name == name) {
            return Err(problem(
                &path.key("name"),
                ErrorKind::Duplicate,
                format!("material `{name}` is already defined by material[{j}]"),
            ));
        }
        let normal_stiffness = positive(&path.key("normal_stiffness"), m.normal_stiffness)?;
        let normal_damping = match (m.normal_damping, m.restitution) {
            (Some(_), Some(_)) => {
                return Err(conflict(
                    &path.key("restitution"),
                    "give either `normal_damping` or `restitution`, not both",
                ));
            }
            (Some(c), None) => NormalDamping::Coefficient(non_negative(&path.key("normal_damping"), c)?),
            (None, Some(e)) => NormalDamping::Restitution(restitution(&path.key("restitution"), e)?),
            (None, None) => NormalDamping::Coefficient(0.0),
        };
        let depth = match m.sensitivity_depth {
            None => None,
            Some(d) => Some(positive(&path.key("sensitivity_depth"), d)?),
        };
        depths.push(depth);
        out.push(Material {
            name,
            density: positive(&path.key("density"), m.density)?,
            thickness: positive(&path.key("thickness"), m.thickness.unwrap_or(1.0))?,
            normal_stiffness,
            normal_damping,
            friction: non_negative(&path.key("friction"), m.friction)?,
            tangential_stiffness: non_negative(
                &path.key("tangential_stiffness"),
                m.tangential_stiffness.unwrap_or(0.5 * normal_stiffness),
            )?,
            tangential_damping: non_negative(
                &path.key("tangential_damping"),
                m.tangential_damping.unwrap_or(0.0),
            )?,
            sensitivity_depth: f64::NAN,
        });
    }
    Ok((out, depths))
}

fn restitution(path: &KeyPath, e: f64) -> Check<f64> {
    let e = finite(path, e)?;
    if !(e > 0.0 && e <= 1.0) {
        return Err(problem(
            path,
            ErrorKind::InvalidValue,
            format!("restitution must be in (0, 1], got {}", show(e)),
        ));
    }
    // The builder turns e into a dashpot by the capped law's relation, which it fits up to
    // a damping ratio of LARGEST_CAPPED_DAMPING_RATIO.
    if damping_ratio_for_restitution(e, DASHPOT_CAP).is_err() {
        return Err(problem(
            path,
            ErrorKind::InvalidValue,
            format!(
                "restitution {} is below {:.4}, the smallest the contact law's dashpot is fitted to \
                 (damping ratio {}); give `normal_damping` for a heavier dashpot",
                show(e),
                smallest_fitted_restitution(DASHPOT_CAP),
                LARGEST_CAPPED_DAMPING_RATIO
            ),
        ));
    }
    Ok(e)
}

fn vibration(
    path: &KeyPath,
    raw: &RawVibration,
    duration: f64,
    warnings: &mut Vec<String>,
) -> Check<Vibration> {
    let amplitude = positive(&path.key("amplitude"), raw.amplitude)?;
    let frequency = positive(&path.key("frequency"), raw.frequency)?;
    let phase = match raw.phase {
        None => std::f64::consts::FRAC_PI_2,
        Some(p) => {
            if raw.mode != VibrationMode::Combined {
                warnings.push(format!(
                    "key `{}`: `phase` is only used by mode = \"combined\"",
                    path.key("phase")
                ));
            }
            finite(&path.key("phase"), p)?
        }
    };
    let start = non_negative(&path.key("start"), raw.start.unwrap_or(0.0))?;
    let ramp = non_negative(&path.key("ramp"), raw.ramp.unwrap_or(0.0))?;
    let stop = match raw.stop {
        None => duration,
        Some(stop) => {
            let stop = finite(&path.key("stop"), stop)?;
            if stop <= start {
                return Err(problem(
                    &path.key("stop"),
                    ErrorKind::InvalidValue,
                    format!("stop = {} s must be after start = {} s", show(stop), show(start)),
                ));
            }
            stop
        }
    };
    if start >= duration {
        warnings.push(format!(
            "key `{}`: the vibration starts at {} s, not before the end of the simulation ({} s)",
            path.key("start"),
            show(start),
            show(duration)
        ));
    } else if start + 2.0 * ramp > stop {
        return Err(problem(
            &path.key("ramp"),
            ErrorKind::InvalidValue,
            format!(
                "the two ramps (2 x {} s) do not fit between start = {} s and stop = {} s",
                show(ramp),
                show(start),
                show(stop)
            ),
        ));
    }
    Ok(Vibration {
        mode: raw.mode,
        amplitude,
        frequency,
        phase,
        start,
        ramp,
        stop,
    })
}

fn motion(path: &KeyPath, raw: &RawMotion, duration: f64, warnings: &mut Vec<String>) -> Check<Motion> {
    match (&raw.velocity, &raw.vibration) {
        (Some(_), Some(_)) => Err(conflict(
            &path.key("vibration"),
            "give either `velocity` (constant motion) or `vibration`, not both",
        )),
        (None, None) => Err(problem(
            path,
            ErrorKind::MissingKey,
            "a motion needs `velocity` (constant, with optional `angular_velocity`) or \
             `vibration`",
        )),
        (Some(v), None) => Ok(Motion::Constant {
            velocity: vector(&path.key("velocity"), *v)?,
            angular_velocity: finite(&path.key("angular_velocity"), raw.angular_velocity.unwrap_or(0.0))?,
        }),
        (None, Some(v)) => {
            if raw.angular_velocity.is_some() {
                return Err(conflict(
                    &path.key("angular_velocity"),
                    "a vibration motion does not rotate: `angular_velocity` goes with `velocity`",
                ));
            }
            Ok(Motion::Vibration(vibration(
                &path.key("vibration"),
                v,
                duration,
                warnings,
            )?))
        }
    }
}

fn container(
    path: &KeyPath,
    raw: &RawContainer,
    names: &mut Names,
    duration: f64,
    warnings: &mut Vec<String>,
) -> Check<Container> {
    let width = positive(&path.key("width"), raw.width)?;
    let height = positive(&path.key("height"), raw.height)?;
    let thickness_path = path.key("wall_thickness");
    let t = positive(&thickness_path, raw.wall_thickness.unwrap_or(0.1 * width))?;
    let material = names.resolve(&path.key("material"), raw.material.as_deref())?;
    let vibration = match &raw.vibration {
        None => None,
        Some(v) => Some(vibration(&path.key("vibration"), v, duration, warnings)?),
    };
    let rectangle = |w: f64, h: f64| {
        Polygon::rectangle(w, h).map_err(|e| {
            problem(
                &thickness_path,
                ErrorKind::Geometry,
                format!("the walls are not valid rectangles: {e}"),
            )
        })
    };
    let side_height = height + t;
    let side_y = 0.5 * (height - t);
    let walls = vec![
        Wall {
            name: "floor",
            shape: rectangle(width, t)?,
            position: Vec2::new(0.5 * width, -0.5 * t),
        },
        Wall {
            name: "left",
            shape: rectangle(t, side_height)?,
            position: Vec2::new(-0.5 * t, side_y),
        },
        Wall {
            name: "right",
            shape: rectangle(t, side_height)?,
            position: Vec2::new(width + 0.5 * t, side_y),
        },
    ];
    Ok(Container {
        width,
        height,
        wall_thickness: t,
        material,
        vibration,
        walls,
    })
}

fn body(
    path: &KeyPath,
    id: usize,
    raw: &RawBody,
    names: &mut Names,
    materials: &[Material],
    duration: f64,
    warnings: &mut Vec<String>,
) -> Check<super::model::Body> {
    let vertices_path = path.key("vertices");
    let mut vertices = Vec::with_capacity(raw.vertices.len());
    for (j, v) in raw.vertices.iter().enumerate() {
        vertices.push(vector(&vertices_path.index(j), *v)?);
    }
    let polygon = Polygon::try_new(vertices).map_err(|e| {
        problem(
            &vertices_path,
            ErrorKind::Geometry,
            format!("not a valid polygon: {e}"),
        )
    })?;
    let (shape, position) = polygon.centered();
    let material = names.resolve(&path.key("material"), raw.material.as_deref())?;

    let fixed = raw.fixed.unwrap_or(false);
    if fixed {
        for (key, given) in [
            ("motion", raw.motion.is_some()),
            ("force", raw.force.is_some()),
            ("velocity", raw.velocity.is_some()),
            ("angular_velocity", raw.angular_velocity.is_some()),
        ] {
            if given {
                return Err(conflict(
                    &path.key(key),
                    format!("a fixed body cannot have `{key}`: remove one of the two"),
                ));
            }
        }
    }
    if let (Some(_), Some(_)) = (&raw.motion, &raw.force) {
        return Err(conflict(
            &path.key("force"),
            "a body with a prescribed `motion` ignores forces: remove `force` or `motion`",
        ));
    }
    if raw.motion.is_some() {
        for (key, given) in [
            ("velocity", raw.velocity.is_some()),
            ("angular_velocity", raw.angular_velocity.is_some()),
        ] {
            if given {
                return Err(conflict(
                    &path.key(key),
                    format!("the prescribed `motion` sets the velocity: remove `{key}`"),
                ));
            }
        }
    }
    let drive = match (&raw.motion, fixed) {
        (_, true) => Drive::Fixed,
        (Some(m), false) => Drive::Prescribed(motion(&path.key("motion"), m, duration, warnings)?),
        (None, false) => Drive::Free {
            force: match raw.force {
                None => Vec2::ZERO,
                Some(f) => vector(&path.key("force"), f)?,
            },
        },
    };
    let (velocity, angular_velocity) = match &drive {
        Drive::Prescribed(m) => m.velocity(0.0),
        Drive::Fixed => (Vec2::ZERO, 0.0),
        Drive::Free { .. } => (
            match raw.velocity {
                None => Vec2::ZERO,
                Some(v) => vector(&path.key("velocity"), v)?,
            },
            finite(&path.key("angular_velocity"), raw.angular_velocity.unwrap_or(0.0))?,
        ),
    };
    let m = &materials[material];
    Ok(super::model::Body {
        id,
        mass: m.mass_of_area(shape.area()),
        inertia: m.density * m.thickness * shape.second_moment(),
        shape,
        position,
        velocity,
        angular_velocity,
        material,
        drive,
    })
}

#[allow(clippy::too_many_arguments)]
fn sleeper(
    path: &KeyPath,
    id: usize,
    raw: &RawSleeper,
    container: Option<&Container>,
    names: &mut Names,
    materials: &[Material],
    duration: f64,
    warnings: &mut Vec<String>,
) -> Check<Sleeper> {
    let Some(container) = container else {
        return Err(conflict(
            path,
            "a sleeper is placed on the bed in the box: the scene needs a [container]",
        ));
    };
    let width = positive(&path.key("width"), raw.width)?;
    let height = positive(&path.key("height"), raw.height)?;
    let x = finite(&path.key("x"), raw.x)?;
    if width >= container.width {
        return Err(problem(
            &path.key("width"),
            ErrorKind::DoesNotFit,
            format!(
                "the sleeper is {} m wide, not narrower than the box ({} m)",
                show(width),
                show(container.width)
            ),
        ));
    }
    let (left, right) = (x - 0.5 * width, x + 0.5 * width);
    if left < 0.0 || right > container.width {
        return Err(problem(
            &path.key("x"),
            ErrorKind::DoesNotFit,
            format!(
                "the sleeper spans x = {} to {} m, outside the box interior 0 to {} m",
                approx(left),
                approx(right),
                show(container.width)
            ),
        ));
    }
    let material = names.resolve(&path.key("material"), raw.material.as_deref())?;
    let drive = match &raw.motion {
        Some(m) => {
            for (key, given) in [
                ("load", raw.load.is_some()),
                ("load_cycle", raw.load_cycle.is_some()),
                ("guidance", raw.guidance.is_some()),
                ("vibration", raw.vibration.is_some()),
            ] {
                if given {
                    return Err(conflict(
                        &path.key(key),
                        format!(
                            "a sleeper with a prescribed `motion` ignores forces: remove `{key}` \
                             or `motion`"
                        ),
                    ));
                }
            }
            SleeperDrive::Prescribed(motion(&path.key("motion"), m, duration, warnings)?)
        }
        None => SleeperDrive::Free {
            load: non_negative(&path.key("load"), raw.load.unwrap_or(0.0))?,
            load_cycle: match &raw.load_cycle {
                None => None,
                Some(_) if raw.load.is_some() => {
                    return Err(conflict(
                        &path.key("load_cycle"),
                        "give either a constant `load` or a `load_cycle`, not both",
                    ));
                }
                Some(cycle) => Some(load_cycle(&path.key("load_cycle"), cycle, duration, warnings)?),
            },
            exciter: match &raw.vibration {
                None => None,
                Some(v) => Some(vibration(&path.key("vibration"), v, duration, warnings)?),
            },
        },
    };
    let guidance = match raw.guidance {
        _ if matches!(drive, SleeperDrive::Prescribed(_)) => SleeperGuidance::Free,
        None | Some(RawGuidance::Vertical) => SleeperGuidance::Vertical,
        Some(RawGuidance::VerticalRotating) => SleeperGuidance::VerticalRotating,
        Some(RawGuidance::Free) => SleeperGuidance::Free,
        Some(RawGuidance::RotationalSpring { rotational_stiffness }) => SleeperGuidance::RotationalSpring {
            stiffness: positive(
                &path.key("guidance").key("rotational_stiffness"),
                rotational_stiffness,
            )?,
        },
    };
    let shape = Polygon::rectangle(width, height).map_err(|e| {
        problem(
            &path.key("height"),
            ErrorKind::Geometry,
            format!("not a valid rectangle: {e}"),
        )
    })?;
    let mass = materials[material].mass_of_area(width * height);
    Ok(Sleeper {
        id,
        width,
        height,
        x,
        material,
        shape,
        mass,
        inertia: mass * (width * width + height * height) / 12.0,
        drive,
        guidance,
    })
}

/// A sleeper's cyclic load: `0 <= min <= max`, `frequency > 0`, `start >= 0`.
fn load_cycle(
    path: &KeyPath,
    raw: &RawLoadCycle,
    duration: f64,
    warnings: &mut Vec<String>,
) -> Check<ballast_integrate::LoadCycle> {
    let min = non_negative(&path.key("min"), raw.min)?;
    let max = finite(&path.key("max"), raw.max)?;
    if max < min {
        return Err(problem(
            &path.key("max"),
            ErrorKind::InvalidValue,
            format!("max = {} N is below min = {} N", show(max), show(min)),
        ));
    }
    let frequency = positive(&path.key("frequency"), raw.frequency)?;
    let start = non_negative(&path.key("start"), raw.start.unwrap_or(0.0))?;
    if start >= duration {
        warnings.push(format!(
            "key `{}`: the load cycle starts at {} s, not before the end of the simulation ({} s)",
            path.key("start"),
            show(start),
            show(duration)
        ));
    }
    Ok(ballast_integrate::LoadCycle {
        min,
        max,
        frequency,
        start,
    })
}

fn grading(path: &KeyPath, sieves_mm: &[f64], passing_percent: &[f64]) -> Check<Grading> {
    let sieves_path = path.key("sieves_mm");
    let passing_path = path.key("passing_percent");
    if sieves_mm.len() < 2 {
        return Err(problem(
            &sieves_path,
            ErrorKind::InvalidValue,
            format!("a grading curve needs at least 2 sieves, got {}", sieves_mm.len()),
        ));
    }
    if passing_percent.len() != sieves_mm.len() {
        return Err(problem(
            &passing_path,
            ErrorKind::InvalidValue,
            format!(
                "has {} values for {} sieves: give one percentage per sieve",
                passing_percent.len(),
                sieves_mm.len()
            ),
        ));
    }
    for (j, s) in sieves_mm.iter().enumerate() {
        let p = sieves_path.index(j);
        positive(&p, *s)?;
        if j > 0 && *s <= sieves_mm[j - 1] {
            return Err(problem(
                &p,
                ErrorKind::InvalidValue,
                format!(
                    "sieve sizes must increase: {} mm after {} mm",
                    show(*s),
                    show(sieves_mm[j - 1])
                ),
            ));
        }
    }
    for (j, q) in passing_percent.iter().enumerate() {
        let p = passing_path.index(j);
        let q = finite(&p, *q)?;
        if !(0.0..=100.0).contains(&q) {
            return Err(problem(
                &p,
                ErrorKind::InvalidValue,
                format!("percent passing must be within 0 to 100 %, got {}", show(q)),
            ));
        }
        if j > 0 && q < passing_percent[j - 1] {
            return Err(problem(
                &p,
                ErrorKind::InvalidValue,
                format!(
                    "the grading curve is not monotone: {} % passing after {} %",
                    show(q),
                    show(passing_percent[j - 1])
                ),
            ));
        }
    }
    if passing_percent[0] != 0.0 {
        // A real sieve result (EN 13450) often has a few % through its smallest sieve: the
        // curve needs one more, smaller sieve that passes nothing.
        let smaller = smaller_sieve(sieves_mm[0]);
        let list = |first: f64, rest: &[f64]| {
            std::iter::once(first)
                .chain(rest.iter().copied())
                .map(show)
                .collect::<Vec<_>>()
                .join(", ")
        };
        return Err(problem(
            &passing_path.index(0),
            ErrorKind::InvalidValue,
            format!(
                "the smallest sieve must pass 0 % (it is the smallest stone size), got {}: for a \
                 sieve result with stones through its smallest sieve, add a smaller sieve at 0 %, \
                 e.g. sieves_mm = [{}], passing_percent = [{}]",
                show(passing_percent[0]),
                list(smaller, sieves_mm),
                list(0.0, passing_percent)
            ),
        ));
    }
    let last = passing_percent.len() - 1;
    if passing_percent[last] != 100.0 {
        return Err(problem(
            &passing_path.index(last),
            ErrorKind::InvalidValue,
            format!(
                "the largest sieve must pass 100 % (every stone passes it), got {}",
                show(passing_percent[last])
            ),
        ));
    }
    Ok(Grading {
        sieves: sieves_mm.iter().map(|s| s * 1e-3).collect(),
        passing: passing_percent.iter().map(|p| p * 1e-2).collect(),
    })
}

/// The sieve of the EN 933-2 / EN 13450 series (mm) just below `smallest_mm`, or half of it
/// below the series.
fn smaller_sieve(smallest_mm: f64) -> f64 {
    const SERIES_MM: [f64; 13] = [
        0.5, 1.0, 2.0, 4.0, 8.0, 11.2, 16.0, 22.4, 31.5, 40.0, 50.0, 63.0, 80.0,
    ];
    SERIES_MM
        .iter()
        .rev()
        .copied()
        .find(|s| *s < smallest_mm)
        .unwrap_or(0.5 * smallest_mm)
}

fn stone_shape(path: &KeyPath, raw: Option<&super::raw::RawShape>) -> Check<StoneShape> {
    let (vertices, elongation, irregularity, convex) = match raw {
        None => (None, None, None, None),
        Some(s) => (s.vertices, s.elongation, s.irregularity, s.convex),
    };
    let Pair(min_vertices, max_vertices) = vertices.unwrap_or(Pair(5, 10));
    let vertices_path = path.key("vertices");
    if min_vertices < 3 {
        return Err(problem(
            &vertices_path.index(0),
            ErrorKind::InvalidValue,
            format!("a stone needs at least 3 vertices, got {min_vertices}"),
        ));
    }
    if min_vertices > max_vertices {
        return Err(problem(
            &vertices_path,
            ErrorKind::InvalidValue,
            format!("[min, max] with min = {min_vertices} > max = {max_vertices}"),
        ));
    }
    if max_vertices > 64 {
        return Err(problem(
            &vertices_path.index(1),
            ErrorKind::InvalidValue,
            format!("at most 64 vertices per stone, got {max_vertices}"),
        ));
    }
    let Pair(min_elongation, max_elongation) = elongation.unwrap_or(Pair(1.0, 1.8));
    let elongation_path = path.key("elongation");
    let min_elongation = finite(&elongation_path.index(0), min_elongation)?;
    let max_elongation = finite(&elongation_path.index(1), max_elongation)?;
    if min_elongation < 1.0 {
        return Err(problem(
            &elongation_path.index(0),
            ErrorKind::InvalidValue,
            format!(
                "elongation is length over width, at least 1, got {}",
                show(min_elongation)
            ),
        ));
    }
    if min_elongation > max_elongation {
        return Err(problem(
            &elongation_path,
            ErrorKind::InvalidValue,
            format!(
                "[min, max] with min = {} > max = {}",
                show(min_elongation),
                show(max_elongation)
            ),
        ));
    }
    let irregularity_path = path.key("irregularity");
    let irregularity = non_negative(&irregularity_path, irregularity.unwrap_or(0.3))?;
    if irregularity >= 1.0 {
        return Err(problem(
            &irregularity_path,
            ErrorKind::InvalidValue,
            format!("must be below 1, got {}", show(irregularity)),
        ));
    }
    Ok(StoneShape {
        min_vertices,
        max_vertices,
        min_elongation,
        max_elongation,
        irregularity,
        convex: convex.unwrap_or(true),
    })
}

/// Checks a given time step against the stiffest contact: above the explicit limit is an
/// error, a Park step that cannot resolve the contact a warning.
/// A `density_scaling` key: at least 1 (default 1, no scaling).
fn density_scaling_at(path: &KeyPath, value: Option<f64>) -> Check<f64> {
    let scaling = finite(path, value.unwrap_or(1.0))?;
    if scaling < 1.0 {
        return Err(problem(
            path,
            ErrorKind::InvalidValue,
            format!(
                "must be at least 1 (1: no scaling; it multiplies the inertia), got {}",
                show(scaling)
            ),
        ));
    }
    Ok(scaling)
}

fn check_given_step(
    path: &KeyPath,
    dt: f64,
    integrator: Integrator,
    stiffest: Option<&stability::ContactFrequency>,
    warnings: &mut Vec<String>,
) -> Check<()> {
    match (integrator, stiffest) {
        (Integrator::Explicit, Some(c)) if dt > c.critical_step => Err(problem(
            path,
            ErrorKind::Unstable,
            format!(
                "dt = {} s is above the explicit stability limit {:.4e} s \
                 (stiffest contact: {}, omega = {:.4e} rad/s, zeta = {:.3}); use a \
                 smaller dt, dt = \"auto\" or integrator = \"park\"",
                show(dt),
                c.critical_step,
                c.description,
                c.omega,
                c.damping_ratio
            ),
        )),
        (Integrator::Park, Some(c)) if dt * c.omega > PARK_UNRESOLVED_STEP_TIMES_OMEGA => {
            warnings.push(format!(
                "key `{path}`: dt * omega = {:.1} for the stiffest contact ({}): \
                 contacts are not resolved and Park's numerical damping makes impacts \
                 more inelastic than the materials say",
                dt * c.omega,
                c.description
            ));
            Ok(())
        }
        _ => Ok(()),
    }
}

fn fill(
    path: &KeyPath,
    raw: &RawFill,
    container: Option<&Container>,
    names: &mut Names,
    materials: &[Material],
) -> Check<Fill> {
    let Some(container) = container else {
        return Err(conflict(
            path,
            "a fill puts stones into the box: the scene needs a [container]",
        ));
    };
    let grading = grading(
        &path.key("grading"),
        &raw.grading.sieves_mm,
        &raw.grading.passing_percent,
    )?;
    let shape = stone_shape(&path.key("shape"), raw.shape.as_ref())?;
    let material = names.resolve(&path.key("material"), raw.material.as_deref())?;
    let largest = grading.largest();
    if largest >= container.width {
        let last = raw.grading.sieves_mm.len() - 1;
        return Err(problem(
            &path.key("grading").key("sieves_mm").index(last),
            ErrorKind::DoesNotFit,
            format!(
                "the largest stone size {} mm is not smaller than the box width {} mm",
                show(largest * 1e3),
                show(container.width * 1e3)
            ),
        ));
    }
    let mean_size = grading.mean_size();
    let mean_area = MEAN_STONE_AREA_FACTOR * mean_size * mean_size;
    let box_area = container.width * container.height;
    let target = match (raw.count, raw.height) {
        (Some(_), Some(_)) => {
            return Err(conflict(
                &path.key("height"),
                "give either `count` (stones) or `height` (target bed height), not both",
            ));
        }
        (None, None) => {
            return Err(problem(
                path,
                ErrorKind::MissingKey,
                "a fill needs `count` (number of stones) or `height` (target bed height, m)",
            ));
        }
        (Some(0), None) => {
            return Err(problem(
                &path.key("count"),
                ErrorKind::InvalidValue,
                "must be at least 1",
            ));
        }
        (Some(n), None) => {
            let needed = n as f64 * mean_area;
            if needed > box_area {
                return Err(problem(
                    &path.key("count"),
                    ErrorKind::DoesNotFit,
                    format!(
                        "{n} stones of about {} m^2 each (mean size {} mm) need {} m^2, more \
                         than the box's {} m^2",
                        approx(mean_area),
                        approx(mean_size * 1e3),
                        approx(needed),
                        approx(box_area)
                    ),
                ));
            }
            FillTarget::Count(n)
        }
        (None, Some(h)) => {
            let h = positive(&path.key("height"), h)?;
            if h > container.height {
                return Err(problem(
                    &path.key("height"),
                    ErrorKind::DoesNotFit,
                    format!(
                        "the target bed height {} m is above the box height {} m",
                        show(h),
                        show(container.height)
                    ),
                ));
            }
            FillTarget::Height(h)
        }
    };
    let estimated_count = match target {
        FillTarget::Count(n) => n,
        FillTarget::Height(h) => (BED_AREA_FRACTION * container.width * h / mean_area)
            .ceil()
            .max(1.0) as usize,
    };
    let mean_mass = materials[material].mass_of_area(mean_area);
    let settle_kinetic_energy = positive(
        &path.key("settle_kinetic_energy"),
        raw.settle_kinetic_energy
            .unwrap_or(estimated_count as f64 * 0.5 * mean_mass * SETTLE_SPEED * SETTLE_SPEED),
    )?;
    let settle_max_time = positive(
        &path.key("settle_max_time"),
        raw.settle_max_time.unwrap_or(DEFAULT_SETTLE_MAX_TIME),
    )?;
    Ok(Fill {
        method: raw.method.unwrap_or(FillMethod::Rain),
        target,
        grading,
        shape,
        material,
        settle_kinetic_energy,
        settle_max_time,
        estimated_count,
        // Resolved against the scene's simulation once the whole scene is known.
        integrator: raw.integrator.unwrap_or(Integrator::Explicit),
        jacobian: raw.jacobian.unwrap_or(Jacobian::Block),
        dt: f64::NAN,
        dt_is_auto: true,
        density_scaling: density_scaling_at(&path.key("density_scaling"), raw.density_scaling)?,
    })
}

fn output(
    path: &KeyPath,
    raw: Option<&RawOutput>,
    duration: f64,
    bodies: &[super::model::Body],
    sleepers: &[Sleeper],
    fill: Option<&Fill>,
    container: Option<&Container>,
) -> Check<Output> {
    let every = match raw.and_then(|r| r.every) {
        None => duration / 100.0,
        Some(e) => positive(&path.key("every"), e)?,
    };
    let known_ids = match fill.map(|f| f.target) {
        None => Some(bodies.len() + sleepers.len()),
        Some(FillTarget::Count(n)) => Some(bodies.len() + sleepers.len() + n),
        Some(FillTarget::Height(_)) => None,
    };
    let track = raw.and_then(|r| r.track.clone()).unwrap_or_default();
    for (j, id) in track.iter().enumerate() {
        let p = path.key("track").index(j);
        if let Some(k) = track[..j].iter().position(|t| t == id) {
            return Err(problem(
                &p,
                ErrorKind::Duplicate,
                format!("body id {id} is already listed at track[{k}]"),
            ));
        }
        if let Some(n) = known_ids
            && *id >= n
        {
            let range = if n == 0 {
                "the scene has no bodies".to_owned()
            } else {
                format!("the scene has {n} bodies (ids 0 to {})", n - 1)
            };
            return Err(problem(
                &p,
                ErrorKind::InvalidValue,
                format!("body id {id} is out of range: {range}"),
            ));
        }
    }
    let porosity_window = match raw.and_then(|r| r.porosity_window) {
        Some(w) => positive(&path.key("porosity_window"), w)?,
        None => {
            let free_widths: Vec<f64> = bodies
                .iter()
                .filter(|b| matches!(b.drive, Drive::Free { .. }))
                .map(|b| hydraulic_width(&b.shape))
                .collect();
            let stone = match fill {
                Some(f) => f.grading.mean_size(),
                None if !free_widths.is_empty() => free_widths.iter().sum::<f64>() / free_widths.len() as f64,
                None => 0.1 / POROSITY_WINDOW_STONES,
            };
            let window = POROSITY_WINDOW_STONES * stone;
            container.map_or(window, |c| window.min(c.width))
        }
    };
    let flag = |get: fn(&RawOutput) -> Option<bool>| raw.and_then(get).unwrap_or(false);
    Ok(Output {
        every,
        frames: flag(|r| r.frames),
        color: raw.and_then(|r| r.color).unwrap_or(ColorBy::Velocity),
        track,
        vtk: flag(|r| r.vtk),
        porosity_window,
        gif: flag(|r| r.gif),
        gif_width: integer_in(
            &path.key("gif_width"),
            raw.and_then(|r| r.gif_width),
            Output::DEFAULT_GIF_WIDTH,
            Output::GIF_WIDTH_RANGE,
            "px",
        )?,
        gif_frame_step: integer_in(
            &path.key("gif_frame_step"),
            raw.and_then(|r| r.gif_frame_step),
            1,
            (1, u32::MAX),
            "frames",
        )? as usize,
        gif_colors: integer_in(
            &path.key("gif_colors"),
            raw.and_then(|r| r.gif_colors),
            Output::DEFAULT_GIF_COLORS,
            Output::GIF_COLORS_RANGE,
            "colours",
        )?,
        max_bytes: match raw.and_then(|r| r.max_bytes) {
            Some(b) => positive(&path.key("max_bytes"), b)?,
            None => Output::DEFAULT_MAX_BYTES,
        },
    })
}

/// An integer key within `[low, high]`, `default` when absent.
fn integer_in(
    path: &KeyPath,
    value: Option<i64>,
    default: u32,
    (low, high): (u32, u32),
    unit: &str,
) -> Check<u32> {
    match value {
        None => Ok(default),
        Some(v) if (i64::from(low)..=i64::from(high)).contains(&v) => Ok(v as u32),
        Some(v) => Err(problem(
            path,
            ErrorKind::InvalidValue,
            if high == u32::MAX {
                format!("{v} must be at least {low} {unit}")
            } else {
                format!("{v} must be from {low} to {high} {unit}")
            },
        )),
    }
}

/// A body or wall present at t = 0, for the overlap check.
struct Solid<'a> {
    shape: &'a Polygon,
    pose: Pose,
    material: usize,
    moves: bool,
    label: String,
    path: KeyPath,
}

/// Bodies (and walls) that start overlapping deeper than the depth of sensitivity would never
/// be pushed apart: a vertex deeper than `d` makes no contact. Pairs of two non-moving bodies
/// never interact and are skipped. The depth of a pair is the smaller of the two materials'.
fn check_initial_overlaps(
    root: &KeyPath,
    bodies: &[super::model::Body],
    container: Option<&Container>,
    materials: &[Material],
) -> Check<()> {
    let mut solids: Vec<Solid<'_>> = Vec::new();
    if let Some(c) = container {
        for wall in &c.walls {
            solids.push(Solid {
                shape: &wall.shape,
                pose: Pose::new(wall.position, 0.0),
                material: c.material,
                moves: false,
                label: format!("the {} wall of the box", wall.name),
                path: root.key("container"),
            });
        }
    }
    for body in bodies {
        solids.push(Solid {
            shape: &body.shape,
            pose: Pose::new(body.position, 0.0),
            material: body.material,
            moves: !matches!(body.drive, Drive::Fixed),
            label: format!("body {}", body.id),
            path: root.key("body").index(body.id).key("vertices"),
        });
    }
    let boxes: Vec<_> = solids.iter().map(|s| s.shape.aabb(&s.pose)).collect();
    // Sweep along x over the boxes sorted by their left side.
    let mut order: Vec<usize> = (0..solids.len()).collect();
    order.sort_by(|&a, &b| boxes[a].min.x.total_cmp(&boxes[b].min.x).then(a.cmp(&b)));
    // (first, second, deepest boundary point, whether it is deeper than d)
    let mut found: Option<(usize, usize, f64, bool)> = None;
    let mut contacts = Vec::new();
    for (k, &a) in order.iter().enumerate() {
        for &b in &order[k + 1..] {
            if boxes[b].min.x > boxes[a].max.x {
                break;
            }
            if boxes[b].min.y > boxes[a].max.y || boxes[a].min.y > boxes[b].max.y {
                continue;
            }
            let (first, second) = (&solids[a], &solids[b]);
            if !first.moves && !second.moves {
                continue;
            }
            let depth = materials[first.material]
                .sensitivity_depth
                .min(materials[second.material].sensitivity_depth);
            contacts.clear();
            let counts = detect_pair(
                first.shape,
                &first.pose,
                second.shape,
                &second.pose,
                CellParams::with_depth(depth),
                &mut contacts,
            );
            // The near level calls a vertex lying exactly on the other's boundary (a body placed
            // touching a wall, corner on corner) "deep", so its verdict is confirmed by measuring
            // the depth. Points along the edges are measured too: two bodies can overlap with
            // every vertex on the other's boundary (two squares offset by half a side), which no
            // vertex test sees.
            let near_level_deep = counts.deep_vertices > 0;
            let deepest = deepest_point(first, second, near_level_deep).max(deepest_point(
                second,
                first,
                near_level_deep,
            ));
            let too_deep = deepest > depth * (1.0 + 1e-9);
            let crossing = counts.contacts == 0 && counts.deep_vertices == 0 && edges_cross(first, second);
            if too_deep || crossing {
                // Report the pair deterministically: the lowest pair of indices.
                let pair = (a.min(b), a.max(b), deepest, too_deep);
                if found.is_none_or(|f| (pair.0, pair.1) < (f.0, f.1)) {
                    found = Some(pair);
                }
            }
        }
    }
    let Some((a, b, deep, too_deep)) = found else {
        return Ok(());
    };
    // Blame the later moving one (walls come first, then bodies in file order).
    let (blamed, other) = if solids[b].moves { (b, a) } else { (a, b) };
    let depth = materials[solids[a].material]
        .sensitivity_depth
        .min(materials[solids[b].material].sensitivity_depth);
    // Crossing edges with every sampled boundary point shallower than `d` are not "deeper".
    let message = if too_deep {
        format!(
            "{} starts overlapping {} deeper than the depth of sensitivity {} m (a point of \
             its boundary is {} m inside): move them apart",
            solids[blamed].label,
            solids[other].label,
            approx(depth),
            approx(deep)
        )
    } else {
        format!(
            "{} starts crossing {} with no vertex inside the other: the overlap cannot be \
             detected; move them apart",
            solids[blamed].label, solids[other].label
        )
    };
    Err(problem(&solids[blamed].path, ErrorKind::Overlap, message))
}

/// Points of the boundary of `outer` sampled for the overlap check: each vertex (when
/// `with_vertices`) and [`EDGE_SAMPLES`] - 1 evenly spaced points inside each edge.
fn boundary_samples(outer: &Solid<'_>, with_vertices: bool) -> Vec<Vec2> {
    let mut world = Vec::new();
    outer.shape.world_vertices_into(&outer.pose, &mut world);
    let n = world.len();
    let mut out = Vec::with_capacity(n * EDGE_SAMPLES);
    for j in 0..n {
        let (a, b) = (world[j], world[(j + 1) % n]);
        if with_vertices {
            out.push(a);
        }
        for k in 1..EDGE_SAMPLES {
            out.push(a.lerp(b, k as f64 / EDGE_SAMPLES as f64));
        }
    }
    out
}

/// Edge subdivisions of the overlap check.
const EDGE_SAMPLES: usize = 8;

/// Most halvings of a step `[simulation] max_halvings` allows (a substep of `dt / 2^20`).
pub const MAX_HALVINGS: u32 = 20;

/// How far the deepest sampled boundary point of `outer` lies inside `polygon` (distance to
/// its boundary), m; 0 when none is inside.
fn deepest_point(outer: &Solid<'_>, polygon: &Solid<'_>, with_vertices: bool) -> f64 {
    let shape = polygon.shape;
    boundary_samples(outer, with_vertices)
        .into_iter()
        .map(|w| polygon.pose.inverse_transform_point(w))
        .filter(|p| shape.contains_point(*p))
        .map(|p| {
            (0..shape.len())
                .map(|j| {
                    let a = shape.vertex(j);
                    let along = (p - a)
                        .dot(shape.edge_direction(j))
                        .clamp(0.0, shape.edge_length(j));
                    p.distance(a + shape.edge_direction(j) * along)
                })
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max)
}

/// Whether an edge of one solid properly crosses an edge of the other (the case of two bodies
/// overlapping like a plus sign, which no vertex test sees).
fn edges_cross(first: &Solid<'_>, second: &Solid<'_>) -> bool {
    let mut p = Vec::new();
    let mut q = Vec::new();
    first.shape.world_vertices_into(&first.pose, &mut p);
    second.shape.world_vertices_into(&second.pose, &mut q);
    let side = |a: Vec2, b: Vec2, c: Vec2| cross(b - a, c - a);
    for i in 0..p.len() {
        let (a, b) = (p[i], p[(i + 1) % p.len()]);
        for j in 0..q.len() {
            let (c, d) = (q[j], q[(j + 1) % q.len()]);
            let (d1, d2) = (side(a, b, c), side(a, b, d));
            let (d3, d4) = (side(c, d, a), side(c, d, b));
            if d1 * d2 < 0.0 && d3 * d4 < 0.0 {
                return true;
            }
        }
    }
    false
}
