"""gymnasium's ``check_env``, rendering, and freshness of the returned arrays."""

from __future__ import annotations

import warnings
import weakref

import gymnasium as gym
import numpy as np
import pytest

import ibc_gym
from helpers import BASE_DIM, FRAME_SHAPE, check_env_warnings, ibc


@pytest.fixture(scope="module")
def gymnasium_cartpole_warnings() -> set[str]:
    """The warnings check_env gives for gymnasium's own CartPole (its infinite obs bounds)."""
    msgs = set(check_env_warnings(gym.make("CartPole-v1").unwrapped))
    # Sanity: these are the infinite-bound warnings, nothing else.
    assert any("maximum value is infinity" in m for m in msgs)
    assert any("minimum value is -infinity" in m for m in msgs)
    assert all("infinity" in m for m in msgs)
    return msgs


@pytest.mark.parametrize("env_index", [None, 0, 1, 3])
def test_check_env_cartpole_no_extra_warning(env_index, gymnasium_cartpole_warnings):
    env = gym.make(ibc("CartPole-v1"), env_index=env_index).unwrapped
    msgs = set(check_env_warnings(env))
    extra = msgs - gymnasium_cartpole_warnings
    assert extra == set(), f"check_env warnings beyond gymnasium's own CartPole: {extra}"


@pytest.mark.parametrize("env_index", [None, 0, 1, 3])
def test_check_env_acrobot_no_warning(env_index):
    assert check_env_warnings(gym.make("Acrobot-v1").unwrapped) == []  # gymnasium's own is clean
    env = gym.make(ibc("Acrobot-v1"), env_index=env_index).unwrapped
    assert check_env_warnings(env) == []
    # And with warnings as errors (the strict form).
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(ibc("Acrobot-v1"), env_index=env_index).unwrapped)


def test_check_env_cartpole_strict_except_infinite_bounds():
    """With warnings as errors, only the infinite-bound warnings are tolerated (as for gymnasium's CartPole)."""
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*(maximum value is infinity|minimum value is -infinity).*")
        check_env(gym.make(ibc("CartPole-v1")).unwrapped)
        check_env(gym.make(ibc("CartPole-v1"), env_index=1).unwrapped)


@pytest.mark.parametrize("env_index", [None, 1])
def test_passive_checker_silent_through_make(task, env_index):
    """Through gymnasium.make (PassiveEnvChecker, OrderEnforcing, TimeLimit) a normal episode gives no warning."""
    env = gym.make(ibc(task), env_index=env_index)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        for _ in range(600):
            _, _, te, tr, _ = env.step(int(rng.integers(env.action_space.n)))
            if te or tr:
                env.reset()
        env.close()
    assert [str(w.message) for w in caught] == []


# -- rendering -------------------------------------------------------------------


@pytest.mark.parametrize("env_index", [None, 1, 3])
def test_rgb_array_frames(task, env_index):
    env = gym.make(ibc(task), render_mode="rgb_array", env_index=env_index)
    ref = gym.make(task, render_mode="rgb_array")
    env.reset(seed=0)
    ref.reset(seed=0)
    frames = []
    for a in (0, 1, 0, 1, 1):
        env.step(a)
        frame = env.render()
        assert isinstance(frame, np.ndarray)
        assert frame.shape == FRAME_SHAPE[task] == ref.render().shape
        assert frame.dtype == np.uint8
        frames.append(frame.copy())
    # A picture, not a blank canvas, and it changes as the system moves.
    assert len(np.unique(frames[-1].reshape(-1, 3), axis=0)) > 2
    assert not np.array_equal(frames[0], frames[-1])
    env.close()


def test_render_without_mode_warns_like_gymnasium(task):
    for env_id in (ibc(task), task):
        env = gym.make(env_id)
        env.reset(seed=0)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert env.unwrapped.render() is None
        assert any("without specifying any render mode" in str(w.message) for w in caught), env_id


def test_render_before_reset_returns_none(task):
    for env_id in (ibc(task), task):
        assert gym.make(env_id, render_mode="rgb_array").unwrapped.render() is None, env_id


def test_human_render_starts_the_display_only(task):
    """As gymnasium: pygame.display.init(), not pygame.init() (which starts the audio mixer too)."""
    pygame = pytest.importorskip("pygame")
    for env_id in (ibc(task), task):
        pygame.quit()
        env = gym.make(env_id, render_mode="human")
        env.reset(seed=0)
        assert pygame.display.get_init(), env_id
        assert pygame.mixer.get_init() is None, env_id
        env.close()
        assert not pygame.display.get_init(), env_id


def test_human_render_headless(task):
    env = gym.make(ibc(task), render_mode="human")
    env.reset(seed=0)
    for a in (0, 1):
        assert env.step(a)[0].shape == (BASE_DIM[task],)
    assert env.render() is None
    env.close()
    env.close()


def test_unknown_render_mode_warns_as_gymnasium(task):
    """gymnasium.make warns about a render_mode outside metadata; the env takes it and renders nothing."""
    for env_id in (ibc(task), task):
        with pytest.warns(UserWarning, match="not-a-mode") as record:
            env = gym.make(env_id, render_mode="not-a-mode")
        assert len(record) == 1, [str(w.message) for w in record]
        env.reset(seed=0)
        assert env.unwrapped.render_mode == "not-a-mode"
        assert env.unwrapped.render() is None
        env.close()


def test_render_mode_rgb_array_list_on_the_class(task):
    """gymnasium's env class accepts rgb_array_list (gymnasium.make wraps it in RenderCollection)."""
    cls = {"CartPole-v1": ibc_gym.CartPoleEnv, "Acrobot-v1": ibc_gym.AcrobotEnv}[task]
    env = cls(render_mode="rgb_array_list")
    env.reset(seed=0)
    assert env.render() is None
    env = gym.make(ibc(task), render_mode="rgb_array_list")
    env.reset(seed=0)
    env.step(0)
    frames = env.render()
    assert isinstance(frames, list) and len(frames) == 2 and frames[0].shape == FRAME_SHAPE[task]


@pytest.mark.parametrize("mode", ["rgb_array_list", "human"])
def test_make_vec_takes_every_render_mode(task, mode):
    """As gymnasium's CartPoleVectorEnv: any render_mode, render() gives every copy's frame."""
    v = gym.make_vec(ibc(task), num_envs=2, render_mode=mode)
    assert v.render_mode == mode
    v.reset(seed=0)
    frames = v.render()
    assert len(frames) == 2 and all(f.shape == FRAME_SHAPE[task] for f in frames)
    v.close()


def test_vector_render_returns_what_gymnasium_returns(task):
    """A list for CartPole (gymnasium's CartPoleVectorEnv), a tuple for Acrobot (SyncVectorEnv)."""
    ours = gym.make_vec(ibc(task), num_envs=2, render_mode="rgb_array")
    ref = gym.make_vec(task, num_envs=2, render_mode="rgb_array")
    for v in (ours, ref):
        v.reset(seed=0)
    a, b = ours.render(), ref.render()
    assert type(a) is type(b), (type(a), type(b))


def test_vector_rgb_array(task):
    v = gym.make_vec(ibc(task), num_envs=3, render_mode="rgb_array")
    v.reset(seed=0)
    frames = v.render()
    assert len(frames) == 3
    for f in frames:
        assert isinstance(f, np.ndarray) and f.shape == FRAME_SHAPE[task] and f.dtype == np.uint8


# -- the returned arrays are the caller's ---------------------------------------------


def test_held_observations_never_change(task):
    """Every observation a caller holds keeps its values (gymnasium returns a fresh array each call)."""
    env = gym.make(ibc(task)).unwrapped
    held, copies, views = [], [], []
    obs, _ = env.reset(seed=0)
    held.append(obs)
    copies.append(obs.copy())
    rng = np.random.default_rng(0)
    for k in range(300):
        obs, _, te, tr, _ = env.step(int(rng.integers(env.action_space.n)))
        if k % 3 == 0:
            # Only a view survives: its data must not be refilled.
            views.append((obs[:2], obs[:2].copy()))
        else:
            held.append(obs)
            copies.append(obs.copy())
        del obs
        if te or tr:
            obs, _ = env.reset()
            held.append(obs)
            copies.append(obs.copy())
            del obs
    assert len(held) > 150
    for h, c in zip(held, copies):
        assert np.array_equal(h, c)
    for v, c in views:
        assert np.array_equal(v, c)
    for i in range(len(held) - 1):
        assert not np.shares_memory(held[i], held[i + 1])


def test_dropped_observation_mutated_in_place_does_not_leak(task):
    """A caller may reshape (``obs.shape = (1, -1)``) or re-view an observation in place and drop it;
    later observations must still be fresh (n,) float32 arrays, as gymnasium's are."""
    env = gym.make(ibc(task)).unwrapped
    n = BASE_DIM[task]
    env.reset(seed=0)
    shapes, dtypes = set(), set()
    for k in range(12):
        obs = env.step(k % 2)[0]
        shapes.add(obs.shape)
        dtypes.add(obs.dtype)
        obs.shape = (1, n)  # add a batch dim in place, then drop it
        del obs
    for k in range(12):
        obs = env.step(k % 2)[0]
        shapes.add(obs.shape)
        dtypes.add(obs.dtype)
        obs.view(np.int32)  # harmless
        del obs
    obs, _ = env.reset(seed=1)
    shapes.add(obs.shape)
    dtypes.add(obs.dtype)
    assert shapes == {(n,)}, f"observation shapes returned after callers reshaped dropped ones: {shapes}"
    assert dtypes == {np.dtype(np.float32)}


def test_dropped_observation_is_freed(task):
    """A dropped observation is garbage (a weak reference to it dies), as with gymnasium's fresh arrays."""
    for env_id in (task, ibc(task)):
        env = gym.make(env_id).unwrapped
        env.reset(seed=0)
        obs = env.step(0)[0]
        ref = weakref.ref(obs)
        del obs
        env.step(1)
        env.step(0)
        assert ref() is None, f"{env_id}: a dropped observation is kept alive and refilled"
