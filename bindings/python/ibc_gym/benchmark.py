"""Scoring an outside method on exactly the cells ``ibc reproduce`` reports.

A cell is (task, protocol, profile, N, seed). ``demonstrations`` gives the
cell's training data, the rows the project's learners train on;
``score`` plays any policy in the cell's environments (the training ones,
then the unseen ones: env 3 in the paper's protocol, the panel 2..21 in the
panel protocol) with the cell's evaluation seeds and episodes, and
normalizes with the plan's expert and random references. The result has the
per-environment table, the panel mean, the worst environment and the
normalized scores that RESULTS.md reports, so a method of yours lands in
the same table as ours, comparable cell by cell:

    import torch
    from ibc_gym import benchmark

    data = benchmark.demonstrations("CartPole-v1", "panel", trajectories=5, seed=0)
    model = fit_my_model(data["observations"], data["actions"], data["env"])

    def act(obs):                      # a batch (rows, obs_dim), float32
        with torch.no_grad():
            return model(torch.from_numpy(obs)).argmax(1).numpy()

    card = benchmark.score(act, "CartPole-v1", "panel", trajectories=5, seed=0)
    card["panel"]["mean"], card["panel"]["worst"], card["envs"][0]

Profiles: ``"full"`` (default) is what RESULTS.md's full-protocol tables
use (paper: 100 episodes per environment; panel: 30), ``"quick"`` the
CI-sized plan (20; 10). The policy sees only observations: nothing of it
interacts with an evaluation environment before it is scored there.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from typing import Any, Union

import gymnasium as gym
import numpy as np

from . import _core
from .agents import Policy, _task, env_list

PROTOCOLS = ("paper", "panel")
PROFILES = ("quick", "full")

__all__ = ["PROFILES", "PROTOCOLS", "demonstrations", "score"]


def _cell(
    protocol: str,
    profile: str,
    trajectories: Any,
    seed: Any,
    panel: Union[str, Iterable[int], None],
    train_envs: int | None,
) -> str:
    """The cell's arguments, checked, as the JSON the native side reads."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}: 'paper' or 'panel'")
    if profile not in PROFILES:
        raise ValueError(f"unknown profile {profile!r}: 'quick' or 'full'")
    for name, value in (("trajectories", trajectories), ("seed", seed)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise TypeError(f"{name} must be an int, got {value!r}")
    if trajectories < 1:
        raise ValueError(f"trajectories must be at least 1, got {trajectories}")
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    if train_envs is not None and (isinstance(train_envs, bool) or not isinstance(train_envs, (int, np.integer))):
        raise TypeError(f"train_envs must be an int, got {train_envs!r}")
    return json.dumps(
        {
            "protocol": protocol,
            "profile": profile,
            "trajectories": int(trajectories),
            "seed": int(seed),
            "panel": None if panel is None else env_list(panel),
            "train_envs": None if train_envs is None else int(train_envs),
        }
    )


def score(
    policy: Union[Policy, Callable[[np.ndarray], Any]],
    task: str,
    protocol: str = "paper",
    *,
    trajectories: int,
    seed: int = 0,
    profile: str = "full",
    panel: Union[str, Iterable[int], None] = None,
    train_envs: int | None = None,
) -> dict[str, Any]:
    """Scores ``policy`` on the cell (``task``, ``protocol``, ``profile``,
    N = ``trajectories``, ``seed``).

    ``policy`` is an ``ibc_gym.agents.Policy`` (scored natively, in
    parallel) or any callable: at every step it receives the observations
    of the episodes still running, a float32 array ``(rows, obs_dim)``, and
    returns ``rows`` integer actions (anything numpy reads as ints). It
    must act on each row alone (the batch shrinks as episodes end).
    ``panel`` and ``train_envs`` replace the panel protocol's defaults
    (panel 2..21, 2 training environments), as ``ibc reproduce --panel``
    and ``--train-envs`` do.

    Returns a dict:

    - ``envs``: one entry per environment, training ones first, with
      ``env_index``, ``role`` ("training" or "unseen"), ``mean``, ``std``,
      ``normalized`` and every episode's ``returns``;
    - ``panel``: over the unseen environments, ``mean``, ``std``, ``worst``
      (``env_index``, ``mean``), ``share_at_threshold`` (the share at or
      above 0.9 normalized) and each environment's mean and normalized mean;
    - ``training_mean``, ``references`` (``expert``, ``random``),
      ``train_envs``, ``unseen_envs``, ``eval_episodes``, ``eval_seed``, and
      ``cell`` (the arguments).

    An exception of ``policy`` stops the scoring and propagates; an action
    outside the action space is a ValueError.
    """
    return _core.score(policy, _task(task), _cell(protocol, profile, trajectories, seed, panel, train_envs))


def demonstrations(
    task: str,
    protocol: str = "paper",
    trajectories: int = 10,
    seed: int = 0,
    *,
    profile: str = "full",
    panel: Union[str, Iterable[int], None] = None,
    train_envs: int | None = None,
) -> dict[str, Any]:
    """The training data of the cell (``task``, ``protocol``, N =
    ``trajectories``, ``seed``): the shipped expert's episodes in every
    training environment, exactly the rows the project's learners train on
    in that cell (shared episodes in the paper's protocol, each
    environment its own in the panel protocol).

    Returns a dict: ``observations`` (float32, ``(rows, obs_dim)``),
    ``actions`` (int64), ``env`` (each row's environment index), ``episode``
    (each row's episode within its environment), ``env_indices``,
    ``trajectories``, ``env_spec`` (the gymnasium ``EnvSpec`` of the first
    training environment) and ``eval_seed``. The dict is also a table
    ``ibc_gym.agents.train(..., datasets=...)`` takes.
    """
    data = _core.demonstrations(_task(task), _cell(protocol, profile, trajectories, seed, panel, train_envs))
    data["env_spec"] = gym.envs.registration.EnvSpec.from_json(data.pop("env_spec_json"))
    return data

