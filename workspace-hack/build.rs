//! Empty: the build script exists so that the host-side features of
//! `[build-dependencies]` take part in the build (see Cargo.toml).
fn main() {}
