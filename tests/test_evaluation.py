"""Evaluation as the papers state it: coverage counts visited 1×1 cells (METRA) and the visited fraction of
a region (GISD); an exactly equivariant policy's skills are consistent along group orbits to rounding, a
broken one's are not; `gisd eval` and `gisd report` write their files and refuse bad run folders."""

import csv
import json
import shutil

import numpy as np
import pytest
import torch

from gisd.cli import main
from gisd.envs.vector import make_vector
from gisd.evaluation.evaluate import coverage_metrics, load_run
from gisd.evaluation.orbit import UndefinedOrbitError, orbit_consistency
from gisd.evaluation.report import aggregate_curves, find_runs, write_report
from gisd.nn.linear import EquivariantLinear
from gisd.training.config import preset
from gisd.training.trainer import METRIC_FIELDS, Trainer, build_agent

torch.set_num_threads(1)

TINY = dict(steps=1600, hidden=(16, 16), learning_starts=800, grad_steps=2, eval_every=1, eval_skills=4,
            partial_free_hidden=(8,), progress=False, device="cpu")


def tiny_config(algo="gisd", **over):
    return preset(f"arena-{algo}").override(**{**TINY, **over})


def arena_agent(algo="gisd", seed=0, **over):
    cfg = tiny_config(algo, **over)
    env = make_vector("arena", 1)
    torch.manual_seed(seed)
    return build_agent(cfg, (2,), 2, env.symmetry, torch.device("cpu")), cfg


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two briefly trained arena runs (GISD with an equivariant policy, METRA) under one folder."""
    root = tmp_path_factory.mktemp("runs")
    for algo in ("gisd", "metra"):
        Trainer(tiny_config(algo), root / algo).train()
    return root


def one_line_error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


# ------------------------------------------------------------------ coverage
def test_coverage_counts_distinct_cells_and_the_region_fraction():
    xy = np.array([
        [[0.2, 0.3], [0.9, 0.9], [1.0, 0.0], [-0.5, 2.5]],  # cells (0, 0) twice, (1, 0), (-1, 2)
        [[-0.01, -0.01], [-30.5, 29.9], [29.99, -30.0], [35.0, 0.0]],  # (-1, -1), (-31, 29), (29, -30), (35, 0)
    ])
    m = coverage_metrics(xy, region=(-30.0, 30.0, -30.0, 30.0))
    assert m["coverage"] == 7
    assert m["coverage_frac"] == pytest.approx(5 / 3600)  # (-31, 29) and (35, 0) lie outside [-30, 30]²
    assert coverage_metrics(xy)["coverage_frac"] is None


def test_a_straight_skill_covers_one_cell_per_unit_and_a_full_sweep_the_whole_region():
    line = np.stack([0.5 + np.arange(11.0), np.full(11, 0.5)], axis=-1)[None]
    assert coverage_metrics(line)["coverage"] == 11
    centres = np.stack(np.meshgrid(np.arange(-2, 2) + 0.5, np.arange(-2, 2) + 0.5), axis=-1).reshape(1, -1, 2)
    assert coverage_metrics(centres, region=(-2.0, 2.0, -2.0, 2.0)) == {"coverage": 16, "coverage_frac": 1.0}


# ------------------------------------------------------------------ orbit consistency
def test_equivariant_policy_is_orbit_consistent_to_rounding_with_random_weights():
    agent, cfg = arena_agent("gisd")
    o = orbit_consistency(agent, cfg, skills=4, seed=3)
    assert o["horizon"] == 100 and len(o["state_error_mean"]) == 101 and o["xy_error_mean"][0] is None
    assert max(o["state_error_max"]) <= 1e-9 and max(o["xy_error_max"][1:]) <= 1e-9
    assert o["chaos_horizon"] == 100  # the arena does not amplify a 1e-10 perturbation


def test_equivariant_policy_stays_orbit_consistent_after_training(runs):
    cfg, agent, epoch = load_run(runs / "gisd")
    assert epoch == 2
    o = orbit_consistency(agent, cfg, skills=4)
    assert o["orbit_error_max"] <= 1e-9 and max(o["xy_error_max"][1:]) <= 1e-9


def test_metra_skills_are_not_orbit_consistent(runs):
    cfg, agent, _ = load_run(runs / "metra")
    o = orbit_consistency(agent, cfg, skills=4, horizon=30)
    assert o["horizon"] == 30 and o["skill_representation"].startswith("fourier")
    assert o["orbit_error"] > 1e-2 and o["orbit_error_xy"] > 1e-2


def test_weights_perturbed_off_the_commutant_break_orbit_consistency():
    agent, cfg = arena_agent("gisd")
    first = next(m for m in agent.actor.modules() if isinstance(m, EquivariantLinear))
    off = torch.randn(first.out_features, first.in_features, generator=torch.Generator().manual_seed(0))
    first.register_forward_hook(lambda mod, inp, out: out + 0.3 * inp[0] @ off.to(inp[0].dtype).T)
    o = orbit_consistency(agent, cfg, skills=4, horizon=20)
    assert o["orbit_error"] > 1e-3


def test_orbit_is_undefined_without_a_skill_representation_of_metras_dimension():
    agent, cfg = arena_agent("metra", skill_dim=3)
    with pytest.raises(UndefinedOrbitError, match="dimension 3"):
        orbit_consistency(agent, cfg, skills=2)


def test_orbit_horizon_must_fit_the_episode():
    agent, cfg = arena_agent("gisd")
    with pytest.raises(Exception, match="horizon"):
        orbit_consistency(agent, cfg, skills=2, horizon=101)


# ------------------------------------------------------------------ gisd eval
def test_eval_writes_its_files_and_reproduces_the_trainers_coverage(runs, tmp_path, capsys):
    out = tmp_path / "eval"
    assert main(["eval", str(runs / "gisd"), "--skills", "4", "--orbit", "--horizon", "40", "--video", "--json",
                 "--out", str(out)]) == 0
    printed = json.loads(capsys.readouterr().out)
    for name in ("skills.png", "phi.png", "video.gif", "orbit.png", "orbit.json", "eval.json"):
        assert (out / name).stat().st_size > 0, name
    result = json.loads((out / "eval.json").read_text())
    assert result["coverage"] == printed["coverage"]
    with open(runs / "gisd" / "metrics.csv") as f:
        last = list(csv.DictReader(f))[-1]
    # the same skills and start states as the trainer's last evaluation (4 = eval_skills)
    assert result["coverage"] == int(last["coverage"])
    assert result["coverage_frac"] == pytest.approx(float(last["coverage_frac"]))
    assert result["orbit"]["horizon"] == 40 and result["orbit"]["orbit_error"] <= 1e-9


def test_eval_prints_a_summary_into_the_run_folder(runs, capsys):
    assert main(["eval", str(runs / "metra"), "--skills", "3", "--orbit", "--horizon", "10"]) == 0
    text = capsys.readouterr().out
    assert "coverage:" in text and "orbit (C4" in text
    assert (runs / "metra" / "eval" / "orbit.json").is_file()


@pytest.mark.parametrize("damage", ["missing", "not a folder", "no config", "no checkpoint", "corrupted checkpoint",
                                    "config of another env", "other env flag"])
def test_eval_refuses_a_bad_run_folder_in_one_line(runs, tmp_path, capsys, damage):
    run = tmp_path / "run"
    argv = ["eval", str(run), "--skills", "2"]
    if damage == "not a folder":
        run.write_text("x")
    elif damage != "missing":
        shutil.copytree(runs / "gisd", run, ignore=shutil.ignore_patterns("eval", "tb"))
    if damage == "no config":
        (run / "config.json").unlink()
    if damage == "no checkpoint":
        for p in run.glob("ckpt_*.pt"):
            p.unlink()
    if damage == "corrupted checkpoint":
        for p in run.glob("ckpt_*.pt"):
            p.write_bytes(b"not a checkpoint")
    if damage == "config of another env":
        cfg = json.loads((run / "config.json").read_text())
        (run / "config.json").write_text(json.dumps({**cfg, "env": "ant"}))
    if damage == "other env flag":
        argv += ["--env", "ant"]
    err = one_line_error(capsys, argv)
    expected = {"missing": "does not exist", "not a folder": "not a folder", "no config": "no config.json",
                "no checkpoint": "no checkpoint", "corrupted checkpoint": "no readable checkpoint",
                "config of another env": "mismatch", "other env flag": "mismatch"}[damage]
    assert expected in err


# ------------------------------------------------------------------ gisd report
def fake_run(folder, algo, seed, coverage, steps=(1600, 3200, 4800), policy="equivariant"):
    """A run folder with config.json and a metrics.csv of the given coverage values (no training)."""
    folder.mkdir(parents=True)
    tiny_config(algo, seed=seed, policy=policy).save(folder / "config.json")
    with open(folder / "metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=METRIC_FIELDS)
        w.writeheader()
        for epoch, (x, c) in enumerate(zip(steps, coverage), 1):
            w.writerow({"epoch": epoch, "env_steps": x, "coverage": c, "coverage_frac": c / 1600})
    return folder


def test_aggregate_curves_give_mean_and_standard_error_over_seeds(tmp_path):
    a = fake_run(tmp_path / "g0", "gisd", 0, [10, 20, 30])
    b = fake_run(tmp_path / "g1", "gisd", 1, [20, 40, 40])
    m = fake_run(tmp_path / "m0", "metra", 0, [5, 6, 7])
    short = fake_run(tmp_path / "p0", "gisd", 0, [1, 3], steps=(1600, 4800), policy="plain")
    curves = aggregate_curves([a, b, m, short])
    assert set(curves) == {"arena gisd-equivariant", "arena metra", "arena gisd-plain"}
    x, mean, se = curves["arena gisd-equivariant"]
    np.testing.assert_array_equal(x, [1600, 3200, 4800])
    np.testing.assert_allclose(mean, [15, 30, 35])
    np.testing.assert_allclose(se, [5, 10, 5])  # two seeds: std/√2 = |a − b|/2
    np.testing.assert_allclose(curves["arena metra"][2], 0.0)
    np.testing.assert_allclose(curves["arena gisd-plain"][1], [1, 3])
    assert aggregate_curves([a, b], column="coverage_frac")["arena gisd-equivariant"][1][0] == pytest.approx(15 / 1600)


def test_report_tables_steps_to_levels_and_downstream_returns(tmp_path, capsys):
    fake_run(tmp_path / "g0", "gisd", 0, [10, 20, 30])
    fake_run(tmp_path / "g1", "gisd", 1, [20, 40, 40])
    fake_run(tmp_path / "sweep" / "m0", "metra", 0, [5, 6, 7])
    down = tmp_path / "g0" / "downstream-multigoal"
    down.mkdir()
    (down / "metrics.csv").write_text("env_steps,return\n1000,0.5\n2000,1.5\n")
    elsewhere = tmp_path / "high" / "downstream-multigoal"  # outside the run folder, naming it in its config
    elsewhere.mkdir(parents=True)
    (elsewhere / "config.json").write_text(json.dumps({"run": str(tmp_path / "sweep" / "m0"), "task": "ant-multigoal"}))
    (elsewhere / "metrics.csv").write_text("epoch,env_steps,return\n1,1000,4.0\n")
    assert main(["report", str(tmp_path), "--levels", "20,35"]) == 0
    md = (tmp_path / "report.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| arena gisd-equivariant"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "2" and cells[3] == "35 ± 5"
    assert cells[5] == "2,400 ± 800"  # 20 cells: seed 0 at 3,200, seed 1 at 1,600
    assert cells[6] == "3,200 (1/2 seeds)"  # 35 cells: only seed 1, at 3,200
    assert cells[7] == "1.5 (1/2 seeds)"  # downstream return of g0
    assert "downstream return (downstream-multigoal)" in md
    assert next(line for line in md.splitlines() if line.startswith("| arena metra")).split("|")[8].strip() == "4"
    assert (tmp_path / "report" / "coverage_arena.png").is_file()
    with open(tmp_path / "report" / "coverage_arena.csv") as f:
        assert len(list(csv.DictReader(f))) == 6
    assert find_runs(tmp_path) == sorted([tmp_path / "g0", tmp_path / "g1", tmp_path / "sweep" / "m0"])


def test_report_on_two_trained_runs(runs, capsys):
    path = write_report(runs)
    md = path.read_text()
    assert "| method |" in md and "| arena metra |" in md and "| arena gisd-equivariant |" in md
    assert (runs / "report" / "coverage_arena.png").is_file() and (runs / "report" / "coverage_frac_arena.csv").is_file()


@pytest.mark.parametrize("damage", ["missing", "empty"])
def test_report_refuses_a_folder_without_runs_in_one_line(tmp_path, capsys, damage):
    folder = tmp_path / "runs"
    if damage == "empty":
        folder.mkdir()
    err = one_line_error(capsys, ["report", str(folder)])
    assert ("does not exist" if damage == "missing" else "no run folders") in err
