"""Settable physical attributes, side by side with gymnasium after the same assignment.

gymnasium's envs read their physical attributes (CartPole's ``gravity``,
Acrobot's ``LINK_MASS_1``, ...) at every step, so assigning one (directly,
with ``set_wrapper_attr``, or per copy with a vector env's ``set_attr``) is
how domain randomization is done. After the same assignment our envs must go
on bit for bit with gymnasium's, including gymnasium's quirks (CartPole's
``total_mass`` is not recomputed when ``masspole`` changes).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from helpers import ibc, records_diff, rollout

#: (attribute, value) assignments per task; values of other types than
#: gymnasium's defaults included (an int, a numpy float).
CARTPOLE = [
    ("gravity", 15.0), ("gravity", 3), ("masscart", 2.5), ("masspole", np.float64(0.4)), ("total_mass", 1.7),
    ("length", 0.8), ("polemass_length", 0.02), ("force_mag", 17.5), ("tau", 0.01),
    ("kinematics_integrator", "semi-implicit"), ("theta_threshold_radians", 0.5), ("x_threshold", 1.0),
]
ACROBOT = [
    ("dt", 0.05), ("LINK_LENGTH_1", 1.7), ("LINK_LENGTH_2", 0.4), ("LINK_MASS_1", 2.0), ("LINK_MASS_2", 0.3),
    ("LINK_COM_POS_1", 0.3), ("LINK_COM_POS_2", 0.7), ("LINK_MOI", 0.6), ("MAX_VEL_1", 1.0), ("MAX_VEL_2", 2.0),
    ("AVAIL_TORQUE", [-3.0, 0.5, 2.0]), ("torque_noise_max", 0.4), ("book_or_nips", "nips"),
]
CASES = [("CartPole-v1", n, v) for n, v in CARTPOLE] + [("Acrobot-v1", n, v) for n, v in ACROBOT]


def _actions(task: str, n: int, seed: int) -> list[int]:
    return np.random.default_rng(seed).integers(0, 2 if task == "CartPole-v1" else 3, n).tolist()


@pytest.mark.parametrize("task,name,value", CASES, ids=[f"{t}-{n}-{v!r}" for t, n, v in CASES])
@pytest.mark.parametrize("when", ["before_reset", "mid_episode"])
def test_assignment_matches_gymnasium(task, name, value, when):
    ours, theirs = gym.make(ibc(task)), gym.make(task)
    actions = _actions(task, 300, 1)
    if when == "before_reset":
        for env in (ours, theirs):
            env.unwrapped.__setattr__(name, value)
        records = [rollout(env, actions, seed=7) for env in (ours, theirs)]
    else:
        records = []
        for env in (ours, theirs):
            first = rollout(env, actions[:5], seed=7, autoreset=False)
            # From the next step on, through the wrappers as gymnasium users do it.
            env.set_wrapper_attr(name, value)
            records.append(first + rollout(env, actions[5:]))
    assert (diff := records_diff(*records)) is None, diff
    got = ours.unwrapped.__getattribute__(name)
    want = theirs.unwrapped.__getattribute__(name)
    assert (tuple(got) == tuple(want)) if name == "AVAIL_TORQUE" else (got == want and type(got) is type(want))


def test_cartpole_mass_change_keeps_gymnasiums_derived_attributes():
    """gymnasium computes total_mass and polemass_length in __init__ only."""
    ours, theirs = gym.make(ibc("CartPole-v1")).unwrapped, gym.make("CartPole-v1").unwrapped
    for env in (ours, theirs):
        env.masspole = 1.0
        env.length = 2.0
    assert ours.total_mass == theirs.total_mass == 1.1
    assert ours.polemass_length == theirs.polemass_length == 0.05
    records = [rollout(env, _actions("CartPole-v1", 200, 3), seed=11) for env in (ours, theirs)]
    assert (diff := records_diff(*records)) is None, diff


def test_several_assignments_and_render_follow_them():
    ours, theirs = gym.make(ibc("CartPole-v1"), render_mode="rgb_array"), gym.make("CartPole-v1")
    for env in (ours, theirs):
        env.unwrapped.gravity = 20.0
        env.unwrapped.force_mag = 5.0
        env.unwrapped.tau = 0.03
    records = [rollout(env, _actions("CartPole-v1", 200, 5), seed=2) for env in (ours, theirs)]
    assert (diff := records_diff(*records)) is None, diff
    # The frame reads length and x_threshold as gymnasium's render does.
    ours.reset(seed=0)
    before = ours.render()
    ours.unwrapped.length = 1.0
    ours.unwrapped.x_threshold = 4.8
    after = ours.render()
    assert before.shape == after.shape and not np.array_equal(before, after)


def _vector_records(envs, actions: np.ndarray) -> list:
    out = [envs.reset(seed=3)[0].copy()]
    for a in actions:
        obs, rew, term, trunc, _ = envs.step(a)
        out.append((obs.copy(), rew.copy(), term.copy(), trunc.copy(),
                    envs.unwrapped.state.copy(), envs.unwrapped.prev_done.copy()))
    return out


def _same(a: list, b: list) -> None:
    assert len(a) == len(b)
    for k, (x, y) in enumerate(zip(a, b)):
        x, y = (x,) if isinstance(x, np.ndarray) else x, (y,) if isinstance(y, np.ndarray) else y
        for u, v in zip(x, y):
            assert u.dtype == v.dtype and np.array_equal(u, v), f"record {k}: {u!r} vs {v!r}"


@pytest.mark.parametrize("name,value", CARTPOLE, ids=[f"{n}-{v!r}" for n, v in CARTPOLE])
def test_cartpole_vector_assignment_matches_gymnasiums_vector_env(name, value):
    """Against gymnasium's CartPoleVectorEnv, state and prev_done included, step for step."""
    n = 5
    ours = gym.make_vec(ibc("CartPole-v1"), num_envs=n)
    theirs = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
    for envs in (ours, theirs):
        setattr(envs.unwrapped, name, value)
    actions = np.random.default_rng(4).integers(0, 2, (300, n))
    _same(_vector_records(ours, actions), _vector_records(theirs, actions))
    assert getattr(ours, name) == getattr(theirs, name)


def test_vector_set_attr_per_copy_matches_sync_vector_env():
    """Domain randomization across a batch: one value per copy, as SyncVectorEnv.set_attr."""
    n = 4
    ours = gym.make_vec(ibc("Acrobot-v1"), num_envs=n)
    theirs = gym.make_vec("Acrobot-v1", num_envs=n, vectorization_mode="sync")
    masses = [0.5, 1.0, 1.5, 3.0]
    for envs in (ours, theirs):
        envs.reset(seed=9)
        envs.set_attr("LINK_MASS_2", masses)
        envs.set_attr("torque_noise_max", 0.2)
    assert ours.get_attr("LINK_MASS_2") == theirs.get_attr("LINK_MASS_2") == tuple(masses)
    assert ours.get_attr("torque_noise_max") == theirs.get_attr("torque_noise_max")
    with pytest.raises(ValueError, match="differs between the copies"):
        ours.LINK_MASS_2  # noqa: B018
    actions = np.random.default_rng(2).integers(0, 3, (300, n))
    for a in actions:
        ra, rb = ours.step(a), theirs.step(a)
        for u, v in zip(ra[:4], rb[:4]):
            assert np.array_equal(u, v)
    with pytest.raises(ValueError, match="length equal to the number of environments"):
        ours.set_attr("LINK_MASS_2", [1.0, 2.0])
    with pytest.raises(AttributeError):
        ours.set_attr("not_an_attribute", [1.0] * n)


def test_cartpole_per_copy_set_attr_matches_sync_vector_env():
    n = 3
    ours = gym.make_vec(ibc("CartPole-v1"), num_envs=n, rng_mode="per_env", autoreset_mode="next_step")
    theirs = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="sync")
    for envs in (ours, theirs):
        envs.set_attr("force_mag", [2.0, 10.0, 30.0])
        envs.set_attr("kinematics_integrator", ["euler", "semi", "euler"])
        envs.reset(seed=1)
    for a in np.random.default_rng(8).integers(0, 2, (300, n)):
        ra, rb = ours.step(a), theirs.step(a)
        for u, v in zip(ra[:4], rb[:4]):
            assert np.array_equal(u, v)


def test_cartpole_vector_state_is_settable():
    n = 3
    ours = gym.make_vec(ibc("CartPole-v1"), num_envs=n)
    theirs = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
    assert ours.unwrapped.state is None
    start = np.array([[0.1, -0.2, 0.0], [0.0, 0.5, -0.5], [0.05, 0.0, -0.1], [0.0, 0.3, 0.2]])
    for envs in (ours, theirs):
        envs.reset(seed=0)
        envs.unwrapped.state = start.copy()
    a = np.array([1, 0, 1])
    for _ in range(20):
        ra, rb = ours.step(a), theirs.step(a)
        assert np.array_equal(ra[0], rb[0])
        assert np.array_equal(ours.unwrapped.state, theirs.unwrapped.state)
    with pytest.raises(ValueError):
        ours.unwrapped.state = np.zeros((4, n + 1))


# -- LunarLander: gymnasium's Box2D trajectories differ, its rules do not ------------------


def _lander_records(env, seed: int, steps: int = 80) -> list:
    return rollout(env, [k % 4 for k in range(steps)], seed=seed, autoreset=False)


def test_lunar_lander_gravity_assignment_takes_effect_at_the_next_reset():
    """As gymnasium, whose reset builds the Box2D world from self.gravity."""
    assigned = gym.make("ibc_gym/LunarLander-v3").unwrapped
    assigned.reset(seed=0)
    built = gym.make("ibc_gym/LunarLander-v3", gravity=-4.0).unwrapped
    plain = gym.make("ibc_gym/LunarLander-v3").unwrapped
    plain.reset(seed=0)
    assigned.gravity = -4.0
    # The running episode keeps its world ...
    assert records_diff(rollout(assigned, [2] * 30), rollout(plain, [2] * 30)) is None
    # ... the next one is built with the new gravity.
    assert records_diff(_lander_records(assigned, 5), _lander_records(built, 5)) is None
    assert records_diff(_lander_records(assigned, 5), _lander_records(plain, 5)) is not None
    assert assigned.gravity == -4.0


def test_lunar_lander_wind_assignments_match_the_constructor():
    built = gym.make("ibc_gym/LunarLander-v3", enable_wind=True, wind_power=5.0, turbulence_power=0.7).unwrapped
    assigned = gym.make("ibc_gym/LunarLander-v3").unwrapped
    assigned.enable_wind = True
    assigned.wind_power = 5.0
    assigned.turbulence_power = 0.7
    assert records_diff(_lander_records(assigned, 3), _lander_records(built, 3)) is None
    # Mid-episode, from the next step (the vector env as well).
    a = gym.make("ibc_gym/LunarLander-v3", enable_wind=True).unwrapped
    b = gym.make("ibc_gym/LunarLander-v3", enable_wind=True).unwrapped
    ra, rb = _lander_records(a, 1, 10), _lander_records(b, 1, 10)
    b.wind_power = 0.0
    b.turbulence_power = 0.0
    assert records_diff(rollout(a, [0] * 40), rollout(b, [0] * 40)) is not None
    v = gym.make_vec("ibc_gym/LunarLander-v3", num_envs=2)
    v.enable_wind = True
    assert v.get_attr("enable_wind") == (True, True)
    single = gym.make("ibc_gym/LunarLander-v3", enable_wind=True)
    vo, _ = v.reset(seed=3)
    so, _ = single.reset(seed=3)
    assert np.array_equal(vo[0], so)
    assert ra and rb


@pytest.mark.parametrize("seed", [0, 10, 20])
def test_lunar_lander_wind_idx_as_gymnasium(seed):
    """wind_idx and torque_idx: gymnasium's draws from the same generator, after the reset's first step."""
    pytest.importorskip("Box2D")
    ours = gym.make("ibc_gym/LunarLander-v3", enable_wind=True).unwrapped
    theirs = gym.make("LunarLander-v3", enable_wind=True).unwrapped
    for env in (ours, theirs):
        env.reset(seed=seed)
    assert (ours.wind_idx, ours.torque_idx) == (theirs.wind_idx, theirs.torque_idx)
    ours.step(0)
    theirs.step(0)
    assert (ours.wind_idx, ours.torque_idx) == (theirs.wind_idx, theirs.torque_idx)
    ours.wind_idx = 123
    assert ours.wind_idx == 123
    with pytest.raises(TypeError):
        ours.wind_idx = 1.5
    calm = gym.make("ibc_gym/LunarLander-v3").unwrapped
    calm.reset(seed=seed)
    with pytest.raises(AttributeError):
        calm.wind_idx  # noqa: B018  (gymnasium draws it only with enable_wind)
