"""Speed of the skill-discovery loop at METRA's Ant configuration (2×1024 networks, 8 × 200 steps then
50 updates per epoch), side by side in one run:

  * the full loop (vectorised collection with batched inference + updates; fp32, and bf16 autocast)
    against a naive eager loop (`naive_metra.py`: one environment, one policy call per step, plain
    per-component Adam, separate passes) with the same networks and the same update ratio (1 per 32 steps);
  * the update step's achieved FLOP rate (counted by torch's FlopCounterMode) as a fraction of the
    machine's matmul rate at the update's own shape and at 2048², in fp32 and in bf16;
  * collection with inference against bare `mj_step` physics (frame_skip 5);
  * GISD's update step (equivariant and partially equivariant SAC) against METRA's at equal width.

    python benchmarks/bench_training_loop.py [--threads 2] [--repeats 2] [--device cuda]

With `--device cuda` the networks and updates run on the GPU (the naive loop's too), the matmul rates are
the GPU's, and timings synchronise the device.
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
from naive_metra import NaiveMetra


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


DEVICE = "cpu"


def sync() -> None:
    if DEVICE.startswith("cuda"):
        torch.cuda.synchronize()


def make_trainer(name: str, out: Path, **over) -> Trainer:
    cfg = preset(name).override(
        learning_starts=0, progress=False, eval_every=10**9, checkpoint_every=10**9, device=DEVICE, **over
    )
    return Trainer(cfg, out)


def one_batch(trainer: Trainer) -> dict:
    """A batch of the run's single seed, as its agent's update takes it."""
    (r,) = trainer.records
    return {k: trainer.learner.agent._tensor(v) for k, v in r.buffer.sample(trainer.cfg.batch_size, r.rng).items()}


def time_updates(trainer: Trainer, n: int) -> float:
    batch = one_batch(trainer)
    trainer.learner.agent.update(batch)
    sync()
    t0 = time.perf_counter()
    for _ in range(n):
        trainer.learner.agent.update(batch)
    sync()
    return (time.perf_counter() - t0) / n


def update_flops(trainer: Trainer) -> int:
    batch = one_batch(trainer)
    with FlopCounterMode(display=False) as counter:
        trainer.learner.agent.update(batch)
    return counter.get_total_flops()


def naive_loop_rate(naive: NaiveMetra, buffer, batch_size: int, steps: int) -> tuple[float, float]:
    """(env steps/s, seconds per update) of the naive loop: one AntEnv, one policy call per step, one
    update every 32 steps (METRA's 50 per 1,600)."""
    env, rng = AntEnv(), np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    z = sample_skill(rng, naive)
    t_update = []
    t0 = time.perf_counter()
    for t in range(steps):
        obs, *_ = env.step(naive.act(obs, z))
        if t % 200 == 199:
            obs, _ = env.reset()
            z = sample_skill(rng, naive)
        if t % 32 == 31:
            t1 = time.perf_counter()
            naive.update(buffer.sample(batch_size, rng))
            sync()
            t_update.append(time.perf_counter() - t1)
    return steps / (time.perf_counter() - t0), float(np.median(t_update))


def sample_skill(rng, naive) -> np.ndarray:
    z = rng.standard_normal(naive.phi(torch.zeros(1, 29, device=naive.device)).shape[-1])
    return (z / np.linalg.norm(z)).astype(np.float32)


def matmul_rate(dtype, m: int, k: int, n: int, seconds: float = 1.0) -> float:
    a, b = torch.randn(m, k, dtype=dtype, device=DEVICE), torch.randn(k, n, dtype=dtype, device=DEVICE)
    for _ in range(3):
        a @ b
    sync()
    reps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(10):
            a @ b
        sync()
        reps += 10
    return 2 * m * k * n * reps / (time.perf_counter() - t0)


def full_loop_epoch(trainer: Trainer) -> tuple[float, float]:
    t0 = time.perf_counter()
    trainer.collect(trainer.records)
    t1 = time.perf_counter()
    trainer.update(trainer.records)  # (ends with a host read of the epoch's losses: synchronised)
    return t1 - t0, time.perf_counter() - t1


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--repeats", type=int, default=2, help="interleaved repeats of each loop (one epoch each)")
    p.add_argument("--updates", type=int, default=8, help="update steps per timing of one agent")
    p.add_argument("--device", default="cpu", help="cpu (default) or cuda[:N]: where the networks and updates run")
    args = p.parse_args()
    global DEVICE
    DEVICE = args.device
    torch.set_num_threads(args.threads)
    where = torch.cuda.get_device_name(torch.device(DEVICE)) if DEVICE.startswith("cuda") else "CPU"
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, MuJoCo {mujoco.__version__}, networks on {where}"
    )

    with tempfile.TemporaryDirectory() as tmp:
        loops = {
            prec: make_trainer("ant-metra", Path(tmp) / f"metra-{prec}", precision=prec) for prec in ("fp32", "bf16")
        }
        for trainer in loops.values():
            trainer.collect(trainer.records)  # fill the buffer with one epoch of data
        metra = loops["fp32"]
        naive = NaiveMetra(metra.learner.agent, lr=metra.cfg.lr)
        steps = metra.cfg.num_envs * metra.T

        # the three loops, interleaved to share the machine's noise
        epoch = {prec: [] for prec in loops}
        naive_runs = []
        for _ in range(args.repeats):
            for prec, trainer in loops.items():
                epoch[prec].append(full_loop_epoch(trainer))
            naive_runs.append(naive_loop_rate(naive, metra.records[0].buffer, metra.cfg.batch_size, steps))
        full = {
            prec: steps / (np.median([c for c, _ in e]) + np.median([u for _, u in e])) for prec, e in epoch.items()
        }
        collect_rate = steps / np.median([c for e in epoch.values() for c, _ in e])
        naive_rate = float(np.median([r for r, _ in naive_runs]))
        naive_update = float(np.median([u for _, u in naive_runs]))
        physics = bare_physics_rate()

        flops = update_flops(metra)
        t_update = {prec: time_updates(trainer, args.updates) for prec, trainer in loops.items()}
        mm = {
            prec: matmul_rate(dt, 256, 1024, 1024) for prec, dt in (("fp32", torch.float32), ("bf16", torch.bfloat16))
        }
        mm_2048 = matmul_rate(torch.float32, 2048, 2048, 2048)

        # GISD against METRA at equal width, in both precisions, interleaved
        agents = {}
        for prec in ("fp32", "bf16"):
            agents[("metra", prec)] = loops[prec]
            for policy in ("equivariant", "partial"):
                trainer = make_trainer("ant-gisd", Path(tmp) / f"{policy}-{prec}", policy=policy, precision=prec)
                trainer.collect(trainer.records)
                agents[(f"gisd-{policy}", prec)] = trainer
        times = {k: [] for k in agents}
        for _ in range(3):
            for k, trainer in agents.items():
                times[k].append(time_updates(trainer, args.updates))
        med = {k: float(np.median(v)) for k, v in times.items()}

    print(f"\nfull loop, fp32 (8 envs, batched inference, 50 updates / 1,600 steps): {full['fp32']:8.1f} env steps/s")
    print(f"full loop, bf16 autocast                                        : {full['bf16']:8.1f} env steps/s")
    print(f"naive eager loop (1 env, 1 update / 32 steps, fp32)             : {naive_rate:8.1f} env steps/s")
    print(
        f"  ratio full fp32 / naive                                       : {full['fp32'] / naive_rate:8.2f}   (target >= 1.5)"
    )
    print(
        f"  ratio full bf16 / naive                                       : {full['bf16'] / naive_rate:8.2f}   (target >= 1.5)"
    )
    print(
        f"  update step: naive {naive_update * 1e3:.1f} ms, library fp32 {t_update['fp32'] * 1e3:.1f} ms, bf16 {t_update['bf16'] * 1e3:.1f} ms"
    )
    print(
        f"\nupdate step: {flops / 1e9:.2f} GFLOP; fp32 {flops / t_update['fp32'] / 1e9:.1f} GFLOP/s, bf16 {flops / t_update['bf16'] / 1e9:.1f} GFLOP/s"
    )
    print(
        f"matmul rate (256x1024)·(1024x1024): fp32 {mm['fp32'] / 1e9:.1f} GFLOP/s, bf16 {mm['bf16'] / 1e9:.1f} GFLOP/s; fp32 2048²: {mm_2048 / 1e9:.1f} GFLOP/s"
    )
    print(
        f"  fp32 update / fp32 matmul at its shape                        : {flops / t_update['fp32'] / mm['fp32']:8.2f}   (target >= 0.60)"
    )
    print(
        f"  fp32 update / fp32 matmul at 2048²                            : {flops / t_update['fp32'] / mm_2048:8.2f}"
    )
    print(
        f"  bf16 update / bf16 matmul at its shape                        : {flops / t_update['bf16'] / mm['bf16']:8.2f}"
    )
    print(f"\ncollection with inference: {collect_rate:8.1f} env steps/s; bare mj_step physics: {physics:8.1f} steps/s")
    print(
        f"  ratio collection / physics                                    : {collect_rate / physics:8.2f}   (target >= 0.7)"
    )
    print("\nupdate step at width 1024 (median of 3 interleaved timings):")
    for (name, prec), v in med.items():
        print(
            f"  {name:18s} {prec}  {v * 1e3:7.1f} ms   {v / med[('metra', prec)]:5.2f}x METRA {prec}   (target for GISD <= 1.3x)"
        )


if __name__ == "__main__":
    main()
