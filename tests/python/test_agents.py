"""ibc_gym.agents and ibc_gym.benchmark: the learners from Python.

Checked against the ``ibc`` binary (same weights from the same request,
same returns from the same evaluation), against an independent numpy forward
pass of a policy file, and for every refusal a user can run into.
"""

from __future__ import annotations

import _thread
import json
import pickle
import subprocess
import signal
import threading
import time
from pathlib import Path

import gymnasium as gym
import minari
import numpy as np
import pytest

from ibc_gym import agents, benchmark
from helpers import cargo_test_executable

#: A small BC run: enough to act, fast in CI.
UPDATES = 300


@pytest.fixture(scope="module")
def ibc() -> str:
    return str(cargo_test_executable("bins", "ibc"))


def run(ibc: str, *args: str) -> str:
    done = subprocess.run([ibc, *args], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done.stdout


def network(path_or_text) -> dict:
    """A policy file without what names its producer and without the
    report's wall-clock times: everything a run determines."""
    text = path_or_text.read_text() if isinstance(path_or_text, Path) else path_or_text
    record = json.loads(text)
    record.pop("command")

    def strip(value):
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items() if k not in ("wall_seconds", "timings")}
        if isinstance(value, list):
            return [strip(v) for v in value]
        return value

    return strip(record)


def numpy_actions(record: dict, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The greedy actions of a full-input policy file computed with numpy in
    float64 (an implementation independent of the Rust one), and the gap
    between each row's two largest logits."""
    assert record["input"] == {"kind": "full"} and record["activation"] == "elu"

    def mlp(layers, h, last_activation):
        for i, layer in enumerate(layers):
            w = np.asarray(layer["weights"], dtype=np.float64).reshape(layer["shape"])
            h = h @ w + np.asarray(layer["bias"], dtype=np.float64)
            if i < len(layers) - 1 or last_activation:
                h = np.where(h > 0, h, np.expm1(np.minimum(h, 0)))
        return h

    feature = mlp(record["encoder"], obs.astype(np.float64), record["feature_activation"])
    logits = mlp(record["head"], feature, False)
    top2 = np.sort(logits, axis=1)[:, -2:]
    return logits.argmax(axis=1), top2[:, 1] - top2[:, 0]


@pytest.fixture(scope="module")
def cli_policy(ibc, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "bc.json"
    run(ibc, "train", "--method", "bc", "--task", "cartpole", "--trajectories", "2", "--updates", str(UPDATES),
        "--seed", "1", "--out", str(out), "--quiet")
    return out


def observations(n: int, seed: int = 0) -> np.ndarray:
    """CartPole-env-shaped observations spread over the states a policy meets."""
    rng = np.random.default_rng(seed)
    return (rng.standard_normal((n, 8)) * np.array([1.0, 1.0, 0.1, 1.0, 1.0, 1.0, 1.0, 0.5])).astype(np.float32)


def test_a_cli_policy_file_loads_and_acts_as_its_network_says(cli_policy):
    policy = agents.Policy.load(cli_policy)
    assert (policy.method, policy.task, policy.obs_dim, policy.n_actions) == ("bc", "CartPole-v1", 8, 2)
    assert policy.training_envs == [0, 1]
    obs = observations(1000)
    batch = policy(obs)
    assert batch.dtype == np.int64 and batch.shape == (1000,)
    expected, gap = numpy_actions(json.loads(cli_policy.read_text()), obs)
    # Rows whose two logits are within float32 rounding of each other may
    # tie differently in the two summation orders; there are next to none.
    clear = gap > 1e-4
    assert clear.sum() >= 990
    np.testing.assert_array_equal(batch[clear], expected[clear])
    assert 0 < batch.sum() < 1000  # both actions occur
    # One observation at a time gives the same actions, as plain ints.
    singles = [policy.act(o) for o in obs]
    assert all(type(a) is int for a in singles)
    np.testing.assert_array_equal(singles, batch)
    # Non-contiguous and float64 input read the same values.
    wide = np.zeros((1000, 16), dtype=np.float32)
    wide[:, ::2] = obs
    np.testing.assert_array_equal(policy(wide[:, ::2]), batch)
    np.testing.assert_array_equal(policy(obs.astype(np.float64)), batch)


def test_the_policy_acts_in_a_gymnasium_loop_and_evaluates_as_ibc_eval(ibc, cli_policy, tmp_path):
    policy = agents.Policy.load(cli_policy)
    env = gym.make(policy.env_spec, env_index=3)
    obs, _ = env.reset(seed=0)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        total += reward
        done = terminated or truncated
    report = tmp_path / "eval.json"
    run(ibc, "eval", "--policy", str(cli_policy), "--env-index", "0,1,3,7", "--episodes", "6", "--json", str(report))
    theirs = {r["env_index"]: [e["ret"] for e in r["summary"]["episodes"]] for r in json.loads(report.read_text())["results"]}
    ours = agents.evaluate(policy, [0, 1, 3, 7], episodes=6, seed=0)
    assert {e: list(r) for e, r in ours.items()} == theirs
    # The gymnasium loop above is episode 0 of env 3.
    assert total == theirs[3][0]
    assert list(agents.evaluate(policy, "2..4", episodes=2)) == [2, 3, 4]
    np.testing.assert_array_equal(agents.evaluate(policy, episodes=6)[None], theirs[0])


def test_training_from_python_gives_the_weights_of_ibc_train(ibc, cli_policy, tmp_path):
    policy = agents.train("bc", "CartPole-v1", trajectories=2, updates=UPDATES, seed=1)
    assert network(policy.to_json()) == network(cli_policy)
    # The file written by `out` is the same policy.
    out = tmp_path / "again.json"
    agents.train("bc", "ibc_gym/CartPole-v1", trajectories=2, updates=UPDATES, seed=1, out=out)
    assert network(out) == network(cli_policy)


def test_training_from_minari_datasets_gives_the_weights_of_ibc_train_data(ibc, tmp_path, monkeypatch):
    root = tmp_path / "datasets"
    run(ibc, "collect", "--task", "acrobot", "--episodes", "3", "--seed", "5", "--demos", "distinct", "--root", str(root))
    cli = tmp_path / "cli.json"
    run(ibc, "train", "--method", "bc", "--task", "acrobot", "--data", str(root), "--trajectories", "2",
        "--updates", str(UPDATES), "--seed", "2", "--out", str(cli), "--quiet")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    ids = [f"ibc_gym/acrobot/expert-e{e}-v0" for e in (0, 1)]
    for given in (ids, [minari.load_dataset(i) for i in ids], [root / i for i in ids]):
        policy = agents.train("bc", "Acrobot-v1", datasets=given, trajectories=2, updates=UPDATES, seed=2)
        assert network(policy.to_json()) == network(cli)


def test_training_on_a_cells_demonstrations_is_the_cells_own_run(ibc, tmp_path):
    # The paper cell (CartPole, N = 2, seed 1) trains on the expert's
    # episodes from seed 100,000 + 1,000 * 1 in both environments.
    data = benchmark.demonstrations("CartPole-v1", "paper", trajectories=2, seed=1)
    assert data["observations"].shape == (len(data["actions"]), 8)
    assert data["env_indices"] == [0, 1] and set(np.unique(data["env"])) == {0, 1}
    assert set(np.unique(data["episode"])) == {0, 1}
    cli = tmp_path / "cli.json"
    run(ibc, "train", "--method", "bc", "--task", "cartpole", "--trajectories", "2", "--demo-seed", "101000",
        "--updates", str(UPDATES), "--seed", "1", "--out", str(cli), "--quiet")
    policy = agents.train("bc", "CartPole-v1", datasets=data, updates=UPDATES, seed=1)
    record, theirs = network(policy.to_json()), network(cli)
    for key in ("encoder", "head", "env", "obs_dim", "input", "config"):
        assert record[key] == theirs[key], key
    # Distinct demonstrations in the panel protocol: each environment its own.
    panel = benchmark.demonstrations("CartPole-v1", "panel", trajectories=2, seed=1)
    first = {e: panel["observations"][panel["env"] == e][0, :4] for e in (0, 1)}
    assert not np.array_equal(first[0], first[1])


def test_score_of_our_policy_equals_ibc_eval_for_the_cells_environments(ibc, cli_policy, tmp_path):
    policy = agents.Policy.load(cli_policy)
    card = benchmark.score(policy, "CartPole-v1", "panel", trajectories=2, seed=1, profile="quick")
    assert card["train_envs"] == [0, 1] and card["unseen_envs"] == list(range(2, 22))
    assert card["eval_episodes"] == 10 and card["eval_seed"] == 0
    report = tmp_path / "eval.json"
    run(ibc, "eval", "--policy", str(cli_policy), "--env-index", "0,1,2..21", "--episodes", "10", "--json", str(report))
    theirs = json.loads(report.read_text())
    by_env = {r["env_index"]: r["summary"] for r in theirs["results"]}
    assert [e["env_index"] for e in card["envs"]] == list(range(22))
    for env in card["envs"]:
        assert env["returns"] == [e["ret"] for e in by_env[env["env_index"]]["episodes"]]
        assert env["mean"] == by_env[env["env_index"]]["mean"]
        assert env["role"] == ("training" if env["env_index"] < 2 else "unseen")
    means = [by_env[e]["mean"] for e in range(2, 22)]
    assert card["panel"]["mean"] == pytest.approx(np.mean(means), rel=1e-12)
    assert card["panel"]["worst"]["mean"] == min(means)
    ref = card["references"]
    assert ref["expert"] == 500.0 and 0 < ref["random"] < 50
    normalized = [(m - ref["random"]) / (ref["expert"] - ref["random"]) for m in means]
    assert card["panel"]["share_at_threshold"] == pytest.approx(np.mean([n >= 0.9 for n in normalized]))
    # Any callable, fed batches, gets exactly the same card.
    seen = []

    def outside(obs):
        assert obs.dtype == np.float32 and obs.ndim == 2 and obs.shape[1] == 8
        seen.append(len(obs))
        return policy(obs).tolist()

    assert benchmark.score(outside, "CartPole-v1", "panel", trajectories=2, seed=1, profile="quick") == card
    assert max(seen) == 10 and min(seen) >= 1


def test_score_in_the_papers_protocol_is_env_3(cli_policy):
    policy = agents.Policy.load(cli_policy)
    card = benchmark.score(policy, "CartPole-v1", trajectories=2, seed=1, profile="quick")
    assert card["unseen_envs"] == [3] and card["eval_episodes"] == 20
    assert card["panel"]["mean"] == card["envs"][2]["mean"]
    np.testing.assert_array_equal(
        card["envs"][2]["returns"], agents.evaluate(policy, 3, episodes=20, seed=0)[3]
    )


def test_bad_observations_are_python_errors(cli_policy):
    policy = agents.Policy.load(cli_policy)
    with pytest.raises(ValueError, match=r"shape \(n, 8\)"):
        policy(np.zeros((3, 7), dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        policy(np.zeros((2, 3, 8), dtype=np.float32))
    with pytest.raises(TypeError, match="floating point"):
        policy(np.zeros(8, dtype=np.int64))
    with pytest.raises(TypeError, match="floating point"):
        policy(np.array(["a"] * 8))
    bad = np.zeros((4, 8), dtype=np.float32)
    bad[2, 5] = np.nan
    with pytest.raises(ValueError, match="observation 2 .* dim 5"):
        policy(bad)
    assert policy(np.zeros((0, 8), dtype=np.float32)).shape == (0,)


def test_bad_files_configs_and_datasets_are_python_errors_and_write_nothing(ibc, cli_policy, tmp_path):
    with pytest.raises(OSError):
        agents.Policy.load(tmp_path / "missing.json")
    corrupt = tmp_path / "corrupt.json"
    corrupt.write_text(cli_policy.read_text()[:200])
    with pytest.raises(ValueError, match="truncated"):
        agents.Policy.load(corrupt)
    out = tmp_path / "never.json"
    with pytest.raises(ValueError, match="unknown field"):
        agents.train("bc", "CartPole-v1", trajectories=1, config={"learning_rat": 0.1}, out=out)
    with pytest.raises(ValueError, match="unknown method"):
        agents.train("dqn", "CartPole-v1", out=out)
    with pytest.raises(ValueError):
        agents.train("bc", "Pong-v5", out=out)
    with pytest.raises(ValueError, match="discrete"):
        agents.train("bc", "LunarLanderContinuous-v3", out=out)
    with pytest.raises(ValueError, match="trajectories"):
        agents.train("bc", "CartPole-v1", trajectories=0, out=out)
    # A dataset of another family: Acrobot data for a CartPole learner.
    root = tmp_path / "datasets"
    run(ibc, "collect", "--task", "acrobot", "--episodes", "1", "--root", str(root))
    acrobot = [root / f"ibc_gym/acrobot/expert-e{e}-v0" for e in (0, 1)]
    with pytest.raises(ValueError, match="Acrobot"):
        agents.train("bc", "CartPole-v1", datasets=acrobot, trajectories=1, out=out)
    with pytest.raises(ValueError, match="not both|carry their own"):
        agents.train("bc", "Acrobot-v1", datasets=acrobot, demos="distinct", trajectories=1, out=out)
    table = {"observations": np.zeros((4, 8), np.float32), "actions": np.array([0, 1, 2, 0]), "env": np.zeros(4, int)}
    with pytest.raises(ValueError, match="action 2"):
        agents.train("bc", "CartPole-v1", datasets=table, out=out)
    with pytest.raises(TypeError, match="integers"):
        agents.train("bc", "CartPole-v1", datasets={**table, "actions": np.zeros(4)}, out=out)
    assert not out.exists()
    # A policy of another task cannot be scored on CartPole's cells.
    acro = agents.train("bc", "Acrobot-v1", datasets=acrobot, trajectories=1, updates=10)
    with pytest.raises(ValueError, match="observes"):
        benchmark.score(acro, "CartPole-v1", trajectories=1, profile="quick")
    with pytest.raises(ValueError, match="protocol"):
        benchmark.score(acro, "Acrobot-v1", "pannel", trajectories=1)
    with pytest.raises(ValueError, match="panel"):
        benchmark.score(acro, "Acrobot-v1", "paper", trajectories=1, panel=[4, 5])


def test_an_outside_policys_errors_come_back_as_they_are(cli_policy):
    class Boom(Exception):
        pass

    def boom(obs):
        raise Boom("from the policy")

    with pytest.raises(Boom, match="from the policy"):
        benchmark.score(boom, "CartPole-v1", trajectories=1, profile="quick")
    with pytest.raises(ValueError, match="returned 1 actions"):
        benchmark.score(lambda obs: [0], "CartPole-v1", trajectories=1, profile="quick")
    with pytest.raises(ValueError, match="outside the action space"):
        benchmark.score(lambda obs: np.full(len(obs), 5), "CartPole-v1", trajectories=1, profile="quick")
    with pytest.raises(TypeError, match="integer actions"):
        benchmark.score(lambda obs: np.zeros(len(obs)), "CartPole-v1", trajectories=1, profile="quick")
    with pytest.raises(TypeError, match="callable"):
        benchmark.score(42, "CartPole-v1", trajectories=1, profile="quick")


def test_progress_is_reported_and_an_exception_in_it_stops_training(tmp_path):
    calls = []
    agents.train("bc", "CartPole-v1", trajectories=1, updates=2000, progress=lambda *a: calls.append(a))
    assert calls and all(stage == "bc" and total == 2000 for stage, _, total in calls)
    assert calls[-1][1] == 2000
    out = tmp_path / "stopped.json"

    def stop(stage, done, total):
        raise KeyboardInterrupt

    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        agents.train("bc", "CartPole-v1", trajectories=1, updates=10**7, progress=stop, out=out)
    assert time.monotonic() - start < 30
    assert not out.exists()


def test_ctrl_c_stops_training_cleanly_and_the_gil_is_free_meanwhile(tmp_path):
    out = tmp_path / "interrupted.json"
    ticks = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(1)
            time.sleep(0.001)

    # A process started in the background without job control inherits
    # SIGINT ignored, and then interrupt_main does nothing: install Python's
    # own handler so Ctrl-C is what it is in a terminal.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    counter = threading.Thread(target=count)
    counter.start()
    timer = threading.Timer(1.0, _thread.interrupt_main)
    timer.start()
    start = time.monotonic()
    try:
        with pytest.raises(KeyboardInterrupt):
            agents.train("ibc", "CartPole-v1", trajectories=1, updates=10**7, out=out)
    finally:
        stop.set()
        counter.join()
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    assert time.monotonic() - start < 30
    assert not out.exists()
    # Another Python thread ran while the learner trained.
    assert len(ticks) > 100


def test_policies_pickle_save_and_expose_their_report(cli_policy, tmp_path):
    policy = agents.Policy.load(cli_policy)
    back = pickle.loads(pickle.dumps(policy))
    obs = observations(50, seed=3)
    np.testing.assert_array_equal(back(obs), policy(obs))
    saved = tmp_path / "copy.json"
    policy.save(saved)
    assert network(saved) == network(cli_policy)
    assert policy.report["updates"] == UPDATES and 0.5 < policy.report["train_accuracy"] <= 1.0
    assert policy.config["updates"] == UPDATES and policy.config["seed"] == 1
    # The config round-trips into train.
    again = agents.train("bc", "CartPole-v1", trajectories=2, config=policy.config, seed=None)
    assert json.loads(again.to_json())["encoder"] == json.loads(cli_policy.read_text())["encoder"]
    spec = policy.env_spec
    assert spec.id == "ibc_gym/CartPole-v1" and spec.kwargs["env_index"] == 0
    assert "bc" in repr(policy)


def test_icp_trains_from_python_and_reads_only_its_dims(ibc, tmp_path):
    policy = agents.train("icp", "Acrobot-v1", trajectories=2, demos="distinct", updates=50, seed=3)
    dims = policy.report["dims"]
    assert dims and all(0 <= d < 9 for d in dims)  # never the indicator (dim 9)
    assert json.loads(policy.to_json())["input"] == {"kind": "select", "dims": dims}
    # The policy reads its dims alone: changing the others changes nothing.
    obs = np.random.default_rng(0).standard_normal((200, 10)).astype(np.float32)
    other = obs.copy()
    other[:, [d for d in range(10) if d not in dims]] += 5.0
    np.testing.assert_array_equal(policy(obs), policy(other))
    cli = tmp_path / "icp.json"
    run(ibc, "train", "--method", "icp", "--task", "acrobot", "--trajectories", "2", "--demos", "distinct",
        "--updates", "50", "--seed", "3", "--out", str(cli), "--quiet")
    assert network(policy.to_json()) == network(cli)


def test_vrex_with_domainbeds_schedule_and_selection_trains_as_the_cli_does(ibc, tmp_path):
    config = {"irm": {"schedule": "domainbed", "rescale": False, "l2": 0.0, "anneal_updates": 20,
                      "selection": {"penalty_weights": [1.0, 10.0], "anneal_updates": [20]}}}
    policy = agents.train("vrex", "CartPole-v1", trajectories=1, config=config, updates=40, seed=2)
    assert policy.method == "vrex"
    grid = policy.report["selection"]
    assert [p["penalty_weight"] for p in grid["points"]] == [1.0, 10.0]
    assert policy.config["irm"]["kind"] == "vrex"
    path = tmp_path / "vrex.json"
    path.write_text(json.dumps(config))
    cli = tmp_path / "vrex-policy.json"
    run(ibc, "train", "--method", "vrex", "--task", "cartpole", "--trajectories", "1", "--config", str(path),
        "--updates", "40", "--seed", "2", "--out", str(cli), "--quiet")
    assert network(policy.to_json()) == network(cli)
    with pytest.raises(ValueError, match="V-REx"):
        agents.train("vrex", "CartPole-v1", trajectories=1, config={"irm": {"kind": "irmv1"}}, updates=5)
