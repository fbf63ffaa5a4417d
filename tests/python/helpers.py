"""Helpers shared by the test modules (imported as ``helpers``)."""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np

#: Obs dims of the plain tasks.
BASE_DIM = {"CartPole-v1": 4, "Acrobot-v1": 6}
#: Number of discrete actions.
N_ACTIONS = {"CartPole-v1": 2, "Acrobot-v1": 3}
#: rgb_array frame shapes (gymnasium's).
FRAME_SHAPE = {"CartPole-v1": (400, 600, 3), "Acrobot-v1": (500, 500, 3)}


ROOT = Path(__file__).resolve().parents[2]


@functools.cache
def _cargo_test_artifacts() -> tuple[dict, ...]:
    """The compiler artifacts ``cargo test --no-run`` reports, asked once per
    session (see ``cargo_test_executable``)."""
    done = subprocess.run(
        [
            "cargo",
            "test",
            "--no-run",
            "-q",
            "--locked",
            "--workspace",
            "--exclude",
            "ibc-py",
            "--message-format",
            "json",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    messages = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    if done.returncode != 0:
        # The compiler's diagnostics are in the JSON on stdout, not on stderr.
        rendered = [m["message"].get("rendered") or "" for m in messages if m.get("reason") == "compiler-message"]
        raise AssertionError("cargo test --no-run failed:\n" + "".join(rendered) + done.stderr)
    return tuple(m for m in messages if m.get("reason") == "compiler-artifact")


def cargo_test_executable(kind: str, name: str) -> Path:
    """Returns the path of the workspace's ``name`` target, ``kind`` being
    ``"bins"`` or ``"examples"``, as ``cargo test --workspace --exclude
    ibc-py`` (scripts/test.sh) built it.

    Asks ``cargo test --no-run`` with the same package selection, which has
    just built every bin and example with the features the tests resolve, so
    this compiles nothing on CI. A ``cargo build --bins`` instead leaves the
    dev-dependencies out of feature resolution, which gives shared
    dependencies (burn among them) other features and recompiles them:
    about six minutes on a fresh CI clone. Run outside scripts/test.sh, it
    builds every test target of the workspace first.
    """
    target_kind = {"bins": "bin", "examples": "example"}[kind]
    for msg in _cargo_test_artifacts():
        target = msg.get("target", {})
        if (
            target.get("name") == name
            and target_kind in target.get("kind", [])
            # Not the target's unit-test harness, which has its name too.
            and not msg["profile"]["test"]
            and msg.get("executable")
        ):
            exe = Path(msg["executable"])
            assert exe.exists(), exe
            return exe
    raise AssertionError(f"cargo test --no-run built no {target_kind} named {name!r}")


def ibc(task: str) -> str:
    return "ibc_gym/" + task


def step_diff(ra: tuple, rb: tuple) -> str | None:
    """None if two ``step`` results are identical (values, dtypes and types), else a description."""
    oa, rwa, ta, tra, ia = ra
    ob, rwb, tb, trb, ib = rb
    if not isinstance(oa, np.ndarray) or oa.dtype != ob.dtype or oa.shape != ob.shape:
        return f"obs type/dtype/shape {type(oa)} {getattr(oa, 'dtype', None)} {getattr(oa, 'shape', None)} vs {ob.dtype} {ob.shape}"
    if not np.array_equal(oa, ob):
        return f"obs {oa!r} vs {ob!r}"
    if type(rwa) is not type(rwb) or rwa != rwb:
        return f"reward {rwa!r} ({type(rwa)}) vs {rwb!r} ({type(rwb)})"
    if type(ta) is not type(tb) or ta != tb:
        return f"terminated {ta!r} ({type(ta)}) vs {tb!r} ({type(tb)})"
    if type(tra) is not type(trb) or tra != trb:
        return f"truncated {tra!r} ({type(tra)}) vs {trb!r} ({type(trb)})"
    if ia != ib:
        return f"info {ia!r} vs {ib!r}"
    return None


def reset_diff(ra: tuple, rb: tuple) -> str | None:
    oa, ia = ra
    ob, ib = rb
    if not isinstance(oa, np.ndarray) or oa.dtype != ob.dtype or oa.shape != ob.shape:
        return f"reset obs type/dtype/shape {type(oa)} {getattr(oa, 'dtype', None)} vs {ob.dtype}"
    if not np.array_equal(oa, ob):
        return f"reset obs {oa!r} vs {ob!r}"
    if ia != ib:
        return f"reset info {ia!r} vs {ib!r}"
    return None


def rollout(env, actions, *, seed: int | None = None, autoreset: bool = True) -> list:
    """Steps ``env`` through ``actions``; on an episode end resets (unseeded) when ``autoreset``.

    Returns the list of records: ("reset", obs) and ("step", obs, reward, terminated, truncated).
    Observations are copied.
    """
    out: list = []
    if seed is not None:
        obs, _ = env.reset(seed=seed)
        out.append(("reset", np.array(obs, copy=True)))
    for a in actions:
        obs, r, te, tr, _ = env.step(a)
        out.append(("step", np.array(obs, copy=True), r, te, tr))
        if autoreset and (te or tr):
            obs, _ = env.reset()
            out.append(("reset", np.array(obs, copy=True)))
    return out


def records_diff(a: list, b: list) -> str | None:
    if len(a) != len(b):
        return f"length {len(a)} vs {len(b)}"
    for k, (x, y) in enumerate(zip(a, b)):
        if x[0] != y[0]:
            return f"record {k}: kind {x[0]} vs {y[0]}"
        if x[1].dtype != y[1].dtype or not np.array_equal(x[1], y[1]):
            return f"record {k}: obs {x[1]!r} vs {y[1]!r}"
        if x[0] == "step":
            for name, u, v in zip(("reward", "terminated", "truncated"), x[2:], y[2:]):
                if type(u) is not type(v) or u != v:
                    return f"record {k}: {name} {u!r} vs {v!r}"
    return None


def rng_state(env) -> dict:
    return env.unwrapped.np_random.bit_generator.state


def check_env_warnings(env) -> list[str]:
    """Runs gymnasium's ``check_env`` on ``env`` and returns the warning messages it gave."""
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    return [str(w.message) for w in caught]


def run_python(code: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """Runs ``code`` in a fresh interpreter (headless SDL), returning the completed process."""
    env = dict(os.environ)
    env.setdefault("SDL_VIDEODRIVER", "dummy")
    env.setdefault("SDL_AUDIODRIVER", "dummy")
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, env=env, cwd="/"
    )

