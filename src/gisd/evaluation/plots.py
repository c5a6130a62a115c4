"""Figures: the trajectories of skills coloured by skill, and learning curves with standard error."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gisd.training.checkpoint import atomic_write_bytes  # noqa: E402


def skill_colours(z: np.ndarray) -> np.ndarray:
    """A colour per skill: hue from the angle of its first two coordinates, so nearby skills look alike."""
    z = np.asarray(z, dtype=np.float64)
    angle = np.arctan2(z[:, 1], z[:, 0]) if z.shape[1] >= 2 else np.sign(z[:, 0]) * np.pi / 2
    return plt.get_cmap("hsv")((angle + np.pi) / (2 * np.pi))


def save_figure(fig, path: Path) -> None:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(Path(path), lambda f: f.write(buf.getvalue()))


def plot_skills(xy: np.ndarray, z: np.ndarray, path: Path, title: str = "", region=None, walls=None) -> None:
    """xy (skills, T+1, 2): one line per skill, coloured by the skill."""
    fig, ax = plt.subplots(figsize=(5, 5))
    for w in walls or []:
        (x0, x1, y0, y1) = w
        ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, color="0.8", zorder=0))
    for traj, c in zip(xy, skill_colours(z)):
        ax.plot(traj[:, 0], traj[:, 1], color=c, lw=1.2)
        ax.plot(traj[-1, 0], traj[-1, 1], "o", color=c, ms=3)
    if region is not None:
        xmin, xmax, ymin, ymax = region
        ax.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], "k:", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(title, fontsize=9)
    save_figure(fig, path)


def plot_curves(curves: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]], path: Path, xlabel: str, ylabel: str,
                title: str = "") -> None:
    """curves: label -> (x, mean, standard error); shaded ± standard error."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, (x, mean, se) in curves.items():
        (line,) = ax.plot(x, mean, label=label)
        ax.fill_between(x, mean - se, mean + se, color=line.get_color(), alpha=0.25)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend()
    save_figure(fig, path)
