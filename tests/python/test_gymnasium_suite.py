"""gymnasium's own test suite, on ibc_gym's envs and beside it on gymnasium's.

gymnasium's ``tests/`` folder at v1.4.0 (MIT) is not part of this
repository: CI puts it in ``../shared/gymnasium-tests`` beside the checkout
(``IBC_GYM_GYMNASIUM_SUITE`` may point elsewhere). Two pytest runs of the
same modules start side by side, one with ``gymnasium_suite_plugin``
substituting ibc_gym's envs for gymnasium's ``CartPole-v1``, ``Acrobot-v1``,
``LunarLander-v3`` and ``LunarLanderContinuous-v3`` (ids, vector entry points
and classes), one on gymnasium's own envs. The test fails when a test fails
on ibc_gym's envs that passes on gymnasium's (failures of both, such as
MuJoCo envs that are not installed, are not ours), or when the two runs did
not run the same tests.

A missing suite fails (CI has it); ``IBC_GYM_SKIP_GYMNASIUM_SUITE=1`` skips
this test on a machine without it. By hand, from the repository root::

    python -m pytest ../shared/gymnasium-tests/tests/test_core.py -p gymnasium_suite_plugin --ids=ibc_gym \\
        --rootdir=../shared/gymnasium-tests -p no:cacheprovider    # with PYTHONPATH=tests/python
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]

#: The suite's modules that run: every module that makes one of the four
#: substituted ids or classes or iterates over the registered envs (those
#: that cannot touch ibc_gym's envs, such as ``spaces/``, are left out), see
#: docs/python.md.
MODULES = (
    "test_core.py",
    "envs/test_action_dim_check.py",
    "envs/test_env_implementation.py",
    "envs/test_envs.py",
    "envs/test_rendering.py",
    "envs/registration",
    "utils",
    "vector",
    "wrappers",
)

#: Seconds either run may take.
TIMEOUT = 1500

#: Tests that fail on ibc_gym's envs by design, with the reason (also in
#: docs/python.md, "Deliberate differences"). They are left out of the
#: comparison and reported.
KNOWN_DIFFERENCES = {
    "tests/envs/test_rendering.py::test_pygame_selective_init":
        "rgb_array frames are drawn in Rust without pygame, so rendering one starts no pygame display "
        "(the test's point, that the audio mixer stays off, holds)",
}


def suite_root() -> Path:
    """Where gymnasium's test suite is: ``$IBC_GYM_GYMNASIUM_SUITE`` or ``<repo>/../shared/gymnasium-tests``."""
    return Path(os.environ.get("IBC_GYM_GYMNASIUM_SUITE", REPO.parent / "shared" / "gymnasium-tests")).resolve()


def _start(root: Path, ids: str, out: Path, ini: Path) -> subprocess.Popen:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(HERE), *filter(None, [env.get("PYTHONPATH")])])
    env["PYTHONDONTWRITEBYTECODE"] = "1"  # nothing written into the shared suite
    env.setdefault("SDL_VIDEODRIVER", "dummy")
    env.setdefault("SDL_AUDIODRIVER", "dummy")
    env.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    cmd = [
        sys.executable, "-m", "pytest", *(str(root / "tests" / m) for m in MODULES),
        "-p", "gymnasium_suite_plugin", f"--ids={ids}", f"--outcomes={out}",
        # Tests parametrized over other envs only (CarRacing-v3, Ant-v4, ...)
        # are left out of both runs: they cannot reach ibc_gym's.
        "--only-substituted",
        f"--rootdir={root}", "-c", str(ini), "-p", "no:cacheprovider", "-q", "--no-header", "-rN",
        # Modules whose optional dependencies (dill, moviepy, ...) are missing
        # fail to collect in both runs alike; the others run.
        "--continue-on-collection-errors",
    ]
    with open(out.with_suffix(".log"), "w") as log:
        return subprocess.Popen(cmd, cwd=out.parent, env=env, stdout=log, stderr=subprocess.STDOUT)


def _failed(outcomes: dict[str, str]) -> set[str]:
    return {node for node, outcome in outcomes.items() if outcome == "failed"}


def test_gymnasium_suite_fails_nowhere_on_our_envs_where_it_passes_on_gymnasiums(tmp_path):
    root = suite_root()
    if not (root / "tests" / "test_core.py").is_file():
        if os.environ.get("IBC_GYM_SKIP_GYMNASIUM_SUITE") == "1":
            pytest.skip(f"gymnasium's test suite not found at {root} (IBC_GYM_SKIP_GYMNASIUM_SUITE=1)")
        pytest.fail(
            f"gymnasium's test suite (its tests/ folder at v1.4.0) not found at {root}: CI copies it to "
            "../shared/gymnasium-tests beside the checkout; set IBC_GYM_GYMNASIUM_SUITE to its path, or "
            "IBC_GYM_SKIP_GYMNASIUM_SUITE=1 to skip this test"
        )
    ini = tmp_path / "pytest.ini"
    ini.write_text("[pytest]\n")
    runs = {}
    start = time.monotonic()
    for ids in ("ibc_gym", "gymnasium"):
        (tmp_path / ids).mkdir()
        out = tmp_path / ids / "outcomes.json"
        runs[ids] = (out, _start(root, ids, out, ini))
    results, substituted = {}, {}
    for ids, (out, proc) in runs.items():
        try:
            rc = proc.wait(timeout=TIMEOUT)
        except subprocess.TimeoutExpired:
            for _, other in runs.values():
                other.kill()
            pytest.fail(f"the suite on {ids}'s envs took more than {TIMEOUT} s")
        log = out.with_suffix(".log").read_text()
        # 0: all passed, 1: some failed; anything else is a broken run.
        assert rc in (0, 1) and out.is_file(), f"the run on {ids}'s envs ended with {rc}:\n{log[-4000:]}"
        data = json.loads(out.read_text())
        assert data["ids"] == ids
        results[ids] = data["outcomes"]
        substituted[ids] = data["substituted"]
    elapsed = time.monotonic() - start

    ours, theirs = results["ibc_gym"], results["gymnasium"]
    counts = {ids: {o: sum(1 for v in res.values() if v == o) for o in ("passed", "failed", "skipped", "collection error")}
              for ids, res in results.items()}
    print(f"gymnasium's suite ({len(MODULES)} modules, {elapsed:.0f} s): {counts}")
    assert len(ours) > 1000, f"too few tests ran on our envs: {counts}"
    assert set(ours) == set(theirs), (
        "the two runs ran different tests: "
        f"only ours {sorted(set(ours) - set(theirs))[:20]}, only gymnasium's {sorted(set(theirs) - set(ours))[:20]}"
    )
    assert set(substituted["ibc_gym"]) >= {"CartPole-v1", "Acrobot-v1", "LunarLander-v3", "LunarLanderContinuous-v3"}
    assert substituted["gymnasium"] == []
    for node, reason in KNOWN_DIFFERENCES.items():
        print(f"known difference, {node}: {ours.get(node)} on ours, {theirs.get(node)} on gymnasium's: {reason}")
    extra = sorted(_failed(ours) - _failed(theirs) - set(KNOWN_DIFFERENCES))
    assert not extra, (
        f"{len(extra)} tests of gymnasium's suite fail on ibc_gym's envs and pass on gymnasium's "
        f"({counts}):\n" + "\n".join(extra) + "\n\n" + (tmp_path / "ibc_gym" / "outcomes.log").read_text()[-8000:]
    )
