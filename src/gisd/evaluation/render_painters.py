"""The tiles of a skill video (`gisd.evaluation.render`), one painter per kind of environment: MuJoCo's own
renderer, the 2-D picture of a point mass in a plane, or an environment's own `render()`.

Each painter's `paint(trails, colours)` gives the step's tiles (K, size, size, 3) uint8 for the K rollouts,
`trails` their (x, y) positions so far and `colours` their skills' RGB in [0, 1].
"""

from __future__ import annotations

import os
import weakref

import numpy as np

from gisd.errors import UserError

ROOT_BODY = 1
"""The body the camera follows: the first after MuJoCo's world body, a robot's root (the Ant's, Quadruped's torso)."""
TRAIL_WIDTH = 0.05
"""Half the width of the trajectory drawn on the floor, in the model's length unit (metres)."""
TRAIL_HEIGHT = 0.02
"""Its height above z = 0, so that the floor does not hide it."""
CAMERA_DISTANCE = 2.5
"""The camera's distance from the followed body, in multiples of the robot's size (its geoms' bounding radius)."""


def is_mujoco(env) -> bool:
    import mujoco

    return isinstance(getattr(env, "model", None), mujoco.MjModel) and isinstance(
        getattr(env, "data", None), mujoco.MjData
    )


class MujocoPainter:
    """MuJoCo's renderer, headless, with a GL context of its own for the backend MUJOCO_GL names (as the
    Quadruped's camera has: it works even where MuJoCo was imported before `gisd.envs` chose the backend), one
    scene per rollout, from a camera that follows the robot's root body at 45° from above, the trajectory on
    the floor as capsules in the skill's colour."""

    def __init__(self, envs: list, size: int):
        import mujoco

        from gisd.envs.quadruped.rendering import free_gl, gl_context_class

        self.mujoco, self.envs, self.size = mujoco, [e.unwrapped for e in envs], size
        model = self.envs[0].model
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, size)  # the offscreen buffer holds a tile
        model.vis.global_.offheight = max(model.vis.global_.offheight, size)
        try:
            self.gl = gl_context_class()(size, size)
            self.gl.make_current()
            self.context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        except Exception as exc:  # no GL library, no display, a context the driver refuses: all say why
            raise UserError(
                f"--render: MuJoCo cannot open a headless OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}: "
                f"{exc}); bash scripts/install-system-deps.sh installs EGL and OSMesa"
            ) from None
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)
        self.free = weakref.finalize(self, free_gl, self.gl, self.context)  # before the GL bindings unload
        self.scene = mujoco.MjvScene(model, maxgeom=model.ngeom + 4096)
        self.option, self.rect = mujoco.MjvOption(), mujoco.MjrRect(0, 0, size, size)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.camera.trackbodyid = ROOT_BODY
        self.camera.distance = CAMERA_DISTANCE * robot_size(model)
        self.camera.elevation, self.camera.azimuth = -45.0, 90.0

    def paint(self, trails: list, colours: np.ndarray) -> np.ndarray:
        self.gl.make_current()
        return np.stack([self._tile(env, trail, c) for env, trail, c in zip(self.envs, trails, colours)])

    def _tile(self, env, trail: list, colour: np.ndarray) -> np.ndarray:
        mj, scene = self.mujoco, self.scene
        mj.mjv_updateScene(env.model, env.data, self.option, None, self.camera, mj.mjtCatBit.mjCAT_ALL, scene)
        for flag in (mj.mjtRndFlag.mjRND_SHADOW, mj.mjtRndFlag.mjRND_REFLECTION):
            scene.flags[flag] = 0  # three quarters of a software-rendered frame's time
        rgba = np.array([*colour, 1.0], dtype=np.float32)
        for a, b in zip(trail[:-1], trail[1:]):
            if scene.ngeom >= scene.maxgeom:
                break
            geom = scene.geoms[scene.ngeom]
            mj.mjv_initGeom(geom, mj.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
            mj.mjv_connector(geom, mj.mjtGeom.mjGEOM_CAPSULE, TRAIL_WIDTH, [*a, TRAIL_HEIGHT], [*b, TRAIL_HEIGHT])
            scene.ngeom += 1
        mj.mjr_render(self.rect, scene, self.context)
        pixels = np.empty((self.size, self.size, 3), dtype=np.uint8)
        mj.mjr_readPixels(pixels, None, self.rect, self.context)
        return pixels[::-1]  # rows run bottom-up in OpenGL

    def close(self) -> None:
        self.free()


def robot_size(model) -> float:
    """The radius of the robot's geoms about its root body (the floor plane left out), at least 0.5."""
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    body = model.geom_bodyid
    on_robot = (body != 0) & (model.geom_type != mujoco.mjtGeom.mjGEOM_PLANE)
    if not on_robot.any():
        return 1.0
    reach = np.linalg.norm(data.geom_xpos[on_robot] - data.xpos[ROOT_BODY], axis=1) + model.geom_rbound[on_robot]
    return max(float(reach.max()), 0.5)


class PlanarPainter:
    """The 2-D picture of a point mass in a plane: the region's frame, the walls in grey, the trajectory so far
    in the skill's colour, the point as a dot (numpy rasterisation: a frame costs microseconds, not a figure)."""

    def __init__(self, size: int, region, walls):
        x0, x1, y0, y1 = (float(v) for v in region)
        margin = 0.04 * max(x1 - x0, y1 - y0)
        self.x0, self.y1 = x0 - margin, y1 + margin
        self.scale = (size - 1) / (max(x1 - x0, y1 - y0) + 2 * margin)
        self.size = size
        base = np.full((size, size, 3), 255, dtype=np.uint8)
        for wx0, wx1, wy0, wy1 in [] if walls is None else np.asarray(walls, dtype=np.float64):
            (c0, r0), (c1, r1) = self.pixel(np.array([wx0, wy1])), self.pixel(np.array([wx1, wy0]))
            base[max(r0, 0) : r1 + 1, max(c0, 0) : c1 + 1] = 200
        (c0, r0), (c1, r1) = self.pixel(np.array([x0, y1])), self.pixel(np.array([x1, y0]))
        base[[r0, r1], c0 : c1 + 1] = 0
        base[r0 : r1 + 1, [c0, c1]] = 0
        self.base = base

    def pixel(self, xy: np.ndarray) -> tuple[int, int]:
        """(column, row) of a point; rows grow downwards, so y is flipped."""
        c, r = (xy[..., 0] - self.x0) * self.scale, (self.y1 - xy[..., 1]) * self.scale
        return np.rint(c).astype(int), np.rint(r).astype(int)

    def paint(self, trails: list, colours: np.ndarray) -> np.ndarray:
        tiles = np.repeat(self.base[None], len(trails), axis=0)
        for tile, trail, colour in zip(tiles, trails, colours):
            points = np.asarray(trail)
            rgb = (255 * np.asarray(colour)).astype(np.uint8)
            if len(points) > 1:  # each segment sampled at about a pixel's spacing
                steps = np.linspace(0, 1, 2 + int(self.scale * np.abs(np.diff(points, axis=0)).max()))
                dense = (points[:-1, None] + steps[None, :, None] * np.diff(points, axis=0)[:, None]).reshape(-1, 2)
                self._dots(tile, dense, rgb, radius=0)
            self._dots(tile, points[-1:], np.zeros(3, dtype=np.uint8), radius=max(2, self.size // 64))
        return tiles

    def close(self) -> None:
        """Nothing to release: the picture is numpy's."""

    def _dots(self, tile: np.ndarray, xy: np.ndarray, rgb: np.ndarray, radius: int) -> None:
        c, r = self.pixel(xy)
        for dr in range(-radius, radius + 1):
            for dc in range(-radius, radius + 1):
                if dr * dr + dc * dc <= radius * radius:
                    keep = (r + dr >= 0) & (r + dr < self.size) & (c + dc >= 0) & (c + dc < self.size)
                    tile[(r + dr)[keep], (c + dc)[keep]] = rgb


class RgbPainter:
    """The rollouts' own `render()` (made with render_mode="rgb_array"), resized to the tile. No floor trail:
    nothing says where such an environment's floor is."""

    def __init__(self, envs: list, size: int):
        self.envs, self.size = envs, size

    def paint(self, trails: list, colours: np.ndarray) -> np.ndarray:
        from PIL import Image

        tiles = []
        for env in self.envs:
            frame = env.render()
            if not isinstance(frame, np.ndarray) or frame.ndim != 3:
                raise UserError(f"--render: {env.spec.id}'s render() gives no RGB image (got {type(frame).__name__})")
            image = Image.fromarray(np.asarray(frame[..., :3], dtype=np.uint8)).resize((self.size, self.size))
            tiles.append(np.asarray(image))
        return np.stack(tiles)

    def close(self) -> None:
        """The environments are the rollouts', closed with them."""
