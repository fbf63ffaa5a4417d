"""``gymnasium.make_vec`` of the ibc_gym ids against gymnasium's vector envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from helpers import BASE_DIM, N_ACTIONS, ibc


def _batch_diff(ra, rb, t) -> str | None:
    for name, x, y in zip(("obs", "rewards", "terminations", "truncations"), ra[:4], rb[:4]):
        if not isinstance(x, np.ndarray):
            return f"step {t}: {name} is {type(x)}, not ndarray"
        if x.dtype != y.dtype or x.shape != y.shape:
            return f"step {t}: {name} dtype/shape {x.dtype}{x.shape} vs {y.dtype}{y.shape}"
        if not np.array_equal(x, y):
            return f"step {t}: {name} {x!r} vs {y!r}"
    return None


def _compare_vec(ours, ref, n, steps, seed, check_infos=True):
    oa, ia = ours.reset(seed=seed)
    ob, ib = ref.reset(seed=seed)
    assert oa.dtype == ob.dtype == np.float32 and oa.shape == ob.shape
    assert np.array_equal(oa, ob)
    assert ia == ib == {}
    rng = np.random.default_rng(seed)
    ends = 0
    for t in range(steps):
        act = rng.integers(N_ACTIONS[ours.spec.id.split("/")[-1]], size=n)
        ra, rb = ours.step(act), ref.step(act)
        d = _batch_diff(ra, rb, t)
        assert d is None, d
        if check_infos:
            assert ra[4] == rb[4] == {}, (t, ra[4], rb[4])
        ends += int(np.sum(rb[2] | rb[3]))
    return ends


@pytest.mark.parametrize("n", [1, 7, 64])
def test_cartpole_vector_equals_gymnasium(n):
    ours = gym.make_vec(ibc("CartPole-v1"), num_envs=n)
    ref = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
    assert type(ours).__module__ == "ibc_gym.vector"
    assert ours.single_observation_space == ref.single_observation_space
    assert ours.single_action_space == ref.single_action_space
    assert ours.action_space == ref.action_space
    assert ours.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    ends = _compare_vec(ours, ref, n, 2000, seed=n)
    assert ends > 10 * n  # many autoresets happened
    ra = ours.step(np.zeros(n, dtype=np.int64))
    assert ra[1].dtype == np.float32 and ra[2].dtype == np.bool_ and ra[3].dtype == np.bool_


@pytest.mark.parametrize("n", [3, 16])
def test_cartpole_vector_truncation_and_options(n):
    kw = dict(max_episode_steps=25)
    ours = gym.make_vec(ibc("CartPole-v1"), num_envs=n, **kw)
    ref = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point", **kw)
    _compare_vec(ours, ref, n, 300, seed=1)
    opts = {"low": -0.2, "high": 0.2}
    oa, _ = ours.reset(seed=9, options=opts)
    ob, _ = ref.reset(seed=9, options=opts)
    assert np.array_equal(oa, ob)
    rng = np.random.default_rng(0)
    truncs = 0
    for t in range(200):
        act = rng.integers(2, size=n)
        ra, rb = ours.step(act), ref.step(act)
        assert _batch_diff(ra, rb, t) is None, _batch_diff(ra, rb, t)
        truncs += int(rb[3].sum())
    assert truncs > 0
    # Unseeded reset continues the batch generator identically.
    oa, _ = ours.reset()
    ob, _ = ref.reset()
    assert np.array_equal(oa, ob)


def test_cartpole_vector_sutton_barto():
    ours = gym.make_vec(ibc("CartPole-v1"), num_envs=8, sutton_barto_reward=True)
    ref = gym.make_vec("CartPole-v1", num_envs=8, vectorization_mode="vector_entry_point", sutton_barto_reward=True)
    _compare_vec(ours, ref, 8, 500, seed=4)


@pytest.mark.parametrize("n,steps", [(1, 2000), (7, 2000), (64, 520)])
def test_acrobot_vector_equals_sync(n, steps):
    ours = gym.make_vec(ibc("Acrobot-v1"), num_envs=n)
    ref = gym.make_vec("Acrobot-v1", num_envs=n, vectorization_mode="sync")
    assert ours.single_observation_space == ref.single_observation_space
    assert ours.action_space == ref.action_space
    ends = _compare_vec(ours, ref, n, steps, seed=n)
    assert ends >= n  # at least every copy hit the 500-step limit once
    ra = ours.step(np.zeros(n, dtype=np.int64))
    assert ra[1].dtype == np.float64


def test_acrobot_vector_seed_list_equals_sync():
    seeds = [5, 0, 17, 3]
    ours = gym.make_vec(ibc("Acrobot-v1"), num_envs=4)
    ref = gym.make_vec("Acrobot-v1", num_envs=4, vectorization_mode="sync")
    oa, _ = ours.reset(seed=seeds)
    ob, _ = ref.reset(seed=seeds)
    assert np.array_equal(oa, ob)
    rng = np.random.default_rng(0)
    for t in range(100):
        act = rng.integers(3, size=4)
        ra, rb = ours.step(act), ref.step(act)
        assert _batch_diff(ra, rb, t) is None


def _assert_infos_equal(ia, ib, path="infos"):
    assert isinstance(ia, dict) and isinstance(ib, dict), f"{path}: {type(ia)} vs {type(ib)}"
    assert set(ia) == set(ib), f"{path}: keys {sorted(ia)} vs {sorted(ib)}"
    for k in ib:
        x, y = ia[k], ib[k]
        if isinstance(y, dict):
            _assert_infos_equal(x, y, f"{path}[{k!r}]")
        elif isinstance(y, np.ndarray) and y.dtype == object:
            assert isinstance(x, np.ndarray) and x.dtype == object and x.shape == y.shape, f"{path}[{k!r}]"
            for i, (u, v) in enumerate(zip(x, y)):
                if v is None:
                    assert u is None, f"{path}[{k!r}][{i}]: {u!r} vs None"
                elif isinstance(v, dict):
                    _assert_infos_equal(u, v, f"{path}[{k!r}][{i}]")
                else:
                    assert isinstance(u, np.ndarray) and u.dtype == v.dtype and np.array_equal(u, v), (
                        f"{path}[{k!r}][{i}]: {u!r} vs {v!r}"
                    )
        else:
            assert isinstance(x, np.ndarray) and x.dtype == y.dtype and np.array_equal(x, y), (
                f"{path}[{k!r}]: {x!r} vs {y!r}"
            )


def _same_step_pair(n, max_steps=20):
    ours = gym.make_vec(ibc("Acrobot-v1"), num_envs=n, max_episode_steps=max_steps,
                        autoreset_mode=AutoresetMode.SAME_STEP)
    ref = gym.make_vec("Acrobot-v1", num_envs=n, vectorization_mode="sync", max_episode_steps=max_steps,
                       vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})
    return ours, ref


@pytest.mark.parametrize("n", [1, 5])
def test_acrobot_same_step_equals_sync(n):
    ours, ref = _same_step_pair(n)
    assert ours.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    oa, _ = ours.reset(seed=2)
    ob, _ = ref.reset(seed=2)
    assert np.array_equal(oa, ob)
    rng = np.random.default_rng(2)
    n_final = 0
    for t in range(400):
        act = rng.integers(3, size=n)
        ra, rb = ours.step(act), ref.step(act)
        assert _batch_diff(ra, rb, t) is None, _batch_diff(ra, rb, t)
        ia, ib = ra[4], rb[4]
        assert ("_final_obs" in ia) == ("_final_obs" in ib), (t, ia, ib)
        if "_final_obs" in ib:
            assert ia["_final_obs"].dtype == np.bool_
            assert np.array_equal(ia["_final_obs"], ib["_final_obs"]), t
            assert isinstance(ia["final_obs"], np.ndarray) and ia["final_obs"].dtype == object
            for i in range(n):
                if ib["_final_obs"][i]:
                    n_final += 1
                    assert ia["final_obs"][i].dtype == np.float32
                    assert np.array_equal(ia["final_obs"][i], ib["final_obs"][i]), (t, i)
                else:
                    assert ia["final_obs"][i] is None
            assert np.array_equal(ia["_final_info"], ib["_final_info"])
        else:
            assert ia == ib == {}
    assert n_final >= 19 * n  # 400 steps / 20-step episodes


def test_acrobot_same_step_infos_layout_equals_sync():
    """The whole SAME_STEP info dict has gymnasium's layout: final_info is a dict of batched
    entries (here empty, as Acrobot's infos are empty) with the _final_info mask."""
    ours, ref = _same_step_pair(3, max_steps=5)
    ours.reset(seed=0)
    ref.reset(seed=0)
    seen = 0
    for t in range(12):
        act = np.array([0, 1, 2])
        ia, ib = ours.step(act)[4], ref.step(act)[4]
        if ib:
            seen += 1
        _assert_infos_equal(ia, ib)
    assert seen == 2


def test_acrobot_vector_copies_equal_single_envs():
    """Copy i of the vector env is a single env reset with seed + i (NEXT_STEP autoreset)."""
    n, seed = 4, 30
    vec = gym.make_vec(ibc("Acrobot-v1"), num_envs=n)
    singles = [gym.make(ibc("Acrobot-v1")) for _ in range(n)]
    obs, _ = vec.reset(seed=seed)
    sobs = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    assert np.array_equal(obs, np.stack(sobs))
    done = [False] * n
    rng = np.random.default_rng(0)
    resets = 0
    for t in range(1100):
        act = rng.integers(3, size=n)
        obs, rew, term, trunc, _ = vec.step(act)
        for i, e in enumerate(singles):
            if done[i]:
                o, _ = e.reset()
                r, te, tr = 0.0, False, False
                resets += 1
            else:
                o, r, te, tr, _ = e.step(int(act[i]))
            assert np.array_equal(obs[i], o), (t, i)
            assert rew[i] == r and term[i] == te and trunc[i] == tr, (t, i)
            done[i] = te or tr
    assert resets >= n


@pytest.mark.parametrize("env_index", [None, 1])
def test_num_threads_identical(task, env_index):
    n = 32
    a = gym.make_vec(ibc(task), num_envs=n, num_threads=2, env_index=env_index)
    b = gym.make_vec(ibc(task), num_envs=n, num_threads=1, env_index=env_index)
    oa, _ = a.reset(seed=8)
    ob, _ = b.reset(seed=8)
    assert np.array_equal(oa, ob)
    rng = np.random.default_rng(8)
    for t in range(600):
        act = rng.integers(N_ACTIONS[task], size=n)
        ra, rb = a.step(act), b.step(act)
        assert _batch_diff(ra, rb, t) is None, _batch_diff(ra, rb, t)
    oa, _ = a.reset()
    ob, _ = b.reset()
    assert np.array_equal(oa, ob)


@pytest.mark.parametrize("env_index", [0, 1, 3])
def test_spurious_vector_env(task, env_index):
    n = 6
    base = BASE_DIM[task]
    spur = gym.make_vec(ibc(task), num_envs=n, env_index=env_index)
    plain = gym.make_vec(ibc(task), num_envs=n)
    assert spur.single_observation_space.shape == (base + 4,)
    assert spur.observation_space.shape == (n, base + 4)
    assert np.array_equal(spur.true_cause_mask, [True] * base + [False] * 4)
    os_, _ = spur.reset(seed=3)
    op, _ = plain.reset(seed=3)
    assert os_.shape == (n, base + 4) and os_.dtype == np.float32
    assert np.array_equal(os_[:, :base], op)
    rng = np.random.default_rng(3)
    for t in range(600):
        act = rng.integers(N_ACTIONS[task], size=n)
        rs, rp = spur.step(act), plain.step(act)
        assert np.array_equal(rs[0][:, :base], rp[0]), t
        for k in (1, 2, 3):
            assert np.array_equal(rs[k], rp[k]), (t, k)
        assert np.all(rs[0][:, -1] == env_index)
        assert spur.single_observation_space.contains(rs[0][0])


def test_spurious_vector_copies_equal_single_spurious_envs():
    """Acrobot (per-copy generators): copy i with env_index=1, noise included, is the single env seeded seed+i."""
    n, seed = 3, 12
    vec = gym.make_vec(ibc("Acrobot-v1"), num_envs=n, env_index=1)
    singles = [gym.make(ibc("Acrobot-v1"), env_index=1) for _ in range(n)]
    obs, _ = vec.reset(seed=seed)
    assert np.array_equal(obs, np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]))
    for t in range(50):
        act = np.array([t % 3, (t + 1) % 3, 2])
        obs = vec.step(act)[0]
        assert np.array_equal(obs, np.stack([e.step(int(act[i]))[0] for i, e in enumerate(singles)])), t


def test_vector_np_random_matches_gymnasium_cartpole():
    ours = gym.make_vec(ibc("CartPole-v1"), num_envs=5)
    ref = gym.make_vec("CartPole-v1", num_envs=5, vectorization_mode="vector_entry_point")
    ours.reset(seed=77)
    ref.reset(seed=77)
    assert ours.np_random.bit_generator.state == ref.np_random.bit_generator.state
    assert ours.np_random_seed == ref.np_random_seed == 77


def test_vector_close_twice_ok(task):
    v = gym.make_vec(ibc(task), num_envs=2)
    v.reset(seed=0)
    v.close()
    v.close()


@pytest.mark.parametrize("task", ["CartPole-v1", "Acrobot-v1"])
def test_vector_results_held_by_the_caller_are_never_overwritten(task):
    """Result arrays are recycled only when nobody holds them."""
    n = 5
    held = gym.make_vec(f"ibc_gym/{task}", num_envs=n)
    fresh = gym.make_vec(f"ibc_gym/{task}", num_envs=n)
    held.reset(seed=3)
    fresh.reset(seed=3)
    rng = np.random.default_rng(0)
    kept, expected = [], []
    for t in range(60):
        a = rng.integers(0, held.single_action_space.n, n)
        out = held.step(a)
        ref = fresh.step(a)
        if t % 2 == 0:
            kept.append(out[:4])  # hold every other result
        expected.append([np.copy(x) for x in ref[:4]])
        # Dropped results may be recycled, but what is returned is correct.
        for x, y in zip(out[:4], ref[:4], strict=True):
            assert np.array_equal(x, y) and x.dtype == y.dtype
    for t, arrays in enumerate(kept):
        for x, y in zip(arrays, expected[2 * t], strict=True):
            assert np.array_equal(x, y), f"held result of step {2 * t} changed"
    ids = [id(x) for arrays in kept for x in arrays]
    assert len(set(ids)) == len(ids)
