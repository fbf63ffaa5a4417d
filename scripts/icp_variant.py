"""ICP of a quick panel sweep's cell, trained again with some settings changed.

Takes the sweep job's own configuration (label ``icp``, or
``icp/train-envs-K`` with a fifth argument K), applies the JSON object of
overrides to its search settings, trains through ``ibc_gym`` on the cell's
demonstrations and scores it on the cell's panel. Prints one JSON line.

    python3 scripts/icp_variant.py results/kstudy CartPole-v1 0 '{"tolerance": 2}'
"""

from __future__ import annotations

import json
import sys

from ibc_gym import agents, benchmark

from oracle_encoder import N, job_config


def main() -> None:
    sweep, task, seed, overrides = sys.argv[1], sys.argv[2], int(sys.argv[3]), json.loads(sys.argv[4])
    train_envs = int(sys.argv[5]) if len(sys.argv) > 5 else None
    config = dict(job_config(sweep, "icp", task, seed, train_envs))
    config.update(overrides)
    cell = {"trajectories": N, "seed": seed, "profile": "quick", "train_envs": train_envs}
    demos = benchmark.demonstrations(task, "panel", **cell)
    policy = agents.train("icp", task, datasets=demos, config=config, seed=None)
    scored = benchmark.score(policy, task, "panel", **cell)
    panel = scored["panel"]
    print(json.dumps({
        "task": task, "seed": seed, "overrides": overrides, "train_envs": train_envs or 2,
        "dims": policy.report["dims"], "training_mean": scored["training_mean"],
        "panel_mean": panel["mean"], "worst": panel["worst"]["mean"],
        "normalized": (panel["mean"] - panel["references"]["random"])
        / (panel["references"]["expert"] - panel["references"]["random"]),
    }))


if __name__ == "__main__":
    main()
