#!/usr/bin/env bash
# The main job on the default embedded settings. Today it reproduces the
# results so far: bit-exact parity with gymnasium, LunarLander's heuristic
# scores beside Box2D's, the shipped experts' scores and the throughput
# tables of BENCHMARKS.md (learners and `ibc reproduce` land with their own
# issues).
set -euo pipefail
cd "$(dirname "$0")/.."

python3 -m pip install --quiet --disable-pip-version-check -r requirements-test.txt envpool
python3 -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps ./bindings

SDL_VIDEODRIVER=dummy python3 -m pytest tests/python/test_parity.py -q
SDL_VIDEODRIVER=dummy python3 -m pytest tests/python/test_lunar_lander.py -q -s -k heuristic
cargo run -q -p ibc-agent --bin ibc -- expert eval --task cartpole
cargo run -q -p ibc-agent --bin ibc -- expert eval --task acrobot
cargo bench -p ibc-envs --bench envs
python3 bench/envs.py --markdown
