"""The physical limit of the Ant loop on this machine: counted FLOPs of one gradient step, the matmul rates
at the update's shapes, and hence the most env steps/s each method could reach at METRA's update ratio.

For METRA, Equivariant SAC (GISD, `ant-gisd-paper --policy equivariant`) and PE-SAC (GISD as the paper runs it,
`ant-gisd-paper`) at
2×1024, 2×512 and 2×256:
  * FLOPs of one gradient step (φ, λ, twin Q, policy, α, targets) and of acting for one env step, counted by
    torch's FlopCounterMode on a batch of 256, not estimated;
  * the matmul rate, fp32 and bf16, at the hidden layers' shape (256×W)·(W×W) and at 2048²;
  * the ceiling: updates and acting at the matmul rate of the hidden layers' shape, 50 updates per 1,600 env
    steps, give env steps/s ≤ rate / (FLOPs(update) · 50/1600 + FLOPs(act)), in fp32 and in bf16; physics,
    evaluation and checkpoints only lower it;
  * the measured update: seconds per step and its FLOP rate as a fraction of the matmul rate of its shape, in
    fp32, and in bf16 (`precision=bf16`: the hidden-to-hidden layers autocast) against the bf16 matmul rate.

    python benchmarks/bench_limits.py [--threads 2] [--widths 1024 512 256] [--seconds 1]
    python benchmarks/bench_limits.py --baseline-src ../other-checkout/src [--threads 1] [--rounds 3]

With --baseline-src the script instead times the update of this code against another checkout's (each the
fastest update of interleaved subprocess rounds), so that a speed change is measured side by side.

Rates and times are this machine's at the moment of the run (other load lowers them); FLOPs are exact.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from bench_training_loop import matmul_rate  # the same measure as the loop benchmark's, on the CPU
from gisd.agents.methods import build_agent
from gisd.envs.ant import ant_symmetry
from gisd.training.config import preset

METHODS = {
    "METRA": ("ant-metra", {}),
    "Equivariant SAC": ("ant-gisd-paper", {"policy": "equivariant"}),
    "PE-SAC": ("ant-gisd-paper", {}),
}
UPDATES_PER_ENV_STEP = 50 / 1600
BATCH = 256


def agent_at(name: str, over: dict, width: int, seed: int = 0):
    cfg = preset(name).override(hidden=(width, width), device="cpu", **over)
    torch.manual_seed(seed)
    return build_agent(cfg, (29,), 8, ant_symmetry(), torch.device("cpu"))


def batch_for(agent, rng: np.random.Generator) -> dict[str, torch.Tensor]:
    z = rng.standard_normal((BATCH, agent.skill_dim))
    arrays = {
        "obs": rng.standard_normal((BATCH, 29)),
        "next_obs": rng.standard_normal((BATCH, 29)),
        "action": rng.uniform(-1, 1, (BATCH, 8)),
        "skill": z / np.linalg.norm(z, axis=1, keepdims=True),
    }
    return {k: torch.as_tensor(v, dtype=torch.float32) for k, v in arrays.items()}


def counted(fn) -> int:
    with FlopCounterMode(display=False) as counter:
        fn()
    return counter.get_total_flops()


def seconds_per_call(fn, seconds: float) -> float:
    fn()
    reps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fn()
        reps += 1
    return (time.perf_counter() - t0) / reps


FASTEST_UPDATE = """
import json, sys, time
import numpy as np, torch
from gisd.agents.methods import build_agent
from gisd.envs.ant import ant_symmetry
from gisd.training.config import preset
threads, name, over, width, seconds = int(sys.argv[1]), sys.argv[2], json.loads(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5])
torch.set_num_threads(threads)
cfg = preset(name).override(hidden=(width, width), device="cpu", **over)
torch.manual_seed(0)
agent = build_agent(cfg, (29,), 8, ant_symmetry(), torch.device("cpu"))
rng = np.random.default_rng(0)
z = rng.standard_normal((256, agent.skill_dim))
arrays = {"obs": rng.standard_normal((256, 29)), "next_obs": rng.standard_normal((256, 29)),
          "action": rng.uniform(-1, 1, (256, 8)), "skill": z / np.linalg.norm(z, axis=1, keepdims=True)}
batch = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in arrays.items()}
agent.update(batch)
fastest, t_end = float("inf"), time.perf_counter() + seconds
while time.perf_counter() < t_end:
    t0 = time.perf_counter()
    agent.update(batch)
    fastest = min(fastest, time.perf_counter() - t0)
print(fastest)
"""


def fastest_update(src: str, threads: int, name: str, over: dict, width: int, seconds: float) -> float:
    """The fastest update (s) of the agent the code in `src` (a checkout's src/ folder) builds, in a subprocess."""
    env = dict(os.environ, PYTHONPATH=src)
    args = [str(threads), name, json.dumps(over), str(width), str(seconds)]
    out = subprocess.run([sys.executable, "-c", FASTEST_UPDATE, *args], env=env, capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(f"the update of {src} failed:\n{out.stderr}")
    return float(out.stdout.strip().splitlines()[-1])


def against_baseline(baseline: str, threads: int, widths: list[int], seconds: float, rounds: int) -> None:
    """This code's update against another checkout's, each the fastest of `rounds` interleaved subprocesses."""
    here = str(Path(__file__).resolve().parents[1] / "src")
    print(f"\nthe update step against {baseline} (fastest of {rounds} interleaved rounds, {threads} thread(s))")
    print("| width | method | this code, ms | baseline, ms | baseline / this |")
    print("| --- | --- | --- | --- | --- |")
    for width in widths:
        for label, (name, over) in METHODS.items():
            this, base = float("inf"), float("inf")
            for _ in range(rounds):
                this = min(this, fastest_update(here, threads, name, over, width, seconds))
                base = min(base, fastest_update(baseline, threads, name, over, width, seconds))
            print(f"| 2×{width} | {label} | {this * 1e3:.1f} | {base * 1e3:.1f} | {base / this:.2f} |", flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--widths", type=int, nargs="+", default=[1024, 512, 256])
    p.add_argument("--seconds", type=float, default=1.0, help="timing window of each measure")
    p.add_argument("--baseline-src", help="the src/ folder of another checkout: its update against this code's")
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds of the baseline comparison")
    args = p.parse_args()
    if args.baseline_src:
        against_baseline(args.baseline_src, args.threads, args.widths, args.seconds, args.rounds)
        return
    torch.set_num_threads(args.threads)
    print(
        f"torch {torch.__version__}, {args.threads} threads, cpu capability {torch.backends.cpu.get_cpu_capability()}"
    )
    big = {d: matmul_rate(d, 2048, 2048, 2048, args.seconds) for d in (torch.float32, torch.bfloat16)}
    print(f"matmul at 2048²: fp32 {big[torch.float32] / 1e9:.1f} GFLOP/s, bf16 {big[torch.bfloat16] / 1e9:.1f} GFLOP/s")
    print(
        "\n| width | method | GFLOP / update | MFLOP / act | matmul at (256×W)·(W×W), GFLOP/s, fp32 / bf16 | ceiling, "
        "env steps/s, fp32 / bf16 | measured fp32 update, ms | its GFLOP/s | / fp32 matmul rate | "
        "measured bf16 update, ms | its GFLOP/s / bf16 matmul rate |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    rng = np.random.default_rng(0)
    for width in args.widths:
        rate = matmul_rate(torch.float32, BATCH, width, width, args.seconds)
        rate_bf16 = matmul_rate(torch.bfloat16, BATCH, width, width, args.seconds)
        for label, (name, over) in METHODS.items():
            agent = agent_at(name, over, width)
            batch = batch_for(agent, rng)
            obs, z = batch["obs"][:8].numpy(), batch["skill"][:8].numpy()
            update = counted(lambda: agent.update(batch))
            act = counted(lambda: agent.act(obs, z)) / len(obs)
            flops_per_env_step = update * UPDATES_PER_ENV_STEP + act
            t = seconds_per_call(lambda: agent.update(batch), args.seconds)
            agent16 = agent_at(name, {**over, "precision": "bf16"}, width)
            t16 = seconds_per_call(lambda: agent16.update(batch), args.seconds)
            print(
                f"| 2×{width} | {label} | {update / 1e9:.3f} | {act / 1e6:.2f} | {rate / 1e9:.1f} / {rate_bf16 / 1e9:.1f} | "
                f"{rate / flops_per_env_step:,.0f} / {rate_bf16 / flops_per_env_step:,.0f} | "
                f"{t * 1e3:.1f} | {update / t / 1e9:.1f} | {update / t / rate:.2f} | "
                f"{t16 * 1e3:.1f} | {update / t16 / rate_bf16:.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
