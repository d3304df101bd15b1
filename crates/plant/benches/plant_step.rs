//! Benchmark (lands with its crate).
fn main() {}
