//! How much a study may write, checked with the rest of its validation, before anything runs
//! (issue 12, "output that cannot fill a disk by accident"): every run's estimated output
//! ([`crate::outputs::estimate_output`], the estimate `ballast check` prints) against its own
//! limit, as `ballast run` would check it, and the sum over all the runs against the study's.

use super::StudyError;
use super::runner::StudyOptions;
use super::spec::{PlannedRun, StudySpec};
use crate::outputs::{estimate_output, human_bytes};

/// Default most bytes of output all the runs of a study together may be expected to write:
/// 20 GB, ten runs at `ballast run`'s default limit (`output.max_bytes`, 2 GB).
pub const DEFAULT_MAX_STUDY_OUTPUT: f64 = 2e10;

/// Refuses a run whose estimated output exceeds its limit (`--max-output`, else its scene's
/// `output.max_bytes`), naming its point, and a study whose runs together exceed
/// `--max-study-output`, else the study file's `max_study_output`, else
/// [`DEFAULT_MAX_STUDY_OUTPUT`]. Returns the estimated total, B.
pub fn check_output(
    spec: &StudySpec,
    runs: &[PlannedRun],
    options: &StudyOptions,
) -> Result<f64, StudyError> {
    let mut total = 0.0;
    for run in runs {
        let estimate = estimate_output(&run.scene, options.max_fill_time);
        let (limit, source) = match options.max_output {
            Some(bytes) => (bytes, "--max-output"),
            None => (run.scene.output.max_bytes, "output.max_bytes"),
        };
        if estimate.bytes > limit {
            let seed = if spec.seeds.is_some() {
                format!(", seed {}", run.seed)
            } else {
                String::new()
            };
            return Err(StudyError::Input(format!(
                "{}: point {}{seed} (run {}): the run would write {}, more than the limit of {} ({source}); \
                 sample less often (output.every), drop frames or vtk, or raise the limit with \
                 [output] max_bytes in the base scene or --max-output BYTES",
                spec.file.display(),
                spec.describe_point(&run.value_index),
                run.folder,
                estimate.describe(),
                human_bytes(limit),
            )));
        }
        total += estimate.bytes;
    }
    let (limit, source) = match (options.max_study_output, spec.max_study_output) {
        (Some(bytes), _) => (bytes, "--max-study-output"),
        (None, Some(bytes)) => (bytes, "max_study_output"),
        (None, None) => (DEFAULT_MAX_STUDY_OUTPUT, "the default"),
    };
    if total > limit {
        return Err(StudyError::Input(format!(
            "{}: the {} runs would write about {} together, more than the study's limit of {} ({source}); \
             write less per run (output.every, frames, vtk), run fewer points or seeds, or raise the \
             limit with max_study_output = BYTES in the study file or --max-study-output BYTES",
            spec.file.display(),
            runs.len(),
            human_bytes(total),
            human_bytes(limit),
        )));
    }
    Ok(total)
}
