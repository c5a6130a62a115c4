"""Every run folder says what made it: provenance.json holds the commit, whether the checkout was clean,
the library versions and the threads when the folder is created, and every resume appends the same with
the env step it continued from. Outside a git checkout, or without git, the commit is "unknown" and the
run goes on. The reproduction check flags a one-digit change anywhere in a metrics row and nothing in
the timing columns."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from gisd.agents.methods import build_agent
from gisd.downstream import DownstreamConfig
from gisd.downstream.hierarchical import Downstream, SkillRun
from gisd.runs import provenance
from gisd.training.config import preset
from gisd.training.trainer import Trainer

ROOT = Path(__file__).resolve().parents[1]
FIELDS = {
    "git_commit",
    "git_dirty",
    "python",
    "torch",
    "mujoco",
    "numpy",
    "gymnasium",
    "platform",
    "cpu",
    "cpu_capability",
    "recorded_at",
    "torch_threads",
    "config_threads",
}


def load_reproduce():
    spec = importlib.util.spec_from_file_location("reproduce", ROOT / "scripts" / "reproduce.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["reproduce"] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


reproduce = load_reproduce()


@pytest.fixture(autouse=True)
def keep_torch_threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


def read(folder: Path) -> dict:
    return json.loads((folder / "provenance.json").read_text())


# ------------------------------------------------------------------ what is recorded
def test_describe_names_the_source_the_libraries_and_the_threads():
    d = provenance.describe()
    assert FIELDS - {"config_threads"} <= set(d)
    assert d["torch"] == torch.__version__ and d["python"] == ".".join(map(str, sys.version_info[:3]))
    assert d["torch_threads"] == torch.get_num_threads()
    assert all(d[k] not in ("", None) for k in ("mujoco", "numpy", "gymnasium"))
    assert d["cpu_capability"] == str(torch.backends.cpu.get_cpu_capability())
    assert d["cpu"] not in ("", None)


def test_the_cpu_model_is_read_from_cpuinfo_and_is_unknown_without_one(tmp_path, monkeypatch):
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nvendor_id\t: X\nmodel name\t: Some CPU 9000\nflags\t: fpu\n")
    real_path = provenance.Path
    monkeypatch.setattr(provenance, "Path", lambda p: cpuinfo if p == "/proc/cpuinfo" else real_path(p))
    assert provenance.cpu_model() == "Some CPU 9000"
    cpuinfo.write_text("processor\t: 0\n")
    monkeypatch.setattr(provenance.platform, "processor", lambda: "")
    assert provenance.cpu_model() == "unknown"


def test_the_commit_is_the_checkout_s_when_the_package_sits_in_one():
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(provenance.__file__).parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pytest.skip("the installed package is not in a git checkout")
    commit, dirty = provenance.git_state()
    assert commit == head and isinstance(dirty, bool)


def test_outside_a_checkout_or_without_git_the_commit_is_unknown_and_nothing_fails(tmp_path, monkeypatch):
    monkeypatch.setattr(provenance, "_source_folder", lambda: tmp_path)
    assert provenance.git_state() == ("unknown", "unknown")

    def no_git(*args, **kwargs):
        raise FileNotFoundError("git")

    monkeypatch.setattr(provenance.subprocess, "run", no_git)
    assert provenance.describe()["git_commit"] == "unknown"

    def slow_git(*args, **kwargs):
        raise subprocess.TimeoutExpired(args[0], kwargs.get("timeout"))

    monkeypatch.setattr(provenance.subprocess, "run", slow_git)
    assert provenance.git_state() == ("unknown", "unknown")


def test_a_resume_of_a_run_made_before_provenance_was_recorded_says_its_start_is_unknown(tmp_path):
    data = provenance.record(tmp_path, resumed_at=1600, threads=2)
    assert data == read(tmp_path)
    assert all(data[k] == "unknown" for k in FIELDS)
    assert len(data["resumes"]) == 1 and data["resumes"][0]["resumed_at"] == 1600
    assert data["resumes"][0]["config_threads"] == 2


# ------------------------------------------------------------------ the run folders
def arena_config(**changes):
    base = dict(device="cpu", threads=1, hidden=(16, 16), buffer_size=1600, progress=False)
    return preset("arena-gisd").override(**{**base, **changes})


def test_a_skill_run_folder_records_its_provenance_at_creation_and_at_every_resume(tmp_path):
    out = tmp_path / "run"
    with Trainer(arena_config(), out):
        pass
    created = read(out)
    assert FIELDS <= set(created) and created["resumes"] == []
    assert created["config_threads"] == 1 and created["torch_threads"] == 1

    with Trainer(arena_config(), out, resume=True) as trainer:  # no checkpoint yet: it continues from step 0
        (r,) = trainer.records
        r.epoch, r.env_steps = 1, 800
        trainer.save_checkpoint(r)
    with Trainer(arena_config(threads=0), out, resume=True):  # threads may change on resume
        pass
    data = read(out)
    assert {k: data[k] for k in created if k != "resumes"} == {k: created[k] for k in created if k != "resumes"}
    assert [r["resumed_at"] for r in data["resumes"]] == [0, 800]
    assert all(FIELDS <= set(r) for r in data["resumes"])
    assert [r["config_threads"] for r in data["resumes"]] == [1, 0]


def frozen_ant_skills(folder: Path) -> SkillRun:
    """An untrained METRA skill policy on the Ant: the downstream folder needs skills, not good ones."""
    cfg = preset("ant-metra").override(hidden=(16, 16), normalize_obs="none", device="cpu")
    agent = build_agent(cfg, (29,), 8, None, torch.device("cpu"))
    return SkillRun(folder, cfg, agent, None, None, epoch=0, env_steps=0)


def test_a_downstream_folder_records_its_provenance_at_creation_and_at_every_resume(tmp_path):
    skills = frozen_ant_skills(tmp_path / "skills")
    cfg = DownstreamConfig(
        run=str(skills.path), steps=800, num_envs=2, hidden=(16, 16), device="cpu", progress=False, torch_threads=1
    )
    out = tmp_path / "ds"
    with Downstream(cfg, out, skills=skills):
        pass
    created = read(out)
    assert FIELDS <= set(created) and created["resumes"] == [] and created["config_threads"] == 1

    with Downstream(cfg, out, skills=skills, resume=True) as ds:
        ds.record.epoch, ds.record.env_steps = 1, 400
        ds.save_checkpoint(ds.record)
    with Downstream(cfg, out, skills=skills, resume=True):  # it rewrites config.json, keeps the record of its start
        pass
    data = read(out)
    assert data["recorded_at"] == created["recorded_at"]
    assert [r["resumed_at"] for r in data["resumes"]] == [0, 400]


# ------------------------------------------------------------------ the reproduction check
METRICS = """epoch,env_steps,coverage,sps,wall_time,loss/phi
0,0,329,,,
1,800,322,1851.3,0.43,
2,1600,83,467.4,2.14,-0.089529849588871
"""


def test_identical_metrics_agree_whatever_the_timing_columns_say():
    retimed = METRICS.replace("1851.3,0.43", "912.0,0.88").replace("467.4,2.14", "12.5,40.1")
    assert reproduce.first_difference(METRICS, METRICS) is None
    assert reproduce.first_difference(METRICS, retimed) is None


def test_a_one_digit_change_in_a_metrics_row_is_flagged_with_its_row_and_column():
    changed = METRICS.replace("-0.089529849588871", "-0.089529849588872")
    d = reproduce.first_difference(METRICS, changed)
    assert (d.line, d.column, d.epoch) == (4, "loss/phi", "2")
    assert (d.expected, d.actual) == ("-0.089529849588871", "-0.089529849588872")
    assert "row 3 (epoch 2)" in str(d) and "loss/phi" in str(d)
    d = reproduce.first_difference(METRICS, METRICS.replace("1,800,322", "1,800,323"))
    assert (d.line, d.column) == (3, "coverage")


def test_a_missing_row_or_another_header_is_a_difference():
    d = reproduce.first_difference(METRICS, METRICS.rsplit("2,1600", 1)[0])
    assert d.line == 4 and d.actual is None
    d = reproduce.first_difference(METRICS, METRICS.replace("wall_time", "wall"))
    assert (d.line, d.column) == (1, "wall_time")


def test_the_check_exits_1_on_a_difference_and_0_with_bit_identical(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(reproduce.tempfile, "tempdir", str(tmp_path))  # the differing rerun is kept: here
    reference = tmp_path / "reference"
    reference.mkdir()
    (reference / "metrics.csv").write_text(METRICS)

    def rerun_writing(text):
        def rerun(out):
            out.mkdir(parents=True)
            (out / "metrics.csv").write_text(text)

        return rerun

    assert reproduce.check(reference, rerun_writing(METRICS.replace("467.4", "470.0"))) == 0
    assert "bit-identical" in capsys.readouterr().out
    assert reproduce.check(reference, rerun_writing(METRICS.replace("83", "84"))) == 1
    out = capsys.readouterr().out
    assert "not bit-identical" in out and "epoch 2" in out and "coverage" in out


def test_the_committed_result_is_the_one_for_this_cpu_s_capability_when_there_is_one(tmp_path):
    (tmp_path / "metrics.csv").write_text(METRICS)
    assert reproduce.reference_for("AVX2", tmp_path) == tmp_path
    (tmp_path / "AVX2").mkdir()
    assert reproduce.reference_for("AVX2", tmp_path) == tmp_path  # a folder without a result does not count
    (tmp_path / "AVX2" / "metrics.csv").write_text(METRICS)
    assert reproduce.reference_for("AVX2", tmp_path) == tmp_path / "AVX2"
    assert reproduce.reference_for("AVX512", tmp_path) == tmp_path


def test_the_provenance_lines_name_a_field_only_one_side_records():
    old = {"torch": "2.13.0", "recorded_at": "then"}
    new = {"torch": "2.13.0", "cpu_capability": "AVX2", "recorded_at": "now"}
    assert reproduce.provenance_changes(old, new) == ["cpu_capability: None committed, 'AVX2' here"]
    assert reproduce.provenance_changes(new, new) == []
