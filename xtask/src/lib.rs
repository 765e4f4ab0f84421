//! The tasks of `cargo xtask`, as a library so that the validation cases also run as tests
//! (`xtask/tests/`). Each task is one module with an `Args` and a `run`.

pub mod bench;
pub mod bench_contact;
pub mod fuzz;
pub mod golden;
pub mod mutants;
pub mod oracle;
pub mod perf;
pub mod report;
pub mod report_check;
pub mod scenes;
pub mod slurm_check;
pub mod soak;
pub mod stability;
pub mod validate;
pub mod work_precision;
