//! `cargo xtask <task>`: the validation suites, the parry2d oracle and the benchmarks of ballast.
//! Each task is one module of the `xtask` library; `main` only dispatches.

use clap::{Parser, Subcommand};
use xtask::{
    bench, bench_contact, fuzz, golden, mutants, oracle, perf::lammps, report_check, slurm_check, soak,
    stability, validate, work_precision,
};

#[derive(Parser)]
#[command(name = "xtask", about = "ballast validation suites and benchmarks")]
struct Cli {
    #[command(subcommand)]
    task: Task,
}

#[derive(Subcommand)]
enum Task {
    /// Near level against parry2d-f64 on random pairs of generated stones.
    Oracle(oracle::Args),
    /// Far-level and near-level timings on dense random beds.
    BenchContact(bench_contact::Args),
    /// Dynamics against closed-form results; prints a table, fails on any miss.
    Validate(validate::Args),
    /// Largest stable step of each method on three scenes; CSV, chart and table in docs/.
    Stability(stability::Args),
    /// Scaling, threads, Rapier peer and the Park-block cost claim; tables in docs/performance.md.
    Bench(bench::Args),
    /// The resting beds in ballast and LAMMPS's body/rounded/polygon DEM; table in docs/performance.md.
    BenchPeer(lammps::Args),
    /// Work-precision charts: error against CPU time for each method.
    Chart(work_precision::Args),
    /// Runs the cargo-fuzz targets for a while (not in CI).
    Fuzz(fuzz::Args),
    /// Endurance: 1000 stones, 10 s of combined vibration.
    Soak(soak::Args),
    /// Every example at CI's duration, outputs compared with tests/golden/examples.sha256.
    Golden(golden::Args),
    /// The run page report.html of a short run in headless Chromium (installed if missing).
    ReportCheck(report_check::Args),
    /// Mutation testing of the core crates with cargo-mutants; counts in docs/testing.md (not in CI).
    Mutants(mutants::Args),
    /// `ballast study --slurm` on a one-node Slurm cluster started here (tests/slurm/run.sh; not in CI).
    SlurmCheck(slurm_check::Args),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().task {
        Task::Oracle(args) => oracle::run(args),
        Task::BenchContact(args) => bench_contact::run(args),
        Task::Validate(args) => validate::run(args),
        Task::Stability(args) => stability::run(args),
        Task::Bench(args) => bench::run(args),
        Task::BenchPeer(args) => lammps::run(args),
        Task::Chart(args) => work_precision::run(args),
        Task::Fuzz(args) => fuzz::run(args),
        Task::Soak(args) => soak::run(args),
        Task::Golden(args) => golden::run(args),
        Task::ReportCheck(args) => report_check::run(args),
        Task::Mutants(args) => mutants::run(args),
        Task::SlurmCheck(args) => slurm_check::run(args),
    }
}
