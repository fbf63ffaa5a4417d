"""How much a policy file's action preference moves with each observation dim.

For each policy file given, rolls the first one out (greedy) in the
training environments to collect observations, then perturbs one
observation dim at a time by a tenth of its standard deviation over those
rows and reports the mean absolute change of the logit margin (logit of
action 1 minus logit of action 0, two-action tasks), per standard deviation
of the dim, and the share of the total on each dim. A policy that acts on
a spurious dim shows it here, in its training environments, without any
unseen environment.

Reads the policy files' own networks (inputs `full`, `select` and
`latent`, ELU MLPs, as `agent/src/policy/file.rs` stores them) and checks
each against the file's own behaviour first: the greedy returns it gets
here in the training environments are printed beside the file's report.

    python3 scripts/input_sensitivity.py --task CartPole-v1 --envs 0,1 icp.json ibc-inv.json
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np

import ibc_gym  # noqa: F401  (registers the ibc_gym environments)


def mlp(layers: list[dict], x: np.ndarray, activation_last: bool = False) -> np.ndarray:
    for i, layer in enumerate(layers):
        rows, cols = layer["shape"]
        x = x @ np.asarray(layer["weights"], dtype=np.float64).reshape(rows, cols) + np.asarray(layer["bias"])
        if i < len(layers) - 1 or activation_last:
            x = np.where(x > 0, x, np.expm1(np.minimum(x, 0)))
    return x


def logits(policy: dict, obs: np.ndarray) -> np.ndarray:
    inp = policy["input"]
    if inp["kind"] == "full":
        x = obs
    elif inp["kind"] == "select":
        x = obs[:, inp["dims"]]
    elif inp["kind"] == "latent":
        x = mlp(inp["layers"], (obs - np.asarray(inp["mean"])) / np.asarray(inp["scale"]))
    else:
        raise SystemExit(f"input kind {inp['kind']!r} is not read here")
    features = mlp(policy["encoder"], x, activation_last=policy.get("feature_activation", False))
    return mlp(policy["head"], features)


def rollout(policy: dict, task: str, env_index: int, episodes: int, seed: int) -> tuple[list[float], np.ndarray]:
    env = gym.make(f"ibc_gym/{task}", env_index=env_index)
    returns, rows = [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        done, total = False, 0.0
        while not done:
            rows.append(obs)
            action = int(np.argmax(logits(policy, np.asarray(obs, dtype=np.float64)[None])[0]))
            obs, reward, terminated, truncated, _ = env.step(action)
            total += reward
            done = terminated or truncated
        returns.append(total)
    env.close()
    return returns, np.asarray(rows, dtype=np.float64)


def sensitivity(policy: dict, rows: np.ndarray) -> np.ndarray:
    std = rows.std(axis=0)
    base = logits(policy, rows)
    margin = base[:, 1] - base[:, 0]
    out = np.zeros(rows.shape[1])
    for d in range(rows.shape[1]):
        if std[d] == 0:
            continue
        moved = rows.copy()
        moved[:, d] += 0.1 * std[d]
        m = logits(policy, moved)
        out[d] = np.mean(np.abs((m[:, 1] - m[:, 0]) - margin)) / 0.1
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", default="CartPole-v1")
    parser.add_argument("--envs", default="0,1", help="training environments, comma-separated")
    parser.add_argument("--episodes", type=int, default=4, help="episodes per environment")
    parser.add_argument("--seed", type=int, default=100, help="first reset seed")
    parser.add_argument("policies", nargs="+")
    args = parser.parse_args()
    envs = [int(e) for e in args.envs.split(",")]
    policies = [(path, json.load(open(path))) for path in args.policies]
    rows = []
    for e in envs:
        _, r = rollout(policies[0][1], args.task, e, args.episodes, args.seed + 1000 * e)
        rows.append(r)
    rows = np.vstack(rows)
    print(f"{len(rows)} rows from {policies[0][0]} in environments {envs}")
    print("| policy | greedy returns here | " + " | ".join(f"dim {d}" for d in range(rows.shape[1])) + " |")
    print("|---|---|" + "---:|" * rows.shape[1])
    for path, policy in policies:
        returns = [rollout(policy, args.task, e, 2, args.seed + 1000 * e)[0] for e in envs]
        s = sensitivity(policy, rows)
        share = s / s.sum() if s.sum() > 0 else s
        cells = " | ".join(f"{v:.2f} ({p:.0%})" for v, p in zip(s, share))
        print(f"| {path} | {returns} | {cells} |")


if __name__ == "__main__":
    main()
