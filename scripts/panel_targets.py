"""The panel protocol's targets, cell by cell, from job records.

Reads the job records of a sweep's cache (``jobs/HASH.json``, e.g.
``docs/panel-full/jobs``) and prints, for the main series (no study) of the
given methods and tasks (or a study's series, by its label, such as
``icp/train-envs-5``), one markdown row per (task, N, method): the runs,
the mean over seeds of the training environments' mean, the panel mean, the
worst panel environment and env 3 (each mean ± std over seeds, the numbers
of ``ibc reproduce``'s summary.md), the normalized panel mean and worst
environment (of the cell's means, with the plan's own expert and random
reference jobs), and how many seeds meet both targets on their own: panel
mean >= 0.9 and worst environment >= 0.8 normalized. ICP rows also count
the runs whose chosen dims are all true-state dims.

    python3 scripts/panel_targets.py docs/panel-full/jobs bc,icp
    python3 scripts/panel_targets.py docs/panel-full/jobs bc,icp CartPole-v1
    python3 scripts/panel_targets.py docs/panel-full/jobs icp,icp/train-envs-5

Nothing here reads anything but the records; no evaluation environment is
touched.
"""

from __future__ import annotations

import collections
import json
import os
import statistics as st
import sys

TRUE_DIMS = {"CartPole-v1": set(range(4)), "Acrobot-v1": set(range(6)), "LunarLander-v3": set(range(8))}


def load(folder: str) -> list[dict]:
    records = []
    for name in sorted(os.listdir(folder)):
        if name.endswith(".json"):
            with open(os.path.join(folder, name)) as f:
                records.append(json.load(f))
    return records


def references(records: list[dict]) -> dict:
    """(task, "expert" | "random") -> the reference job's mean return."""
    out = {}
    for r in records:
        j = r["job"]
        if j["label"] in ("expert", "random"):
            out[(j["task"], j["label"])] = st.mean(s["mean"] for s in r["outcome"]["scores"])
    return out


def returns(record: dict) -> tuple[list[float], list[float]]:
    """A record's mean returns in its training environments and in its panel.
    BC on the plain task (the ceiling) has one environment, the true state
    alone: its return stands for both."""
    scores = record["outcome"]["scores"]
    if any(s["role"] == "plain" for s in scores):
        plain = [s["mean"] for s in scores]
        return plain, plain
    training = [s["mean"] for s in scores if s["role"] == "training"]
    unseen = [s["mean"] for s in scores if s["role"] == "unseen"]
    return training, unseen


def normalizer(ref: dict, task: str):
    """The normalized score of a return of `task`: 0 at the random
    reference job's return, 1 at the expert's."""
    expert, random = ref[(task, "expert")], ref[(task, "random")]
    return lambda x: (x - random) / (expert - random)


def cells(records: list[dict], methods: list[str], tasks: list[str]) -> dict:
    """(task, N, method) -> one row per seed: training mean, panel mean, worst, env 3, true dims only."""
    out = collections.defaultdict(list)
    for r in records:
        j = r["job"]
        # A study's runs carry their own labels (``bc/train-envs-5``), so
        # naming the label is what selects them.
        if j["policy"]["kind"] != "learner":
            continue
        if j["label"] not in methods or j["task"] not in tasks:
            continue
        training, unseen = returns(r)
        env3 = next((s["mean"] for s in r["outcome"]["scores"] if s["env_index"] == 3), unseen[0])
        dims = r["outcome"].get("train", {}).get("dims")
        only_true = None if dims is None else set(dims) <= TRUE_DIMS[j["task"]]
        out[(j["task"], j["trajectories"], j["label"])].append(
            (st.mean(training), st.mean(unseen), min(unseen), env3, only_true)
        )
    return out


def mean_std(xs: list[float]) -> str:
    return f"{st.mean(xs):.2f} ± {st.pstdev(xs):.2f}"


def main() -> None:
    folder, methods = sys.argv[1], sys.argv[2].split(",")
    tasks = sys.argv[3].split(",") if len(sys.argv) > 3 else ["CartPole-v1", "Acrobot-v1"]
    records = load(folder)
    ref = references(records)
    table = cells(records, methods, tasks)
    print(
        "| task, N | method | runs | training envs | panel mean | worst env | env 3 "
        "| normalized mean | normalized worst | seeds meeting both | only true dims |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for task in tasks:
        norm = normalizer(ref, task)
        for n in sorted({k[1] for k in table if k[0] == task}):
            for m in methods:
                rows = table.get((task, n, m))
                if not rows:
                    continue
                met = sum(1 for r in rows if norm(r[1]) >= 0.9 and norm(r[2]) >= 0.8)
                true_only = [r[4] for r in rows if r[4] is not None]
                print(
                    f"| {task}, {n} | {m} | {len(rows)} | {mean_std([r[0] for r in rows])} "
                    f"| {mean_std([r[1] for r in rows])} | {mean_std([r[2] for r in rows])} "
                    f"| {mean_std([r[3] for r in rows])} | {norm(st.mean(r[1] for r in rows)):.3f} "
                    f"| {norm(st.mean(r[2] for r in rows)):.3f} | {met}/{len(rows)} "
                    f"| {f'{sum(true_only)}/{len(true_only)}' if true_only else ''} |"
                )


if __name__ == "__main__":
    main()
