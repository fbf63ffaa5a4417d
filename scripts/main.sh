#!/usr/bin/env bash
# The main job on the default embedded settings. Today it reproduces the
# results so far: bit-exact parity with gymnasium, LunarLander's heuristic
# scores beside Box2D's, the shipped experts' scores, the offline learners'
# CartPole table of RESULTS.md ("Offline learners"), the quick `ibc reproduce`
# sweeps (the paper's protocol and the panel protocol with IBC phase by phase,
# ICP, the penalized baselines, ibc-inv, the oracle encoder, and the methods
# over the number of training environments, plain and entangled) and the throughput
# tables of BENCHMARKS.md.
set -euo pipefail
cd "$(dirname "$0")/.."

python3 -m pip install --quiet --disable-pip-version-check -r requirements-test.txt envpool
python3 -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps ./bindings

SDL_VIDEODRIVER=dummy python3 -m pytest tests/python/test_parity.py -q
SDL_VIDEODRIVER=dummy python3 -m pytest tests/python/test_lunar_lander.py -q -s -k heuristic
# One release build of the `ibc` binary; every step below runs it.
cargo build -q --release -p ibc-agent --bin ibc
ibc() { "${CARGO_TARGET_DIR:-target}/release/ibc" "$@"; }
ibc expert eval --task cartpole
ibc expert eval --task acrobot
ibc expert eval --task lunarlander

# The offline learners and IBC on CartPole, 10 expert trajectories per training
# environment (policy files and JSON results under results/main/).
mkdir -p results/main
results=()
ibc train --method bc --task cartpole --plain --trajectories 10 --out results/main/cartpole-bc-plain.json
ibc eval --policy results/main/cartpole-bc-plain.json --json results/main/cartpole-bc-plain-eval.json
results+=(results/main/cartpole-bc-plain.json results/main/cartpole-bc-plain-eval.json)
for method in bc bc-irm ccil ibc; do
    ibc train --method "$method" --task cartpole --trajectories 10 --out "results/main/cartpole-$method.json"
    ibc eval --policy "results/main/cartpole-$method.json" --json "results/main/cartpole-$method-eval.json"
    results+=("results/main/cartpole-$method.json" "results/main/cartpole-$method-eval.json")
done
# The paper's sweep, CI-sized: every method, N and seed of the quick plan on
# all three tasks (results/reproduce/: results.csv, results.json, summary.md,
# figures/; job files are cached, so a rerun costs nothing).
ibc reproduce --quick --out results/reproduce --quiet
results+=(results/reproduce/results.csv results/reproduce/results.json results/reproduce/summary.md
    results/reproduce/figures/ results/reproduce/jobs/)
# The same methods scored on a panel of 20 unseen environments, with distinct
# demonstrations and the study over the number of training environments
# (RESULTS.md, "ibc reproduce --quick --protocol panel").
ibc reproduce --quick --protocol panel --out results/panel-quick --quiet
results+=(results/panel-quick/results.csv results/panel-quick/results.json results/panel-quick/summary.md
    results/panel-quick/figures/ results/panel-quick/jobs/)
# ICP beside BC on the same panel, and its search seed by seed (RESULTS.md,
# "ICP on the panel protocol").
ibc reproduce --quick --protocol panel --tasks cartpole,acrobot --methods bc,icp --no-oracle \
    --out results/icp-panel --quiet
results+=(results/icp-panel/summary.md results/icp-panel/results.csv)
cargo run --release --locked -q -p ibc-agent --example icp_search -- 10 3,5 > results/icp-search.jsonl
results+=(results/icp-search.jsonl)
# BC+IRMv1 and V-REx under the reference and DomainBed's schedules (RESULTS.md,
# "Penalized BC on the panel"), ibc-inv, and IBC with the oracle encoder
# ("ibc-inv on the panel, and where IBC loses the return").
ibc reproduce --quick --protocol panel --tasks cartpole,acrobot --methods bc,bc-irm,vrex \
    --penalty-schedules reference,domainbed --no-oracle --out results/penalty-panel --quiet
results+=(results/penalty-panel/summary.md results/penalty-panel/results.csv)
ibc reproduce --quick --protocol panel --tasks cartpole,acrobot --methods bc,ibc-inv --no-oracle \
    --out results/ibcinv-panel --quiet
results+=(results/ibcinv-panel/summary.md results/ibcinv-panel/results.csv)
# BC, IBC, ICP and ibc-inv (with its encoder on ICP's dims and on the dims
# invariant to its latents) over the number of training environments, on the
# plain and on the entangled observation (RESULTS.md, "More training
# environments" and "The entangled observation"); IBC phase by phase is in
# results/panel-quick (the `ibc-phases` study).
ibc reproduce --quick --protocol panel --tasks cartpole,acrobot --methods bc,icp,ibc,ibc-inv --trajectories 5 \
    --out results/kstudy --quiet
results+=(results/kstudy/summary.md results/kstudy/results.csv)
for task in CartPole-v1 Acrobot-v1; do
    for seed in 0 1; do
        for variant in ibc+invariant-encoder ibc-inv+invariant-encoder; do
            python3 scripts/oracle_encoder.py results/kstudy "$task" "$seed" "$variant" 5
        done
    done
done > results/k5-encoder.jsonl
results+=(results/k5-encoder.jsonl)
# ICP's choice at 2 standard errors on the same cells (RESULTS.md, "The tie-break, measured").
for task in CartPole-v1 Acrobot-v1; do
    for seed in 0 1; do
        for overrides in '{}' '{"tolerance": 2}'; do
            python3 scripts/icp_variant.py results/kstudy "$task" "$seed" "$overrides"
        done
    done
done > results/icp-tolerance.jsonl
results+=(results/icp-tolerance.jsonl)
for task in CartPole-v1 Acrobot-v1; do
    for seed in 0 1; do
        for variant in ibc-inv ibc-inv+true-encoder ibc+true-encoder ibc-inv+invariant-encoder \
            ibc+invariant-encoder; do
            python3 scripts/oracle_encoder.py results/ibcinv-panel "$task" "$seed" "$variant"
        done
    done
done > results/oracle-encoder.jsonl
results+=(results/oracle-encoder.jsonl)
cargo bench -p ibc-envs --bench envs
python3 bench/envs.py --markdown

# Where every result of this job lies.
echo "results:"
for path in "${results[@]}"; do
    echo "  $path"
done
