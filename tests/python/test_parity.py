"""Parity of ``ibc_gym/CartPole-v1`` / ``ibc_gym/Acrobot-v1`` with gymnasium's own envs.

Both are built through ``gymnasium.make`` (so ``TimeLimit(500)``,
``OrderEnforcing`` and ``PassiveEnvChecker`` apply to both) and compared
bit for bit: observations (values and dtype), rewards (value and Python
type), terminated, truncated and info.
"""

from __future__ import annotations

import json
import warnings

import gymnasium as gym
import numpy as np
import pytest

from helpers import N_ACTIONS, ibc, records_diff, reset_diff, rng_state, rollout, run_python, step_diff

N_EPISODES = 200


def _episode_mismatches(task: str, seed: int, **kwargs) -> tuple[list[str], bool, bool, int]:
    """Runs one seeded episode with random actions in both envs; returns (mismatches, terminated, truncated, length)."""
    ours = gym.make(ibc(task), **kwargs)
    ref = gym.make(task, **kwargs)
    rng = np.random.default_rng(seed)
    bad = []
    d = reset_diff(ours.reset(seed=seed), ref.reset(seed=seed))
    if d:
        bad.append(f"seed {seed} reset: {d}")
    n = 0
    while True:
        a = int(rng.integers(N_ACTIONS[task]))
        ra, rb = ours.step(a), ref.step(a)
        n += 1
        d = step_diff(ra, rb)
        if d:
            bad.append(f"seed {seed} step {n}: {d}")
        if rb[2] or rb[3] or ra[2] or ra[3] or n > 600:
            return bad, bool(rb[2]), bool(rb[3]), n


def test_random_episodes_bit_identical(task):
    mismatches: list[str] = []
    n_term = n_trunc = 0
    for seed in range(N_EPISODES):
        bad, te, tr, n = _episode_mismatches(task, seed)
        mismatches += bad
        n_term += te
        n_trunc += tr
        if tr:
            assert n == 500, f"seed {seed}: truncated after {n} steps, expected the 500-step TimeLimit"
    assert len(mismatches) == 0, f"{len(mismatches)} mismatches, first: {mismatches[:5]}"
    # Both episode ends are exercised (random CartPole falls; random Acrobot mostly hits the limit).
    if task == "CartPole-v1":
        assert n_term == N_EPISODES
    else:
        assert n_trunc > N_EPISODES // 2


def test_cartpole_time_limit_truncation_identical():
    """A balancing controller reaches the 500-step limit: truncated=True at step 500 in both."""
    for seed in range(3):
        ours, ref = gym.make(ibc("CartPole-v1")), gym.make("CartPole-v1")
        oa, _ = ours.reset(seed=seed)
        ob, _ = ref.reset(seed=seed)
        assert np.array_equal(oa, ob)
        for n in range(1, 501):
            a = int(ob[2] + 0.5 * ob[3] > 0)
            ra, rb = ours.step(a), ref.step(a)
            assert step_diff(ra, rb) is None, (seed, n, step_diff(ra, rb))
            ob = rb[0]
            if rb[2] or rb[3]:
                break
        assert n == 500 and rb[3] is True and rb[2] is False, (seed, n, rb[2:4])


def test_sutton_barto_reward_identical():
    mismatches = []
    for seed in range(N_EPISODES):
        mismatches += _episode_mismatches("CartPole-v1", seed, sutton_barto_reward=True)[0]
    assert mismatches == [], mismatches[:5]


def test_check_value_seed_42():
    """The seeding check value of docs/guarantees.md: CartPole reset(seed=42) state."""
    env = gym.make(ibc("CartPole-v1"))
    obs, info = env.reset(seed=42)
    expected = [0.027395604855596334, -0.006112156024794771, 0.03585979199113824, 0.019736802905936393]
    assert np.array_equal(env.unwrapped.state, np.array(expected))
    assert np.array_equal(obs, np.array(expected, dtype=np.float32))
    assert info == {}


def test_registration():
    for task, threshold in (("CartPole-v1", 475.0), ("Acrobot-v1", -100.0)):
        spec = gym.spec(ibc(task))
        assert spec.max_episode_steps == 500
        assert spec.reward_threshold == threshold
        assert spec.vector_entry_point is not None
        env = gym.make(ibc(task))
        assert env.spec.max_episode_steps == 500
        assert isinstance(env.unwrapped, gym.Env)
        ref = gym.make(task)
        assert env.observation_space == ref.observation_space
        assert env.action_space == ref.action_space
        assert env.unwrapped.metadata["render_fps"] == ref.unwrapped.metadata["render_fps"]
        assert set(env.unwrapped.metadata["render_modes"]) == set(ref.unwrapped.metadata["render_modes"])


# -- reset options -----------------------------------------------------------

OPTIONS = [
    {"low": -0.2, "high": 0.3},
    {"low": -0.01},
    {"high": 0.02},
    {"low": 0.0, "high": 0.0},
    {"low": "0.01", "high": np.float32(0.04)},
    {},
    None,
]


@pytest.mark.parametrize("options", OPTIONS, ids=repr)
def test_reset_options_identical(task, options):
    for seed in range(20):
        ours, ref = gym.make(ibc(task)), gym.make(task)
        assert reset_diff(ours.reset(seed=seed, options=options), ref.reset(seed=seed, options=options)) is None
        rng = np.random.default_rng(seed)
        for n in range(30):
            a = int(rng.integers(N_ACTIONS[task]))
            ra, rb = ours.step(a), ref.step(a)
            assert step_diff(ra, rb) is None, (seed, n, step_diff(ra, rb))
            if rb[2] or rb[3]:
                break
        # Options also apply to unseeded resets.
        assert reset_diff(ours.reset(options=options), ref.reset(options=options)) is None


@pytest.mark.parametrize("bound", [1.0, 3.2, 100.0, 1e4, 1e5, 1e6])
def test_reset_options_wide_bounds_identical(task, bound):
    """Reset observations with wide custom bounds (large Acrobot angles).

    Up to +-1e4 rad they are bit-identical. Beyond, numpy's float32 sin/cos
    reduce large angles more precisely than the Cody-Waite reduction ported
    in ibc-envs, so a few resets differ by exactly one ulp in one component
    (measured: 3 of 2000 seeds at +-1e5, 1 of 2000 at +-1e6; README documents
    it; docs/guarantees.md allows 1-ulp differences where numpy and libm differ). The test counts them: only 1-ulp differences,
    at most 0.5% of resets, and none below +-1e4.
    """
    ours, ref = gym.make(ibc(task)).unwrapped, gym.make(task).unwrapped
    opts = {"low": -bound, "high": bound}
    bad = []
    for seed in range(2000):
        oa, _ = ours.reset(seed=seed, options=opts)
        ob, _ = ref.reset(seed=seed, options=opts)
        if not np.array_equal(oa, ob):
            bad.append((seed, ref.state.tolist(), (oa.view(np.int32) - ob.view(np.int32)).tolist()))
    if task == "CartPole-v1" or bound <= 1e4:
        assert bad == [], f"{len(bad)} of 2000 reset obs differ (seed, state, ulp diff): {bad[:3]}"
    else:
        assert len(bad) <= 10, f"{len(bad)} of 2000 reset obs differ: {bad[:3]}"
        assert all(max(abs(d) for d in ulps) == 1 for _, _, ulps in bad), bad


INVALID_OPTIONS = [
    {"low": 0.3, "high": -0.2},
    {"high": -0.2},  # below the default low of both tasks
    {"low": "abc"},
    {"high": "abc"},
    {"low": None},
    {"low": [0.1]},
]


@pytest.mark.parametrize("options", INVALID_OPTIONS, ids=repr)
def test_invalid_reset_options_raise_value_error(task, options):
    for env in (gym.make(ibc(task)), gym.make(ibc(task)).unwrapped):
        with pytest.raises(ValueError) as ours:
            env.reset(seed=0, options=options)
        assert ours.type is ValueError
        assert "panicked" not in str(ours.value)
    with pytest.raises(ValueError) as ref:
        gym.make(task).reset(seed=0, options=options)
    assert ref.type is ValueError


@pytest.mark.parametrize("options", INVALID_OPTIONS, ids=repr)
def test_failed_reset_leaves_generator_like_gymnasium(task, options):
    """gymnasium seeds np_random (``super().reset(seed)``) before parsing the options,
    so a reset(seed=7) that raises still leaves the generator seeded with 7."""
    ours, ref = gym.make(ibc(task)), gym.make(task)
    for env in (ours, ref):
        env.reset(seed=1)
        env.step(0)
        with pytest.raises(ValueError):
            env.reset(seed=7, options=options)
    assert rng_state(ours) == rng_state(ref)
    assert ours.unwrapped.np_random_seed == ref.unwrapped.np_random_seed
    assert reset_diff(ours.reset(), ref.reset()) is None


# -- stepping after the episode ended ----------------------------------------------


def _count_step_warnings(caught) -> int:
    return sum("already returned terminated = True" in str(w.message) for w in caught)


@pytest.mark.parametrize("sutton_barto", [False, True])
@pytest.mark.parametrize("unwrapped", [False, True])
def test_cartpole_step_after_termination(sutton_barto, unwrapped):
    results = []
    for env_id in (ibc("CartPole-v1"), "CartPole-v1"):
        env = gym.make(env_id, sutton_barto_reward=sutton_barto)
        if unwrapped:
            env = env.unwrapped
        env.reset(seed=3)
        while True:
            obs, r, te, tr, _ = env.step(1)
            if te or tr:
                break
        assert te is True
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            extra = [env.step(i % 2) for i in range(6)]
        results.append((extra, _count_step_warnings(caught)))
    (ours, ours_warn), (ref, ref_warn) = results
    for ra, rb in zip(ours, ref):
        assert step_diff(ra, rb) is None, step_diff(ra, rb)
    expected_reward = -1.0 if sutton_barto else 0.0
    assert all(r[1] == expected_reward and type(r[1]) is float and r[2] is True for r in ours)
    assert ref_warn == 1
    assert ours_warn == 1, f"gymnasium logs the step-after-termination warning once; ours logged it {ours_warn} times"


def test_cartpole_warning_again_after_reset():
    """The warning is once per episode: after reset it is logged again (gymnasium resets steps_beyond_terminated)."""
    counts = []
    for env_id in (ibc("CartPole-v1"), "CartPole-v1"):
        env = gym.make(env_id).unwrapped
        total = 0
        for seed in (3, 4):
            env.reset(seed=seed)
            while not env.step(1)[2]:
                pass
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                env.step(0)
                env.step(0)
            total += _count_step_warnings(caught)
        counts.append(total)
    assert counts == [2, 2]


def test_acrobot_step_after_termination_identical():
    """Acrobot (no TimeLimit on the unwrapped env) keeps stepping after termination as gymnasium's does."""
    ours, ref = gym.make(ibc("Acrobot-v1")).unwrapped, gym.make("Acrobot-v1").unwrapped
    for seed in range(3):
        oa, _ = ours.reset(seed=seed)
        ob, _ = ref.reset(seed=seed)
        n_after = 0
        for n in range(2000):
            a = 2 if ob[5] > 0 else 0  # pumps energy: terminates within ~150 steps
            ra, rb = ours.step(a), ref.step(a)
            assert step_diff(ra, rb) is None, (seed, n, step_diff(ra, rb))
            ob = rb[0]
            if rb[2]:
                n_after += 1
                if n_after > 5:
                    break
        assert n_after > 5, "the energy-pumping policy should terminate"


# -- the generator ----------------------------------------------------------


def test_unseeded_resets_continue_generator():
    for task in ("CartPole-v1", "Acrobot-v1"):
        ours, ref = gym.make(ibc(task)), gym.make(task)
        rng = np.random.default_rng(0)
        acts = [int(a) for a in rng.integers(N_ACTIONS[task], size=1500)]
        a = rollout(ours, acts, seed=11)
        b = rollout(ref, acts, seed=11)
        assert sum(r[0] == "reset" for r in b) > 2
        assert records_diff(a, b) is None, records_diff(a, b)
        assert rng_state(ours) == rng_state(ref)
        # And a re-seed in the middle restarts both identically.
        assert reset_diff(ours.reset(seed=11), ref.reset(seed=11)) is None
        assert reset_diff(ours.reset(), ref.reset()) is None


def test_np_random_state_equal_after_resets(task):
    ours, ref = gym.make(ibc(task)), gym.make(task)
    for env in (ours, ref):
        env.reset(seed=123)
    assert rng_state(ours) == rng_state(ref)
    assert ours.unwrapped.np_random_seed == ref.unwrapped.np_random_seed == 123
    assert ours.np_random_seed == ref.np_random_seed == 123
    for _ in range(3):
        ours.reset()
        ref.reset()
        assert rng_state(ours) == rng_state(ref)
    assert rng_state(ours)["bit_generator"] == "PCG64"


@pytest.mark.parametrize(
    "draw",
    [
        lambda g: g.random(),
        lambda g: g.uniform(-1, 1, size=5),
        lambda g: g.integers(0, 2**16, size=3, dtype=np.int32),  # 32-bit draws buffer a half word
        lambda g: g.integers(0, 10, dtype=np.uint32),
        lambda g: g.normal(size=7),
    ],
    ids=["random", "uniform", "int32", "uint32", "normal"],
)
def test_drawing_from_np_random_then_reset(task, draw):
    ours, ref = gym.make(ibc(task)), gym.make(task)
    for env in (ours, ref):
        env.reset(seed=5)
    va, vb = draw(ours.unwrapped.np_random), draw(ref.unwrapped.np_random)
    assert np.array_equal(va, vb)
    assert rng_state(ours) == rng_state(ref)
    assert reset_diff(ours.reset(), ref.reset()) is None
    assert rng_state(ours) == rng_state(ref)
    # Through the wrapper's np_random as well.
    va, vb = draw(ours.np_random), draw(ref.np_random)
    assert np.array_equal(va, vb)
    assert reset_diff(ours.reset(), ref.reset()) is None


def test_held_np_random_reference_stays_live(task):
    """``g = env.unwrapped.np_random`` is the env's live generator in gymnasium:
    after an unseeded reset, drawing from g continues after the reset's draws,
    and the next reset continues after g's draws."""
    out = []
    for env_id in (ibc(task), task):
        env = gym.make(env_id)
        env.reset(seed=1)
        g = env.unwrapped.np_random
        o1, _ = env.reset()
        x = g.random()
        o2, _ = env.reset()
        y = env.unwrapped.np_random.random()
        out.append((o1, x, o2, y))
    (o1a, xa, o2a, ya), (o1b, xb, o2b, yb) = out
    assert np.array_equal(o1a, o1b)
    assert xa == xb, f"draw from a held np_random after reset: ours {xa}, gymnasium {xb}"
    assert np.array_equal(o2a, o2b), f"reset after drawing from the held generator: ours {o2a}, gymnasium {o2b}"
    assert ya == yb


def test_held_np_random_reference_detached_by_seeded_reset(task):
    """A seeded reset gives the env a fresh generator: drawing from the old one no longer affects the env."""
    out = []
    for env_id in (ibc(task), task):
        env = gym.make(env_id)
        env.reset(seed=1)
        g = env.unwrapped.np_random
        env.reset(seed=2)
        g.random(size=10)
        out.append(env.reset()[0])
    assert np.array_equal(out[0], out[1])


def test_np_random_setter(task):
    ours, ref = gym.make(ibc(task)), gym.make(task)
    for env in (ours, ref):
        env.reset(seed=0)
        env.unwrapped.np_random = np.random.Generator(np.random.PCG64(987))
    assert ours.unwrapped.np_random_seed == ref.unwrapped.np_random_seed == -1
    assert rng_state(ours) == rng_state(ref)
    assert reset_diff(ours.reset(), ref.reset()) is None
    assert rng_state(ours) == rng_state(ref)


def test_np_random_before_any_reset(task):
    """Accessing np_random before reset seeds it (from entropy) and reset() then uses that generator."""
    ours = gym.make(ibc(task))
    g = ours.unwrapped.np_random
    assert isinstance(g, np.random.Generator)
    state = g.bit_generator.state
    ref = gym.make(task)
    ref.unwrapped.np_random = np.random.Generator(np.random.PCG64())
    ref.unwrapped.np_random.bit_generator.state = state
    assert reset_diff(ours.reset(), ref.reset()) is None


def test_first_unseeded_reset_is_random_and_reproducible(task):
    """The first unseeded reset seeds from OS entropy; like gymnasium, reset(seed=env.np_random_seed)
    replays that episode start (gymnasium's np_random_seed is the 128-bit SeedSequence entropy)."""
    a, b = gym.make(ibc(task)), gym.make(ibc(task))
    oa, _ = a.reset()
    ob, _ = b.reset()
    assert not np.array_equal(oa, ob)
    seed = a.unwrapped.np_random_seed
    assert isinstance(seed, int) and seed >= 0
    ref = gym.make(task)
    ref_first, _ = ref.reset()
    ref_again, _ = ref.reset(seed=ref.unwrapped.np_random_seed)
    assert np.array_equal(ref_first, ref_again)  # gymnasium's behaviour
    again, _ = a.reset(seed=seed)
    assert np.array_equal(oa, again)


# -- importing on the fly ---------------------------------------------------------

_FRESH = r"""
import json, sys
import gymnasium as gym
assert "ibc_gym" not in sys.modules
env = gym.make("ibc_gym:ibc_gym/CartPole-v1")
obs, _ = env.reset(seed=42)
spur = gym.make("ibc_gym:ibc_gym/CartPole-v1", env_index=1)
sobs, _ = spur.reset(seed=42)
print(json.dumps({"mod": type(env.unwrapped).__module__, "obs": obs.tolist(), "dtype": str(obs.dtype),
                  "steps": env.spec.max_episode_steps, "spur": len(sobs), "imported": "ibc_gym" in sys.modules}))
"""


def test_make_with_module_prefix_in_fresh_interpreter():
    proc = run_python(_FRESH)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    ref, _ = gym.make("CartPole-v1").reset(seed=42)
    assert out["mod"] == "ibc_gym.envs"
    assert out["imported"] is True
    assert out["dtype"] == "float32"
    assert np.array_equal(np.array(out["obs"], dtype=np.float32), ref)
    assert out["steps"] == 500
    assert out["spur"] == 8
