"""Two series compared on their training environments only, run by run.

Reads the job records of a sweep's cache (e.g. ``docs/panel-full/jobs``)
and pairs the runs of series A and B that share task, N, seed and study
point (the study's name and value, so a study-over-K run pairs only with
the same K of the same study). For each task and study it prints the
pairs, the mean normalized return in the training environments (the
plan's own expert and random reference jobs), how many pairs B wins, and
the mean training accuracy of the policy (the report's
``train.train_accuracy``). No panel environment is read: this is the
evidence a choice between configurations may rest on.

    python3 scripts/training_env_pairs.py docs/panel-full/jobs ibc-inv+paper-phase-3 ibc-inv
"""

from __future__ import annotations

import collections
import statistics as st
import sys

from panel_targets import load, normalizer, references, returns


def main(folder: str, a: str, b: str) -> None:
    records = load(folder)
    ref = references(records)
    cells: dict = collections.defaultdict(dict)
    for r in records:
        job = r["job"]
        study = job["study"] or {}
        training, _ = returns(r)
        if not training:
            continue
        task = job["task"]
        normalized = normalizer(ref, task)(st.mean(training))
        accuracy = (r["outcome"].get("train") or {}).get("train_accuracy")
        key = (task, job["trajectories"], job["seed"], study.get("name"), study.get("value"))
        cells[key][job["label"].split("/")[0]] = (normalized, accuracy)
    groups = collections.defaultdict(list)
    for (task, _, _, study, _), series in cells.items():
        if a in series and b in series:
            groups[(task, study or "main series")].append((series[a], series[b]))
    print(f"| task | study | pairs | training-env return: {a} / {b} | {b} higher | training accuracy: {a} / {b} |")
    print("|---|---|---:|---|---:|---|")
    for (task, study), pairs in sorted(groups.items()):
        ra = st.mean(p[0][0] for p in pairs)
        rb = st.mean(p[1][0] for p in pairs)
        wins = sum(p[1][0] > p[0][0] for p in pairs)
        acc = [(p[0][1], p[1][1]) for p in pairs if p[0][1] is not None and p[1][1] is not None]
        acc_text = f"{st.mean(x for x, _ in acc):.3f} / {st.mean(y for _, y in acc):.3f}" if acc else ""
        print(f"| {task} | {study} | {len(pairs)} | {ra:.3f} / {rb:.3f} | {wins} | {acc_text} |")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    main(*sys.argv[1:])
