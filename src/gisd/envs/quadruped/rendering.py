"""Headless rendering of the Quadruped's mirror-plane camera, antialiased in a way that commutes with the flip.

If MUJOCO_GL is unset when this module is imported (with `gisd.envs`, before MuJoCo loads), it is set to
"egl" on a machine with an NVIDIA GPU, else to "osmesa" (software) when libOSMesa is installed, else to
"egl" (Mesa's llvmpipe); `scripts/install-system-deps.sh` installs both libraries. `MirrorCamera` makes its
own GL context for that backend, so it works even when MuJoCo was imported earlier with another default.

Shadows and multisampling are off because neither is mirror-symmetric; 2×2 supersampling antialiases
instead. What remains is rasterisation at sub-pixel edges: the rendered mirror image differs from the
flipped image by a mean of ~0.08/255 per pixel and at most a quarter of an edge's contrast in a few
isolated pixels (`PIXEL_TOL`), against a mean of ~3/255 for the (x, y) floor near the origin.
"""

from __future__ import annotations

import ctypes.util
import os
import sys
import weakref

import numpy as np

from gisd.envs.quadruped.model import CAMERA, IMAGE_SIZE, SUPERSAMPLE
from gisd.envs.spec import lazy_import

mujoco = lazy_import("mujoco")  # loaded with the first model: importing gisd.envs stays light

# One of a pixel's four samples may fall on the other side of an edge in the mirror image: at most a
# quarter of the full contrast. The symmetry checker's observation tolerance for the pixel envs.
PIXEL_TOL = 64.0
PIXEL_MEAN_TOL = 1.0  # mean error per pixel (of 255): ~0.08 measured; an (x, y) floor gives 2-3, unrelabelled legs 4+


def _default_gl_backend() -> str | None:
    """An installed headless OpenGL backend: EGL with an NVIDIA GPU, else OSMesa, else EGL (Mesa llvmpipe)."""
    gpu = os.path.exists("/proc/driver/nvidia/version")
    order = ("egl", "osmesa") if gpu else ("osmesa", "egl")
    library = {"egl": "EGL", "osmesa": "OSMesa"}
    return next((b for b in order if ctypes.util.find_library(library[b])), None)


if "MUJOCO_GL" not in os.environ:
    # Set before MuJoCo loads (gisd.envs imports it lazily), so that other environments' renderers in this
    # process are headless too.
    _backend = _default_gl_backend()
    if _backend:
        os.environ["MUJOCO_GL"] = _backend


def gl_context_class():
    """The GLContext class for the headless backend (PyOpenGL's platform, once chosen, wins)."""
    backend = (os.environ.get("PYOPENGL_PLATFORM") or os.environ.get("MUJOCO_GL") or "").lower()
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        from mujoco.glfw import GLContext
    return GLContext


class MirrorCamera:
    """Renders the `mirror` camera into (size, size, 3) uint8 images with its own GL context.

    Each pixel is the mean of a 2×2 block rendered without multisampling: the block's sample positions
    are symmetric about the pixel centre, so antialiasing commutes with the left-right flip.
    """

    def __init__(self, model: mujoco.MjModel, size: int = IMAGE_SIZE, camera: str = CAMERA):
        full = size * SUPERSAMPLE
        self._gl = gl_context_class()(full, full)
        self._gl.make_current()
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._scene = mujoco.MjvScene(model, maxgeom=1000)
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = model.camera(camera).id
        self._rect = mujoco.MjrRect(0, 0, full, full)
        self._pixels = np.empty((full, full, 3), dtype=np.uint8)
        self._model = model
        self.size = size
        # Free the GL context at close(), garbage collection or exit, before the GL bindings unload.
        self._free = weakref.finalize(self, free_gl, self._gl, self._context)

    def render(self, data: mujoco.MjData) -> np.ndarray:
        self._gl.make_current()
        mujoco.mjv_updateScene(
            self._model, data, self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
        mujoco.mjr_render(self._rect, self._scene, self._context)
        mujoco.mjr_readPixels(self._pixels, None, self._rect, self._context)
        n, k = self.size, SUPERSAMPLE
        blocks = (
            self._pixels[::-1].reshape(n, k, n, k, 3).sum(axis=(1, 3), dtype=np.uint16)
        )  # rows run bottom-up in OpenGL
        return ((blocks + k * k // 2) // (k * k)).astype(np.uint8)

    def close(self) -> None:
        self._free()


def free_gl(gl, context: mujoco.MjrContext) -> None:
    egl = sys.modules.get("mujoco.egl")
    if egl is not None and isinstance(gl, egl.GLContext) and egl.EGL_DISPLAY is None:
        return  # MuJoCo terminated its EGL display at exit, and every context with it
    gl.make_current()
    context.free()
    gl.free()
