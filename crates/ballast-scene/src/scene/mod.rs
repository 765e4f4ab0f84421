//! Scene files: the TOML description of a `ballast` run (materials, box, explicit bodies, fill,
//! sleepers, simulation and output settings), its validation, and its errors.
//!
//! The format is documented key by key in `docs/scene-format.md`. Loading goes in three passes:
//!
//! 1. TOML parsing into a spanned document ([`toml::de::DeTable`]): syntax errors.
//! 2. Deserialization into raw structs that mirror the file (`deny_unknown_fields`): unknown
//!    keys (with the nearest valid key suggested), wrong types, missing required keys.
//! 3. Validation into a [`Scene`]: ranges, names, geometry, fit, initial overlaps and the
//!    explicit time step; defaults are resolved here.
//!
//! Every failure is a [`SceneError`] whose `Display` is one line naming the file, the line and
//! column when known, and the key.

mod error;
mod locate;
mod model;
mod raw;
mod stability;
mod validate;
pub mod warnings;

use std::path::Path;

use serde::Deserialize;
use toml::de::DeTable;

pub use error::{ErrorKind, Position, SceneError};
pub use model::{
    Body, ColorBy, Container, Drive, Fill, FillMethod, FillTarget, Grading, Integrator, Jacobian, Material,
    Motion, Output, Scene, Simulation, Sleeper, SleeperDrive, SleeperGuidance, StepControl, StoneShape,
    Vibration, VibrationMode, Wall,
};
pub use stability::{
    AUTO_EXPLICIT_FRACTION, AUTO_PARK_STEP_TIMES_OMEGA, AUTO_STEPS_PER_LOAD_PERIOD,
    AUTO_STEPS_PER_VIBRATION_PERIOD, AUTO_STEPS_WITHOUT_CONTACT, AutoStepLimit, ContactFrequency,
    ExplicitDashpotFit, ImmovableBody, MODEL_STONE_LEVER_FACTOR, MovingBody, RestitutionDashpot,
    SMALLEST_STONE_AREA_FACTOR, StepRegime, auto_park_h_omega, auto_step_explanation, auto_time_step,
    auto_time_step_limited_by, auto_time_step_of, auto_time_step_of_scene, auto_time_step_with,
    contact_frequency, critical_step, explicit_dashpot_fit, explicit_stability_limit, highest_frequency,
    highest_load_frequency, quasi_static_park_h_omega, step_regime, stiffest_contact, stiffest_contact_among,
    stiffest_contact_with_scaling,
};
pub use validate::{
    BED_AREA_FRACTION, DEFAULT_DEPTH, DEFAULT_DEPTH_FRACTION, DEFAULT_SETTLE_MAX_TIME, MAX_HALVINGS,
    MEAN_STONE_AREA_FACTOR, PARK_UNRESOLVED_STEP_TIMES_OMEGA, POROSITY_WINDOW_STONES, SETTLE_SPEED,
};

pub use locate::nearest;
use locate::{KeyPath, SpanIndex};

/// Reads and validates the scene file at `path`.
pub fn load_scene(path: &Path) -> Result<Scene, SceneError> {
    load_scene_with_duration(path, None)
}

/// Reads and validates the scene file at `path` as if its `simulation.duration` were
/// `duration` (when given, as `ballast run --duration` does), so that every default derived
/// from the duration follows: a vibration's `stop`, `output.every`, the automatic step of a
/// scene without contacts, and the checks against the duration.
pub fn load_scene_with_duration(path: &Path, duration: Option<f64>) -> Result<Scene, SceneError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| SceneError::Read {
        file: file.clone(),
        source,
    })?;
    parse_scene_with_duration(&text, &file, duration)
}

/// Parses and validates scene text; `file_name` is only used in error messages.
pub fn parse_scene(text: &str, file_name: &str) -> Result<Scene, SceneError> {
    parse_scene_with_duration(text, file_name, None)
}

/// [`parse_scene`] with the duration overridden, as [`load_scene_with_duration`].
pub fn parse_scene_with_duration(
    text: &str,
    file_name: &str,
    duration: Option<f64>,
) -> Result<Scene, SceneError> {
    let document = DeTable::parse(text).map_err(|e| syntax_error(&e, text, file_name))?;
    let index = SpanIndex::build(document.get_ref());
    let mut raw = raw::RawScene::deserialize(toml::de::Deserializer::from(document))
        .map_err(|e| deserialize_error(&e, &index, text, file_name))?;
    if let (Some(duration), Some(simulation)) = (duration, raw.simulation.as_mut()) {
        simulation.duration = duration;
    }
    validate::validate(raw).map_err(|p| {
        let position = index
            .span_of(&p.path)
            .map(|span| Position::of_offset(text, span.start));
        invalid(file_name, position, &p.path, p.kind, p.message)
    })
}

fn invalid(
    file: &str,
    position: Option<Position>,
    path: &KeyPath,
    kind: ErrorKind,
    message: String,
) -> SceneError {
    SceneError::Invalid {
        file: file.to_owned(),
        position,
        key: (!path.is_root()).then(|| path.to_string()),
        kind,
        message: error::one_line(&message),
    }
}

fn syntax_error(e: &toml::de::Error, text: &str, file: &str) -> SceneError {
    let span = e.span();
    let position = span.as_ref().map(|s| Position::of_offset(text, s.start));
    // Quote the offending text when it is short and on one line (a duplicate key, say).
    let quoted = span
        .and_then(|s| text.get(s))
        .filter(|t| !t.is_empty() && t.len() <= 40 && !t.contains('\n'));
    let message = match quoted {
        Some(t) => format!("TOML syntax error: {} (at `{t}`)", e.message()),
        None => format!("TOML syntax error: {}", e.message()),
    };
    invalid(file, position, &KeyPath::root(), ErrorKind::Syntax, message)
}

/// The words between backticks in a serde message: ``unknown field `x`, expected `a` or `b` ``
/// gives `["x", "a", "b"]`.
fn backticked(message: &str) -> Vec<&str> {
    message.split('`').skip(1).step_by(2).collect()
}

/// Serde's names of what was expected or found, in the words of a TOML user.
fn plain(description: &str) -> String {
    match description {
        "f64" | "f32" => "a number".to_owned(),
        "u64" | "u32" | "usize" => "a non-negative integer".to_owned(),
        "i64" | "i32" => "an integer".to_owned(),
        "a sequence" | "sequence" => "an array".to_owned(),
        "map" | "a map" => "a table".to_owned(),
        "variant identifier" => "one of the allowed words".to_owned(),
        s if s.starts_with("struct ") => "a table".to_owned(),
        s => s.to_owned(),
    }
}

/// Rewrites serde's messages into the scene's vocabulary (keys, not fields) with the key path
/// found from the error's span.
fn deserialize_error(e: &toml::de::Error, index: &SpanIndex, text: &str, file: &str) -> SceneError {
    let span = e.span();
    let position = span.as_ref().map(|s| Position::of_offset(text, s.start));
    let mut path = span.as_ref().map(|s| index.path_at(s)).unwrap_or_default();
    let message = e.message();
    let (kind, text) = if let Some(rest) = message.strip_prefix("unknown field ") {
        let words = backticked(rest);
        let unknown = words.first().copied().unwrap_or("");
        let valid = words.get(1..).unwrap_or(&[]);
        let text = match nearest(unknown, valid) {
            Some(near) => format!("unknown key `{unknown}`; did you mean `{near}`?"),
            None if valid.is_empty() => format!("unknown key `{unknown}`"),
            None => {
                let listed: Vec<String> = valid.iter().map(|v| format!("`{v}`")).collect();
                format!("unknown key `{unknown}`; the keys here are {}", listed.join(", "))
            }
        };
        (ErrorKind::UnknownKey, text)
    } else if let Some(rest) = message.strip_prefix("unknown variant ") {
        let words = backticked(rest);
        let unknown = words.first().copied().unwrap_or("");
        let valid = words.get(1..).unwrap_or(&[]);
        let listed: Vec<String> = valid.iter().map(|v| format!("\"{v}\"")).collect();
        let text = match nearest(unknown, valid) {
            Some(near) => format!("unknown value \"{unknown}\"; did you mean \"{near}\"?"),
            None => format!(
                "unknown value \"{unknown}\"; expected one of {}",
                listed.join(", ")
            ),
        };
        (ErrorKind::InvalidValue, text)
    } else if let Some(rest) = message.strip_prefix("missing field ") {
        let words = backticked(rest);
        let missing = words.first().copied().unwrap_or("");
        path = path.key(missing);
        (
            ErrorKind::MissingKey,
            format!("required key `{missing}` is missing"),
        )
    } else if let Some(rest) = message.strip_prefix("invalid type: ") {
        let (found, expected) = rest.split_once(", expected ").unwrap_or((rest, "?"));
        let mut text = format!("wrong type: expected {}, found {}", plain(expected), plain(found));
        // `[material]` instead of `[[material]]` is the classic slip.
        if found == "map" && expected.contains("sequence") {
            text.push_str(&format!("; write each entry as [[{path}]] (an array of tables)"));
        }
        (ErrorKind::WrongType, text)
    } else if let Some(rest) = message.strip_prefix("invalid length ") {
        let (length, expected) = rest.split_once(", expected ").unwrap_or((rest, "?"));
        (
            ErrorKind::WrongType,
            format!("wrong length: expected {expected}, found {length} values"),
        )
    } else if let Some(rest) = message.strip_prefix("invalid value: ") {
        let (found, expected) = rest.split_once(", expected ").unwrap_or((rest, "?"));
        (
            ErrorKind::InvalidValue,
            format!("invalid value: expected {}, found {found}", plain(expected)),
        )
    } else {
        (ErrorKind::InvalidValue, message.to_owned())
    };
    invalid(file, position, &path, kind, text)
}
