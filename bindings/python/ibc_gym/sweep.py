"""Run the jobs of ``ibc reproduce`` beyond one process: locally on a pool of
worker processes (the default) or on a Ray cluster, into the same cache
layout (``<out>/jobs/<hash>.json``), then aggregate with the binary.

The plan and every job come from the ``ibc`` binary itself::

    ibc reproduce --plan [ARGS]          # one JSON line per job: {"hash", "run_hash", "job"}
    ibc reproduce --job FILE --out DIR   # runs one job into DIR's cache
    ibc reproduce [ARGS] --out DIR       # every job cached: writes the results

so the sweep computes exactly what ``ibc reproduce`` would, and a sweep
started here can be finished there (and back). Jobs with one ``run_hash``
compute the same run: one of them runs, and the aggregation copies its
outcome to the others. On Ray, ``out`` must be a
folder every node sees (a shared file system) and every node needs the
binary at the same path.

Command line::

    python -m ibc_gym.sweep [--ray [ADDRESS]] [--workers N] [--ibc PATH] \\
        --out results/reproduce -- --quick --tasks cartpole

``ray`` (PyPI) is optional: it is imported only with ``--ray``.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Job", "SweepResult", "find_ibc", "plan", "to_run", "run_job", "sweep", "main"]


@dataclass(frozen=True)
class Job:
    """One job of the plan: its content hash, its JSON description, and the
    hash of the run it computes (jobs that differ only in label and study,
    such as Table 2's NF-iVAE and IBC at N = 5, share one run)."""

    hash: str
    job: dict
    run_hash: str = ""

    def describe(self) -> str:
        j = self.job
        return f"{j['task']} {j['label']} N={j['trajectories']} seed={j['seed']}"


@dataclass
class SweepResult:
    """What :func:`sweep` did."""

    planned: int
    executed: list[str] = field(default_factory=list)
    cached: list[str] = field(default_factory=list)
    #: Jobs whose run another job of the plan computes: not run here; the
    #: aggregation step (``ibc reproduce``) copies that job's outcome.
    shared: list[str] = field(default_factory=list)
    summary: str = ""


def find_ibc(ibc: str | os.PathLike | None = None) -> str:
    """The ``ibc`` binary: ``ibc`` if given, else ``$IBC_BIN``, else ``ibc``
    on ``PATH``."""
    candidate = ibc or os.environ.get("IBC_BIN") or shutil.which("ibc")
    if not candidate or not Path(candidate).exists():
        raise FileNotFoundError(
            "the ibc binary was not found: pass ibc=..., set IBC_BIN, or `cargo install --path agent`"
        )
    return str(candidate)


def plan(args: Sequence[str] = (), ibc: str | None = None) -> list[Job]:
    """The jobs ``ibc reproduce ARGS`` would run (``--plan``)."""
    out = subprocess.run(
        [find_ibc(ibc), "reproduce", "--plan", *args], check=True, capture_output=True, text=True
    )
    return [Job(d["hash"], d["job"], d.get("run_hash", "")) for d in map(json.loads, out.stdout.splitlines()) if d]


def is_cached(out: str | os.PathLike, job: Job) -> bool:
    """Whether ``job`` has a cache file that names it. The binary checks the
    file itself (truncated, corrupt or mismatched files run again)."""
    path = Path(out) / "jobs" / f"{job.hash}.json"
    try:
        return json.loads(path.read_text()).get("hash") == job.hash
    except (OSError, ValueError, AttributeError):
        return False


def to_run(jobs: Sequence[Job], out: str | os.PathLike) -> tuple[list[Job], list[Job]]:
    """Splits the jobs without a cache file into those to run and those
    whose run (``run_hash``) a cached job or an earlier job to run already
    computes; returns ``(run, shared)``."""
    cached = {j.hash for j in jobs if is_cached(out, j)}
    seen = {j.run_hash for j in jobs if j.hash in cached and j.run_hash}
    run: list[Job] = []
    shared: list[Job] = []
    for j in jobs:
        if j.hash in cached:
            continue
        if j.run_hash and j.run_hash in seen:
            shared.append(j)
        else:
            seen.add(j.run_hash)
            run.append(j)
    return run, shared


def run_job(job: Job, out: str | os.PathLike, ibc: str | None = None, threads: int = 1) -> str:
    """Runs one job into ``out``'s cache with the binary; returns its hash."""
    exe = find_ibc(ibc)
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(job.job, f)
        path = f.name
    try:
        subprocess.run(
            [exe, "reproduce", "--job", path, "--out", str(out), "--threads", str(threads), "--quiet"],
            check=True,
            capture_output=True,
            text=True,
        )
    except subprocess.CalledProcessError as e:
        raise RuntimeError(f"job {job.hash} ({job.describe()}) failed:\n{e.stderr}") from e
    finally:
        os.unlink(path)
    return job.hash


def _run_local(jobs: list[Job], out: str, ibc: str, workers: int) -> list[str]:
    # Each job is its own process; threads here only wait on them.
    with concurrent.futures.ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(lambda j: run_job(j, out, ibc), jobs))


def _run_ray(jobs: list[Job], out: str, ibc: str, address: str | None) -> list[str]:
    import ray  # optional dependency, imported only when asked for

    if not ray.is_initialized():
        ray.init(address=address)
    remote = ray.remote(num_cpus=1)(run_job)
    return ray.get([remote.remote(j, out, ibc) for j in jobs])


def sweep(
    args: Sequence[str] = (),
    out: str | os.PathLike = "results/reproduce",
    *,
    ibc: str | None = None,
    backend: str = "local",
    workers: int | None = None,
    ray_address: str | None = None,
    aggregate: bool = True,
) -> SweepResult:
    """Runs the plan of ``ibc reproduce ARGS`` into ``out``: the jobs without
    a cache file on ``backend`` (``"local"``: ``workers`` processes, default
    the CPU count; ``"ray"``: one task per job on the cluster at
    ``ray_address``), then, with ``aggregate``, ``ibc reproduce ARGS --out
    OUT`` to write results.csv, results.json, summary.md and the figures
    (every job then comes from the cache). A job whose run another job
    computes (same ``run_hash``) is not run: the aggregation copies that
    job's outcome into its cache file."""
    exe = find_ibc(ibc)
    out = str(out)
    jobs = plan(args, exe)
    result = SweepResult(planned=len(jobs))
    pending, shared = to_run(jobs, out)
    result.shared = [j.hash for j in shared]
    not_cached = {j.hash for j in pending + shared}
    result.cached = [j.hash for j in jobs if j.hash not in not_cached]
    if backend == "local":
        result.executed = _run_local(pending, out, exe, workers or os.cpu_count() or 1)
    elif backend == "ray":
        result.executed = _run_ray(pending, out, exe, ray_address)
    else:
        raise ValueError(f"unknown backend {backend!r} (local or ray)")
    if aggregate:
        done = subprocess.run(
            [exe, "reproduce", *args, "--out", out, "--quiet"], check=True, capture_output=True, text=True
        )
        result.summary = done.stdout
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m ibc_gym.sweep``: see the module docs."""
    p = argparse.ArgumentParser(prog="python -m ibc_gym.sweep", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="results/reproduce", help="results folder (shared by every node on Ray)")
    p.add_argument("--ibc", help="the ibc binary [default: $IBC_BIN or ibc on PATH]")
    p.add_argument("--workers", type=int, help="local worker processes [default: CPU count]")
    p.add_argument(
        "--ray",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help="run on Ray: ray.init(ADDRESS), or ray.init() (RAY_ADDRESS or a local Ray) without one",
    )
    p.add_argument("reproduce_args", nargs="*", help="arguments of `ibc reproduce` (after --)")
    a = p.parse_args(argv)
    result = sweep(
        a.reproduce_args,
        a.out,
        ibc=a.ibc,
        backend="local" if a.ray is None else "ray",
        workers=a.workers,
        ray_address=a.ray or None,
    )
    print(
        f"{result.planned} jobs: {len(result.executed)} ran, {len(result.cached)} cached,"
        f" {len(result.shared)} shared"
    )
    print(result.summary, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
