//! Gathering a study's results: `study.csv` (one row per run), `study_summary.csv` (mean and
//! sample standard deviation over the seeds of each point) and the plots in `plots/`, from
//! the manifest and the run folders alone (`ballast study collect DIR` does only this).

use super::{Manifest, ManifestRun, RUNS_FOLDER, RunState, RunStatus, StudyError, io_error};
use crate::atomic::write_atomic;
use crate::chart::{self, ChartSpec, Series, SeriesStyle};
use serde::Deserialize;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// File name of the per-run table.
pub const STUDY_CSV: &str = "study.csv";
/// File name of the per-point table.
pub const SUMMARY_CSV: &str = "study_summary.csv";
/// Folder of the plots.
pub const PLOTS_FOLDER: &str = "plots";

/// What [`collect`] wrote.
#[derive(Debug, Clone, Default)]
pub struct Gathered {
    /// Runs in the study.
    pub runs: usize,
    /// Runs completed.
    pub completed: usize,
    /// Runs failed.
    pub failed: usize,
    /// Runs neither completed nor failed (pending, running, interrupted).
    pub unfinished: usize,
    /// The plots written.
    pub plots: Vec<PathBuf>,
}

/// A JSON object with its keys in file order (serde_json's map sorts them).
struct Ordered(Vec<(String, Value)>);

impl<'de> Deserialize<'de> for Ordered {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = Ordered;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a JSON object")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Ordered, A::Error> {
                let mut entries = Vec::new();
                while let Some(entry) = map.next_entry::<String, Value>()? {
                    entries.push(entry);
                }
                Ok(Ordered(entries))
            }
        }
        deserializer.deserialize_map(Visit)
    }
}

/// One run's gathered facts.
struct Gathering<'a> {
    run: &'a ManifestRun,
    folder: PathBuf,
    state: RunState,
    message: String,
    wall_time_s: Option<f64>,
    /// The scalars of summary.json, in file order (none without a summary).
    scalars: Vec<(String, Value)>,
}

impl Gathering<'_> {
    fn scalar(&self, name: &str) -> Option<&Value> {
        self.scalars.iter().find(|(k, _)| k == name).map(|(_, v)| v)
    }

    fn number(&self, name: &str) -> Option<f64> {
        self.scalar(name).and_then(Value::as_f64)
    }
}

/// Summary keys that `study.csv` has in its own columns.
const OWN_COLUMNS: &[&str] = &["seed", "status"];

/// Gathers the study in `dir`: its tables and plots, written atomically.
pub fn collect(dir: &Path) -> Result<Gathered, StudyError> {
    let manifest = Manifest::read(dir)?;
    let gathered: Vec<Gathering> = manifest.runs.iter().map(|run| gather_run(dir, run)).collect();
    // Columns of summary.json's scalars, in the order of the first run that has each.
    let mut scalar_names: Vec<String> = Vec::new();
    for g in &gathered {
        for (k, _) in &g.scalars {
            if !OWN_COLUMNS.contains(&k.as_str()) && !scalar_names.contains(k) {
                scalar_names.push(k.clone());
            }
        }
    }
    write_study_csv(dir, &manifest, &gathered, &scalar_names)?;
    let numeric: Vec<String> = scalar_names
        .iter()
        .filter(|name| {
            gathered
                .iter()
                .any(|g| g.scalar(name).is_some_and(Value::is_number))
        })
        .cloned()
        .collect();
    write_summary_csv(dir, &manifest, &gathered, &numeric)?;
    let plots = write_plots(dir, &manifest, &gathered)?;
    let count = |s: RunState| gathered.iter().filter(|g| g.state == s).count();
    Ok(Gathered {
        runs: gathered.len(),
        completed: count(RunState::Completed),
        failed: count(RunState::Failed),
        unfinished: gathered.len() - count(RunState::Completed) - count(RunState::Failed),
        plots,
    })
}

/// How many runs of the study in `dir` are in each state (`ballast study status DIR`), in the
/// order of [`RunState`]'s words: pending, running, completed, failed, interrupted. Writes
/// nothing. A run whose `status.json` says `running` may also have been stopped with its study.
pub fn status(dir: &Path) -> Result<Vec<(RunState, usize)>, StudyError> {
    let manifest = Manifest::read(dir)?;
    let states: Vec<RunState> = manifest
        .runs
        .iter()
        .map(|run| gather_run(dir, run).state)
        .collect();
    Ok([
        RunState::Pending,
        RunState::Running,
        RunState::Completed,
        RunState::Failed,
        RunState::Interrupted,
    ]
    .into_iter()
    .map(|s| (s, states.iter().filter(|t| **t == s).count()))
    .collect())
}

/// The state, wall time and summary of one run.
fn gather_run<'a>(dir: &Path, run: &'a ManifestRun) -> Gathering<'a> {
    let folder = dir.join(RUNS_FOLDER).join(&run.folder);
    let status = RunStatus::read(&folder);
    let scalars: Vec<(String, Value)> = std::fs::read(folder.join("summary.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<Ordered>(&b).ok())
        .map(|o| {
            o.0.into_iter()
                .filter(|(_, v)| !v.is_array() && !v.is_object())
                .collect()
        })
        .unwrap_or_default();
    let summary_status = scalars
        .iter()
        .find(|(k, _)| k == "status")
        .and_then(|(_, v)| v.as_str())
        .map(str::to_owned);
    let state = match (&summary_status, &status) {
        (Some(s), _) if s == "completed" => RunState::Completed,
        (Some(_), _) => RunState::Failed,
        (None, Some(s)) => s.state,
        (None, None) => RunState::Pending,
    };
    let message = match &summary_status {
        Some(s) if s != "completed" => s.clone(),
        _ => status
            .as_ref()
            .and_then(|s| s.message.clone())
            .unwrap_or_default(),
    };
    Gathering {
        run,
        folder,
        state,
        message,
        wall_time_s: status.map(|s| s.wall_time_s),
        scalars,
    }
}

/// A JSON scalar as a table cell: numbers in their shortest round-trip form, strings as they
/// are, `null` empty.
fn cell(value: Option<&Value>) -> String {
    match value {
        None | Some(Value::Null) => String::new(),
        Some(Value::String(s)) => s.clone(),
        Some(v) => v.to_string(),
    }
}

fn write_csv(path: &Path, rows: &[Vec<String>]) -> Result<(), StudyError> {
    let mut writer = csv::Writer::from_writer(Vec::new());
    for row in rows {
        writer.write_record(row).map_err(|e| io_error(path, e))?;
    }
    let bytes = writer.into_inner().map_err(|e| io_error(path, e))?;
    write_atomic(path, &bytes).map_err(|e| io_error(path, e))
}

/// `study.csv`: run, the axes' values, seed, status, message, the study's wall time of the
/// run, and every scalar of its summary.json.
fn write_study_csv(
    dir: &Path,
    manifest: &Manifest,
    gathered: &[Gathering],
    scalar_names: &[String],
) -> Result<(), StudyError> {
    let mut header: Vec<String> = vec!["run".into()];
    header.extend(manifest.axes.iter().map(|a| a.key.clone()));
    header.extend(["seed", "status", "message", "run_wall_time_s"].map(String::from));
    header.extend(scalar_names.iter().cloned());
    let mut rows = vec![header];
    for g in gathered {
        let mut row = vec![g.run.folder.clone()];
        row.extend(
            manifest
                .axes
                .iter()
                .zip(&g.run.values)
                .map(|(a, &k)| a.values[k].clone()),
        );
        row.push(g.run.seed.to_string());
        row.push(g.state.word().to_owned());
        row.push(g.message.clone());
        row.push(g.wall_time_s.map_or(String::new(), |w| format!("{w:.3}")));
        row.extend(scalar_names.iter().map(|name| cell(g.scalar(name))));
        rows.push(row);
    }
    write_csv(&dir.join(STUDY_CSV), &rows)
}

/// Mean and sample standard deviation (`n - 1`; `None` below two values).
pub fn mean_and_spread(values: &[f64]) -> (Option<f64>, Option<f64>) {
    let n = values.len();
    if n == 0 {
        return (None, None);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (Some(mean), None);
    }
    let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    (Some(mean), Some(variance.sqrt()))
}

/// The completed runs of each point, in point order.
fn by_point<'g, 'a>(
    manifest: &Manifest,
    gathered: &'g [Gathering<'a>],
) -> Vec<(&'a ManifestRun, Vec<&'g Gathering<'a>>)> {
    let mut points: Vec<(&ManifestRun, Vec<&Gathering>)> = Vec::new();
    for g in gathered {
        match points.iter_mut().find(|(first, _)| first.point == g.run.point) {
            Some((_, members)) => members.push(g),
            None => points.push((g.run, vec![g])),
        }
    }
    let _ = manifest;
    points
}

/// `study_summary.csv`: per point, the axes' values, the runs, the completed ones (`n`), and
/// for each numeric scalar its mean and sample standard deviation over those.
fn write_summary_csv(
    dir: &Path,
    manifest: &Manifest,
    gathered: &[Gathering],
    numeric: &[String],
) -> Result<(), StudyError> {
    let mut header: Vec<String> = vec!["point".into()];
    header.extend(manifest.axes.iter().map(|a| a.key.clone()));
    header.extend(["runs", "n"].map(String::from));
    for name in numeric {
        header.push(format!("{name}_mean"));
        header.push(format!("{name}_std"));
    }
    let mut rows = vec![header];
    for (first, members) in by_point(manifest, gathered) {
        let completed: Vec<&&Gathering> = members
            .iter()
            .filter(|g| g.state == RunState::Completed)
            .collect();
        let mut row = vec![first.point.to_string()];
        row.extend(
            manifest
                .axes
                .iter()
                .zip(&first.values)
                .map(|(a, &k)| a.values[k].clone()),
        );
        row.push(members.len().to_string());
        row.push(completed.len().to_string());
        for name in numeric {
            let values: Vec<f64> = completed.iter().filter_map(|g| g.number(name)).collect();
            let (mean, spread) = mean_and_spread(&values);
            row.push(mean.map_or(String::new(), |m| m.to_string()));
            row.push(spread.map_or(String::new(), |s| s.to_string()));
        }
        rows.push(row);
    }
    write_csv(&dir.join(SUMMARY_CSV), &rows)
}

/// A column of a run's `timeseries.csv` against `t`, main phase only (`t >= 0`).
fn timeseries_of(folder: &Path, column: &str) -> Vec<(f64, f64)> {
    let Ok(mut reader) = csv::Reader::from_path(folder.join("timeseries.csv")) else {
        return Vec::new();
    };
    let Ok(headers) = reader.headers().cloned() else {
        return Vec::new();
    };
    let (Some(t), Some(c)) = (
        headers.iter().position(|h| h == "t"),
        headers.iter().position(|h| h == column),
    ) else {
        return Vec::new();
    };
    reader
        .records()
        .filter_map(Result::ok)
        .filter_map(|r| Some((r.get(t)?.parse::<f64>().ok()?, r.get(c)?.parse::<f64>().ok()?)))
        .filter(|(t, v)| *t >= 0.0 && v.is_finite())
        .collect()
}

/// The plots: each output against each numeric axis (mean over the seeds, bars of one sample
/// standard deviation; in a grid, one line per combination of the other axes), and each time
/// series column of every run overlaid (one colour per point).
fn write_plots(dir: &Path, manifest: &Manifest, gathered: &[Gathering]) -> Result<Vec<PathBuf>, StudyError> {
    let plots_dir = dir.join(PLOTS_FOLDER);
    std::fs::create_dir_all(&plots_dir).map_err(|e| io_error(&plots_dir, e))?;
    let mut written = Vec::new();
    let points = by_point(manifest, gathered);
    for output in &manifest.outputs {
        for (a, axis) in manifest.axes.iter().enumerate() {
            if axis.numbers.iter().any(Option::is_none) {
                continue;
            }
            // Lines: the points sharing the values of every other axis (a grid), or all (zip).
            let mut lines: Vec<(String, Vec<MeanPoint>)> = Vec::new();
            for (first, members) in &points {
                let others: Vec<String> = match manifest.mode {
                    super::spec::Mode::Zip => Vec::new(),
                    super::spec::Mode::Grid => manifest
                        .axes
                        .iter()
                        .zip(&first.values)
                        .enumerate()
                        .filter(|(b, _)| *b != a)
                        .map(|(_, (other, &k))| format!("{} = {}", other.label, other.values[k]))
                        .collect(),
                };
                let name = others.join(", ");
                let values: Vec<f64> = members
                    .iter()
                    .filter(|g| g.state == RunState::Completed)
                    .filter_map(|g| g.number(output))
                    .collect();
                let (mean, spread) = mean_and_spread(&values);
                let x = axis.numbers[first.values[a]].expect("numeric axis");
                match lines.iter_mut().find(|(n, _)| *n == name) {
                    Some((_, l)) => l.push((x, mean, spread)),
                    None => lines.push((name, vec![(x, mean, spread)])),
                }
            }
            let co_varying: Vec<&str> = manifest
                .axes
                .iter()
                .enumerate()
                .filter(|(b, _)| manifest.mode == super::spec::Mode::Zip && *b != a)
                .map(|(_, o)| o.label.as_str())
                .collect();
            let title = if co_varying.is_empty() {
                format!(
                    "{output} against {} (mean and sample s.d. over seeds)",
                    axis.label
                )
            } else {
                format!(
                    "{output} against {} ({} with it; mean, s.d. over seeds)",
                    axis.label,
                    co_varying.join(", ")
                )
            };
            let mut spec = ChartSpec::new(title, axis.key.clone(), output.clone());
            let xs: Vec<f64> = axis.numbers.iter().flatten().copied().collect();
            let (lo, hi) = xs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
                (l.min(x), h.max(x))
            });
            let cap = 0.012 * (hi - lo).max(lo.abs().max(1e-12));
            for (k, (name, line)) in lines.iter().enumerate() {
                let color = chart::PALETTE[k % chart::PALETTE.len()];
                let mut sorted = line.clone();
                sorted.sort_by(|p, q| p.0.total_cmp(&q.0));
                spec.series.push(Series {
                    name: if name.is_empty() {
                        output.clone()
                    } else {
                        name.clone()
                    },
                    points: sorted.iter().filter_map(|(x, m, _)| Some((*x, (*m)?))).collect(),
                    style: SeriesStyle::LineAndMarkers,
                    color: Some(color),
                });
                for (x, m, s) in &sorted {
                    let (Some(m), Some(s)) = (m, s) else { continue };
                    for segment in [
                        vec![(*x, m - s), (*x, m + s)],
                        vec![(x - cap, m - s), (x + cap, m - s)],
                        vec![(x - cap, m + s), (x + cap, m + s)],
                    ] {
                        spec.series.push(Series {
                            name: String::new(),
                            points: segment,
                            style: SeriesStyle::Line,
                            color: Some(color),
                        });
                    }
                }
            }
            let path = plots_dir.join(format!(
                "{}_vs_{}.png",
                output,
                super::spec::sanitise_component(&axis.label)
            ));
            write_chart(&path, &spec, &mut written)?;
        }
    }
    for column in &manifest.timeseries {
        let mut spec = ChartSpec::new(
            format!("{column} against time, every run (main phase; one colour per point)"),
            "time (s)",
            column.clone(),
        );
        for (k, (_, members)) in points.iter().enumerate() {
            let color = chart::PALETTE[k % chart::PALETTE.len()];
            for (i, g) in members.iter().enumerate() {
                let name = if i == 0 {
                    manifest.describe(g.run)
                } else {
                    String::new()
                };
                spec.series.push(Series {
                    name,
                    points: timeseries_of(&g.folder, column),
                    style: SeriesStyle::Line,
                    color: Some(color),
                });
            }
        }
        spec.legend_at = chart::LegendCorner::UpperRight;
        let path = plots_dir.join(format!("timeseries_{column}.png"));
        write_chart(&path, &spec, &mut written)?;
    }
    Ok(written)
}

/// One point of a plot against an axis: the axis value, and the mean and sample standard
/// deviation over the seeds (`None` without enough completed runs).
type MeanPoint = (f64, Option<f64>, Option<f64>);

/// Writes one chart; a chart with nothing to draw yet (no run finished) is left out.
fn write_chart(path: &Path, spec: &ChartSpec, written: &mut Vec<PathBuf>) -> Result<(), StudyError> {
    match chart::line_chart(path, spec) {
        Ok(()) => {
            written.push(path.to_path_buf());
            Ok(())
        }
        Err(chart::ChartError::NoData) => Ok(()),
        Err(e) => Err(io_error(path, e)),
    }
}
