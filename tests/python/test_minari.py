"""Minari interoperability of the Rust dataset layer (``ibc_agent::dataset``).

Datasets written by Rust (the ``datasets`` example of ibc-agent, a seeded
random policy) must open with ``minari.load_dataset`` and hold exactly what
Rust wrote; ``recover_environment()`` must rebuild the env that replays them
bit for bit; and datasets minari writes (``DataCollector``) must read back
identically through the Rust reader.
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import minari
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec
from helpers import cargo_test_executable

REPO = Path(__file__).resolve().parents[2]

#: (dataset id, gymnasium id, make kwargs) of what the Rust fixture collects.
RUST_DATASETS = [
    ("ibc_gym/cartpole/random-e0-v0", "ibc_gym/CartPole-v1", {"env_index": 0, "max_episode_steps": 25}),
    ("ibc_gym/cartpole/random-e1-v0", "ibc_gym/CartPole-v1", {"env_index": 1, "max_episode_steps": 25}),
    ("ibc_gym/cartpole/random-e3-v0", "ibc_gym/CartPole-v1", {"env_index": 3, "max_episode_steps": 25}),
    ("ibc_gym/acrobot/random-e0-v0", "ibc_gym/Acrobot-v1", {"env_index": 0, "max_episode_steps": 30}),
    ("ibc_gym/acrobot/random-e2-v0", "ibc_gym/Acrobot-v1", {"env_index": 2, "max_episode_steps": 30}),
    (
        "ibc_gym/cartpole/custom-e1-v2",
        "ibc_gym/CartPole-v1",
        {"env_index": 1, "noise_std": 0.01, "indicator": False, "sutton_barto_reward": True, "max_episode_steps": 40},
    ),
]
RUST_IDS = [d[0] for d in RUST_DATASETS]

#: Datasets minari's DataCollector writes: (dataset id, gymnasium id, make kwargs).
MINARI_DATASETS = [
    ("tests/minari/ibc-cartpole-v0", "ibc_gym/CartPole-v1", {"env_index": 1, "max_episode_steps": 20}),
    ("tests/minari/gym-cartpole-v0", "CartPole-v1", {"max_episode_steps": 20}),
    ("tests/minari/pendulum-v0", "Pendulum-v1", {"max_episode_steps": 15}),
]
MINARI_IDS = [d[0] for d in MINARI_DATASETS]


@functools.cache
def datasets_exe() -> Path:
    """The Rust ``datasets`` example, built once (``helpers.cargo_test_executable``,
    fresh after ``cargo test``)."""
    return cargo_test_executable("examples", "datasets")


def cargo_datasets(*args: str) -> subprocess.CompletedProcess:
    """Runs the Rust ``datasets`` example (built on first use)."""
    return subprocess.run([datasets_exe(), *args], cwd=REPO, capture_output=True, text=True, check=False)


def run_datasets(*args: str) -> str:
    """Runs the Rust ``datasets`` example, which must succeed; returns its stdout."""
    out = cargo_datasets(*args)
    assert out.returncode == 0, f"datasets {' '.join(args)} failed:\n{out.stderr}"
    return out.stdout


def rust_dump(root: Path, dataset_id: str) -> dict:
    """A dataset as the Rust reader sees it."""
    return json.loads(run_datasets("dump", "--root", str(root), "--id", dataset_id))


@pytest.fixture(scope="session")
def minari_root(tmp_path_factory):
    """A fresh MINARI_DATASETS_PATH for the session."""
    root = tmp_path_factory.mktemp("minari")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(root))
        yield root


@pytest.fixture(scope="session")
def rust_written(minari_root, tmp_path_factory) -> dict[str, dict]:
    """Collects the RUST_DATASETS in Rust; returns what Rust wrote, by id (its in-memory dump)."""
    dumps = tmp_path_factory.mktemp("dumps")
    runs = [
        ["--task", "cartpole", "--episodes", "6", "--seed", "100", "--env-indices", "0,1,3", "--max-episode-steps", "25"],
        ["--task", "acrobot", "--episodes", "3", "--seed", "7", "--env-indices", "0,2", "--max-episode-steps", "30"],
        ["--task", "cartpole", "--episodes", "4", "--seed", "0", "--env-indices", "1", "--max-episode-steps", "40",
         "--name", "custom", "--version", "2", "--noise-std", "0.01", "--no-indicator", "--sutton-barto-reward"],
    ]
    out: dict[str, dict] = {}
    for i, args in enumerate(runs):
        dump = dumps / f"{i}.json"
        run_datasets("collect", "--root", str(minari_root), *args, "--dump", str(dump))
        for ds in json.loads(dump.read_text())["datasets"]:
            out[ds["dataset_id"]] = ds
    assert sorted(out) == sorted(RUST_IDS)
    return out


@pytest.fixture(scope="session")
def minari_written(minari_root) -> dict[str, list[dict]]:
    """Writes MINARI_DATASETS with minari's DataCollector; returns the recorded steps, by id."""
    recorded: dict[str, list[dict]] = {}
    for dataset_id, env_id, kwargs in MINARI_DATASETS:
        env = minari.DataCollector(gym.make(env_id, **kwargs), data_format="arrow")
        env.action_space.seed(5)
        episodes = []
        for ep in range(4):
            obs, _ = env.reset(seed=100 + ep)
            rec = {"seed": 100 + ep, "observations": [obs], "actions": [], "rewards": []}
            while True:
                a = env.action_space.sample()
                obs, r, te, tr, _ = env.step(a)
                rec["observations"].append(obs)
                rec["actions"].append(a)
                rec["rewards"].append(r)
                if te or tr:
                    break
            episodes.append(rec)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # eval_env not given
            env.create_dataset(
                dataset_id,
                algorithm_name="random",
                author="ibc tests",
                author_email="tests@example.invalid",
                code_permalink="https://example.invalid/ibc",
                description="written by minari's DataCollector in test_minari.py",
            )
        env.close()
        recorded[dataset_id] = episodes
    return recorded


def raw_metadata(root: Path, dataset_id: str) -> dict:
    return json.loads((root / dataset_id / "data" / "metadata.json").read_text())


def episode_seeds(ds) -> list:
    return [m.get("seed") for m in ds.storage.get_episode_metadata(ds.episode_indices)]


def assert_episode_equals(ep, dumped: dict) -> None:
    """A minari EpisodeData equals an episode of a Rust dump, exactly."""
    n = len(dumped["rewards"])
    assert ep.id == dumped["id"]
    assert ep.observations.dtype == np.float32 and ep.observations.shape[0] == n + 1
    np.testing.assert_array_equal(ep.observations, np.asarray(dumped["observations"], dtype=np.float64).astype(np.float32))
    actions = np.asarray(dumped["actions"])
    if actions.dtype.kind == "f":
        actions = actions.astype(np.float32)
    assert ep.actions.dtype == actions.dtype and ep.actions.shape == actions.shape
    np.testing.assert_array_equal(ep.actions, actions)
    assert ep.rewards.dtype == np.float64
    np.testing.assert_array_equal(ep.rewards, np.asarray(dumped["rewards"], dtype=np.float64))
    np.testing.assert_array_equal(ep.terminations, np.asarray(dumped["terminations"], dtype=bool))
    np.testing.assert_array_equal(ep.truncations, np.asarray(dumped["truncations"], dtype=bool))


@pytest.mark.parametrize("dataset_id", RUST_IDS)
def test_load_dataset_opens_what_rust_wrote(rust_written, dataset_id):
    ds = minari.load_dataset(dataset_id)
    dumped = rust_written[dataset_id]
    assert ds.id == dataset_id
    assert ds.total_episodes == dumped["total_episodes"] == len(dumped["episodes"])
    assert ds.total_steps == dumped["total_steps"] == sum(len(e["rewards"]) for e in dumped["episodes"])
    assert episode_seeds(ds) == [e["seed"] for e in dumped["episodes"]]
    for ep, de in zip(ds.iterate_episodes(), dumped["episodes"], strict=True):
        assert_episode_equals(ep, de)


def test_episodes_end_as_the_env_says(rust_written):
    # The fixture's time limits make some CartPole episodes terminate and
    # every Acrobot episode truncate; only the last step may end an episode.
    cart = minari.load_dataset("ibc_gym/cartpole/random-e0-v0")
    assert any(ep.terminations[-1] for ep in cart)
    for ep in list(cart) + list(minari.load_dataset("ibc_gym/acrobot/random-e0-v0")):
        assert ep.terminations[-1] or ep.truncations[-1]
        assert not (ep.terminations[:-1].any() or ep.truncations[:-1].any())
    assert all(ep.truncations[-1] and len(ep) == 30 for ep in minari.load_dataset("ibc_gym/acrobot/random-e2-v0"))


def test_environments_share_the_raw_trajectories(rust_written):
    e0, e1 = (minari.load_dataset(f"ibc_gym/cartpole/random-e{e}-v0") for e in (0, 1))
    for a, b in zip(e0, e1, strict=True):
        np.testing.assert_array_equal(a.observations[:, :4], b.observations[:, :4])
        np.testing.assert_array_equal(a.actions, b.actions)
        assert not np.array_equal(a.observations[:, 4:7], b.observations[:, 4:7])
        assert (a.observations[:, 7] == 0).all() and (b.observations[:, 7] == 1).all()


@pytest.mark.parametrize(("dataset_id", "env_id", "kwargs"), RUST_DATASETS)
def test_metadata_spaces_and_env_spec_match_gymnasium(minari_root, rust_written, dataset_id, env_id, kwargs):
    meta = raw_metadata(minari_root, dataset_id)
    # The keys minari's own writer always puts there, with its types.
    for key, kind in [("dataset_id", str), ("minari_version", str), ("data_format", str), ("total_episodes", int),
                      ("total_steps", int), ("observation_space", str), ("action_space", str), ("env_spec", str),
                      ("dataset_size", float), ("jpeg_encoding", bool), ("algorithm_name", str), ("description", str)]:
        assert isinstance(meta.get(key), kind), key
    assert meta["data_format"] == "arrow" and meta["minari_version"] == minari.__version__ == "0.5.4"
    env = gym.make(env_id, **kwargs)
    ds = minari.load_dataset(dataset_id)
    assert ds.observation_space == env.observation_space
    assert ds.action_space == env.action_space
    assert ds.env_spec == env.spec
    assert EnvSpec.from_json(meta["env_spec"]) == env.spec
    if set(kwargs) == {"env_index", "max_episode_steps"}:
        assert meta["env_spec"] == env.spec.to_json()  # to the letter
    injection = meta["ibc_injection"]
    assert injection["env_index"] == kwargs["env_index"]
    np.testing.assert_array_equal(np.asarray(injection["mixing"]).reshape(3, 3), env.unwrapped.injection["mixing"])


def test_listing_sees_the_datasets_without_warnings(rust_written, minari_written):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        local = minari.list_local_datasets()
    assert set(RUST_IDS + MINARI_IDS) <= set(local)


@pytest.mark.parametrize("dataset_id", RUST_IDS)
def test_recover_environment_replays_the_episodes(rust_written, dataset_id):
    ds = minari.load_dataset(dataset_id)
    env = ds.recover_environment()
    for ep, seed in zip(ds.iterate_episodes(), episode_seeds(ds), strict=True):
        obs, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(obs, ep.observations[0])
        for t, a in enumerate(ep.actions):
            obs, r, te, tr, _ = env.step(a)
            np.testing.assert_array_equal(obs, ep.observations[t + 1])
            assert (r, te, tr) == (ep.rewards[t], ep.terminations[t], ep.truncations[t]), t
    env.close()


def test_recover_environment_in_a_fresh_interpreter(minari_root, rust_written):
    # No `import ibc_gym`: the env spec's entry point brings it in.
    script = """
import sys, numpy as np, minari
ds = minari.load_dataset("ibc_gym/cartpole/random-e3-v0")
assert "ibc_gym" not in sys.modules
env = ds.recover_environment()
assert "ibc_gym" in sys.modules, "the entry point did not import ibc_gym"
ep = ds[0]
seed = next(iter(ds.storage.get_episode_metadata([0])))["seed"]
obs, _ = env.reset(seed=seed)
assert np.array_equal(obs, ep.observations[0])
for t, a in enumerate(ep.actions):
    obs, *_ = env.step(a)
    assert np.array_equal(obs, ep.observations[t + 1])
print("replayed", len(ep))
"""
    env = dict(os.environ, MINARI_DATASETS_PATH=str(minari_root))
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("replayed ")


def test_every_registered_task_gets_its_registration(minari_root):
    # The env spec Rust writes names the entry points ibc_gym registered.
    ids = sorted(k for k in gym.registry if k.startswith("ibc_gym/"))
    assert ids, "ibc_gym registered nothing"
    for env_id in ids:
        run_datasets("collect", "--root", str(minari_root), "--task", env_id, "--episodes", "1",
                     "--env-indices", "0", "--name", "spec", "--max-episode-steps", "5", "--overwrite")
        task = env_id.split("/")[1].split("-v")[0].lower()
        ds = minari.load_dataset(f"ibc_gym/{task}/spec-e0-v0")
        registered = gym.spec(env_id)
        assert ds.env_spec.id == env_id
        assert ds.env_spec.entry_point == registered.entry_point
        assert ds.env_spec.vector_entry_point == registered.vector_entry_point
        assert ds.env_spec.reward_threshold == registered.reward_threshold


@pytest.mark.parametrize("dataset_id", MINARI_IDS)
def test_rust_reads_what_minari_wrote(minari_root, minari_written, dataset_id):
    ds = minari.load_dataset(dataset_id)
    dumped = rust_dump(minari_root, dataset_id)
    assert dumped["total_episodes"] == ds.total_episodes == 4
    assert dumped["total_steps"] == ds.total_steps
    assert EnvSpec.from_json(dumped["env_spec"]) == ds.env_spec
    meta = raw_metadata(minari_root, dataset_id)
    assert json.loads(dumped["observation_space"]) == json.loads(meta["observation_space"])
    assert json.loads(dumped["action_space"]) == json.loads(meta["action_space"])
    assert [e["seed"] for e in dumped["episodes"]] == episode_seeds(ds) == [100, 101, 102, 103]
    for ep, de, rec in zip(ds.iterate_episodes(), dumped["episodes"], minari_written[dataset_id], strict=True):
        assert_episode_equals(ep, de)
        # ... and both equal what was stepped.
        np.testing.assert_array_equal(np.stack(rec["observations"]), ep.observations)
        np.testing.assert_array_equal(np.asarray(rec["rewards"], dtype=np.float64), ep.rewards)


@pytest.mark.parametrize("dataset_id", MINARI_IDS)
def test_rust_rewrite_of_a_minari_dataset_loads_identically(minari_root, minari_written, dataset_id):
    copy_id = dataset_id.replace("-v0", "-rust-v0")
    run_datasets("copy", "--root", str(minari_root), "--id", dataset_id, "--to-id", copy_id, "--overwrite")
    original, copy = minari.load_dataset(dataset_id), minari.load_dataset(copy_id)
    assert copy.env_spec == original.env_spec
    assert copy.observation_space == original.observation_space and copy.action_space == original.action_space
    for a, b in zip(original, copy, strict=True):
        for key in ("observations", "actions", "rewards", "terminations", "truncations"):
            x, y = getattr(a, key), getattr(b, key)
            assert x.dtype == y.dtype and x.shape == y.shape, key
            np.testing.assert_array_equal(x, y)
    # Every metadata key survives (the id and the size are the copy's own).
    meta, meta_copy = raw_metadata(minari_root, dataset_id), raw_metadata(minari_root, copy_id)
    for m in (meta, meta_copy):
        m.pop("dataset_id"), m.pop("dataset_size")
    assert meta_copy == meta
    ep_meta = list(original.storage.get_episode_metadata(range(4)))
    assert list(copy.storage.get_episode_metadata(range(4))) == ep_meta
    assert "rewards_sum" in ep_meta[0]  # DataCollector's episode statistics


def test_rust_refuses_to_overwrite_a_dataset(minari_root, rust_written):
    out = cargo_datasets("collect", "--root", str(minari_root), "--task", "cartpole", "--episodes", "1",
                         "--env-indices", "0")
    assert out.returncode != 0 and "already exists" in out.stderr
    assert minari.load_dataset("ibc_gym/cartpole/random-e0-v0").total_episodes == 6
