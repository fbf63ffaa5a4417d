"""One row per run of the given labels, from a sweep's job records.

Where ``panel_targets.py`` sums a cell over its seeds, this lists the seeds:
for each job whose label is one of LABELS (``ibc/true-encoder``, ``icp``,
``ibc-inv/entangled-5``, ...), its N, seed, the training environments' mean,
the panel mean and worst environment (raw and normalized with the plan's
own expert and random reference jobs), and what its training report says
(phase-3 training accuracy; IBC's MCC, kept latents, their precision and
whether phase 2 fell back; the observation dims a policy or encoder reads).

    python3 scripts/panel_runs.py docs/panel-full/jobs ibc/phases-ibc,ibc/true-encoder
    python3 scripts/panel_runs.py docs/panel-full/jobs icp Acrobot-v1

Nothing here reads anything but the records; no evaluation environment is
touched.
"""

from __future__ import annotations

import statistics as st
import sys

from panel_targets import load, normalizer, references, returns


def fmt_list(xs) -> str:
    return "" if xs is None else ",".join(str(x) for x in xs)


def main() -> None:
    if len(sys.argv) not in (3, 4):
        sys.exit("usage: panel_runs.py JOBS_DIR LABEL[,LABEL...] [TASK,...]")
    folder, labels = sys.argv[1], sys.argv[2].split(",")
    tasks = sys.argv[3].split(",") if len(sys.argv) > 3 else ["CartPole-v1", "Acrobot-v1", "LunarLander-v3"]
    records = load(folder)
    ref = references(records)
    rows = []
    for r in records:
        j = r["job"]
        if j["label"] not in labels or j["task"] not in tasks:
            continue
        training, unseen = returns(r)
        rows.append((tasks.index(j["task"]), labels.index(j["label"]), j["trajectories"], j["seed"], j, r, training, unseen))
    print(
        "| task | label | N | seed | training envs | panel mean | worst env | normalized mean | normalized worst "
        "| train accuracy | MCC | kept latents | precision | fallback | dims read |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---|---|")
    for _, _, n, seed, j, r, training, unseen in sorted(rows, key=lambda x: x[:4]):
        norm = normalizer(ref, j["task"])
        t = r["outcome"].get("train") or {}
        mcc = t.get("mcc")
        precision = t.get("parent_precision")
        fallback = t.get("parents_fallback")
        print(
            f"| {j['task']} | {j['label']} | {n} | {seed} | {st.mean(training):.2f} | {st.mean(unseen):.2f} "
            f"| {min(unseen):.2f} | {norm(st.mean(unseen)):.3f} | {norm(min(unseen)):.3f} "
            f"| {t['train_accuracy']:.3f} | {'' if mcc is None else f'{mcc:.3f}'} | {fmt_list(t.get('parents'))} "
            f"| {'' if precision is None else f'{precision:.2f}'} | {'' if fallback is None else ('yes' if fallback else 'no')} "
            f"| {fmt_list(t.get('dims'))} |"
        )


if __name__ == "__main__":
    main()
