"""Bad input raises the exception gymnasium raises, and leaves the env usable and unchanged."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

from helpers import N_ACTIONS, ibc, records_diff, rollout, run_python


def _raises_exactly(exc_type, fn, *args, **kwargs) -> BaseException:
    with pytest.raises(BaseException) as info:
        fn(*args, **kwargs)
    exc = info.value
    assert type(exc) is exc_type, f"expected {exc_type.__name__}, got {type(exc).__module__}.{type(exc).__name__}: {exc}"
    assert "panicked" not in str(exc)
    return exc


def _pair(task, env_index=None, wrapped=True, seed=5):
    """An env and a twin that never sees the bad input, both reset with the same seed."""
    envs = []
    for _ in range(2):
        env = gym.make(ibc(task), env_index=env_index)
        env = env if wrapped else env.unwrapped
        env.reset(seed=seed)
        env.step(0)
        envs.append(env)
    return envs


def _assert_unchanged(env, twin, task):
    acts = [int(a) for a in np.random.default_rng(1).integers(N_ACTIONS[task], size=120)]
    d = records_diff(rollout(env, acts), rollout(twin, acts))
    assert d is None, f"the bad input changed the trajectory: {d}"


BAD_ACTIONS = {
    "CartPole-v1": [2, -1, 10**30],
    "Acrobot-v1": [3, -1, 10**30],
}
BAD_ACTIONS_BOTH = [
    1.0,
    np.float32(1.0),
    np.float64(0.0),
    np.array(1.0),
    np.array([0.5, 0.5]),
    np.array([1.0]),
    "1",
    "a",
    None,
    np.array([1]),  # shape (1,): gymnasium's Discrete.contains rejects it
    np.array([[1]]),
    [1],
    (1,),
    {"a": 1},
    np.uint64(2**63),
]


def _bad_action_cases():
    for task in ("CartPole-v1", "Acrobot-v1"):
        for a in BAD_ACTIONS[task] + BAD_ACTIONS_BOTH:
            yield pytest.param(task, a, id=f"{task}-{type(a).__name__}-{a!r}"[:60])


@pytest.mark.parametrize("wrapped", [True, False], ids=["make", "unwrapped"])
@pytest.mark.parametrize("env_index", [None, 1])
@pytest.mark.parametrize("task,action", list(_bad_action_cases()))
def test_invalid_action_raises_assertion_error(task, action, env_index, wrapped):
    env, twin = _pair(task, env_index, wrapped)
    _raises_exactly(AssertionError, env.step, action)
    _assert_unchanged(env, twin, task)


def test_gymnasium_cartpole_rejects_the_same_actions():
    """The reference: gymnasium's CartPole asserts Discrete.contains for each bad action used above."""
    env = gym.make("CartPole-v1").unwrapped
    env.reset(seed=0)
    for a in BAD_ACTIONS["CartPole-v1"] + BAD_ACTIONS_BOTH:
        with pytest.raises(AssertionError):
            env.step(a)


ACCEPTED = [np.int64(1), np.int32(1), np.uint8(1), np.array(1), np.array(1, dtype=np.int8), True, 1]


@pytest.mark.parametrize("wrapped", [True, False], ids=["make", "unwrapped"])
@pytest.mark.parametrize("action", ACCEPTED, ids=lambda a: f"{type(a).__name__}({a!r})")
def test_integer_like_actions_accepted(task, action, wrapped):
    env, twin = _pair(task, wrapped=wrapped)
    assert gym.spaces.Discrete(N_ACTIONS[task]).contains(action)
    ra, rb = env.step(action), twin.step(1)
    assert np.array_equal(ra[0], rb[0]) and ra[1:4] == rb[1:4]
    _assert_unchanged(env, twin, task)


# -- vector envs ------------------------------------------------------------------


def _vec_pair(task, n=4, env_index=None):
    envs = []
    for _ in range(2):
        v = gym.make_vec(ibc(task), num_envs=n, env_index=env_index)
        v.reset(seed=3)
        envs.append(v)
    return envs


def _assert_vec_unchanged(v, twin, task, n=4):
    rng = np.random.default_rng(2)
    for t in range(200):
        act = rng.integers(N_ACTIONS[task], size=n)
        ra, rb = v.step(act), twin.step(act)
        for k in range(4):
            assert np.array_equal(ra[k], rb[k]), f"the bad input changed the batch (step {t}, item {k})"


def _vec_bad_actions(task, n=4):
    top = N_ACTIONS[task]
    return {
        "n-1 actions": np.zeros(n - 1, dtype=np.int64),
        "n+1 actions": np.zeros(n + 1, dtype=np.int64),
        "2-d (n,1)": np.zeros((n, 1), dtype=np.int64),
        "2-d (2,n)": np.zeros((2, n), dtype=np.int64),
        "scalar": np.int64(0),
        "float zeros": np.zeros(n, dtype=np.float64),
        "float halves": np.full(n, 0.5),
        "float32": np.ones(n, dtype=np.float32),
        "out of range": np.full(n, top, dtype=np.int64),
        "one out of range": np.array([0] * (n - 1) + [top]),
        "negative": np.full(n, -1, dtype=np.int64),
        "string": "0000",
        "None": None,
        "objects": np.array([object()] * n),
    }


@pytest.mark.parametrize("env_index", [None, 1])
@pytest.mark.parametrize("name", list(_vec_bad_actions("CartPole-v1")))
def test_vector_invalid_actions_raise_assertion_error(task, name, env_index):
    v, twin = _vec_pair(task, env_index=env_index)
    _raises_exactly(AssertionError, v.step, _vec_bad_actions(task)[name])
    _assert_vec_unchanged(v, twin, task)


def test_gymnasium_cartpole_vector_rejects_the_same_actions():
    """The reference for the CartPole cases: gymnasium's CartPoleVectorEnv asserts action_space.contains."""
    v = gym.make_vec("CartPole-v1", num_envs=4, vectorization_mode="vector_entry_point")
    v.reset(seed=0)
    for name, a in _vec_bad_actions("CartPole-v1").items():
        with pytest.raises(AssertionError):
            v.step(a)


@pytest.mark.parametrize("dtype", [np.int32, np.uint8, np.int16])
def test_vector_other_int_dtypes_accepted(task, dtype):
    v, twin = _vec_pair(task)
    ra = v.step(np.array([1, 0, 1, 0], dtype=dtype))
    rb = twin.step(np.array([1, 0, 1, 0], dtype=np.int64))
    assert np.array_equal(ra[0], rb[0])
    _assert_vec_unchanged(v, twin, task)


def test_vector_non_contiguous_actions_accepted(task):
    v, twin = _vec_pair(task)
    act = np.array([1, 9, 0, 9, 1, 9, 0, 9])[::2]
    ra, rb = v.step(act), twin.step(np.ascontiguousarray(act))
    assert np.array_equal(ra[0], rb[0])


def test_cartpole_vector_bool_actions_accepted_like_gymnasium():
    """gymnasium's CartPoleVectorEnv takes a bool batch (MultiDiscrete.contains: np.can_cast(bool, int64))."""
    ref = gym.make_vec("CartPole-v1", num_envs=4, vectorization_mode="vector_entry_point")
    ref.reset(seed=3)
    rb = ref.step(np.array([True, False, True, True]))
    v = gym.make_vec(ibc("CartPole-v1"), num_envs=4)
    v.reset(seed=3)
    ra = v.step(np.array([True, False, True, True]))
    for k in range(4):
        assert np.array_equal(ra[k], rb[k])


def test_vector_keeps_working_after_close(task):
    """As gymnasium's CartPoleVectorEnv and SyncVectorEnv: close() releases, the env still steps."""
    v = gym.make_vec(ibc(task), num_envs=3)
    ref = gym.make_vec(task, num_envs=3)
    for e in (v, ref):
        e.reset(seed=0)
        e.close()
    a = np.zeros(3, dtype=np.int64)
    assert np.array_equal(v.step(a)[0], ref.step(a)[0])
    assert np.array_equal(v.reset(seed=1)[0], ref.reset(seed=1)[0])
    assert np.array_equal(v.step(a)[0], ref.step(a)[0])
    v.close()


def test_vector_bad_constructor_arguments(task):
    _raises_exactly(TypeError, gym.make_vec, ibc(task), num_envs=2, bogus=1)
    _raises_exactly(ValueError, gym.make_vec, ibc(task), num_envs=2, env_index=-1)
    _raises_exactly(TypeError, gym.make_vec, ibc(task), num_envs=2, env_index="1")
    _raises_exactly(ValueError, gym.make_vec, ibc(task), num_envs=2, env_index=1, noise_std=-1)
    _raises_exactly(ValueError, gym.make_vec, ibc(task), num_envs=2, noise_std=0.1)
    _raises_exactly(ValueError, gym.make_vec, ibc(task), num_envs=0)
    # More copies than memory: an exception, not an aborted interpreter.
    exc = _raises_exactly(ValueError, gym.make_vec, ibc(task), num_envs=2**40)
    assert "memory" in str(exc)
    v = gym.make_vec(ibc(task), num_envs=2)
    _raises_exactly(gym.error.Error, v.reset, seed=-1)
    # A list of the wrong length (CartPole's shared generator takes no list at all).
    _raises_exactly(gym.error.Error if task == "CartPole-v1" else ValueError, v.reset, seed=[1, 2, 3])
    _raises_exactly(ValueError, v.reset, seed=0, options={"low": 1.0, "high": 0.0})
    _raises_exactly(ValueError, v.reset, seed=0, options={"low": "abc"})


# -- order, closing --------------------------------------------------------------


def test_step_before_reset(task):
    _raises_exactly(AssertionError, gym.make(ibc(task)).unwrapped.step, 0)
    _raises_exactly(gym.error.ResetNeeded, gym.make(ibc(task)).step, 0)
    # The reference behaves the same.
    with pytest.raises(AssertionError):
        gym.make(task).unwrapped.step(0)
    with pytest.raises(gym.error.ResetNeeded):
        gym.make(task).step(0)
    # A later reset makes the env usable.
    env = gym.make(ibc(task)).unwrapped
    with pytest.raises(AssertionError):
        env.step(0)
    env.reset(seed=0)
    ref = gym.make(task).unwrapped
    ref.reset(seed=0)
    assert np.array_equal(env.step(1)[0], ref.step(1)[0])


@pytest.mark.parametrize("wrapped", [True, False], ids=["make", "unwrapped"])
def test_env_keeps_working_after_close(task, wrapped):
    """As gymnasium's classic-control envs: close() releases the window, the env goes on bit for bit."""
    env, ref = gym.make(ibc(task)), gym.make(task)
    env, ref = (env, ref) if wrapped else (env.unwrapped, ref.unwrapped)
    for e in (env, ref):
        e.reset(seed=0)
        e.step(0)
        e.close()
    assert np.array_equal(env.step(1)[0], ref.step(1)[0])
    assert np.array_equal(env.reset(seed=4)[0], ref.reset(seed=4)[0])
    assert np.array_equal(env.step(0)[0], ref.step(0)[0])
    env.close()
    env.close()


def test_close_before_reset(task):
    env = gym.make(ibc(task))
    env.close()
    env.close()


# -- construction ----------------------------------------------------------------


def test_unknown_make_kwarg(task):
    exc = _raises_exactly(TypeError, gym.make, ibc(task), bogus=1)
    assert "bogus" in str(exc)
    with pytest.raises(TypeError):
        gym.make(task, bogus=1)


@pytest.mark.parametrize("env_index,exc", [(-1, ValueError), (-100, ValueError), ("1", TypeError),
                                           (1.5, TypeError), (1.0, TypeError), ([1], TypeError)])
def test_bad_env_index(task, env_index, exc):
    _raises_exactly(exc, gym.make, ibc(task), env_index=env_index)


def test_numpy_integer_env_index_accepted(task):
    a = gym.make(ibc(task), env_index=np.int64(1))
    b = gym.make(ibc(task), env_index=1)
    assert np.array_equal(a.reset(seed=0)[0], b.reset(seed=0)[0])


BAD_CONFIGS = [
    ("num_spurious=4 with 3 source dims", dict(env_index=1, num_spurious=4)),
    ("num_spurious=4 unseen", dict(env_index=3, num_spurious=4)),
    ("num_spurious=0", dict(env_index=1, num_spurious=0)),
    ("source_dims=[9]", dict(env_index=1, source_dims=[9])),
    ("source_dims=[]", dict(env_index=1, source_dims=[])),
    ("source_dims negative", dict(env_index=1, source_dims=[-1, 0, 1])),
    ("train_mixing 2x2", dict(env_index=1, train_mixing=[np.eye(2), np.eye(2)])),
    ("train_mixing 3x4", dict(env_index=0, train_mixing=[np.ones((3, 4))])),
    ("train_mixing not 2-d", dict(env_index=1, train_mixing=[np.ones(9)])),
    ("train_mixing empty", dict(env_index=1, train_mixing=[])),
    ("train_mixing nan", dict(env_index=1, train_mixing=[np.full((3, 3), np.nan)])),
    ("noise_std=-1", dict(env_index=1, noise_std=-1)),
    ("noise_std=nan", dict(env_index=1, noise_std=float("nan"))),
    ("noise_std=inf", dict(env_index=1, noise_std=float("inf"))),
    ("options without env_index: noise_std", dict(noise_std=0.1)),
    ("options without env_index: num_spurious", dict(num_spurious=3)),
    ("options without env_index: indicator", dict(indicator=False)),
    ("options without env_index: train_mixing", dict(train_mixing=[np.eye(3)])),
    ("options without env_index: source_dims", dict(source_dims=[0, 1, 2])),
    ("env_index too large", dict(env_index=2**40)),
]


@pytest.mark.parametrize("kwargs", [c[1] for c in BAD_CONFIGS], ids=[c[0] for c in BAD_CONFIGS])
def test_inconsistent_injection_config_raises_value_error(task, kwargs):
    _raises_exactly(ValueError, gym.make, ibc(task), **kwargs)
    _raises_exactly(ValueError, gym.make_vec, ibc(task), num_envs=2, **kwargs)


@pytest.mark.parametrize("kwargs", [dict(env_index=1, indicator=1), dict(env_index=1, num_spurious=2.5),
                                    dict(env_index=1, num_spurious="3")],
                         ids=["indicator=1", "num_spurious=2.5", "num_spurious='3'"])
def test_wrongly_typed_injection_config_raises_type_error(task, kwargs):
    _raises_exactly(TypeError, gym.make, ibc(task), **kwargs)


@pytest.mark.parametrize("seed", [-1, -(2**70), 1.5, "1", np.float64(2.0)])
def test_bad_seed_raises_gymnasium_error(task, seed):
    for env in (gym.make(ibc(task)), gym.make(ibc(task)).unwrapped):
        _raises_exactly(gym.error.Error, env.reset, seed=seed)
    with pytest.raises(gym.error.Error):
        gym.make(task).reset(seed=seed)
    # The env is still usable afterwards.
    env = gym.make(ibc(task))
    with pytest.raises(gym.error.Error):
        env.reset(seed=seed)
    ref = gym.make(task)
    assert np.array_equal(env.reset(seed=0)[0], ref.reset(seed=0)[0])


def test_large_seeds_accepted_like_gymnasium(task):
    """gymnasium takes any non-negative Python int as a seed (SeedSequence has no upper limit)."""
    for seed in (2**32, 2**64 - 1, 2**64, 2**100, 12345678901234567890123456789):
        ref = gym.make(task)
        ob, _ = ref.reset(seed=seed)
        env = gym.make(ibc(task))
        oa, _ = env.reset(seed=seed)
        assert np.array_equal(oa, ob), seed


# -- nothing panics ----------------------------------------------------------------

_FUZZ = r"""
import json, sys, warnings
warnings.simplefilter("ignore")
import numpy as np, gymnasium as gym, ibc_gym
kinds = {}
def attempt(tag, fn):
    try:
        fn()
        kinds[tag] = "ok"
    except BaseException as e:
        kinds[tag] = type(e).__module__ + "." + type(e).__name__ + ": " + str(e)[:200]
for task in ("CartPole-v1", "Acrobot-v1"):
    tid = "ibc_gym/" + task
    for ei in (None, 1, 3):
        env = gym.make(tid, env_index=ei).unwrapped
        attempt(f"{task}{ei} step-before-reset", lambda: env.step(0))
        env.reset(seed=0)
        for j, a in enumerate([2, 3, -1, 2**63, -2**63, 2**64, 1.0, float("nan"), "x", None, b"1", [], [1, 2],
                               np.array([]), np.zeros((0, 3)), np.array([np.nan]), np.array(["a"]), object(),
                               np.uint64(2**64 - 1), np.array(2**62), np.int8(-128), np.array([[[1]]])]):
            attempt(f"{task}{ei} act{j}", lambda: env.step(a))
        for j, o in enumerate([{"low": float("nan")}, {"low": -float("inf"), "high": float("inf")},
                               {"low": -1e308, "high": 1e308}, {"low": 1e30, "high": 1e30}, {"low": "x"}]):
            attempt(f"{task}{ei} opt{j}", lambda: env.reset(seed=0, options=o))
            attempt(f"{task}{ei} opt{j} step", lambda: [env.step(k % 2) for k in range(3)])
            attempt(f"{task}{ei} opt{j} render", lambda: gym.make(tid, render_mode="rgb_array", env_index=ei).unwrapped.render())
        for j, s in enumerate([-1, 2**64, 2**200, 1.5, "s", True]):
            attempt(f"{task}{ei} seed{j}", lambda: env.reset(seed=s))
        env.close()
        attempt(f"{task}{ei} closed-step", lambda: env.step(0))
        attempt(f"{task}{ei} closed-render", lambda: env.render())
        for j, kw in enumerate([dict(num_spurious=10**30), dict(source_dims=[10**30]), dict(source_dims=["a"]),
                                dict(train_mixing=[[[1e308] * 3] * 3]), dict(train_mixing=[[["a"] * 3] * 3]),
                                dict(noise_std=1e308), dict(num_spurious=1, source_dims=[0], train_mixing=[[[1.0]]])]):
            attempt(f"{task}{ei} cfg{j}", lambda: gym.make(tid, env_index=ei if ei is not None else 1, **kw).reset(seed=0))
    for j, kw in enumerate([dict(num_envs=0), dict(num_envs=-1), dict(num_envs=2.5), dict(num_envs=2, max_episode_steps=2**40),
                            dict(num_envs=2, num_threads=-1), dict(num_envs=2, num_threads=2.5),
                            dict(num_envs=2, autoreset_mode="bogus"), dict(num_envs=2, render_mode="bogus")]):
        attempt(f"{task} vec{j}", lambda: gym.make_vec(tid, **kw).reset(seed=0))
    v = gym.make_vec(tid, num_envs=3)
    attempt(f"{task} vec-before-reset", lambda: v.step(np.zeros(3, dtype=np.int64)))
    v.reset(seed=0)
    for j, a in enumerate([np.array([2**62, 0, 0]), np.array([0, 0, 0], dtype=np.uint64) + 2**63, np.zeros(0, np.int64),
                           np.zeros((3, 0), np.int64), np.array([np.nan] * 3), [0, 0, "a"], np.array([-1, 0, 0], np.int8)]):
        attempt(f"{task} vec-act{j}", lambda: v.step(a))
    attempt(f"{task} vec-ok", lambda: v.step(np.zeros(3, dtype=np.int64)))
print("KINDS=" + json.dumps(kinds))
"""


def test_no_input_crashes_or_panics():
    proc = run_python(_FUZZ, timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"interpreter died (rc={proc.returncode}): {out[-3000:]}"
    assert "panicked at" not in out, out[-3000:]
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("KINDS=")][-1]
    kinds = json.loads(line[len("KINDS="):])
    panics = {k: v for k, v in kinds.items() if "Panic" in v or "panicked" in v}
    assert panics == {}, panics
    # Every failure is one of the exceptions gymnasium users expect.
    allowed = ("builtins.AssertionError", "builtins.ValueError", "builtins.TypeError", "builtins.OverflowError",
               "gymnasium.error.")
    odd = {k: v for k, v in kinds.items() if v != "ok" and not v.startswith(allowed)}
    assert odd == {}, odd
    assert kinds["CartPole-v1 vec-ok"] == "ok" and kinds["Acrobot-v1 vec-ok"] == "ok"


# -- kwargs of another task, subclasses, seeds of a shared generator ------------


OTHER_TASK_KWARGS = {
    "CartPole-v1": {"lunar_lander": '{"continuous": true}'},
    "Acrobot-v1": {"sutton_barto_reward": True, "lunar_lander": "{}"},
    "LunarLander-v3": {"sutton_barto_reward": False},
}


@pytest.mark.parametrize("task_id", sorted(OTHER_TASK_KWARGS))
def test_another_tasks_kwargs_raise_type_error(task_id):
    for key, value in OTHER_TASK_KWARGS[task_id].items():
        exc = _raises_exactly(TypeError, gym.make, ibc(task_id), **{key: value})
        assert key in str(exc)
        exc = _raises_exactly(TypeError, gym.make_vec, ibc(task_id), num_envs=2, **{key: value})
        assert key in str(exc)
    # The reference: Acrobot takes no sutton_barto_reward either.
    with pytest.raises(TypeError, match="sutton_barto_reward"):
        gym.make("Acrobot-v1", sutton_barto_reward=True)


def test_subclass_step_overrides_are_called(task):
    single_cls = type(gym.make(ibc(task)).unwrapped)
    vector_cls = type(gym.make_vec(ibc(task), num_envs=2))

    class Scaled(single_cls):
        def step(self, action):
            obs, r, term, trunc, info = super().step(action)
            return obs, 10 * r, term, trunc, {"scaled": True}

    class ScaledVec(vector_cls):
        def step(self, actions):
            obs, r, term, trunc, info = super().step(actions)
            return obs, 10 * r, term, trunc, {"scaled": True}

    env, plain = Scaled(), single_cls()
    env.reset(seed=0)
    plain.reset(seed=0)
    out, ref = env.step(0), plain.step(0)
    assert out[1] == 10 * ref[1] and out[4] == {"scaled": True}
    vec, vplain = ScaledVec(num_envs=2), vector_cls(num_envs=2)
    vec.reset(seed=0)
    vplain.reset(seed=0)
    acts = np.zeros(2, dtype=np.int64)
    out, ref = vec.step(acts), vplain.step(acts)
    assert np.array_equal(out[1], 10 * ref[1]) and out[4] == {"scaled": True}


def test_vector_step_before_reset_raises_reset_needed_as_sync_vector_env(task):
    v = gym.make_vec(ibc(task), num_envs=3)
    _raises_exactly(gym.error.ResetNeeded, v.step, np.zeros(3, dtype=np.int64))
    ref = gym.make_vec(task, num_envs=3, vectorization_mode="sync")
    with pytest.raises(gym.error.ResetNeeded):
        ref.step(np.zeros(3, dtype=np.int64))
    # Reading np_random does not reset the copies (gymnasium's VectorEnv
    # makes a generator from OS entropy).
    assert isinstance(v.np_random, np.random.Generator)
    _raises_exactly(gym.error.ResetNeeded, v.step, np.zeros(3, dtype=np.int64))
    obs, _ = v.reset(seed=0)
    assert obs.shape[0] == 3


def test_shared_generator_vector_env_rejects_seed_lists_as_gymnasium():
    """CartPole's default vector env has one batch generator, like gymnasium's
    CartPoleVectorEnv, which takes one seed: a list raises there too."""
    v = gym.make_vec(ibc("CartPole-v1"), num_envs=3)
    exc = _raises_exactly(gym.error.Error, v.reset, seed=[0, 1, 2])
    ref = gym.make_vec("CartPole-v1", num_envs=3)
    with pytest.raises(gym.error.Error) as theirs:
        ref.reset(seed=[0, 1, 2])
    assert str(exc) == str(theirs.value)
    # Per-env copies take a list, as SyncVectorEnv.
    v = gym.make_vec(ibc("CartPole-v1"), num_envs=3, rng_mode="per_env")
    a = v.reset(seed=[0, 1, 2])[0]
    b = v.reset(seed=[0, 5, 2])[0]
    assert np.array_equal(a[0], b[0]) and not np.array_equal(a[1], b[1])


def test_injection_kwargs_out_of_range_raise_value_or_type_error():
    make = gym.make
    cp = ibc("CartPole-v1")
    _raises_exactly(ValueError, make, cp, env_index=2**63)
    _raises_exactly(ValueError, make, cp, env_index=2**32)
    exc = _raises_exactly(ValueError, make, cp, env_index=1, train_mixing=[np.eye(3), [[np.nan, 0, 0], [0, 1, 0], [0, 0, 1]]])
    assert "non-finite" in str(exc)
    _raises_exactly(ValueError, make, cp, env_index=1, train_mixing=[np.eye(3), np.full((3, 3), 1e300)])
    _raises_exactly(ValueError, make, cp, env_index=1, noise_std=1e300)
    _raises_exactly(TypeError, make, cp, env_index=1, source_dims=[1.5, 2.7, 3.9])
    exc = _raises_exactly(ValueError, make, cp, env_index=0, num_spurious=2)
    assert "num_spurious" in str(exc) and "train_mixing" in str(exc)
    _raises_exactly(ValueError, ibc_gym_unseen_mixing(), "CartPole-v1", -1)
    _raises_exactly(ValueError, ibc_gym_unseen_mixing(), "CartPole-v1", 2**40)
    _raises_exactly(TypeError, ibc_gym_unseen_mixing(), "CartPole-v1", 1.0)
    _raises_exactly(ValueError, ibc_gym_unseen_mixing(), "CartPole-v1", 3, 3, 0)


def ibc_gym_unseen_mixing():
    import ibc_gym

    return ibc_gym.unseen_mixing


def test_partial_reset_is_refused_not_ignored(task):
    v = gym.make_vec(ibc(task), num_envs=3)
    v.reset(seed=0)
    mask = np.array([True, False, False])
    exc = _raises_exactly(NotImplementedError, v.reset, options={"reset_mask": mask})
    assert "vectorization_mode='sync'" in str(exc)
    # The way the message points to gives SyncVectorEnv's partial reset on our envs.
    sync = gym.make_vec(ibc(task), num_envs=3, vectorization_mode="sync")
    sync.reset(seed=0)
    before = sync.step(np.zeros(3, dtype=np.int64))[0]
    after, _ = sync.reset(options={"reset_mask": mask})
    assert np.array_equal(after[1:], before[1:]) and not np.array_equal(after[0], before[0])


@pytest.mark.parametrize("task_id", ["CartPole-v1", "Acrobot-v1"])
def test_setting_the_state_works_as_in_gymnasium(task_id):
    ours, theirs = gym.make(ibc(task_id)).unwrapped, gym.make(task_id).unwrapped
    ours.reset(seed=0)
    theirs.reset(seed=0)
    # gymnasium's CartPole computes a float32 state in float32 (numpy 2's
    # scalar rules); ours keeps its float64 state, so only float64 matches.
    for dtype in (np.float64,) if task_id == "CartPole-v1" else (np.float64, np.float32):
        start = np.array([0.1, -0.2, 0.03, 0.4], dtype=dtype)
        ours.state = start.copy()
        theirs.state = start.copy()
        assert np.array_equal(ours.state, theirs.state) and ours.state.dtype == theirs.state.dtype
        for t in range(20):
            a, b = ours.step(t % 2), theirs.step(t % 2)
            assert np.array_equal(a[0], b[0]) and a[1:3] == b[1:3], (dtype, t)
            if a[2]:
                break
    _raises_exactly(ValueError, setattr, ours, "state", [1.0, 2.0])
    _raises_exactly(ValueError, setattr, ours, "state", [np.nan, 0, 0, 0])
    fresh = gym.make(ibc(task_id)).unwrapped
    _raises_exactly(gym.error.ResetNeeded, setattr, fresh, "state", [0.0, 0.0, 0.0, 0.0])


GYM_CONSTANTS = {
    "CartPole-v1": ["gravity", "masscart", "masspole", "total_mass", "length", "polemass_length", "force_mag",
                    "tau", "kinematics_integrator", "theta_threshold_radians", "x_threshold"],
    "Acrobot-v1": ["dt", "LINK_LENGTH_1", "LINK_LENGTH_2", "LINK_MASS_1", "LINK_MASS_2", "LINK_COM_POS_1",
                   "LINK_COM_POS_2", "LINK_MOI", "MAX_VEL_1", "MAX_VEL_2", "AVAIL_TORQUE", "torque_noise_max",
                   "book_or_nips"],
}


@pytest.mark.parametrize("task_id", sorted(GYM_CONSTANTS))
def test_bad_attribute_values_raise_and_change_nothing(task_id):
    env = gym.make(ibc(task_id)).unwrapped
    ref = gym.make(task_id).unwrapped
    env.reset(seed=0)
    ref.reset(seed=0)
    numeric = [n for n in GYM_CONSTANTS[task_id] if n not in ("kinematics_integrator", "book_or_nips", "AVAIL_TORQUE")]
    for name in numeric:
        before = getattr(env, name)
        _raises_exactly(TypeError, setattr, env, name, "1.0")
        _raises_exactly(TypeError, setattr, env, name, None)
        _raises_exactly(ValueError, setattr, env, name, float("nan"))
        _raises_exactly(ValueError, setattr, env, name, float("inf"))
        assert getattr(env, name) == before, name
    if task_id == "Acrobot-v1":
        _raises_exactly(ValueError, setattr, env, "AVAIL_TORQUE", [1.0, 2.0])
        _raises_exactly(TypeError, setattr, env, "AVAIL_TORQUE", 1.0)
        _raises_exactly(TypeError, setattr, env, "AVAIL_TORQUE", [1.0, "a", 0.0])
        assert env.AVAIL_TORQUE == (-1.0, 0.0, 1.0)
    # Nothing changed: still step for step with gymnasium.
    for k in range(5):
        assert np.array_equal(env.step(k % 2)[0], ref.step(k % 2)[0])


@pytest.mark.parametrize("task_id", sorted(GYM_CONSTANTS))
def test_gymnasium_attributes_are_there(task_id):
    ours, theirs = gym.make(ibc(task_id)).unwrapped, gym.make(task_id).unwrapped
    for name in GYM_CONSTANTS[task_id]:
        mine, ref = getattr(ours, name), getattr(theirs, name)
        assert (list(mine) == list(ref)) if name == "AVAIL_TORQUE" else mine == ref, name
    if task_id == "CartPole-v1":
        assert ours.sutton_barto_reward is theirs._sutton_barto_reward is False
        ours.reset(seed=0)
        theirs.reset(seed=0)
        assert ours.steps_beyond_terminated is theirs.steps_beyond_terminated is None


def test_lunar_lander_arguments_are_readable():
    env = gym.make("ibc_gym/LunarLander-v3", gravity=-9.0, enable_wind=True, wind_power=5.0,
                   turbulence_power=0.5).unwrapped
    assert (env.gravity, env.enable_wind, env.wind_power, env.turbulence_power) == (-9.0, True, 5.0, 0.5)
    assert env.continuous is False
    # continuous fixes the action space: read-only.
    _raises_exactly(AttributeError, setattr, env, "continuous", True)
    # gymnasium's constructor check, at the assignment.
    _raises_exactly(AssertionError, setattr, env, "gravity", -13.0)
    _raises_exactly(AssertionError, setattr, env, "gravity", 0.5)
    _raises_exactly(ValueError, setattr, env, "wind_power", float("nan"))
    assert env.gravity == -9.0 and env.wind_power == 5.0


@pytest.mark.parametrize("task_id", ["CartPole-v1", "Acrobot-v1"])
def test_reading_np_random_before_reset_keeps_unseeded_resets_random(task_id):
    first = []
    for _ in range(2):
        v = gym.make_vec(ibc(task_id), num_envs=3, env_index=0)
        assert isinstance(v.np_random, np.random.Generator)
        obs, _ = v.reset()
        # Copies start apart (their own entropy), and so do the spurious dims' noise.
        assert not np.array_equal(obs[1], obs[2])
        first.append(obs)
    assert not np.array_equal(first[0], first[1])


def test_np_random_set_before_reset_drives_the_first_reset():
    # Shared generator (CartPole): the whole batch's start states come from it.
    a, b = (gym.make_vec(ibc("CartPole-v1"), num_envs=3) for _ in range(2))
    a.np_random = np.random.default_rng(5)
    b.np_random = np.random.default_rng(5)
    assert np.array_equal(a.reset()[0], b.reset()[0])
    # One generator per copy (Acrobot): copy 0's is the one set, the others' from entropy.
    a, b = (gym.make_vec(ibc("Acrobot-v1"), num_envs=3) for _ in range(2))
    a.np_random = np.random.default_rng(5)
    b.np_random = np.random.default_rng(5)
    oa, ob = a.reset()[0], b.reset()[0]
    assert np.array_equal(oa[0], ob[0]) and not np.array_equal(oa[1:], ob[1:])
