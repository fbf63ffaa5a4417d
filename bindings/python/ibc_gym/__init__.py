"""ibc_gym: multi-environment control tasks with spurious correlates.

Importing the package registers, in gymnasium's registry:

- ``ibc_gym/CartPole-v1`` (500 steps, threshold 475)
- ``ibc_gym/Acrobot-v1`` (500 steps, threshold -100)
- ``ibc_gym/LunarLander-v3`` and ``ibc_gym/LunarLanderContinuous-v3`` (1000
  steps, threshold 200; rapier2d physics following gymnasium's Box2D rules)

each with a native ``vector_entry_point``. ``gymnasium.make(id)`` is the
plain task, bit for bit with gymnasium's; ``gymnasium.make(id, env_index=e)``
is environment ``e`` with spurious dims injected (0 and 1 train, ``e >= 2``
unseen). ``gymnasium.make("ibc_gym:ibc_gym/CartPole-v1")`` imports the
package on the fly.

The learners are in ``ibc_gym.agents`` (train BC, BC+IRMv1, CCIL and IBC,
load policy files, act, evaluate) and ``ibc_gym.benchmark`` (score any
method on the exact cells ``ibc reproduce`` reports).
"""

from __future__ import annotations

import gymnasium as gym

from . import _core
from .envs import AcrobotEnv, CartPoleEnv, LunarLanderContinuousEnv, LunarLanderEnv, RustEnv
from .vector import (
    AcrobotVectorEnv,
    CartPoleVectorEnv,
    LunarLanderContinuousVectorEnv,
    LunarLanderVectorEnv,
    RustVectorEnv,
)

__version__ = _core.__version__

__all__ = [
    "AcrobotEnv",
    "AcrobotVectorEnv",
    "CartPoleEnv",
    "CartPoleVectorEnv",
    "LunarLanderContinuousEnv",
    "LunarLanderContinuousVectorEnv",
    "LunarLanderEnv",
    "LunarLanderVectorEnv",
    "RustEnv",
    "RustVectorEnv",
    "unseen_mixing",
]

_REGISTRATIONS = [
    ("ibc_gym/CartPole-v1", "ibc_gym.envs:CartPoleEnv", "ibc_gym.vector:CartPoleVectorEnv", 500, 475.0),
    ("ibc_gym/Acrobot-v1", "ibc_gym.envs:AcrobotEnv", "ibc_gym.vector:AcrobotVectorEnv", 500, -100.0),
    ("ibc_gym/LunarLander-v3", "ibc_gym.envs:LunarLanderEnv", "ibc_gym.vector:LunarLanderVectorEnv", 1000, 200.0),
    ("ibc_gym/LunarLanderContinuous-v3", "ibc_gym.envs:LunarLanderContinuousEnv",
     "ibc_gym.vector:LunarLanderContinuousVectorEnv", 1000, 200.0),
]


def unseen_mixing(task: str, env_index: int, d: int = 3, k: int = 3):
    """The mixing matrix (``d x k``) of unseen environment ``env_index``.

    Raises TypeError for arguments that are not ints and ValueError for an
    unknown task, an ``env_index`` outside [0, 2**32) or ``not 1 <= k <= d``.
    """
    import numbers

    import numpy as np

    from ._spurious import check_env_index

    if env_index is None:
        raise TypeError("env_index must be an int, got None")
    env_index = check_env_index(env_index)
    for name, v in (("d", d), ("k", k)):
        if isinstance(v, bool) or not isinstance(v, numbers.Integral):
            raise TypeError(f"{name} must be an int, got {v!r} ({type(v)})")
        if not 1 <= int(v) <= 1024:
            raise ValueError(f"{name} must be in [1, 1024], got {int(v)}")
    d, k = int(d), int(k)
    return np.asarray(_core.unseen_mixing(task, env_index, d, k)).reshape(d, k)


def _register() -> None:
    for env_id, entry, vector_entry, steps, threshold in _REGISTRATIONS:
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=entry,
            vector_entry_point=vector_entry,
            max_episode_steps=steps,
            reward_threshold=threshold,
        )


_register()
