"""The skill plot a run draws at each evaluation (skills.png): the trajectories of skills, coloured by skill."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gisd.runs.checkpoint import atomic_write_bytes  # noqa: E402


def skill_colours(z: np.ndarray) -> np.ndarray:
    """A colour per skill: hue from the angle of its first two coordinates, so nearby skills look alike."""
    z = np.asarray(z, dtype=np.float64)
    angle = np.arctan2(z[:, 1], z[:, 0]) if z.shape[1] >= 2 else np.sign(z[:, 0]) * np.pi / 2
    return plt.get_cmap("hsv")((angle + np.pi) / (2 * np.pi))


def save_figure(fig, path: Path) -> None:
    """The figure as a PNG at `path`, written atomically, and closed."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(Path(path), lambda f: f.write(buf.getvalue()))


def plot_skills(xy: np.ndarray, z: np.ndarray, path: Path, title: str = "", region=None, walls=None) -> None:
    """xy (skills, T+1, 2): one line per skill, coloured by the skill."""
    fig, ax = plt.subplots(figsize=(5, 5))
    for w in [] if walls is None else walls:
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
