"""Acting on a batch: ``ibc_gym.agents.Policy`` against a PyTorch module of
the same shape and weights, both on one core.

The policy is a BC policy of the paper's architecture on CartPole (8 -> 64
-> 64 -> 16, linear feature, -> 64 -> 64 -> 2, ELU), trained briefly by
``ibc_gym.agents.train``; the PyTorch module is the same network with the
same weights, read from the policy file. Both map a batch of float32
observations (a numpy array) to greedy actions (an int64 numpy array): ours
is ``policy(obs)``; PyTorch's the tightest ordinary call, ``torch.no_grad``,
``torch.from_numpy`` (no copy), ``argmax``, ``.numpy()``, with
``torch.set_num_threads(1)``. The two must choose the same actions (checked
on every row whose two logits are not within float rounding). Best of
``--repeats`` runs of ``--calls`` calls each.

    python3 bench/policy_torch.py [--batch 1024] [--calls 300] [--repeats 5] [--markdown]

Needs torch in the running interpreter (install it for the bench only; CI
never does) and the installed ``ibc_gym``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np


def torch_module(record: dict):
    """The policy file's network as a torch ``nn.Sequential``."""
    import torch
    from torch import nn

    def linears(layers, activate_last):
        mods = []
        for i, layer in enumerate(layers):
            fan_in, fan_out = layer["shape"]
            lin = nn.Linear(fan_in, fan_out)
            w = np.asarray(layer["weights"], dtype=np.float32).reshape(fan_in, fan_out)
            lin.weight.data = torch.from_numpy(np.ascontiguousarray(w.T))
            lin.bias.data = torch.from_numpy(np.asarray(layer["bias"], dtype=np.float32))
            mods.append(lin)
            if i < len(layers) - 1 or activate_last:
                mods.append(nn.ELU())
        return mods

    assert record["activation"] == "elu" and record["input"] == {"kind": "full"}
    model = nn.Sequential(*linears(record["encoder"], record["feature_activation"]), *linears(record["head"], False))
    return model.eval()


def best_seconds_per_call(fn, obs, calls: int, repeats: int) -> float:
    fn(obs)  # warm up
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            fn(obs)
        best = min(best, (time.perf_counter() - start) / calls)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--calls", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args()

    import torch

    from ibc_gym import agents

    torch.set_num_threads(1)
    policy = agents.train("bc", "CartPole-v1", trajectories=5, updates=2000, seed=0)
    model = torch_module(json.loads(policy.to_json()))
    rng = np.random.default_rng(0)
    scale = np.array([1.0, 1.0, 0.1, 1.0, 1.0, 1.0, 1.0, 0.5], dtype=np.float32)
    obs = (rng.standard_normal((args.batch, 8)).astype(np.float32) * scale).astype(np.float32)

    def torch_act(x):
        with torch.no_grad():
            return model(torch.from_numpy(x)).argmax(1).numpy()

    with torch.no_grad():
        logits = model(torch.from_numpy(obs)).numpy()
    gap = np.abs(logits[:, 0] - logits[:, 1])
    clear = gap > 1e-4
    mismatched = int((policy(obs)[clear] != torch_act(obs)[clear]).sum())
    assert mismatched == 0, f"{mismatched} rows act differently"

    ours = best_seconds_per_call(policy, obs, args.calls, args.repeats)
    theirs = best_seconds_per_call(torch_act, obs, args.calls, args.repeats)
    rows = [
        ("ibc_gym Policy (Rust, 1 thread)", ours),
        (f"PyTorch {torch.__version__} (1 thread)", theirs),
    ]
    machine = f"{platform.machine()}, {os.cpu_count()} logical cores, Python {platform.python_version()}"
    if args.markdown:
        print(f"Batch of {args.batch} CartPole observations, best of {args.repeats} x {args.calls} calls; {machine}.\n")
        print("| actor | µs per batch | observations/s | ibc / PyTorch |")
        print("|---|---:|---:|---:|")
        for name, s in rows:
            print(f"| {name} | {s * 1e6:,.1f} | {args.batch / s:,.0f} | {theirs / s:.2f}x |")
    else:
        for name, s in rows:
            print(f"{name:<36} {s * 1e6:10.1f} us/batch {args.batch / s:14,.0f} obs/s  ({theirs / s:.2f}x PyTorch)")
        print(machine)


if __name__ == "__main__":
    main()
