"""Figures of a downstream run: the Fourier-skill figures and the returns beside their references.

The Fourier-skill figure: the skills π^h picks for a goal and for its turned (or mirrored) copy.

From one start state, the high-level policy runs once toward the task's goals and once toward g·goals
(g the group's generator: the mirror of C2, the quarter turn of C4). An equivariant π^h picks
z(g·goal) ≈ ρ_Z(g) z(goal) while the states are still related by g: the invariant components (trivial
irreps) match and the equivariant ones move with g (a sign flip for C2's `flip`, a 90° turn for C4's
`rot1`). The start state itself is not exactly symmetric, and the dynamics amplify the difference,
so the two runs drift apart over the high-level steps (the paper's Quadruped figure: t = 0, 1 agree, t = 2 drifts).

The same claim as a measurement over many goals (`goal_pair_skills`, fourier_pairs.png/.json): from one start
that the group leaves fixed, the first skill for each of 64 goal pairs (goal, g·goal), split into its invariant
and its equivariant coordinates, against unrelated goal pairs as the reference.

The returns figure (returns.png): the evaluation return over training and the final return per quadrant,
each beside the references (a random skill every K steps, standing still) on the same episodes.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gisd.downstream.run import Downstream, load_downstream
from gisd.downstream.semi_mdp import rollout
from gisd.downstream.tasks import TaskEnvs, episode_seeds, stack_obs
from gisd.envs import make
from gisd.errors import UserError
from gisd.runs import checkpoint as ckpt
from gisd.runs import streams

INVARIANT_COLOUR, EQUIVARIANT_COLOUR = "tab:blue", "tab:orange"


def mirrored_goal_skills(run: Downstream, steps: int = 4, seed: int = 0) -> dict:
    """The deterministic skills z_t (steps, D) for the task's goals and z'_t for g·goals, from one start state.

    :returns: {"z", "z_g" (steps, D), "predicted" (ρ_Z(g) z_t), "g", "goals", "goals_g"}.
    """
    space, symmetry = run.skills.space, run.envs.symmetry
    if space is None:
        raise UserError(
            f"the Fourier-skill figure needs GISD skills; {run.skills.path} is a {run.skills.config.algo} run"
        )
    if symmetry is None or symmetry.xy_rep is None:
        raise UserError(f"task {run.task.name} declares no action of its group on goal positions")
    g = symmetry.group.generators[0]
    envs = TaskEnvs(run.task, 2)
    try:
        start = episode_seeds(streams.figure_starts(seed), 1)[0]
        envs.reset([start, start])  # the same start state twice
        goals = run.task.goals(envs.envs[0].unwrapped)
        goals_g = symmetry.xy_rep.apply(g, goals)
        obs = envs.set_goals([goals, goals_g])
        choose = lambda o: run.agent.act(o, deterministic=True)  # noqa: E731
        ep = rollout(envs, run.skills, choose, run.cfg.k, obs, high_level_steps=steps)
    finally:
        envs.close()
    z, z_g = ep.skills[0], ep.skills[1]
    return {
        "z": z,
        "z_g": z_g,
        "predicted": space.representation.apply(g, z),
        "g": g,
        "goals": goals,
        "goals_g": goals_g,
    }


def plot_fourier_skills(data: dict, space, path: Path, title: str) -> None:
    """One panel per high-level step: bars of z(goal) and z(g·goal) per skill coordinate, ρ_Z(g) z(goal) as ×."""
    from gisd.evaluation.plots import plt, save_figure

    z, z_g, pred = data["z"], data["z_g"], data["predicted"]
    steps, D = z.shape
    invariant = space.invariant_mask()
    labels = [
        r.name if r.dim == 1 else f"{r.name}.{'xy'[i] if r.dim == 2 else i}"
        for r, sl in space.blocks
        for i in range(sl.stop - sl.start)
    ]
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
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [
        Patch(facecolor="w", edgecolor="k", label="goal"),
        Patch(facecolor="w", edgecolor="k", hatch="//", label="g·goal"),
        Line2D([], [], color="k", marker="x", ls="", label="ρ(g)·z(goal)"),
    ]
    if invariant.any():
        handles.append(Patch(color=INVARIANT_COLOUR, label="invariant (trivial)"))
    handles.append(Patch(color=EQUIVARIANT_COLOUR, label="equivariant"))
    fig.legend(
        handles=handles,
        loc="lower center",
        ncol=len(handles),
        fontsize=8,
        frameon=False,
        bbox_to_anchor=(0.5, -0.16 if D > 2 else -0.08),
    )
    fig.suptitle(title, fontsize=9, y=1.02 + 0.03 * title.count("\n"))
    save_figure(fig, path)


def figure_title(run: Downstream, g) -> str:
    space = run.skills.space
    group, spec = space.group.name, space.spec()
    move = "mirror" if g.flip else f"{360 * g.rotation // space.group.n}° turn"
    head = f"{run.task.name}: skills $\\pi^h$ picks toward a goal and toward its image under the {move} g ({group} skills {spec})"
    if not space.invariant_mask().any():
        return (
            f"{head}\n{group} {spec} skills have no invariant (trivial) component: shown are the {spec} components toward "
            f"the goal and toward g·goal, which equivariance relates by the {move} (×: ρ(g)·z(goal))"
        )
    return f"{head}\ninvariant components should match, equivariant ones move with g (×: ρ(g)·z(goal))"


def fourier_skill_figure(downstream, path: Path | None = None, steps: int = 4, seed: int = 0) -> Path:
    """Write the Fourier-skill figure of a downstream run (a `Downstream` or its folder) to `path`
    (default: fourier_skills.png in the run's folder) and return the path."""
    run = downstream if isinstance(downstream, Downstream) else load_downstream(downstream)
    data = mirrored_goal_skills(run, steps=steps, seed=seed)
    path = Path(path) if path is not None else run.out / "fourier_skills.png"
    plot_fourier_skills(data, run.skills.space, path, figure_title(run, data["g"]))
    return path


# ---------------------------------------------------------------------------------------- mirrored goal pairs
def invariant_start(env):
    """The task observation at s̄ = (1/|G|) Σ_g g·s, s a reset state: a start the group leaves fixed (g·s̄ = s̄
    for a linear action on the state), from which a goal and its image g·goal are two exactly g-related tasks."""
    u = env.unwrapped
    symmetry = u.symmetry
    state = u.get_state()
    return u.set_state(np.mean([symmetry.act_state(g, state) for g in symmetry.group], axis=0))


def goal_pair_skills(choose, task, space, pairs: int = 64, seed: int = 0) -> dict:
    """The first skill π^h picks for `pairs` goal pairs (goal, g·goal) from one invariant start, and for as
    many unrelated pairs (goal, goal′) as the reference; g is the group's generator (C2's mirror).

    An equivariant π^h picks z(g·goal) = ρ_Z(g) z(goal) there: the invariant (trivial) coordinates equal, the
    flip coordinates opposite. Measured per coordinate as |z(b) − ρ_Z(g) z(a)|, for each kind of pair (a, b):
    for C2 that is |z_inv(b) − z_inv(a)| on the invariant coordinates and |z_flip(b) + z_flip(a)| on the flip ones.

    :param choose: the high-level policy on a batch of task observations, obs -> (a, z); a run's deterministic act.
    :param task: the downstream `Task`, whose environment declares the symmetry.
    :param space: the skills' Fourier space (which coordinates are invariant, and ρ_Z).
    :returns: {"z", "z_g", "z_other" (pairs, D), "predicted" (ρ_Z(g) z), "goals", "goals_g", "goals_other",
        "invariant" (the mask), "g", "mirrored" and "unrelated": {"invariant", "equivariant"}: the mean error
        over pairs and coordinates of that kind (None where the space has none)}.
    """
    env = make(task.name)
    try:
        u = env.unwrapped
        symmetry = u.symmetry
        g = symmetry.group.generators[0]
        goals = []
        for s in episode_seeds(
            streams.figure_goals(seed), 2 * pairs
        ):  # the task's own goal distribution, all quadrants
            env.reset(seed=int(s))
            goals.append(task.current_goal(u))
        goals, goals_other = np.asarray(goals[:pairs]), np.asarray(goals[pairs:])
        env.reset(seed=int(episode_seeds(streams.figure_starts(seed), 1)[0]))
        start = stack_obs([invariant_start(env)] * pairs)
    finally:
        env.close()
    goals_g = symmetry.xy_rep.apply(g, goals)
    z, z_g, z_other = (
        np.asarray(choose(task.with_goal(start, x))[1], np.float64) for x in (goals, goals_g, goals_other)
    )
    predicted = space.representation.apply(g, z)
    invariant = space.invariant_mask()

    def errors(b):
        err = np.abs(b - predicted)
        return {
            kind: float(err[:, mask].mean()) if mask.any() else None
            for kind, mask in (("invariant", invariant), ("equivariant", ~invariant))
        }

    return {
        "z": z,
        "z_g": z_g,
        "z_other": z_other,
        "predicted": predicted,
        "goals": goals,
        "goals_g": goals_g,
        "goals_other": goals_other,
        "invariant": invariant,
        "g": g,
        "mirrored": errors(z_g),
        "unrelated": errors(z_other),
    }


def plot_goal_pair_skills(data: dict, space, path: Path, title: str) -> None:
    """Two panels: the invariant coordinates of z(g·goal) against those of z(goal) (the diagonal: equal), and the
    equivariant ones against each other (for a coordinate that g maps to ±itself, the line z(g·goal) = ±z(goal):
    opposite for C2's flip; otherwise against ρ_Z(g) z(goal)); unrelated pairs in grey as the reference."""
    from gisd.evaluation.plots import plt, save_figure

    z, z_g, z_other, inv = data["z"], data["z_g"], data["z_other"], data["invariant"]
    diagonal = np.diag(space.representation(data["g"]))
    names = [r.name for r, sl in space.blocks for _ in range(sl.stop - sl.start)]
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 4.4), squeeze=False, gridspec_kw={"wspace": 0.3})
    markers = "os^Dv<>p"
    for ax, kind, mask in ((axes[0][0], "invariant", inv), (axes[0][1], "equivariant", ~inv)):
        mine = np.flatnonzero(mask)
        if not mine.size:
            ax.text(0.5, 0.5, f"no {kind} coordinates", ha="center", va="center", transform=ax.transAxes)
            ax.set_axis_off()
            continue
        for n, i in enumerate(mine):
            sign = diagonal[i] if abs(abs(diagonal[i]) - 1) < 1e-12 else None
            x = z[:, i] if sign is not None else data["predicted"][:, i]  # unrelated pairs share the first goal
            ax.scatter(
                x,
                z_other[:, i],
                s=9,
                color="0.7",
                marker=markers[n % len(markers)],
                lw=0,
                label="unrelated goals" if n == 0 else None,
            )
            colour = INVARIANT_COLOUR if kind == "invariant" else EQUIVARIANT_COLOUR
            ax.scatter(
                x,
                z_g[:, i],
                s=16,
                color=colour,
                marker=markers[n % len(markers)],
                edgecolor="k",
                lw=0.3,
                label=f"z{i} ({names[i]})" + ("" if sign is not None else ", x: ρ(g)·z"),
            )
        line = np.array([-1.05, 1.05])
        slopes = sorted({float(diagonal[i]) for i in mine if abs(abs(diagonal[i]) - 1) < 1e-12} or {1.0})
        for slope in slopes:
            ax.plot(line, slope * line, "k--", lw=0.8)
        err, ref = data["mirrored"][kind], data["unrelated"][kind]
        ax.set_title(
            f"{kind} coordinates: mean |z(g·goal) − ρ(g)z(goal)| = {err:.2g}\n(unrelated goal pairs: {ref:.2g})",
            fontsize=8,
        )
        ax.set_xlabel("z(goal)")
        ax.set_ylabel("z(g·goal)")
        ax.set_xlim(-1.05, 1.05)
        ax.set_ylim(-1.05, 1.05)
        ax.set_aspect("equal")
        ax.legend(fontsize=7, loc="upper left" if kind == "invariant" else "upper right", frameon=False)
    fig.suptitle(title, fontsize=9, y=1.02 + 0.03 * title.count("\n"))
    save_figure(fig, path)


def goal_pair_summary(data: dict) -> dict:
    """The measurement's numbers, for a JSON file: the mean errors and what they were measured on."""
    return {
        "pairs": int(len(data["z"])),
        "g": str(data["g"]),
        "mirrored": data["mirrored"],
        "unrelated": data["unrelated"],
    }


def goal_pair_figure(run: Downstream, pairs: int = 64, seed: int = 0) -> tuple[Path, dict]:
    """`goal_pair_skills` of a downstream run's deterministic π^h: fourier_pairs.png and fourier_pairs.json in
    its folder; returns the figure's path and the summary."""
    space = run.skills.space
    if space is None:
        raise UserError(
            f"the Fourier-skill figure needs GISD skills; {run.skills.path} is a {run.skills.config.algo} run"
        )
    if run.envs.symmetry is None or run.envs.symmetry.xy_rep is None:
        raise UserError(f"task {run.task.name} declares no action of its group on goal positions")
    data = goal_pair_skills(lambda o: run.agent.act(o, deterministic=True), run.task, space, pairs=pairs, seed=seed)
    summary = goal_pair_summary(data)
    path = run.out / "fourier_pairs.png"
    move = "mirror" if data["g"].flip else f"{360 * data['g'].rotation // space.group.n}° turn"
    title = (
        f"{run.task.name}: the first skill $\\pi^h$ picks for {summary['pairs']} goal pairs (goal, g·goal) from one "
        f"{space.group.name}-invariant start, g the {move} ({space.spec()} skills)"
    )
    plot_goal_pair_skills(data, space, path, title)
    ckpt.atomic_write_text(run.out / "fourier_pairs.json", json.dumps(summary, indent=2) + "\n")
    return path, summary
