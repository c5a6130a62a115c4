"""Cost of exact C4 equivariance: an EquivariantMLP 29 → 1024 → 1024 → 2 against a plain MLP of the same widths.

Ant's 29-d METRA observation with the C4 action, output the 2-D rot1 irrep, batch 256, CPU.
Both networks run in the same process, interleaved repetition by repetition, and the medians are
compared, so machine load affects both alike. Prints milliseconds and ratios (equivariant / plain):
training = forward + backward + Adam step; inference = eval mode under no_grad (cached weight).

    python benchmarks/bench_equivariant_mlp.py [--reps 30] [--threads N]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from torch import nn

from gisd.groups import CyclicGroup, signed_permutation_representation
from gisd.nn import EquivariantMLP


def ant_observation_rep():
    """ρ_S for Ant's 29-d observation: qpos[:15] then qvel[:14], under the generator g (a 90° turn).

    g: (x, y) → (-y, x) for position, linear and angular velocity; quaternion (w, x, y, z) → (w, -y, x, z);
    hip_{k+1}' = hip_k, ankle_{k+1}' = s_k s_{k+1} ankle_k with s = (+, -, -, +), joint velocities alike.
    Written as ρ(g) e_j = signs[j] e_{perm[j]}: coordinate j moves to perm[j], times signs[j].
    """
    perm, signs = list(range(29)), [1] * 29

    def planar(i):  # x → y (+), y → x (-)
        perm[i], perm[i + 1], signs[i], signs[i + 1] = i + 1, i, 1, -1

    def legs(start):  # hip_k, ankle_k at start + 2(k-1)
        s = [1, -1, -1, 1]
        for k in range(4):
            nxt = (k + 1) % 4
            perm[start + 2 * k], perm[start + 2 * k + 1] = start + 2 * nxt, start + 2 * nxt + 1
            signs[start + 2 * k + 1] = s[k] * s[nxt]

    planar(0), planar(4), legs(7), planar(15), planar(18), legs(21)
    return signed_permutation_representation(CyclicGroup(4), [(perm, signs)], name="ant_obs")


def plain_mlp(sizes):
    layers = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers[:-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=30)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    C4 = CyclicGroup(4)
    rep_in, rep_out = ant_observation_rep(), C4.irrep(1)
    nets = {
        "plain": plain_mlp([29, 1024, 1024, 2]),
        "equivariant": EquivariantMLP(rep_in, rep_out, hidden=(1024, 1024)),
    }
    opts = {k: torch.optim.Adam(n.parameters(), lr=1e-4) for k, n in nets.items()}
    x = torch.randn(args.batch, 29)
    target = torch.randn(args.batch, 2)

    def train_step(name):
        nets[name].train()
        loss = ((nets[name](x) - target) ** 2).mean()
        opts[name].zero_grad(set_to_none=True)
        loss.backward()
        opts[name].step()

    def infer_step(name):
        nets[name].eval()
        with torch.no_grad():
            nets[name](x)

    times = {(phase, k): [] for phase in ("train", "infer") for k in nets}
    for phase, step in (("train", train_step), ("infer", infer_step)):
        for k in nets:  # warm-up: allocator, caches
            for _ in range(3):
                step(k)
        for _ in range(args.reps):
            for k in nets:
                t0 = time.perf_counter()
                step(k)
                times[phase, k].append(time.perf_counter() - t0)

    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, batch {args.batch}, {args.reps} interleaved reps (median)")
    print(f"parameters: plain {sum(p.numel() for p in nets['plain'].parameters()):,}, "
          f"equivariant {sum(p.numel() for p in nets['equivariant'].parameters()):,}")
    for phase, label, goal in (("train", "training (fwd+bwd+Adam)", 1.3), ("infer", "inference (eval, no_grad)", 1.05)):
        plain = statistics.median(times[phase, "plain"]) * 1e3
        equi = statistics.median(times[phase, "equivariant"]) * 1e3
        print(f"{label:27s} plain {plain:7.2f} ms   equivariant {equi:7.2f} ms   ratio {equi / plain:5.2f}  (target ≤ {goal})")


if __name__ == "__main__":
    main()
