//! The fuzz targets' checks over their seeds, truncations and saved regressions, inside the
//! main workspace so that `cargo test --workspace` (the README's test command, which CI runs)
//! runs them without building the fuzz workspace's own copy of every dependency
//! (`fuzz/Cargo.toml`, which needs libFuzzer). The module is the fuzz crate's library itself:
//! its unit tests find the repository as `CARGO_MANIFEST_DIR/..`, which is the same directory
//! from `xtask/` as from `fuzz/`.

#[path = "../../fuzz/src/lib.rs"]
mod fuzz_checks;
