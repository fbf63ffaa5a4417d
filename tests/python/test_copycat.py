"""The copycat injection (de Haan et al. 2019): observation dims holding the previous action.

``make(..., env_index=e, copycat=True)`` appends the previous action between
the spurious dims and the indicator, ``x = [s, spurious, a_prev, e]``;
``copycat={"envs": [...], "fill": f}`` copies only in the listed
environments, the others (and every env right after reset) reading ``f``.
"""

from __future__ import annotations

import copy
import json
import pickle
import warnings

import gymnasium as gym
import minari
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

from helpers import BASE_DIM as PLAIN_DIM
from helpers import N_ACTIONS, ibc
from test_minari import episode_seeds, run_datasets

#: Obs dims of the plain tasks.
BASE_DIM = {**PLAIN_DIM, "LunarLanderContinuous-v3": 8}
#: Where the previous action sits with the default 3 spurious dims.
COPY = {task: dim + 3 for task, dim in BASE_DIM.items()}


def discrete_actions(task: str, n: int, seed: int = 0) -> list[int]:
    return [int(a) for a in np.random.default_rng(seed).integers(N_ACTIONS[task], size=n)]


def wide_actions(n: int, seed: int = 0) -> np.ndarray:
    """LunarLanderContinuous actions in [-3, 3]: most outside the [-1, 1] bounds."""
    return np.random.default_rng(seed).uniform(-3, 3, size=(n, 2)).astype(np.float32)


@pytest.mark.parametrize("env_index", [0, 1, 3])
def test_copy_dim_holds_the_previous_action(task, env_index):
    n, c = BASE_DIM[task], COPY[task]
    env = gym.make(ibc(task), env_index=env_index, copycat=True)
    spur = gym.make(ibc(task), env_index=env_index)
    plain = gym.make(ibc(task))
    assert env.observation_space.shape == (c + 2,)
    assert env.observation_space.low[c] == 0 and env.observation_space.high[c] == N_ACTIONS[task] - 1
    assert list(env.unwrapped.true_cause_mask) == [True] * n + [False] * 5
    x, _ = env.reset(seed=9)
    y, _ = spur.reset(seed=9)
    s, _ = plain.reset(seed=9)
    np.testing.assert_array_equal(x[:n], s)
    np.testing.assert_array_equal(x[:c], y[:c])  # spurious dims and noise unchanged
    assert x[c] == 0.0 and x[c + 1] == env_index
    for a in discrete_actions(task, 60, seed=env_index):
        x, r, te, tr, _ = env.step(a)
        y, *_ = spur.step(a)
        s, *_ = plain.step(a)
        np.testing.assert_array_equal(x[:n], s)
        np.testing.assert_array_equal(x[:c], y[:c])
        assert x[c] == a, (x, a)
        assert x[c + 1] == y[c] == env_index
        assert x in env.observation_space
        if te or tr:
            break
    x, _ = env.reset()
    assert x[c] == 0.0


def test_lunar_lander_continuous_copies_the_clipped_action():
    env = gym.make(ibc("LunarLanderContinuous-v3"), env_index=2, copycat={"fill": 0.25})
    plain = gym.make(ibc("LunarLanderContinuous-v3"))
    space = env.observation_space
    np.testing.assert_array_equal(space.low[11:13], [-1, -1])
    np.testing.assert_array_equal(space.high[11:13], [1, 1])
    x, _ = env.reset(seed=4)
    np.testing.assert_array_equal(x[:8], plain.reset(seed=4)[0])
    np.testing.assert_array_equal(x[11:13], [0.25, 0.25])
    acts = wide_actions(50, seed=1)
    assert (np.abs(acts) > 1).sum() > 20
    for a in acts:
        x, _, te, tr, _ = env.step(a)
        np.testing.assert_array_equal(x[:8], plain.step(a)[0])
        np.testing.assert_array_equal(x[11:13], np.clip(a, -1, 1))
        assert x in space
        if te or tr:
            break


@pytest.mark.parametrize(("env_index", "copies"), [(0, True), (1, False), (2, True), (5, False)])
def test_listed_envs_copy_and_the_others_read_fill(env_index, copies):
    cfg = {"envs": [0, 2], "fill": -1.5}
    env = gym.make(ibc("Acrobot-v1"), env_index=env_index, num_spurious=0, copycat=cfg)
    # [s (6), a_prev, e]: no spurious dims.
    assert env.observation_space.shape == (8,)
    assert (env.observation_space.low[6], env.observation_space.high[6]) == (-1.5, 2.0)
    assert env.unwrapped.injection["copycat"]["copies"] is copies
    x, _ = env.reset(seed=0)
    assert x[6] == -1.5 and x[7] == env_index
    for a in discrete_actions("Acrobot-v1", 20):
        x, *_ = env.step(a)
        assert x[6] == (a if copies else -1.5)


def test_numpy_and_false_values_are_accepted():
    a = gym.make(ibc("CartPole-v1"), env_index=1, copycat={"envs": np.array([1, 2], np.int8), "fill": np.float32(1)})
    assert a.unwrapped.injection["copycat"] == {
        "copies": True, "fill": 1.0, "action_space": {"Discrete": {"n": 2, "start": 0}}}
    assert gym.make(ibc("CartPole-v1"), env_index=1, copycat=np.True_).observation_space.shape == (9,)
    for off in (False, None, np.False_):
        assert gym.make(ibc("CartPole-v1"), env_index=1, copycat=off).observation_space.shape == (8,)
    # copycat=False needs no env_index: it adds nothing.
    assert gym.make(ibc("CartPole-v1"), copycat=False).observation_space.shape == (4,)


@pytest.mark.parametrize("kwargs", [dict(copycat=True), dict(copycat={"envs": [1], "fill": 3.0}),
                                    dict(num_spurious=0, copycat=True)],
                         ids=["true", "dict", "no-spurious"])
@pytest.mark.parametrize("env_index", [0, 1, 3])
def test_check_env_is_clean(env_index, kwargs):
    for task in ("Acrobot-v1", "LunarLanderContinuous-v3"):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(gym.make(ibc(task), env_index=env_index, **kwargs).unwrapped)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # gymnasium's own CartPole has these (its infinite velocity bounds).
        warnings.filterwarnings("ignore", message=".*(maximum value is infinity|minimum value is -infinity).*")
        check_env(gym.make(ibc("CartPole-v1"), env_index=env_index, **kwargs).unwrapped)
    # Through make's PassiveEnvChecker, a whole episode gives no warning.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(ibc("Acrobot-v1"), env_index=env_index, **kwargs)
        env.reset(seed=0)
        for _ in range(50):
            env.step(env.action_space.sample())


def _step_single(single, a, mode):
    """One step of a single env with the vector env's autoreset: (row, final row or None, done)."""
    x, r, te, tr, _ = single.step(a)
    if (te or tr) and mode == AutoresetMode.SAME_STEP:
        return single.reset()[0], x, (r, te, tr), False
    return x, None, (r, te, tr), te or tr


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP], ids=["next", "same"])
@pytest.mark.parametrize("task", ["CartPole-v1", "Acrobot-v1", "LunarLanderContinuous-v3"])
def test_make_vec_equals_single_envs(task, mode):
    n, limit = 3, 25
    kwargs = dict(env_index=1, copycat={"envs": [1], "fill": -1.0})
    envs = gym.make_vec(ibc(task), num_envs=n, max_episode_steps=limit, autoreset_mode=mode,
                        rng_mode="per_env", **kwargs)
    singles = [gym.make(ibc(task), max_episode_steps=limit, **kwargs) for _ in range(n)]
    obs, _ = envs.reset(seed=30)
    for i, s in enumerate(singles):
        np.testing.assert_array_equal(obs[i], s.reset(seed=30 + i)[0])
    continuous = task.startswith("LunarLander")
    acts = wide_actions(80 * n, seed=3).reshape(80, n, 2) if continuous else \
        np.asarray(discrete_actions(task, 80 * n, seed=3)).reshape(80, n)
    done = [False] * n
    ends = 0
    for t in range(80):
        obs, rew, term, trunc, info = envs.step(acts[t])
        for i, s in enumerate(singles):
            if done[i]:
                np.testing.assert_array_equal(obs[i], s.reset()[0])
                done[i] = False
                continue
            row, final, (r, te, tr), done[i] = _step_single(s, acts[t][i], mode)
            np.testing.assert_array_equal(obs[i], row, err_msg=f"env {i} step {t}")
            assert (rew[i], term[i], trunc[i]) == (r, te, tr)
            if final is not None:
                np.testing.assert_array_equal(info["final_obs"][i], final)
            ends += te or tr
    assert ends > 0


def test_cartpole_shared_vector_env_copies_and_keeps_the_rest():
    """gymnasium's CartPoleVectorEnv layout (one generator): only the copy dim differs from no copycat."""
    n = 8
    a = gym.make_vec(ibc("CartPole-v1"), num_envs=n, env_index=3, copycat=True)
    b = gym.make_vec(ibc("CartPole-v1"), num_envs=n, env_index=3)
    xa, _ = a.reset(seed=2)
    xb, _ = b.reset(seed=2)
    np.testing.assert_array_equal(np.delete(xa, 7, axis=1), xb)
    assert (xa[:, 7] == 0).all()
    prev_done = np.zeros(n, bool)
    for act in np.asarray(discrete_actions("CartPole-v1", 60 * n, seed=8)).reshape(60, n):
        xa, _, te, tr, _ = a.step(act)
        xb, *_ = b.step(act)
        np.testing.assert_array_equal(np.delete(xa, 7, axis=1), xb)
        np.testing.assert_array_equal(xa[:, 7], np.where(prev_done, 0, act))
        prev_done = te | tr
    assert a.single_observation_space.shape == (9,)


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_pickling_mid_episode(how):
    clone_of = (lambda e: pickle.loads(pickle.dumps(e))) if how == "pickle" else copy.deepcopy
    kwargs = dict(env_index=0, copycat={"envs": [0], "fill": 2.0})
    env = gym.make(ibc("Acrobot-v1"), **kwargs)
    env.reset(seed=1)
    acts = discrete_actions("Acrobot-v1", 300, seed=5)
    for a in acts[:40]:
        env.step(a)
    clone = clone_of(env)
    assert clone.spec == env.spec and clone.spec.kwargs["copycat"] == {"envs": [0], "fill": 2.0}
    assert json.loads(clone.unwrapped._core.snapshot())["prev"] == [float(acts[39])]
    for a in acts[40:]:
        x, r, te, tr, _ = env.step(a)
        y, r2, te2, tr2, _ = clone.step(a)
        np.testing.assert_array_equal(x, y)
        assert x[9] == a and (r, te, tr) == (r2, te2, tr2)
        if te or tr:
            break
    # Vector envs too.
    venv = gym.make_vec(ibc("CartPole-v1"), num_envs=3, **kwargs)
    venv.reset(seed=0)
    vacts = np.asarray(discrete_actions("CartPole-v1", 3 * 100, seed=6)).reshape(100, 3)
    for act in vacts[:30]:
        venv.step(act)
    vclone = clone_of(venv)
    for act in vacts[30:]:
        xa = venv.step(act)[0]
        xb = vclone.step(act)[0]
        np.testing.assert_array_equal(xa, xb)


def test_spec_kwargs_rebuild_the_env():
    env = gym.make(ibc("CartPole-v1"), env_index=2, num_spurious=0, copycat={"envs": [2], "fill": -1.0})
    assert env.spec.kwargs["copycat"] == {"envs": [2], "fill": -1.0}
    again = gym.make(env.spec)
    assert again.observation_space == env.observation_space
    x, _ = again.reset(seed=3)
    np.testing.assert_array_equal(x, env.reset(seed=3)[0])
    np.testing.assert_array_equal(again.step(1)[0], env.step(1)[0])
    spec = gym.envs.registration.EnvSpec.from_json(env.spec.to_json())
    assert spec == env.spec


BAD_VALUES = [
    ("fill nan", dict(env_index=1, copycat={"fill": float("nan")})),
    ("fill inf", dict(env_index=1, copycat={"fill": float("inf")})),
    ("fill beyond float32", dict(env_index=1, copycat={"fill": 1e39})),
    ("envs negative", dict(env_index=1, copycat={"envs": [0, -1]})),
    ("envs too large", dict(env_index=1, copycat={"envs": [2**40]})),
    ("without env_index", dict(copycat=True)),
    ("num_spurious=0 without copycat", dict(env_index=1, num_spurious=0, copycat=False)),
    ("num_spurious negative", dict(env_index=1, num_spurious=-1, copycat=True)),
]

BAD_TYPES = [
    ("string", dict(env_index=1, copycat="yes")),
    ("int", dict(env_index=1, copycat=1)),
    ("list", dict(env_index=1, copycat=[0, 1])),
    ("unknown key", dict(env_index=1, copycat={"fil": 0.0})),
    ("envs an int", dict(env_index=1, copycat={"envs": 0})),
    ("envs a string", dict(env_index=1, copycat={"envs": "01"})),
    ("envs of bools", dict(env_index=1, copycat={"envs": [True]})),
    ("envs of floats", dict(env_index=1, copycat={"envs": [1.5]})),
    ("fill a string", dict(env_index=1, copycat={"fill": "0"})),
    ("fill a bool", dict(env_index=1, copycat={"fill": True})),
]


def _raises_exactly(exc_type, fn, *args, **kwargs):
    with pytest.raises(BaseException) as info:
        fn(*args, **kwargs)
    assert type(info.value) is exc_type, f"expected {exc_type.__name__}, got {type(info.value).__name__}: {info.value}"
    assert "panicked" not in str(info.value)


@pytest.mark.parametrize("kwargs", [c[1] for c in BAD_VALUES], ids=[c[0] for c in BAD_VALUES])
def test_bad_copycat_values_raise_value_error(task, kwargs):
    _raises_exactly(ValueError, gym.make, ibc(task), **kwargs)
    _raises_exactly(ValueError, gym.make_vec, ibc(task), num_envs=2, **kwargs)


@pytest.mark.parametrize("kwargs", [c[1] for c in BAD_TYPES], ids=[c[0] for c in BAD_TYPES])
def test_bad_copycat_types_raise_type_error(task, kwargs):
    _raises_exactly(TypeError, gym.make, ibc(task), **kwargs)
    _raises_exactly(TypeError, gym.make_vec, ibc(task), num_envs=2, **kwargs)


#: (dataset id, gymnasium id, make kwargs) of the copycat datasets Rust collects.
COPYCAT_DATASETS = [
    ("ibc_gym/cartpole/copycat-e0-v0", "ibc_gym/CartPole-v1",
     {"env_index": 0, "copycat": True, "max_episode_steps": 30}),
    ("ibc_gym/cartpole/copycat-e3-v0", "ibc_gym/CartPole-v1",
     {"env_index": 3, "copycat": True, "max_episode_steps": 30}),
    ("ibc_gym/lunarlandercontinuous/copycat-e0-v1", "ibc_gym/LunarLanderContinuous-v3",
     {"env_index": 0, "num_spurious": 0, "copycat": {"envs": [0], "fill": -1.0}, "max_episode_steps": 40}),
    ("ibc_gym/lunarlandercontinuous/copycat-e2-v1", "ibc_gym/LunarLanderContinuous-v3",
     {"env_index": 2, "num_spurious": 0, "copycat": {"envs": [0], "fill": -1.0}, "max_episode_steps": 40}),
]


@pytest.fixture(scope="module")
def copycat_root(tmp_path_factory):
    """Collects COPYCAT_DATASETS in Rust (the ``datasets`` example) under a fresh MINARI_DATASETS_PATH."""
    root = tmp_path_factory.mktemp("minari-copycat")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(root))
        run_datasets("collect", "--root", str(root), "--task", "cartpole", "--episodes", "4", "--seed", "50",
                     "--env-indices", "0,3", "--name", "copycat", "--max-episode-steps", "30", "--copycat", "{}")
        run_datasets("collect", "--root", str(root), "--task", "lunarlandercontinuous", "--episodes", "2",
                     "--seed", "8", "--env-indices", "0,2", "--name", "copycat", "--version", "1",
                     "--max-episode-steps", "40", "--num-spurious", "0",
                     "--copycat", '{"envs": [0], "fill": -1.0}')
        yield root


@pytest.mark.parametrize(("dataset_id", "env_id", "kwargs"), COPYCAT_DATASETS, ids=[d[0] for d in COPYCAT_DATASETS])
def test_minari_dataset_recovers_an_env_that_replays_it(copycat_root, dataset_id, env_id, kwargs):
    ds = minari.load_dataset(dataset_id)
    env = gym.make(env_id, **kwargs)
    assert ds.env_spec == env.spec
    assert ds.observation_space == env.observation_space
    meta = json.loads((copycat_root / dataset_id / "data" / "metadata.json").read_text())
    injection = meta["ibc_injection"]
    assert injection["copycat"] == env.unwrapped.injection["copycat"]
    copies = injection["copycat"]["copies"]
    fill = kwargs["copycat"]["fill"] if isinstance(kwargs["copycat"], dict) else 0.0
    c = slice(BASE_DIM[env_id.split("/")[1]] + injection["num_spurious"], -1)
    recovered = ds.recover_environment()
    for ep, seed in zip(ds.iterate_episodes(), episode_seeds(ds), strict=True):
        # The recorded copy dims hold the previous actions.
        assert (ep.observations[0, c] == fill).all()
        want = ep.actions.reshape(len(ep.actions), -1).astype(np.float32) if copies else \
            np.full((len(ep.actions), ep.observations[0, c].size), fill, np.float32)
        np.testing.assert_array_equal(ep.observations[1:, c], want)
        # And the recovered env observes exactly the recorded x.
        obs, _ = recovered.reset(seed=seed)
        np.testing.assert_array_equal(obs, ep.observations[0])
        for t, a in enumerate(ep.actions):
            obs, r, te, tr, _ = recovered.step(a)
            np.testing.assert_array_equal(obs, ep.observations[t + 1])
            assert (r, te, tr) == (ep.rewards[t], ep.terminations[t], ep.truncations[t]), t
    recovered.close()
