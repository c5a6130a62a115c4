"""S Ant seeds on a CPU: one `gisd train --seeds` process against S single runs side by side.

    python benchmarks/bench_seed_processes.py [--cores 2] [--widths 256 512] [--seeds 2 4]
        [--presets ant-cpu-metra ant-cpu-gisd] [--steps 27200]

For each preset, width W (`hidden=W,W`) and S, the same S seeds are trained end to end by `gisd train` (the
preset's evaluations and checkpoints included), three ways, one after another in this one run:

  * `batched`:  one process, `--seeds 0 … S-1`, with `--cores` torch threads;
  * `singles`:  S processes of one seed and one thread each, `--cores` of them at a time (as
    `gisd sweep --workers CORES --threads 1` runs them);
  * `pairs`:    (S ≥ 4) S/2 processes of `--seeds` two seeds each, one thread each, `--cores` at a time.

Printed for each: the wall-clock time until all S seeds are done (start-up included), and the machine's
steady rate, in seed env steps per second: over each process's metrics rows from the first one past
`learning_starts` to its last (updates and evaluations in proportion), the seeds it trains times its env
steps per second, summed over the processes that ran at the same time and averaged over the waves. The ratio
column divides each way's rate by `singles`'. Run it on an otherwise idle machine: the ways take turns, so
anything else running shifts them alike only if it runs throughout.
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

ROOT = Path(__file__).resolve().parents[1]


def gisd_cmd(preset: str, seeds: list[int], width: int, steps: int, threads: int, out: Path) -> list[str]:
    seed_args = ["--seed", str(seeds[0])] if len(seeds) == 1 else ["--seeds", *map(str, seeds)]
    return [
        sys.executable,
        "-m",
        "gisd.cli",
        "train",
        "--preset",
        preset,
        *seed_args,
        "--steps",
        str(steps),
        "--out",
        str(out),
        "--no-progress",
        "--set",
        f"hidden={width},{width}",
        f"threads={threads}",
    ]


def steady_rate(run: Path, learning_starts: int) -> float:
    """A run folder's env steps per second from its first metrics row past learning_starts to its last."""
    with open(run / "metrics.csv") as f:
        rows = [r for r in csv.DictReader(f) if r["wall_time"]]
    rows = [r for r in rows if int(r["env_steps"]) > learning_starts]
    if len(rows) < 2:
        raise SystemExit(f"{run}: too few metrics rows past learning_starts; raise --steps")
    first, last = rows[0], rows[-1]
    return (int(last["env_steps"]) - int(first["env_steps"])) / (float(last["wall_time"]) - float(first["wall_time"]))


def run_wave(jobs: list[tuple[list[str], Path, int]], threads: int) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    procs = [subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) for cmd, _, _ in jobs]
    for p, (cmd, _, _) in zip(procs, jobs):
        _, err = p.communicate()
        if p.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed ({p.returncode}): {err.decode()[-2000:]}")


def measure(way: str, preset: str, width: int, S: int, steps: int, cores: int, tmp: Path) -> tuple[float, float]:
    """(wall seconds for all S seeds, steady machine rate in seed env steps/s) of one way."""
    from gisd.training.config import preset as load_preset

    learning_starts = load_preset(preset).learning_starts
    seeds = list(range(S))
    if way == "batched":
        groups, threads = [seeds], cores
    elif way == "pairs":
        groups, threads = [seeds[i : i + 2] for i in range(0, S, 2)], 1
    else:
        groups, threads = [[s] for s in seeds], 1
    per_wave = 1 if way == "batched" else cores
    waves = [groups[i : i + per_wave] for i in range(0, len(groups), per_wave)]
    rates, start = [], time.perf_counter()
    for w, wave in enumerate(waves):
        jobs = []
        for g in wave:
            out = tmp / f"{preset}-{width}-{S}-{way}-{w}-{g[0]}"
            jobs.append((gisd_cmd(preset, g, width, steps, threads, out), out, len(g)))
        run_wave(jobs, threads)
        rate = 0.0
        for _, out, n in jobs:
            folder = out / f"seed{_first(out)}" if n > 1 else out
            rate += n * steady_rate(folder, learning_starts)
        rates.append(rate)
    return time.perf_counter() - start, sum(rates) / len(rates)


def _first(out: Path) -> str:
    return sorted(p.name[4:] for p in out.glob("seed*") if p.is_dir())[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cores", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--widths", type=int, nargs="+", default=[256, 512])
    ap.add_argument("--seeds", type=int, nargs="+", default=[2, 4])
    ap.add_argument("--presets", nargs="+", default=["ant-cpu-metra"])
    ap.add_argument("--steps", type=int, default=27_200, help="env steps of each seed (default 27,200: 17 epochs)")
    args = ap.parse_args()
    import torch

    print(f"# {time.strftime('%Y-%m-%d %H:%M')} torch {torch.__version__}, {args.cores} cores, {os.uname().machine}")
    print(f"# python benchmarks/bench_seed_processes.py {' '.join(sys.argv[1:])}")
    print("| preset | width | S | way | wall for all S seeds (s) | steady seed env steps/s | / singles |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    with tempfile.TemporaryDirectory() as d:
        for preset in args.presets:
            for width in args.widths:
                for S in args.seeds:
                    ways = ["singles", "batched"] + (["pairs"] if S >= 4 and S % 2 == 0 else [])
                    got = {way: measure(way, preset, width, S, args.steps, args.cores, Path(d)) for way in ways}
                    for way, (wall, rate) in got.items():
                        ratio = rate / got["singles"][1]
                        print(
                            f"| {preset} | 2×{width} | {S} | {way} | {wall:.0f} | {rate:.0f} | {ratio:.2f} |",
                            flush=True,
                        )


if __name__ == "__main__":
    main()
