"""Pickling and deep-copying single envs mid-episode."""

from __future__ import annotations

import copy
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

from helpers import N_ACTIONS, ibc, records_diff, rng_state, rollout

COPIERS = {
    "pickle": lambda e: pickle.loads(pickle.dumps(e)),
    "pickle-p2": lambda e: pickle.loads(pickle.dumps(e, protocol=2)),
    "deepcopy": copy.deepcopy,
}


@pytest.mark.parametrize("how", list(COPIERS))
@pytest.mark.parametrize("wrapped", [True, False], ids=["make", "unwrapped"])
@pytest.mark.parametrize("env_index", [None, 1, 3])
def test_copy_mid_episode_continues_identically(task, env_index, wrapped, how):
    def fresh():
        env = gym.make(ibc(task), env_index=env_index)
        return env if wrapped else env.unwrapped

    rng = np.random.default_rng(0)
    n = N_ACTIONS[task]
    head = [int(a) for a in rng.integers(n, size=137)]
    tail = [int(a) for a in rng.integers(n, size=900)]

    original, twin = fresh(), fresh()
    rollout(original, head, seed=21)
    rollout(twin, head, seed=21)
    clone = COPIERS[how](original)

    assert type(clone) is type(original)
    assert type(clone.unwrapped) is type(original.unwrapped)
    assert rng_state(clone) == rng_state(original)
    assert clone.unwrapped.np_random_seed == original.unwrapped.np_random_seed == 21
    assert clone.observation_space == original.observation_space
    assert clone.unwrapped.env_index == env_index
    if wrapped:
        assert clone.spec == original.spec

    a = rollout(clone, tail)
    b = rollout(original, tail)
    c = rollout(twin, tail)
    assert records_diff(b, c) is None, "copying changed the original: " + str(records_diff(b, c))
    assert records_diff(a, b) is None, records_diff(a, b)
    assert rng_state(clone) == rng_state(original)
    # The tail crossed episode boundaries (unseeded resets continue the copied generator).
    assert sum(r[0] == "reset" for r in a) >= 1


@pytest.mark.parametrize("how", list(COPIERS))
def test_copy_keeps_time_limit(how):
    """Acrobot copied at step 450 of an episode truncates at step 500, like the original."""
    env = gym.make(ibc("Acrobot-v1"))
    env.reset(seed=0)
    for _ in range(450):
        env.step(1)
    clone = COPIERS[how](env)
    for k in range(1, 51):
        ra, rb = clone.step(1), env.step(1)
        assert np.array_equal(ra[0], rb[0]) and ra[1:4] == rb[1:4]
    assert ra[3] is True and rb[3] is True


@pytest.mark.parametrize("how", list(COPIERS))
def test_copy_is_independent(task, how):
    env = gym.make(ibc(task), env_index=1)
    env.reset(seed=4)
    clone = COPIERS[how](env)
    clone.reset(seed=99)
    clone.unwrapped.np_random.random(5)
    for _ in range(5):
        clone.step(0)
    twin = gym.make(ibc(task), env_index=1)
    twin.reset(seed=4)
    assert rng_state(env) == rng_state(twin)
    acts = [1, 0, 1, 1, 0, 0, 1]
    assert records_diff(rollout(env, acts), rollout(twin, acts)) is None


@pytest.mark.parametrize("how", list(COPIERS))
def test_copy_of_fresh_env(task, how):
    env = gym.make(ibc(task))
    clone = COPIERS[how](env)
    ref = gym.make(task)
    oa, _ = clone.reset(seed=3)
    ob, _ = ref.reset(seed=3)
    assert np.array_equal(oa, ob)
    # Still guarded by OrderEnforcing before reset.
    with pytest.raises(gym.error.ResetNeeded):
        COPIERS[how](gym.make(ibc(task))).step(0)


@pytest.mark.parametrize("how", list(COPIERS))
def test_copy_after_drawing_from_np_random(task, how):
    env = gym.make(ibc(task))
    env.reset(seed=6)
    env.unwrapped.np_random.integers(0, 1000, size=3, dtype=np.int32)  # leaves a buffered half word
    clone = COPIERS[how](env)
    assert rng_state(clone) == rng_state(env)
    assert np.array_equal(clone.reset()[0], env.reset()[0])


@pytest.mark.parametrize("how", list(COPIERS))
def test_copy_after_termination_keeps_warning_state(how):
    """CartPole copied after the post-termination warning: the copy returns reward 0.0 without warning again."""
    env = gym.make(ibc("CartPole-v1")).unwrapped
    env.reset(seed=3)
    while not env.step(1)[2]:
        pass
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        env.step(1)  # the one warning
    clone = COPIERS[how](env)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = clone.step(1)
    assert r[1] == 0.0 and r[2] is True
    assert not any("already returned terminated" in str(w.message) for w in caught)


@pytest.mark.parametrize("how", list(COPIERS))
def test_copy_keeps_configuration(how):
    m = [np.eye(3), np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.5, 0.0, 1.0]])]
    env = gym.make(ibc("CartPole-v1"), env_index=1, train_mixing=m, noise_std=0.0, indicator=False,
                   sutton_barto_reward=True, render_mode="rgb_array")
    env.reset(seed=0)
    clone = COPIERS[how](env)
    assert clone.unwrapped.render_mode == "rgb_array"
    assert np.array_equal(clone.unwrapped.injection["mixing"], m[1])
    assert clone.observation_space.shape == (7,)
    assert clone.render().shape == (400, 600, 3)
    for a in (0, 1, 1, 0):
        ra, rb = clone.step(a), env.step(a)
        assert np.array_equal(ra[0], rb[0]) and ra[1:4] == rb[1:4]
        assert ra[1] == 0.0  # sutton_barto reward survived


@pytest.mark.parametrize("how", list(COPIERS))
def test_copy_of_closed_env_goes_on(how):
    """A closed env keeps working (as gymnasium's), and so does its copy, step for step."""
    env = gym.make(ibc("Acrobot-v1")).unwrapped
    env.reset(seed=0)
    env.close()
    clone = COPIERS[how](env)
    assert np.array_equal(clone.step(0)[0], env.step(0)[0])


@pytest.mark.parametrize("how", list(COPIERS))
def test_copy_keeps_assigned_attributes(how):
    env = gym.make(ibc("CartPole-v1")).unwrapped
    env.reset(seed=0)
    env.gravity = 12
    env.kinematics_integrator = "semi-implicit"
    clone = COPIERS[how](env)
    assert clone.gravity == 12 and isinstance(clone.gravity, int)
    assert clone.kinematics_integrator == "semi-implicit"
    for _ in range(5):
        assert np.array_equal(clone.step(1)[0], env.step(1)[0])
    v = gym.make_vec(ibc("CartPole-v1"), num_envs=3)
    v.reset(seed=0)
    v.set_attr("force_mag", [5.0, 10.0, 20.0])
    vc = COPIERS[how](v)
    assert vc.get_attr("force_mag") == (5.0, 10.0, 20.0)
    a = np.ones(3, dtype=np.int64)
    assert np.array_equal(vc.step(a)[0], v.step(a)[0])


@pytest.mark.parametrize("task", ["CartPole-v1", "Acrobot-v1"])
@pytest.mark.parametrize("env_index", [None, 1])
@pytest.mark.parametrize("mode", ["next_step", "same_step"])
def test_vector_env_pickles_mid_run(task, env_index, mode):
    """A pickled vector env continues exactly like the original."""
    kwargs = {} if env_index is None else {"env_index": env_index}
    envs = gym.make_vec(f"ibc_gym/{task}", num_envs=6, max_episode_steps=30, autoreset_mode=mode, **kwargs)
    envs.reset(seed=11)
    rng = np.random.default_rng(1)
    n_actions = envs.single_action_space.n
    for _ in range(45):  # past several autoresets
        envs.step(rng.integers(0, n_actions, 6))
    copy = pickle.loads(pickle.dumps(envs))
    assert copy.num_envs == 6 and copy.spec.id == envs.spec.id
    for _ in range(80):
        a = rng.integers(0, n_actions, 6)
        x, y = envs.step(a), copy.step(a)
        for u, v in zip(x[:4], y[:4], strict=True):
            assert np.array_equal(u, v) and u.dtype == v.dtype
        assert x[4].keys() == y[4].keys()
    # Unseeded resets continue the same generators.
    assert np.array_equal(envs.reset()[0], copy.reset()[0])
