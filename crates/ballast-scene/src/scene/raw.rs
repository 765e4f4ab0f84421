//! The scene file as written: serde structs that mirror the TOML one to one. Unknown keys are
//! refused here (`deny_unknown_fields`); ranges, cross-references and geometry are checked by
//! the validation pass, which turns these into a [`super::Scene`].
//!
//! Optional keys are `Option` so that validation can tell "not given" from "given as the
//! default" (for example `velocity` on a fixed body is a contradiction even when it is zero).

use std::fmt;
use std::marker::PhantomData;

use serde::Deserialize;
use serde::de::{self, Deserializer, SeqAccess, Visitor};

use super::model::{ColorBy, FillMethod, Integrator, Jacobian, StepControl, VibrationMode};

/// The whole file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawScene {
    pub description: Option<String>,
    pub simulation: Option<RawSimulation>,
    pub output: Option<RawOutput>,
    #[serde(default)]
    pub material: Vec<RawMaterial>,
    pub container: Option<RawContainer>,
    #[serde(default)]
    pub body: Vec<RawBody>,
    pub fill: Option<RawFill>,
    #[serde(default)]
    pub sleeper: Vec<RawSleeper>,
}

/// `[simulation]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSimulation {
    pub duration: f64,
    pub dt: Option<RawTimeStep>,
    pub integrator: Option<Integrator>,
    pub jacobian: Option<Jacobian>,
    pub gravity: Option<Pair<f64>>,
    pub seed: Option<u64>,
    pub threads: Option<usize>,
    pub newton_tolerance: Option<f64>,
    pub newton_increment_tolerance: Option<f64>,
    pub max_newton_iterations: Option<usize>,
    pub density_scaling: Option<f64>,
    pub step_control: Option<StepControl>,
    pub max_halvings: Option<u32>,
}

/// `[output]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawOutput {
    pub every: Option<f64>,
    pub frames: Option<bool>,
    pub color: Option<ColorBy>,
    pub track: Option<Vec<usize>>,
    pub vtk: Option<bool>,
    pub porosity_window: Option<f64>,
    pub gif: Option<bool>,
    pub gif_width: Option<i64>,
    pub gif_frame_step: Option<i64>,
    pub gif_colors: Option<i64>,
    pub max_bytes: Option<f64>,
}

/// One `[[material]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawMaterial {
    pub name: String,
    pub density: f64,
    pub thickness: Option<f64>,
    pub normal_stiffness: f64,
    pub normal_damping: Option<f64>,
    pub restitution: Option<f64>,
    pub friction: f64,
    pub tangential_stiffness: Option<f64>,
    pub tangential_damping: Option<f64>,
    pub sensitivity_depth: Option<f64>,
}

/// `[container]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawContainer {
    pub width: f64,
    pub height: f64,
    pub material: Option<String>,
    pub wall_thickness: Option<f64>,
    pub vibration: Option<RawVibration>,
}

/// A vibration table (`[container.vibration]`, a sleeper's `vibration`, a `motion.vibration`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawVibration {
    pub mode: VibrationMode,
    pub amplitude: f64,
    pub frequency: f64,
    pub phase: Option<f64>,
    pub start: Option<f64>,
    pub ramp: Option<f64>,
    pub stop: Option<f64>,
}

/// A prescribed motion table.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawMotion {
    pub velocity: Option<Pair<f64>>,
    pub angular_velocity: Option<f64>,
    pub vibration: Option<RawVibration>,
}

/// One `[[body]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawBody {
    pub vertices: Vec<Pair<f64>>,
    pub velocity: Option<Pair<f64>>,
    pub angular_velocity: Option<f64>,
    pub material: Option<String>,
    pub fixed: Option<bool>,
    pub motion: Option<RawMotion>,
    pub force: Option<Pair<f64>>,
}

/// `[fill]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawFill {
    pub method: Option<FillMethod>,
    pub count: Option<usize>,
    pub height: Option<f64>,
    pub grading: RawGrading,
    pub shape: Option<RawShape>,
    pub material: Option<String>,
    pub settle_kinetic_energy: Option<f64>,
    pub settle_max_time: Option<f64>,
    pub integrator: Option<Integrator>,
    pub jacobian: Option<Jacobian>,
    pub dt: Option<RawTimeStep>,
    pub density_scaling: Option<f64>,
}

/// `[fill.grading]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawGrading {
    pub sieves_mm: Vec<f64>,
    pub passing_percent: Vec<f64>,
}

/// `[fill.shape]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawShape {
    pub vertices: Option<Pair<usize>>,
    pub elongation: Option<Pair<f64>>,
    pub irregularity: Option<f64>,
    pub convex: Option<bool>,
}

/// One `[[sleeper]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSleeper {
    pub width: f64,
    pub height: f64,
    pub x: f64,
    pub material: Option<String>,
    pub load: Option<f64>,
    pub load_cycle: Option<RawLoadCycle>,
    pub guidance: Option<RawGuidance>,
    pub vibration: Option<RawVibration>,
    pub motion: Option<RawMotion>,
}

/// A sleeper's `guidance`: a word, or `{ rotational_stiffness = k }`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum RawGuidance {
    Vertical,
    VerticalRotating,
    Free,
    RotationalSpring { rotational_stiffness: f64 },
}

/// The words `guidance` accepts.
const GUIDANCE_WORDS: &[&str] = &["vertical", "vertical-rotating", "free"];

impl<'de> Deserialize<'de> for RawGuidance {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct GuidanceVisitor;
        impl<'de> Visitor<'de> for GuidanceVisitor {
            type Value = RawGuidance;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("\"vertical\", \"vertical-rotating\", \"free\" or { rotational_stiffness = ... }")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<RawGuidance, E> {
                match v {
                    "vertical" => Ok(RawGuidance::Vertical),
                    "vertical-rotating" => Ok(RawGuidance::VerticalRotating),
                    "free" => Ok(RawGuidance::Free),
                    other => Err(E::unknown_variant(other, GUIDANCE_WORDS)),
                }
            }
            fn visit_map<A: de::MapAccess<'de>>(self, mut map: A) -> Result<RawGuidance, A::Error> {
                let mut stiffness = None;
                while let Some(key) = map.next_key::<String>()? {
                    if key != "rotational_stiffness" {
                        return Err(de::Error::unknown_field(&key, &["rotational_stiffness"]));
                    }
                    if stiffness.is_some() {
                        return Err(de::Error::duplicate_field("rotational_stiffness"));
                    }
                    stiffness = Some(map.next_value::<f64>()?);
                }
                let rotational_stiffness =
                    stiffness.ok_or_else(|| de::Error::missing_field("rotational_stiffness"))?;
                Ok(RawGuidance::RotationalSpring { rotational_stiffness })
            }
        }
        deserializer.deserialize_any(GuidanceVisitor)
    }
}

/// A sleeper's `load_cycle`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawLoadCycle {
    pub min: f64,
    pub max: f64,
    pub frequency: f64,
    pub start: Option<f64>,
}

/// `dt`: seconds, or the word `"auto"`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum RawTimeStep {
    Auto,
    Seconds(f64),
}

impl<'de> Deserialize<'de> for RawTimeStep {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct TimeStepVisitor;
        impl Visitor<'_> for TimeStepVisitor {
            type Value = RawTimeStep;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a time step in seconds or \"auto\"")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<RawTimeStep, E> {
                Ok(RawTimeStep::Seconds(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<RawTimeStep, E> {
                Ok(RawTimeStep::Seconds(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<RawTimeStep, E> {
                Ok(RawTimeStep::Seconds(v as f64))
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<RawTimeStep, E> {
                if v == "auto" {
                    Ok(RawTimeStep::Auto)
                } else {
                    Err(E::invalid_value(de::Unexpected::Str(v), &self))
                }
            }
        }
        deserializer.deserialize_any(TimeStepVisitor)
    }
}

/// An array of exactly two values (`[x, y]`, `[min, max]`). Written by hand because a fixed
/// size array would silently drop a third element with the TOML deserializer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pair<T>(pub T, pub T);

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Pair<T> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct PairVisitor<T>(PhantomData<T>);
        impl<'de, T: Deserialize<'de>> Visitor<'de> for PairVisitor<T> {
            type Value = Pair<T>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an array of two values")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Pair<T>, A::Error> {
                let first = seq
                    .next_element()?
                    .ok_or_else(|| de::Error::invalid_length(0, &self))?;
                let second = seq
                    .next_element()?
                    .ok_or_else(|| de::Error::invalid_length(1, &self))?;
                let mut length = 2;
                while seq.next_element::<de::IgnoredAny>()?.is_some() {
                    length += 1;
                }
                if length > 2 {
                    return Err(de::Error::invalid_length(length, &self));
                }
                Ok(Pair(first, second))
            }
        }
        deserializer.deserialize_seq(PairVisitor(PhantomData))
    }
}
