#!/usr/bin/env bash
# Runs every test: formatting, lints, the Rust suites, then the Python suite
# against the freshly built `ibc_gym` package.
set -euo pipefail
cd "$(dirname "$0")/.."

python3 -m pip install --quiet --disable-pip-version-check -r requirements-test.txt
# fcit 1.2.0 declares a dependency on the deprecated "sklearn" package, which
# refuses to install: its real dependencies are in requirements-test.txt.
python3 -m pip install --quiet --disable-pip-version-check --no-deps fcit==1.2.0

cargo fmt --all --check
cargo clippy --workspace --all-targets --locked -- -D warnings
# ibc-py is a Python extension module: it is tested through pytest below.
cargo test --workspace --exclude ibc-py --locked

python3 -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps ./bindings
SDL_VIDEODRIVER=dummy python3 -m pytest tests/python -q
