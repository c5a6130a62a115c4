"""Figures: the trajectories of skills coloured by skill (`gisd.training.skill_plot`, which a run draws as it
trains), learning curves with standard error, φ, videos and orbit errors."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from gisd.runs.checkpoint import atomic_write_bytes
from gisd.training.skill_plot import plot_skills, plt, save_figure, skill_colours

__all__ = [
    "plot_curves",
    "plot_orbit_errors",
    "plot_phi",
    "plot_skills",
    "plt",
    "save_figure",
    "skill_colours",
    "write_trajectory_video",
]


def plot_curves(
    curves: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray | None]],
    path: Path,
    xlabel: str,
    ylabel: str,
    title: str = "",
    references: dict[str, float] | None = None,
) -> None:
    """curves: label -> (x, mean, standard error), shaded ± standard error; an SE of None draws no band.

    references: label -> a level drawn as a labelled horizontal line (a random policy's coverage).
    """
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, (x, mean, se) in curves.items():
        (line,) = ax.plot(x, mean, label=label)
        if se is not None:
            ax.fill_between(x, mean - se, mean + se, color=line.get_color(), alpha=0.25)
    for (label, level), style in zip((references or {}).items(), itertools.cycle(("--", ":", "-."))):
        ax.axhline(level, color="0.3", ls=style, lw=1.0, label=f"{label} ({level:.3g})")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend()
    save_figure(fig, path)


def _coordinate_pairs(dim: int, most: int = 3) -> list[tuple[int, int]]:
    """(0, 1), (2, 3), …; an odd last coordinate is paired with its predecessor."""
    pairs = [(i, i + 1) for i in range(0, dim - 1, 2)]
    if dim % 2 and dim > 1:
        pairs.append((dim - 2, dim - 1))
    return pairs[:most]


def plot_phi(phi: np.ndarray, z: np.ndarray, path: Path, title: str = "") -> None:
    """The latent trajectories φ(s_t) (skills, T+1, D), coloured by skill, one panel per coordinate pair.

    Arrows from the origin show each skill z on the same axes (scaled to the plot), so a METRA/GISD
    encoder whose trajectories follow their skills' directions is visible at a glance. D = 1 is drawn
    against the step.
    """
    phi, z = np.asarray(phi), np.asarray(z)
    colours = skill_colours(z)
    dim = phi.shape[-1]
    pairs = _coordinate_pairs(dim)
    fig, axes = plt.subplots(1, max(len(pairs), 1), figsize=(4.5 * max(len(pairs), 1), 4.5), squeeze=False)
    if dim == 1:
        ax = axes[0, 0]
        for traj, c in zip(phi, colours):
            ax.plot(traj[:, 0], color=c, lw=1.0)
        ax.set_xlabel("step t")
        ax.set_ylabel("φ₀(s_t)")
    for ax, (i, j) in zip(axes[0], pairs):
        for traj, c in zip(phi, colours):
            ax.plot(traj[:, i], traj[:, j], color=c, lw=1.0)
            ax.plot(traj[-1, i], traj[-1, j], "o", color=c, ms=3)
        reach = np.abs(phi[..., [i, j]]).max() or 1.0
        for zk, c in zip(z, colours):
            ax.annotate(
                "",
                xy=(0.9 * reach * zk[i], 0.9 * reach * zk[j]),
                xytext=(0, 0),
                arrowprops=dict(arrowstyle="-|>", color=c, lw=0.6, alpha=0.5),
            )
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(f"φ_{i}")
        ax.set_ylabel(f"φ_{j}")
        ax.grid(alpha=0.3)
    if dim > 2 * len(pairs) + (dim % 2):
        fig.text(0.5, 0.0, f"first {len(pairs)} coordinate pairs of D = {dim}", ha="center", fontsize=8)
    fig.suptitle(title, fontsize=9)
    save_figure(fig, path)


def write_trajectory_video(
    xy: np.ndarray, z: np.ndarray, path: Path, title: str = "", region=None, frames: int = 50, fps: int = 12
) -> None:
    """An animated GIF of the skills' (x, y) trajectories (skills, T+1, 2) drawn step by step."""
    import imageio.v3 as iio

    xy = np.asarray(xy)
    steps = xy.shape[1] - 1
    colours = skill_colours(z)
    lo, hi = xy.reshape(-1, 2).min(axis=0), xy.reshape(-1, 2).max(axis=0)
    if region is not None:
        lo, hi = np.minimum(lo, [region[0], region[2]]), np.maximum(hi, [region[1], region[3]])
    pad = 0.05 * float(max(hi - lo)) + 0.5
    fig, ax = plt.subplots(figsize=(4.5, 4.5), dpi=80)
    images = []
    for t in np.unique(np.linspace(0, steps, min(frames, steps + 1)).round().astype(int)):
        ax.clear()
        for traj, c in zip(xy, colours):
            ax.plot(traj[: t + 1, 0], traj[: t + 1, 1], color=c, lw=1.0)
            ax.plot(traj[t, 0], traj[t, 1], "o", color=c, ms=3)
        if region is not None:
            xmin, xmax, ymin, ymax = region
            ax.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], "k:", lw=0.8)
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal")
        ax.set_title(f"{title}\nstep {t}/{steps}", fontsize=8)
        fig.canvas.draw()
        images.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    plt.close(fig)
    data = iio.imwrite("<bytes>", np.stack(images), extension=".gif", duration=1000 / fps, loop=0)
    atomic_write_bytes(Path(path), lambda f: f.write(data))


def plot_orbit_errors(errors: dict[str, dict], path: Path, title: str = "") -> None:
    """Skill orbit consistency of several runs: label -> an `orbit_consistency` result (or its mean over seeds).

    Left: the scaled state error e_g(t) (mean over skills and g ≠ e, band up to the max), with each run's
    chaos reference dashed. Right: the same for the (x, y) position. Log scale; exact zeros are drawn at
    the float64 floor 1e-17 so that they stay visible.
    """
    floor = 1e-17
    panels = [
        ("state_error", "sensitivity_state", "scaled state error"),
        ("xy_error", "sensitivity_xy", "(x, y) error"),
    ]
    panels = [p for p in panels if any(f"{p[0]}_mean" in o for o in errors.values())]
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4), squeeze=False)
    for ax, (key, sens, ylabel) in zip(axes[0], panels):
        for label, o in errors.items():
            if f"{key}_mean" not in o:
                continue
            t = np.asarray(o["steps"])
            mean = np.maximum(np.asarray(o[f"{key}_mean"], dtype=float), floor)
            (line,) = ax.plot(t, mean, label=label)
            if f"{key}_max" in o:
                ax.fill_between(
                    t,
                    mean,
                    np.maximum(np.asarray(o[f"{key}_max"], dtype=float), floor),
                    color=line.get_color(),
                    alpha=0.15,
                )
            if f"{sens}_mean" in o:
                ax.plot(
                    t,
                    np.maximum(np.asarray(o[f"{sens}_mean"], dtype=float), floor),
                    "--",
                    color=line.get_color(),
                    lw=0.8,
                    label=f"{label}: s₀ + δ (chaos reference)",
                )
            if o.get("chaos_horizon") is not None and o["chaos_horizon"] < o["horizon"]:
                ax.axvline(o["chaos_horizon"], color=line.get_color(), ls=":", lw=0.8)
        ax.set_yscale("log")
        ax.set_xlabel("step t")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title or "rollout of (g·s₀, g·z) against g·(rollout of (s₀, z))", fontsize=9)
    save_figure(fig, path)
