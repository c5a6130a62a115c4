"""`gisd train` end to end against the naive METRA loop at the Ant's configuration, side by side in one run.

    python benchmarks/bench_end_to_end.py [--threads 2] [--repeats 2] [--preset ant-metra] [--steps 19200]

`gisd train --preset PRESET --steps STEPS --set eval_every=1000 checkpoint_every=1000 threads=T` runs as a
subprocess, as a user runs it (start-up, logging, the step-0 evaluation and the final checkpoint included);
its rate is the median `sps` of its metrics rows past `learning_starts` (all with updates). The naive loop
(`naive_metra.py`: one environment, one policy call per step, one plain update every 32 steps, METRA's 50 per
1,600) runs in this process on the same networks with T threads. They alternate `--repeats` times; the
ratio of the medians is printed.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from bench_training_loop import make_trainer, naive_loop_rate
from gisd.training.config import preset as load_preset
from naive_metra import NaiveMetra


def gisd_train_rate(name: str, steps: int, threads: int, out: Path) -> tuple[float, float]:
    """(median sps of the rows past learning_starts, wall seconds of the whole command)."""
    cmd = [sys.executable, "-m", "gisd.cli", "train", "--preset", name, "--steps", str(steps), "--out", str(out)]
    cmd += ["--no-progress", "--set", "eval_every=1000", "checkpoint_every=1000", f"threads={threads}"]
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    t0 = time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}): {done.stderr[-2000:]}")
    starts = load_preset(name).learning_starts
    with open(out / "metrics.csv") as f:
        sps = [float(r["sps"]) for r in csv.DictReader(f) if r["sps"] and int(r["env_steps"]) > starts]
    if not sps:
        raise SystemExit(f"no metrics rows past learning_starts={starts}: raise --steps")
    return float(np.median(sps)), wall


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--preset", default="ant-metra")
    p.add_argument("--steps", type=int, default=19_200, help="env steps of the gisd train run")
    p.add_argument("--naive-steps", type=int, default=6_400, help="env steps of each naive-loop timing")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    print(f"# {time.strftime('%Y-%m-%d %H:%M')} torch {torch.__version__}, {args.threads} threads")
    print(f"# python benchmarks/bench_end_to_end.py {' '.join(sys.argv[1:])}")
    with tempfile.TemporaryDirectory() as tmp:
        trainer = make_trainer(args.preset, Path(tmp) / "buffer", precision="fp32")
        trainer.collect(trainer.records)  # one epoch of data for the naive loop's batches
        naive = NaiveMetra(trainer.learner.agent, lr=trainer.cfg.lr)
        buffer, batch = trainer.records[0].buffer, trainer.cfg.batch_size
        runs, naive_rates = [], []
        for i in range(args.repeats):
            runs.append(gisd_train_rate(args.preset, args.steps, args.threads, Path(tmp) / f"train{i}"))
            naive_rates.append(naive_loop_rate(naive, buffer, batch, args.naive_steps)[0])
            print(
                f"repeat {i}: gisd train {runs[-1][0]:.1f} env steps/s ({runs[-1][1]:.0f} s wall), naive {naive_rates[-1]:.1f}"
            )
    train = float(np.median([r for r, _ in runs]))
    naive_rate = float(np.median(naive_rates))
    print(f"\ngisd train --preset {args.preset} (median sps past learning_starts): {train:8.1f} env steps/s")
    print(f"naive loop (naive_metra.py, same networks and update ratio)      : {naive_rate:8.1f} env steps/s")
    print(f"gisd train / naive: {train / naive_rate:.2f}x (target >= 1.5x)")


if __name__ == "__main__":
    main()
