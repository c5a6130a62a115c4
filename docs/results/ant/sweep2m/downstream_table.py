"""The sweep runs' orbit evaluations and AntMultiGoals runs, one row per run (downstream.md).

    python docs/results/ant/sweep2m/downstream_table.py docs/results/ant/sweep2m > docs/results/ant/sweep2m/downstream.md

Per run (a folder RUN with RUN/eval-summary.json and RUN/downstream-multigoal*/transfer.json, made by
downstream.sh): the skill set's asymmetry and orbit error from `gisd eval --orbit`; with goals everywhere, the
high level's mean return over the 64 transfer episodes beside a random skill's and standing still's on the same
episodes, with the episode-level permutation p of policy against random skill (Monte-Carlo, 9,999 draws:
0.0002 is its floor); trained on quadrant 1 only, its
return there and on the three unseen quadrants, with the orbit test's p (trained quadrant against its images).
The preset is the run's name without its seed; tests over seeds wait for the sweep's seeds.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def fmt(x, digits: int = 3) -> str:
    return "–" if x is None else f"{x:.{digits}g}"


def row(run: Path) -> str | None:
    summary, every, one = run / "eval-summary.json", run / "downstream-multigoal", run / "downstream-multigoal-q1"
    if not (summary.is_file() and (every / "transfer.json").is_file() and (one / "transfer.json").is_file()):
        return None
    orbit = json.loads(summary.read_text()).get("orbit", {})
    a = json.loads((every / "transfer.json").read_text())["quadrants"]["all"]
    q = json.loads((one / "transfer.json").read_text())
    test = q["orbit_test"]
    return (
        f"| {run.name} | {q['high_level']} | {fmt(orbit.get('set_asymmetry_cells'), 2)} | "
        f"{fmt(orbit.get('orbit_error'), 2)} | {a['return']:.1f} | {a['random_skill']['return']:.1f} | "
        f"{a['stand_still']['return']:.1f} | {fmt(a['p_vs_random_skill'], 2)} | {test['return_trained']:.1f} | "
        f"{test['return_images']:.1f} | {fmt(test['p_value'], 2)} |"
    )


def main(root: Path) -> None:
    print(
        "| run | high level | skill-set asymmetry (cells) | orbit error | goals everywhere: return | random skill | "
        "stand still | p (policy vs random skill) | trained on quadrant 1: return there | on quadrants 2-4 | "
        "p (orbit test) |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for run in sorted(p for p in root.iterdir() if p.is_dir()):
        line = row(run)
        if line:
            print(line)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    main(Path(sys.argv[1]))
