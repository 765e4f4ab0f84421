//! The `ballast` program (being written).

fn main() {}
