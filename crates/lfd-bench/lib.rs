//! Bench-only crate: the criterion benchmarks live in the workspace's top-level `benches/`.
