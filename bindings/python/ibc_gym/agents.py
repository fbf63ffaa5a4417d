"""The learners from Python: BC, BC+IRMv1, CCIL and IBC trained in the
notebook, policy files loaded and saved, and policies acting in any
gymnasium loop.

    import gymnasium as gym
    from ibc_gym import agents

    policy = agents.train("bc", "CartPole-v1", trajectories=10, envs=[0, 1], seed=0)
    env = gym.make(policy.env_spec, env_index=3)          # an unseen environment
    obs, _ = env.reset(seed=0)
    obs, reward, terminated, truncated, _ = env.step(policy(obs))
    returns = agents.evaluate(policy, env_indices="2..21", episodes=10)

Training is the ``ibc train`` command's code path: the same arguments give
the same weights and the same policy file, which either side loads.
Training runs without the GIL on a worker thread; Ctrl-C stops it at the
next update (nothing is returned or written) and ``progress`` sees its
stages. Policies are plain callables: one observation gives an int, a batch
``(n, obs_dim)`` an int64 array.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, Union

import numpy as np

from . import _core

Policy = _core.Policy
"""A trained policy (a policy file in memory); see ``_core.Policy``."""

METHODS = ("bc", "bc-irm", "ccil", "ibc", "ibc-inv", "icp", "vrex")
"""The learners ``train`` knows."""

EnvIndices = Union[int, str, Iterable[int], None]
ProgressCallback = Callable[[str, int, int], Any]

__all__ = ["METHODS", "Policy", "evaluate", "env_list", "train"]


def _task(task: str) -> str:
    """A task as the Rust side parses it: ``ibc_gym/CartPole-v1`` loses its
    namespace; ``CartPole-v1`` and ``cartpole`` stay."""
    if not isinstance(task, str):
        raise TypeError(f"task must be a string such as 'CartPole-v1', got {type(task).__name__}")
    return task.removeprefix("ibc_gym/").removeprefix("ibc_gym:ibc_gym/")


def env_list(envs: EnvIndices) -> list[int]:
    """Environment indices from an int, a sequence of ints, or text such as
    ``"2..21"`` or ``"0,1,3"`` (the ``ibc eval --env-index`` syntax)."""
    if envs is None:
        return []
    if isinstance(envs, str):
        return _core.parse_env_list(envs)
    if isinstance(envs, (bool, np.bool_)):
        raise TypeError("environment indices must be ints, got a bool")
    if isinstance(envs, (int, np.integer)):
        return [_index(envs)]
    return [_index(e) for e in envs]


def _index(e: Any) -> int:
    if isinstance(e, (bool, np.bool_)) or not isinstance(e, (int, np.integer)):
        raise TypeError(f"environment indices must be ints, got {e!r}")
    if not 0 <= int(e) < 2**32:
        raise ValueError(f"environment index {e} is not in [0, 2**32)")
    return int(e)


def _config_json(config: Union[Mapping[str, Any], str, os.PathLike, None]) -> str | None:
    """The method's configuration as JSON text: a dict of any of its fields,
    or a JSON file."""
    if config is None:
        return None
    if isinstance(config, Mapping):
        return json.dumps(dict(config))
    if isinstance(config, (str, os.PathLike)):
        path = Path(config)
        try:
            return path.read_text()
        except OSError as e:
            raise OSError(f"{path}: cannot read the configuration: {e}") from e
    raise TypeError(f"config must be a dict or a path to a JSON file, got {type(config).__name__}")


def _dataset_dir(dataset: Any) -> str:
    """The ``data`` folder of a Minari dataset given as a dataset, an id or
    a folder."""
    storage = getattr(dataset, "storage", None)
    if storage is not None and hasattr(storage, "data_path"):
        return str(storage.data_path)
    if isinstance(dataset, (str, os.PathLike)):
        path = Path(dataset)
        if path.is_dir():
            return str(path / "data" if (path / "data").is_dir() else path)
        if isinstance(dataset, str):
            import minari

            return str(minari.load_dataset(dataset).storage.data_path)
        raise FileNotFoundError(f"{path}: no such dataset folder")
    raise TypeError(
        "datasets must be Minari datasets, their ids or folders, or a table "
        f"{{'observations', 'actions', 'env'}}; got {type(dataset).__name__}"
    )


def _table(datasets: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """A table of demonstrations (a dict with ``observations``, ``actions``
    and ``env``, or a 3-tuple of arrays) as float32, int64 and int64 arrays;
    None for anything else."""
    if isinstance(datasets, Mapping):
        missing = [k for k in ("observations", "actions", "env") if k not in datasets]
        if missing:
            raise ValueError(f"a table of demonstrations needs the keys observations, actions and env; missing {missing}")
        obs, actions, env = datasets["observations"], datasets["actions"], datasets["env"]
    elif isinstance(datasets, tuple) and len(datasets) == 3 and all(isinstance(x, np.ndarray) for x in datasets):
        obs, actions, env = datasets
    else:
        return None
    obs, actions, env = np.asarray(obs), np.asarray(actions), np.asarray(env)
    if obs.dtype.kind != "f":
        raise TypeError(f"observations must be floating point, got dtype {obs.dtype}")
    for name, column in (("actions", actions), ("env", env)):
        if column.dtype.kind not in "iu":
            raise TypeError(f"{name} must be integers, got dtype {column.dtype}")
        if column.ndim != 1:
            raise ValueError(f"{name} must be one-dimensional, got shape {column.shape}")
    if obs.ndim != 2:
        raise ValueError(f"observations must be a (rows, obs_dim) array, got shape {obs.shape}")
    return (
        np.ascontiguousarray(obs, dtype=np.float32),
        np.ascontiguousarray(actions, dtype=np.int64),
        np.ascontiguousarray(env, dtype=np.int64),
    )


def _print_progress(stage: str, done: int, total: int) -> None:
    """A one-line progress display on stderr, redrawn in place."""
    width = 30
    filled = width * done // total if total else width
    end = "\n" if done >= total else ""
    print(f"\r{stage:<34} [{'#' * filled}{'.' * (width - filled)}] {done}/{total}", end=end, file=sys.stderr, flush=True)


def train(
    method: str,
    task: str,
    *,
    trajectories: int = 10,
    envs: EnvIndices = (0, 1),
    demos: str = "shared",
    config: Union[Mapping[str, Any], str, os.PathLike, None] = None,
    seed: int | None = 0,
    datasets: Any = None,
    demo_seed: int = 0,
    spurious: Mapping[str, Any] | None = None,
    plain: bool = False,
    updates: int | None = None,
    selection_env: int | None = None,
    out: Union[str, os.PathLike, None] = None,
    progress: Union[ProgressCallback, bool, None] = None,
) -> Policy:
    """Trains ``method`` (bc, bc-irm, ccil, ibc, ibc-inv, icp, vrex) on expert demonstrations of
    ``task`` and returns the policy; what ``ibc train`` does with the same
    arguments, to the bit.

    - ``trajectories``: episodes per training environment (the first N of
      each environment's demonstrations).
    - ``envs``: the training environments (ints, or text such as ``"0,1"``).
    - ``demos``: ``"shared"`` (every training environment gets the same
      expert episodes, reset with ``demo_seed + i``) or ``"distinct"``
      (environment at position p resets with ``demo_seed + p * N + i``).
    - ``config``: any of the method's fields as a dict or a JSON file (the
      ``config`` of any policy file shows them all); unknown fields are a
      ValueError.
    - ``seed``: every seed of the method (None keeps the config's).
    - ``datasets``: instead of generated demonstrations, Minari datasets
      (datasets, ids or folders, one per training environment, as ``ibc
      collect`` writes them), or a table: a dict with ``observations``
      ``(rows, obs_dim)``, ``actions`` and ``env`` (each row's environment
      index), e.g. what ``ibc_gym.benchmark.demonstrations`` returns; a
      table is used whole and its labels are the training environments.
    - ``spurious``: the injection scheme of generated demonstrations (a dict
      of SpuriousConfig's fields; see ``gymnasium.make(..., spurious=...)``).
    - ``plain``: train on the plain task (the oracle).
    - ``updates``: Adam updates of the policy (IBC: of its phase-3 policy).
    - ``selection_env``: where CCIL selects its graph (default 3).
    - ``out``: also write the policy file there (atomically; nothing is
      written if training fails or is interrupted).
    - ``progress``: ``True`` for a progress line on stderr, or a callable
      ``progress(stage, done, total)`` called from this thread; an exception
      it raises stops training and propagates.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}: one of {', '.join(METHODS)}")
    if isinstance(trajectories, bool) or not isinstance(trajectories, (int, np.integer)):
        raise TypeError(f"trajectories must be an int, got {trajectories!r}")
    if trajectories < 1:
        raise ValueError(f"trajectories must be at least 1, got {trajectories}")
    if demos not in ("shared", "distinct"):
        raise ValueError(f"demos must be 'shared' or 'distinct', got {demos!r}")
    table = _table(datasets) if datasets is not None else None
    dataset_dirs = None
    if datasets is not None and table is None:
        items = [datasets] if isinstance(datasets, (str, os.PathLike)) or hasattr(datasets, "storage") else list(datasets)
        dataset_dirs = [_dataset_dir(d) for d in items]
        if demos != "shared" or demo_seed != 0:
            raise ValueError("demos and demo_seed shape generated demonstrations; datasets carry their own")
    if progress is True:
        progress = _print_progress
    elif progress is False:
        progress = None
    elif progress is not None and not callable(progress):
        raise TypeError("progress must be True, False, None or a callable(stage, done, total)")
    if spurious is not None and not isinstance(spurious, Mapping):
        raise TypeError(f"spurious must be a dict of SpuriousConfig fields, got {type(spurious).__name__}")
    command = f"ibc_gym.agents.train({method!r}, {task!r}, trajectories={trajectories}, seed={seed})"
    return _core.train(
        method,
        _task(task),
        trajectories=int(trajectories),
        envs=env_list(envs),
        plain=bool(plain),
        demos=demos,
        demo_seed=int(demo_seed),
        spurious=None if spurious is None else json.dumps(dict(spurious)),
        config=_config_json(config),
        seed=None if seed is None else int(seed),
        updates=None if updates is None else int(updates),
        selection_env=selection_env,
        dataset_dirs=dataset_dirs,
        table=table,
        out=None if out is None else os.fspath(out),
        command=command,
        progress=progress,
    )


def evaluate(
    policy: Policy,
    env_indices: EnvIndices = None,
    episodes: int = 100,
    seed: int = 0,
) -> dict[int | None, np.ndarray]:
    """Native evaluation of ``policy``: ``episodes`` episodes in each of
    ``env_indices`` (ints or text such as ``"2..21"``; None: the policy's own
    environment, its first training environment or the plain task), episode
    ``i`` reset with ``seed + i``, in parallel and deterministic. Returns
    each environment's returns, in episode order.

    For any other callable, play it in ``gymnasium.make(policy.env_spec,
    env_index=e)`` yourself, or score it with ``ibc_gym.benchmark.score``.
    """
    if not isinstance(policy, Policy):
        raise TypeError(
            "evaluate runs a Policy natively; score any other callable with ibc_gym.benchmark.score"
        )
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be a positive int, got {episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    indices: list[int | None] = [None] if env_indices is None else list(env_list(env_indices))
    if not indices:
        raise ValueError("no environment to evaluate in")
    return dict(policy.evaluate(indices, int(episodes), int(seed)))
