"""What a seed batch's bit-identity costs: the update step of S seeds on the path that keeps each seed what it
is alone, against the plain batched path, side by side in one run.

    python benchmarks/bench_seed_identity.py [--widths 256 512 1024] [--seeds 2 4] [--repeats 5]

The bit-identical path (`seed_identity=true`, `stack_agents(exact=True)`) differs from the plain one (the
default) in two places:

  * `gisd.nn.members.member_linear` computes member by member where a batched matmul would sum otherwise (few
    rows, few inputs, few outputs: a network's first layer and its heads);
  * `gisd.agents.sac.Adam` steps the parameters whose members are not whole vectors of the fused kernel (the
    output biases, λ, α) member by member.

The plain path has neither: every layer one batched matmul, every tensor one fused Adam call. For each
method and width on Ant's shapes (29 observation numbers, 8 actions, batch 256, one torch thread), the script
prints the batched update's milliseconds on each path (the fastest update of interleaved rounds, the figure
least disturbed by other work on the machine), their ratio, and
whether each path's seeds equal their single runs bit for bit after 3 updates.
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np
import torch

from bench_limits import METHODS, agent_at, batch_for
from gisd.agents.seeds import seed_state, stack_agents


def seeds_of(name: str, over: dict, width: int, S: int):
    return [agent_at(name, over, width, seed=s) for s in range(S)]


def batched_of(singles, exact: bool):
    batched = stack_agents([copy.deepcopy(a) for a in singles], exact=exact)
    batched.generators = [torch.Generator().manual_seed(100 + s) for s in range(len(singles))]
    for s, a in enumerate(singles):
        a.generators = [torch.Generator().manual_seed(100 + s)]
    return batched


def identical_after(singles, steps: int, rng: np.random.Generator, exact: bool) -> int:
    """How many of the seeds' parameter tensors differ from their single runs after `steps` updates."""
    singles = [copy.deepcopy(a) for a in singles]
    batched = batched_of(singles, exact)
    for _ in range(steps):
        per_seed = [batch_for(a, rng) for a in singles]
        batched.update({k: torch.stack([b[k] for b in per_seed]) for k in per_seed[0]})
        for a, b in zip(singles, per_seed):
            a.update(b)
    return sum(
        not torch.equal(seed_state(batched, a, s)["modules"][k], v)
        for s, a in enumerate(singles)
        for k, v in a.state_dict().items()
    )


def update_ms(batched, many, repeats: int) -> float:
    """The fastest of `repeats` updates, in ms: the least disturbed by whatever else the machine runs."""
    batched.update(many)
    fastest = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        batched.update(many)
        fastest = min(fastest, time.perf_counter() - t0)
    return fastest * 1e3


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--widths", type=int, nargs="+", default=[256, 512, 1024])
    p.add_argument("--seeds", type=int, nargs="+", default=[2, 4])
    p.add_argument("--methods", nargs="+", default=["METRA", "PE-SAC"], choices=list(METHODS))
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--rounds", type=int, default=3)
    args = p.parse_args()
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, {torch.backends.cpu.get_cpu_capability()}, 1 thread")
    print(
        "| method | width | S | bit-identical path, ms | plain path, ms | identical / plain | differing tensors (identical, plain) |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for method in args.methods:
        name, over = METHODS[method]
        for width in args.widths:
            for S in args.seeds:
                singles = seeds_of(name, over, width, S)
                rng = np.random.default_rng(0)
                per_seed = [batch_for(a, rng) for a in singles]
                many = {k: torch.stack([b[k] for b in per_seed]) for k in per_seed[0]}
                exact, plain = [], []
                for _ in range(args.rounds):  # interleaved, so that a change of the machine's load hits both
                    exact.append(update_ms(batched_of(singles, True), many, args.repeats))
                    plain.append(update_ms(batched_of(singles, False), many, args.repeats))
                diff_exact = identical_after(singles, 3, np.random.default_rng(1), exact=True)
                diff_plain = identical_after(singles, 3, np.random.default_rng(1), exact=False)
                e, f = min(exact), min(plain)
                print(
                    f"| {method} | 2×{width} | {S} | {e:.1f} | {f:.1f} | {e / f:.3f} | {diff_exact}, {diff_plain} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
