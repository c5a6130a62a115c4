"""Many seeds for the price of few: seed-batched training against the same seeds one after another, side by side.

    python benchmarks/bench_seeds.py [--threads 1] [--steps 6400] [--baseline-src DIR]

Prints, all measured in this one run (ratios, since machines are noisy):

  * whole arena runs (collection, updates, evaluation): S seeds as one run (`Trainer(seeds=…)`) against S single runs in
    sequence, S = 4 and 8, for METRA and GISD (Equivariant SAC): the time ratio (targets: ≤ 0.5× at 4, ≤ 0.35× at 8);
  * the update step alone at the arena's width and at METRA's Ant width (2×1024): S seeds batched against S
    single updates;
  * the achieved FLOP rate of the single-seed arena update (torch's FlopCounterMode) as a fraction of this
    machine's fp32 matmul rate at 2048²;
  * with --compile: the single-seed arena update with the networks torch.compiled (`compile=true`) against
    eager, and how long compiling took;
  * with --baseline-src (the src/ folder of an earlier checkout, e.g. a `git worktree` at the commit before
    the twin critics were one network): the single-seed arena update of that code against this one's,
    interleaved in subprocesses.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

from gisd.agents.methods import build_agent
from gisd.agents.seeds import stack_agents
from gisd.envs import make, symmetry_of
from gisd.training.config import preset
from gisd.training.trainer import Trainer

DEVICE = torch.device("cpu")


def sync() -> None:
    if DEVICE.type == "cuda":
        torch.cuda.synchronize()


def agents(name: str, S: int, **changes):
    env = make(name.split("-")[0])
    sym = symmetry_of(env)
    cfg = preset(name).override(**changes)
    out = []
    for s in range(S):
        torch.manual_seed(s)
        out.append(build_agent(cfg, env.observation_space.shape, env.action_space.shape[0], sym, DEVICE))
    return out, env.observation_space.shape[0], env.action_space.shape[0], cfg.batch_size


def batch(S: int | None, B: int, obs: int, act: int, D: int, g: torch.Generator) -> dict:
    lead = () if S is None else (S,)
    out = {
        "obs": torch.randn(*lead, B, obs, generator=g),
        "next_obs": torch.randn(*lead, B, obs, generator=g),
        "action": torch.rand(*lead, B, act, generator=g) * 2 - 1,
        "skill": torch.nn.functional.normalize(torch.randn(*lead, B, D, generator=g), dim=-1),
        "done": torch.zeros(*lead, B),
    }
    return {k: v.to(DEVICE) for k, v in out.items()}


def time_updates(step, repeats: int) -> float:
    step()  # warm-up: allocations, the equivariant layers' assembled weights
    sync()
    t0 = time.perf_counter()
    for _ in range(repeats):
        step()
    sync()
    return (time.perf_counter() - t0) / repeats


def update_ratio(name: str, S: int, repeats: int, **changes) -> tuple[float, float]:
    """(seconds for S single updates, seconds for one batched update of S seeds)."""
    singles, obs, act, B = agents(name, S, **changes)
    batched = stack_agents([copy.deepcopy(a) for a in singles])
    g = torch.Generator().manual_seed(0)
    D = singles[0].skill_dim
    one = [batch(None, B, obs, act, D, g) for _ in range(S)]
    many = batch(S, B, obs, act, D, g)
    sequential = time_updates(lambda: [a.update(b) for a, b in zip(singles, one)], repeats)
    together = time_updates(lambda: batched.update(many), repeats)
    return sequential, together


def run_ratio(name: str, S: int, steps: int, threads: int) -> tuple[float, float]:
    """(seconds for S single runs in sequence, seconds for the same S seeds as one run)."""
    cfg = preset(name).override(steps=steps, eval_every=5, threads=threads, progress=False, checkpoint_every=1000)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        for s in range(S):
            with Trainer(cfg.override(seed=s), Path(tmp) / f"single{s}") as t:
                t.run()
        sequential = time.perf_counter() - t0
        t0 = time.perf_counter()
        with Trainer(cfg, Path(tmp) / "batch", seeds=list(range(S))) as b:
            b.run()
        return sequential, time.perf_counter() - t0


def matmul_rate(n: int = 2048, repeats: int = 5) -> float:
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    t0 = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return 2 * n**3 * repeats / (time.perf_counter() - t0)


def update_flops(name: str) -> float:
    (agent,), obs, act, B = agents(name, 1)
    b = batch(None, B, obs, act, agent.skill_dim, torch.Generator().manual_seed(1))
    with FlopCounterMode(display=False) as counter:
        agent.update(b)
    return counter.get_total_flops()


SINGLE_UPDATE = """
import sys, time, torch
torch.set_num_threads(int(sys.argv[1]))
from gisd.envs import make, symmetry_of
from gisd.training.config import preset
from gisd.agents.methods import build_agent
env = make("arena"); sym = symmetry_of(env)
cfg = preset(sys.argv[2]); torch.manual_seed(0)
agent = build_agent(cfg, env.observation_space.shape, 2, sym, torch.device("cpu"))
g = torch.Generator().manual_seed(0)
b = {"obs": torch.randn(256, 2, generator=g) * 5, "next_obs": torch.randn(256, 2, generator=g) * 5,
     "action": torch.rand(256, 2, generator=g) * 2 - 1, "done": torch.zeros(256),
     "skill": torch.nn.functional.normalize(torch.randn(256, agent.skill_dim, generator=g), dim=-1)}
for _ in range(20): agent.update(b)
t0 = time.perf_counter()
for _ in range(int(sys.argv[3])): agent.update(b)
print((time.perf_counter() - t0) / int(sys.argv[3]))
"""


def subprocess_update(src: str, threads: int, name: str, repeats: int) -> float:
    env = dict(os.environ, PYTHONPATH=src)
    out = subprocess.run(
        [sys.executable, "-c", SINGLE_UPDATE, str(threads), name, str(repeats)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--steps", type=int, default=6400, help="env steps of each arena run (8 epochs of 800)")
    p.add_argument("--repeats", type=int, default=20, help="updates timed per measurement")
    p.add_argument("--baseline-src", help="src/ folder of another checkout to time the single-seed update of")
    p.add_argument("--skip-runs", action="store_true", help="only the update-step measurements")
    p.add_argument("--compile", action="store_true", help="also time torch.compiled networks against eager ones")
    p.add_argument(
        "--device",
        default="cpu",
        help="cpu, or cuda: the update-step measurements on the GPU, with S = "
        "1, 8 and 32 at METRA's Ant width (whole runs and the subprocess baseline stay on the CPU)",
    )
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    global DEVICE
    DEVICE = torch.device(args.device)
    if DEVICE.type == "cuda":
        args.skip_runs = True
    results = {"threads": args.threads, "torch": torch.__version__, "cpu": os.cpu_count()}
    print(f"torch {torch.__version__}, {args.threads} thread(s)")

    if not args.skip_runs:
        print(f"\nwhole arena runs of {args.steps:,} env steps: S single runs in sequence vs one batch of S seeds")
        for name in ("arena-metra", "arena-gisd"):
            for S in (4, 8):
                seq, bat = run_ratio(name, S, args.steps, args.threads)
                results[f"runs/{name}/S{S}"] = {"sequential_s": seq, "batched_s": bat, "ratio": bat / seq}
                print(f"  {name:12s} S={S}: sequential {seq:6.1f} s, batched {bat:6.1f} s, ratio {bat / seq:.2f}×")

    print("\nthe update step alone: S single updates vs one batched update of S seeds")
    cases = [("arena-metra", 4), ("arena-metra", 8), ("arena-gisd", 8), ("ant-metra", 2), ("ant-metra", 4)]
    if DEVICE.type == "cuda":
        cases = [("arena-metra", 8), ("ant-metra", 1), ("ant-metra", 8), ("ant-metra", 32)]
    for name, S in cases:
        changes = {}
        reps = args.repeats if name.startswith("arena") else max(3, args.repeats // 5)
        seq, bat = update_ratio(name, S, reps, **changes)
        results[f"update/{name}/S{S}"] = {"sequential_ms": 1e3 * seq, "batched_ms": 1e3 * bat, "ratio": bat / seq}
        print(
            f"  {name:12s} S={S}: {1e3 * seq / S:7.2f} ms per seed alone, {1e3 * bat / S:7.2f} ms per seed batched, "
            f"ratio {bat / seq:.2f}×"
        )

    if DEVICE.type == "cuda":
        print("\n" + json.dumps(results))
        return
    rate = matmul_rate()
    for name in ("arena-metra", "arena-gisd"):
        (agent,), obs, act, B = agents(name, 1)
        b = batch(None, B, obs, act, agent.skill_dim, torch.Generator().manual_seed(1))
        seconds = time_updates(lambda: agent.update(b), args.repeats)
        flops = update_flops(name)
        results[f"single/{name}"] = {
            "ms": 1e3 * seconds,
            "gflop_per_update": flops / 1e9,
            "fraction_of_matmul_rate": flops / seconds / rate,
        }
        print(
            f"\nsingle-seed {name} update: {1e3 * seconds:.2f} ms, {flops / 1e9:.3f} GFLOP, "
            f"{flops / seconds / 1e9:.1f} GFLOP/s = {flops / seconds / rate:.2f} of the 2048² matmul rate "
            f"({rate / 1e9:.0f} GFLOP/s)"
        )

    if args.compile:
        from gisd.training.trainer import compile_networks

        for name in ("arena-metra", "arena-gisd"):
            (eager,), obs, act, B = agents(name, 1)
            compiled = copy.deepcopy(eager)
            compile_networks(compiled)
            b = batch(None, B, obs, act, eager.skill_dim, torch.Generator().manual_seed(1))
            t0 = time.perf_counter()
            try:
                compiled.update(b)
            except Exception as exc:  # a network torch.compile cannot trace: say so, measure the rest
                print(f"compiled {name}: failed ({type(exc).__name__}: {str(exc).splitlines()[0][:120]})")
                continue
            warm = time.perf_counter() - t0
            e = time_updates(lambda: eager.update(b), args.repeats)
            c = time_updates(lambda: compiled.update(b), args.repeats)
            results[f"compile/{name}"] = {
                "eager_ms": 1e3 * e,
                "compiled_ms": 1e3 * c,
                "compile_s": warm,
                "speedup": e / c,
            }
            print(
                f"compiled {name} update: {1e3 * c:.2f} ms against eager {1e3 * e:.2f} ms ({e / c:.2f}×), "
                f"{warm:.0f} s to compile"
            )

    if args.baseline_src:
        here = str(Path(__file__).resolve().parents[1] / "src")
        for name in ("arena-metra", "arena-gisd"):
            old, new = [], []
            for _ in range(3):  # interleaved, so that a change in the machine's speed hits both alike
                old.append(subprocess_update(args.baseline_src, args.threads, name, args.repeats * 5))
                new.append(subprocess_update(here, args.threads, name, args.repeats * 5))
            o, n = min(old), min(new)
            results[f"baseline/{name}"] = {"baseline_ms": 1e3 * o, "this_ms": 1e3 * n, "speedup": o / n}
            print(
                f"single-seed {name} update: {args.baseline_src} {1e3 * o:.2f} ms, this code {1e3 * n:.2f} ms, "
                f"{o / n:.2f}× faster (best of 3 interleaved)"
            )
    print("\n" + json.dumps(results))


if __name__ == "__main__":
    main()
