"""Cost of exact C4 equivariance: an EquivariantMLP 29 → 1024 → 1024 → 2 against a plain MLP of the same widths.

Ant's 29-d METRA observation (qpos[:15] ⊕ qvel[:14]) with its C4 action as `gisd.envs.ant` declares it,
output the 2-D rot1 irrep, hidden layers 256 regular fields each, batch 256, CPU.
Both networks run in the same process, interleaved repetition by repetition, and the medians are
compared, so machine load affects both alike. Prints milliseconds and ratios (equivariant / plain):
training = forward + backward + Adam step (the library's fused Adam, and torch's per-tensor one); inference = eval mode under no_grad (cached weight).

    python benchmarks/bench_equivariant_mlp.py [--reps 40] [--threads N]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from torch import nn

from gisd.agents.sac import make_adam
from gisd.envs.ant import ant_state_representation
from gisd.groups import CyclicGroup
from gisd.nn import EquivariantMLP


def plain_mlp(sizes):
    layers = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers[:-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=40)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    C4 = CyclicGroup(4)
    rep_in, rep_out = ant_state_representation(), C4.irrep(1)  # the 29-d observation; rot1 is 2-D
    nets = {
        "plain": plain_mlp([29, 1024, 1024, 2]),
        "equivariant": EquivariantMLP(rep_in, rep_out, hidden=(1024, 1024)),
    }
    # the library's fused Adam, and torch's default per-tensor Adam (which costs the plain MLP's 4x more
    # parameters more, so it flatters the ratio)
    opts = {
        "fused": {k: make_adam(n.parameters(), 1e-4, torch.device("cpu")) for k, n in nets.items()},
        "per-tensor": {k: torch.optim.Adam(n.parameters(), lr=1e-4, foreach=False) for k, n in nets.items()},
    }
    x = torch.randn(args.batch, 29)
    target = torch.randn(args.batch, 2)

    def train_step(name, adam):
        nets[name].train()
        loss = ((nets[name](x) - target) ** 2).mean()
        opts[adam][name].zero_grad(set_to_none=True)
        loss.backward()
        opts[adam][name].step()

    def infer_step(name):
        nets[name].eval()
        with torch.no_grad():
            nets[name](x)

    phases = {
        "train fused": lambda k: train_step(k, "fused"),
        "train per-tensor": lambda k: train_step(k, "per-tensor"),
        "infer": infer_step,
    }
    times = {(phase, k): [] for phase in phases for k in nets}
    for phase, step in phases.items():
        for k in nets:  # warm-up: allocator, caches
            for _ in range(3):
                step(k)
        for _ in range(args.reps):
            for k in nets:
                t0 = time.perf_counter()
                step(k)
                times[phase, k].append(time.perf_counter() - t0)

    print(
        f"torch {torch.__version__}, threads {torch.get_num_threads()}, batch {args.batch}, {args.reps} interleaved reps (median)"
    )
    print(
        f"parameters: plain {sum(p.numel() for p in nets['plain'].parameters()):,}, "
        f"equivariant {sum(p.numel() for p in nets['equivariant'].parameters()):,}"
    )
    for phase, label, goal in (
        ("train fused", "training, fused Adam", 1.3),
        ("train per-tensor", "training, per-tensor Adam", 1.3),
        ("infer", "inference (eval, no_grad)", 1.05),
    ):
        plain = statistics.median(times[phase, "plain"]) * 1e3
        equi = statistics.median(times[phase, "equivariant"]) * 1e3
        print(
            f"{label:27s} plain {plain:7.2f} ms   equivariant {equi:7.2f} ms   ratio {equi / plain:5.2f}  (target ≤ {goal})"
        )


if __name__ == "__main__":
    main()
