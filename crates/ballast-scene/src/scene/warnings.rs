//! Every warning a scene gives, in one place for `ballast check` and `ballast run`: the ones
//! found while validating ([`Scene::warnings`]: unused materials, a `jacobian` with the explicit
//! method, `phase` on a mode without two components, a vibration `start` after the end,
//! `dt * omega` too large, a depth of sensitivity above a quarter of the smallest body, ...)
//! followed by the plausibility checks of [`plausibility`] (sizes, amplitudes and accelerations
//! far outside what ballast is, with the unit that was probably meant).

use super::model::Scene;
use std::io::Write;

/// Every warning of `scene`, one line each, in the order `check` and `run` print them.
pub fn scene_warnings(scene: &Scene) -> Vec<String> {
    let mut all = scene.warnings.clone();
    all.extend(plausibility(scene));
    all
}

/// What `check` and `run` say about `scene` that is not wrong but not obvious, one line each:
/// printed as `note: ...`, not counted among the warnings (a rain fill commonly starts taller
/// than its box, and a warning on every such scene would teach users to ignore warnings).
pub fn scene_notes(scene: &Scene) -> Vec<String> {
    stretched_walls(scene)
        .into_iter()
        .chain(density_scaling(scene))
        .collect()
}

/// Density scaling is on: say what it does to the motion and that it is for slow loading only.
fn density_scaling(scene: &Scene) -> Option<String> {
    let s = scene.simulation.density_scaling;
    (s != 1.0).then(|| {
        format!(
            "simulation.density_scaling = {}: every body's inertia is {} times its mass (weights and \
             loads are real), so contact frequencies are {} times lower, the automatic step {} times \
             longer and a free fall accelerates at g / {}; for slow, quasi-static loading only \
             (docs/scene-format.md, \"Density scaling\"){}",
            short(s),
            short(s),
            short(s.sqrt()),
            short(s.sqrt()),
            short(s),
            match scene.fill.as_ref().map(|f| f.density_scaling) {
                Some(f) if f == s => String::new(),
                Some(f) => format!("; the fill runs with fill.density_scaling = {}", short(f)),
                None => String::new(),
            }
        )
    })
}

/// The side walls are extended upwards when the fill's initial column of stones is taller than
/// the box (so that stones released above it fall in rather than over): say so, with the height
/// the walls get (`crate::build` does the stretching).
fn stretched_walls(scene: &Scene) -> Option<String> {
    let (container, fill) = (scene.container.as_ref()?, scene.fill.as_ref()?);
    let column = crate::build::initial_stack_height(scene, fill);
    (column > container.height).then(|| {
        format!(
            "container.height: the fill's initial column of stones is {} m tall, above the box's {} m; \
             the side walls are extended to {} m for the fill (and stay so)",
            short(column),
            short(container.height),
            short(column + container.wall_thickness)
        )
    })
}

/// Writes [`scene_warnings`] to `sink` as `warning: ...` lines, then [`scene_notes`] as
/// `note: ...` lines (stderr for `check` and `run`).
pub fn write_warnings(scene: &Scene, sink: &mut dyn Write) -> std::io::Result<()> {
    for w in scene_warnings(scene) {
        writeln!(sink, "warning: {w}")?;
    }
    for n in scene_notes(scene) {
        writeln!(sink, "note: {n}")?;
    }
    Ok(())
}

/// Prints [`scene_warnings`] on stderr.
pub fn print_warnings(scene: &Scene) {
    // A closed stderr is no reason to stop a run.
    let _ = write_warnings(scene, &mut std::io::stderr().lock());
}

/// What ballast is, for [`plausibility`]: each quantity's range and unit; values outside get a
/// warning, with the unit that was probably meant when the value converted by it falls inside.
pub mod plausible {
    /// Inner width and height of a test box, m (a 5 cm cell to a 20 m track section).
    pub const BOX_SIZE: (f64, f64) = (0.05, 20.0);
    /// Size of a stone or an explicit body, m (1 mm to 2 m: grit to a sleeper's length).
    pub const BODY_SIZE: (f64, f64) = (1e-3, 2.0);
    /// Sieve size of a grading curve, m (1 mm to 150 mm; EN 13450 ballast is 22.4 to 63 mm).
    pub const SIEVE: (f64, f64) = (1e-3, 0.15);
    /// Vibration amplitude, m (0.01 mm to 50 mm; tamping and compaction run at 1 to 10 mm).
    pub const AMPLITUDE: (f64, f64) = (1e-5, 0.05);
    /// Vibration frequency, Hz (0.1 Hz to 500 Hz).
    pub const FREQUENCY: (f64, f64) = (0.1, 500.0);
    /// Peak acceleration of a vibration, m/s^2: at most 100 g (tampers and compactors run at
    /// 5 to 60 g; the seed paper's 7 mm at 45 Hz is 57 g).
    pub const PEAK_ACCELERATION: f64 = 100.0 * 9.81;
    /// Density of a material, kg/m^3 (wood to steel and beyond).
    pub const DENSITY: (f64, f64) = (300.0, 20_000.0);
}

/// `value` (in `unit`) against `range`: a warning naming `key`, with a likely unit when
/// `value * factor` of one of `conversions` (factor, what was probably typed) lies in the range.
fn out_of_range(
    key: &str,
    what: &str,
    value: f64,
    range: (f64, f64),
    unit: &str,
    conversions: &[(f64, &str)],
) -> Option<String> {
    if (range.0..=range.1).contains(&value) || !value.is_finite() {
        return None;
    }
    let hint = conversions
        .iter()
        .find(|(factor, _)| (range.0..=range.1).contains(&(value * factor)))
        .map_or(String::new(), |(factor, typed)| {
            format!(": {typed}? that would be {} {unit}", short(value * factor))
        });
    Some(format!(
        "key `{key}`: {what} {} {unit} is far outside what ballast is ({} to {} {unit}){hint}",
        short(value),
        short(range.0),
        short(range.1)
    ))
}

/// Four significant digits, no trailing zeros.
fn short(value: f64) -> String {
    let text = format!("{value:.4e}");
    let number: f64 = text.parse().unwrap_or(value);
    format!("{number}")
}

/// Millimetres typed as metres: the value over 1000.
const MM_AS_M: (f64, &str) = (1e-3, "millimetres typed as metres");
/// Metres typed as millimetres: the value times 1000.
const M_AS_MM: (f64, &str) = (1e3, "metres typed as millimetres");

fn vibration_warnings(key: &str, v: &super::model::Vibration, warnings: &mut Vec<String>) {
    let amplitude = out_of_range(
        &format!("{key}.amplitude"),
        "an amplitude of",
        v.amplitude,
        plausible::AMPLITUDE,
        "m",
        &[MM_AS_M],
    );
    let amplitude_flagged = amplitude.is_some();
    warnings.extend(amplitude);
    warnings.extend(out_of_range(
        &format!("{key}.frequency"),
        "a frequency of",
        v.frequency,
        plausible::FREQUENCY,
        "Hz",
        &[(1.0 / std::f64::consts::TAU, "rad/s typed as Hz")],
    ));
    let peak = v.peak_acceleration();
    if peak > plausible::PEAK_ACCELERATION && !amplitude_flagged {
        warnings.push(format!(
            "key `{key}`: a peak acceleration A (2 pi f)^2 = {} m/s^2 ({} g) is far above what \
             ballast is shaken with (at most {} m/s^2 = 100 g): check `amplitude` (m) and \
             `frequency` (Hz)",
            short(peak),
            short(peak / 9.81),
            short(plausible::PEAK_ACCELERATION)
        ));
    } else if peak > plausible::PEAK_ACCELERATION {
        warnings.push(format!(
            "key `{key}`: the peak acceleration is {} m/s^2 ({} g)",
            short(peak),
            short(peak / 9.81)
        ));
    }
}

/// Warnings for values far outside what a ballast scene is (the ranges of [`plausible`]),
/// each with the unit that was probably meant.
pub fn plausibility(scene: &Scene) -> Vec<String> {
    use super::model::{Drive, Motion, SleeperDrive};
    let mut warnings = Vec::new();
    if let Some(c) = &scene.container {
        for (key, value) in [("container.width", c.width), ("container.height", c.height)] {
            warnings.extend(out_of_range(
                key,
                "a box side of",
                value,
                plausible::BOX_SIZE,
                "m",
                &[MM_AS_M],
            ));
        }
        if let Some(v) = &c.vibration {
            vibration_warnings("container.vibration", v, &mut warnings);
        }
    }
    for (i, m) in scene.materials.iter().enumerate() {
        warnings.extend(out_of_range(
            &format!("material[{i}].density"),
            "a density of",
            m.density,
            plausible::DENSITY,
            "kg/m^3",
            &[(1e3, "g/cm^3 typed as kg/m^3")],
        ));
    }
    for b in &scene.bodies {
        let (low, high) = b.shape.vertices().iter().fold(
            (
                ballast_geom::Vec2::splat(f64::INFINITY),
                ballast_geom::Vec2::splat(f64::NEG_INFINITY),
            ),
            |(lo, hi), v| (lo.min(*v), hi.max(*v)),
        );
        let size = (high - low).max_element();
        warnings.extend(out_of_range(
            &format!("body[{}].vertices", b.id),
            "a body of size",
            size,
            plausible::BODY_SIZE,
            "m",
            &[MM_AS_M],
        ));
        if let Drive::Prescribed(Motion::Vibration(v)) = &b.drive {
            vibration_warnings(&format!("body[{}].motion.vibration", b.id), v, &mut warnings);
        }
    }
    for (i, s) in scene.sleepers.iter().enumerate() {
        let vibration = match &s.drive {
            SleeperDrive::Free { exciter: Some(v), .. } => Some(("vibration", v)),
            SleeperDrive::Prescribed(Motion::Vibration(v)) => Some(("motion.vibration", v)),
            _ => None,
        };
        if let Some((key, v)) = vibration {
            vibration_warnings(&format!("sleeper[{i}].{key}"), v, &mut warnings);
        }
    }
    if let Some(f) = &scene.fill {
        // One warning for the curve: the first sieve outside the range.
        let warning = f.grading.sieves.iter().enumerate().find_map(|(j, s)| {
            out_of_range(
                &format!("fill.grading.sieves_mm[{j}]"),
                "a sieve of",
                s * 1e3,
                (plausible::SIEVE.0 * 1e3, plausible::SIEVE.1 * 1e3),
                "mm",
                &[M_AS_MM],
            )
        });
        warnings.extend(warning);
    }
    warnings
}
