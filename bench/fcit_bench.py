"""FCIT side by side: the Rust implementation (ibc_agent::fcit, through the
release-built ``fcit_cli`` example) and the Python package fcit 1.2.0 on the
same inputs, in one run.

    cargo build --release -p ibc-agent --example fcit_cli
    python3 bench/fcit_bench.py [--sizes 2000 20000] [--markdown]

Python fcit is timed as shipped (joblib ``n_jobs=-1``: one worker process per
core) and with joblib's sequential backend (no process pool: the cost of its
trees alone). Rust is timed inside the process (JSON I/O excluded) on rayon's
default pool (every core) and on one thread. Each number is the median of
``--repeats`` runs (Python's pool: ``--pool-repeats``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import time
import warnings
from pathlib import Path

import joblib
import numpy as np
import sklearn
from fcit import fcit

ROOT = Path(__file__).resolve().parents[1]


def cli_path() -> Path:
    meta = subprocess.run(
        ["cargo", "metadata", "--format-version", "1", "--no-deps"], cwd=ROOT, check=True, capture_output=True, text=True
    )
    exe = Path(json.loads(meta.stdout)["target_directory"]) / "release" / "examples" / "fcit_cli"
    if not exe.exists():
        raise SystemExit(f"{exe} missing: cargo build --release -p ibc-agent --example fcit_cli")
    return exe


def cases(n: int, rng: np.random.Generator):
    """(name, x, y, z): a chain tested unconditionally, a collider conditionally."""
    x = rng.standard_normal((n, 1))
    z = x + rng.standard_normal((n, 1))
    y = z + rng.standard_normal((n, 1))
    yield "chain, x vs y", x, y, None
    x2, y2 = rng.standard_normal((n, 1)), rng.standard_normal((n, 1))
    z2 = x2 + y2 + 0.5 * rng.standard_normal((n, 1))
    yield "collider, x vs y given z", x2, y2, z2


def mat(a):
    return None if a is None else {"rows": a.shape[0], "cols": a.shape[1], "data": a.ravel().tolist()}


def time_python(x, y, z, repeats: int, sequential: bool) -> tuple[float, float]:
    times, p = [], float("nan")
    for _ in range(repeats):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t = time.perf_counter()
            if sequential:
                with joblib.parallel_backend("sequential"):
                    p = fcit.test(x, y, z)
            else:
                p = fcit.test(x, y, z)
            times.append(time.perf_counter() - t)
    return statistics.median(times), p


def time_rust(exe: Path, x, y, z, repeats: int, threads: int | None) -> tuple[float, float]:
    case = {"x": mat(x), "y": mat(y), "z": mat(z), "config": {"seed": 0}, "repeat": repeats}
    env = dict(os.environ)
    if threads:
        env["RAYON_NUM_THREADS"] = str(threads)
    out = subprocess.run([str(exe), "-"], input=json.dumps({"cases": [case]}), capture_output=True, text=True, check=True, env=env)
    r = json.loads(out.stdout)["results"][0]
    return statistics.median(r["seconds"]), r["outcome"]["p_value"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[2000, 20000])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--pool-repeats", type=int, default=1)
    ap.add_argument("--rust-repeats", type=int, default=10)
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()
    exe = cli_path()
    print(
        f"# {platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs, Python {platform.python_version()},"
        f" numpy {np.__version__}, scikit-learn {sklearn.__version__}, joblib {joblib.__version__}"
    )
    rows = []
    for n in args.sizes:
        rng = np.random.default_rng(n)
        for name, x, y, z in cases(n, rng):
            rs_all, p_rs = time_rust(exe, x, y, z, args.rust_repeats, None)
            rs_one, _ = time_rust(exe, x, y, z, args.rust_repeats, 1)
            py_seq, p_seq = time_python(x, y, z, args.repeats, sequential=True)
            py_pool, p_pool = time_python(x, y, z, args.pool_repeats, sequential=False)
            rows.append((n, name, rs_all, rs_one, py_seq, py_pool, p_rs, p_seq, p_pool))
            if not args.markdown:
                print(
                    f"n={n:6d} {name:26s} rust {rs_all * 1e3:8.1f} ms (1 thread {rs_one * 1e3:8.1f} ms)"
                    f"  python sequential {py_seq:7.2f} s ({py_seq / rs_all:6.0f}x)"
                    f"  python as shipped {py_pool:7.2f} s ({py_pool / rs_all:6.0f}x)"
                    f"  p: rust {p_rs:.2g} python {p_seq:.2g} / {p_pool:.2g}",
                    flush=True,
                )
    if args.markdown:
        print("| n | case | Rust, 2 threads | Rust, 1 thread | Python fcit, sequential | ratio | Python fcit as shipped (n_jobs=-1) | ratio | p (Rust / Python seq. / Python shipped) |")
        print("|---:|---|---:|---:|---:|---:|---:|---:|---|")
        for n, name, rs_all, rs_one, py_seq, py_pool, p_rs, p_seq, p_pool in rows:
            print(
                f"| {n} | {name} | {rs_all * 1e3:.1f} ms | {rs_one * 1e3:.1f} ms | {py_seq:.2f} s | {py_seq / rs_all:.0f}x"
                f" | {py_pool:.2f} s | {py_pool / rs_all:.0f}x | {p_rs:.2g} / {p_seq:.2g} / {p_pool:.2g} |"
            )


if __name__ == "__main__":
    main()
