"""The multi-environment injection: x = [s, s[src] @ M_e + noise, e]."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import ibc_gym
from helpers import BASE_DIM, N_ACTIONS, ibc, run_python

M_TRAIN = {0: np.eye(3), 1: np.ones((3, 3)) + np.eye(3)}
NOISE_TOL = 0.01  # 10 sigma of the default noise std 0.001


def _episode(task, env_index=None, seed=0, steps=300, **kwargs):
    """Observations of one seeded episode (reset included) under random actions, with resets on episode ends."""
    env = gym.make(ibc(task), env_index=env_index, **kwargs)
    obs, _ = env.reset(seed=seed)
    out = [obs.copy()]
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        obs, _, te, tr, _ = env.step(int(rng.integers(N_ACTIONS[task])))
        out.append(obs.copy())
        if te or tr:
            obs, _ = env.reset()
            out.append(obs.copy())
    return np.stack(out), env


def _parts(task, x):
    n = BASE_DIM[task]
    return x[:, :n], x[:, n:n + 3], x[:, n + 3:]


@pytest.mark.parametrize("env_index", [0, 1])
def test_training_environments(task, env_index):
    x, env = _episode(task, env_index)
    s, spur, ind = _parts(task, x)
    assert x.dtype == np.float32
    expected = s[:, -3:].astype(np.float64) @ M_TRAIN[env_index]
    diff = np.abs(spur - expected)
    assert diff.max() < NOISE_TOL, diff.max()
    assert diff.max() > 0, "the default noise std is 0.001, the spurious dims must not be exact"
    assert np.all(ind == env_index)
    assert ind.shape[1] == 1
    inj = env.unwrapped.injection
    assert inj["env_index"] == env_index and inj["is_training"] is True
    assert np.array_equal(inj["mixing"], M_TRAIN[env_index])
    assert inj["noise_std"] == 0.001
    assert inj["source_dims"] == list(range(BASE_DIM[task] - 3, BASE_DIM[task]))


def test_cartpole_env0_dims_within_noise():
    """The brief's statement for CartPole env 0: obs[4:7] ~= obs[1:4], obs[7] == 0."""
    x, _ = _episode("CartPole-v1", 0)
    assert np.all(np.abs(x[:, 4:7] - x[:, 1:4]) < NOISE_TOL)
    assert np.all(x[:, 7] == 0)
    x, _ = _episode("CartPole-v1", 1)
    assert np.all(np.abs(x[:, 4:7] - x[:, 1:4].astype(np.float64) @ (np.ones((3, 3)) + np.eye(3))) < NOISE_TOL)
    assert np.all(x[:, 7] == 1)


def test_noise_statistics(task):
    x, _ = _episode(task, 0, steps=500)
    s, spur, _ = _parts(task, x)
    noise = (spur - s[:, -3:]).ravel()
    assert abs(noise.mean()) < 3e-4
    assert 0.0008 < noise.std() < 0.0012, noise.std()
    x, _ = _episode(task, 0, steps=500, noise_std=0.05)
    s, spur, _ = _parts(task, x)
    assert 0.04 < (spur - s[:, -3:]).std() < 0.06


def test_noise_is_reproducible_and_seeded(task):
    a, _ = _episode(task, 1, seed=4)
    b, _ = _episode(task, 1, seed=4)
    assert np.array_equal(a, b)
    env = gym.make(ibc(task), env_index=1)
    o1, _ = env.reset(seed=5)
    o2, _ = gym.make(ibc(task), env_index=1).reset(seed=6)
    o3, _ = gym.make(ibc(task), env_index=1).reset(seed=5)
    n = BASE_DIM[task]
    assert np.array_equal(o1, o3)
    assert not np.array_equal(o1[n:n + 3], o2[n:n + 3])


@pytest.mark.parametrize("env_index", [2, 3, 7])
def test_unseen_environments(task, env_index):
    x, env = _episode(task, env_index)
    s, spur, ind = _parts(task, x)
    inj = env.unwrapped.injection
    m = inj["mixing"]
    assert inj["is_training"] is False
    assert m.shape == (3, 3)
    assert np.allclose(m.T @ m, np.eye(3), atol=1e-10), "unseen mixing must be orthonormal"
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-10)
    assert np.array_equal(m, ibc_gym.unseen_mixing(task, env_index))
    assert np.all(np.abs(spur - s[:, -3:].astype(np.float64) @ m) < NOISE_TOL)
    assert np.all(ind == env_index)


def test_unseen_matrices_differ():
    mats = {(t, e): ibc_gym.unseen_mixing(t, e) for t in ("CartPole-v1", "Acrobot-v1") for e in (2, 3, 4)}
    keys = list(mats)
    for i in range(len(keys)):
        for j in range(i + 1, len(keys)):
            assert not np.allclose(mats[keys[i]], mats[keys[j]]), (keys[i], keys[j])
        # Not a training matrix either.
        assert not np.allclose(mats[keys[i]], np.eye(3))


_MATS = r"""
import json, gymnasium as gym, ibc_gym
out = {}
for t in ("CartPole-v1", "Acrobot-v1"):
    for e in (2, 3, 11):
        env = gym.make("ibc_gym/" + t, env_index=e)
        out[f"{t}/{e}"] = [env.unwrapped.injection["mixing"].tolist(), ibc_gym.unseen_mixing(t, e).tolist()]
print(json.dumps(out))
"""


def test_unseen_matrix_is_the_same_across_processes():
    results = []
    for _ in range(2):
        proc = run_python(_MATS)
        assert proc.returncode == 0, proc.stderr
        results.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    assert results[0] == results[1]
    for key, (from_env, from_fn) in results[0].items():
        t, e = key.split("/")
        here = gym.make(ibc(t), env_index=int(e)).unwrapped.injection["mixing"]
        assert np.array_equal(np.array(from_env), here), key
        assert np.array_equal(np.array(from_fn), here), key
    assert results[0]["CartPole-v1/2"][0] != results[0]["CartPole-v1/3"][0]
    assert results[0]["Acrobot-v1/2"][0] != results[0]["Acrobot-v1/3"][0]


@pytest.mark.parametrize("env_index", [0, 1, 3])
def test_true_dims_bit_identical_to_plain(task, env_index):
    x, _ = _episode(task, env_index, seed=9, steps=800)
    p, _ = _episode(task, None, seed=9, steps=800)
    assert x.shape[0] == p.shape[0]
    assert np.array_equal(x[:, :BASE_DIM[task]], p)
    # And the plain env is gymnasium's.
    ref = gym.make(task)
    ob, _ = ref.reset(seed=9)
    assert np.array_equal(ob, p[0])


def test_true_dims_identical_through_step_results(task):
    """Rewards, terminated, truncated do not depend on the injection."""
    a, b = gym.make(ibc(task), env_index=1), gym.make(ibc(task))
    a.reset(seed=2)
    b.reset(seed=2)
    rng = np.random.default_rng(2)
    for _ in range(600):
        act = int(rng.integers(N_ACTIONS[task]))
        ra, rb = a.step(act), b.step(act)
        assert ra[1:4] == rb[1:4] and type(ra[1]) is type(rb[1])
        if rb[2] or rb[3]:
            a.reset()
            b.reset()


def test_true_cause_mask_and_spaces(task):
    n = BASE_DIM[task]
    for e in (0, 1, 3):
        env = gym.make(ibc(task), env_index=e)
        mask = env.unwrapped.true_cause_mask
        assert mask.dtype == np.bool_
        assert mask.tolist() == [True] * n + [False] * 4
        assert env.observation_space.shape == (n + 4,)
        assert env.observation_space.dtype == np.float32
        x, _ = _episode(task, e, steps=200)
        for row in x:
            assert env.observation_space.contains(row), row
        # The true dims keep the plain task's bounds.
        plain = gym.make(task).observation_space
        assert np.array_equal(env.observation_space.low[:n], plain.low)
        assert np.array_equal(env.observation_space.high[:n], plain.high)
        assert env.observation_space.low[-1] <= e <= env.observation_space.high[-1]
    plain = gym.make(ibc(task))
    assert plain.unwrapped.true_cause_mask.tolist() == [True] * n
    assert plain.unwrapped.injection is None
    assert plain.observation_space.shape == (n,)


def test_observation_dims_per_task():
    assert gym.make(ibc("CartPole-v1"), env_index=1).observation_space.shape == (8,)
    assert gym.make(ibc("Acrobot-v1"), env_index=1).observation_space.shape == (10,)
    assert gym.make(ibc("CartPole-v1"), env_index=1).reset(seed=0)[0].shape == (8,)
    assert gym.make(ibc("Acrobot-v1"), env_index=1).reset(seed=0)[0].shape == (10,)


@pytest.mark.parametrize("env_index", [0, 1, 3])
def test_noise_std_zero_is_exact(task, env_index):
    x, env = _episode(task, env_index, noise_std=0.0)
    s, spur, ind = _parts(task, x)
    m = env.unwrapped.injection["mixing"]
    if env_index == 0:
        assert np.array_equal(spur, s[:, -3:])
    expected = (s[:, -3:].astype(np.float64) @ m).astype(np.float32)
    assert np.allclose(spur, expected, rtol=1e-6, atol=1e-7), np.abs(spur - expected).max()
    assert env.unwrapped.injection["noise_std"] == 0.0


def test_indicator_false_drops_last_dim(task):
    n = BASE_DIM[task]
    x, env = _episode(task, 1, indicator=False)
    assert x.shape[1] == n + 3
    assert env.observation_space.shape == (n + 3,)
    assert env.unwrapped.true_cause_mask.tolist() == [True] * n + [False] * 3
    with_ind, _ = _episode(task, 1)
    assert np.array_equal(x, with_ind[:, :-1])


def test_custom_train_mixing(task):
    mats = [np.array([[0.5, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 3.0]]),
            np.array([[1.0, 2.0, 3.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 1.0]])]
    for e in (0, 1):
        x, env = _episode(task, e, train_mixing=mats, noise_std=0.0)
        s, spur, ind = _parts(task, x)
        assert np.array_equal(env.unwrapped.injection["mixing"], mats[e])
        assert env.unwrapped.injection["is_training"] is True
        assert np.allclose(spur, s[:, -3:].astype(np.float64) @ mats[e], rtol=1e-6, atol=1e-6)
        assert np.all(ind == e)
    # Lists of lists are accepted as well, and environments past the list are unseen.
    x, env = _episode(task, 2, train_mixing=[m.tolist() for m in mats])
    assert env.unwrapped.injection["is_training"] is False
    assert np.array_equal(env.unwrapped.injection["mixing"], ibc_gym.unseen_mixing(task, 2))


def test_custom_source_dims_and_k(task):
    n = BASE_DIM[task]
    m0 = np.array([[1.0, 0.0], [0.0, 1.0]])
    m1 = np.array([[2.0, -1.0], [0.5, 1.0]])
    kw = dict(source_dims=[0, 2], num_spurious=2, train_mixing=[m0, m1], noise_std=0.0)
    x, env = _episode(task, 1, **kw)
    assert x.shape[1] == n + 3
    assert env.unwrapped.true_cause_mask.tolist() == [True] * n + [False] * 3
    assert np.allclose(x[:, n:n + 2], x[:, [0, 2]].astype(np.float64) @ m1, rtol=1e-6, atol=1e-6)
    assert np.all(x[:, -1] == 1)
    # An unseen environment with k = 2 < d = 3 gets a d x k matrix with orthonormal columns.
    x, env = _episode(task, 5, source_dims=[0, 1, 2], num_spurious=2,
                      train_mixing=[np.eye(3)[:, :2], np.ones((3, 2))])
    m = env.unwrapped.injection["mixing"]
    assert m.shape == (3, 2)
    assert np.allclose(m.T @ m, np.eye(2), atol=1e-10)
    assert x.shape[1] == n + 3


def test_env_index_via_module_prefix_make():
    """gymnasium.make("ibc_gym:ibc_gym/CartPole-v1", env_index=1) is the spurious env.

    The registered ``ibc_gym/...`` ids take ``env_index`` (docs/python.md), also
    through the ``module:id`` form that imports the package on the fly.
    """
    a = gym.make("ibc_gym:ibc_gym/CartPole-v1", env_index=1)
    b = gym.make(ibc("CartPole-v1"), env_index=1)
    assert np.array_equal(a.reset(seed=1)[0], b.reset(seed=1)[0])
