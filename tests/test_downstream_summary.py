"""scripts/downstream_summary.py: what it computes from transfer.json files."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "downstream_summary.py"
spec = importlib.util.spec_from_file_location("downstream_summary", SCRIPT)
summary = importlib.util.module_from_spec(spec)
spec.loader.exec_module(summary)


def transfer(method: str, trained_on: str, returns: dict[str, float], random_skill: float) -> dict:
    quadrants = {
        q: {
            "return": r,
            "random_skill": {"return": random_skill},
            "stand_still": {"return": 0.0},
            "p_vs_random_skill": 0.5,
        }
        for q, r in returns.items()
    }
    return {"method": method, "high_level": "plain", "trained_on": trained_on, "quadrants": quadrants}


def write(root: Path, name: str, d: dict) -> None:
    (root / name).mkdir(parents=True)
    (root / name / "transfer.json").write_text(json.dumps(d))


def test_per_method_measures(tmp_path):
    write(tmp_path, "a-seed0", transfer("metra", "1", {"all": 5.0, "1": 8.0, "2": 2.0, "3": 3.0, "4": 4.0}, 1.0))
    write(tmp_path, "a-seed1", transfer("metra", "1", {"all": 7.0, "1": 6.0, "2": 6.0, "3": 6.0, "4": 9.0}, 2.0))
    m = summary.per_method(summary.runs(tmp_path))["metra (plain high level)"]
    assert m["policy − random skill (all quadrants)"] == [4.0, 5.0]
    assert m["trained quadrant"] == [8.0, 6.0]
    assert m["other quadrants − trained quadrant"] == pytest.approx([3.0 - 8.0, 7.0 - 6.0])
    lines = summary.method_table({"metra": m})
    assert any("| 4.5 [4, 5] |" in line for line in lines)


def test_methods_are_compared_by_a_permutation_test_over_seeds():
    same = {"m": {"x": [1.0, 2.0, 3.0]}, "n": {"x": [1.0, 2.0, 3.0]}}
    apart = {"m": {"x": [1.0, 1.1, 1.2, 1.3]}, "n": {"x": [9.0, 9.1, 9.2, 9.3]}}
    p_same = float(summary.comparison_table(same)[2].split("|")[4])
    p_apart = float(summary.comparison_table(apart)[2].split("|")[4])
    assert p_same == pytest.approx(1.0) and p_apart < 0.03
