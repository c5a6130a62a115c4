"""METRA's Ant pilot at two widths: coverage curves beside the reference lines, and the table that chooses
the CPU-scale protocol.

    python docs/results/ant/pilot/plot_pilot.py docs/results/ant/pilot

Reads every run folder (config.json + metrics.csv) under the folder and the references in reference.json
(`gisd baseline --env ant --json`: a random policy and constant-action skills, 48 episodes, 10 draws). Writes
pilot.png (coverage against env steps, the references as bands of ± one standard deviation over draws) and
pilot.md (per run: steps reached, total wall-clock, the fastest and the median 100k-step stretch, coverage
at fixed budgets, the first evaluation at 2× and 3× the random policy). The runs shared the machine with
other work whose load varied, so the fastest stretch is the better measure of the run alone.
"""

import csv
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

BUDGETS = (250_000, 500_000, 1_000_000, 1_500_000, 2_000_000)


def load(run: Path) -> tuple[dict, list[dict]]:
    with open(run / "metrics.csv", newline="") as f:
        return json.loads((run / "config.json").read_text()), list(csv.DictReader(f))


def column(rows: list[dict], name: str) -> tuple[np.ndarray, np.ndarray]:
    pts = [(float(r["env_steps"]), float(r[name])) for r in rows if r.get(name) not in (None, "")]
    return np.array(pts).T if pts else np.zeros((2, 0))


def minutes_per_100k(rows: list[dict]) -> tuple[float, float]:
    """(fastest, median) wall-clock minutes of the run's successive 100k-step stretches (`wall_time` is cumulative)."""
    x, t = column(rows, "wall_time")
    edges = np.arange(100_000, x.max() + 1, 100_000)
    at = np.interp(np.concatenate([[x.min()], edges]), x, t)
    per = np.diff(at) / 60
    return float(per.min()), float(np.median(per))


def first_at(x: np.ndarray, y: np.ndarray, level: float) -> str:
    hit = np.flatnonzero((y >= level) & (x > 0))
    return f"{int(x[hit[0]]):,}" if len(hit) else "not yet"


def at_budget(x: np.ndarray, y: np.ndarray, budget: int) -> str:
    """The mean of the last three evaluations up to the budget, or – where the run stopped before it."""
    if x.max() < budget:
        return "–"
    return f"{y[x <= budget][-3:].mean():.0f}"


def main(root: Path) -> None:
    refs = json.loads((root / "reference.json").read_text())["references"]
    random_mean = refs["random"]["mean"]
    fig, ax = plt.subplots(figsize=(9, 5))
    head = " | ".join(f"cells at {b / 1e6:g}M (last 3)" for b in BUDGETS)
    table = [
        f"| width | env steps | hours in all | minutes per 100k steps, fastest / median | {head} | best | "
        "first ≥ 2× random | first ≥ 3× random |",
        "| --- | --- | --- | --- | " + "--- | " * len(BUDGETS) + "--- | --- | --- |",
    ]
    for run in sorted(p.parent for p in root.glob("*/metrics.csv")):
        cfg, rows = load(run)
        width = "×".join(str(h) for h in cfg["hidden"])
        x, y = column(rows, "coverage")
        ax.plot(x, y, lw=1.4, label=f"METRA, {width}")
        cells = " | ".join(at_budget(x, y, b) for b in BUDGETS)
        table.append(
            f"| {width} | {int(x.max()):,} | {column(rows, 'wall_time')[1].max() / 3600:.2f} | "
            f"{'{:.1f} / {:.1f}'.format(*minutes_per_100k(rows))} | {cells} | {int(y.max())} | "
            f"{first_at(x, y, 2 * random_mean)} | {first_at(x, y, 3 * random_mean)} |"
        )
    for (name, r), colour in zip(refs.items(), ("grey", "tab:brown")):
        ax.axhline(r["mean"], color=colour, ls="--", lw=1, label=f"{name} ({r['mean']:.1f} ± {r['std']:.1f})")
        ax.axhspan(r["mean"] - r["std"], r["mean"] + r["std"], color=colour, alpha=0.12)
    ax.axhline(3 * random_mean, color="black", ls=":", lw=1, label=f"3× random ({3 * random_mean:.0f})")
    ax.set(xlabel="env steps", ylabel="coverage (1×1 cells, 48 skills)", title="METRA on Ant, seed 0")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(root / "pilot.png", dpi=120)
    (root / "pilot.md").write_text("\n".join(table) + "\n")
    print("\n".join(table))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
