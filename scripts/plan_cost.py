"""What a sweep's plan has left to run, and about how much CPU that is.

Reads a plan (``ibc reproduce ... --plan``, one job per line) and the job
records of its cache (``jobs/HASH.json``, e.g. ``docs/panel-full/jobs``)
and prints, per (task, method), the learner runs done and left and an
estimate of the CPU the rest needs: the median of the done jobs' own
train + evaluate seconds (``outcome.timings``), one core per job. A
(task, method) with no record borrows the median of the same method on
the other tasks, else that of a method whose training loop it shares
(named in the row); such rows are marked as borrowed. Study variants
count under their method (``ibc/true-encoder`` is ``ibc``), and jobs that
share a run (``ibc/phases-ibc`` and IBC's main series at its N) count once,
under the first job's method.

    ibc reproduce --full --protocol panel --methods bc,bc-irm,ccil,ibc,icp,vrex,ibc-inv \\
        --penalty-schedules reference,domainbed --plan > plan.jsonl
    python3 scripts/plan_cost.py plan.jsonl docs/panel-full/jobs

The records' times are those of the machine and load they ran under
(BENCHMARKS.md says which), so the estimate is only as good as they are.
"""

from __future__ import annotations

import collections
import json
import statistics as st
import sys

from panel_targets import load

# A method without records of its own borrows the time of the one whose
# training loop it runs (the same network, updates and selection grid).
SIMILAR = {
    "vrex": "bc-irm",
    "vrex-domainbed": "bc-irm-domainbed",
    "bc-plain": "bc",
    "ccil": "bc",
    "ibc-inv+invariant-encoder": "ibc-inv+paper-phase-3",
    "ibc-inv+latent-encoder": "ibc-inv+paper-phase-3",
    "ibc-inv+paper-phase-3": "ibc-inv",
}


def method(label: str) -> str:
    return label.split("/")[0]


def seconds(records: list[dict]) -> tuple[dict, dict]:
    """(task, method) -> train + evaluate seconds of each learner record,
    and the same seconds by job hash."""
    out = collections.defaultdict(list)
    by_hash = {}
    for r in records:
        j = r["job"]
        if j["policy"]["kind"] != "learner":
            continue
        t = r["outcome"]["timings"]
        s = t["train_seconds"] + t["eval_seconds"]
        out[(j["task"], method(j["label"]))].append(s)
        by_hash[r["hash"]] = s
    return out, by_hash


def estimate(times: dict, task: str, m: str) -> tuple[float | None, str]:
    """The median seconds of (task, m), and where it came from: its own
    records, the same method's on other tasks, or those of the method it
    is like (`SIMILAR`), on this task or on others."""
    for source in (m, SIMILAR.get(m)):
        if source is None:
            continue
        if times.get((task, source)):
            return st.median(times[(task, source)]), "" if source == m else f"borrowed: {source}"
        pooled = [s for (_, mm), v in times.items() if mm == source for s in v]
        if pooled:
            return st.median(pooled), f"borrowed: {source}, other tasks"
    return None, "no estimate"


def main() -> None:
    if len(sys.argv) != 3:
        sys.exit("usage: plan_cost.py PLAN.jsonl JOBS_DIR")
    plan_path, folder = sys.argv[1], sys.argv[2]
    times, by_hash = seconds(load(folder))
    # Jobs that share a run (the same training and evaluation under two
    # labels) cost one run; the run is done when any of its jobs is.
    runs = collections.defaultdict(list)
    keys = {}
    with open(plan_path) as f:
        for line in f:
            entry = json.loads(line)
            j = entry["job"]
            if j["policy"]["kind"] != "learner":
                continue
            runs[entry["run_hash"]].append(entry["hash"])
            keys.setdefault(entry["run_hash"], (j["task"], method(j["label"])))
    jobs = collections.Counter()
    left = collections.Counter()
    done_hashes = []
    for run, hashes in runs.items():
        key = keys[run]
        jobs[key] += 1
        finished = [h for h in hashes if h in by_hash]
        if finished:
            done_hashes.append(finished[0])
        else:
            left[key] += 1
    spent = sum(by_hash[h] for h in done_hashes) / 3600.0
    print("| task | method | runs | done | left | median s per job | CPU-hours left | note |")
    print("|---|---|---:|---:|---:|---:|---:|---|")
    total, unknown = 0.0, 0
    for key in sorted(jobs):
        med, note = estimate(times, *key)
        hours = None if med is None else left[key] * med / 3600.0
        if hours is None:
            unknown += left[key]
        else:
            total += hours
        med_s = "-" if med is None else f"{med:.1f}"
        hours_s = "-" if hours is None else f"{hours:.2f}"
        print(f"| {key[0]} | {key[1]} | {jobs[key]} | {jobs[key] - left[key]} | {left[key]} | {med_s} | {hours_s} | {note} |")
    print()
    n_done = sum(jobs.values()) - sum(left.values())
    print(f"{sum(jobs.values())} learner runs: {n_done} done in {spent:.1f} CPU-hours (their records), "
          f"{sum(left.values())} left, about {total:.1f} CPU-hours"
          + (f" and {unknown} jobs without an estimate" if unknown else ""))


if __name__ == "__main__":
    main()
