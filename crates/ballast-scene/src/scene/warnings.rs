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
        .chain(bearing_failures(scene))
        .collect()
}

/// Porosity of the bed assumed by [`surface_bearing_capacity`] (a settled fill is at 0.19-0.23).
pub const BEARING_POROSITY: f64 = 0.2;

/// The pressure a strip footing of width `width` (m) on the surface of a cohesionless bed of
/// stones of `density` (kg/m^3) can carry under `gravity` (m/s^2), Pa: Terzaghi's
/// `q_ult = 0.5 gamma B N_gamma` with `gamma = (1 - n) rho g` at [`BEARING_POROSITY`] and
/// Vesic's `N_gamma = 2 (N_q + 1) tan phi`, `N_q = e^(pi tan phi) tan^2(45 deg + phi / 2)`,
/// with the bed's friction angle taken as `atan(friction)`. An estimate (the friction angle of
/// an assembly of angular stones is not its stones' friction coefficient), good for telling a
/// bearing failure from a load the bed carries.
pub fn surface_bearing_capacity(width: f64, density: f64, friction: f64, gravity: f64) -> f64 {
    let tan_phi = friction;
    let phi = tan_phi.atan();
    let n_q =
        (std::f64::consts::PI * tan_phi).exp() * (std::f64::consts::FRAC_PI_4 + 0.5 * phi).tan().powi(2);
    let n_gamma = 2.0 * (n_q + 1.0) * tan_phi;
    0.5 * (1.0 - BEARING_POROSITY) * density * gravity * width * n_gamma
}

/// A free sleeper whose largest load, spread over its width and the bed's thickness, exceeds the
/// bed's [`surface_bearing_capacity`]: it will punch into the bed (a bearing failure, most of
/// the settlement in the first load), which a user asking for cyclic settlement should know.
fn bearing_failures(scene: &Scene) -> Vec<String> {
    use super::model::SleeperDrive;
    let Some(fill) = scene.fill.as_ref() else {
        return Vec::new();
    };
    let stone = &scene.materials[fill.material];
    let g = scene.simulation.gravity.length();
    scene
        .sleepers
        .iter()
        .enumerate()
        .filter_map(|(i, s)| {
            let load = match &s.drive {
                SleeperDrive::Free {
                    load_cycle: Some(c), ..
                } => c.max,
                SleeperDrive::Free { load, .. } => *load,
                SleeperDrive::Prescribed(_) => return None,
            };
            let pressure = (load + s.mass * g) / (s.width * stone.thickness);
            let capacity = surface_bearing_capacity(s.width, stone.density, stone.friction, g);
            (pressure > capacity).then(|| {
                format!(
                    "sleeper[{i}]: its largest load with its weight is {} kPa on the bed, above the {} kPa a \
                     {} m footing on the surface of this bed carries (Terzaghi, friction angle atan({}), \
                     porosity {BEARING_POROSITY}): it will punch into the bed, most of its settlement in the \
                     first load (a bearing failure, not cyclic settlement; docs/performance.md, \
                     \"Why the sleeper's settlement comes almost all in the first cycle\")",
                    short(pressure * 1e-3),
                    short(capacity * 1e-3),
                    short(s.width),
                    short(stone.friction)
                )
            })
        })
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Vesic's bearing factor at 30 degrees is 22.40 (his table; Das, *Principles of Foundation
    /// Engineering*, table 3.3): the capacity of a 1 m footing is `0.5 gamma N_gamma`.
    #[test]
    fn the_bearing_capacity_follows_vesics_table() {
        let gamma = (1.0 - BEARING_POROSITY) * 2000.0 * 10.0;
        let q = surface_bearing_capacity(1.0, 2000.0, 30f64.to_radians().tan(), 10.0);
        assert!((q / (0.5 * gamma) / 22.40 - 1.0).abs() < 1e-3, "{q}");
        // Linear in the width.
        let q2 = surface_bearing_capacity(2.0, 2000.0, 30f64.to_radians().tan(), 10.0);
        assert!((q2 / q - 2.0).abs() < 1e-12);
    }

    /// The cyclic sleeper example's 12 kN on 0.25 m (53 kPa with its weight) is below the
    /// 68 kPa its bed carries; the 50 kN it had before (200 kPa) is above it.
    #[test]
    fn a_sleeper_loaded_past_the_beds_capacity_gets_a_note() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/sleeper-cyclic.toml");
        let text = std::fs::read_to_string(path).unwrap();
        let scene = crate::scene::parse_scene(&text, "sleeper-cyclic.toml").unwrap();
        assert!(
            bearing_failures(&scene).is_empty(),
            "{:?}",
            bearing_failures(&scene)
        );
        assert!(scene_notes(&scene).iter().all(|n| !n.contains("punch")));
        let heavy = text.replace("max = 12000.0", "max = 50000.0");
        assert_ne!(heavy, text);
        let scene = crate::scene::parse_scene(&heavy, "sleeper-cyclic.toml").unwrap();
        let notes = bearing_failures(&scene);
        assert_eq!(notes.len(), 1, "{notes:?}");
        assert!(
            notes[0].starts_with("sleeper[0]: its largest load with its weight is 204.7"),
            "{}",
            notes[0]
        );
        assert!(notes[0].contains("above the 68.47"), "{}", notes[0]);
    }
}
