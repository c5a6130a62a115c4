"""Fingerprints of short arena runs: a hash of every parameter and optimiser tensor after training, and of
the metrics each epoch logged (wall-clock columns left out).

    PYTHONPATH=<a checkout>/src .venv/bin/python scripts/param_hashes.py OUT_DIR

Run it on two commits (one torch thread, the same machine) and compare the printed lines: equal lines mean
the code changes left training bit for bit as it was. Each run trains 3 epochs of the arena preset
(800 steps, the first 800 stored before updates start) for METRA, GISD with Equivariant SAC and GISD with
PE-SAC, from seed 0.
"""

from __future__ import annotations

import csv
import hashlib
import subprocess
import sys
from pathlib import Path

import torch

RUNS = {
    "metra": ["--preset", "arena-metra"],
    "gisd-equivariant": ["--preset", "arena-gisd"],
    "gisd-partial": ["--preset", "arena-gisd", "--policy", "partial"],
}
SETTINGS = ["steps=2400", "learning_starts=800", "eval_every=1", "checkpoint_every=1", "threads=1"]
CLOCK_COLUMNS = {"sps", "wall_time"}


def tensors(obj, prefix: str = ""):
    """(name, tensor) for every tensor in a nested state, in a fixed order."""
    if isinstance(obj, torch.Tensor):
        yield prefix, obj
    elif isinstance(obj, dict):
        for k in sorted(obj, key=str):
            yield from tensors(obj[k], f"{prefix}/{k}")
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            yield from tensors(v, f"{prefix}/{i}")


def state_hash(state) -> str:
    h = hashlib.sha256()
    for _, t in tensors(state):
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def metrics_hash(path: Path) -> str:
    with path.open() as f:
        rows = [{k: v for k, v in r.items() if k not in CLOCK_COLUMNS} for r in csv.DictReader(f)]
    return hashlib.sha256(repr(rows).encode()).hexdigest()[:16]


def main(out: Path) -> None:
    for name, flags in RUNS.items():
        run = out / name
        cmd = [sys.executable, "-m", "gisd.cli", "train", *flags, "--seed", "0", "--out", str(run), "--no-progress"]
        done = subprocess.run([*cmd, "--set", *SETTINGS], capture_output=True, text=True)
        if done.returncode != 0:
            sys.exit(f"{name}: training failed (exit {done.returncode}):\n{done.stderr[-2000:]}")
        newest = max(run.glob("ckpt_*.pt"), key=lambda p: int(p.stem.split("_")[1]))
        agent = torch.load(newest, map_location="cpu", weights_only=False)["agent"]
        print(f"{name}: agent {state_hash(agent)} metrics {metrics_hash(run / 'metrics.csv')}")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
