"""BC training throughput, ibc (burn, Flex CPU backend) against PyTorch on CPU.

Both train the same network on the same kind of data: CartPole-sized rows
(8 dims, 2 actions, 10,000 rows), batch 64, Adam 1e-3, cross-entropy, one
shuffled pass after another. The Rust side is `bc::train` itself (the
`bc_throughput` example); the PyTorch side is the tightest ordinary loop:
data already in one tensor, batches sliced from a permutation, no
DataLoader. Best of `--repeats` runs each.

    python3 bench/bc_torch.py [--updates 5000] [--repeats 3] [--markdown]

Needs torch in the running interpreter (install it for the bench only;
CI never does). Builds the example with cargo in release mode.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def torch_updates_per_s(hidden: str, updates: int, repeats: int, threads: int) -> float:
    import torch

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    n, dim = 10_000, 8
    x = torch.rand(n, dim) * 2 - 1
    y = (x[:, 0] > 0).long()

    def net() -> torch.nn.Module:
        act = torch.nn.ReLU if hidden != "reference" else torch.nn.ELU
        if hidden == "reference":
            # The policy network of the paper (docs/reproduce.md): encoder
            # 8-64-64-16 (linear feature), head 16-64-64-2, ELU.
            return torch.nn.Sequential(
                torch.nn.Linear(dim, 64), act(), torch.nn.Linear(64, 64), act(), torch.nn.Linear(64, 16),
                torch.nn.Linear(16, 64), act(), torch.nn.Linear(64, 64), act(), torch.nn.Linear(64, 2),
            )
        widths = [dim] + [int(w) for w in hidden.split(",")]
        layers: list[torch.nn.Module] = []
        for a, b in zip(widths, widths[1:]):
            layers += [torch.nn.Linear(a, b), act()]
        layers.append(torch.nn.Linear(widths[-1], 2))
        return torch.nn.Sequential(*layers)

    best = 0.0
    for _ in range(repeats):
        model = net()
        opt = torch.optim.Adam(model.parameters(), lr=1e-3)
        loss_fn = torch.nn.CrossEntropyLoss()
        perm = torch.randperm(n)
        pos = 0
        start = time.perf_counter()
        for _ in range(updates):
            if pos + 64 > n:
                perm = torch.randperm(n)
                pos = 0
            idx = perm[pos : pos + 64]
            pos += 64
            opt.zero_grad(set_to_none=True)
            loss = loss_fn(model(x[idx]), y[idx])
            loss.backward()
            opt.step()
            # ibc reads the loss back every update (for its log); so does this.
            loss.item()
        best = max(best, updates / (time.perf_counter() - start))
    return best


def ibc_updates_per_s(hidden: str, updates: int, repeats: int) -> float:
    subprocess.run(
        ["cargo", "build", "--release", "-q", "-p", "ibc-agent", "--example", "bc_throughput"],
        cwd=ROOT,
        check=True,
    )
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    out = subprocess.run(
        [str(target / "release" / "examples" / "bc_throughput"), str(updates), hidden, str(repeats)],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])["updates_per_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--updates", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()
    try:
        import torch
    except ImportError:
        sys.exit("bench/bc_torch.py needs torch (pip install torch; bench only)")

    rows = []
    for hidden in ["64,64", "reference"]:
        ibc = ibc_updates_per_s(hidden, args.updates, args.repeats)
        t1 = torch_updates_per_s(hidden, args.updates, args.repeats, threads=1)
        tn = torch_updates_per_s(hidden, args.updates, args.repeats, threads=os.cpu_count() or 1)
        rows.append((hidden, ibc, t1, tn))

    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}"
    if args.markdown:
        print(f"Machine: {machine}; batch 64, {args.updates} updates, best of {args.repeats}.\n")
        print("| network | ibc (burn flex, 1 thread) | PyTorch 1 thread | PyTorch all cores | ibc / PyTorch (1 thread) |")
        print("|---|---:|---:|---:|---:|")
        for hidden, ibc, t1, tn in rows:
            name = "MLP 64-64 ReLU" if hidden == "64,64" else "paper's network (64-64-16 / 64-64, ELU)"
            print(f"| {name} | {ibc:,.0f}/s | {t1:,.0f}/s | {tn:,.0f}/s | {ibc / t1:.2f}x |")
    else:
        print(machine)
        for hidden, ibc, t1, tn in rows:
            print(f"{hidden:>10}: ibc {ibc:8.0f}/s  torch(1) {t1:8.0f}/s  torch({os.cpu_count()}) {tn:8.0f}/s  ratio {ibc / t1:.2f}x")


if __name__ == "__main__":
    main()
