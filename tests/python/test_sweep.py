"""ibc_gym.sweep: the jobs of ``ibc reproduce`` run from Python into the same
cache, then aggregated by the binary. The Ray backend is tested when ray is
installed (``pip install ray``: a local Ray on this machine), and without it
the backend must fail with ImportError."""

from __future__ import annotations

import csv
import importlib.util
import json
import os

import pytest

from ibc_gym import sweep
from helpers import cargo_test_executable

#: A CI-sized plan: the two reference lines, the oracle and BC, one N, one seed.
TINY = [
    "--tasks", "cartpole", "--methods", "bc", "--seeds", "0",
    "--trajectories", "1", "--updates", "50", "--episodes", "2",
]  # fmt: skip


@pytest.fixture(scope="module")
def ibc() -> str:
    """``$IBC_BIN`` if set, else builds the ``ibc`` binary and returns its path.

    Built by ``helpers.cargo_test_executable``, fresh after ``cargo test``.
    """
    if os.environ.get("IBC_BIN"):
        return os.environ["IBC_BIN"]
    return str(cargo_test_executable("bins", "ibc"))


def test_plan_is_the_binarys(ibc):
    jobs = sweep.plan(TINY, ibc)
    assert [j.job["label"] for j in jobs] == ["expert", "random", "bc-plain", "bc"]
    assert len({j.hash for j in jobs}) == 4
    assert all(len(j.hash) == 16 for j in jobs)


def test_local_sweep_fills_the_cache_resumes_and_aggregates(ibc, tmp_path):
    out = tmp_path / "out"
    first = sweep.sweep(TINY, out, ibc=ibc, workers=2)
    assert first.planned == 4 and len(first.executed) == 4 and first.cached == []
    rows = list(csv.DictReader((out / "results.csv").open()))
    # expert, random and the oracle on the plain task; BC in envs 0, 1 and 3.
    assert sorted((r["label"], r["role"]) for r in rows) == sorted(
        [("expert", "plain"), ("random", "plain"), ("bc-plain", "plain")]
        + [("bc", "training"), ("bc", "training"), ("bc", "unseen")]
    )
    assert (out / "figures" / "fig4-cartpole.svg").exists()
    assert (out / "summary.md").read_text().startswith("# ibc reproduce")

    # A finished sweep runs nothing; a lost job file runs that job alone,
    # and the binary's aggregation then finds everything cached.
    assert sweep.sweep(TINY, out, ibc=ibc).executed == []
    lost = first.executed[2]
    (out / "jobs" / f"{lost}.json").unlink()
    again = sweep.sweep(TINY, out, ibc=ibc, workers=2)
    assert again.executed == [lost]
    assert "0 ran, 4 cached" in again.summary
    assert list(csv.DictReader((out / "results.csv").open())) == rows


def test_jobs_of_one_run_are_run_once(ibc, tmp_path):
    # IBC's quick ablations at N = 5: Table 2's NF-iVAE variant and Fig. 5's
    # 8 latents (phase 1's default, dim(x)) are IBC's own configuration, so
    # those jobs differ from IBC's only in label and study.
    args = ["--tasks", "cartpole", "--methods", "ibc", "--seeds", "0", "--trajectories", "5", "--no-oracle"]
    jobs = sweep.plan(args, ibc)
    by_label = {j.job["label"]: j for j in jobs}
    copies = ["ibc/nf-ivae", "ibc/latent-8"]
    for label in copies:
        assert by_label[label].run_hash == by_label["ibc"].run_hash
        assert by_label[label].hash != by_label["ibc"].hash
    assert by_label["ibc/latent-4"].run_hash != by_label["ibc"].run_hash
    assert len({j.run_hash for j in jobs}) == len(jobs) - 2
    run, shared = sweep.to_run(jobs, tmp_path)
    assert sorted(j.job["label"] for j in shared) == sorted(copies)
    assert [j.hash for j in run] == [j.hash for j in jobs if j.job["label"] not in copies]
    # With IBC's job cached, the variants are still not run: the binary's
    # aggregation copies the cached outcome.
    (tmp_path / "jobs").mkdir()
    (tmp_path / "jobs" / f"{by_label['ibc'].hash}.json").write_text(json.dumps({"hash": by_label["ibc"].hash}))
    run, shared = sweep.to_run(jobs, tmp_path)
    assert sorted(j.job["label"] for j in shared) == sorted(copies)
    assert "ibc" not in [j.job["label"] for j in run] and len(run) == len(jobs) - 3


def test_truncated_job_file_is_rerun_by_the_binary(ibc, tmp_path):
    out = tmp_path / "out"
    jobs = sweep.plan(TINY, ibc)
    sweep.run_job(jobs[1], out, ibc)
    path = out / "jobs" / f"{jobs[1].hash}.json"
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    assert not sweep.is_cached(out, jobs[1])
    sweep.run_job(jobs[1], out, ibc)
    # Rerun from the same job: the same returns.
    assert json.loads(path.read_text())["outcome"]["scores"] == json.loads(text)["outcome"]["scores"]


@pytest.mark.skipif(importlib.util.find_spec("ray") is not None, reason="ray is installed")
def test_ray_backend_needs_ray(ibc, tmp_path):
    with pytest.raises(ImportError):
        sweep.sweep(TINY, tmp_path / "out", ibc=ibc, backend="ray")


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed")
def test_ray_backend_fills_the_same_cache_as_the_local_one(ibc, tmp_path):
    import ray

    local = tmp_path / "local"
    sweep.sweep(TINY, local, ibc=ibc, workers=2)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        out = tmp_path / "ray"
        result = sweep.sweep(TINY, out, ibc=ibc, backend="ray")
        assert result.planned == 4 and sorted(result.executed) == sorted(j.hash for j in sweep.plan(TINY, ibc))
        # The same job files (the cache is the binary's, whoever ran the job)
        # and the same results as the local backend.
        for job in result.executed:
            ray_job = json.loads((out / "jobs" / f"{job}.json").read_text())
            local_job = json.loads((local / "jobs" / f"{job}.json").read_text())
            assert ray_job["outcome"]["scores"] == local_job["outcome"]["scores"]
        assert (out / "results.csv").read_text() == (local / "results.csv").read_text()
        assert "0 ran, 4 cached" in result.summary
        # Resumes like the local backend: a finished sweep sends no task.
        assert sweep.sweep(TINY, out, ibc=ibc, backend="ray").executed == []
    finally:
        ray.shutdown()
