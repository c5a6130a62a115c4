"""A sweep trains every (algorithm, seed) as its own run, locally or on Ray, survives kills and failures,
and averages coverage over seeds."""

from __future__ import annotations

import csv
import json
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from gisd.cli import main

TINY = [
    "--steps",
    "1600",
    "--set",
    "hidden=16,16",
    "learning_starts=800",
    "grad_steps=2",
    "eval_every=1",
    "eval_skills=4",
    "partial_free_hidden=8",
]


def sweep_args(out: Path, algos=("metra",), seeds=(0, 1), *extra: str) -> list[str]:
    return ["sweep", "--env", "arena", "--algos", *algos, "--seeds", *map(str, seeds), "--out", str(out), *extra]


def metric_rows(run: Path) -> list[dict]:
    with open(run / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def coverage_rows(out: Path) -> list[dict]:
    with open(out / "coverage.csv", newline="") as f:
        return list(csv.DictReader(f))


def worker_pids(run: Path) -> list[int]:
    return [int(p) for p in re.findall(r"pid (\d+), 1 torch thread", (run / "train.log").read_text())]


def snapshot(folder: Path) -> dict:
    return {
        p.relative_to(folder): (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted(folder.rglob("*")) if p.is_file()
    }


def assert_finished(run: Path, steps: int) -> None:
    assert json.loads((run / "done.json").read_text())["env_steps"] == steps
    epochs = [int(r["epoch"]) for r in metric_rows(run)]
    assert epochs == list(range(0, steps // 800 + 1)), f"{run.name}: epochs {epochs}"  # the step-0 evaluation first


def free_ports(n: int) -> list[int]:
    """n distinct free ports: every socket stays bound until all are chosen, since a port released at once may be
    handed out again by the next bind (Ray refuses two of its components on one port)."""
    sockets = [socket.socket() for _ in range(n)]
    try:
        for s in sockets:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in sockets]
    finally:
        for s in sockets:
            s.close()


def free_port() -> int:
    return free_ports(1)[0]


def test_two_seeds_train_in_their_own_worker_processes_and_average_to_mean_and_standard_error(tmp_path, capsys):
    assert main(sweep_args(tmp_path, ("gisd",), (0, 1), "--workers", "2", *TINY)) == 0
    runs = [tmp_path / "arena-gisd-seed0", tmp_path / "arena-gisd-seed1"]
    for run in runs:
        assert_finished(run, 1600)
    pids = [worker_pids(run) for run in runs]
    assert all(len(p) == 1 for p in pids) and pids[0] != pids[1] and os.getpid() not in pids[0] + pids[1]

    rows = coverage_rows(tmp_path)
    assert list(rows[0]) == ["label", "env_steps", "mean", "se", "n"]
    assert {r["label"] for r in rows} == {"arena gisd-equivariant"}
    assert [int(r["env_steps"]) for r in rows] == [0, 800, 1600]  # the step-0 evaluation, then each epoch
    final = [float(metric_rows(run)[-1]["coverage"]) for run in runs]
    last = rows[-1]
    assert int(last["n"]) == 2
    assert float(last["mean"]) == pytest.approx(np.mean(final), rel=1e-5)
    assert float(last["se"]) == pytest.approx(np.std(final, ddof=1) / np.sqrt(2), rel=1e-5, abs=1e-9)
    assert (tmp_path / "coverage.png").stat().st_size > 0


def test_batched_seeds_make_the_runs_a_sweep_of_single_runs_makes(tmp_path, capsys):
    """--batch-seeds 2 over three seeds: one process trains seeds 0 and 1 together, another seed 2 alone; with
    seed_identity every run folder holds the metrics of the unbatched sweep, digit for digit, and running it
    again touches none."""
    timing = ("sps", "wall_time")
    rows = lambda run: [{k: v for k, v in r.items() if k not in timing} for r in metric_rows(run)]  # noqa: E731
    batched, single = tmp_path / "batched", tmp_path / "single"
    identity = [*TINY, "seed_identity=true"]
    assert main(sweep_args(batched, ("metra",), (0, 1, 2), "--workers", "2", "--batch-seeds", "2", *identity)) == 0
    assert "started  arena-metra-seeds0+1" in capsys.readouterr().out
    assert main(sweep_args(single, ("metra",), (0, 1, 2), "--workers", "2", *TINY)) == 0
    for seed in (0, 1, 2):
        run = f"arena-metra-seed{seed}"
        assert_finished(batched / run, 1600)
        assert rows(batched / run) == rows(single / run), run
    assert worker_pids(batched / "arena-metra-seed0") == []  # the batch logs into its first run's train.log
    assert "one seed batch" in (batched / "arena-metra-seed0" / "train.log").read_text()
    before = snapshot(batched)
    capsys.readouterr()
    assert main(sweep_args(batched, ("metra",), (0, 1, 2), "--batch-seeds", "2", *identity)) == 0
    assert "3 finished before, 0 to train" in capsys.readouterr().out
    assert {k: v for k, v in snapshot(batched).items() if not str(k).startswith("coverage")} == {
        k: v for k, v in before.items() if not str(k).startswith("coverage")
    }


def test_a_failing_run_is_reported_while_the_others_finish(tmp_path, capsys):
    # GISD on the arena's C4 has no `flip` irrep; METRA has no frequency mask and trains
    assert main(sweep_args(tmp_path, ("metra", "gisd"), (0,), *TINY, "irreps=flip")) == 1
    out = capsys.readouterr().out
    assert re.search(r"1 failed:\n  arena-gisd-seed0: unknown irrep 'flip'", out), out
    assert_finished(tmp_path / "arena-metra-seed0", 1600)
    assert not (tmp_path / "arena-gisd-seed0" / "done.json").exists()
    assert "Traceback" in (tmp_path / "arena-gisd-seed0" / "train.log").read_text()
    assert {r["label"] for r in coverage_rows(tmp_path)} == {"arena metra"}

    # a finished run is never trained over with another config: refused, its folder untouched
    before = snapshot(tmp_path / "arena-metra-seed0")
    changed = [a if a != "hidden=16,16" else "hidden=8,8" for a in TINY]
    assert main(sweep_args(tmp_path, ("metra",), (0,), *changed, "irreps=flip")) == 1
    assert "made with another config (hidden: [16, 16] there, [8, 8] here)" in capsys.readouterr().out
    assert snapshot(tmp_path / "arena-metra-seed0") == before


@pytest.mark.slow
def test_a_killed_sweep_run_again_finishes_every_run_without_touching_the_finished_ones(tmp_path, capsys):
    args = sweep_args(tmp_path, ("metra",), (0, 1), "--workers", "1", *TINY, "checkpoint_every=1")
    args[args.index("1600")] = "4000"  # five epochs, a checkpoint after each
    first, second = tmp_path / "arena-metra-seed0", tmp_path / "arena-metra-seed1"
    proc = subprocess.Popen(
        [sys.executable, "-m", "gisd.cli", *args],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 150
        while not ((first / "done.json").exists() and list(second.glob("ckpt_*.pt"))):
            assert proc.poll() is None and time.monotonic() < deadline, "the sweep ended before it could be killed"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its worker: one process group of its own
        proc.wait()
    assert not (second / "done.json").exists()
    finished = snapshot(first)

    assert main(args) == 0
    assert "2 runs, 1 finished before, 1 to train (1 resuming)" in capsys.readouterr().out
    assert snapshot(first) == finished
    for run in (first, second):
        assert_finished(run, 4000)
    assert len(worker_pids(second)) == 2 and "resuming at epoch" in (second / "train.log").read_text()
    assert {int(r["n"]) for r in coverage_rows(tmp_path)} == {2}


# ------------------------------------------------------------------ Ray
@pytest.fixture
def ray_head():
    """A real one-node Ray cluster on this machine, started for these tests and stopped by its own pid."""
    pytest.importorskip("ray", reason="Ray is an optional extra: pip install 'gisd[ray]'")
    temp = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # short: Ray's socket paths must fit 107 bytes
    token = temp / "auth_token"
    token.write_text(secrets.token_hex(32))
    env = {**os.environ, "RAY_AUTH_TOKEN_PATH": str(token)}
    port, client_port, agent_port = free_ports(3)
    log = open(temp / "head.log", "w")
    head = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ray.scripts.scripts",
            "start",
            "--head",
            "--block",
            f"--port={port}",
            "--node-ip-address=127.0.0.1",
            "--num-cpus=2",
            "--include-dashboard=false",
            "--disable-usage-stats",
            f"--temp-dir={temp}",
            f"--ray-client-server-port={client_port}",
            f"--dashboard-agent-listen-port={agent_port}",
            "--object-store-memory=100000000",
        ],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while "Ray runtime started" not in (temp / "head.log").read_text():
            assert head.poll() is None, f"ray start failed:\n{(temp / 'head.log').read_text()[-2000:]}"
            assert time.monotonic() < deadline, "ray start took over 120 s"
            time.sleep(0.2)
        yield f"127.0.0.1:{port}", env
    finally:
        head.terminate()  # --block: the head shuts its own processes down on SIGTERM
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
            head.wait()
        log.close()
        shutil.rmtree(temp, ignore_errors=True)


@pytest.mark.slow
def test_two_seeds_train_as_ray_tasks_on_a_real_cluster(tmp_path, ray_head):
    address, env = ray_head
    done = subprocess.run(
        [sys.executable, "-m", "gisd.cli", *sweep_args(tmp_path, ("metra",), (0, 1), "--ray", address, *TINY)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "2 to train on the Ray cluster" in done.stdout
    runs = [tmp_path / "arena-metra-seed0", tmp_path / "arena-metra-seed1"]
    for run in runs:
        assert_finished(run, 1600)
    pids = [worker_pids(run) for run in runs]
    assert all(len(p) == 1 for p in pids) and pids[0] != pids[1]
    assert {int(r["n"]) for r in coverage_rows(tmp_path)} == {2}


def test_an_unreachable_or_foreign_ray_address_is_a_one_line_error_within_seconds(tmp_path, capsys):
    pytest.importorskip("ray", reason="Ray is an optional extra: pip install 'gisd[ray]'")
    t0 = time.monotonic()
    assert main(sweep_args(tmp_path, ("metra",), (0,), "--ray", f"127.0.0.1:{free_port()}", *TINY)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot reach the Ray cluster at 127.0.0.1:" in err, err

    server = socket.create_server(("127.0.0.1", 0))  # something that listens but speaks HTTP/1, not gRPC

    def answer():
        conn, _ = server.accept()
        with conn:
            conn.recv(64)
            conn.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")

    threading.Thread(target=answer, daemon=True).start()
    try:
        assert main(sweep_args(tmp_path, ("metra",), (0,), "--ray", f"127.0.0.1:{server.getsockname()[1]}", *TINY)) == 2
    finally:
        server.close()
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "answers, but not as a Ray cluster" in err, err
    assert time.monotonic() - t0 < 20
    assert not list(tmp_path.iterdir())  # nothing planned, nothing written


def test_without_ray_installed_the_error_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    assert main(sweep_args(tmp_path, ("metra",), (0,), "--ray", "127.0.0.1:6379", *TINY)) == 2
    assert "pip install 'gisd[ray]'" in capsys.readouterr().err


def test_two_sweeps_never_pin_runs_to_the_same_cores(tmp_path):
    from gisd.sweep.local import claim_cores

    first, first_files = claim_cores(1, [0, 1], tmp_path)
    second, second_files = claim_cores(1, [0, 1], tmp_path)
    assert first == [0] and second == [1]
    assert claim_cores(1, [0, 1], tmp_path) == ([], [])  # both taken: the third sweep does not pin
    assert claim_cores(2, [0, 1, 2], tmp_path)[0] == []  # not enough free cores: none claimed
    for f in first_files:
        f.close()  # the first sweep ends
    again, files = claim_cores(1, [0, 1], tmp_path)
    assert again == [0]
    for f in files + second_files:
        f.close()


def test_a_sigterm_to_the_sweep_stops_its_runs_at_a_checkpoint(tmp_path):
    """A scheduler's SIGTERM reaches the sweep process only: the sweep passes it on to the running run, which
    checkpoints and stops, and the sweep exits 130 with the run reported as stopped (no orphan, no traceback)."""
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "gisd.cli", "sweep", "--env", "arena", "--algos", "metra", "--seeds", "0"]
    cmd += ["--steps", "400000", "--out", str(out), "--workers", "1", "--threads", "1"]
    cmd += ["--set", "hidden=16,16", "learning_starts=0", "eval_every=1000", "eval_at_start=false"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    metrics = out / "arena-metra-seed0" / "metrics.csv"
    deadline = time.time() + 120
    while time.time() < deadline and (not metrics.exists() or len(metrics.read_text().splitlines()) < 3):
        time.sleep(0.2)
    assert metrics.exists(), "the run never started"
    proc.send_signal(signal.SIGTERM)
    output, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130, output
    assert "stopped" in output and "Traceback" not in output, output
    assert list((out / "arena-metra-seed0").glob("ckpt_*.pt")), "the stopped run left no checkpoint"
