"""Evaluation as the papers state it: coverage counts visited 1×1 cells (METRA) and the visited fraction of
a region (GISD); an exactly equivariant policy's skills are consistent along group orbits to rounding, a
broken one's are not; `gisd eval` and `gisd report` write their files and refuse bad run folders."""

import csv
import json
import shutil
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import torch

from gisd.agents.methods import build_agent
from gisd.cli import main
from gisd.envs.vector import make_vector
from gisd.evaluation.evaluate import coverage_metrics, load_run, orbit_summary
from gisd.evaluation.orbit import UndefinedOrbitError, orbit_consistency
from gisd.evaluation.report import Level, aggregate_curves, find_runs, write_report
from gisd.nn.linear import EquivariantLinear
from gisd.training.config import preset
from gisd.training.trainer import METRIC_FIELDS, Trainer

torch.set_num_threads(1)

TINY = dict(
    steps=1600,
    hidden=(16, 16),
    learning_starts=800,
    grad_steps=2,
    eval_every=1,
    eval_skills=4,
    partial_free_hidden=(8,),
    progress=False,
    device="cpu",
)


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
        with Trainer(tiny_config(algo), root / algo) as run:
            run.run()
    return root


def one_line_error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


# ------------------------------------------------------------------ coverage
def test_coverage_counts_distinct_cells_and_the_region_fraction():
    xy = np.array(
        [
            [[0.2, 0.3], [0.9, 0.9], [1.0, 0.0], [-0.5, 2.5]],  # cells (0, 0) twice, (1, 0), (-1, 2)
            [[-0.01, -0.01], [-30.5, 29.9], [29.99, -30.0], [35.0, 0.0]],  # (-1, -1), (-31, 29), (29, -30), (35, 0)
        ]
    )
    m = coverage_metrics(xy, region=(-30.0, 30.0, -30.0, 30.0))
    assert m["coverage"] == 7
    assert m["coverage_frac"] == pytest.approx(5 / 3600)  # (-31, 29) and (35, 0) lie outside [-30, 30]²
    assert coverage_metrics(xy)["coverage_frac"] is None


def test_a_straight_skill_covers_one_cell_per_unit_and_a_full_sweep_the_whole_region():
    line = np.stack([0.5 + np.arange(11.0), np.full(11, 0.5)], axis=-1)[None]
    assert coverage_metrics(line)["coverage"] == 11
    centres = np.stack(np.meshgrid(np.arange(-2, 2) + 0.5, np.arange(-2, 2) + 0.5), axis=-1).reshape(1, -1, 2)
    assert coverage_metrics(centres, region=(-2.0, 2.0, -2.0, 2.0)) == {
        "coverage": 16,
        "coverage_frac": 1.0,
        "dead_ends": None,
    }
    one_end = np.array([[-2.0, -1.0, -2.0, -1.0], [5.0, 6.0, 5.0, 6.0]])  # a box the centres reach, one they do not
    assert coverage_metrics(centres, dead_ends=one_end)["dead_ends"] == 1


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
    assert (
        main(
            [
                "eval",
                str(runs / "gisd"),
                "--skills",
                "4",
                "--orbit",
                "--horizon",
                "40",
                "--video",
                "--json",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    printed = json.loads(capsys.readouterr().out)
    for name in ("skills.png", "phi.png", "video.gif", "orbit.png", "orbit.json", "eval.json"):
        assert (out / name).stat().st_size > 0, name
    result = json.loads((out / "eval.json").read_text())
    assert result["coverage"] == printed["coverage"]
    assert result["orbit"]["horizon"] == 40 and result["orbit"]["orbit_error"] <= 1e-9
    # beside the orbit error, the asymmetry of the evaluation skill set (4 trajectories) under each quarter turn
    orbit = json.loads((out / "orbit.json").read_text())
    assert set(orbit["set_asymmetry_by_element"]) == {"r", "r^2", "r^3"} and orbit["set_skills"] == 4
    assert 0 <= result["orbit"]["set_asymmetry_cells"] <= 1 and result["orbit"]["set_asymmetry_trajectories"] >= 0
    assert printed["orbit"]["set_asymmetry_cells"] == orbit["set_asymmetry_cells"]
    with open(runs / "gisd" / "metrics.csv") as f:
        last = list(csv.DictReader(f))[-1]
    # the same skills and start states as the trainer's last evaluation (4 = eval_skills)
    assert result["coverage"] == int(last["coverage"])
    assert result["coverage_frac"] == pytest.approx(float(last["coverage_frac"]))


def test_eval_prints_a_summary_into_the_run_folder(runs, capsys):
    assert main(["eval", str(runs / "metra"), "--skills", "3", "--orbit", "--horizon", "10"]) == 0
    text = capsys.readouterr().out
    assert "coverage:" in text and "orbit (C4" in text and "skill set (3 skills)" in text
    assert (runs / "metra" / "eval" / "orbit.json").is_file()


def test_the_skill_set_asymmetry_is_reported_where_the_z_indexed_orbit_error_is_undefined():
    o = {
        "defined": False,
        "reason": "METRA's skills have dimension 3",
        "set_asymmetry_cells": 0.4,
        "set_asymmetry_trajectories": 0.3,
        "set_skills": 48,
        "set_asymmetry_by_element": {},
    }
    assert orbit_summary(o) == {
        "defined": False,
        "reason": o["reason"],
        "set_asymmetry_cells": 0.4,
        "set_asymmetry_trajectories": 0.3,
        "set_skills": 48,
    }


@pytest.mark.parametrize(
    "damage",
    [
        "missing",
        "not a folder",
        "no config",
        "no checkpoint",
        "corrupted checkpoint",
        "config of another env",
        "other env flag",
    ],
)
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
    expected = {
        "missing": "does not exist",
        "not a folder": "not a folder",
        "no config": "no config.json",
        "no checkpoint": "no checkpoint",
        "corrupted checkpoint": "no readable checkpoint",
        "config of another env": "mismatch",
        "other env flag": "mismatch",
    }[damage]
    assert expected in err


# ------------------------------------------------------------------ gisd report
def fake_run(folder, algo, seed, coverage, steps=(1600, 3200, 4800), policy="equivariant", budget=None, **over):
    """A run folder with config.json (`steps` = budget, default TINY's) and a metrics.csv of the given coverage
    values at the given env steps (no training); a first step of 0 is the evaluation before training (epoch 0)."""
    folder.mkdir(parents=True)
    budget = {} if budget is None else {"steps": budget}
    tiny_config(algo, seed=seed, policy=policy, **budget, **over).save(folder / "config.json")
    with open(folder / "metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=METRIC_FIELDS)
        w.writeheader()
        for epoch, (x, c) in enumerate(zip(steps, coverage), 0 if steps[0] == 0 else 1):
            w.writerow({"epoch": epoch, "env_steps": x, "coverage": c, "coverage_frac": c / 1600})
    return folder


@pytest.fixture
def references(monkeypatch):
    """gisd.evaluation.baselines replaced by one whose reference_coverage records its calls."""
    calls = []

    def reference_coverage(env, skills=48, draws=10, seed=0):
        calls.append((env, skills, draws, seed))
        return {
            "random": {"mean": 12.0, "std": 1.5, "frac_mean": 12 / 1600},
            "straight-line": {"mean": np.float64(20.0), "std": 0.0, "frac_mean": 20 / 1600},
        }

    monkeypatch.setitem(
        sys.modules, "gisd.evaluation.baselines", types.SimpleNamespace(reference_coverage=reference_coverage)
    )
    return calls


def table(md: str, first: str) -> dict[str, list[str]]:
    """The Markdown table whose header starts with `first`: {first cell of a row: its cells}."""
    lines = md.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f"| {first} |"))
    rows = {}
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0]] = cells
    return rows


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
    assert main(["report", str(tmp_path), "--levels", "20,35", "--no-references"]) == 0
    md = (tmp_path / "report.md").read_text()
    cov = table(md, "method")["arena gisd-equivariant"]
    assert cov[1] == "2" and cov[3] == "s0: 30, s1: 40" and cov[4].startswith("35 [30, 40]")
    # AUC over 1,600-4,800 steps: seed 0 (15 + 25) / 2 = 20, seed 1 (30 + 40) / 2 = 35
    assert cov[6] == "27.5 [20, 35]"
    assert table(md, "method")["arena metra"][4] == "7 (1 seed: no interval)"
    reach = table(md, "method | 20 cells")
    assert reach["arena gisd-equivariant"][1:] == [
        "2,400 (2/2 seeds)",  # seed 0 at 3,200, seed 1 at 1,600
        "3,200 (1/2 seeds)",
    ]  # 35 cells: only seed 1, at 3,200
    assert reach["arena metra"][1:] == ["not reached (0/1 seeds)"] * 2
    downstream = table(md, "method | downstream return (downstream-multigoal) [95 % CI]")
    assert downstream["arena gisd-equivariant"][1] == "1.5 (1 seed: no interval), 1/2 seeds"  # g0's
    assert downstream["arena metra"][1] == "4 (1 seed: no interval), 1/1 seeds"
    assert "needs ≥ 2 seeds each" in md  # one METRA seed: no test
    assert "References skipped (--no-references)" in md
    assert (tmp_path / "report" / "coverage_arena.png").is_file()
    with open(tmp_path / "report" / "coverage_arena.csv") as f:
        assert len(list(csv.DictReader(f))) == 6
    with open(tmp_path / "report" / "seeds_arena.csv") as f:
        assert [r["coverage"] for r in csv.DictReader(f)] == ["30.0", "40.0", "7.0"]
    assert find_runs(tmp_path) == sorted([tmp_path / "g0", tmp_path / "g1", tmp_path / "sweep" / "m0"])


def test_report_tests_gisd_against_metra_and_reads_the_skill_set_asymmetry(tmp_path):
    for seed, (g, m) in enumerate([(30, 10), (32, 11), (31, 9)]):
        fake_run(tmp_path / f"g{seed}", "gisd", seed, [g - 10, g])
        fake_run(tmp_path / f"m{seed}", "metra", seed, [m - 5, m])
        for run, cells in ((f"g{seed}", 0.0), (f"m{seed}", 0.2 + 0.01 * seed)):
            (tmp_path / run / "eval").mkdir()
            orbit = {
                "defined": True,
                "orbit_error": 0.0 if run[0] == "g" else 1.2,
                "summary_step": 100,
                "set_asymmetry_cells": cells,
                "set_asymmetry_trajectories": cells / 2,
            }
            (tmp_path / run / "eval" / "orbit.json").write_text(json.dumps(orbit))
    write_report(tmp_path, references=False)
    md = (tmp_path / "report.md").read_text()
    tests = [row for row in md.splitlines() if row.startswith("| arena gisd-equivariant vs arena metra |")]
    measures = {cells[1]: cells for cells in ([c.strip() for c in row.strip("|").split("|")] for row in tests)}
    assert set(measures) == {
        "final coverage (cells)",
        "AUC (cells)",
        "skill-set asymmetry, cells",
        "skill-set asymmetry, trajectories",
    }
    final = measures["final coverage (cells)"]
    assert final[2] == "21" and final[3] == "3 vs 3"
    # every GISD seed above every METRA seed: the exact test's floor, 2 / C(6, 3), and marked as such
    assert final[4:7] == ["0.1 (the floor)", "exact (20 splits)", "0.1"]
    assert final[7] == "0.4"  # Holm over the table's 4 tests, all at 0.1: 4 · 0.1 for the smallest
    assert "Holm-adjusted p (over the 4 tests)" in md
    symmetry = table(md, "method | orbit error, z-indexed (scaled state) [95 % CI]")
    assert symmetry["arena metra"][1].startswith("1.2 [1.2, 1.2], step 100, 3/3 seeds")
    assert symmetry["arena metra"][2].startswith("0.21 [") and symmetry["arena gisd-equivariant"][2] == "0 [0, 0]"


def transfer_json(folder, trained_on, *, everywhere=None, trained=None, images=None):
    """A downstream folder with metrics.csv and a transfer.json as `evaluate_transfer` writes it: on goals
    everywhere (policy, random skill, stand still) or, trained on quadrant `trained_on`, its orbit test."""
    folder.mkdir(parents=True)
    (folder / "metrics.csv").write_text("env_steps,return\n1000,1.0\n")
    ret = lambda r: {"return": r, "stderr": 0.5}  # noqa: E731
    policy, random_skill, stand_still = everywhere or (0.0, 0.0, 0.0)
    data = {
        "method": "gisd",
        "trained_on": trained_on,
        "episodes": 64,
        "quadrants": {"all": {**ret(policy), "random_skill": ret(random_skill), "stand_still": ret(stand_still)}},
    }
    if trained_on != "all":
        data["orbit_test"] = {"trained": 1, "images": [2, 3, 4], "return_trained": trained, "return_images": images}
    (folder / "transfer.json").write_text(json.dumps(data))


def test_report_gives_downstream_returns_and_transfer_over_seeds_and_tests_them(tmp_path):
    gisd = [((30, 10, 9), (20, 21)), ((32, 10, 9), (20, 19)), ((34, 10, 9), (20, 20))]
    metra = [((10, 5, 9), (20, 5)), ((12, 6, 9), (22, 6)), ((14, 7, 9), (24, 7))]
    for algo, numbers in (("gisd", gisd), ("metra", metra)):
        for seed, (everywhere, (trained, images)) in enumerate(numbers):
            run = fake_run(tmp_path / f"{algo}{seed}", algo, seed, [5, 10])
            transfer_json(run / "downstream-multigoal", "all", everywhere=everywhere)
            transfer_json(run / "downstream-multigoal-q1", "1", trained=trained, images=images)
    write_report(tmp_path, references=False)
    md = (tmp_path / "report.md").read_text()
    down = table(md, "method | goals everywhere: return [95 % CI]")
    assert [c.split(" [")[0] for c in down["arena gisd-equivariant"][1:]] == ["32", "10", "9", "20", "20", "0"]
    assert [c.split(" [")[0] for c in down["arena metra"][1:]] == ["12", "6", "9", "22", "6", "-16"]
    assert "trained on quadrant 1: return there" in md and down["arena metra"][6].endswith(", 3/3 seeds")
    rows = [row for row in md.splitlines() if row.startswith("| arena gisd-equivariant vs arena metra |")]
    measures = {c[1]: c for c in ([x.strip() for x in row.strip("|").split("|")] for row in rows)}
    assert measures["downstream return, goals everywhere"][2] == "20"  # 32 − 12
    assert measures["downstream return minus a random skill's"][2] == "16"  # (32 − 10) − (12 − 6)
    assert measures["transfer: images − trained quadrant return"][2] == "16"  # 0 − (−16)
    # every seed apart: the exact floor 2 / C(6, 3) = 0.1 for each; one comparison a measure: Holm within it is p
    gap = measures["transfer: images − trained quadrant return"]
    assert gap[4] == "0.1 (the floor)" and gap[8] == "0.1 (1 test)"
    with open(tmp_path / "report" / "seeds_arena.csv") as f:
        seeds = list(csv.DictReader(f))
    assert [r["transfer_gap"] for r in seeds] == ["1.0", "-1.0", "0.0", "-15.0", "-16.0", "-17.0"]
    assert [r["downstream_random_skill"] for r in seeds] == ["10.0"] * 3 + ["5.0", "6.0", "7.0"]


def test_holm_within_a_measure_corrects_over_that_measures_comparisons_only():
    from gisd.evaluation import statistics as st
    from gisd.evaluation.report_seeds import SeedNumbers
    from gisd.evaluation.report_tables import comparison_table

    def seeds(finals, aucs):
        return [SeedNumbers(Path(f"r{i}"), i, 100.0, f, None, a, None) for i, (f, a) in enumerate(zip(finals, aucs))]

    numbers = {
        "x gisd-equivariant": seeds([30, 31, 32], [1, 5, 9]),
        "x gisd-plain": seeds([20, 22, 21], [2, 6, 8]),
        "x metra": seeds([10, 11, 12], [3, 4, 7]),
    }
    algos = {"x gisd-equivariant": "gisd", "x gisd-plain": "gisd", "x metra": "metra"}
    rows = [[c.strip() for c in r.strip("|").split("|")] for r in comparison_table(numbers, algos) if r[:3] == "| x"]
    for measure, key in (("final coverage (cells)", "final"), ("AUC (cells)", "auc")):
        mine = [r for r in rows if r[1] == measure]
        assert len(mine) == 3
        ps = [
            st.permutation_test([getattr(n, key) for n in numbers[a]], [getattr(n, key) for n in numbers[b]]).p
            for a, b in (r[0].split(" vs ") for r in mine)
        ]
        assert [r[8] for r in mine] == [f"{p:.2g} (3 tests)" for p in st.holm_adjusted(ps)]
    every = st.holm_adjusted(
        [
            st.permutation_test([getattr(n, k) for n in numbers[a]], [getattr(n, k) for n in numbers[b]]).p
            for a, b in (r[0].split(" vs ") for r in rows[::2])
            for k in ("final", "auc")
        ]
    )
    assert sorted(r[7] for r in rows) == sorted(f"{p:.2g}" for p in every)


@pytest.mark.parametrize("damage", ["not json", "no orbit test", "two of a kind"])
def test_report_refuses_a_downstream_evaluation_it_cannot_read_or_choose(tmp_path, capsys, damage):
    run = fake_run(tmp_path / "g0", "gisd", 0, [5, 10])
    transfer_json(run / "downstream-multigoal", "all", everywhere=(3, 2, 1))
    if damage == "not json":
        (run / "downstream-multigoal" / "transfer.json").write_text("{cut")
    elif damage == "no orbit test":
        transfer_json(run / "downstream-q1", "1", trained=1, images=2)
        path = run / "downstream-q1" / "transfer.json"
        path.write_text(json.dumps({k: v for k, v in json.loads(path.read_text()).items() if k != "orbit_test"}))
    else:
        transfer_json(run / "downstream-multigoal-2", "all", everywhere=(3, 2, 1))
    err = one_line_error(capsys, ["report", str(tmp_path), "--no-references"])
    if damage == "two of a kind":
        assert "two downstream evaluations trained on every goal" in err and "downstream-multigoal-2" in err
    else:
        assert "does not read as a downstream evaluation" in err and "transfer.json" in err
    assert not (tmp_path / "report.md").exists()


@pytest.mark.parametrize("mismatch", ["config steps", "steps reached"])
def test_report_refuses_seeds_of_one_method_with_different_step_budgets(tmp_path, capsys, mismatch):
    fake_run(tmp_path / "m0", "metra", 0, [5, 6, 7])
    if mismatch == "config steps":
        fake_run(tmp_path / "m1", "metra", 1, [5, 6, 7], budget=3200)
    else:
        fake_run(tmp_path / "m1", "metra", 1, [5, 6, 7, 8, 9], steps=(1600, 3200, 4800, 6400, 8000))
    fake_run(tmp_path / "g0", "gisd", 0, [1, 2, 3, 4, 5], steps=(1600, 3200, 4800, 6400, 8000))  # another method: fine
    err = one_line_error(capsys, ["report", str(tmp_path), "--no-references"])
    assert "arena metra" in err and "m0 (steps 1,600, reached 4,800)" in err
    other = "m1 (steps 3,200, reached 4,800)" if mismatch == "config steps" else "m1 (steps 1,600, reached 8,000)"
    assert other in err
    assert "g0" not in err and not (tmp_path / "report.md").exists()


def test_report_accepts_seeds_one_epoch_apart_and_other_environments_with_other_budgets(tmp_path):
    fake_run(tmp_path / "m0", "metra", 0, [5, 6, 7])
    fake_run(tmp_path / "m1", "metra", 1, [5, 6, 7, 8], steps=(1600, 3200, 4800, 6400))  # one epoch further
    assert write_report(tmp_path, references=False).is_file()


def test_a_single_seed_draws_no_band_and_the_report_says_so(tmp_path, monkeypatch):
    from gisd.evaluation import plots

    drawn = {}
    monkeypatch.setattr(plots, "plot_curves", lambda curves, path, **kw: drawn.setdefault(path.name, (curves, kw)))
    fake_run(tmp_path / "g0", "gisd", 0, [10, 20, 30])
    fake_run(tmp_path / "g1", "gisd", 1, [20, 40, 40])
    fake_run(tmp_path / "m0", "metra", 0, [5, 6, 7])
    md = write_report(tmp_path, references=False).read_text()
    curves, _ = drawn["coverage_arena.png"]
    assert curves["arena metra (1 seed, no band)"][2] is None
    np.testing.assert_allclose(curves["arena gisd-equivariant"][2], [5, 10, 5])
    assert "arena metra: 1 seed: no interval, no band" in md
    assert table(md, "method")["arena metra"][5] == "7 (1 seed: no interval)"


def test_plot_curves_shades_only_curves_with_an_error_and_labels_reference_lines(tmp_path, monkeypatch):
    from gisd.evaluation import plots

    figures = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, path: figures.append(fig))
    x = np.array([0.0, 1600, 3200])
    plots.plot_curves(
        {"two seeds": (x, x / 100, np.ones(3)), "one seed": (x, x / 200, None)},
        tmp_path / "c.png",
        xlabel="env steps",
        ylabel="cells",
        references={"random policy": 12.0, "straight-line skills": 20.0},
    )
    ax = figures[0].axes[0]
    assert len(ax.collections) == 1  # one band
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["two seeds", "one seed", "random policy (12)", "straight-line skills (20)"]


def test_report_draws_references_caches_them_and_takes_levels_from_the_straight_line(tmp_path, references, monkeypatch):
    from gisd.evaluation import plots

    drawn = {}
    real = plots.plot_curves
    monkeypatch.setattr(
        plots, "plot_curves", lambda curves, path, **kw: (drawn.setdefault(path.name, kw), real(curves, path, **kw))
    )
    fake_run(tmp_path / "g0", "gisd", 0, [0, 10, 20, 30], steps=(0, 1600, 3200, 4800))  # with an epoch-0 row
    fake_run(tmp_path / "g1", "gisd", 1, [0, 20, 40, 40], steps=(0, 1600, 3200, 4800))
    md = write_report(tmp_path).read_text()
    assert references == [("arena", 4, 10, 0)]  # at the runs' eval_skills
    rows = table(md, "method")
    assert rows["*random policy (reference)*"][4] == "12 ± 1.5 (std over draws)"
    assert rows["*straight-line skills (reference)*"][7] == "1.25"
    assert "AUC (cells, 0–4,800 steps)" in md
    reach = table(md, "method | 20 cells (1× straight-line skills)")
    assert list(reach["arena gisd-equivariant"][1:]) == [
        "2,400 (2/2 seeds)",
        "4,000 (2/2 seeds)",
        "3,200 (1/2 seeds)",
    ]  # 20, 30 and 40 cells
    assert drawn["coverage_arena.png"]["references"] == {"random policy": 12.0, "straight-line skills": 20.0}
    assert drawn["coverage_frac_arena.png"]["references"] == {
        "random policy": 12 / 1600,
        "straight-line skills": 20 / 1600,
    }
    with open(tmp_path / "report" / "coverage_arena.csv") as f:
        assert [r["env_steps"] for r in csv.DictReader(f)][:2] == ["0", "1600"]  # the step-0 point
    cached = json.loads((tmp_path / "report" / "references.json").read_text())
    assert cached["arena"]["references"]["straight-line"]["mean"] == 20.0
    write_report(tmp_path)
    assert len(references) == 1  # the second report reads the cache
    assert main(["report", str(tmp_path), "--no-references"]) == 0
    assert "References skipped" in (tmp_path / "report.md").read_text() and len(references) == 1


@pytest.mark.parametrize(
    "text, expected",
    [
        ("2xrandom", [Level(multiple=2.0, reference="random")]),
        ("1.5×straight-line, 30", [Level(multiple=1.5, reference="straight-line"), Level(cells=30.0)]),
        ("4xconstant-action", [Level(multiple=4.0, reference="constant-action")]),
    ],
)
def test_levels_parse_cells_and_multiples_of_a_reference(text, expected):
    from gisd.commands.report import parse_levels

    assert parse_levels(text) == expected


@pytest.mark.parametrize(
    "text, message",
    [
        ("2xfoo", "unknown reference 'foo'"),
        ("xrandom", "needs a number before 'x'"),
        ("0xrandom", "must be a positive number"),
        ("-1", "positive coverage levels"),
        ("nan", "positive coverage levels"),
        ("a,b", "got 'a'"),
        (",", "separated by commas"),
    ],
)
def test_levels_refuse_what_they_cannot_read_in_one_line(tmp_path, capsys, text, message):
    fake_run(tmp_path / "g0", "gisd", 0, [10, 20, 30])
    assert message in one_line_error(capsys, ["report", str(tmp_path), "--levels", text, "--no-references"])


def test_levels_as_multiples_of_the_random_policy_and_their_default_without_straight_lines(
    tmp_path, monkeypatch, capsys
):
    def reference_coverage(env, skills=48, draws=10, seed=0):  # as on the Ant: no straight-line skills
        return {"random": {"mean": 10.0, "std": 1.0}, "constant-action": {"mean": 4.0, "std": 0.5}}

    monkeypatch.setitem(
        sys.modules, "gisd.evaluation.baselines", types.SimpleNamespace(reference_coverage=reference_coverage)
    )
    fake_run(tmp_path / "g0", "gisd", 0, [10, 20, 30])
    fake_run(tmp_path / "g1", "gisd", 1, [25, 40, 45])
    md = write_report(tmp_path).read_text()  # the default levels: 2× and 4× random
    assert "| method | 20 cells (2× random policy) | 40 cells (4× random policy) |" in md
    assert table(md, "method | 20 cells (2× random policy)")["arena gisd-equivariant"][1:] == [
        "2,400 (2/2 seeds)",  # seed 0 at 3,200, seed 1 at 1,600
        "3,200 (1/2 seeds)",  # 40 cells: seed 1 alone, at 3,200
    ]
    assert main(["report", str(tmp_path), "--levels", "1.5xconstant-action,45"]) == 0
    md = (tmp_path / "report.md").read_text()
    assert "| method | 6 cells (1.5× constant-action skills) | 45 cells |" in md
    with open(tmp_path / "report" / "seeds_arena.csv") as f:
        assert [k for k in next(csv.DictReader(f)) if k.startswith("steps_to")] == ["steps_to_6", "steps_to_45"]
    err = one_line_error(capsys, ["report", str(tmp_path), "--levels", "2xstraight-line"])
    assert "no straight-line skills coverage on arena" in err
    err = one_line_error(capsys, ["report", str(tmp_path), "--levels", "2xrandom", "--no-references"])
    assert "drop --no-references" in err


def test_runs_of_another_observation_normalisation_or_in_bf16_are_another_method(tmp_path):
    fake_run(tmp_path / "g0", "gisd", 0, [10, 20, 30])
    fake_run(tmp_path / "g1", "gisd", 1, [20, 40, 40])
    fake_run(tmp_path / "o0", "gisd", 0, [1, 2, 3], normalize_obs="orbit")
    fake_run(tmp_path / "o1", "gisd", 1, [2, 3, 4], normalize_obs="orbit")
    md = write_report(tmp_path, references=False).read_text()
    rows = table(md, "method")
    assert rows["arena gisd-equivariant"][3] == "s0: 30, s1: 40"
    assert rows["arena gisd-equivariant norm=orbit"][3] == "s0: 3, s1: 4"
    assert "| arena gisd-equivariant norm=orbit vs arena gisd-equivariant | final coverage (cells) | -31.5 |" in md
    fake_run(tmp_path / "b0", "gisd", 0, [5, 6, 7], precision="bf16")
    rows = table(write_report(tmp_path, references=False).read_text(), "method")
    assert rows["arena gisd-equivariant bf16"][3] == "s0: 7" and rows["arena gisd-equivariant"][1] == "2"


def test_report_without_the_baselines_module_falls_back_to_levels_of_the_best_coverage(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "gisd.evaluation.baselines", None)  # as if not installed
    fake_run(tmp_path / "g0", "gisd", 0, [10, 20, 30])
    md = write_report(tmp_path).read_text()
    assert "gisd.evaluation.baselines is not available" in md
    assert "| method | 15 cells | 27 cells |" in md  # 50 % and 90 % of the best final mean, 30


def test_report_on_two_trained_runs(runs, references, capsys):
    path = write_report(runs)
    md = path.read_text()
    assert "| method |" in md and "| arena metra |" in md and "| arena gisd-equivariant |" in md
    assert (runs / "report" / "coverage_arena.png").is_file() and (
        runs / "report" / "coverage_frac_arena.csv"
    ).is_file()


@pytest.mark.parametrize("damage", ["missing", "empty"])
def test_report_refuses_a_folder_without_runs_in_one_line(tmp_path, capsys, damage):
    folder = tmp_path / "runs"
    if damage == "empty":
        folder.mkdir()
    err = one_line_error(capsys, ["report", str(folder)])
    assert ("does not exist" if damage == "missing" else "no run folders") in err


def test_a_run_this_version_cannot_read_is_left_out_of_a_report_and_named(tmp_path, capsys):
    from gisd.training.config import ARCHITECTURE_FIELDS
    from gisd.training.config import preset as make_preset

    for name, drop in (("new", ()), ("old", ARCHITECTURE_FIELDS)):
        folder = tmp_path / name
        folder.mkdir()
        cfg = {k: v for k, v in make_preset("arena-gisd").to_dict().items() if k not in drop}
        (folder / "config.json").write_text(json.dumps(cfg))
        (folder / "metrics.csv").write_text("epoch,env_steps,coverage\n0,0,5\n")
    assert find_runs(tmp_path) == [tmp_path / "new"]
    err = capsys.readouterr().err
    assert f"left out {tmp_path / 'old'}" in err and "predates METRA's official networks" in err
