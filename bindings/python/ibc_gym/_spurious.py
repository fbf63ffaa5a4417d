"""Parsing of the spurious-injection keyword arguments shared by every env."""

from __future__ import annotations

import json
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

#: The keyword arguments that configure the injection, with their meaning.
SPURIOUS_KWARGS = ("num_spurious", "source_dims", "train_mixing", "noise_std", "indicator", "copycat", "entangle")

#: The largest finite float32 (observations are float32).
F32_MAX = float(np.finfo(np.float32).max)

#: The keys of a ``copycat`` dict.
COPYCAT_KEYS = ("envs", "fill")

#: The keys of an ``entangle`` dict.
ENTANGLE_KEYS = ("seed",)


def entangle_config(entangle: Any) -> dict[str, Any] | None:
    """The Rust ``EntangleConfig`` of the ``entangle`` kwarg, or None for none.

    ``entangle`` is None or False (observations as they are), True (seed 0)
    or a dict ``{"seed": s}`` with an int ``0 <= s < 2**64``. Raises
    TypeError for values of the wrong type (or unknown keys) and ValueError
    for a seed out of range.
    """
    if entangle is None or entangle is False or (isinstance(entangle, np.bool_) and not entangle):
        return None
    if entangle is True or isinstance(entangle, np.bool_):
        return {"seed": 0}
    if not isinstance(entangle, Mapping):
        raise TypeError(
            f"entangle must be a bool, None or a dict with keys {list(ENTANGLE_KEYS)}, got {entangle!r} ({type(entangle)})"
        )
    unknown = sorted(str(k) for k in entangle if k not in ENTANGLE_KEYS)
    if unknown:
        raise TypeError(f"entangle got unknown keys {unknown}; expected some of {list(ENTANGLE_KEYS)}")
    seed = entangle.get("seed", 0)
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"entangle seed must be an int, got {seed!r} ({type(seed)})")
    if not 0 <= int(seed) < 2**64:
        raise ValueError(f"entangle seed must be a non-negative integer below 2**64, got {int(seed)}")
    return {"seed": int(seed)}


def copycat_config(copycat: Any) -> dict[str, Any] | None:
    """The Rust ``CopycatConfig`` of the ``copycat`` kwarg, or None for none.

    ``copycat`` is None or False (no previous-action dims), True (copy the
    previous action in every environment, fill 0.0) or a dict with ``envs``
    (the environment indices that copy, None for all; the others read
    ``fill``) and ``fill`` (the value right after reset, a finite float).
    Raises TypeError for values of the wrong type and ValueError for bad
    values.
    """
    if copycat is None or copycat is False or (isinstance(copycat, np.bool_) and not copycat):
        return None
    if copycat is True or isinstance(copycat, np.bool_):
        return {}
    if not isinstance(copycat, Mapping):
        raise TypeError(
            f"copycat must be a bool, None or a dict with keys {list(COPYCAT_KEYS)}, got {copycat!r} ({type(copycat)})"
        )
    unknown = sorted(str(k) for k in copycat if k not in COPYCAT_KEYS)
    if unknown:
        raise TypeError(f"copycat got unknown keys {unknown}; expected some of {list(COPYCAT_KEYS)}")
    cfg: dict[str, Any] = {}
    envs = copycat.get("envs")
    if envs is not None:
        if isinstance(envs, (str, bytes, Mapping)) or not isinstance(envs, (Sequence, np.ndarray)):
            raise TypeError(f"copycat envs must be a list of environment indices or None, got {envs!r}")
        out = []
        for e in envs:
            if isinstance(e, (bool, np.bool_)) or not isinstance(e, numbers.Integral):
                raise TypeError(f"copycat envs must hold ints, got {e!r} ({type(e)})")
            if not 0 <= int(e) < 2**32:
                raise ValueError(f"copycat envs must be environment indices in [0, 2**32), got {int(e)}")
            out.append(int(e))
        cfg["envs"] = out
    if "fill" in copycat:
        fill = copycat["fill"]
        if isinstance(fill, (bool, np.bool_)) or not isinstance(fill, numbers.Real):
            raise TypeError(f"copycat fill must be a float, got {fill!r} ({type(fill)})")
        fill = float(fill)
        if not abs(fill) <= F32_MAX:
            raise ValueError(f"copycat fill must be a finite float32 value, got {fill}")
        cfg["fill"] = fill
    return cfg


def check_env_index(env_index: Any) -> int | None:
    """Validates ``env_index``: None (the plain task) or a non-negative int."""
    if env_index is None:
        return None
    if isinstance(env_index, bool) or not isinstance(env_index, numbers.Integral):
        raise TypeError(f"env_index must be an int or None, got {env_index!r} ({type(env_index)})")
    env_index = int(env_index)
    if not 0 <= env_index < 2**32:
        raise ValueError(f"env_index must be a non-negative integer below 2**32, got {env_index}")
    return env_index


def spurious_json(
    env_index: int | None,
    num_spurious: int | None,
    source_dims: Sequence[int] | None,
    train_mixing: Sequence[Any] | None,
    noise_std: float | None,
    indicator: bool | None,
    copycat: Any = None,
    entangle: Any = None,
) -> str | None:
    """The JSON ``SpuriousConfig`` for the Rust core, or None for defaults.

    Raises ValueError when injection options are given without an
    ``env_index`` (they would silently do nothing) and TypeError for values
    of the wrong type.
    """
    copy_cfg = copycat_config(copycat)
    ent_cfg = entangle_config(entangle)
    given = {
        k: v
        for k, v in zip(
            SPURIOUS_KWARGS,
            (num_spurious, source_dims, train_mixing, noise_std, indicator, copy_cfg, ent_cfg),
            strict=True,
        )
        if v is not None
    }
    if not given:
        return None
    if env_index is None and ent_cfg is not None:
        raise ValueError(
            "entangle needs an env_index: the plain task (env_index=None) observes only the true state s, "
            "there is nothing to entangle it with"
        )
    if env_index is None:
        raise ValueError(
            f"spurious-injection options {sorted(given)} need an env_index; env_index=None is the plain task"
        )
    cfg: dict[str, Any] = {}
    if num_spurious is not None:
        if isinstance(num_spurious, bool) or not isinstance(num_spurious, numbers.Integral):
            raise TypeError(f"num_spurious must be an int, got {num_spurious!r}")
        if num_spurious < 0 or (num_spurious == 0 and copy_cfg is None):
            raise ValueError(f"num_spurious must be at least 1 (0 only with copycat), got {num_spurious}")
        cfg["num_spurious"] = int(num_spurious)
    if source_dims is not None:
        if isinstance(source_dims, (str, bytes, Mapping)) or not isinstance(source_dims, (Sequence, np.ndarray)):
            raise TypeError(f"source_dims must be a list of ints, got {source_dims!r}")
        for d in source_dims:
            if isinstance(d, (bool, np.bool_)) or not isinstance(d, numbers.Integral):
                raise TypeError(f"source_dims must hold ints, got {d!r} ({type(d)})")
        dims = [int(d) for d in source_dims]
        if any(d < 0 for d in dims):
            raise ValueError(f"source_dims must be non-negative, got {dims}")
        cfg["source_dims"] = dims
    if train_mixing is not None:
        mats = []
        for i, m in enumerate(train_mixing):
            arr = np.asarray(m, dtype=np.float64)
            if arr.ndim != 2:
                raise ValueError(f"train_mixing[{i}] must be a 2-d matrix, got shape {arr.shape}")
            if not (np.abs(arr) <= F32_MAX).all():
                raise ValueError(f"train_mixing[{i}] has a non-finite entry (or one past the float32 range)")
            mats.append(arr.reshape(-1).tolist())
        if not mats:
            raise ValueError("train_mixing must hold at least one matrix")
        cfg["train_mixing"] = mats
    if noise_std is not None:
        noise_std = float(noise_std)
        if not 0 <= noise_std <= F32_MAX:
            raise ValueError(f"noise_std must be finite (as a float32) and non-negative, got {noise_std}")
        cfg["noise_std"] = noise_std
    if indicator is not None:
        if not isinstance(indicator, (bool, np.bool_)):
            raise TypeError(f"indicator must be a bool, got {indicator!r}")
        cfg["indicator"] = bool(indicator)
    if copy_cfg is not None:
        cfg["copycat"] = copy_cfg
    if ent_cfg is not None:
        cfg["entangle"] = ent_cfg
    # Fields not given keep the Rust defaults (serde `default`), except the
    # mixing matrices, whose default shape follows num_spurious = 3.
    return json.dumps(cfg)


#: The message of ``true_cause_mask`` in entangled mode.
ENTANGLED_MASK_MESSAGE = (
    "true_cause_mask is undefined in entangled mode: every observation dim but the indicator mixes the "
    "true state with the injected dims (x' = [A @ x[:-1], e]); entangle_matrix holds A, and "
    "entangle_matrix.T @ obs[:-1] recovers the un-entangled dims, whose mask is [True] * len(s) + [False] * ..."
)


def mask_or_raise(core: Any) -> np.ndarray:
    """The core's true-cause mask; ValueError when the observation is entangled."""
    if core.entangle_matrix() is not None:
        raise ValueError(ENTANGLED_MASK_MESSAGE)
    return np.asarray(core.true_cause_mask(), dtype=bool)


def read_only_matrix(core: Any) -> np.ndarray | None:
    """The core's entangling matrix as a read-only float64 copy, or None."""
    a = core.entangle_matrix()
    if a is None:
        return None
    a = np.array(a, dtype=np.float64)
    a.flags.writeable = False
    return a
