"""The returns figure of a downstream run (returns.png): the evaluation return over training beside the final
return on every goal quadrant, each with the references on the same episodes (`gisd.downstream.transfer`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from gisd.downstream.run import Downstream
from gisd.evaluation.plots import plt, save_figure

REFERENCE_STYLE = {
    "random_skill": ("tab:green", "random skill every K steps"),
    "stand_still": ("tab:red", "standing still"),
}


def plot_downstream_returns(rows: list[dict], transfer: dict, path: Path, title: str) -> None:
    """Left: the deterministic policy's evaluation return over training, with the references' returns on the
    training goals as horizontal lines. Right: the final return per quadrant (± s.e.) with the references
    on the same episodes as ticks, the trained quadrant's orbit hatched, p-values against the trained quadrant."""
    fig, (curve, bars) = plt.subplots(1, 2, figsize=(10, 3.8), gridspec_kw={"width_ratios": [1.3, 1]})
    plot_return_curve(curve, rows, transfer)
    plot_quadrant_returns(bars, transfer)
    fig.suptitle(title, fontsize=9, y=1.02 + 0.03 * title.count("\n"))
    save_figure(fig, path)


def plot_return_curve(ax, rows: list[dict], transfer: dict) -> None:
    """The training and evaluation returns of metrics.csv's rows, and the references on the training goals."""
    steps = [float(r["env_steps"]) for r in rows if r.get("eval_return") not in (None, "")]
    evals = [float(r["eval_return"]) for r in rows if r.get("eval_return") not in (None, "")]
    ax.plot(
        [float(r["env_steps"]) for r in rows],
        [float(r["return"]) for r in rows],
        color="0.6",
        lw=0.8,
        label="training episodes",
    )
    ax.plot(steps, evals, "o-", color="k", ms=3, label="deterministic $\\pi^h$")
    trained = transfer["quadrants"][transfer["trained_on"]]
    for name, (colour, label) in REFERENCE_STYLE.items():
        ref = trained[name]
        ax.axhline(ref["return"], color=colour, ls="--", lw=1, label=f"{label}: {ref['return']:.1f}")
        ax.axhspan(ref["return"] - ref["stderr"], ref["return"] + ref["stderr"], color=colour, alpha=0.12, lw=0)
    ax.set_xlabel("env steps")
    ax.set_ylabel("return")
    ax.set_title(f"goals: {transfer['trained_on']} (references over {transfer['episodes']} episodes)", fontsize=8)
    ax.legend(fontsize=7, frameon=False)


def plot_quadrant_returns(ax, transfer: dict) -> None:
    """The final return per quadrant (± s.e.), the references as ticks, the trained quadrant's orbit hatched."""
    labels = list(transfer["quadrants"])
    orbit = {str(q) for q in transfer.get("orbit_of_trained_quadrant", [])}
    for i, q in enumerate(labels):
        v = transfer["quadrants"][q]
        ax.bar(
            i,
            v["return"],
            0.6,
            yerr=v["stderr"],
            color="0.8" if q != transfer["trained_on"] else "0.5",
            edgecolor="k",
            lw=0.5,
            hatch="//" if q in orbit and q != transfer["trained_on"] else None,
            capsize=3,
        )
        for name, (colour, _) in REFERENCE_STYLE.items():
            ax.plot([i - 0.3, i + 0.3], [v[name]["return"]] * 2, color=colour, lw=2)
        p = v.get("p_vs_trained")
        if p is not None:
            top = (i, v["return"] + v["stderr"])
            ax.annotate(f"p={p:.2g}", top, textcoords="offset points", xytext=(0, 3), ha="center", fontsize=7)
    ax.set_xticks(np.arange(len(labels)), [f"quadrant {q}" if q != "all" else "all goals" for q in labels], fontsize=7)
    ax.set_ylabel("return")
    handles = [
        Patch(facecolor="0.8", edgecolor="k", lw=0.5, label="$\\pi^h$ (± s.e.)"),
        *(Line2D([], [], color=c, lw=2, label=label) for c, label in REFERENCE_STYLE.values()),
    ]
    ax.legend(handles=handles, fontsize=7, frameon=False, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3)
    test = transfer.get("orbit_test")
    note = ""
    if test and test.get("p_value") is not None:
        note = (
            f"\norbit images {test['images']} against quadrant {test['trained']}: permutation p = {test['p_value']:.2g}"
        )
    ax.set_title(f"final returns, trained on {transfer['trained_on']} (hatched: its orbit){note}", fontsize=8)


def returns_figure(run: Downstream, transfer: dict) -> Path:
    """returns.png in a downstream run's folder, from its metrics.csv and the final evaluation `transfer`."""
    path = run.out / "returns.png"
    title = (
        f"{run.task.name} over {run.skills.config.algo} skills: {'equivariant' if run.equivariant else 'plain'} "
        f"high-level SAC, K = {run.cfg.k}"
    )
    plot_downstream_returns(run.record.metrics.read(), transfer, path, title)
    return path
