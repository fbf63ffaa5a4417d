//! Feature unification between `cargo test` and the Python package's build;
//! see this crate's Cargo.toml. It has no code.
