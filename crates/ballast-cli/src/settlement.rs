//! `settlement.csv` and `settlement.png`: a sleeper under a cyclic load (`[[sleeper]]
//! load_cycle`), cycle by cycle. Per complete load cycle `k` (from `start + k / f` to
//! `start + (k + 1) / f`): the peak settlement (the largest in the cycle, under the axle load)
//! and the residual settlement at the cycle's end (back at the preload), from the samples of
//! `timeseries.csv` (`sleeper_settlement`, the mean over the sleepers). The classic observation
//! for ballast under repeated loading is a residual settlement that grows roughly with the
//! logarithm of the number of cycles (Indraratna et al., *Advanced Rail Geotechnology:
//! Ballasted Track*, 2011, chapter 8), hence the plot's logarithmic cycle axis.
//!
//! Sampled at `output.every`: the peak is the largest *sampled* settlement, so `every` should be
//! well below a load period (the bundled example samples 66 times per cycle).

use crate::atomic::write_atomic_from_vec;
use crate::chart::{self, ChartSpec, Series};
use crate::run::{RunError, Sample, output_error};
use ballast_integrate::LoadCycle;
use serde::Serialize;
use std::path::Path;

/// File names in an output directory.
pub const SETTLEMENT_CSV: &str = "settlement.csv";
/// The plot of residual settlement against the cycle number.
pub const SETTLEMENT_PLOT: &str = "settlement.png";

/// One row of `settlement.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CycleSettlement {
    /// Cycle number, from 1.
    pub cycle: u32,
    /// Largest sampled settlement during the cycle, m.
    pub peak_settlement: f64,
    /// Settlement at the cycle's end, back at the preload, m.
    pub residual_settlement: f64,
}

/// The complete cycles of `load` in the main-phase `samples` that carry a settlement. A cycle
/// counts as complete when a sample lies within a twentieth of a period before its end.
pub fn per_cycle(samples: &[Sample], load: &LoadCycle) -> Vec<CycleSettlement> {
    let period = 1.0 / load.frequency;
    let mut rows: Vec<CycleSettlement> = Vec::new();
    let mut current: Option<(u32, f64, f64, f64)> = None; // (cycle, peak, last value, last t)
    let close = |(cycle, peak, last, last_t): (u32, f64, f64, f64), rows: &mut Vec<CycleSettlement>| {
        let end = load.start + f64::from(cycle) * period;
        if end - last_t <= 0.05 * period {
            rows.push(CycleSettlement {
                cycle,
                peak_settlement: peak,
                residual_settlement: last,
            });
        }
    };
    for s in samples.iter().filter(|s| s.phase == "main" && s.t > load.start) {
        let Some(settlement) = s.sleeper_settlement else {
            continue;
        };
        // Cycle k + 1 covers (start + k T, start + (k + 1) T]: its end sample belongs to it.
        let cycle = ((s.t - load.start) / period - 1e-9).floor() as u32 + 1;
        current = match current {
            Some(open) if open.0 == cycle => Some((cycle, open.1.max(settlement), settlement, s.t)),
            Some(open) => {
                close(open, &mut rows);
                Some((cycle, settlement, settlement, s.t))
            }
            None => Some((cycle, settlement, settlement, s.t)),
        };
    }
    if let Some(open) = current {
        close(open, &mut rows);
    }
    rows
}

/// Writes `settlement.csv` and, with at least two cycles, `settlement.png` into `out`.
pub fn write_settlement(out: &Path, rows: &[CycleSettlement]) -> Result<(), RunError> {
    let path = out.join(SETTLEMENT_CSV);
    write_atomic_from_vec(&path, |buffer| -> Result<(), std::io::Error> {
        let mut w = csv::Writer::from_writer(buffer);
        for row in rows {
            w.serialize(row).map_err(std::io::Error::other)?;
        }
        w.flush()?;
        Ok(())
    })
    .map_err(|e| output_error(&path, e))?;
    if rows.len() < 2 {
        return Ok(());
    }
    let path = out.join(SETTLEMENT_PLOT);
    let mut spec = ChartSpec::new(
        "Sleeper settlement per load cycle",
        "load cycle",
        "settlement (mm)",
    );
    spec.log_x = true;
    let mm = |f: fn(&CycleSettlement) -> f64| rows.iter().map(|r| (f64::from(r.cycle), 1e3 * f(r))).collect();
    spec.series = vec![
        Series::line("residual (at the preload)", mm(|r| r.residual_settlement)),
        Series::markers("peak (under the axle load)", mm(|r| r.peak_settlement)),
    ];
    chart::line_chart(&path, &spec).map_err(|e| output_error(&path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64, settlement: f64) -> Sample {
        Sample {
            t,
            phase: "main".into(),
            sleeper_settlement: Some(settlement),
            ..Sample::default()
        }
    }

    #[test]
    fn cycles_take_their_peak_and_their_end() {
        let load = LoadCycle {
            min: 5e3,
            max: 5e4,
            frequency: 2.0,
            start: 0.0,
        };
        // Settlement rising under each peak (t = 0.25, 0.75) and partly recovering.
        let samples: Vec<Sample> = (0..=5)
            .map(|k| {
                let t = 0.1 * f64::from(k * 2 + 1) / 2.0 + 0.05 * f64::from(k);
                (t, 1e-3 * t)
            })
            .map(|(t, s)| sample(t, s))
            .chain([
                sample(0.25, 2e-3),
                sample(0.5, 1e-3),
                sample(0.75, 3e-3),
                sample(1.0, 1.5e-3),
            ])
            .collect();
        let mut samples = samples;
        samples.sort_by(|a, b| a.t.total_cmp(&b.t));
        let rows = per_cycle(&samples, &load);
        assert_eq!(rows.len(), 2, "{rows:?}");
        assert_eq!(rows[0].cycle, 1);
        assert_eq!(
            (rows[0].peak_settlement, rows[0].residual_settlement),
            (2e-3, 1e-3)
        );
        assert_eq!(
            (rows[1].peak_settlement, rows[1].residual_settlement),
            (3e-3, 1.5e-3)
        );
    }

    #[test]
    fn an_incomplete_cycle_is_left_out() {
        let load = LoadCycle {
            min: 0.0,
            max: 1.0,
            frequency: 1.0,
            start: 0.0,
        };
        let samples = [sample(0.5, 1e-3), sample(1.0, 2e-3), sample(1.5, 3e-3)];
        let rows = per_cycle(&samples, &load);
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].residual_settlement, 2e-3);
    }
}
