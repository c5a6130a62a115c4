"""The Fourier-skill figure: the skills π^h picks for a goal and for its turned (or mirrored) copy.

From one start state, the high-level policy runs once toward the task's goals and once toward g·goals
(g the group's generator: the mirror of C2, the quarter turn of C4). An equivariant π^h picks
z(g·goal) ≈ ρ_Z(g) z(goal) while the states are still related by g: the invariant components (trivial
irreps) match and the equivariant ones move with g (a sign flip for C2's `flip`, a 90° turn for C4's
`rot1`). The start state itself is not exactly symmetric, and the dynamics amplify the difference,
so the two runs drift apart over the high-level steps (the paper's Quadruped figure: t = 0, 1 agree, t = 2 drifts).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gisd.downstream.hierarchical import Downstream, TaskEnvs, episode_seeds, load_downstream, rollout
from gisd.errors import UserError

INVARIANT_COLOUR, EQUIVARIANT_COLOUR = "tab:blue", "tab:orange"


def mirrored_goal_skills(run: Downstream, steps: int = 4, seed: int = 0) -> dict:
    """The deterministic skills z_t (steps, D) for the task's goals and z'_t for g·goals, from one start state.

    :returns: {"z", "z_g" (steps, D), "predicted" (ρ_Z(g) z_t), "g", "goals", "goals_g"}.
    """
    space, symmetry = run.skills.space, run.envs.symmetry
    if space is None:
        raise UserError(f"the Fourier-skill figure needs GISD skills; {run.skills.path} is a {run.skills.config.algo} run")
    if symmetry is None or symmetry.xy_rep is None:
        raise UserError(f"task {run.task.name} declares no action of its group on goal positions")
    g = symmetry.group.generators[0]
    envs = TaskEnvs(run.task, 2)
    try:
        start = episode_seeds(30_000 + seed, 1)[0]
        envs.reset([start, start])  # the same start state twice
        goals = run.task.goals(envs.envs[0].unwrapped)
        goals_g = symmetry.xy_rep.apply(g, goals)
        obs = envs.set_goals([goals, goals_g])
        choose = lambda o: run.agent.act(o, deterministic=True)  # noqa: E731
        ep = rollout(envs, run.skills, choose, run.cfg.k, obs, high_level_steps=steps)
    finally:
        envs.close()
    z, z_g = ep.skills[0], ep.skills[1]
    return {"z": z, "z_g": z_g, "predicted": space.representation.apply(g, z), "g": g, "goals": goals, "goals_g": goals_g}


def plot_fourier_skills(data: dict, space, path: Path, title: str) -> None:
    """One panel per high-level step: bars of z(goal) and z(g·goal) per skill coordinate, ρ_Z(g) z(goal) as ×."""
    from gisd.evaluation.plots import plt, save_figure

    z, z_g, pred = data["z"], data["z_g"], data["predicted"]
    steps, D = z.shape
    invariant = space.invariant_mask()
    labels = [r.name if r.dim == 1 else f"{r.name}.{'xy'[i] if r.dim == 2 else i}" for r, sl in space.blocks
              for i in range(sl.stop - sl.start)]
    colours = [INVARIANT_COLOUR if inv else EQUIVARIANT_COLOUR for inv in invariant]
    fig, axes = plt.subplots(1, steps, figsize=(1.5 + max(2.6, 0.9 * D) * steps, 3.2), sharey=True, squeeze=False)
    x, w = np.arange(D), 0.38
    for t, ax in enumerate(axes[0]):
        ax.bar(x - w / 2, z[t], w, color=colours, edgecolor="k", lw=0.5)
        ax.bar(x + w / 2, z_g[t], w, color=colours, edgecolor="k", lw=0.5, hatch="//", alpha=0.75)
        ax.plot(x + w / 2, pred[t], "kx", ms=7, mew=1.5)
        ax.axhline(0, color="k", lw=0.6)
        ax.set_xticks(x, labels, rotation=45 if D > 2 else 0, fontsize=8)
        ax.set_title(f"t = {t}:  |z(g·goal) − ρ(g)·z(goal)| = {np.linalg.norm(z_g[t] - pred[t]):.2f}", fontsize=8)
        ax.set_ylim(-1.1, 1.1)
    axes[0][0].set_ylabel("skill component")
    from matplotlib.patches import Patch
    from matplotlib.lines import Line2D

    handles = [Patch(facecolor="w", edgecolor="k", label="goal"), Patch(facecolor="w", edgecolor="k", hatch="//", label="g·goal"),
               Line2D([], [], color="k", marker="x", ls="", label="ρ(g)·z(goal)")]
    if invariant.any():
        handles.append(Patch(color=INVARIANT_COLOUR, label="invariant (trivial)"))
    handles.append(Patch(color=EQUIVARIANT_COLOUR, label="equivariant"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, -0.16 if D > 2 else -0.08))
    fig.suptitle(title, fontsize=9, y=1.02 + 0.03 * title.count("\n"))
    save_figure(fig, path)


def figure_title(run: Downstream, g) -> str:
    space = run.skills.space
    group, spec = space.group.name, space.spec()
    move = "mirror" if g.flip else f"{360 * g.rotation // space.group.n}° turn"
    head = f"{run.task.name}: skills $\\pi^h$ picks toward a goal and toward its image under the {move} g ({group} skills {spec})"
    if not space.invariant_mask().any():
        return (f"{head}\n{group} {spec} skills have no invariant (trivial) component: shown are the {spec} components toward "
                f"the goal and toward g·goal, which equivariance relates by the {move} (×: ρ(g)·z(goal))")
    return f"{head}\ninvariant components should match, equivariant ones move with g (×: ρ(g)·z(goal))"


def fourier_skill_figure(downstream, path: Path | None = None, steps: int = 4, seed: int = 0) -> Path:
    """Write the Fourier-skill figure of a downstream run (a `Downstream` or its folder) to `path`
    (default: fourier_skills.png in the run's folder) and return the path."""
    run = downstream if isinstance(downstream, Downstream) else load_downstream(downstream)
    data = mirrored_goal_skills(run, steps=steps, seed=seed)
    path = Path(path) if path is not None else run.out / "fourier_skills.png"
    plot_fourier_skills(data, run.skills.space, path, figure_title(run, data["g"]))
    return path
