"""Parsing of the spurious-injection keyword arguments shared by every env."""

from __future__ import annotations

import json
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

#: The keyword arguments that configure the injection, with their meaning.
SPURIOUS_KWARGS = ("num_spurious", "source_dims", "train_mixing", "noise_std", "indicator")


def check_env_index(env_index: Any) -> int | None:
    """Validates ``env_index``: None (the plain task) or a non-negative int."""
    if env_index is None:
        return None
    if isinstance(env_index, bool) or not isinstance(env_index, numbers.Integral):
        raise TypeError(f"env_index must be an int or None, got {env_index!r} ({type(env_index)})")
    env_index = int(env_index)
    if env_index < 0:
        raise ValueError(f"env_index must be a non-negative integer, got {env_index}")
    return env_index


def spurious_json(
    env_index: int | None,
    num_spurious: int | None,
    source_dims: Sequence[int] | None,
    train_mixing: Sequence[Any] | None,
    noise_std: float | None,
    indicator: bool | None,
) -> str | None:
    """The JSON ``SpuriousConfig`` for the Rust core, or None for defaults.

    Raises ValueError when injection options are given without an
    ``env_index`` (they would silently do nothing) and TypeError for values
    of the wrong type.
    """
    given = {
        k: v
        for k, v in zip(
            SPURIOUS_KWARGS, (num_spurious, source_dims, train_mixing, noise_std, indicator), strict=True
        )
        if v is not None
    }
    if not given:
        return None
    if env_index is None:
        raise ValueError(
            f"spurious-injection options {sorted(given)} need an env_index; env_index=None is the plain task"
        )
    cfg: dict[str, Any] = {}
    if num_spurious is not None:
        if isinstance(num_spurious, bool) or not isinstance(num_spurious, numbers.Integral):
            raise TypeError(f"num_spurious must be an int, got {num_spurious!r}")
        if num_spurious < 1:
            raise ValueError(f"num_spurious must be at least 1, got {num_spurious}")
        cfg["num_spurious"] = int(num_spurious)
    if source_dims is not None:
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
            mats.append(arr.reshape(-1).tolist())
        if not mats:
            raise ValueError("train_mixing must hold at least one matrix")
        cfg["train_mixing"] = mats
    if noise_std is not None:
        noise_std = float(noise_std)
        if not (np.isfinite(noise_std) and noise_std >= 0):
            raise ValueError(f"noise_std must be finite and non-negative, got {noise_std}")
        cfg["noise_std"] = noise_std
    if indicator is not None:
        if not isinstance(indicator, (bool, np.bool_)):
            raise TypeError(f"indicator must be a bool, got {indicator!r}")
        cfg["indicator"] = bool(indicator)
    # Fields not given keep the Rust defaults (serde `default`), except the
    # mixing matrices, whose default shape follows num_spurious = 3.
    return json.dumps(cfg)
