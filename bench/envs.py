#!/usr/bin/env python3
"""Side-by-side throughput of ibc_gym vs gymnasium vs envpool, on ONE core.

Measures env steps per second (num_envs x calls / s) for CartPole-v1,
Acrobot-v1 and LunarLander-v3 (random actions keep the lander awake until it
crashes, so resets are included at that rate; envpool only has
LunarLander-v2, the same rules before v3's fixes):

1. single env: ibc_gym unwrapped ``env.step(a)``, ibc_gym through
   ``gymnasium.make`` (TimeLimit/OrderEnforcing/PassiveEnvChecker),
   gymnasium's own env unwrapped and through ``make``. Precomputed random
   python-int actions; ``reset()`` on terminated/truncated counts as part of
   the loop.
2. vector env at num_envs 1, 16, 256: ibc_gym ``make_vec`` (num_threads=1,
   plus num_threads=2 at 256 on cores {0,1}), gymnasium's ``make_vec``
   (CartPole: its CartPoleVectorEnv; others: SyncVectorEnv) and envpool
   (num_threads=1). Precomputed numpy int64 action arrays.
3. Per-call overhead of the Python single env over the Rust step, given the
   criterion numbers: ``--rust-ns-cartpole X --rust-ns-acrobot Y``.

Each measurement: warm-up, calibration, then REPEATS runs of at least
MIN_TIME seconds each; the median is reported.

Usage: python bench/envs.py [--quick] [--markdown]
                            [--rust-ns-cartpole X] [--rust-ns-acrobot Y]
"""

from __future__ import annotations

import os

# Pin before importing anything that may start threads (numpy's bundled
# BLAS, envpool, rayon): threads inherit the affinity of their creator.
_ALL_CPUS = os.sched_getaffinity(0)
_ONE_CORE = {0} if 0 in _ALL_CPUS else {min(_ALL_CPUS)}
os.sched_setaffinity(0, _ONE_CORE)

import argparse  # noqa: E402
import gc  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
import warnings  # noqa: E402
from itertools import cycle, islice  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

try:
    import ibc_gym  # noqa: F401,E402
except Exception as e:  # pragma: no cover - setup problem
    sys.exit(f"cannot import ibc_gym ({e!r}); run `cd /work/main/bindings && pip install . -q`")

try:
    import envpool  # noqa: E402

    ENVPOOL_ERR = None
except Exception as e:  # pragma: no cover - depends on the machine
    envpool = None
    ENVPOOL_ERR = f"{type(e).__name__}: {e}"

perf_counter = time.perf_counter

TASKS = [("CartPole-v1", 2), ("Acrobot-v1", 3), ("LunarLander-v3", 4)]
# envpool's id for each task.
ENVPOOL_IDS = {"CartPole-v1": "CartPole-v1", "Acrobot-v1": "Acrobot-v1", "LunarLander-v3": "LunarLander-v2"}
BATCH_SIZES = [1, 16, 256]
N_ACTIONS_SINGLE = 1 << 16  # precomputed python-int actions, cycled
N_ACTIONS_VEC = 64  # precomputed action arrays, cycled


# ---------------------------------------------------------------------------
# timing
# ---------------------------------------------------------------------------
def _time_single(env, actions, n):
    step, reset = env.step, env.reset
    gc_was = gc.isenabled()
    gc.disable()
    try:
        t0 = perf_counter()
        for a in islice(cycle(actions), n):
            _, _, term, trunc, _ = step(a)
            if term or trunc:
                reset()
        return perf_counter() - t0
    finally:
        if gc_was:
            gc.enable()


def _time_vec(env, actions, n):
    step = env.step
    gc_was = gc.isenabled()
    gc.disable()
    try:
        t0 = perf_counter()
        for a in islice(cycle(actions), n):
            step(a)
        return perf_counter() - t0
    finally:
        if gc_was:
            gc.enable()


def measure(timer, env, actions, steps_per_call, repeats, min_time):
    """Median env-steps/s over `repeats` runs of >= min_time seconds each."""
    # warm-up + calibration: grow the call count until one run takes >= 0.05 s
    # (starting from 1 call: a 256-copy SyncVectorEnv of Acrobot takes ~25 ms a call),
    # then once more at that size so caches and allocator are warm.
    n = 1
    while True:
        dt = timer(env, actions, n)
        if dt >= 0.05:
            break
        n *= 8 if dt < 0.005 else 2
    dt = timer(env, actions, n)
    calls = max(1, int(n * min_time / dt * 1.1))
    rates = []
    for _ in range(repeats):
        dt = timer(env, actions, calls)
        rates.append(calls * steps_per_call / dt)
    return statistics.median(rates), rates


# ---------------------------------------------------------------------------
# environment builders
# ---------------------------------------------------------------------------
def single_actions(n_act, seed=0):
    rng = np.random.default_rng(seed)
    return [int(a) for a in rng.integers(0, n_act, N_ACTIONS_SINGLE)]


def vec_actions(n_act, num_envs, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.integers(0, n_act, num_envs).astype(np.int64) for _ in range(N_ACTIONS_VEC)]


def _gym_make(task):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Box2D's SWIG module warns on import
        return gym.make(task)


def make_single(impl, task):
    if impl == "ibc_gym unwrapped":
        env = gym.make(f"ibc_gym/{task}").unwrapped
    elif impl == "ibc_gym make":
        env = gym.make(f"ibc_gym/{task}")
    elif impl == "gymnasium unwrapped":
        env = _gym_make(task).unwrapped
    elif impl == "gymnasium make":
        env = _gym_make(task)
    else:
        raise ValueError(impl)
    env.reset(seed=0)
    return env


def make_vec(impl, task, n):
    if impl.startswith("ibc_gym make_vec"):
        threads = 2 if "threads=2" in impl else 1
        env = gym.make_vec(f"ibc_gym/{task}", num_envs=n, vectorization_mode="vector_entry_point",
                           num_threads=threads)
    elif impl.startswith("gymnasium make_vec"):
        mode = "vector_entry_point" if task == "CartPole-v1" else "sync"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Box2D's SWIG module warns on import
            env = gym.make_vec(task, num_envs=n, vectorization_mode=mode)
    elif impl == "envpool":
        if envpool is None:
            raise RuntimeError(f"envpool import failed: {ENVPOOL_ERR}")
        # envpool takes its seed at construction (reset(seed=) is ignored with a
        # warning) and casts its float64 Box bounds to float32 (another warning).
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = envpool.make_gymnasium(ENVPOOL_IDS[task], num_envs=n, batch_size=n, num_threads=1, seed=0)
            env.reset()
        return env
    else:
        raise ValueError(impl)
    env.reset(seed=0)
    return env


# ---------------------------------------------------------------------------
# reporting
# ---------------------------------------------------------------------------
def machine_info():
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    lines = [
        f"CPU: {cpu} ({os.cpu_count()} logical CPUs, allowed {sorted(_ALL_CPUS)}, pinned to {sorted(_ONE_CORE)})",
        f"Python {platform.python_version()} ({platform.python_implementation()}), {platform.platform()}",
        f"numpy {np.__version__}, gymnasium {gym.__version__}, "
        f"envpool {getattr(envpool, '__version__', 'n/a') if envpool else 'n/a (' + ENVPOOL_ERR + ')'}, "
        f"ibc_gym {getattr(ibc_gym, '__version__', '?')}",
    ]
    try:
        lines.append("load average: " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    except OSError:
        pass
    return lines


def fmt_rate(r):
    if r is None:
        return "n/a"
    if r >= 1e6:
        return f"{r / 1e6:.2f} M"
    if r >= 1e3:
        return f"{r / 1e3:.1f} k"
    return f"{r:.0f}"


def fmt_ratio(a, b):
    if a is None or b is None:
        return "n/a"
    return f"{a / b:.2f}x"


def spread(rates):
    if not rates or len(rates) < 2:
        return ""
    med = statistics.median(rates)
    return f"±{(max(rates) - min(rates)) / 2 / med * 100:.0f}%"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="2 repeats of >=0.1 s instead of 5 of >=0.3 s")
    p.add_argument("--markdown", action="store_true", help="print a markdown table")
    p.add_argument("--rust-ns-cartpole", type=float, default=None,
                   help="criterion ns/step of the Rust-native single CartPole env")
    p.add_argument("--rust-ns-acrobot", type=float, default=None,
                   help="criterion ns/step of the Rust-native single Acrobot env")
    p.add_argument("--tasks", nargs="+", default=[t for t, _ in TASKS], choices=[t for t, _ in TASKS],
                   help="tasks to measure (default: all)")
    p.add_argument("--rust-ns-lunar-lander", type=float, default=None,
                   help="criterion ns/step of the Rust-native single LunarLander env")
    p.add_argument("--num-envs", nargs="+", type=int, default=BATCH_SIZES,
                   help=f"vector sizes to measure (default: {BATCH_SIZES})")
    args = p.parse_args(argv)
    repeats, min_time = (2, 0.1) if args.quick else (5, 0.3)
    rust_ns = {"CartPole-v1": args.rust_ns_cartpole, "Acrobot-v1": args.rust_ns_acrobot,
               "LunarLander-v3": args.rust_ns_lunar_lander}

    t_start = perf_counter()
    for line in machine_info():
        print(line)
    print(f"timing: median of {repeats} runs of >= {min_time} s each, steps/s = num_envs x calls / s")
    if ENVPOOL_ERR:
        print(f"envpool unavailable: {ENVPOOL_ERR}")
    print(flush=True)

    # rows: (task, impl, num_envs, rate, rates, note)
    rows = []
    errors = []

    def run(task, impl, n, build, timer, actions, note=""):
        env = None
        try:
            env = build()
            rate, rates = measure(timer, env, actions, n, repeats, min_time)
        except Exception as e:
            msg = f"{task} / {impl} / num_envs={n}: {type(e).__name__}: {e}"
            errors.append((msg, traceback.format_exc()))
            print(f"  ERROR {msg}", flush=True)
            rate, rates = None, []
        finally:
            if env is not None:
                try:
                    env.close()
                except Exception:
                    pass
        rows.append((task, impl, n, rate, rates, note))
        print(f"  {task:12s} {impl:28s} n={n:<4d} {fmt_rate(rate):>10s} steps/s {spread(rates)}", flush=True)
        return rate

    single_impls = ["ibc_gym unwrapped", "ibc_gym make", "gymnasium unwrapped", "gymnasium make"]
    for task, n_act in TASKS:
        if task not in args.tasks:
            continue
        acts = single_actions(n_act)
        for impl in single_impls:
            run(task, impl, 1, lambda: make_single(impl, task), _time_single, acts, note="single")
        for n in args.num_envs:
            acts_v = vec_actions(n_act, n)
            for impl in ["ibc_gym make_vec", "gymnasium make_vec", "envpool"]:
                run(task, impl, n, lambda: make_vec(impl, task, n), _time_vec, acts_v, note="vec")
            if n == 256:
                two = {0, 1} & _ALL_CPUS
                if len(two) < 2:
                    print("  (skipping num_threads=2: cores 0 and 1 are not both available)")
                    rows.append((task, "ibc_gym make_vec threads=2", n, None, [], "vec2"))
                    continue
                # Rayon's pool is created in the constructor: widen affinity before it.
                os.sched_setaffinity(0, two)
                try:
                    run(task, "ibc_gym make_vec threads=2", n,
                        lambda: make_vec("ibc_gym make_vec threads=2", task, n), _time_vec, acts_v, note="vec2")
                finally:
                    os.sched_setaffinity(0, _ONE_CORE)

    # ------------------------------------------------------------------
    def lookup(task, impl, n, note):
        for r in rows:
            if r[0] == task and r[1] == impl and r[2] == n and r[5] == note:
                return r[3]
        return None

    table = []
    for task, impl, n, rate, rates, note in rows:
        if note == "single":
            ref_gym = lookup(task, "gymnasium unwrapped", 1, "single")
            ref_ep = None
            ep_txt = "–"
            nenv = "1 (single)"
        else:
            ref_gym = lookup(task, "gymnasium make_vec", n, "vec")
            ref_ep = lookup(task, "envpool", n, "vec")
            ep_txt = fmt_ratio(rate, ref_ep)
            nenv = str(n)
        impl_txt = impl
        if impl == "ibc_gym make_vec":
            impl_txt = "ibc_gym make_vec (1 thread)"
        elif impl == "ibc_gym make_vec threads=2":
            impl_txt = "ibc_gym make_vec (2 threads, cores {0,1})"
        elif impl == "gymnasium make_vec":
            impl_txt = ("gymnasium make_vec (CartPoleVectorEnv)" if task == "CartPole-v1"
                        else "gymnasium make_vec (SyncVectorEnv)")
        elif impl == "envpool":
            impl_txt = "envpool (num_threads=1)"
        table.append((task, impl_txt, nenv, fmt_rate(rate) + (f" {spread(rates)}" if rates else ""),
                      fmt_ratio(rate, ref_gym), ep_txt))

    print()
    if args.markdown:
        print("| task | implementation | num_envs | steps/s | ratio to gymnasium | ratio to envpool |")
        print("|---|---|---:|---:|---:|---:|")
        for r in table:
            print("| " + " | ".join(r) + " |")
    else:
        hdr = ("task", "implementation", "num_envs", "steps/s", "vs gymnasium", "vs envpool")
        widths = [max(len(str(x[i])) for x in table + [hdr]) for i in range(6)]
        print("  ".join(h.ljust(w) for h, w in zip(hdr, widths)))
        for r in table:
            print("  ".join(str(x).ljust(w) for x, w in zip(r, widths)))
    print()
    print("steps/s: median (± half the min-max spread across runs). Single-env ratios are to "
          "gymnasium unwrapped; vector ratios to the same task and num_envs. The 2-thread row "
          "uses two cores, every other row one.")

    # per-call overhead over the Rust step
    print()
    print("Per-step cost of the Python single env (ibc_gym unwrapped):")
    for task, _ in TASKS:
        rate = lookup(task, "ibc_gym unwrapped", 1, "single")
        if rate is None:
            print(f"  {task}: n/a")
            continue
        ns = 1e9 / rate
        if rust_ns[task] is not None:
            print(f"  {task}: {ns:.0f} ns/step; Rust-native {rust_ns[task]:.0f} ns/step -> "
                  f"Python overhead {ns - rust_ns[task]:.0f} ns/step")
        else:
            print(f"  {task}: {ns:.0f} ns/step (pass --rust-ns-{task.split('-')[0].lower()} "
                  "to subtract the criterion number)")

    if errors:
        print()
        print(f"{len(errors)} measurement(s) failed:")
        for msg, tb in errors:
            print(f"- {msg}")
            print("  " + tb.strip().replace("\n", "\n  "))
    print()
    print(f"total runtime {perf_counter() - t_start:.0f} s")
    return 1 if any("ibc_gym" in m for m, _ in errors) else 0


if __name__ == "__main__":
    sys.exit(main())
