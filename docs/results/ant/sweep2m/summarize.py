"""The sweep's runs so far, one row each: steps reached, coverage at fixed budgets, the first evaluation at 2×
and 4× the random policy, wall-clock. The full comparison (intervals, tests) is `gisd report`'s, once every
preset has its seeds.

    python docs/results/ant/sweep2m/summarize.py docs/results/ant/sweep2m   # prints and writes sweep.md
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "pilot"))
import json  # noqa: E402

from plot_pilot import at_budget, column, first_at, load, minutes_per_100k  # noqa: E402

BUDGETS = (500_000, 1_000_000, 1_500_000, 2_000_000)


def main(root: Path) -> None:
    refs = json.loads((root.parent / "pilot" / "reference.json").read_text())["references"]
    random_mean = refs["random"]["mean"]
    head = " | ".join(f"cells at {b / 1e6:g}M" for b in BUDGETS)
    table = [
        f"| run | env steps | {head} | best | first ≥ 2× random | first ≥ 4× random | hours | minutes per 100k, fastest / median |",
        "| --- | --- | " + "--- | " * len(BUDGETS) + "--- | --- | --- | --- | --- |",
    ]
    for run in sorted(p.parent for p in root.glob("*/metrics.csv")):
        _, rows = load(run)
        x, y = column(rows, "coverage")
        cells = " | ".join(at_budget(x, y, b) for b in BUDGETS)
        table.append(
            f"| {run.name} | {int(x.max()):,} | {cells} | {int(y.max())} | {first_at(x, y, 2 * random_mean)} | "
            f"{first_at(x, y, 4 * random_mean)} | {column(rows, 'wall_time')[1].max() / 3600:.2f} | "
            f"{'{:.1f} / {:.1f}'.format(*minutes_per_100k(rows))} |"
        )
    (root / "sweep.md").write_text("\n".join(table) + "\n")
    print("\n".join(table))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
