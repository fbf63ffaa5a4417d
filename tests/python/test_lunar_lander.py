"""LunarLander-v3 / LunarLanderContinuous-v3 on rapier2d against gymnasium's Box2D version.

Trajectories cannot match (another physics engine), so these tests compare
behaviour: gymnasium's own heuristic controller lands as reliably, doing
nothing crashes about when Box2D's lander does, the API, errors and
checker results are gymnasium's, and runs are deterministic.
"""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ibc_gym  # noqa: F401  (registers the ids)

IDS = ("LunarLander-v3", "LunarLanderContinuous-v3")


def box2d_heuristic():
    """gymnasium's reference controller (importing Box2D's SWIG module warns)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from gymnasium.envs.box2d.lunar_lander import heuristic
    return heuristic


def box2d_env(env_id: str) -> gym.Env:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make(env_id)


def heuristic_stats(env: gym.Env, seeds: range) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns, lengths and last rewards of gymnasium's heuristic on `env`."""
    heuristic = box2d_heuristic()
    returns, lengths, last = [], [], []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        total, n = 0.0, 0
        while True:
            obs, reward, terminated, truncated, _ = env.step(heuristic(env.unwrapped, obs))
            total += reward
            n += 1
            if terminated or truncated:
                break
        returns.append(total)
        lengths.append(n)
        last.append(reward)
    return np.array(returns), np.array(lengths), np.array(last)


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_heuristic_lands_as_on_box2d(env_id):
    ours = heuristic_stats(gym.make(f"ibc_gym/{env_id}"), range(100))
    box2d = heuristic_stats(box2d_env(env_id), range(100))
    returns, lengths, last = ours
    print(
        f"{env_id}: rapier2d {returns.mean():.1f} ± {returns.std():.1f}, {(returns >= 200).mean():.0%} >= 200, "
        f"length {lengths.mean():.1f}; Box2D {box2d[0].mean():.1f} ± {box2d[0].std():.1f}, "
        f"{(box2d[0] >= 200).mean():.0%} >= 200, length {box2d[1].mean():.1f}"
    )
    # The acceptance thresholds (Box2D: 252.8 ± 78.5, 91% >= 200,
    # length 253; continuous 280 ± 48).
    assert returns.mean() >= 200
    assert (returns >= 200).mean() >= 0.85
    assert abs(lengths.mean() - box2d[1].mean()) <= 0.3 * box2d[1].mean()
    # Landing and coming to rest ends the episode with +100.
    assert (last == 100.0).mean() >= 0.85


def test_doing_nothing_crashes_like_box2d():
    ours, theirs = gym.make("ibc_gym/LunarLander-v3"), box2d_env("LunarLander-v3")
    for seed in range(10):
        lengths = []
        for env in (ours, theirs):
            env.reset(seed=seed)
            n = 0
            while True:
                _, reward, terminated, truncated, _ = env.step(0)
                n += 1
                if terminated or truncated:
                    break
            assert terminated and reward == -100.0, f"seed {seed}"
            lengths.append(n)
        assert 40 <= lengths[0] <= 130, f"seed {seed}: {lengths}"
        # Same fall, other physics engine: Box2D crashes 52-92 steps in for
        # seeds 0-9, rapier2d within a few steps of it (measured: +1 to +3
        # with the soft leg limits; -5 to +2 before them).
        assert abs(lengths[0] - lengths[1]) <= 10, f"seed {seed}: {lengths}"


def test_leaving_the_screen_terminates():
    env = gym.make("ibc_gym/LunarLander-v3")
    obs, _ = env.reset(seed=3)
    for _ in range(400):
        # Hold the lander tilted left at a constant height: the main engine
        # pushes it off the left edge (Box2D: 127 steps for this seed).
        angle_todo = (0.4 - obs[4]) * 0.5 - obs[5]
        hover_todo = (0.5 - obs[1]) * 0.5 - obs[3] * 0.5
        if hover_todo > abs(angle_todo) and hover_todo > 0.05:
            action = 2
        else:
            action = 3 if angle_todo < -0.05 else 1 if angle_todo > 0.05 else 0
        obs, reward, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    assert terminated and reward == -100.0 and obs[0] <= -1.0


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("env_index", [None, 1, 3])
def test_check_env_is_clean(env_id, env_index):
    env = gym.make(f"ibc_gym/{env_id}", env_index=env_index)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


@pytest.mark.parametrize("env_id", IDS)
def test_spaces_match_gymnasium(env_id):
    ours, theirs = gym.make(f"ibc_gym/{env_id}"), box2d_env(env_id)
    assert ours.observation_space == theirs.observation_space
    assert ours.action_space == theirs.action_space
    assert ours.spec.max_episode_steps == theirs.spec.max_episode_steps == 1000
    assert ours.spec.reward_threshold == theirs.spec.reward_threshold == 200
    spurious = gym.make(f"ibc_gym/{env_id}", env_index=1)
    assert spurious.observation_space.shape == (12,)
    assert spurious.unwrapped.true_cause_mask.tolist() == [True] * 8 + [False] * 4


def rollout(env, seed: int, actions) -> list:
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        out.append((obs, reward, terminated, truncated))
        if terminated or truncated:
            break
    return out


def same(a, b) -> bool:
    return pickle.dumps(a) == pickle.dumps(b)


@pytest.mark.parametrize("env_id", IDS)
def test_deterministic_run_after_run_and_in_the_vector_env(env_id):
    rng = np.random.default_rng(0)
    space = gym.make(f"ibc_gym/{env_id}").action_space
    space.seed(1)
    actions = [space.sample() for _ in range(300)]
    runs = [rollout(gym.make(f"ibc_gym/{env_id}", env_index=1), 5, actions) for _ in range(2)]
    assert same(runs[0], runs[1])
    # Copy i of a vector env seeded s is the single env seeded s + i.
    n = 3
    envs = gym.make_vec(f"ibc_gym/{env_id}", num_envs=n, env_index=1)
    obs, _ = envs.reset(seed=5)
    singles = [rollout(gym.make(f"ibc_gym/{env_id}", env_index=1), 5 + i, actions) for i in range(n)]
    for i in range(n):
        assert np.array_equal(obs[i], singles[i][0])
    for t, a in enumerate(actions[:60]):
        obs, rewards, terms, truncs, _ = envs.step(np.stack([a] * n))
        for i in range(n):
            if t + 1 < len(singles[i]):
                o, r, te, tr = singles[i][t + 1]
                assert np.array_equal(obs[i], o) and rewards[i] == r and terms[i] == te, (t, i)
    del rng


@pytest.mark.parametrize("num_threads", [1, 2])
def test_vector_env_threads_do_not_change_results(num_threads):
    def run(threads):
        envs = gym.make_vec("ibc_gym/LunarLander-v3", num_envs=8, num_threads=threads)
        obs, _ = envs.reset(seed=11)
        rng = np.random.default_rng(3)
        out = [obs]
        for _ in range(200):
            out.append(envs.step(rng.integers(0, 4, size=8))[:4])
        return out

    assert same(run(1), run(num_threads))


def test_bad_actions_raise_as_gymnasium():
    discrete = gym.make("ibc_gym/LunarLander-v3")
    discrete.reset(seed=0)
    for bad in (4, -1, 1.5, np.array([0, 1])):
        with pytest.raises(AssertionError):
            discrete.step(bad)
    continuous = gym.make("ibc_gym/LunarLanderContinuous-v3")
    continuous.reset(seed=0)
    for bad in (np.zeros(3, np.float32), np.zeros((2, 1), np.float32), 0.5):
        with pytest.raises(AssertionError):
            continuous.step(bad)
    # gymnasium maps NaN to "engine off" and inf to full power; we refuse both.
    for bad in ([np.nan, 0.0], [0.0, np.inf], [-np.inf, 0.0]):
        with pytest.raises(ValueError):
            continuous.step(np.array(bad, np.float32))
    envs = gym.make_vec("ibc_gym/LunarLanderContinuous-v3", num_envs=2)
    envs.reset(seed=0)
    with pytest.raises(ValueError):
        envs.step(np.array([[0.0, 0.0], [np.nan, 0.0]], np.float32))
    with pytest.raises(AssertionError):
        envs.step(np.zeros((3, 2), np.float32))
    # Nothing was half-applied: the env still steps normally.
    continuous.step(np.zeros(2, np.float32))


def test_out_of_range_continuous_actions_are_clipped():
    a, b = gym.make("ibc_gym/LunarLanderContinuous-v3"), gym.make("ibc_gym/LunarLanderContinuous-v3")
    a.reset(seed=2)
    b.reset(seed=2)
    for big, clipped in (([5.0, -7.0], [1.0, -1.0]), ([-3.0, 0.7], [-1.0, 0.7]), ([0.3, 9.0], [0.3, 1.0])):
        x = a.step(np.array(big, np.float32))
        y = b.step(np.array(clipped, np.float32))
        assert same(x, y)


def test_arguments_are_checked_as_gymnasium():
    for gravity in (-12.0, 0.0, 1.0):
        with pytest.raises(AssertionError, match="gravity"):
            gym.make("ibc_gym/LunarLander-v3", gravity=gravity)
        with pytest.raises(AssertionError, match="gravity"):
            box2d_env("LunarLander-v3").unwrapped.__class__(gravity=gravity)
    for kwargs in ({"wind_power": 25.0}, {"turbulence_power": 3.0}):
        with warnings.catch_warnings(record=True) as ours:
            warnings.simplefilter("always")
            gym.make("ibc_gym/LunarLander-v3", enable_wind=True, **kwargs)
        theirs_cls = box2d_env("LunarLander-v3").unwrapped.__class__
        with warnings.catch_warnings(record=True) as theirs:
            warnings.simplefilter("always")
            theirs_cls(enable_wind=True, **kwargs)
        assert [str(w.message) for w in ours] == [str(w.message) for w in theirs if "recommended" in str(w.message)]


def test_wind_and_gravity_change_the_dynamics():
    base = rollout(gym.make("ibc_gym/LunarLander-v3"), 4, [0] * 30)
    windy = rollout(gym.make("ibc_gym/LunarLander-v3", enable_wind=True), 4, [0] * 30)
    light = rollout(gym.make("ibc_gym/LunarLander-v3", gravity=-2.0), 4, [0] * 30)
    assert not same(base, windy) and not same(base, light)
    # Weaker gravity: the lander falls more slowly.
    assert light[-1][0][3] > base[-1][0][3]


@pytest.mark.parametrize("env_id", IDS)
def test_pickle_round_trip_mid_episode(env_id):
    env = gym.make(f"ibc_gym/{env_id}", env_index=1, enable_wind=True)
    env.reset(seed=8)
    space = env.action_space
    space.seed(0)
    for _ in range(20):
        env.step(space.sample())
    clone = pickle.loads(pickle.dumps(env))
    actions = [space.sample() for _ in range(50)]
    assert same([env.step(a) for a in actions], [clone.step(a) for a in actions])


def test_rgb_array_frames():
    env = gym.make("ibc_gym/LunarLander-v3", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(2)
    frame = env.render()
    assert frame.shape == (400, 600, 3) and frame.dtype == np.uint8
    assert tuple(frame[1, 1]) == (0, 0, 0) and tuple(frame[398, 1]) == (255, 255, 255)


def test_continuous_kwarg_overrides_the_registered_id_as_gymnasium():
    """``continuous`` decides the actions whichever LunarLander id is made, as in gymnasium."""
    for env_id, continuous in (("LunarLanderContinuous-v3", False), ("LunarLander-v3", True)):
        ours = gym.make(f"ibc_gym/{env_id}", continuous=continuous)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            theirs = gym.make(env_id, continuous=continuous)
        assert ours.action_space == theirs.action_space, env_id
        vec = gym.make_vec(f"ibc_gym/{env_id}", num_envs=2, continuous=continuous)
        assert vec.single_action_space == theirs.action_space, env_id
    # Discrete through either id: the same environment, step for step.
    a = gym.make("ibc_gym/LunarLanderContinuous-v3", continuous=False, env_index=3)
    b = gym.make("ibc_gym/LunarLander-v3", env_index=3)
    oa, ob = a.reset(seed=4)[0], b.reset(seed=4)[0]
    assert np.array_equal(oa, ob)
    for t in range(40):
        assert np.array_equal(a.step(t % 4)[0], b.step(t % 4)[0])


def test_continuous_lunar_lander_injects_the_same_in_single_vector_and_report():
    """LunarLander-v3 with continuous=True in an unseen environment: the single env,
    the vector env and ``injection["mixing"]`` agree (and match LunarLanderContinuous-v3)."""
    kw = dict(continuous=True, env_index=3, noise_std=0.0)
    single = gym.make("ibc_gym/LunarLander-v3", **kw)
    vec = gym.make_vec("ibc_gym/LunarLander-v3", num_envs=1, **kw)
    named = gym.make("ibc_gym/LunarLanderContinuous-v3", env_index=3, noise_std=0.0)
    o = single.reset(seed=0)[0]
    assert np.array_equal(vec.reset(seed=0)[0][0], o)
    assert np.array_equal(named.reset(seed=0)[0], o)
    mixing = single.unwrapped.injection["mixing"]
    assert np.array_equal(mixing, ibc_gym.unseen_mixing("LunarLanderContinuous-v3", 3))
    assert not np.array_equal(mixing, ibc_gym.unseen_mixing("LunarLander-v3", 3))
    assert np.allclose(o[8:11], o[5:8].astype(np.float64) @ mixing, atol=1e-5)


def test_reset_options_are_ignored_as_gymnasium():
    for options in ({"low": "x"}, {"low": 1.0, "high": 0.0}, {"anything": 1}):
        env = gym.make("ibc_gym/LunarLander-v3")
        ref = gym.make("ibc_gym/LunarLander-v3")
        assert np.array_equal(env.reset(seed=3, options=options)[0], ref.reset(seed=3)[0])
        box2d_env("LunarLander-v3").reset(seed=3, options=options)  # the reference ignores them too
        vec = gym.make_vec("ibc_gym/LunarLander-v3", num_envs=2)
        assert np.array_equal(vec.reset(seed=3, options=options)[0][0], ref.reset(seed=3)[0])
