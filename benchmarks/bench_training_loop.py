"""Speed of the skill-discovery loop at METRA's Ant configuration (2×1024 networks, 8 × 200 steps then
50 updates per epoch), side by side in one run:

  * the full loop (vectorised collection with batched inference + updates) against a naive eager loop
    with one environment, the same networks and the same update ratio (1 update per 32 steps);
  * the update step's achieved FLOP rate (counted by torch's FlopCounterMode) as a fraction of the
    machine's matmul rate at the update's own shape and at 2048²;
  * collection with inference against bare `mj_step` physics (frame_skip 5);
  * GISD's update step (equivariant and partially equivariant SAC) against METRA's at equal width.

    python benchmarks/bench_training_loop.py [--threads 2] [--epochs 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from gisd.envs.ant import FRAME_SKIP, AntEnv, load_ant_model
from gisd.training.config import preset
from gisd.training.trainer import Trainer


def matmul_rate(m: int, k: int, n: int, seconds: float = 1.0) -> float:
    a, b = torch.randn(m, k), torch.randn(k, n)
    for _ in range(3):
        a @ b
    reps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        a @ b
        reps += 1
    return 2 * m * k * n * reps / (time.perf_counter() - t0)


def bare_physics_rate(steps: int = 4000) -> float:
    model = load_ant_model()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    ctrl = rng.uniform(-1, 1, size=(steps, model.nu))
    t0 = time.perf_counter()
    for i in range(steps):
        data.ctrl[:] = ctrl[i]
        for _ in range(FRAME_SKIP):
            mujoco.mj_step(model, data)
        if i % 200 == 199:
            mujoco.mj_resetData(model, data)
    return steps / (time.perf_counter() - t0)


def make_trainer(name: str, out: Path, **over) -> Trainer:
    cfg = preset(name).override(learning_starts=0, progress=False, eval_every=10**9, checkpoint_every=10**9, **over)
    return Trainer(cfg, out)


def time_updates(trainer: Trainer, n: int) -> float:
    batch = {k: trainer.agent._tensor(v) for k, v in trainer.buffer.sample(trainer.cfg.batch_size, trainer.rng).items()}
    trainer.agent.update(batch)
    t0 = time.perf_counter()
    for _ in range(n):
        trainer.agent.update(batch)
    return (time.perf_counter() - t0) / n


def update_flops(trainer: Trainer) -> int:
    batch = {k: trainer.agent._tensor(v) for k, v in trainer.buffer.sample(trainer.cfg.batch_size, trainer.rng).items()}
    with FlopCounterMode(display=False) as counter:
        trainer.agent.update(batch)
    return counter.get_total_flops()


def naive_loop_rate(trainer: Trainer, steps: int) -> float:
    """One AntEnv, one policy call per step, one update every 32 steps (METRA's 50 per 1,600)."""
    env = AntEnv()
    agent, rng = trainer.agent, np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    z = agent.sample_skills(1, rng)
    t0 = time.perf_counter()
    for t in range(steps):
        a = agent.act(obs[None], z)[0]
        obs, *_ = env.step(a)
        if t % 200 == 199:
            obs, _ = env.reset()
            z = agent.sample_skills(1, rng)
        if t % 32 == 31:
            batch = trainer.buffer.sample(trainer.cfg.batch_size, rng)
            agent.update({k: agent._tensor(v) for k, v in batch.items()})
    return steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--epochs", type=int, default=2, help="epochs of the full loop to time")
    p.add_argument("--updates", type=int, default=10, help="update steps per timing of one agent")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, MuJoCo {mujoco.__version__}")

    with tempfile.TemporaryDirectory() as tmp:
        metra = make_trainer("ant-metra", Path(tmp) / "metra")
        metra.collect_epoch()  # fill the buffer with one epoch of data

        # full loop: collection (vectorised, batched inference) + 50 updates, per epoch
        t_collect, t_update = [], []
        for _ in range(args.epochs):
            t0 = time.perf_counter()
            metra.collect_epoch()
            t1 = time.perf_counter()
            metra.update_epoch()
            t_collect.append(t1 - t0)
            t_update.append(time.perf_counter() - t1)
        steps = metra.cfg.num_envs * metra.T
        full = steps / (np.median(t_collect) + np.median(t_update))
        collect_rate = steps / np.median(t_collect)

        naive = naive_loop_rate(metra, steps)
        physics = bare_physics_rate()

        flops = update_flops(metra)
        t_metra = time_updates(metra, args.updates)
        achieved = flops / t_metra
        mm_update = matmul_rate(256, 1024, 1024)
        mm_2048 = matmul_rate(2048, 2048, 2048)

        gisd_eq = make_trainer("ant-gisd", Path(tmp) / "eq", policy="equivariant")
        gisd_eq.collect_epoch()
        gisd_pe = make_trainer("ant-gisd", Path(tmp) / "pe")
        gisd_pe.collect_epoch()
        # interleave to share the machine's noise
        times = {"metra": [], "gisd-equivariant": [], "gisd-partial": []}
        for _ in range(3):
            times["metra"].append(time_updates(metra, args.updates))
            times["gisd-equivariant"].append(time_updates(gisd_eq, args.updates))
            times["gisd-partial"].append(time_updates(gisd_pe, args.updates))
        med = {k: float(np.median(v)) for k, v in times.items()}

    print(f"\nfull loop (8 envs, batched inference, 50 updates / 1,600 steps): {full:8.1f} env steps/s")
    print(f"naive eager loop (1 env, 1 update / 32 steps)                : {naive:8.1f} env steps/s")
    print(f"  ratio full / naive                                         : {full / naive:8.2f}   (target >= 1.5)")
    print(f"\nupdate step: {flops / 1e9:.2f} GFLOP in {t_metra * 1e3:.1f} ms = {achieved / 1e9:.1f} GFLOP/s")
    print(f"matmul rate (256x1024)·(1024x1024): {mm_update / 1e9:.1f} GFLOP/s, 2048²: {mm_2048 / 1e9:.1f} GFLOP/s")
    print(f"  update / matmul at its shape                               : {achieved / mm_update:8.2f}   (target >= 0.60)")
    print(f"  update / matmul at 2048²                                   : {achieved / mm_2048:8.2f}")
    print(f"\ncollection with inference: {collect_rate:8.1f} env steps/s; bare mj_step physics: {physics:8.1f} steps/s")
    print(f"  ratio collection / physics                                 : {collect_rate / physics:8.2f}   (target >= 0.7)")
    print("\nupdate step at width 1024 (median of 3 interleaved timings):")
    for k, v in med.items():
        print(f"  {k:18s} {v * 1e3:7.1f} ms   {v / med['metra']:5.2f}x METRA   (target for GISD <= 1.3x)")


if __name__ == "__main__":
    main()
