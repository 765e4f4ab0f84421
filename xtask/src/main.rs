//! cargo xtask: validation suites, oracle and benchmarks.

fn main() {}
