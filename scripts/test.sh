#!/usr/bin/env bash
# Runs every test: formatting, lints, the Rust suites, then the Python suite
# against the freshly built `ibc_gym` package.
set -euo pipefail
cd "$(dirname "$0")/.."

phase() { echo "== $1 (${SECONDS}s)"; }

phase "python requirements"
python3 -m pip install --quiet --disable-pip-version-check -r requirements-test.txt
# fcit 1.2.0 declares a dependency on the deprecated "sklearn" package, which
# refuses to install: its real dependencies are in requirements-test.txt.
python3 -m pip install --quiet --disable-pip-version-check --no-deps fcit==1.2.0

phase "rustfmt"
cargo fmt --all --check
phase "clippy"
cargo clippy --workspace --all-targets --locked -- -D warnings
phase "rustdoc"
# The package and target selection of clippy above (the examples bring in the
# dev-dependencies, as --all-targets does), so the dependencies resolve the
# same features and rustdoc reuses clippy's metadata instead of checking some
# 80 crates again.
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --lib --bins --examples --no-deps --locked -q
phase "cargo test"
# ibc-py is a Python extension module: its tests run through pytest below.
cargo test --workspace --exclude ibc-py --locked

# The package under test is built with the `dev` profile, the profile of
# `cargo test` above, and with the same features (workspace-hack/): it reuses
# that build of every dependency and of ibc-envs and ibc-agent, and compiles
# only pyo3, numpy and the bindings. Benchmarks use `release`.
phase "build ibc_gym"
MATURIN_PEP517_ARGS="--profile dev" \
    python3 -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps ./bindings
phase "pytest"
SDL_VIDEODRIVER=dummy python3 -m pytest tests/python -q
phase "done"
