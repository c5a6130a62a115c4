"""Skill videos of the robot itself: `gisd eval RUN --render` writes skills.mp4 and skills.gif.

    result = render_skills("runs/ant-gisd-seed0", skills=9, size=256)   # RUN/eval/skills.mp4, skills.gif

A tiled grid of K skills (default 9), each tile one rollout of the frozen policy (deterministic actions) from
the same start, labelled with its z. The skills are spread over the skill space: each next one is the draw,
of many from the policy's own skill distribution, farthest from those chosen (`spread_skills`). With `orbit`
(GISD) the tiles are one skill z and its images g·z for every g of the group, so that the symmetry is seen:
tile g moves as tile e turned by g.

How a tile is drawn depends on what the environment has:
* a MuJoCo model and data (`env.unwrapped.model`, `.data`: the Ant, the Quadruped, a user's MuJoCo env) are
  rendered with MuJoCo's own renderer, headless (MUJOCO_GL: EGL or OSMesa, set by `gisd.envs`;
  scripts/install-system-deps.sh installs both), from a camera that follows the robot, the trajectory drawn
  on the floor in the skill plot's colour (`gisd.training.skill_plot.skill_colours`);
* a point mass in a plane (the arena and the mazes: a coverage region and no model) is its 2-D picture: walls,
  the trajectory so far and the point;
* any other environment whose `render()` gives an RGB array (render_mode="rgb_array") is shown as it renders.
Shadows and reflections are off: on a CPU's software OpenGL they cost three quarters of a frame's time.

The video is written through ffmpeg (imageio-ffmpeg's, the `video` extra, or one on the PATH); without
ffmpeg only the GIF (every other frame, tiles at half size) is written, and the result says so.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np

from gisd.envs import declared, make
from gisd.errors import UserError
from gisd.evaluation.spaces import check_same_spaces, spaces_of
from gisd.runs import checkpoint as ckpt

DEFAULT_SKILLS = 9
DEFAULT_SIZE = 256
CANDIDATES = 256
"""Draws per chosen skill that `spread_skills` spreads its picks over."""
KMEANS_ROUNDS = 30
LABEL_HEIGHT = 16


def spread_skills(sample, k: int, seed: int = 0) -> np.ndarray:
    """k skills (k, D) spread over the skill space: k-means on the sphere over k·CANDIDATES draws of the
    policy's own skills, `sample(n, seed)`, from farthest-point picks (for D = 2, evenly spaced angles)."""
    pool = np.asarray(sample(k * CANDIDATES, seed), dtype=np.float64)
    radius = float(np.median(np.linalg.norm(pool, axis=1)))
    chosen, gap = [0], np.linalg.norm(pool - pool[0], axis=1)
    for _ in range(k - 1):
        chosen.append(int(np.argmax(gap)))
        gap = np.minimum(gap, np.linalg.norm(pool - pool[chosen[-1]], axis=1))
    centres = pool[chosen]
    for _ in range(KMEANS_ROUNDS):
        nearest = np.argmax(pool @ centres.T, axis=1)
        for j in range(k):
            mean = pool[nearest == j].mean(axis=0) if (nearest == j).any() else centres[j]
            centres[j] = radius * mean / max(np.linalg.norm(mean), 1e-12)
    return centres.astype(np.float32)


def orbit_of_skill(cfg, symmetry, sample, seed: int = 0) -> tuple[np.ndarray, list[str]]:
    """One skill z and its images ρ_Z(g) z, one per group element (identity first), with their labels."""
    from gisd.agents.methods import skill_space

    space = skill_space(cfg, symmetry)
    if space is None or symmetry is None:
        raise UserError(f"--render --orbit: {cfg.algo} skills carry no group action (GISD's do)")
    z = spread_skills(sample, 1, seed)[0].astype(np.float64)
    elements = symmetry.group.elements
    images = [space.representation.apply(g, z) for g in elements]
    return np.stack(images).astype(np.float32), [f"{g!r}·z" for g in elements]


def skill_label(z: np.ndarray) -> str:
    shown = ", ".join(f"{v:+.2f}" for v in z[:4])
    return f"z = ({shown}{', …' if len(z) > 4 else ''})"


def render_skills(
    run_dir, *, skills: int = DEFAULT_SKILLS, size: int = DEFAULT_SIZE, orbit: bool = False, seed: int | None = None,
    env_name: str | None = None, out_dir=None, device: str = "cpu",
) -> dict:  # fmt: skip
    """Render K skills of a run's newest checkpoint into `out_dir` (default RUN/eval): skills.mp4 (where
    ffmpeg is found) and skills.gif. :returns: what render.json holds: files, skills, frames, seconds."""
    from gisd.evaluation.evaluate import load_run_state
    from gisd.training.skill_plot import skill_colours

    if size < 32:
        raise UserError(f"--size must be >= 32 pixels, got {size}")
    loaded = load_run_state(run_dir, device)
    agent, cfg = loaded.agent, loaded.cfg
    seed, env_name = cfg.seed if seed is None else seed, env_name or cfg.env
    check_same_spaces(cfg.env, env_name)

    def sample(n: int, s: int) -> np.ndarray:
        return agent.sample_skills(n, np.random.default_rng(s))

    if orbit:
        z, labels = orbit_of_skill(cfg, spaces_of(cfg.env)[2], sample, seed)
    else:
        z = spread_skills(sample, skills, seed)
        labels = [skill_label(s) for s in z]
    out = Path(out_dir) if out_dir is not None else Path(run_dir) / "eval"
    result = {"run": str(run_dir), "env": env_name, "skills": [s.tolist() for s in z], "labels": labels}
    start = time.perf_counter()
    with VideoWriter(out, frame_rate(env_name)) as video:
        for tiles in rollout_tiles(agent, env_name, z, skill_colours(z)[:, :3], size, seed):
            video.add(grid(tiles, labels))
    result.update(frames=video.frames, size=size, seconds=round(time.perf_counter() - start, 1), files=video.files)
    if video.note:
        result["note"] = video.note
    ckpt.atomic_write_text(out / "render.json", json.dumps(result, indent=1) + "\n")
    result["out"] = str(out)
    return result


def frame_rate(env_name: str) -> int:
    """The environment's real-time frame rate where it says (render_fps), else 20 (the Ant's 0.05 s steps)."""
    env = make(env_name)
    try:
        return int(env.unwrapped.metadata.get("render_fps") or 20)
    finally:
        env.close()


def rollout_tiles(agent, env_name: str, z: np.ndarray, colours: np.ndarray, size: int, seed: int):
    """Each step's tiles, (K, size, size, 3) uint8, of the skills z rolled out side by side (a generator)."""
    envs, painter = open_tiles(env_name, len(z), size)
    try:
        obs, infos = zip(*(e.reset(seed=seed) for e in envs))
        trails = [[position(e, info)] for e, info in zip(envs, infos)]
        yield painter.paint(trails, colours)
        for _ in range(envs[0].spec.max_episode_steps or 200):
            actions = agent.act(np.stack(obs), z, deterministic=True)
            obs, infos = zip(*((o, i) for o, _, _, _, i in (e.step(a) for e, a in zip(envs, actions))))
            for e, trail, info in zip(envs, trails, infos):
                trail.append(position(e, info))
            yield painter.paint(trails, colours)
    finally:
        painter.close()
        for e in envs:
            e.close()


def position(env, info: dict) -> np.ndarray:
    """(x, y) of the robot: the environment's info["xy"], else the tracked MuJoCo body's."""
    from gisd.evaluation.render_painters import ROOT_BODY

    if "xy" in info:
        return np.asarray(info["xy"], dtype=np.float64)[:2]
    data = getattr(env.unwrapped, "data", None)
    return np.asarray(data.xpos[ROOT_BODY][:2] if data is not None else (0.0, 0.0), dtype=np.float64)


def open_tiles(env_name: str, k: int, size: int) -> tuple[list, object]:
    """k copies of the environment and the painter of their tiles; UserError saying why where none can be had."""
    from gisd.evaluation.render_painters import MujocoPainter, PlanarPainter, RgbPainter, is_mujoco

    envs = [make(env_name) for _ in range(k)]
    if is_mujoco(envs[0].unwrapped):
        return envs, MujocoPainter(envs, size)
    region = declared(env_name, "coverage_region")
    if region is not None:
        return envs, PlanarPainter(size, region, declared(env_name, "walls"))
    for e in envs:
        e.close()
    try:
        envs = [make(env_name, render_mode="rgb_array") for _ in range(k)]
    except (TypeError, ValueError, AttributeError) as exc:
        raise UserError(
            f"--render: {env_name} cannot be rendered: it has no MuJoCo model (env.unwrapped.model and .data), "
            f"no 2-D picture (a coverage region) and takes no render_mode='rgb_array' ({exc})"
        ) from None
    return envs, RgbPainter(envs, size)


def grid(tiles: np.ndarray, labels: list[str]) -> np.ndarray:
    """The tiles (K, S, S, 3) in a near-square grid, each with its label in a strip above it."""
    from PIL import Image, ImageDraw

    k, s = len(tiles), tiles.shape[1]
    cols = int(np.ceil(np.sqrt(k)))
    rows = int(np.ceil(k / cols))
    cell = s + LABEL_HEIGHT
    canvas = Image.new("RGB", (cols * s, rows * cell), "white")
    draw = ImageDraw.Draw(canvas)
    for i, (tile, label) in enumerate(zip(tiles, labels)):
        x, y = (i % cols) * s, (i // cols) * cell
        canvas.paste(Image.fromarray(tile), (x, y + LABEL_HEIGHT))
        draw.text((x + 4, y + 2), label, fill="black")
    return np.asarray(canvas)


def find_ffmpeg() -> str | None:
    """imageio-ffmpeg's ffmpeg (the `video` extra), else one on the PATH, else None."""
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return shutil.which("ffmpeg")


class VideoWriter:
    """skills.mp4 (H.264 through an ffmpeg pipe, where ffmpeg is found) and skills.gif (every other frame, at
    half size) in `out`, frame by frame; `files` names what was written, `note` says when the MP4 was not."""

    def __init__(self, out: Path, fps: int):
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot write to {out}: {exc.strerror or exc}") from None
        self.out, self.fps, self.frames, self.files, self.note = out, fps, 0, {}, None
        self.ffmpeg, self.gif, self.pipe = find_ffmpeg(), [], None
        if self.ffmpeg is None:
            self.note = "no ffmpeg (pip install 'gisd[video]'): skills.gif only"

    def __enter__(self):
        return self

    def add(self, frame: np.ndarray) -> None:
        from PIL import Image

        h, w = frame.shape[0] - frame.shape[0] % 2, frame.shape[1] - frame.shape[1] % 2  # yuv420p: even sides
        if self.ffmpeg is not None and self.pipe is None:
            command = [self.ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24"]
            command += ["-s", f"{w}x{h}", "-r", str(self.fps), "-i", "-", "-c:v", "libx264", "-pix_fmt", "yuv420p"]
            self.pipe = subprocess.Popen(
                [*command, str(self.out / "skills.mp4")], stdin=subprocess.PIPE, stderr=subprocess.PIPE
            )
        if self.pipe is not None:
            self.pipe.stdin.write(np.ascontiguousarray(frame[:h, :w]).tobytes())
        if self.frames % 2 == 0:
            self.gif.append(np.asarray(Image.fromarray(frame).resize((w // 2, h // 2), Image.BILINEAR)))
        self.frames += 1

    def __exit__(self, kind, exc, tb) -> None:
        import imageio.v2 as imageio

        if self.pipe is not None:
            _, err = self.pipe.communicate()
            if self.pipe.returncode != 0 and kind is None:
                raise UserError(
                    f"ffmpeg could not write {self.out / 'skills.mp4'}: {err.decode(errors='replace').strip()[:200]}"
                )
            self.files["video"] = "skills.mp4"
        if kind is None:
            with ckpt.writing(self.out / "skills.gif"):
                imageio.mimsave(self.out / "skills.gif", self.gif, duration=2000 / self.fps, loop=0)
            self.files["gif"] = "skills.gif"
