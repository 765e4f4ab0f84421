//! `timeseries.png`: the history of a run from `timeseries.csv` (issue 14, point 13): porosity,
//! kinetic energy (log scale), bed height, coordination and sliding share, and the sleepers'
//! settlement when there are sleepers, against time, with the fill (t < 0) and every vibration
//! (from its `start` to its `stop`) shaded. Written at the end of a run and by `ballast render`.

use crate::chart::{self, Band, Panel, PanelsSpec};
use crate::run::{RunError, Sample, output_error};
use crate::settings::RunSettings;
use std::path::Path;

/// File name of the plot in an output directory.
pub const TIMESERIES_PLOT: &str = "timeseries.png";

/// Colour of the fill's band.
const FILL_RGB: [u8; 3] = [120, 120, 120];
/// Colour of a vibration's band.
const VIBRATION_RGB: [u8; 3] = [255, 127, 14];

/// Reads `timeseries.csv` of `dir`.
pub fn read_samples(dir: &Path) -> Result<Vec<Sample>, RunError> {
    let path = dir.join("timeseries.csv");
    let mut reader = csv::Reader::from_path(&path).map_err(|e| output_error(&path, e))?;
    reader
        .deserialize()
        .enumerate()
        .map(|(k, row)| row.map_err(|e| output_error(&path, format!("row {}: {e}", k + 1))))
        .collect()
}

/// The panels and phase bands of `samples`; `settings` gives the vibrations.
pub fn timeseries_spec(samples: &[Sample], settings: Option<&RunSettings>) -> PanelsSpec {
    let series = |f: &dyn Fn(&Sample) -> Option<f64>| -> Vec<(f64, f64)> {
        samples.iter().filter_map(|s| f(s).map(|v| (s.t, v))).collect()
    };
    let mut panels = vec![
        Panel {
            y_label: "porosity".into(),
            log_y: false,
            points: series(&|s| Some(s.porosity)),
        },
        Panel {
            y_label: "kinetic energy (J)".into(),
            log_y: true,
            points: series(&|s| Some(s.kinetic_energy)),
        },
        Panel {
            y_label: "bed height (mm)".into(),
            log_y: false,
            points: series(&|s| Some(s.bed_height * 1e3)),
        },
        Panel {
            y_label: "coordination".into(),
            log_y: false,
            points: series(&|s| Some(s.coordination)),
        },
        Panel {
            y_label: "sliding share".into(),
            log_y: false,
            points: series(&|s| Some(s.sliding_fraction)),
        },
    ];
    if samples.iter().any(|s| s.sleeper_settlement.is_some()) {
        panels.push(Panel {
            y_label: "sleeper settlement (mm)".into(),
            log_y: false,
            points: series(&|s| s.sleeper_settlement.map(|v| v * 1e3)),
        });
    }
    let mut bands = Vec::new();
    if let Some(first) = samples.first().filter(|s| s.t < 0.0) {
        bands.push(Band {
            x_range: (first.t, 0.0),
            label: "fill".into(),
            rgb: FILL_RGB,
        });
    }
    for v in settings.map_or(&[][..], |s| &s.vibrations[..]) {
        bands.push(Band {
            x_range: (v.start, v.stop),
            label: if v.of == "box" {
                "vibration of the box".into()
            } else {
                format!("vibration of {}", v.of)
            },
            rgb: VIBRATION_RGB,
        });
    }
    PanelsSpec {
        title: "history of the run".into(),
        x_label: "time (s); negative while filling".into(),
        panels,
        bands,
        width_px: 900,
        panel_height_px: 170,
    }
}

/// Writes `timeseries.png` into `dir` from its `timeseries.csv` and `settings.json`. A run
/// without samples gets no plot.
pub fn write_timeseries_plot(dir: &Path) -> Result<(), RunError> {
    let samples = read_samples(dir)?;
    if samples.is_empty() {
        return Ok(());
    }
    let settings = RunSettings::read(dir)?;
    let path = dir.join(TIMESERIES_PLOT);
    chart::panels_chart(&path, &timeseries_spec(&samples, settings.as_ref()))
        .map_err(|e| output_error(&path, e))
}
