"""A run survives being killed at any moment, refuses unusable or unsafe checkpoints, and stops on NaN.

The kill tests run the real `gisd train` in a subprocess, kill it with SIGKILL (at chosen points: after a
metrics row but before its checkpoint, half-way through a checkpoint or metrics rewrite; and at random
moments), resume it with `--resume` until it finishes, and compare metrics.csv with an uninterrupted run
of the same seed: every epoch exactly once and every numeric column equal (wall-clock ones aside).
"""

from __future__ import annotations

import contextlib
import csv
import os
import pickle
import queue
import random
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from gisd.cli import main
from gisd.errors import UserError
from gisd.runs import checkpoint as ckpt

torch.set_num_threads(1)

EPOCHS = 6  # of 800 env steps (8 arena episodes of 100 steps)
TINY = [
    "--env",
    "arena",
    "--algo",
    "gisd",
    "--seed",
    "3",
    "--device",
    "cpu",
    "--no-progress",
    "--steps",
    str(800 * EPOCHS),
]
TINY_SET = [
    "hidden=16,16",
    "learning_starts=800",
    "grad_steps=4",
    "eval_every=1",
    "eval_skills=4",
    "checkpoint_every=1",
    "partial_free_hidden=8",
]
WALL_CLOCK = ("sps", "wall_time")
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}

# Runs `gisd train` with a pause at one point, announced by a line "PAUSED", so the test can kill it there.
HOOKED = r"""
import io, sys, time
from pathlib import Path
from gisd import cli
from gisd.runs import checkpoint
from gisd.training import trainer

point, epoch = sys.argv[1], int(sys.argv[2])

def pause():
    print("PAUSED", flush=True)
    time.sleep(600)

if point == "after-metrics":  # the epoch's metrics row is on disk, its checkpoint is not
    save = trainer.Trainer.save_checkpoint
    def save_checkpoint(self, r):
        if r.epoch == epoch:
            pause()
        return save(self, r)
    trainer.Trainer.save_checkpoint = save_checkpoint
else:  # half of the file is in its temporary
    target = {"mid-checkpoint": f"ckpt_{epoch}.pt", "mid-metrics-rewrite": "metrics.csv"}[point]
    write_atomically = checkpoint.atomic_write_bytes
    def atomic_write_bytes(path, write):
        if Path(path).name != target:
            return write_atomically(path, write)
        def half(f):
            buf = io.BytesIO()
            write(buf)
            f.write(buf.getvalue()[: len(buf.getvalue()) // 2])
            f.flush()
            pause()
        return write_atomically(path, half)
    checkpoint.atomic_write_bytes = atomic_write_bytes
sys.exit(cli.main(sys.argv[3:]))
"""


def train_args(out: Path, *extra: str, settings=()) -> list[str]:
    return ["train", *TINY, "--out", str(out), *extra, "--set", *TINY_SET, *settings]


class Run:
    """A `gisd train` subprocess whose output lines are read in the background."""

    def __init__(self, args: list[str], hook: tuple[str, int] | None = None):
        cmd = [sys.executable, "-c", HOOKED, hook[0], str(hook[1])] if hook else [sys.executable, "-m", "gisd.cli"]
        self.proc = subprocess.Popen(cmd + args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV)
        self.lines: queue.Queue[str | None] = queue.Queue()
        self.output: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line)
        self.lines.put(None)

    def wait_for(self, text: str, timeout: float = 120) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            if line is None:
                break
            self.output.append(line)
            if text in line:
                return
        self.kill()
        raise AssertionError(f"no {text!r} from gisd train; output:\n{''.join(self.output)}")

    def kill(self) -> int:
        self.proc.kill()
        return self.proc.wait()

    def finish(self, timeout: float = 180) -> tuple[int, str]:
        rc = self.proc.wait(timeout=timeout)
        time.sleep(0.05)
        while not self.lines.empty():
            line = self.lines.get()
            if line is not None:
                self.output.append(line)
        return rc, "".join(self.output)


def resume_to_end(out: Path, settings=()) -> str:
    rc, output = Run(train_args(out, "--resume", settings=settings)).finish()
    assert rc == 0, output
    return output


def read_metrics(out: Path) -> list[dict]:
    with open(out / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def assert_same_metrics(out: Path, reference: Path) -> None:
    rows, ref = read_metrics(out), read_metrics(reference)
    # the step-0 evaluation, then every epoch, each once
    assert [r["epoch"] for r in rows] == [str(e) for e in range(0, EPOCHS + 1)], "a metrics row is missing or doubled"
    for mine, theirs in zip(rows, ref):
        differ = {k: (mine[k], theirs[k]) for k in theirs if k not in WALL_CLOCK and mine[k] != theirs[k]}
        assert not differ, f"epoch {mine['epoch']} differs from the uninterrupted run: {differ}"


def metrics_epochs(out: Path) -> int:
    """The training epochs in metrics.csv (the step-0 evaluation row aside)."""
    return sum(int(r["epoch"]) >= 1 for r in read_metrics(out)) if (out / "metrics.csv").exists() else 0


def newest_epoch(out: Path) -> int:
    paths = ckpt.checkpoint_paths(out)
    return int(paths[0].stem.split("_")[1]) if paths else 0


STARTUP_SECONDS = 3.0  # python, torch and gymnasium imports before a run's first epoch


class Reference:
    """The uninterrupted run every interrupted one must reproduce; it runs beside the tests that need it
    until `path` is first asked for."""

    def __init__(self, out: Path):
        self.out, self.run, self.done = out, Run(train_args(out)), False

    @property
    def path(self) -> Path:
        if not self.done:
            rc, output = self.run.finish()
            assert rc == 0, output
            self.done = True
        return self.out


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Reference:
    return Reference(tmp_path_factory.mktemp("reference") / "run")


def in_process(args: list[str], capsys) -> tuple[int, str, str]:
    capsys.readouterr()
    try:
        rc = main(args)
    except SystemExit as exc:
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


# ---------------------------------------------------------------- kill -9 and resume


def test_killed_at_chosen_points_the_resumed_run_equals_the_uninterrupted_one(reference, tmp_path):
    out = tmp_path / "run"
    kills = 0

    # 1. after epoch 2's metrics row, before its checkpoint: the row must not be doubled
    run = Run(train_args(out), hook=("after-metrics", 2))
    run.wait_for("PAUSED")
    run.kill()
    kills += 1
    assert metrics_epochs(out) == 2 and newest_epoch(out) == 1

    # 2. half-way through writing ckpt_3: the previous checkpoint stays the newest, the temporary is ignored
    run = Run(train_args(out, "--resume"), hook=("mid-checkpoint", 3))
    run.wait_for("PAUSED")
    run.kill()
    kills += 1
    assert newest_epoch(out) == 2 and list(out.glob(".ckpt_3.pt.*.tmp"))
    assert ckpt.load_checkpoint(out / "ckpt_2.pt")["epoch"] == 2

    # 3. half-way through the resumed run's rewrite of metrics.csv (dropping epoch 3's row)
    run = Run(train_args(out, "--resume"), hook=("mid-metrics-rewrite", 0))
    run.wait_for("PAUSED")
    run.kill()
    kills += 1
    assert metrics_epochs(out) == 3  # the old file, whole

    # 4. SIGTERM: the run finishes its epoch, checkpoints it and exits 143
    run = Run(train_args(out, "--resume"))
    run.wait_for("run folder")
    while metrics_epochs(out) < 3:
        time.sleep(0.05)
    run.proc.send_signal(signal.SIGTERM)
    rc, output = run.finish()
    assert rc == 143 and "stopped by SIGTERM" in output, output
    assert newest_epoch(out) == metrics_epochs(out) >= 3

    # 5. at a random moment of a training epoch
    run = Run(train_args(out, "--resume"))
    run.wait_for("run folder")
    time.sleep(random.Random(5).uniform(0.3, 1.5))
    run.kill()
    kills += 1

    output = resume_to_end(out)
    assert "resuming from ckpt_" in output
    assert_same_metrics(out, reference.path)
    assert not list(out.glob(".*.tmp")), "a temporary left by a kill was not cleaned up"
    assert kills == 4

    # TensorBoard: the events of the rows redone after each kill were purged, so every step is there once
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(out / "tb"))
    events.Reload()
    steps = [e.step for e in events.Scalars("loss/phi")]
    assert sorted(steps) == [800 * e for e in range(1, EPOCHS + 1)]
    ref = {int(r["env_steps"]): float(r["loss/phi"]) for r in read_metrics(reference.path) if r["loss/phi"]}
    assert all(np.isclose(e.value, ref[e.step], rtol=1e-6) for e in events.Scalars("loss/phi"))


def kill_at_random_moments(out: Path, seed: int, span: float) -> int:
    """SIGKILL `gisd train --resume` at random times from the process start, 3 times, then let it finish;
    returns the number of kills (fewer if a run finished first). `span` is how long a whole run takes here,
    so the kill times scale with the machine's speed."""
    rng = random.Random(seed)
    kills = 0
    while kills < 3:
        run = Run(train_args(out, "--resume", settings=["checkpoint_every=2"]))
        time.sleep(rng.uniform(0.1, 0.8) * span)
        if run.proc.poll() is not None:
            rc, output = run.finish()
            assert rc == 0, output
            return kills
        run.kill()
        kills += 1
    resume_to_end(out, settings=["checkpoint_every=2"])
    return kills


def test_killed_at_random_moments_the_resumed_run_equals_the_uninterrupted_one(reference, tmp_path):
    """Kills land anywhere: in the imports, before or after the config is written, mid-epoch, mid-write.
    Checkpoints every 2 epochs, so the rows after a checkpoint are dropped and redone. Two seeds run side by side."""
    seeds = [11, 12]
    results: dict[int, int | BaseException] = {}
    rows = read_metrics(reference.path)
    span = STARTUP_SECONDS + float(rows[-1]["wall_time"])  # process start-up, then the training itself

    def chain(seed):
        try:
            results[seed] = kill_at_random_moments(tmp_path / f"run{seed}", seed, span)
        except BaseException as exc:  # reported by the test thread
            results[seed] = exc

    threads = [threading.Thread(target=chain, args=(seed,)) for seed in seeds]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for seed in seeds:
        if isinstance(results[seed], BaseException):
            raise results[seed]
        assert_same_metrics(tmp_path / f"run{seed}", reference.path)
    assert sum(results.values()) >= 3, results
    print(f"random kills per seed: {results}; every run resumed to the uninterrupted metrics")


# ---------------------------------------------------------------- unusable and unsafe checkpoints


def test_truncated_corrupted_foreign_and_future_checkpoints_are_refused_naming_the_reason(reference, tmp_path):
    good = ckpt.checkpoint_paths(reference.path)[0]
    data = good.read_bytes()
    bad = tmp_path / "ckpt_9.pt"

    for cut in (0, 3, 100, len(data) // 2, len(data) - 1):
        bad.write_bytes(data[:cut])
        with pytest.raises(UserError, match="truncated"):
            ckpt.load_checkpoint(bad)

    with zipfile.ZipFile(good) as z:  # flip one byte inside each stored member: tensors and the pickle alike
        members = [(i.filename, i.header_offset, i.file_size) for i in z.infolist() if i.file_size > 8]
    for name, offset, size in members:
        flipped = bytearray(data)
        start = (
            offset
            + 30
            + int.from_bytes(data[offset + 26 : offset + 28], "little")
            + int.from_bytes(data[offset + 28 : offset + 30], "little")
        )
        flipped[start + size // 2] ^= 0x40
        bad.write_bytes(bytes(flipped))
        with pytest.raises(UserError, match=f"corrupted.*{re.escape(name.split('/', 1)[1])}"):
            ckpt.load_checkpoint(bad)

    torch.save({"weights": torch.zeros(3)}, bad)
    with pytest.raises(UserError, match="not a gisd checkpoint"):
        ckpt.load_checkpoint(bad)
    bad.write_bytes(b"hello, not a checkpoint")
    with pytest.raises(UserError, match="not a gisd checkpoint"):
        ckpt.load_checkpoint(bad)
    ckpt.save_checkpoint(tmp_path / "current.pt", {"epoch": 1})
    state = ckpt.load_checkpoint(tmp_path / "current.pt")
    torch.save({**state, "version": ckpt.VERSION + 1}, bad)
    with pytest.raises(UserError, match=f"format version {ckpt.VERSION + 1}.*reads version {ckpt.VERSION}"):
        ckpt.load_checkpoint(bad)
    with pytest.raises(UserError, match="does not exist"):
        ckpt.load_checkpoint(tmp_path / "ckpt_404.pt")


class CreatesAFile:
    """Unpickling this calls open(path, "w"): code run by merely loading the file."""

    def __init__(self, path: Path):
        self.path = path

    def __reduce__(self):
        return open, (str(self.path), "w")


def test_a_pickle_that_would_run_code_on_load_is_refused_and_runs_nothing(tmp_path):
    marker = tmp_path / "created-by-the-pickle"
    assert pickle.loads(pickle.dumps(CreatesAFile(marker))) and marker.exists()  # the payload does work
    marker.unlink()

    archive = tmp_path / "ckpt_1.pt"  # a well-formed torch.save archive with valid CRCs around the payload
    torch.save({"format": ckpt.FORMAT, "version": ckpt.VERSION, "agent": CreatesAFile(marker)}, archive)
    with pytest.raises(UserError, match="could run code"):
        ckpt.load_checkpoint(archive)
    assert not marker.exists()

    bare = tmp_path / "ckpt_2.pt"  # a bare pickle is refused before it is unpickled at all
    bare.write_bytes(pickle.dumps(CreatesAFile(marker)))
    with pytest.raises(UserError, match="bare pickle"):
        ckpt.load_checkpoint(bare)
    assert not marker.exists()


def test_resume_skips_an_unusable_newest_checkpoint_says_so_and_still_matches(reference, tmp_path, capsys):
    out = tmp_path / "run"
    shutil.copytree(reference.path, out)
    newest, previous = ckpt.checkpoint_paths(out)[:2]
    marker = tmp_path / "created-by-the-pickle"
    torch.save({"format": ckpt.FORMAT, "version": ckpt.VERSION, "agent": CreatesAFile(marker)}, newest)

    rc, stdout, err = in_process(train_args(out, "--resume"), capsys)
    assert rc == 0, err
    assert f"warning: checkpoint {newest} holds objects that could run code" in err and "falling back" in err
    assert f"resuming from {previous.name}" in stdout
    assert not marker.exists()
    assert_same_metrics(out, reference.path)  # the last epoch was redone from the previous checkpoint

    for p in ckpt.checkpoint_paths(out):  # every checkpoint unusable: refused, naming each reason
        p.write_bytes(p.read_bytes()[:50])
    rc, _, err = in_process(train_args(out, "--resume"), capsys)
    assert (
        rc == 2 and "no usable checkpoint" in err and err.count("truncated") == 2 and len(err.strip().splitlines()) == 1
    )


def test_a_checkpoint_of_another_run_is_not_applied(tmp_path, capsys):
    out = tmp_path / "run"
    rc, _, err = in_process(train_args(out, "--steps", "800"), capsys)
    assert rc == 0, err
    other = tmp_path / "other"
    rc, _, err = in_process(train_args(other, "--steps", "800", settings=["hidden=8,8"]), capsys)
    assert rc == 0, err
    shutil.copy(other / "ckpt_1.pt", out / "ckpt_1.pt")
    rc, _, err = in_process(train_args(out, "--resume"), capsys)
    assert rc == 2 and "another config (hidden: [8, 8] there, [16, 16] here)" in err, err


# ---------------------------------------------------------------- NaN and infinities


def finite_checkpoints(out: Path) -> list[int]:
    epochs = []
    for p in ckpt.checkpoint_paths(out):
        state = ckpt.load_checkpoint(p)
        tensors = [t for t in state["agent"]["modules"].values() if t.is_floating_point()]
        assert all(torch.isfinite(t).all() for t in tensors), f"{p} holds non-finite weights"
        epochs.append(state["epoch"])
    return sorted(epochs)


def test_a_nan_observation_stops_the_run_naming_it_and_its_step(tmp_path, capsys, monkeypatch):
    from gisd.envs.vector import ArenaVectorEnv

    step, calls = ArenaVectorEnv._step, []

    def step_with_a_nan(self, actions):  # the 50th training step of epoch 3 (each epoch: 100 training + 100 eval
        obs, info = step(self, actions)  # steps, after the 100 of the step-0 evaluation)
        calls.append(1)
        if len(calls) == 100 + 2 * 200 + 50:
            obs[5, 1] = np.nan
        return obs, info

    monkeypatch.setattr(ArenaVectorEnv, "_step", step_with_a_nan)
    out = tmp_path / "run"
    rc, _, err = in_process(train_args(out), capsys)
    assert rc == 1
    assert "non-finite observation at env step 2000 (environment 5)" in err, err
    assert finite_checkpoints(out) == [1, 2] and metrics_epochs(out) == 2


def test_a_nan_loss_stops_the_run_naming_it_and_its_update(tmp_path, capsys, monkeypatch):
    from gisd.agents.skill_discovery import SkillAgent

    update, calls = SkillAgent.update, []

    def update_with_a_nan(self, batch):
        out = update(self, batch)
        calls.append(1)
        if len(calls) == 4 + 3:  # epoch 2, update 3 of 4
            out["loss/critic"] = torch.tensor(float("nan"))
        return out

    monkeypatch.setattr(SkillAgent, "update", update_with_a_nan)
    out = tmp_path / "run"
    rc, _, err = in_process(train_args(out), capsys)
    assert rc == 1
    assert "non-finite loss/critic at env step 1600 (update 3 of 4 in epoch 2)" in err, err
    assert "ckpt_1.pt, is kept" in err
    assert finite_checkpoints(out) == [1] and metrics_epochs(out) == 1


def test_nan_weights_with_finite_losses_are_never_checkpointed(tmp_path, capsys, monkeypatch):
    from gisd.agents.skill_discovery import SkillAgent

    update, calls = SkillAgent.update, []

    def update_then_poison(self, batch):  # the last update of epoch 3 leaves a NaN weight behind
        out = update(self, batch)
        calls.append(1)
        if len(calls) == 12:
            with torch.no_grad():
                next(self.critic.parameters()).view(-1)[-1] = float("inf")
        return out

    monkeypatch.setattr(SkillAgent, "update", update_then_poison)
    out = tmp_path / "run"
    rc, _, err = in_process(train_args(out), capsys)
    assert rc == 1
    assert "non-finite weights (critic." in err and "at env step 2400" in err, err
    assert finite_checkpoints(out) == [1, 2]


def test_a_diverging_learning_rate_stops_the_run_with_exit_code_1(tmp_path, capsys):
    rc, _, err = in_process(train_args(tmp_path / "run", settings=["lr=1e30"]), capsys)
    assert rc == 1 and "non-finite" in err and "at env step 800" in err and "Traceback" not in err, err


# ---------------------------------------------------------------- full disks and memory


@contextlib.contextmanager
def tiny_filesystem(path: Path, size: str):
    path.mkdir()
    if subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True
    ).returncode:
        pytest.skip("cannot mount a tmpfs here (not root?)")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def test_a_full_disk_stops_the_run_with_one_line_and_the_last_checkpoint_is_kept(tmp_path, capsys):
    with tiny_filesystem(tmp_path / "disk", "400k") as disk:
        out = disk / "run"
        rc, _, err = in_process(train_args(out, "--steps", "800"), capsys)  # one epoch fits
        assert rc == 0, err
        (disk / "filler").write_bytes(b"\0" * (os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize - 40_000))
        rc, _, err = in_process(train_args(out, "--resume", "--steps", str(800 * EPOCHS)), capsys)
        assert rc == 2 and "No space left on device" in err and "Traceback" not in err, err
        assert len(err.strip().splitlines()) == 1 and "cannot write" in err
        assert ckpt.load_checkpoint(ckpt.checkpoint_paths(out)[0])["epoch"] >= 1
        (disk / "filler").unlink()
        rc, stdout, err = in_process(train_args(out, "--resume", "--steps", "2400"), capsys)
        assert rc == 0 and metrics_epochs(out) == 3, err


def test_a_failing_fsync_is_reported_as_a_full_disk(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    fsync = os.fsync

    def full(fd):
        if (out / "ckpt_1.pt").exists():
            raise OSError(28, "No space left on device")
        return fsync(fd)

    monkeypatch.setattr(os, "fsync", full)
    rc, _, err = in_process(train_args(out, "--steps", "2400"), capsys)
    assert rc == 2 and "No space left on device" in err and len(err.strip().splitlines()) == 1, err
    assert ckpt.checkpoint_paths(out) == [out / "ckpt_1.pt"] and ckpt.load_checkpoint(out / "ckpt_1.pt")["epoch"] == 1
    assert not list(out.glob(".*.tmp"))


def test_a_replay_buffer_that_does_not_fit_in_memory_is_refused_before_anything_starts(tmp_path, capsys):
    out = tmp_path / "run"
    rc, stdout, err = in_process(train_args(out, settings=[f"buffer_size={10**13}"]), capsys)
    assert rc == 2 and "replay buffer" in err and "GiB" in err and "buffer_size" in err, err
    assert len(err.strip().splitlines()) == 1 and not stdout and not out.exists()


def test_the_buffer_size_is_printed_at_start(tmp_path, capsys):
    rc, stdout, _ = in_process(train_args(tmp_path / "run", "--steps", "800"), capsys)
    assert rc == 0 and "replay buffer 3 MiB" in stdout


def test_no_flipped_byte_in_a_checkpoint_loads_as_different_data(tmp_path):
    """Every single-bit error, at every byte of a small checkpoint, is refused or changes nothing that is
    read back (the zip's alignment padding and unused header fields carry no data)."""
    path = tmp_path / "ckpt_1.pt"
    b = torch.randn(7, generator=torch.Generator().manual_seed(0))
    ckpt.save_checkpoint(path, {"w": torch.arange(300, dtype=torch.float32), "b": b, "meta": {"epoch": 3}})
    raw = path.read_bytes()
    ref = ckpt.load_checkpoint(path)
    ref = {"w": ref["w"].clone(), "b": ref["b"].clone(), "meta": dict(ref["meta"])}
    refused, silently_different = 0, []
    for i in range(len(raw)):
        flipped = bytearray(raw)
        flipped[i] ^= 0x10
        bad = tmp_path / "flipped.pt"
        bad.write_bytes(bytes(flipped))
        try:
            got = ckpt.load_checkpoint(bad)
        except UserError:
            refused += 1
            continue
        if not (torch.equal(got["w"], ref["w"]) and torch.equal(got["b"], ref["b"]) and got["meta"] == ref["meta"]):
            silently_different.append(i)
    assert not silently_different, silently_different[:10]
    assert refused > len(raw) // 2  # most bytes matter, and their corruption is caught


@pytest.mark.parametrize(
    "error", [IndexError("pop from empty list"), OverflowError("int too large"), KeyError("x"), MemoryError()]
)
def test_an_unpickler_that_fails_on_a_corrupt_opcode_is_a_corrupted_checkpoint(tmp_path, monkeypatch, error):
    # a flipped byte that the archive's checks let through can leave torch's unpickler with an empty stack
    path = tmp_path / "ckpt_1.pt"
    ckpt.save_checkpoint(path, {"w": torch.zeros(3)})

    def failing_load(*args, **kwargs):
        raise error

    monkeypatch.setattr(torch, "load", failing_load)
    with pytest.raises(UserError, match="is corrupted"):
        ckpt.load_checkpoint(path)
