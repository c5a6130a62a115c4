"""One writer per run folder: a second `gisd train` (or `--resume`) on a folder in use exits 2 naming the
process that holds it, the folder's metrics have every epoch exactly once, and a SIGKILLed holder leaves
no stale lock."""

import csv
import os
import signal
import subprocess
import sys
import time

import pytest

from gisd.errors import UserError
from gisd.runs.lock import hold
from gisd.training.config import preset
from gisd.training.trainer import Trainer

ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
TINY = ["hidden=16,16", "learning_starts=800", "grad_steps=2", "eval_every=5", "eval_skills=4", "threads=1"]


def holder(folder):
    """A separate process that takes the folder's lock and waits."""
    code = f"import time; from gisd.runs.lock import hold; hold({str(folder)!r}); print('held', flush=True); time.sleep(120)"
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=ENV)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_folder_held_by_another_process_is_refused_naming_it_and_freed_by_its_death(tmp_path):
    folder = tmp_path / "run"
    proc = holder(folder)
    cfg = preset("arena-metra").override(steps=800, progress=False, hidden=(16, 16))
    try:
        with pytest.raises(UserError, match=rf"in use by process {proc.pid}\b"), Trainer(cfg, folder):
            pass
        assert not (folder / "config.json").exists()  # refused before writing anything
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    with Trainer(cfg, folder):  # the kernel dropped the dead holder's lock
        pass
    assert (folder / "config.json").exists()


def test_the_lock_is_reentrant_within_a_process(tmp_path):
    with hold(tmp_path / "run"):
        with hold(tmp_path / "run"):
            pass
        proc = subprocess.run(
            [sys.executable, "-c", f"from gisd.runs.lock import hold; hold({str(tmp_path / 'run')!r})"],
            capture_output=True,
            text=True,
            env=ENV,
        )
        assert proc.returncode != 0 and "in use by process" in proc.stderr
    proc = subprocess.run(
        [sys.executable, "-c", f"from gisd.runs.lock import hold; hold({str(tmp_path / 'run')!r})"],
        capture_output=True,
        text=True,
        env=ENV,
    )
    assert proc.returncode == 0, proc.stderr


def train_command(out, *extra):
    return [
        sys.executable,
        "-m",
        "gisd.cli",
        "train",
        "--preset",
        "arena-metra",
        "--steps",
        "4000000",
        "--out",
        str(out),
        "--no-progress",
        "--set",
        *TINY,
        *extra,
    ]


@pytest.mark.parametrize("second", [(), ("--resume",)], ids=["train", "resume"])
def test_two_trainings_of_one_folder_the_second_exits_2_and_every_epoch_is_written_once(tmp_path, second):
    out = tmp_path / "run"
    first = subprocess.Popen(train_command(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (out / "metrics.csv").exists():
            time.sleep(0.05)
        other = subprocess.run(train_command(out, *second), capture_output=True, text=True, env=ENV, timeout=120)
        assert first.poll() is None, "the first run ended while the second ran"
    finally:
        first.send_signal(signal.SIGTERM)  # it checkpoints and stops at the end of its epoch
        first.wait(timeout=300)
    assert other.returncode == 2, other.stderr
    assert f"in use by process {first.pid}" in other.stderr and len(other.stderr.strip().splitlines()) == 1
    with open(out / "metrics.csv", newline="") as f:
        epochs = [int(r["epoch"]) for r in csv.DictReader(f)]
    assert len(epochs) >= 2 and epochs == list(range(len(epochs)))  # the step-0 evaluation, then each epoch once
