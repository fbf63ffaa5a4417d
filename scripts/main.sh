#!/usr/bin/env bash
# The main job on the default embedded settings. Today it reproduces the
# environment layer's results: bit-exact parity with gymnasium and the
# throughput table of BENCHMARKS.md (learners and `ibc reproduce` land with
# their own issues).
set -euo pipefail
cd "$(dirname "$0")/.."

python3 -m pip install --quiet --disable-pip-version-check -r requirements-test.txt envpool
python3 -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps ./bindings

SDL_VIDEODRIVER=dummy python3 -m pytest tests/python/test_parity.py -q
cargo bench -p ibc-envs --bench envs
python3 bench/envs.py --markdown
