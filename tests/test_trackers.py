"""`gisd train --track wandb`: the scalars TensorBoard gets and the skill plots reach W&B, read back from the
offline run's own files (WANDB_MODE=offline: no network); a resumed run continues the same W&B run and logs no
env step twice; bad input is one line and exit 2."""

from __future__ import annotations

import csv
import json
import struct
import sys

import pytest

from gisd.runs import trackers

wandb = pytest.importorskip("wandb")
from wandb.proto import wandb_internal_pb2  # noqa: E402

TINY = (
    "--preset arena-gisd --no-progress --device cpu --set hidden=16,16 learning_starts=800 grad_steps=2 eval_every=1 "
    "eval_skills=4 partial_free_hidden=8"
).split()


@pytest.fixture(autouse=True)
def offline(monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")


def wandb_records(path):
    """The records of a .wandb file: LevelDB's log format (32 KiB blocks of 7-byte-headed chunks) after W&B's
    7-byte file header, each record a protobuf `Record`."""
    data, pos, pending, out = path.read_bytes(), 7, b"", []
    while pos + 7 <= len(data):
        if 32768 - pos % 32768 < 7:  # a block's tail too short for a header is padding
            pos += 32768 - pos % 32768
            continue
        _, length, kind = struct.unpack("<IHB", data[pos : pos + 7])
        chunk, pos = data[pos + 7 : pos + 7 + length], pos + 7 + length
        pending = chunk if kind in (1, 2) else pending + chunk
        if kind in (1, 4):  # a whole record, or the last chunk of one
            record = wandb_internal_pb2.Record()
            record.ParseFromString(pending)
            out.append(record)
    return out


def logged(run_folder) -> tuple[set[str], list[dict]]:
    """(the W&B run ids, every history row) of the offline W&B runs in a run folder, oldest first."""
    wandb.teardown()  # W&B's service writes the files behind the runs' backs; at a command's exit, or here
    ids, rows = set(), []
    for path in sorted(run_folder.glob("wandb/offline-run-*/run-*.wandb")):
        for r in wandb_records(path):
            if r.WhichOneof("record_type") == "run":
                ids.add(r.run.run_id)
            elif r.WhichOneof("record_type") == "history":
                rows.append({"/".join(i.nested_key): json.loads(i.value_json) for i in r.history.item})
    return ids, rows


def metrics(run_folder) -> list[dict]:
    with open(run_folder / "metrics.csv") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow  # W&B's service starts and the run trains: 5-20 s on 2 loaded cores
def test_the_metrics_rows_scalars_and_skill_plots_reach_wandb(cli, tmp_path):
    out = tmp_path / "run"
    rc, _, err = cli(["train", *TINY, "--steps", "1600", "--out", str(out), "--track", "wandb", "--project", "p"])
    assert rc == 0, err
    ids, rows = logged(out)
    assert len(ids) == 1 and json.loads((out / trackers.STATE_FILE).read_text())["id"] in ids
    scalars = {r["_step"]: r for r in rows if "coverage" in r or "loss/phi" in r}
    expected = metrics(out)
    assert sorted(scalars) == [int(r["env_steps"]) for r in expected]
    for row in expected:
        got = scalars[int(row["env_steps"])]
        for key, value in row.items():
            if key in ("epoch", "env_steps") or value == "":
                assert key not in got
            else:
                assert got[key] == pytest.approx(float(value), rel=1e-6), key
    images = [r["_step"] for r in rows if r.get("skills/_type") == "image-file"]
    assert images == [int(r["env_steps"]) for r in expected]  # the skill plot is redrawn at every evaluation


@pytest.mark.slow  # W&B's service starts and the run trains: 5-20 s on 2 loaded cores
def test_a_resumed_run_continues_the_same_wandb_run_and_logs_each_step_once(cli, tmp_path):
    out = tmp_path / "run"
    base = ["train", *TINY, "--out", str(out), "--track", "wandb"]
    assert cli([*base, "--steps", "1600"])[0] == 0
    first = json.loads((out / trackers.STATE_FILE).read_text())
    assert cli([*base, "--steps", "2400", "--resume"])[0] == 0
    ids, rows = logged(out)
    assert ids == {first["id"]} and len(list(out.glob("wandb/offline-run-*"))) == 2
    steps = [r["_step"] for r in rows if "coverage" in r]
    assert steps == sorted(set(steps)) == [int(r["env_steps"]) for r in metrics(out)]


def test_a_redone_epoch_is_not_logged_again(tmp_path):
    """A resume redoes the epochs after its checkpoint: their env steps are already in the tracked run."""
    seen = []

    class Recording(trackers.Tracker):
        def log_scalars(self, step, scalars):
            seen.append(step)

    run = trackers.FolderTracking.__new__(trackers.FolderTracking)
    run.out, run.tracker, run.step, run.figures, run.state = tmp_path, Recording(), 800, {}, {}
    for step in (800, 1600, 1600, 2400):
        run.log_row(step, {"coverage": 1.0})
    assert seen == [1600, 2400]


def test_without_the_wandb_package_track_names_the_extra_and_exits_2(cli, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "wandb", None)  # import wandb raises ImportError
    rc, _, err = cli(["train", *TINY, "--steps", "800", "--out", str(tmp_path / "r"), "--track", "wandb"])
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "pip install 'gisd[wandb]'" in err and "wandb extra" in err
    assert not (tmp_path / "r").exists()  # refused before the run starts


def test_an_unknown_tracker_lists_the_backends_and_exits_2(cli):
    rc, _, err = cli(["train", "--track", "mlflow"])
    assert rc == 2 and "invalid choice: 'mlflow'" in err and "'wandb'" in err


def test_project_without_track_exits_2(cli, tmp_path):
    rc, _, err = cli(["train", "--project", "p", "--out", str(tmp_path / "r")])
    assert rc == 2 and err.strip() == "gisd train: error: --project: an option of --track"


@pytest.mark.slow  # W&B's service starts and the run trains: 5-20 s on 2 loaded cores
def test_each_seed_of_a_seed_batch_is_its_own_wandb_run_in_the_batchs_group(cli, tmp_path):
    out = tmp_path / "batch"
    assert cli(["train", *TINY, "--steps", "800", "--out", str(out), "--seeds", "0", "1", "--track", "wandb"])[0] == 0
    wandb.teardown()
    runs = [
        r.run
        for seed in (0, 1)
        for path in (out / f"seed{seed}").glob("wandb/offline-run-*/run-*.wandb")
        for r in wandb_records(path)
        if r.WhichOneof("record_type") == "run"
    ]
    assert len({r.run_id for r in runs}) == 2 and {r.run_group for r in runs} == {"batch"}
    for seed in (0, 1):
        assert [r["_step"] for r in logged(out / f"seed{seed}")[1]] == [
            int(r["env_steps"]) for r in metrics(out / f"seed{seed}")
        ]


@pytest.mark.slow  # W&B's service starts, a run trains and renders: 5-20 s on 2 loaded cores
def test_the_render_video_goes_to_the_runs_wandb_run_at_its_last_step(cli, tmp_path):
    out = tmp_path / "run"
    assert cli(["train", *TINY, "--steps", "800", "--out", str(out), "--track", "wandb"])[0] == 0
    rc, _, err = cli(["eval", str(out), "--render", "--skills", "2", "--size", "32", "--track", "wandb"])
    assert rc == 0, err
    ids, rows = logged(out)
    assert len(ids) == 1  # the run's own W&B run, continued
    assert [r["_step"] for r in rows if r.get("skills_video/_type") == "video-file"] == [800]


def test_track_on_eval_belongs_to_render(cli, tmp_path):
    rc, _, err = cli(["eval", str(tmp_path), "--track", "wandb"])
    assert rc == 2 and err.strip() == "gisd eval: error: --track is an option of --render"


def test_a_wandb_that_refuses_to_start_is_one_line_and_exit_2(cli, tmp_path, monkeypatch):
    def refuse(**kwargs):
        raise wandb.errors.UsageError("No API key configured. Use `wandb login` to log in.")

    monkeypatch.setattr(wandb, "init", refuse)
    rc, _, err = cli(["train", *TINY, "--steps", "800", "--out", str(tmp_path / "r"), "--track", "wandb"])
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "--track wandb: No API key configured" in err and "WANDB_MODE=offline" in err
