"""How often a random-action LunarLander episode spins past the observation
space's angle bound (|angle| > 2 pi), ours on rapier2d beside gymnasium's
Box2D version, over the same seeds and action sequences.

    python3 bench/lunar_lander_spin.py [--episodes 200]

Episode ``i`` resets with seed ``i`` and draws its actions from
``numpy.random.default_rng(i)``; both implementations see the same actions.
"""

from __future__ import annotations

import argparse
import warnings

import gymnasium as gym
import numpy as np

import ibc_gym  # noqa: F401  (registers the ids)


def measure(env_id: str, episodes: int) -> dict[str, float]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(env_id).unwrapped
    lengths, peaks, steps_out, episodes_out = [], [], 0, []
    for seed in range(episodes):
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        peak, t, out = 0.0, 0, False
        while True:
            obs, _, terminated, _, _ = env.step(int(rng.integers(4)))
            t += 1
            peak = max(peak, abs(float(obs[4])))
            if abs(obs[4]) > 2 * np.pi:
                steps_out += 1
                out = True
            if terminated or t >= 1000:
                break
        lengths.append(t)
        peaks.append(peak)
        if out:
            episodes_out.append(seed)
    return {
        "mean length": float(np.mean(lengths)),
        "mean peak |angle|": float(np.mean(peaks)),
        "steps": int(np.sum(lengths)),
        "steps past 2 pi": steps_out,
        "episodes past 2 pi": len(episodes_out),
        "seeds past 2 pi": episodes_out,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    for env_id in ("LunarLander-v3", "ibc_gym/LunarLander-v3"):
        print(env_id, measure(env_id, args.episodes))


if __name__ == "__main__":
    main()
