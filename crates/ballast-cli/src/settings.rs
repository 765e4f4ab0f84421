//! `settings.json`: the resolved settings of a run (after the command line's overrides), written
//! beside its outputs so that `ballast render DIR` can redraw the time-series plot (its phases)
//! and the report page without the scene file.

use crate::atomic::write_atomic;
use crate::run::{RunError, output_error};
use crate::scene::{self, Scene};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// File name of the settings in an output directory.
pub const SETTINGS_FILE: &str = "settings.json";

/// A vibration as run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VibrationSettings {
    /// What vibrates: `box`, `body N` or `sleeper N`.
    pub of: String,
    /// `vertical`, `horizontal` or `combined`.
    pub mode: String,
    /// Amplitude, m.
    pub amplitude: f64,
    /// Frequency, Hz.
    pub frequency: f64,
    /// Start, ramp and stop, s.
    pub start: f64,
    /// Length of the smooth start and stop, s.
    pub ramp: f64,
    /// Stop, s.
    pub stop: f64,
    /// Peak acceleration `A (2 pi f)^2`, m/s^2.
    pub peak_acceleration: f64,
}

/// `[output]` `gif_width`, `gif_frame_step`, `gif_colors`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GifSettings {
    /// Width, px.
    pub width: u32,
    /// Every how many frames one is kept.
    pub frame_step: usize,
    /// Palette size.
    pub colors: u32,
}

impl Default for GifSettings {
    fn default() -> Self {
        GifSettings {
            width: scene::Output::DEFAULT_GIF_WIDTH,
            frame_step: 1,
            colors: scene::Output::DEFAULT_GIF_COLORS,
        }
    }
}

impl GifSettings {
    /// The encoder's options, each frame shown `delay_ms`.
    pub fn options(&self, delay_ms: u32) -> crate::render::GifOptions {
        crate::render::GifOptions {
            width_px: self.width,
            frame_step: self.frame_step,
            colors: self.colors,
            delay_ms,
        }
    }
}

/// A material as run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaterialSettings {
    /// Name.
    pub name: String,
    /// Density, kg/m^3.
    pub density: f64,
    /// Normal stiffness of one contact, N/m.
    pub normal_stiffness: f64,
    /// Coulomb coefficient.
    pub friction: f64,
    /// Depth of sensitivity `d`, m.
    pub sensitivity_depth: f64,
}

/// The resolved settings of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSettings {
    /// The scene's `description`.
    pub description: Option<String>,
    /// Main-phase duration, s.
    pub duration: f64,
    /// Time step, s, and whether it was chosen automatically.
    pub dt: f64,
    /// Whether `dt = "auto"`.
    pub dt_auto: bool,
    /// `park` or `explicit`.
    pub integrator: String,
    /// Jacobian of Park's Newton iterations.
    pub jacobian: String,
    /// Time between samples, s.
    pub every: f64,
    /// Stones coloured by `velocity` or `force`.
    pub color: String,
    /// How the animation is made from the frames.
    pub gif: GifSettings,
    /// Inner width and height of the box and its wall thickness, m.
    pub container: Option<[f64; 3]>,
    /// Every vibration (the box's, bodies', sleepers').
    pub vibrations: Vec<VibrationSettings>,
    /// The fill: method, target and grading, in words.
    pub fill: Option<String>,
    /// Explicit bodies.
    pub explicit_bodies: usize,
    /// Sleepers.
    pub sleepers: usize,
    /// Materials.
    pub materials: Vec<MaterialSettings>,
    /// The warnings of the scene (`ballast check` prints the same).
    pub warnings: Vec<String>,
}

fn vibration_of(of: String, v: &scene::Vibration) -> VibrationSettings {
    VibrationSettings {
        of,
        mode: format!("{:?}", v.mode).to_lowercase(),
        amplitude: v.amplitude,
        frequency: v.frequency,
        start: v.start,
        ramp: v.ramp,
        stop: v.stop,
        peak_acceleration: v.peak_acceleration(),
    }
}

impl RunSettings {
    /// The settings of `scene` as run.
    pub fn of(scene: &Scene) -> Self {
        let mut vibrations = Vec::new();
        if let Some(v) = scene.container.as_ref().and_then(|c| c.vibration.as_ref()) {
            vibrations.push(vibration_of("box".into(), v));
        }
        for b in &scene.bodies {
            if let scene::Drive::Prescribed(scene::Motion::Vibration(v)) = &b.drive {
                vibrations.push(vibration_of(format!("body {}", b.id), v));
            }
        }
        for s in &scene.sleepers {
            match &s.drive {
                scene::SleeperDrive::Free { exciter: Some(v), .. } => {
                    vibrations.push(vibration_of(format!("sleeper {}", s.id), v))
                }
                scene::SleeperDrive::Prescribed(scene::Motion::Vibration(v)) => {
                    vibrations.push(vibration_of(format!("sleeper {}", s.id), v))
                }
                _ => {}
            }
        }
        let fill = scene.fill.as_ref().map(|f| {
            let target = match f.target {
                scene::FillTarget::Count(n) => format!("{n} stones"),
                scene::FillTarget::Height(h) => {
                    format!("to a bed {h} m high (about {} stones)", f.estimated_count)
                }
            };
            let sieves: Vec<String> = f
                .grading
                .sieves
                .iter()
                .zip(&f.grading.passing)
                .map(|(s, p)| format!("{:.1} mm: {:.1} %", s * 1e3, p * 1e2))
                .collect();
            format!(
                "{:?} fill, {target}, mean size {:.1} mm (sieves {}), settling at most {} s",
                f.method,
                f.grading.mean_size() * 1e3,
                sieves.join(", "),
                f.settle_max_time
            )
            .to_lowercase()
        });
        RunSettings {
            description: scene.description.clone(),
            duration: scene.simulation.duration,
            dt: scene.simulation.dt,
            dt_auto: scene.simulation.dt_is_auto,
            integrator: format!("{:?}", scene.simulation.integrator).to_lowercase(),
            jacobian: format!("{:?}", scene.simulation.jacobian).to_lowercase(),
            every: scene.output.every,
            color: format!("{:?}", scene.output.color).to_lowercase(),
            gif: GifSettings {
                width: scene.output.gif_width,
                frame_step: scene.output.gif_frame_step,
                colors: scene.output.gif_colors,
            },
            container: scene
                .container
                .as_ref()
                .map(|c| [c.width, c.height, c.wall_thickness]),
            vibrations,
            fill,
            explicit_bodies: scene.bodies.len(),
            sleepers: scene.sleepers.len(),
            materials: scene
                .materials
                .iter()
                .map(|m| MaterialSettings {
                    name: m.name.clone(),
                    density: m.density,
                    normal_stiffness: m.normal_stiffness,
                    friction: m.friction,
                    sensitivity_depth: m.sensitivity_depth,
                })
                .collect(),
            warnings: scene::warnings::scene_warnings(scene),
        }
    }

    /// Writes `settings.json` into `out`, atomically.
    pub fn write(&self, out: &Path) -> Result<(), RunError> {
        let path = out.join(SETTINGS_FILE);
        let json = serde_json::to_vec_pretty(self).map_err(|e| output_error(&path, e))?;
        write_atomic(&path, &json).map_err(|e| output_error(&path, e))
    }

    /// Reads `settings.json` of `dir`; `None` when there is none (a run of an older version).
    pub fn read(dir: &Path) -> Result<Option<Self>, RunError> {
        read_json(&dir.join(SETTINGS_FILE))
    }
}

/// Reads the JSON file at `path`; `None` when there is none.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Option<T>, RunError> {
    match std::fs::read(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(output_error(path, e)),
        Ok(bytes) => serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|e| output_error(path, e)),
    }
}
