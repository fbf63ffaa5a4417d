"""IBC with an oracle phase-3 encoder that reads only the true state's dims.

Trains one cell of a quick panel sweep again through ``ibc_gym`` with the
sweep job's own configuration, optionally with ``encoder_dims`` set to the
true state's dims, and scores it on the cell's panel. Prints one JSON line.

    python3 scripts/oracle_encoder.py results/ibcinv-panel CartPole-v1 0 ibc+true-encoder
    python3 scripts/oracle_encoder.py results/kstudy Acrobot-v1 0 ibc+invariant-encoder 5

Variants: ``ibc-inv`` (the sweep's job as it is), ``ibc-inv+true-encoder``,
``ibc+true-encoder`` (the collider rule's phase 2), and the same with
``+invariant-encoder``: the encoder reads the observation dims of ICP's
invariance search (``encoder_inputs``), which needs no oracle. The sweep directory must
hold the ibc-inv jobs of ``ibc reproduce --quick --protocol panel --methods
bc,ibc-inv``. An optional fifth argument K trains on K environments instead
of the paper's two: the cell of the study over the number of training
environments (its ``ibc-inv/train-envs-K`` job).
"""

from __future__ import annotations

import glob
import json
import sys
import time

from ibc_gym import agents, benchmark

TRUE_DIMS = {"CartPole-v1": [0, 1, 2, 3], "Acrobot-v1": [0, 1, 2, 3, 4, 5]}
N = 5


def job_config(sweep: str, method: str, task: str, seed: int, train_envs: int | None) -> dict:
    """The configuration of the sweep's ``method`` job (``method/train-envs-K`` with K) at N, ``seed``."""
    label = method if train_envs is None else f"{method}/train-envs-{train_envs}"
    for path in glob.glob(f"{sweep}/jobs/*.json"):
        job = json.load(open(path))["job"]
        if (job["label"], job["task"], job["trajectories"], job["seed"]) == (label, task, N, seed) \
                and (train_envs is not None or not job.get("study")):
            return job["policy"]["config"]["config"]
    raise SystemExit(f"no {label} job for {task}, N = {N}, seed {seed} in {sweep}")


def main() -> None:
    sweep, task, seed, variant = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
    train_envs = int(sys.argv[5]) if len(sys.argv) > 5 else None
    config = dict(job_config(sweep, "ibc-inv", task, seed, train_envs))
    method = "ibc-inv"
    if variant.startswith("ibc+"):
        method = "ibc"
        config.pop("discovery")
    if variant.endswith("+true-encoder"):
        config["encoder_dims"] = TRUE_DIMS[task]
    if variant.endswith("+invariant-encoder"):
        config["encoder_inputs"] = {"rule": "invariance"}
    cell = {"trajectories": N, "seed": seed, "profile": "quick", "train_envs": train_envs}
    demos = benchmark.demonstrations(task, "panel", **cell)
    start = time.time()
    policy = agents.train(method, task, datasets=demos, config=config, seed=None)
    seconds = time.time() - start
    scored = benchmark.score(policy, task, "panel", **cell)
    report = policy.report
    print(json.dumps({
        "task": task, "seed": seed, "variant": variant, "train_envs": train_envs or 2, "train_seconds": seconds,
        "kept": report["kept"], "fallback": report["fallback"],
        "precision": (report.get("parent_scores") or {}).get("precision"),
        "r2": report["encoder"]["r2"], "encoder_dims": report.get("encoder_dims"), "panel": scored["panel"], "training_mean": scored["training_mean"],
    }))


if __name__ == "__main__":
    main()
