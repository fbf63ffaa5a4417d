"""LunarLander-v3 fidelity: ours on rapier2d beside gymnasium's Box2D
version, over the same seeds and action sequences.

    python3 bench/lunar_lander_spin.py [--episodes 300] [--markdown]

Random actions: episode ``i`` resets with seed ``i`` and draws its actions
from ``numpy.random.default_rng(i).integers(4)``; both implementations see
the same actions (and ``cargo test -p ibc-envs --test lunar_lander --
--ignored fidelity_survey --nocapture`` draws the same ones in Rust, where
our mechanical energy is readable). Counts: episodes with an observation
outside ``observation_space``, steps with ``|angle| > 2 pi``, steps in
which the lander spins faster than ``SPIN`` rad/s and the episode goes on
(read from the observation's angular velocity, ``20 w / FPS``) and the
longest run of them, how episodes
end (at rest +100, crash or off screen -100, the 1000-step time limit), and
on Box2D the largest one-step gain of mechanical energy (the three bodies'
kinetic energy plus their potential energy in gravity). gymnasium's
``heuristic`` over seeds 0-99 (mean, share >= 200, mean length, outcomes)
and the no-op policy's crash step on seeds 0-9 complete the table.
"""

from __future__ import annotations

import argparse
import warnings

import gymnasium as gym
import numpy as np
from gymnasium.envs.box2d.lunar_lander import heuristic

import ibc_gym  # noqa: F401  (registers the ids)

IDS = ("LunarLander-v3", "ibc_gym/LunarLander-v3")
# Angular speed (rad/s) above which a lander that has not crashed counts as
# spinning: a full turn in about 20 steps, which only a hard impact gives.
SPIN = 6.0
# The observation's angular velocity is gymnasium's `20 w / FPS` (FPS 50).
OBS_TO_ANGULAR_SPEED = 50.0 / 20.0


def make(env_id: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make(env_id).unwrapped


def box2d_energy(env) -> float | None:
    """Mechanical energy (J) of gymnasium's lander and legs, or None for ours."""
    if not hasattr(env, "lander") or env.lander is None:
        return None
    total = 0.0
    for b in [env.lander, *env.legs]:
        c = b.localCenter
        inertia_cm = b.inertia - b.mass * (c[0] ** 2 + c[1] ** 2)
        v = b.linearVelocity
        total += 0.5 * b.mass * (v[0] ** 2 + v[1] ** 2) + 0.5 * inertia_cm * b.angularVelocity**2
        total += b.mass * 10.0 * b.worldCenter[1]
    return total


def outcome(terminated: bool, reward: float) -> str:
    if not terminated:
        return "timeout"
    return "rest" if reward == 100.0 else "crash"


def random_episodes(env_id: str, episodes: int) -> dict:
    env = make(env_id)
    space = env.observation_space
    lengths, steps_past, out_eps, ends, gain = [], 0, [], [], None
    spinning, longest_spin = 0, 0
    for seed in range(episodes):
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        t, out, before, run = 0, False, box2d_energy(env), 0
        while True:
            obs, reward, terminated, _, _ = env.step(int(rng.integers(4)))
            t += 1
            after = box2d_energy(env)
            if after is not None and before is not None:
                gain = max(gain or -np.inf, after - before)
            before = after
            out |= not space.contains(obs)
            steps_past += int(abs(obs[4]) > 2 * np.pi)
            if abs(obs[5]) * OBS_TO_ANGULAR_SPEED > SPIN and not terminated:
                spinning += 1
                run += 1
                longest_spin = max(longest_spin, run)
            else:
                run = 0
            if terminated or t >= 1000:
                break
        lengths.append(t)
        ends.append(outcome(terminated, reward))
        if out:
            out_eps.append(seed)
    return {
        "mean length": float(np.mean(lengths)),
        "steps": int(np.sum(lengths)),
        "steps past 2 pi": steps_past,
        "episodes out of space": len(out_eps),
        "seeds out of space": out_eps,
        "rest/crash/timeout": [ends.count(k) for k in ("rest", "crash", "timeout")],
        "steps spinning": spinning,
        "longest spin": longest_spin,
        "largest one-step energy gain (J)": gain,
    }


def heuristic_episodes(env_id: str, seeds: int = 100) -> dict:
    env = make(env_id)
    rets, lens, ends = [], [], []
    for seed in range(seeds):
        s, _ = env.reset(seed=seed)
        ret, t = 0.0, 0
        while True:
            s, r, terminated, _, _ = env.step(heuristic(env, s))
            ret += r
            t += 1
            if terminated or t >= 1000:
                break
        rets.append(ret)
        lens.append(t)
        ends.append(outcome(terminated, r))
    rets = np.array(rets)
    return {
        "mean": float(rets.mean()),
        "std": float(rets.std()),
        ">= 200": float((rets >= 200).mean()),
        "mean length": float(np.mean(lens)),
        "rest/crash/timeout": [ends.count(k) for k in ("rest", "crash", "timeout")],
    }


def noop_crash_steps(env_id: str) -> list[int]:
    env = make(env_id)
    out = []
    for seed in range(10):
        env.reset(seed=seed)
        t = 0
        while True:
            _, _, terminated, _, _ = env.step(0)
            t += 1
            if terminated or t >= 1000:
                break
        out.append(t)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args()
    rows = {}
    for env_id in IDS:
        rows[env_id] = {
            "random": random_episodes(env_id, args.episodes),
            "heuristic": heuristic_episodes(env_id),
            "noop": noop_crash_steps(env_id),
        }
        if not args.markdown:
            print(env_id, rows[env_id])
    if args.markdown:
        print("| measure | " + " | ".join(IDS) + " |")
        print("|---|" + "---:|" * len(IDS))
        lines = [
            ("heuristic mean ± std (seeds 0-99)", lambda r: f"{r['heuristic']['mean']:.1f} ± {r['heuristic']['std']:.1f}"),
            ("heuristic share >= 200", lambda r: f"{100 * r['heuristic']['>= 200']:.0f}%"),
            ("heuristic mean length", lambda r: f"{r['heuristic']['mean length']:.1f}"),
            ("heuristic rest / crash / timeout", lambda r: " / ".join(map(str, r["heuristic"]["rest/crash/timeout"]))),
            ("no-op crash step (seeds 0-9)", lambda r: ", ".join(map(str, r["noop"]))),
            (f"random: episodes out of observation_space (of {args.episodes})", lambda r: str(r["random"]["episodes out of space"])),
            ("random: steps with abs(angle) > 2 pi", lambda r: f"{r['random']['steps past 2 pi']} of {r['random']['steps']:,}"),
            (
                f"random: steps spinning > {SPIN:g} rad/s before the end (longest run)",
                lambda r: f"{r['random']['steps spinning']:,} ({r['random']['longest spin']})",
            ),
            ("random: mean length", lambda r: f"{r['random']['mean length']:.1f}"),
            ("random: rest / crash / timeout", lambda r: " / ".join(map(str, r["random"]["rest/crash/timeout"]))),
            (
                "random: largest one-step energy gain",
                lambda r: "(Rust: fidelity_survey)"
                if r["random"]["largest one-step energy gain (J)"] is None
                else f"{r['random']['largest one-step energy gain (J)']:.1f} J",
            ),
        ]
        for name, f in lines:
            print(f"| {name} | " + " | ".join(f(rows[i]) for i in IDS) + " |")


if __name__ == "__main__":
    main()
