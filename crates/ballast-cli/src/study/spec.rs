//! The study file (`docs/studies.md`): its parsing with located errors, the points it spans
//! (a full grid or zipped lists, times the seeds) and each run's resolved scene, made by
//! editing the base scene's text with `toml_edit` (so that comments and layout survive) and
//! validated by the normal scene parser before anything runs.

use super::StudyError;
use crate::scene::{self, Position, SceneError};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use toml::Spanned;
use toml_edit::{DocumentMut, Item, TableLike, Value};

/// How the axes combine into points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Every combination of the axes' values (the default).
    Grid,
    /// The k-th values of every axis together; the lists have equal lengths.
    Zip,
}

/// One value of an axis as written in the study file.
#[derive(Debug, Clone)]
pub struct AxisValue {
    /// The value to put into the scene.
    pub value: Value,
    /// Its text, as in tables and folder names (`20`, `0.0018`, `vertical`, `[1, 2]`).
    pub text: String,
    /// The number, when it is one.
    pub number: Option<f64>,
    /// Where it is in the study file.
    pub position: Position,
}

/// One `[[axis]]`: a scene key and its values.
#[derive(Debug, Clone)]
pub struct Axis {
    /// The key as written (`container.vibration.frequency`, `material.granite.friction`).
    pub key: String,
    /// The key as the scene's errors name it (`material[0].friction`).
    pub scene_key: String,
    /// Short name for folders, legends and plot axes: the shortest tail of the key that tells
    /// the axes apart (`frequency`; `granite.friction` beside `steel.friction`).
    pub label: String,
    /// The values.
    pub values: Vec<AxisValue>,
    /// Where the key is in the study file.
    position: Position,
    steps: Vec<Step>,
}

/// A parsed study file.
#[derive(Debug, Clone)]
pub struct StudySpec {
    /// The study file as given.
    pub file: PathBuf,
    /// Free text.
    pub description: Option<String>,
    /// The base scene (relative to the study file's folder, resolved).
    pub base: PathBuf,
    /// The base scene's text.
    pub base_text: String,
    /// The base scene's `simulation.seed`.
    pub base_seed: u64,
    /// The output directory from the file (`out`, relative to the study file), if any.
    pub out: Option<PathBuf>,
    /// Grid or zip.
    pub mode: Mode,
    /// The axes, in file order.
    pub axes: Vec<Axis>,
    /// The seeds of every point; `None`: the base scene's own seed, unchanged.
    pub seeds: Option<Vec<u64>>,
    /// Scalars of `summary.json` plotted against each axis.
    pub outputs: Vec<String>,
    /// Columns of `timeseries.csv` plotted against time, every run overlaid.
    pub timeseries: Vec<String>,
    /// `--checkpoint-every` for every run, s.
    pub checkpoint_every: Option<f64>,
    /// Most bytes of output all the runs together may be expected to write (`max_study_output`;
    /// `None`: [`super::limits::DEFAULT_MAX_STUDY_OUTPUT`]).
    pub max_study_output: Option<f64>,
}

/// One run of a study: a point (one value per axis) and a seed.
#[derive(Debug, Clone)]
pub struct PlannedRun {
    /// Index of the point (0-based, grid order: the last axis varies fastest).
    pub point: usize,
    /// Index of each axis's value at this point.
    pub value_index: Vec<usize>,
    /// The seed.
    pub seed: u64,
    /// Folder name under `runs/`.
    pub folder: String,
    /// The resolved scene's text, as written to the run's `scene.toml`.
    pub scene_text: String,
    /// The resolved scene, as the run will parse it.
    pub scene: scene::Scene,
}

/// The numeric scalars of `summary.json` (`docs/outputs.md`), the names `outputs` accepts.
pub const SUMMARY_NUMBERS: &[&str] = &[
    "bodies",
    "stones",
    "steps",
    "sim_time",
    "fill_time",
    "wall_time_s",
    "fill_wall_time_s",
    "main_wall_time_s",
    "output_wall_time_s",
    "fill_porosity",
    "fill_kinetic_energy",
    "final_porosity",
    "final_bed_height",
    "max_penetration",
    "newton_iterations_total",
    "force_evaluations_total",
    "max_contacts",
    "lost_bodies",
    "retries",
    "dt",
    "fill_dt",
    "threads",
];

/// The keys a study file has.
const STUDY_KEYS: &[&str] = &[
    "description",
    "base",
    "out",
    "mode",
    "seeds",
    "outputs",
    "timeseries",
    "checkpoint_every",
    "max_study_output",
    "axis",
];

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStudy {
    description: Option<String>,
    base: Spanned<String>,
    out: Option<Spanned<String>>,
    mode: Option<Spanned<String>>,
    seeds: Option<Spanned<toml::Value>>,
    outputs: Option<Vec<Spanned<String>>>,
    timeseries: Option<Vec<Spanned<String>>>,
    checkpoint_every: Option<Spanned<f64>>,
    max_study_output: Option<Spanned<f64>>,
    axis: Spanned<Vec<RawAxis>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAxis {
    key: Spanned<String>,
    values: Spanned<Vec<Spanned<toml::Value>>>,
}

/// One step of an axis key.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Step {
    /// A table key, or the `name` of an entry of an array of tables.
    Key(String),
    /// A 0-based index into an array.
    Index(usize),
}

/// The located one-line error `FILE:LINE:COL: key `KEY`: MESSAGE`.
fn located(file: &Path, position: Option<Position>, key: Option<&str>, message: &str) -> StudyError {
    let mut line = file.display().to_string();
    if let Some(p) = position {
        line.push_str(&format!(":{p}"));
    }
    if let Some(k) = key {
        line.push_str(&format!(": key `{k}`"));
    }
    line.push_str(": ");
    line.push_str(message);
    StudyError::Input(line)
}

impl StudySpec {
    /// Reads and checks the study file at `path` and its base scene (validated with the
    /// `duration` override, as the runs will be).
    pub fn load(path: &Path, duration: Option<f64>) -> Result<Self, StudyError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| StudyError::Input(format!("{}: cannot read the study file: {e}", path.display())))?;
        Self::parse(&text, path, duration)
    }

    /// [`Self::load`] on the text of the study file.
    pub fn parse(text: &str, path: &Path, duration: Option<f64>) -> Result<Self, StudyError> {
        let at = |span: std::ops::Range<usize>| Some(Position::of_offset(text, span.start));
        let raw: RawStudy = toml::from_str(text).map_err(|e| {
            let position = e.span().map(|s| Position::of_offset(text, s.start));
            located(path, position, None, &plain_serde_message(e.message()))
        })?;
        let folder = path.parent().unwrap_or(Path::new(""));
        let base = folder.join(raw.base.get_ref());
        let base_text = std::fs::read_to_string(&base).map_err(|e| {
            located(
                path,
                at(raw.base.span()),
                Some("base"),
                &format!("cannot read the base scene {}: {e}", base.display()),
            )
        })?;
        let base_scene = scene::parse_scene_with_duration(&base_text, &base.display().to_string(), duration)
            .map_err(|e| {
                located(
                    path,
                    at(raw.base.span()),
                    Some("base"),
                    &format!("the base scene is invalid: {e}"),
                )
            })?;
        let mode = match raw.mode.as_ref().map(|m| (m.get_ref().as_str(), m.span())) {
            None | Some(("grid", _)) => Mode::Grid,
            Some(("zip", _)) => Mode::Zip,
            Some((other, span)) => {
                return Err(located(
                    path,
                    at(span),
                    Some("mode"),
                    &format!("unknown value \"{other}\"; expected \"grid\" or \"zip\""),
                ));
            }
        };
        let seeds = match &raw.seeds {
            None => None,
            Some(s) => {
                Some(parse_seeds(s.get_ref()).map_err(|m| located(path, at(s.span()), Some("seeds"), &m))?)
            }
        };
        let outputs = names_of(
            path,
            text,
            raw.outputs,
            "outputs",
            SUMMARY_NUMBERS,
            "final_porosity",
            "a number of summary.json",
        )?;
        let columns = timeseries_columns();
        let column_names: Vec<&str> = columns.iter().map(String::as_str).collect();
        let timeseries = names_of(
            path,
            text,
            raw.timeseries,
            "timeseries",
            &column_names,
            "porosity",
            "a column of timeseries.csv",
        )?;
        if let Some(c) = &raw.checkpoint_every
            && !(c.get_ref().is_finite() && *c.get_ref() > 0.0)
        {
            return Err(located(
                path,
                at(c.span()),
                Some("checkpoint_every"),
                "must be a positive number of seconds",
            ));
        }
        if let Some(m) = &raw.max_study_output
            && !(m.get_ref().is_finite() && *m.get_ref() > 0.0)
        {
            return Err(located(
                path,
                at(m.span()),
                Some("max_study_output"),
                "must be a positive number of bytes",
            ));
        }
        if raw.axis.get_ref().is_empty() {
            return Err(located(
                path,
                at(raw.axis.span()),
                Some("axis"),
                "a study needs at least one [[axis]]",
            ));
        }
        let mut axes: Vec<Axis> = Vec::new();
        let base_doc: DocumentMut = base_text
            .parse()
            .map_err(|e| StudyError::Input(format!("{}: {e}", base.display())))?;
        for (i, raw_axis) in raw.axis.into_inner().into_iter().enumerate() {
            let key_at = at(raw_axis.key.span());
            let name = format!("axis[{i}].key");
            let key = raw_axis.key.into_inner();
            let steps = parse_key(&key).map_err(|m| located(path, key_at, Some(&name), &m))?;
            if axes.iter().any(|a| a.key == key) {
                return Err(located(
                    path,
                    key_at,
                    Some(&name),
                    &format!("`{key}` is already an axis"),
                ));
            }
            if key == "simulation.threads" {
                return Err(located(
                    path,
                    key_at,
                    Some(&name),
                    "the study chooses each run's threads (see --jobs); it cannot be an axis",
                ));
            }
            if key == "simulation.seed" && seeds.is_some() {
                return Err(located(
                    path,
                    key_at,
                    Some(&name),
                    "`simulation.seed` is an axis and `seeds` is given: use one of them",
                ));
            }
            let scene_key =
                canonical_key(&base_doc, &steps).map_err(|m| located(path, key_at, Some(&name), &m))?;
            let values_at = at(raw_axis.values.span());
            let values: Vec<AxisValue> = raw_axis
                .values
                .into_inner()
                .into_iter()
                .map(|v| {
                    let position = Position::of_offset(text, v.span().start);
                    let value = edit_value(v.get_ref());
                    AxisValue {
                        text: value_text(v.get_ref()),
                        number: match v.get_ref() {
                            toml::Value::Integer(n) => Some(*n as f64),
                            toml::Value::Float(x) => Some(*x),
                            _ => None,
                        },
                        value,
                        position,
                    }
                })
                .collect();
            if values.is_empty() {
                return Err(located(
                    path,
                    values_at,
                    Some(&format!("axis[{i}].values")),
                    "no values",
                ));
            }
            axes.push(Axis {
                key,
                scene_key,
                label: String::new(),
                values,
                position: key_at.expect("a key has a position"),
                steps,
            });
        }
        if mode == Mode::Zip {
            let first = axes[0].values.len();
            if let Some((i, a)) = axes.iter().enumerate().find(|(_, a)| a.values.len() != first) {
                return Err(located(
                    path,
                    Some(a.values[0].position),
                    Some(&format!("axis[{i}].values")),
                    &format!(
                        "mode = \"zip\" needs lists of equal length: `{}` has {first} values, `{}` has {}",
                        axes[0].key,
                        a.key,
                        a.values.len()
                    ),
                ));
            }
        }
        let labels = labels_of(&axes.iter().map(|a| a.key.as_str()).collect::<Vec<_>>());
        for (a, label) in axes.iter_mut().zip(labels) {
            a.label = label;
        }
        Ok(StudySpec {
            base_seed: base_scene.simulation.seed,
            file: path.to_path_buf(),
            description: raw.description,
            base,
            base_text,
            out: raw.out.map(|o| folder.join(o.into_inner())),
            mode,
            axes,
            seeds,
            outputs,
            timeseries,
            checkpoint_every: raw.checkpoint_every.map(Spanned::into_inner),
            max_study_output: raw.max_study_output.map(Spanned::into_inner),
        })
    }

    /// The points: for each, the index of each axis's value.
    pub fn points(&self) -> Vec<Vec<usize>> {
        match self.mode {
            Mode::Zip => (0..self.axes[0].values.len())
                .map(|k| vec![k; self.axes.len()])
                .collect(),
            Mode::Grid => {
                let mut points = vec![Vec::new()];
                for axis in &self.axes {
                    points = points
                        .into_iter()
                        .flat_map(|p| {
                            (0..axis.values.len()).map(move |k| {
                                let mut q = p.clone();
                                q.push(k);
                                q
                            })
                        })
                        .collect();
                }
                points
            }
        }
    }

    /// `label = value, ...` of a point, for messages and legends.
    pub fn describe_point(&self, value_index: &[usize]) -> String {
        self.axes
            .iter()
            .zip(value_index)
            .map(|(a, &k)| format!("{} = {}", a.label, a.values[k].text))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Every run of the study with its resolved scene (with `simulation.threads = threads`),
    /// each validated by the scene parser with the `duration` override: the first invalid
    /// one is the error.
    pub fn plan(&self, threads: usize, duration: Option<f64>) -> Result<Vec<PlannedRun>, StudyError> {
        let base_doc: DocumentMut = self
            .base_text
            .parse()
            .map_err(|e| StudyError::Input(format!("{}: {e}", self.base.display())))?;
        let base_seed = self.base_seed;
        let mut runs: Vec<PlannedRun> = Vec::new();
        for (point, value_index) in self.points().into_iter().enumerate() {
            let seeds = self.seeds.clone().unwrap_or_else(|| vec![base_seed]);
            for seed in seeds {
                let mut doc = base_doc.clone();
                for (axis, &k) in self.axes.iter().zip(&value_index) {
                    set_value(doc.as_table_mut(), &axis.steps, axis.values[k].value.clone())
                        .map_err(|m| located(&self.file, Some(axis.position), Some(&axis.key), &m))?;
                }
                let simulation = [Step::Key("simulation".into())];
                if self.seeds.is_some() {
                    let path = [simulation[0].clone(), Step::Key("seed".into())];
                    set_value(doc.as_table_mut(), &path, Value::from(seed as i64))
                        .map_err(|m| StudyError::Input(format!("{}: {m}", self.base.display())))?;
                }
                let path = [simulation[0].clone(), Step::Key("threads".into())];
                set_value(doc.as_table_mut(), &path, Value::from(threads as i64))
                    .map_err(|m| StudyError::Input(format!("{}: {m}", self.base.display())))?;
                let scene_text = doc.to_string();
                let name = format!("{} (as resolved)", self.base.display());
                let scene = scene::parse_scene_with_duration(&scene_text, &name, duration)
                    .map_err(|e| self.point_error(&value_index, seed, e))?;
                runs.push(PlannedRun {
                    point,
                    folder: self.folder_name(&value_index, seed),
                    value_index: value_index.clone(),
                    seed,
                    scene_text,
                    scene,
                });
            }
        }
        // Distinct folders even when two values sanitise to the same name.
        let mut seen = std::collections::HashSet::new();
        for run in &mut runs {
            if !seen.insert(run.folder.clone()) {
                let exact = format!("{}|{}", self.describe_point(&run.value_index), run.seed);
                run.folder = format!("{}-{:08x}", run.folder, fnv1a(exact.as_bytes()) as u32);
                seen.insert(run.folder.clone());
            }
        }
        Ok(runs)
    }

    /// The error of a point whose resolved scene is invalid: at the axis value the scene's
    /// error names when it names one, otherwise naming the point.
    fn point_error(&self, value_index: &[usize], seed: u64, e: SceneError) -> StudyError {
        let point = self.describe_point(value_index);
        let seed_text = if self.seeds.is_some() {
            format!(", seed {seed}")
        } else {
            String::new()
        };
        let (Some(key), SceneError::Invalid { message, kind, .. }) = (e.key(), &e) else {
            return StudyError::Input(format!(
                "{}: point {point}{seed_text}: the resolved scene is invalid: {e}",
                self.file.display()
            ));
        };
        let within = |outer: &str, inner: &str| {
            inner == outer
                || inner
                    .strip_prefix(outer)
                    .is_some_and(|rest| rest.starts_with('.') || rest.starts_with('['))
        };
        for (axis, &k) in self.axes.iter().zip(value_index) {
            // An unknown key made by the axis (`container.vibraton.frequency` creates the
            // table `vibraton`) or an error in the axis's value.
            let unknown_made_by_axis = *kind == scene::ErrorKind::UnknownKey && within(key, &axis.scene_key);
            if unknown_made_by_axis {
                return located(
                    &self.file,
                    Some(axis.position),
                    Some(&axis.key),
                    &format!("not a scene key: {message}"),
                );
            }
            if within(&axis.scene_key, key) {
                let value = &axis.values[k];
                return located(
                    &self.file,
                    Some(value.position),
                    Some(&axis.key),
                    &format!(
                        "value {}: {message} (point {point}{seed_text})",
                        value.value.to_string().trim()
                    ),
                );
            }
        }
        StudyError::Input(format!(
            "{}: point {point}{seed_text}: the resolved scene is invalid: {e}",
            self.file.display()
        ))
    }

    /// The run folder's name: `label-value` for each axis, then `seed-N`, sanitised to one
    /// path component (letters, digits, `.`, `+`, `-`; anything else becomes `_`).
    fn folder_name(&self, value_index: &[usize], seed: u64) -> String {
        let mut parts: Vec<String> = self
            .axes
            .iter()
            .zip(value_index)
            .map(|(a, &k)| format!("{}-{}", a.label, a.values[k].text))
            .collect();
        parts.push(format!("seed-{seed}"));
        sanitise_component(&parts.join("_"))
    }
}

/// `text` as one safe path component: no separator, no `..`, no leading dot, at most 120
/// bytes (a longer name is cut and ends with a hash of the whole).
pub fn sanitise_component(text: &str) -> String {
    let mut name: String = text
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '+' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect();
    while name.contains("..") {
        name = name.replace("..", "_.");
    }
    if name.starts_with('.') || name.is_empty() {
        name.insert(0, '_');
    }
    const MAX: usize = 120;
    if name.len() > MAX {
        name.truncate(MAX - 9);
        name.push_str(&format!("-{:08x}", fnv1a(text.as_bytes()) as u32));
    }
    name
}

/// FNV-1a, a stable hash for names (not for security).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The columns of `timeseries.csv`, from its row type.
fn timeseries_columns() -> Vec<String> {
    let mut writer = csv::Writer::from_writer(Vec::new());
    if writer.serialize(crate::run::Sample::default()).is_err() {
        return Vec::new();
    }
    let bytes = writer.into_inner().unwrap_or_default();
    let text = String::from_utf8_lossy(&bytes);
    text.lines()
        .next()
        .unwrap_or("")
        .split(',')
        .map(str::to_owned)
        .collect()
}

/// A list of names checked against `known` (`outputs`, `timeseries`), by default `[default]`.
fn names_of(
    path: &Path,
    text: &str,
    names: Option<Vec<Spanned<String>>>,
    key: &str,
    known: &[&str],
    default: &str,
    what: &str,
) -> Result<Vec<String>, StudyError> {
    let Some(names) = names else {
        return Ok(vec![default.to_owned()]);
    };
    names
        .into_iter()
        .enumerate()
        .map(|(i, n)| {
            if known.contains(&n.get_ref().as_str()) {
                return Ok(n.into_inner());
            }
            let hint = match scene::nearest(n.get_ref(), known) {
                Some(near) => format!("; did you mean `{near}`?"),
                None => format!("; the names are {}", known.join(", ")),
            };
            Err(located(
                path,
                Some(Position::of_offset(text, n.span().start)),
                Some(&format!("{key}[{i}]")),
                &format!("`{}` is not {what}{hint}", n.get_ref()),
            ))
        })
        .collect()
}

/// `seeds = N` (the seeds 1 to N) or a list of distinct seeds.
fn parse_seeds(value: &toml::Value) -> Result<Vec<u64>, String> {
    match value {
        toml::Value::Integer(n) if *n >= 1 => Ok((1..=*n as u64).collect()),
        toml::Value::Integer(n) => Err(format!("must be at least 1, got {n}")),
        toml::Value::Array(items) if !items.is_empty() => {
            let mut seeds = Vec::new();
            for item in items {
                match item {
                    toml::Value::Integer(n) if *n >= 0 => {
                        if seeds.contains(&(*n as u64)) {
                            return Err(format!("seed {n} is listed twice"));
                        }
                        seeds.push(*n as u64);
                    }
                    other => return Err(format!("seeds are integers >= 0, found {}", value_text(other))),
                }
            }
            Ok(seeds)
        }
        _ => Err("expected a number of seeds (an integer >= 1) or a non-empty list of seeds".into()),
    }
}

/// Serde's message for the study file, in its words (keys, with the nearest one suggested).
fn plain_serde_message(message: &str) -> String {
    if let Some(rest) = message.strip_prefix("unknown field ") {
        let unknown = rest.split('`').nth(1).unwrap_or("");
        return match scene::nearest(unknown, STUDY_KEYS) {
            Some(near) => format!("unknown key `{unknown}`; did you mean `{near}`?"),
            None => format!("unknown key `{unknown}`; the keys are {}", STUDY_KEYS.join(", ")),
        };
    }
    if let Some(rest) = message.strip_prefix("missing field ") {
        return format!("required key {} is missing", rest.trim());
    }
    message.trim().replace('\n', "; ")
}

/// Parses `a.b[2].c` into steps.
fn parse_key(key: &str) -> Result<Vec<Step>, String> {
    let mut steps = Vec::new();
    for part in key.split('.') {
        let (name, mut rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        if name.is_empty() && steps.is_empty() || part.is_empty() {
            return Err(format!(
                "`{key}` is not a key path (keys joined by `.`, entries as `[i]`)"
            ));
        }
        if !name.is_empty() {
            steps.push(Step::Key(name.to_owned()));
        }
        while let Some(inner) = rest.strip_prefix('[') {
            let (index, after) = inner
                .split_once(']')
                .ok_or_else(|| format!("`{key}`: `[` without `]`"))?;
            let index: usize = index
                .parse()
                .map_err(|_| format!("`{key}`: `[{index}]` is not an index (0, 1, ...)"))?;
            steps.push(Step::Index(index));
            rest = after;
        }
        if !rest.is_empty() {
            return Err(format!(
                "`{key}` is not a key path (keys joined by `.`, entries as `[i]`)"
            ));
        }
    }
    Ok(steps)
}

/// The key in the scene's own notation (`material[0].friction` for `material.granite.friction`),
/// resolving names of `[[material]]` entries in the base scene.
fn canonical_key(doc: &DocumentMut, steps: &[Step]) -> Result<String, String> {
    let mut out = String::new();
    let mut current: Option<&Item> = Some(doc.as_item());
    for step in steps {
        match step {
            Step::Index(i) => {
                out.push_str(&format!("[{i}]"));
                current = current.and_then(|c| c.get(*i));
            }
            Step::Key(k) => {
                let array_of_tables = current.and_then(Item::as_array_of_tables);
                if let Some(array) = array_of_tables {
                    let index = array
                        .iter()
                        .position(|t| t.get("name").and_then(Item::as_str) == Some(k))
                        .ok_or_else(|| {
                            no_entry_named(&out, k, array.iter().filter_map(|t| t.get("name")?.as_str()))
                        })?;
                    out.push_str(&format!("[{index}]"));
                    current = current.and_then(|c| c.get(index));
                } else if let Some(array) = current.and_then(Item::as_array) {
                    let index = array
                        .iter()
                        .position(|v| v.as_inline_table().and_then(|t| t.get("name")?.as_str()) == Some(k))
                        .ok_or_else(|| {
                            no_entry_named(
                                &out,
                                k,
                                array
                                    .iter()
                                    .filter_map(|v| v.as_inline_table()?.get("name")?.as_str()),
                            )
                        })?;
                    out.push_str(&format!("[{index}]"));
                    current = current.and_then(|c| c.get(index));
                } else {
                    if !out.is_empty() {
                        out.push('.');
                    }
                    out.push_str(k);
                    current = current.and_then(|c| c.get(k.as_str()));
                }
            }
        }
    }
    Ok(out)
}

fn no_entry_named<'a>(path: &str, name: &str, names: impl Iterator<Item = &'a str>) -> String {
    let names: Vec<&str> = names.collect();
    let near = scene::nearest(name, &names).map_or(String::new(), |n| format!("; did you mean `{n}`?"));
    if names.is_empty() {
        format!(
            "the base scene's `{path}` entries have no `name`: address them as `{path}[0]`, `{path}[1]`, ..."
        )
    } else {
        format!(
            "the base scene has no `{path}` named `{name}` (it has {}){near}",
            names
                .iter()
                .map(|n| format!("`{n}`"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    }
}

/// Puts `value` at `steps` into `table`, creating missing tables on the way (the scene
/// parser then decides whether the key exists). A replaced value keeps its comments.
fn set_value(table: &mut dyn TableLike, steps: &[Step], value: Value) -> Result<(), String> {
    let inline = false;
    set_in(table, inline, steps, value, &mut String::new())
}

fn set_in(
    table: &mut dyn TableLike,
    inline: bool,
    steps: &[Step],
    value: Value,
    path: &mut String,
) -> Result<(), String> {
    let (Step::Key(key), rest) = steps.split_first().ok_or("empty key")? else {
        return Err(format!("`{path}` is a table, not an array: no `[i]` here"));
    };
    if !path.is_empty() {
        path.push('.');
    }
    path.push_str(key);
    if rest.is_empty() {
        match table.get_mut(key) {
            Some(Item::Value(old)) => {
                let decor = old.decor().clone();
                *old = value;
                *old.decor_mut() = decor;
            }
            _ => {
                table.insert(key, Item::Value(value));
            }
        }
        return Ok(());
    }
    if table.get(key).is_none() {
        if let Some(Step::Index(i)) = rest.first() {
            return Err(format!(
                "the base scene has no `{path}` entries: no `{path}[{i}]`"
            ));
        }
        let child = if inline {
            Item::Value(Value::InlineTable(toml_edit::InlineTable::new()))
        } else {
            Item::Table(toml_edit::Table::new())
        };
        table.insert(key, child);
    }
    let item = table.get_mut(key).expect("present");
    match item {
        Item::Table(t) => set_in(t, false, rest, value, path),
        Item::Value(Value::InlineTable(t)) => set_in(t, true, rest, value, path),
        Item::ArrayOfTables(array) => {
            let (entry, after) = entry_of(rest, path, array.len(), |i| {
                array
                    .get(i)
                    .and_then(|t| t.get("name"))
                    .and_then(Item::as_str)
                    .map(str::to_owned)
            })?;
            let t = array.get_mut(entry).expect("in range");
            set_in(t, false, after, value, path)
        }
        Item::Value(Value::Array(array)) => {
            let (entry, after) = entry_of(rest, path, array.len(), |i| {
                array
                    .get(i)
                    .and_then(Value::as_inline_table)
                    .and_then(|t| t.get("name"))
                    .and_then(Value::as_str)
                    .map(str::to_owned)
            })?;
            let element = array.get_mut(entry).expect("in range");
            if after.is_empty() {
                let decor = element.decor().clone();
                *element = value;
                *element.decor_mut() = decor;
                return Ok(());
            }
            match element {
                Value::InlineTable(t) => set_in(t, true, after, value, path),
                _ => Err(format!("`{path}[{entry}]` is a value, not a table")),
            }
        }
        _ => Err(format!("`{path}` is a value in the base scene, not a table")),
    }
}

/// The entry of an array that `steps` starts with (`[i]`, or a name), and the steps after it.
fn entry_of<'s>(
    steps: &'s [Step],
    path: &mut String,
    len: usize,
    name_of: impl Fn(usize) -> Option<String>,
) -> Result<(usize, &'s [Step]), String> {
    let (first, after) = steps.split_first().expect("not the last step");
    let entry = match first {
        Step::Index(i) if *i < len => *i,
        Step::Index(i) => return Err(format!("`{path}` has {len} entries in the base scene: no [{i}]")),
        Step::Key(name) => (0..len)
            .find(|&i| name_of(i).as_deref() == Some(name))
            .ok_or_else(|| format!("the base scene has no `{path}` named `{name}`"))?,
    };
    path.push_str(&format!("[{entry}]"));
    Ok((entry, after))
}

/// A value of the study file as a `toml_edit` value.
fn edit_value(value: &toml::Value) -> Value {
    match value {
        toml::Value::String(s) => Value::from(s.as_str()),
        toml::Value::Integer(n) => Value::from(*n),
        toml::Value::Float(x) => Value::from(*x),
        toml::Value::Boolean(b) => Value::from(*b),
        toml::Value::Datetime(d) => d
            .to_string()
            .parse::<toml_edit::Datetime>()
            .map_or_else(|_| Value::from(d.to_string()), Value::from),
        toml::Value::Array(items) => Value::Array(items.iter().map(edit_value).collect()),
        toml::Value::Table(table) => {
            let mut inline = toml_edit::InlineTable::new();
            for (k, v) in table {
                inline.insert(k, edit_value(v));
            }
            Value::InlineTable(inline)
        }
    }
}

/// A value's text in tables and names: numbers and words as written, arrays and tables in
/// TOML.
fn value_text(value: &toml::Value) -> String {
    match value {
        toml::Value::String(s) => s.clone(),
        toml::Value::Integer(n) => n.to_string(),
        toml::Value::Float(x) => format!("{x}"),
        other => edit_value(other).to_string().trim().to_owned(),
    }
}

/// For each key, the shortest tail of its dotted steps that no other key shares.
fn labels_of(keys: &[&str]) -> Vec<String> {
    let parts: Vec<Vec<&str>> = keys.iter().map(|k| k.split('.').collect()).collect();
    let tail = |p: &[&str], n: usize| p[p.len().saturating_sub(n)..].join(".");
    parts
        .iter()
        .map(|p| {
            (1..=p.len())
                .map(|n| tail(p, n))
                .enumerate()
                .find(|(n, t)| parts.iter().filter(|q| tail(q, n + 1) == *t).count() == 1)
                .map_or_else(|| p.join("."), |(_, t)| t)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_parse_and_labels_tell_axes_apart() {
        assert_eq!(
            parse_key("material[1].friction").unwrap(),
            vec![
                Step::Key("material".into()),
                Step::Index(1),
                Step::Key("friction".into())
            ]
        );
        assert!(parse_key("a..b").is_err());
        assert!(parse_key("a[x]").is_err());
        assert_eq!(
            labels_of(&[
                "material.granite.friction",
                "material.steel.friction",
                "fill.count"
            ]),
            vec!["granite.friction", "steel.friction", "count"]
        );
    }

    #[test]
    fn names_stay_one_component() {
        for evil in ["../../etc", "a/b", "..", ".hidden", "x\\y", ""] {
            let name = sanitise_component(evil);
            assert!(
                !name.contains('/') && !name.contains("..") && !name.starts_with('.'),
                "{name}"
            );
            assert!(!name.is_empty());
        }
        assert_eq!(sanitise_component(&"a".repeat(300)).len(), 120);
    }

    #[test]
    fn values_go_where_the_key_says_and_comments_stay() {
        let text = "[[material]]\nname = \"rock\"\nfriction = 0.6 # mu\n[container]\nwidth = 1.0\n";
        let mut doc: DocumentMut = text.parse().unwrap();
        let steps = parse_key("material.rock.friction").unwrap();
        assert_eq!(canonical_key(&doc, &steps).unwrap(), "material[0].friction");
        set_value(doc.as_table_mut(), &steps, Value::from(0.8)).unwrap();
        set_value(
            doc.as_table_mut(),
            &parse_key("container.vibration.frequency").unwrap(),
            Value::from(20),
        )
        .unwrap();
        let out = doc.to_string();
        assert!(out.contains("friction = 0.8 # mu"), "{out}");
        assert!(out.contains("[container.vibration]\nfrequency = 20"), "{out}");
        assert!(
            set_value(
                doc.as_table_mut(),
                &parse_key("material.basalt.friction").unwrap(),
                Value::from(1)
            )
            .is_err()
        );
    }
}
