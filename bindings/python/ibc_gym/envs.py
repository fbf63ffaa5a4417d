"""Single environments: gymnasium ``Env`` subclasses backed by Rust.

Each class mirrors its gymnasium counterpart (spaces, reward, reset
options, render modes, the warnings it logs) and adds the multi-environment
injection: ``env_index=None`` is the plain task; ``env_index=e`` appends
the spurious dims and the indicator of environment ``e`` (0 and 1 are the
training environments, any ``e >= 2`` is unseen), and with ``copycat`` the
previous action between them.
"""

from __future__ import annotations

import json
import numbers
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import error, spaces

from . import _core
from ._attributes import dynamics_of, settable
from ._spurious import check_env_index, mask_or_raise, read_only_matrix, spurious_json

def _generator_from_state(state: tuple[int, int, bool, int], gen: np.random.Generator | None) -> np.random.Generator:
    s, inc, has32, u32 = state
    if gen is None:
        gen = np.random.Generator(np.random.PCG64())
    gen.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": s, "inc": inc},
        "has_uint32": int(has32),
        "uinteger": u32,
    }
    return gen


def _state_of(gen: np.random.Generator) -> tuple[int, int, bool, int]:
    st = gen.bit_generator.state
    if st.get("bit_generator") != "PCG64":
        raise TypeError(f"ibc_gym envs run on PCG64; cannot adopt a {st.get('bit_generator')} generator")
    return (int(st["state"]["state"]), int(st["state"]["inc"]), bool(st["has_uint32"]), int(st["uinteger"]))


def parse_reset_options(options: dict[str, Any] | None) -> tuple[float | None, float | None]:
    """gymnasium's ``maybe_parse_reset_bounds``, leaving defaults to Rust."""
    if options is None:
        return None, None
    out = []
    for key in ("low", "high"):
        if key not in options:
            out.append(None)
            continue
        x = options[key]
        try:
            out.append(float(x))
        except (ValueError, TypeError) as e:
            raise ValueError(f"An option ({x}) could not be converted to a float.") from e
    return out[0], out[1]


def core_spaces(core: Any) -> tuple[spaces.Box, spaces.Space]:
    """The observation and action spaces of (one copy of) a native env."""
    observation_space = spaces.Box(core.obs_low(), core.obs_high(), dtype=np.float32)
    info = core.action_space_info()
    if info[0] == "discrete":
        return observation_space, spaces.Discrete(int(info[1]), start=int(info[2]))
    return observation_space, spaces.Box(info[1], info[2], dtype=np.float32)


def check_task_kwargs(env: Any, task_kwargs: dict[str, Any]) -> None:
    """Rejects keyword arguments of another task (as Python rejects an unexpected keyword)."""
    for key in task_kwargs:
        if key not in env._task_kwargs:
            raise TypeError(f"{type(env).__name__}.__init__() got an unexpected keyword argument {key!r}")


def check_seed(seed: Any) -> int | None:
    """gymnasium's seed rules (``seeding.np_random``): None or an int >= 0."""
    if seed is None:
        return None
    if not isinstance(seed, int):
        raise error.Error(f"Seed must be a python integer, actual type: {type(seed)}")
    if seed < 0:
        raise error.Error(f"Seed must be greater or equal to zero, actual value: {seed}")
    return int(seed)


def seed_words(seed: int) -> list[int]:
    """A non-negative int as little-endian 32-bit words (numpy's SeedSequence layout)."""
    words = []
    while True:
        words.append(seed & 0xFFFFFFFF)
        seed >>= 32
        if seed == 0:
            return words


class RustEnv(gym.Env[np.ndarray, Any]):
    """Common base of the Rust-backed environments (not registered itself).

    Injection kwargs (need ``env_index``): ``num_spurious``, ``source_dims``,
    ``train_mixing``, ``noise_std``, ``indicator`` and ``copycat``: de Haan
    et al.'s copycat case, dims holding the previous action between the
    spurious dims and the indicator (one for a Discrete space, the action
    dim for a Box, clipped to the bounds). ``copycat=True`` copies in every
    environment; ``copycat={"envs": [0, 1], "fill": 0.0}`` copies in the
    listed environments only, the others (and every env right after reset)
    reading ``fill``. With copycat, ``num_spurious`` may be 0.
    ``entangle``: ``True`` (seed 0) or ``{"seed": s}`` mixes the whole
    observation but the indicator with one fixed orthogonal matrix ``A``
    (the same in every environment), ``x' = [A @ x[:-1], e]``; see
    ``entangle_matrix``. Needs ``env_index``.
    """

    _task: ClassVar[str]
    #: The task's own keyword arguments that the Rust core takes (the
    #: subclasses' constructors pass them on).
    _task_kwargs: ClassVar[tuple[str, ...]] = ()
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(
        self,
        render_mode: str | None = None,
        env_index: int | None = None,
        *,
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
        # Any render_mode is accepted, as gymnasium's envs accept it
        # (gymnasium.make warns about one outside metadata["render_modes"]);
        # render() draws for "rgb_array" and "human" only.
        env_index = check_env_index(env_index)
        cfg = spurious_json(env_index, num_spurious, source_dims, train_mixing, noise_std, indicator, copycat,
                           entangle)
        self._init_kwargs = dict(
            render_mode=render_mode,
            env_index=env_index,
            num_spurious=num_spurious,
            source_dims=source_dims,
            train_mixing=train_mixing,
            noise_std=noise_std,
            indicator=indicator,
            copycat=copycat,
            entangle=entangle,
            **task_kwargs,
        )
        self.render_mode = render_mode
        self.env_index = env_index
        self._core = _core.Env(self._task, env_index, cfg, **task_kwargs)
        if render_mode != "human" and type(self).step is RustEnv.step:
            # Stepping without a window needs no Python frame: bind the Rust
            # method directly (wrappers call `env.step`, which finds it). A
            # subclass that overrides `step` keeps its own.
            self.step = self._core.step  # type: ignore[method-assign]
        self.observation_space, self.action_space = core_spaces(self._core)
        self._ibc_gen: np.random.Generator | None = None
        self._ibc_gen_state: tuple[int, int, bool, int] | None = None
        self._ibc_seeded = False
        #: The settable attributes assigned so far, as assigned.
        self._attrs: dict[str, Any] = {}
        self._window = None
        self._clock = None

    # -- gymnasium API -------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        seed = check_seed(seed)
        if seed is not None:
            # As gymnasium's Env.reset: seed first (even if the options then
            # turn out invalid). A generator handed out before no longer
            # drives the env, like gymnasium's fresh Generator.
            self._core.reseed(seed_words(seed))
            self._ibc_gen = None
            self._ibc_gen_state = None
            self._np_random_seed = seed
        else:
            self._push_python_generator()
            if not self._ibc_seeded:
                # Like gymnasium: the first unseeded reset seeds from OS entropy.
                entropy = int(np.random.SeedSequence().entropy)
                self._core.reseed(seed_words(entropy))
                self._np_random_seed = entropy
        self._ibc_seeded = True
        low, high = self._reset_bounds(options)
        obs = self._core.reset(None, low, high)
        self._pull_rust_generator()
        if self.render_mode == "human":
            self.render()
        return obs, {}

    def _reset_bounds(self, options: dict[str, Any] | None) -> tuple[float | None, float | None]:
        """The start-state bounds of ``reset``'s options (CartPole and Acrobot read low/high)."""
        return parse_reset_options(options)

    def step(self, action):
        out = self._core.step(action)
        if self.render_mode == "human":
            self.render()
        return out

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                "You can specify the render_mode at initialization, "
                f'e.g. gym.make("{self.spec.id if self.spec else "ibc_gym/" + self._task}", render_mode="rgb_array")'
            )
            return None
        if self.render_mode not in ("rgb_array", "human"):
            return None  # as gymnasium's envs, which draw for these two modes only
        try:
            frame = self._core.render()
        except AssertionError:
            return None  # no state yet, as gymnasium's classic-control envs
        if self.render_mode == "rgb_array":
            return frame
        return self._show(frame)

    def _show(self, frame: np.ndarray) -> None:
        try:
            import pygame
        except ImportError as e:
            raise error.DependencyNotInstalled(
                'pygame is not installed, run `pip install "ibc_gym[human]"`'
            ) from e
        h, w = frame.shape[:2]
        if self._window is None:
            # The display only, as gymnasium (pygame.init() would start the
            # audio mixer too).
            pygame.display.init()
            self._window = pygame.display.set_mode((w, h))
            self._clock = pygame.time.Clock()
        surf = pygame.surfarray.make_surface(np.transpose(frame, (1, 0, 2)))
        self._window.blit(surf, (0, 0))
        pygame.event.pump()
        self._clock.tick(self.metadata["render_fps"])
        pygame.display.flip()
        return None

    def close(self) -> None:
        """Closes the window of ``render_mode="human"``, if open.

        The env stays usable, as gymnasium's classic-control and Box2D envs
        (a later ``render`` opens a new window).
        """
        if self._window is not None:
            import pygame

            pygame.display.quit()
            pygame.quit()
            self._window = None

    # -- the generator lives in Rust; np_random mirrors it ---------------
    def _push_python_generator(self) -> None:
        gen = self._ibc_gen
        if gen is not None:
            st = _state_of(gen)
            if st != self._ibc_gen_state:
                self._core.set_rng_state(*st)
                self._ibc_gen_state = st

    def _pull_rust_generator(self) -> None:
        # Keep a generator handed out to the caller in step with Rust's draws.
        if self._ibc_gen is not None:
            st = self._core.rng_state()
            _generator_from_state(st, self._ibc_gen)
            self._ibc_gen_state = st

    @property
    def _np_random(self) -> np.random.Generator | None:  # type: ignore[override]
        if not self._ibc_seeded:
            return None
        self._push_python_generator()
        st = self._core.rng_state()
        self._ibc_gen = _generator_from_state(st, self._ibc_gen)
        self._ibc_gen_state = st
        return self._ibc_gen

    @_np_random.setter
    def _np_random(self, value: np.random.Generator | None) -> None:
        if value is None:
            return
        st = _state_of(value)
        self._core.set_rng_state(*st)
        self._ibc_gen = value
        self._ibc_gen_state = st
        self._ibc_seeded = True

    # -- extras ------------------------------------------------------------
    @property
    def true_cause_mask(self) -> np.ndarray:
        """Per observation dim: True for the task's own state, False for injected dims.

        Raises ValueError in entangled mode, where no single dim is the true
        state (see :attr:`entangle_matrix`).
        """
        return mask_or_raise(self._core)

    @property
    def entangle_matrix(self) -> np.ndarray | None:
        """The entangling matrix ``A`` (``n x n`` float64, read-only copy), or None when not entangled.

        ``obs[:-1] = A @ x[:-1]`` (the indicator, if any, is not mixed); ``A``
        is orthogonal, so ``A.T @ obs[:-1]`` recovers the un-entangled dims.
        """
        return read_only_matrix(self._core)

    @property
    def injection(self) -> dict[str, Any] | None:
        """The injection of this environment (mixing matrix, noise, indicator, entangling), or None."""
        js = self._core.injection_json()
        if js is None:
            return None
        inj = json.loads(js)
        d, k = len(inj["source_dims"]), inj["num_spurious"]
        inj["mixing"] = np.asarray(inj["mixing"]).reshape(d, k)
        if inj.get("entangle") is not None:
            n = inj["entangle"]["dim"]
            inj["entangle"]["matrix"] = np.asarray(inj["entangle"]["matrix"]).reshape(n, n)
        return inj

    def _dynamics_snapshot(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """The core's snapshot and, inside it, the dynamics' part."""
        root = json.loads(self._core.snapshot())
        return root, dynamics_of(root)

    @property
    def state(self) -> np.ndarray | None:
        """The task's raw state, as gymnasium's ``env.unwrapped.state``.

        Assigning a 4-vector of finite floats sets it, as in gymnasium (the
        next ``step`` starts from it); Acrobot keeps a float32 array as its
        start-state precision, as its ``reset`` does; CartPole's state is
        float64 (gymnasium would step a float32 array in float32). The env
        must have been reset first.
        """
        st = self._dynamics_snapshot()[1]["state"]
        if st is None:
            return None
        if isinstance(st, dict):  # Acrobot: {"Reset": [...]} or {"Stepped": [...]}
            (kind, vals), = st.items()
            return np.asarray(vals, dtype=np.float32 if kind == "Reset" else np.float64)
        return np.asarray(st, dtype=np.float64)

    @state.setter
    def state(self, value: Any) -> None:
        arr = np.asarray(value)
        if arr.shape != (4,) or arr.dtype.kind not in "fiu" or not np.isfinite(arr).all():
            raise ValueError(f"state must be 4 finite numbers, got {value!r}")
        root, dyn = self._dynamics_snapshot()
        if dyn["state"] is None:
            raise error.ResetNeeded("Cannot set the state before calling env.reset()")
        if isinstance(dyn["state"], dict):
            kind = "Reset" if arr.dtype == np.float32 else "Stepped"
            dyn["state"] = {kind: arr.astype(np.float64).tolist()}
        else:
            dyn["state"] = arr.astype(np.float64).tolist()
        self._core.restore(json.dumps(root))

    def __getstate__(self) -> dict[str, Any]:
        self._push_python_generator()
        return {"kwargs": self._init_kwargs, "core": self._core.snapshot(), "seeded": self._ibc_seeded,
                "np_random_seed": self._np_random_seed, "spec": self.spec, "attrs": self._attrs}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state["kwargs"])
        self._core.restore(state["core"])
        self._ibc_seeded = state["seeded"]
        self._np_random_seed = state["np_random_seed"]
        self.spec = state["spec"]
        self._attrs = dict(state.get("attrs", {}))

    def __repr__(self) -> str:
        if self.spec is None:
            return f"<{type(self).__name__} instance>"
        return f"<{type(self).__name__}<{self.spec.id}>>"


def _argument(name: str, cast: Any) -> property:
    """A read-only attribute holding the constructor argument ``name``."""
    return property(lambda self: cast(self._init_kwargs[name]), doc=f"The ``{name}`` argument (read-only).")


class CartPoleEnv(RustEnv):
    """CartPole-v1 bit for bit with gymnasium, plus spurious injection.

    Observation: ``Box([-4.8, -inf, -0.419, -inf], [4.8, inf, 0.419, inf])``
    (with ``env_index``: 3 spurious dims and the indicator after them).
    Action: ``Discrete(2)``. Reward +1 per step (``sutton_barto_reward``:
    0 and -1 on termination). Start state ``uniform(-0.05, 0.05, 4)``
    (reset options ``low``/``high``). Terminates at |x| > 2.4 or
    |theta| > 12 degrees; ``gymnasium.make`` adds the 500-step limit.
    """

    _task = "CartPole-v1"
    _task_kwargs = ("sutton_barto_reward",)
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    # gymnasium's attributes, settable: the next step uses them (as in
    # gymnasium, total_mass and polemass_length are not recomputed when
    # masspole or length change; the observation space keeps its bounds).
    gravity = settable(_task, "gravity")
    masscart = settable(_task, "masscart")
    masspole = settable(_task, "masspole")
    total_mass = settable(_task, "total_mass")
    length = settable(_task, "length")
    polemass_length = settable(_task, "polemass_length")
    force_mag = settable(_task, "force_mag")
    tau = settable(_task, "tau")
    kinematics_integrator = settable(_task, "kinematics_integrator")
    theta_threshold_radians = settable(_task, "theta_threshold_radians")
    x_threshold = settable(_task, "x_threshold")

    sutton_barto_reward = _argument("sutton_barto_reward", bool)

    @property
    def steps_beyond_terminated(self) -> int | None:
        """gymnasium's count of steps taken after termination (None before it)."""
        return self._dynamics_snapshot()[1]["steps_beyond_terminated"]

    def __init__(
        self,
        render_mode: str | None = None,
        env_index: int | None = None,
        sutton_barto_reward: bool = False,
        **injection: Any,
    ) -> None:
        """``injection``: the spurious-injection kwargs of :class:`RustEnv`."""
        super().__init__(render_mode, env_index, sutton_barto_reward=bool(sutton_barto_reward), **injection)


class AcrobotEnv(RustEnv):
    """Acrobot-v1 bit for bit with gymnasium, plus spurious injection.

    Observation: ``[cos th1, sin th1, cos th2, sin th2, thd1, thd2]``
    (with ``env_index``: 3 spurious dims and the indicator after them).
    Action: ``Discrete(3)`` (torque -1, 0, +1). Reward -1 per step, 0 on the
    terminal step. Start state ``uniform(-0.1, 0.1, 4)`` as float32.
    Terminates when the tip rises above the target line;
    ``gymnasium.make`` adds the 500-step limit.
    """

    _task = "Acrobot-v1"
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 15}

    # gymnasium's attributes, settable: the next step uses them (the
    # observation space keeps its bounds). AVAIL_TORQUE reads as a tuple
    # (assign a new sequence of 3 torques); torque_noise_max > 0 draws the
    # noise from the env's generator, book_or_nips="nips" the paper's
    # dynamics.
    dt = settable(_task, "dt")
    LINK_LENGTH_1 = settable(_task, "LINK_LENGTH_1")
    LINK_LENGTH_2 = settable(_task, "LINK_LENGTH_2")
    LINK_MASS_1 = settable(_task, "LINK_MASS_1")
    LINK_MASS_2 = settable(_task, "LINK_MASS_2")
    LINK_COM_POS_1 = settable(_task, "LINK_COM_POS_1")
    LINK_COM_POS_2 = settable(_task, "LINK_COM_POS_2")
    LINK_MOI = settable(_task, "LINK_MOI")
    MAX_VEL_1 = settable(_task, "MAX_VEL_1")
    MAX_VEL_2 = settable(_task, "MAX_VEL_2")
    AVAIL_TORQUE = settable(_task, "AVAIL_TORQUE")
    torque_noise_max = settable(_task, "torque_noise_max")
    book_or_nips = settable(_task, "book_or_nips")

    def __init__(self, render_mode: str | None = None, env_index: int | None = None, **injection: Any) -> None:
        """``injection``: the spurious-injection kwargs of :class:`RustEnv`."""
        super().__init__(render_mode, env_index, **injection)


def lunar_lander_args(
    continuous: Any, gravity: Any, enable_wind: Any, wind_power: Any, turbulence_power: Any
) -> tuple[str, dict[str, Any]]:
    """LunarLander's arguments, checked as gymnasium checks them: the core's JSON and the kwargs to pickle."""
    kwargs = dict(continuous=continuous, gravity=gravity, enable_wind=enable_wind, wind_power=wind_power,
                  turbulence_power=turbulence_power)
    gravity, wind_power, turbulence_power = float(gravity), float(wind_power), float(turbulence_power)
    assert -12.0 < gravity and gravity < 0.0, f"gravity (current value: {gravity}) must be between -12 and 0"
    if not (np.isfinite(wind_power) and np.isfinite(turbulence_power)):
        raise ValueError(f"wind_power ({wind_power}) and turbulence_power ({turbulence_power}) must be finite")
    if 0.0 > wind_power or wind_power > 20.0:
        gym.logger.warn(
            f"wind_power value is recommended to be between 0.0 and 20.0, (current value: {wind_power})"
        )
    if 0.0 > turbulence_power or turbulence_power > 2.0:
        gym.logger.warn(
            f"turbulence_power value is recommended to be between 0.0 and 2.0, (current value: {turbulence_power})"
        )
    core = json.dumps({"continuous": bool(continuous), "gravity": gravity, "enable_wind": bool(enable_wind),
                       "wind_power": wind_power, "turbulence_power": turbulence_power})
    return core, kwargs


def with_task_kwargs(init_kwargs: dict[str, Any], task_kwargs: dict[str, Any]) -> dict[str, Any]:
    """An env's constructor kwargs with the core's ``lunar_lander`` JSON replaced by the user's kwargs."""
    out = {k: v for k, v in init_kwargs.items() if k != "lunar_lander"}
    out.update(task_kwargs)
    return out


def _wind_offset(name: str) -> property:
    """LunarLander's ``wind_idx`` or ``torque_idx``, read from and written to the episode's state."""

    def get(self: Any) -> int:
        return int(self._episode(name)[1][name])

    def set_(self: Any, value: Any) -> None:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise TypeError(f"{name} must be an int, got {value!r} ({type(value)})")
        root, episode = self._episode(name)
        episode[name] = int(value)
        self._core.restore(json.dumps(root))

    return property(get, set_, doc=f"gymnasium's ``{name}``: the wind's phase, drawn at reset with "
                                   "``integers(-9999, 9999)`` and advanced by every step in the air.")


class LunarLanderEnv(RustEnv):
    """LunarLander-v3 on rapier2d, following every rule of gymnasium's Box2D version, plus spurious injection.

    Observation: ``[x, y, vx, vy, angle, angular velocity, leg 0 contact, leg 1 contact]``,
    bounds ``±2.5, ±2.5, ±10, ±10, ±2pi, ±10, [0, 1], [0, 1]`` (with ``env_index``: 3
    spurious dims and the indicator after them). Action: ``Discrete(4)`` (no-op, left
    engine, main engine, right engine) or, with ``continuous=True``, ``Box(-1, 1, (2,))``
    (main throttle, lateral throttle; clipped to [-1, 1], NaN or infinity raises
    ValueError). Reward: the change of the shaping (distance, speed, tilt, leg contacts)
    minus fuel; -100 on a crash or leaving the screen, +100 at rest. Start: random
    terrain and a random push; ``reset`` returns the state after one no-op step.
    ``gymnasium.make`` adds the 1000-step limit. Arguments as gymnasium's: ``continuous``,
    ``gravity`` (in (-12, 0)), ``enable_wind``, ``wind_power``, ``turbulence_power``.
    Trajectories differ from Box2D's (another physics engine); the rules do not.
    """

    _task = "LunarLander-v3"
    _task_kwargs = ("lunar_lander",)
    _continuous_default: ClassVar[bool] = False
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(
        self,
        render_mode: str | None = None,
        env_index: int | None = None,
        continuous: bool | None = None,
        gravity: float = -10.0,
        enable_wind: bool = False,
        wind_power: float = 15.0,
        turbulence_power: float = 1.5,
        **injection: Any,
    ) -> None:
        """``injection``: the spurious-injection kwargs of :class:`RustEnv`."""
        continuous = self._continuous_default if continuous is None else continuous
        core, own = lunar_lander_args(continuous, gravity, enable_wind, wind_power, turbulence_power)
        super().__init__(render_mode, env_index, lunar_lander=core, **injection)
        self._init_kwargs = with_task_kwargs(self._init_kwargs, own)

    continuous = _argument("continuous", bool)
    # Settable as in gymnasium: gravity from the next reset (which builds the
    # world), the wind arguments from the next step.
    gravity = settable(_task, "gravity", lambda self: float(self._init_kwargs["gravity"]))
    enable_wind = settable(_task, "enable_wind", lambda self: bool(self._init_kwargs["enable_wind"]))
    wind_power = settable(_task, "wind_power", lambda self: float(self._init_kwargs["wind_power"]))
    turbulence_power = settable(_task, "turbulence_power", lambda self: float(self._init_kwargs["turbulence_power"]))

    def _episode(self, name: str) -> tuple[dict[str, Any], dict[str, Any]]:
        root, dyn = self._dynamics_snapshot()
        episode = dyn["episode"]
        if episode is None or not dyn["config"]["enable_wind"]:
            # gymnasium draws the wind offsets at a reset with enable_wind.
            raise AttributeError(f"{type(self).__name__} has no {name!r} (it exists after a reset with enable_wind=True)")
        return root, episode

    wind_idx = _wind_offset("wind_idx")
    torque_idx = _wind_offset("torque_idx")

    def _reset_bounds(self, options: dict[str, Any] | None) -> tuple[float | None, float | None]:
        return None, None  # as gymnasium's LunarLander: options are ignored

    @property
    def state(self) -> np.ndarray | None:
        """The float64 observation before its cast to float32 (no raw state vector exists)."""
        episode = self._dynamics_snapshot()[1]["episode"]
        return None if episode is None else np.asarray(episode["state"], dtype=np.float64)


class LunarLanderContinuousEnv(LunarLanderEnv):
    """LunarLanderContinuous-v3: :class:`LunarLanderEnv` with ``continuous=True``."""

    _task = "LunarLanderContinuous-v3"
    _continuous_default = True
