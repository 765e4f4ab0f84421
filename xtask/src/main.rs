//! `cargo xtask <task>`: the validation suites, the parry2d oracle and the benchmarks of ballast.
//! Each task is one module; `main` only dispatches.

mod bench_contact;
mod oracle;

use clap::{Parser, Subcommand};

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
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().task {
        Task::Oracle(args) => oracle::run(args),
        Task::BenchContact(args) => bench_contact::run(args),
    }
}
