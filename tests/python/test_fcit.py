"""FCIT in Rust (``ibc_agent::fcit``) against the Python package ``fcit`` 1.2.0.

The Rust side runs through the ``fcit_cli`` example of ibc-agent (JSON in,
JSON out). Two comparisons on a battery of synthetic cases (independent,
chain, fork, collider; continuous and binary conditioning; n from 500 to
20000):

* replay: Python fcit runs sequentially (joblib's sequential backend) while
  every random draw it makes is recorded (``np.random.permutation`` as fcit
  calls it, and the ``ShuffleSplit`` splits of its cross-validation); the Rust
  test replays those draws (``fcit::test_with_draws``). Both must then reach
  the same decision at alpha 0.05 in at least 95% of the cases, and their
  per-split MSEs and p-values match to rounding except where scikit-learn
  breaks a tie between features at random (its trees visit features in a
  random order; the Rust trees take the lower feature index);
* own randomness: Rust draws from its own seed, Python from numpy's; the
  decisions must agree in at least 90% of the cases (two runs of the same
  test with independent randomness cannot do much better: under independence
  each rejects about 5% of the time on its own), and the false-positive rate
  of each under independence must lie in [0.01, 0.10].

fcit 1.2.0 (2018) still runs unmodified on the numpy and scikit-learn of
requirements-test.txt: nothing is patched; the harness only wraps its module
globals to record draws. ``FCIT_FULL=1`` runs a larger battery (results in
BENCHMARKS.md).
"""

from __future__ import annotations

import json
import os
import subprocess
import warnings

import joblib
import numpy as np
import pytest
from sklearn.model_selection import ShuffleSplit

import fcit.fcit as F
from helpers import cargo_test_executable

ALPHA = 0.05
NUM_PERM = 8
FULL = os.environ.get("FCIT_FULL") == "1"


# --- the Rust side -----------------------------------------------------------


@pytest.fixture(scope="module")
def fcit_cli() -> str:
    """Builds the ``fcit_cli`` example (``helpers.cargo_test_executable``, fresh
    after ``cargo test``) and returns its path."""
    return str(cargo_test_executable("examples", "fcit_cli"))


def mat(a: np.ndarray | None) -> dict | None:
    if a is None:
        return None
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    return {"rows": a.shape[0], "cols": a.shape[1], "data": a.ravel().tolist()}


def run_rust(exe: str, cases: list[dict]) -> list[dict]:
    out = subprocess.run([exe, "-"], input=json.dumps({"cases": cases}), capture_output=True, text=True, check=True)
    results = json.loads(out.stdout)["results"]
    for r in results:
        assert "error" not in r, r
    return [r["outcome"] for r in results]


# --- the Python side, recording its draws -----------------------------------


class _Random:
    """``np.random`` as fcit sees it: ``permutation`` records what it returns."""

    def __init__(self, rec: dict):
        self._rec = rec

    def __getattr__(self, name):
        return getattr(np.random, name)

    def permutation(self, n):
        p = np.random.permutation(n)
        if not self._rec["in_interleave"]:  # interleave's column orders only break ties
            self._rec["perms"].append(p)
        return p


class _Numpy:
    def __init__(self, rec: dict):
        self.random = _Random(rec)

    def __getattr__(self, name):
        return getattr(np, name)


def run_python(x, y, z, seed: int) -> tuple[float, np.ndarray, np.ndarray, dict]:
    """``fcit.test(x, y, z)`` run sequentially from ``np.random.seed(seed)``: (p, d0, d1, draws)."""
    rec = {"perms": [], "cv": [], "chosen": [], "in_interleave": False}

    class RecordingShuffleSplit(ShuffleSplit):
        def _iter_indices(self, X, y=None, groups=None):
            for train, test in super()._iter_indices(X, y, groups):
                rec["cv"].append((train, test))
                yield train, test

    interleave, cv_besttree = F.interleave, F.cv_besttree

    def recording_interleave(*a, **k):
        rec["in_interleave"] = True
        try:
            return interleave(*a, **k)
        finally:
            rec["in_interleave"] = False

    def recording_cv_besttree(*a, **k):
        clf = cv_besttree(*a, **k)
        rec["chosen"].append(clf.min_samples_split)
        return clf

    saved = (F.np, F.ShuffleSplit, F.interleave, F.cv_besttree)
    F.np, F.ShuffleSplit, F.interleave, F.cv_besttree = (
        _Numpy(rec),
        RecordingShuffleSplit,
        recording_interleave,
        recording_cv_besttree,
    )
    try:
        np.random.seed(seed)
        with joblib.parallel_backend("sequential"), warnings.catch_warnings():
            # A one-leaf tree's equal MSEs make scipy's t-test warn (and fcit return NaN).
            warnings.simplefilter("ignore", RuntimeWarning)
            p, d0, d1 = F.test(x, y, z, num_perm=NUM_PERM, plot_return=True)
    finally:
        F.np, F.ShuffleSplit, F.interleave, F.cv_besttree = saved
    conditional = z is not None
    perms = [p_.tolist() for p_ in rec["perms"]]
    # fcit draws: NUM_PERM data permutations; (unconditional) x_indep_y's
    # permutation; NUM_PERM reshuffles in obtain_error; 3 CV splits per model,
    # the full model's first (the reduced model's choice is never used).
    assert len(perms) == 2 * NUM_PERM + (0 if conditional else 1), len(perms)
    assert len(rec["cv"]) == 6
    draws = {
        "data_permutations": perms[:NUM_PERM],
        "cv_splits": [{"train": tr.tolist(), "test": te.tolist()} for tr, te in rec["cv"][:3]],
        "x_permutation": None if conditional else perms[NUM_PERM],
        "x_repermutations": [] if conditional else perms[NUM_PERM + 1 :],
    }
    return float(p), np.asarray(d0), np.asarray(d1), {"draws": draws, "chosen": rec["chosen"][0]}


# --- the battery ------------------------------------------------------------


def make_case(structure: str, z_kind: str, n: int, rng: np.random.Generator):
    """(x, y, z) columns for a structure; z binary or continuous."""
    e = lambda: rng.standard_normal(n)  # noqa: E731
    binary = z_kind == "binary"
    if structure == "independent":
        x, y = e(), e()
        z = (rng.random(n) < 0.5).astype(float) if binary else e()
    elif structure == "chain":  # x -> z -> y
        x = e()
        z = (x + 0.5 * e() > 0).astype(float) if binary else x + e()
        y = z + (0.5 if binary else 1.0) * e()
    elif structure == "fork":  # x <- z -> y
        z = (rng.random(n) < 0.5).astype(float) if binary else e()
        x = z + (0.5 if binary else 1.0) * e()
        y = z + (0.5 if binary else 1.0) * e()
    elif structure == "collider":  # x -> z <- y
        x, y = e(), e()
        z = (x + y + 0.5 * e() > 0).astype(float) if binary else x + y + 0.5 * e()
    else:
        raise ValueError(structure)
    return x[:, None], y[:, None], z[:, None]


def battery() -> list[tuple[str, str, int, bool, int]]:
    """(structure, z kind, n, conditional, seed) for every case."""
    structures = ("independent", "chain", "fork", "collider")
    cases = []
    sizes, seeds = ((500, 2000, 5000), range(3)) if FULL else ((500, 2000), range(1))
    for n in sizes:
        for seed in seeds:
            for s in structures:
                for zk in ("continuous", "binary"):
                    for cond in (False, True):
                        cases.append((s, zk, n, cond, seed))
    big = structures if FULL else ("chain", "collider")
    for s in big:
        for cond in ((False, True) if FULL else (True,)):
            cases.append((s, "continuous", 20000, cond, 0))
    return cases


def expected_dependent(structure: str, conditional: bool) -> bool:
    return {"independent": False, "chain": not conditional, "fork": not conditional, "collider": conditional}[
        structure
    ]


def rejects(p: float) -> bool:
    return bool(p < ALPHA)  # NaN (fcit's one-leaf case) does not reject


@pytest.fixture(scope="module")
def battery_results(fcit_cli):
    rows, replay, own = [], [], []
    for i, (s, zk, n, cond, seed) in enumerate(battery()):
        rng = np.random.default_rng([seed, n, i])
        x, y, z = make_case(s, zk, n, rng)
        zz = z if cond else None
        p, d0, d1, rec = run_python(x, y, zz, seed=10_000 + i)
        rows.append({"case": (s, zk, n, cond, seed), "p": p, "d0": d0, "d1": d1, "chosen": rec["chosen"]})
        base = {"x": mat(x), "y": mat(y), "z": mat(zz)}
        replay.append({**base, "draws": rec["draws"]})
        own.append({**base, "config": {"seed": i}})
    return rows, run_rust(fcit_cli, replay), run_rust(fcit_cli, own)


def test_replayed_draws_give_the_same_decisions_and_p_values(battery_results):
    rows, replay, _ = battery_results
    same, close, mse_exact, chosen_same = 0, 0, 0, 0
    report = []
    for row, out in zip(rows, replay):
        p_rs = out["p_value"]
        same += rejects(row["p"]) == rejects(p_rs)
        # When every MSE ratio is 1 up to rounding, fcit's t-test sees
        # rounding noise (p NaN, 0.5, ...); Rust's exact ratios give p = 1.
        if np.allclose(row["d0"] / row["d1"], 1.0, rtol=0, atol=1e-12):
            close += p_rs == 1.0
        else:
            close += abs(row["p"] - p_rs) <= 1e-9 + 1e-6 * row["p"]
        mse_exact += np.allclose(out["mse_full"], row["d1"], rtol=1e-9, atol=0) and np.allclose(
            out["mse_reduced"], row["d0"], rtol=1e-9, atol=0
        )
        chosen_same += out["chosen"] == row["chosen"] or (
            isinstance(row["chosen"], float) and out["chosen"] == pytest.approx(row["chosen"])
        )
        report.append(f"{row['case']}: python {row['p']:.6g}, rust {p_rs:.6g}, chosen {row['chosen']} {out['chosen']}")
    m = len(rows)
    print(f"\nreplay: {same}/{m} same decisions, {close}/{m} p-values equal, {mse_exact}/{m} MSEs equal")
    if os.environ.get("FCIT_VERBOSE") == "1":
        print("\n".join(report))
    assert same >= 0.95 * m, "\n".join(report)
    assert chosen_same >= 0.95 * m
    # Random tie-breaking in scikit-learn moves a few small nodes.
    assert close >= 0.8 * m, "\n".join(report)
    assert mse_exact >= 0.8 * m


def test_own_randomness_agrees_and_dependence_is_found(battery_results):
    rows, _, own = battery_results
    same = sum(rejects(r["p"]) == rejects(o["p_value"]) for r, o in zip(rows, own))
    m = len(rows)
    print(f"\nown randomness: {same}/{m} same decisions")
    assert same >= 0.9 * m
    # Where dependence is strong (n >= 2000), both find it.
    for r, o in zip(rows, own):
        s, zk, n, cond, _ = r["case"]
        if n >= 2000 and expected_dependent(s, cond):
            assert rejects(r["p"]) and rejects(o["p_value"]), r["case"]


def test_false_positive_rate_under_independence(fcit_cli):
    trials = 120 if FULL else 60
    n = 1000
    cases, py = [], []
    for t in range(trials):
        rng = np.random.default_rng([7, t])
        x, y = rng.standard_normal((n, 1)), rng.standard_normal((n, 1))
        z = [None, rng.standard_normal((n, 1)), (rng.random((n, 1)) < 0.5).astype(float)][t % 3]
        py.append(run_python(x, y, z, seed=20_000 + t)[0])
        cases.append({"x": mat(x), "y": mat(y), "z": mat(z), "config": {"seed": 1_000 + t}})
    rs = [o["p_value"] for o in run_rust(fcit_cli, cases)]
    fpr_py = np.mean([rejects(p) for p in py])
    fpr_rs = np.mean([rejects(p) for p in rs])
    print(f"\nfalse-positive rate at alpha {ALPHA}, n {n}, {trials} trials: python {fpr_py:.3f}, rust {fpr_rs:.3f}")
    assert 0.01 <= fpr_rs <= 0.10
    assert 0.01 <= fpr_py <= 0.10
