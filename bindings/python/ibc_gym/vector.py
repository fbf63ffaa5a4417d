"""Native vector environments: N copies stepped in one Rust call.

``gymnasium.make_vec("ibc_gym/CartPole-v1", num_envs=n)`` returns a
:class:`CartPoleVectorEnv`, identical to gymnasium's own
``CartPoleVectorEnv`` (one generator for the batch, NEXT_STEP autoreset,
float32 rewards). ``gymnasium.make_vec("ibc_gym/Acrobot-v1", ...)`` returns
an :class:`AcrobotVectorEnv`, identical to a ``SyncVectorEnv`` of single
envs (copy ``i`` seeded ``seed + i``). Both also support
``autoreset_mode=AutoresetMode.SAME_STEP`` and the spurious injection.
"""

from __future__ import annotations

import json
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import error
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core
from ._attributes import ATTRIBUTES, assign
from ._spurious import check_env_index, mask_or_raise, read_only_matrix, spurious_json
from .envs import (
    _generator_from_state,
    _state_of,
    check_seed,
    check_task_kwargs,
    core_spaces,
    lunar_lander_args,
    parse_reset_options,
    seed_words,
    with_task_kwargs,
)


def same_step_infos(final_obs: np.ndarray, final_mask: np.ndarray) -> dict[str, Any]:
    """gymnasium's SAME_STEP info layout for the copies that ended.

    The tasks' own infos are empty, so ``final_info`` batches to an empty
    dict, as ``SyncVectorEnv`` gives.
    """
    fo = np.empty(len(final_mask), dtype=object)
    for i in np.flatnonzero(final_mask):
        fo[i] = final_obs[i]
    return {"final_obs": fo, "_final_obs": final_mask, "final_info": {}, "_final_info": final_mask.copy()}


def _mode(autoreset_mode: Any) -> AutoresetMode:
    """An AutoresetMode from the enum, its value ("NextStep") or its name ("next_step")."""
    if isinstance(autoreset_mode, AutoresetMode):
        mode = autoreset_mode
    else:
        by_name = {m.name.lower(): m for m in AutoresetMode}
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            key = autoreset_mode.lower() if isinstance(autoreset_mode, str) else None
            if key not in by_name:
                raise ValueError(f"Invalid autoreset_mode {autoreset_mode!r}") from None
            mode = by_name[key]
    if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
        raise ValueError(f"autoreset_mode {mode} is not supported; use NEXT_STEP or SAME_STEP")
    return mode


def _every_copy(name: str) -> property:
    """The task attribute ``name`` of a vector env: assigning sets it in every
    copy (``set_attr`` sets one value per copy); reading gives the common value."""

    def get(self: Any) -> Any:
        return self._common(name)

    def set_(self: Any, value: Any) -> None:
        self.set_attr(name, [value] * self.num_envs)

    return property(get, set_, doc=f"gymnasium's ``{name}`` of every copy, settable (from the next step).")


def _with_task_attributes(cls: type) -> type:
    """Class decorator: the properties of all of ``cls._task``'s settable attributes."""
    for name in ATTRIBUTES[cls._task]:
        setattr(cls, name, _every_copy(name))
    return cls


class RustVectorEnv(VectorEnv):
    """Common base of the Rust-backed vector envs (not registered itself).

    The task's attributes (CartPole's ``gravity``, ...) are settable as on the
    single envs: ``envs.gravity = 12.0`` sets every copy,
    ``envs.set_attr("gravity", [...])`` one value per copy (as
    ``SyncVectorEnv.set_attr``), ``envs.get_attr("gravity")`` reads them.
    """

    _task: ClassVar[str]
    #: What ``render()`` returns the frames in: a tuple (``SyncVectorEnv``),
    #: a list for CartPole (gymnasium's ``CartPoleVectorEnv``).
    _render_type: ClassVar[type] = tuple
    #: The task's own keyword arguments that the Rust core takes.
    _task_kwargs: ClassVar[tuple[str, ...]] = ()
    _default_rng_mode: ClassVar[str] = "per_env"
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50,
                                          "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int = 500,
        render_mode: str | None = None,
        env_index: int | None = None,
        *,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        rng_mode: str | None = None,
        num_threads: int = 1,
        num_spurious: int | None = None,
        source_dims: list[int] | None = None,
        train_mixing: list[Any] | None = None,
        noise_std: float | None = None,
        indicator: bool | None = None,
        copycat: bool | dict[str, Any] | None = None,
        entangle: bool | dict[str, Any] | None = None,
        **task_kwargs: Any,
    ) -> None:
        check_task_kwargs(self, task_kwargs)
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        # Any render_mode is accepted, as by gymnasium's CartPoleVectorEnv
        # (render() returns every copy's frame whatever the mode).
        if max_episode_steps is None or not 1 <= int(max_episode_steps) < 2**32:
            raise ValueError(f"max_episode_steps must be an int in [1, 2**32), got {max_episode_steps!r}")
        if isinstance(num_threads, bool) or not isinstance(num_threads, int) or num_threads < 0:
            raise ValueError(f"num_threads must be a non-negative int, got {num_threads!r}")
        self._init_kwargs = dict(
            num_envs=num_envs,
            max_episode_steps=max_episode_steps,
            render_mode=render_mode,
            env_index=env_index,
            autoreset_mode=autoreset_mode,
            rng_mode=rng_mode,
            num_threads=num_threads,
            num_spurious=num_spurious,
            source_dims=source_dims,
            train_mixing=train_mixing,
            noise_std=noise_std,
            indicator=indicator,
            copycat=copycat,
            entangle=entangle,
            **task_kwargs,
        )
        mode = _mode(autoreset_mode)
        rng_mode = rng_mode or self._default_rng_mode
        env_index = check_env_index(env_index)
        cfg = spurious_json(env_index, num_spurious, source_dims, train_mixing, noise_std, indicator, copycat,
                           entangle)
        self._core = _core.VectorEnv(
            self._task,
            num_envs,
            env_index,
            cfg,
            autoreset_mode="next_step" if mode == AutoresetMode.NEXT_STEP else "same_step",
            rng_mode=rng_mode,
            max_episode_steps=int(max_episode_steps),
            num_threads=num_threads,
            # gymnasium's CartPoleVectorEnv returns float32 rewards, SyncVectorEnv float64.
            reward_f32=rng_mode == "shared",
            **task_kwargs,
        )
        if type(self).step is RustVectorEnv.step:
            # No Python frame per step: the Rust method returns gymnasium's
            # 5-tuple itself (wrappers call `envs.step`, which finds it). A
            # subclass that overrides `step` keeps its own.
            self.step = self._core.step  # type: ignore[method-assign]
        self._rng_mode = rng_mode
        self.num_envs = num_envs
        self.max_episode_steps = int(max_episode_steps)
        self.render_mode = render_mode
        self.env_index = env_index
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.single_observation_space, self.single_action_space = core_spaces(self._core)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._ibc_gen: np.random.Generator | None = None
        self._ibc_seeded = False
        #: The settable attributes assigned so far: one value per copy.
        self._attrs: dict[str, list[Any]] = {}

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        if options is not None and "reset_mask" in options:
            # Not silently ignored: the caller asked for a partial reset.
            raise NotImplementedError(
                "options['reset_mask'] (a partial reset) is not supported by ibc_gym's native vector envs; "
                "gymnasium.make_vec(..., vectorization_mode='sync') gives SyncVectorEnv's partial resets"
            )
        low, high = self._reset_bounds(options)
        if isinstance(seed, (list, tuple)) and self._rng_mode == "shared":
            # One generator drives the batch, as in gymnasium's CartPoleVectorEnv,
            # which takes one seed and raises for a list.
            raise error.Error(f"Seed must be a python integer, actual type: {type(seed)}")
        if isinstance(seed, (list, tuple)):
            if len(seed) != self.num_envs:
                raise ValueError(
                    f"If seeds are passed as a list the length must match num_envs={self.num_envs} but got length={len(seed)}."
                )
            seeds = [check_seed(s) for s in seed]
            words = [None if s is None else seed_words(s) for s in seeds]
            obs = self._core.reset(seeds=words, low=low, high=high)
            if seeds[0] is not None:
                self._np_random_seed = seeds[0]
        else:
            seed = check_seed(seed)
            if seed is not None:
                self._np_random_seed = seed
            obs = self._core.reset(seed=None if seed is None else seed_words(seed), low=low, high=high)
        self._ibc_seeded = True
        return obs, {}

    def _reset_bounds(self, options: dict[str, Any] | None) -> tuple[float | None, float | None]:
        """The start-state bounds of ``reset``'s options (CartPole and Acrobot read low/high)."""
        return parse_reset_options(options)

    def step(self, actions):
        """Steps every copy: ``(obs, rewards, terminations, truncations, infos)``."""
        return self._core.step(actions)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                f'You can specify the render_mode at initialization, e.g. gym.make_vec("ibc_gym/{self._task}", render_mode="rgb_array")'
            )
            return None
        return self._render_type(self._core.render())

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release: the env stays usable after ``close()``, as
        gymnasium's ``CartPoleVectorEnv`` and ``SyncVectorEnv``."""

    # -- the task's settable attributes, per copy --------------------------
    def _attribute(self, name: str) -> Any:
        attr = ATTRIBUTES[self._task].get(name)
        if attr is None:
            raise AttributeError(f"{type(self).__name__} has no settable attribute {name!r}")
        return attr

    def _values(self, name: str) -> list[Any]:
        attr = self._attribute(name)
        if name in self._attrs:
            values = self._attrs[name]
        else:
            default = attr.default if attr.default is not None else self._init_kwargs[name]
            values = [default] * self.num_envs
        return [attr.read(v) if attr.read is not None else v for v in values]

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """The value of attribute ``name`` in every copy, as ``SyncVectorEnv.get_attr``.

        The task's settable attributes (``gravity``, ...) read per copy; any
        other attribute reads this env's, once per copy.
        """
        if name in ATTRIBUTES[self._task]:
            return tuple(self._values(name))
        return (getattr(self, name),) * self.num_envs

    def set_attr(self, name: str, values: Any) -> None:
        """Sets the task attribute ``name`` in every copy, as ``SyncVectorEnv.set_attr``:
        ``values`` is a list or tuple of one value per copy, or one value for all.

        Only the task's settable attributes (``gravity``, ... as on the
        single env) can be set; the copies use them from their next step.
        """
        attr = self._attribute(name)
        if not isinstance(values, (list, tuple)):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(
                f"Values must be a list or tuple with length equal to the number of environments. "
                f"Got `{len(values)}` values for {self.num_envs} environments."
            )
        assign(self._core, attr, list(values), range(self.num_envs))
        self._attrs[name] = list(values)

    def _common(self, name: str) -> Any:
        values = self._values(name)
        first = values[0]
        if any(v is not first and v != first for v in values[1:]):
            raise ValueError(f"{name} differs between the copies (set with set_attr): read it with get_attr({name!r})")
        return first

    @property
    def np_random(self) -> np.random.Generator:
        """A snapshot of the batch generator (copy 0's in per-env mode).

        Before the first reset, as gymnasium's ``VectorEnv``: a generator
        seeded from OS entropy (the copies still need a reset).
        """
        if not self._ibc_seeded and self._ibc_gen is None:
            gen, self._np_random_seed = seeding.np_random()
            self._core.set_rng_state(*_state_of(gen))
        self._ibc_gen = _generator_from_state(self._core.rng_state(), self._ibc_gen)
        return self._ibc_gen

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        self._core.set_rng_state(*_state_of(value))
        self._ibc_gen = value
        self._np_random_seed = -1

    @property
    def true_cause_mask(self) -> np.ndarray:
        """Per observation dim of one copy: True for the task's state, False for injected dims.

        Raises ValueError in entangled mode (see :attr:`entangle_matrix`).
        """
        return mask_or_raise(self._core)

    @property
    def entangle_matrix(self) -> np.ndarray | None:
        """The entangling matrix ``A`` of every copy (``n x n`` float64, read-only copy), or None."""
        return read_only_matrix(self._core)

    def __getstate__(self) -> dict[str, Any]:
        return {"kwargs": self._init_kwargs, "core": self._core.snapshot(), "seeded": self._ibc_seeded,
                "np_random_seed": self._np_random_seed, "spec": self.spec, "attrs": self._attrs}

    def __setstate__(self, state: dict[str, Any]) -> None:
        # Each class's constructor takes the kwargs it recorded.
        type(self).__init__(self, **state["kwargs"])
        self._core.restore(state["core"])
        self._ibc_seeded = state["seeded"]
        self._np_random_seed = state["np_random_seed"]
        self.spec = state["spec"]
        self._attrs = {k: list(v) for k, v in state.get("attrs", {}).items()}

    def __repr__(self) -> str:
        name = self.spec.id if self.spec is not None else f"ibc_gym/{self._task}"
        return f"{type(self).__name__}({name}, num_envs={self.num_envs})"


@_with_task_attributes
class CartPoleVectorEnv(RustVectorEnv):
    """CartPole-v1 batch, bit for bit with gymnasium's ``CartPoleVectorEnv``."""

    _task = "CartPole-v1"
    _task_kwargs = ("sutton_barto_reward",)
    _default_rng_mode = "shared"
    _render_type = list
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50,
                                          "autoreset_mode": AutoresetMode.NEXT_STEP}

    def _copies(self) -> tuple[dict[str, Any], list[dict[str, Any]]]:
        root = json.loads(self._core.snapshot())
        return root, root["copies"]

    @property
    def state(self) -> np.ndarray | None:
        """gymnasium's ``CartPoleVectorEnv.state``: the float64 states, shape ``(4, num_envs)`` (None before reset).

        Assigning a ``(4, num_envs)`` array of finite numbers sets them (the
        next step starts from them).
        """
        _, copies = self._copies()
        states = [c["dynamics"]["state"] for c in copies]
        if any(st is None for st in states):
            return None
        return np.asarray(states, dtype=np.float64).T.copy()

    @state.setter
    def state(self, value: Any) -> None:
        arr = np.asarray(value)
        if arr.shape != (4, self.num_envs) or arr.dtype.kind not in "fiu" or not np.isfinite(arr).all():
            raise ValueError(f"state must be a (4, {self.num_envs}) array of finite numbers, got shape {arr.shape}")
        root, copies = self._copies()
        if any(c["dynamics"]["state"] is None for c in copies):
            raise error.ResetNeeded("Cannot set the state before calling envs.reset()")
        for c, col in zip(copies, arr.astype(np.float64).T, strict=True):
            c["dynamics"]["state"] = col.tolist()
        self._core.restore(json.dumps(root))

    @property
    def prev_done(self) -> np.ndarray:
        """gymnasium's ``CartPoleVectorEnv.prev_done``: the copies whose episode ended at the last step
        (the next step resets them)."""
        _, copies = self._copies()
        return np.array([bool(c["done"]) for c in copies], dtype=np.bool_)

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int = 500,
        render_mode: str | None = None,
        sutton_barto_reward: bool = False,
        env_index: int | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(num_envs, max_episode_steps, render_mode, env_index,
                         sutton_barto_reward=bool(sutton_barto_reward), **kwargs)


@_with_task_attributes
class AcrobotVectorEnv(RustVectorEnv):
    """Acrobot-v1 batch, bit for bit with a ``SyncVectorEnv`` of Acrobot-v1."""

    _task = "Acrobot-v1"
    _default_rng_mode = "per_env"
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 15,
                                          "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int = 500,
        render_mode: str | None = None,
        env_index: int | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(num_envs, max_episode_steps, render_mode, env_index, **kwargs)


@_with_task_attributes
class LunarLanderVectorEnv(RustVectorEnv):
    """LunarLander-v3 batch with ``SyncVectorEnv`` semantics (copy ``i`` seeded ``seed + i``).

    Takes :class:`ibc_gym.envs.LunarLanderEnv`'s arguments; ``num_threads``
    steps the copies on that many threads (results do not depend on it).
    """

    _task = "LunarLander-v3"
    _task_kwargs = ("lunar_lander",)
    _default_rng_mode = "per_env"
    _continuous_default: ClassVar[bool] = False
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50,
                                          "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int = 1000,
        render_mode: str | None = None,
        env_index: int | None = None,
        continuous: bool | None = None,
        gravity: float = -10.0,
        enable_wind: bool = False,
        wind_power: float = 15.0,
        turbulence_power: float = 1.5,
        **kwargs: Any,
    ) -> None:
        continuous = self._continuous_default if continuous is None else continuous
        core, own = lunar_lander_args(continuous, gravity, enable_wind, wind_power, turbulence_power)
        super().__init__(num_envs, max_episode_steps, render_mode, env_index, lunar_lander=core, **kwargs)
        self._init_kwargs = with_task_kwargs(self._init_kwargs, own)

    def _reset_bounds(self, options: dict[str, Any] | None) -> tuple[float | None, float | None]:
        return None, None  # as gymnasium's LunarLander: options are ignored


class LunarLanderContinuousVectorEnv(LunarLanderVectorEnv):
    """LunarLanderContinuous-v3 batch: :class:`LunarLanderVectorEnv` with continuous actions."""

    _task = "LunarLanderContinuous-v3"
    _continuous_default = True
