"""The entangled observation mode: ``x' = [A @ x[:-1], e]`` with one fixed orthogonal ``A``.

``make(..., env_index=e, entangle=True)`` (seed 0) or ``entangle={"seed": s}``
mixes every dim but the indicator with the same matrix in every
environment, so no single coordinate is the true state.
"""

from __future__ import annotations

import json
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from helpers import ibc

TASKS = ("CartPole-v1", "Acrobot-v1", "LunarLander-v3", "LunarLanderContinuous-v3")
BASE_DIM = {"CartPole-v1": 4, "Acrobot-v1": 6, "LunarLander-v3": 8, "LunarLanderContinuous-v3": 8}


def observations(env, seed: int, n: int, action_seed: int = 0) -> list[np.ndarray]:
    """``n`` random steps from ``reset(seed)``, restarting episodes that end."""
    env.action_space.seed(action_seed)
    out = [env.reset(seed=seed)[0]]
    for _ in range(n):
        obs, _, term, trunc, _ = env.step(env.action_space.sample())
        out.append(obs)
        if term or trunc:
            out.append(env.reset()[0])
    return out


def test_the_matrix_is_fixed_seeded_and_orthogonal():
    a = gym.make(ibc("CartPole-v1"), env_index=1, entangle=True).unwrapped.entangle_matrix
    assert a.dtype == np.float64 and a.shape == (7, 7)
    assert not a.flags.writeable
    np.testing.assert_allclose(a @ a.T, np.eye(7), atol=1e-12)
    for e in (0, 1, 3):
        b = gym.make(ibc("CartPole-v1"), env_index=e, entangle={"seed": 0}).unwrapped.entangle_matrix
        assert np.array_equal(a, b), f"environment {e}"
    vec = gym.make_vec(ibc("CartPole-v1"), num_envs=2, env_index=3, entangle=True)
    assert np.array_equal(vec.entangle_matrix, a)
    other = gym.make(ibc("CartPole-v1"), env_index=1, entangle={"seed": 3}).unwrapped.entangle_matrix
    assert not np.array_equal(a, other)
    acro = gym.make(ibc("Acrobot-v1"), env_index=1, entangle=True).unwrapped.entangle_matrix
    assert acro.shape == (9, 9)
    # A copy: writing to one never changes the env's matrix.
    c = np.array(a)
    c[0, 0] = 5.0
    assert np.array_equal(gym.make(ibc("CartPole-v1"), env_index=1, entangle=True).unwrapped.entangle_matrix, a)


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("env_index", [0, 1, 3])
def test_unmixing_recovers_the_plain_observation(task, env_index):
    plain = gym.make(ibc(task), env_index=env_index)
    mixed = gym.make(ibc(task), env_index=env_index, entangle={"seed": 5})
    a = mixed.unwrapped.entangle_matrix
    xs, ys = observations(plain, 7, 200), observations(mixed, 7, 200)
    assert len(xs) == len(ys)
    for t, (x, y) in enumerate(zip(xs, ys)):
        assert y.dtype == np.float32 and y.shape == x.shape
        np.testing.assert_allclose(a.T @ y[:-1].astype(np.float64), x[:-1], atol=1e-5, rtol=1e-5, err_msg=f"t={t}")
        assert y[-1] == x[-1] == env_index, "the indicator is not mixed"
    # No single coordinate is a true dim: the entangled dims differ from the raw ones.
    assert not np.allclose(np.asarray(xs)[:, : BASE_DIM[task]], np.asarray(ys)[:, : BASE_DIM[task]])


def test_same_seed_same_observations_and_copycat_is_mixed():
    kw = dict(env_index=1, entangle={"seed": 2}, copycat=True)
    a = observations(gym.make(ibc("Acrobot-v1"), **kw), 3, 100)
    b = observations(gym.make(ibc("Acrobot-v1"), **kw), 3, 100)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    env = gym.make(ibc("Acrobot-v1"), **kw)
    assert env.unwrapped.entangle_matrix.shape == (10, 10)
    assert env.observation_space.shape == (11,)


@pytest.mark.parametrize("task", ["CartPole-v1", "Acrobot-v1", "LunarLanderContinuous-v3"])
def test_the_vector_env_matches_single_envs_bit_for_bit(task):
    n = 3
    vec = gym.make_vec(ibc(task), num_envs=n, env_index=3, entangle={"seed": 1}, rng_mode="per_env")
    singles = [gym.make(ibc(task), env_index=3, entangle={"seed": 1}) for _ in range(n)]
    assert vec.single_observation_space == singles[0].observation_space
    obs, _ = vec.reset(seed=10)
    for i, env in enumerate(singles):
        assert np.array_equal(obs[i], env.reset(seed=10 + i)[0])
    vec.action_space.seed(4)
    alive = [True] * n
    for t in range(150):
        actions = vec.action_space.sample()
        obs, _, term, trunc, _ = vec.step(actions)
        for i, env in enumerate(singles):
            if not alive[i]:
                continue
            o, _, te, tr, _ = env.step(actions[i])
            assert np.array_equal(obs[i], o), f"step {t} copy {i}"
            alive[i] = not (te or tr)


def test_pickling_preserves_the_entangling():
    for make in (
        lambda: gym.make(ibc("Acrobot-v1"), env_index=1, entangle={"seed": 9}),
        lambda: gym.make_vec(ibc("Acrobot-v1"), num_envs=2, env_index=1, entangle={"seed": 9}),
    ):
        env = make()
        env.reset(seed=1)
        for _ in range(5):
            env.step(env.action_space.sample())
        clone = pickle.loads(pickle.dumps(env))
        target = env.unwrapped if hasattr(env, "unwrapped") else env
        ctarget = clone.unwrapped if hasattr(clone, "unwrapped") else clone
        assert np.array_equal(target.entangle_matrix, ctarget.entangle_matrix)
        env.action_space.seed(2)
        for _ in range(10):
            a = env.action_space.sample()
            assert np.array_equal(env.step(a)[0], clone.step(a)[0])


def test_check_env_passes():
    for task in ("Acrobot-v1", "LunarLanderContinuous-v3"):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(gym.make(ibc(task), env_index=1, entangle=True).unwrapped)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # gymnasium's own CartPole warns about its infinite velocity bounds; mixed, they spread.
        warnings.filterwarnings("ignore", message=".*(maximum value is infinity|minimum value is -infinity).*")
        check_env(gym.make(ibc("CartPole-v1"), env_index=3, entangle={"seed": 4}).unwrapped)


@pytest.mark.parametrize("task", TASKS)
def test_observations_stay_in_the_observation_space(task):
    for e in (0, 1, 3):
        env = gym.make(ibc(task), env_index=e, entangle={"seed": e})
        space = env.observation_space
        for t, x in enumerate(observations(env, 11, 300, action_seed=e)):
            assert space.contains(x), f"e={e} t={t}: {x} not in {space}"
    if task != "CartPole-v1":
        assert np.isfinite(space.low).all() and np.isfinite(space.high).all()


def test_the_bounds_are_the_mixed_box():
    plain = gym.make(ibc("Acrobot-v1"), env_index=3).observation_space
    env = gym.make(ibc("Acrobot-v1"), env_index=3, entangle=True)
    a = env.unwrapped.entangle_matrix
    lo, hi = plain.low[:-1].astype(np.float64), plain.high[:-1].astype(np.float64)
    want_lo = np.minimum(a * lo, a * hi).sum(axis=1)
    want_hi = np.maximum(a * lo, a * hi).sum(axis=1)
    space = env.observation_space
    np.testing.assert_allclose(space.low[:-1], want_lo, rtol=1e-6)
    np.testing.assert_allclose(space.high[:-1], want_hi, rtol=1e-6)
    assert (space.low[:-1] <= want_lo).all() and (space.high[:-1] >= want_hi).all()
    assert (space.low[-1], space.high[-1]) == (plain.low[-1], plain.high[-1])


def test_the_true_cause_mask_is_undefined():
    env = gym.make(ibc("CartPole-v1"), env_index=1, entangle=True)
    with pytest.raises(ValueError, match="undefined in entangled mode"):
        env.unwrapped.true_cause_mask
    vec = gym.make_vec(ibc("CartPole-v1"), num_envs=2, env_index=1, entangle=True)
    with pytest.raises(ValueError, match="undefined in entangled mode"):
        vec.true_cause_mask
    inj = env.unwrapped.injection
    assert inj["entangle"]["seed"] == 0
    assert np.array_equal(inj["entangle"]["matrix"], env.unwrapped.entangle_matrix)


@pytest.mark.parametrize("entangle", [None, False])
def test_without_entangle_nothing_changes(entangle):
    base = gym.make(ibc("CartPole-v1"), env_index=1)
    env = gym.make(ibc("CartPole-v1"), env_index=1, entangle=entangle)
    assert env.unwrapped.entangle_matrix is None
    assert env.unwrapped.true_cause_mask.tolist() == [True] * 4 + [False] * 4
    assert env.observation_space == base.observation_space
    assert all(np.array_equal(x, y) for x, y in zip(observations(base, 3, 50), observations(env, 3, 50), strict=True))
    assert "entangle" not in env.unwrapped._core.spec_json()
    assert "entangle" not in json.dumps(env.unwrapped.injection, default=lambda o: o.tolist())
    assert gym.make(ibc("CartPole-v1")).unwrapped.entangle_matrix is None


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(entangle=True), ValueError, "entangle needs an env_index"),
        (dict(entangle={"seed": 1}), ValueError, "entangle needs an env_index"),
        (dict(env_index=1, entangle=1), TypeError, "entangle must be a bool"),
        (dict(env_index=1, entangle="yes"), TypeError, "entangle must be a bool"),
        (dict(env_index=1, entangle=[3]), TypeError, "entangle must be a bool"),
        (dict(env_index=1, entangle={"seed": 1, "scale": 2}), TypeError, "unknown keys \\['scale'\\]"),
        (dict(env_index=1, entangle={"seed": -1}), ValueError, "non-negative"),
        (dict(env_index=1, entangle={"seed": 2**64}), ValueError, "non-negative"),
        (dict(env_index=1, entangle={"seed": 1.5}), TypeError, "seed must be an int"),
        (dict(env_index=1, entangle={"seed": "3"}), TypeError, "seed must be an int"),
        (dict(env_index=1, entangle={"seed": True}), TypeError, "seed must be an int"),
        (dict(env_index=1, num_spurious=0, copycat=True, entangle=True), ValueError, "entangle needs spurious dims"),
    ],
)
def test_bad_input(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        gym.make(ibc("CartPole-v1"), **kwargs)
    with pytest.raises(exc, match=match):
        gym.make_vec(ibc("Acrobot-v1"), num_envs=2, **kwargs)


def test_numpy_seeds_and_bools_are_accepted():
    a = gym.make(ibc("CartPole-v1"), env_index=0, entangle={"seed": np.int64(3)}).unwrapped.entangle_matrix
    b = gym.make(ibc("CartPole-v1"), env_index=0, entangle={"seed": 3}).unwrapped.entangle_matrix
    assert np.array_equal(a, b)
    c = gym.make(ibc("CartPole-v1"), env_index=0, entangle=np.bool_(True)).unwrapped.entangle_matrix
    assert np.array_equal(c, gym.make(ibc("CartPole-v1"), env_index=0, entangle={}).unwrapped.entangle_matrix)
