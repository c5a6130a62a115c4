"""The Ant runs after METRA's and GISD's networks were made faithful: curves and a table.

    python docs/results/ant/plot_fidelity.py docs/results/ant/fidelity

Reads every run folder (config.json + metrics.csv) under the folder, draws coverage (with the step-0
evaluation and a random policy's coverage as the reference line), the skill reward and the φ step
‖φ(s′) − φ(s)‖ against env steps (fidelity.png), and writes the table (fidelity.md) and the random-policy
reference (reference.json, computed once by gisd.evaluation.baselines.reference_coverage).
"""

import csv
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

LABELS = {
    "metra-preset-s0": "METRA, preset normalisation (its code)",
    "metra-nonorm-s0": "METRA, no normalisation",
    "gisd-paper-s0": "GISD as the paper (PE-SAC, no norm.), seed 0",
    "gisd-paper-s1": "GISD as the paper (PE-SAC, no norm.), seed 1",
    "gisd-eq-nonorm-s0": "GISD, Equivariant SAC, no norm.",
}


def rows(run: Path) -> list[dict]:
    with open(run / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def series(rs, column):
    pts = [(float(r["env_steps"]), float(r[column])) for r in rs if r.get(column) not in (None, "")]
    return np.array(pts).T if pts else np.zeros((2, 0))


def reference(root: Path) -> dict:
    path = root / "reference.json"
    if path.exists():
        return json.loads(path.read_text())
    from gisd.evaluation.baselines import reference_coverage

    ref = reference_coverage("ant", skills=48, draws=10, seed=0)["random"]
    path.write_text(json.dumps(ref, indent=2) + "\n")
    return ref


def first_at(x, y, level):
    hit = np.flatnonzero(y >= level)
    return f"{int(x[hit[0]]):,}" if len(hit) else "never"


def main(root: Path) -> None:
    runs = sorted(p.parent for p in root.glob("*/metrics.csv"))
    ref = reference(root)
    fig, axes = plt.subplots(1, 3, figsize=(17, 4.8))
    table = ["| run | env steps | coverage before training | trained: best up to 100k / 200k / 300k | mean of the last 3 evaluations | "
             "first trained evaluation ≥ 2× random | φ step, last 10 epochs | reward, last 10 epochs |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for run in runs:
        rs = rows(run)
        label = LABELS.get(run.name, run.name)
        cx, cy = series(rs, "coverage")
        for ax, col in zip(axes, ("coverage", "reward", "phi_step")):
            x, y = series(rs, col)
            if col != "coverage" and len(y) > 9:  # per-epoch losses are noisy: a 10-epoch running mean
                y = np.convolve(y, np.ones(10) / 10, mode="valid")
                x = x[9:]
            ax.plot(x, y, label=label, lw=1.4)
        trained = cx > 0
        tx, ty = cx[trained], cy[trained]
        best = [int(ty[tx <= s].max()) if (tx <= s).any() else "–" for s in (100_000, 200_000, 300_000)]
        _, phi = series(rs, "phi_step")
        _, rew = series(rs, "reward")
        before = int(cy[0]) if cx[0] == 0 else "–"
        table.append(f"| {label} | {int(cx[-1]):,} | {before} | {' / '.join(map(str, best))} | {ty[-3:].mean():.1f} | "
                     f"{first_at(tx, ty, 2 * ref['mean'])} | {phi[-10:].mean():.3f} | {rew[-10:].mean():.4f} |")
    axes[0].axhline(ref["mean"], color="k", ls="--", lw=1, label=f"random policy ({ref['mean']:.0f} ± {ref['std']:.0f})")
    for ax, title in zip(axes, ("coverage (cells, 48 deterministic skills)", "skill reward (φ(s′) − φ(s))ᵀz, 10-epoch mean",
                                "φ step ‖φ(s′) − φ(s)‖, 10-epoch mean")):
        ax.set_xlabel("env steps")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("Ant, one seed each (two for GISD as the paper): no error bands", fontsize=11)
    fig.tight_layout()
    fig.savefig(root / "fidelity.png", dpi=110)
    (root / "fidelity.md").write_text(
        f"Random policy (uniform actions, 48 episodes, 10 draws): {ref['mean']:.1f} ± {ref['std']:.1f} cells.\n\n"
        + "\n".join(table) + "\n")
    print("\n".join(table))


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "docs/results/ant/fidelity"))
