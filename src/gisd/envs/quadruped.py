"""dm_control's Quadruped, seen in pixels from its own mirror plane: symmetric under C2 = {e, s}.

Model: the suite's `quadruped.xml` (timestep 0.005 s) without walls, ball, terrain and rangefinders
(`dm_control.suite.quadruped.make_model`), changed in code where the symmetry needs it:

* the floor is one procedurally generated texture whose colour depends on the distance from the origin
  only (with a checkerboard of 1 m cells centred on the integer points, so motion shows), so it is
  mirror-symmetric about y = 0; METRA colours it by (x, y), which the mirror does not preserve
  (`floor="xy"` builds that variant, for comparison);
* the camera `mirror` sits on the torso's mirror plane y = 0, behind and above it, looking along +x and
  tracking the centre of mass with a fixed orientation: the mirror image of a scene is then the scene of
  the mirrored state seen from the mirrored camera, i.e. the same image flipped left to right;
* the skybox loses its random stars, the light its shadows and the offscreen buffer its multisampling
  (none of them is mirror-symmetric; see the rendering notes below).

Control: dm_control's control step is 4 physics steps (0.02 s); with METRA's action repeat 2 one env step
is 8 physics steps (0.04 s), 200 steps an episode (set by the registration), no termination, reward 0.
The 12 actions lie in [-1, 1] and map affinely onto each actuator's `ctrlrange` (as URLB/METRA's action
scaling does); out-of-range actions are clipped, NaN or infinite ones raise ValueError.
Every episode starts upright at the origin facing +x, the 16 leg joints offset by U(-0.1, 0.1) rad, at
the lowest height without contacts (dm_control's search in 1 cm steps); that distribution is invariant
under the mirror because the pose facing +x is its own mirror image and i.i.d. symmetric joint noise is
invariant under every signed permutation. (dm_control's tasks draw a uniformly random orientation, also
invariant, but mostly upside down or sideways; METRA starts facing +x.)

The symmetry s is the sagittal mirror y → -y followed by relabelling left ↔ right legs. It is derived
from the model (`sagittal_mirror`) rather than written down, and checked there:

* free joint: (x, y, z) → (x, -y, z); the quaternion (w, x, y, z) → (w, -x, y, -z) (conjugation by
  the mirror, whose rotation axis is a pseudo-vector: n → -M n); linear velocity (world frame)
  (vx, vy, vz) → (vx, -vy, vz); angular velocity (body frame) (wx, wy, wz) → (-wx, wy, -wz);
* a hinge joint maps to its partner (left ↔ right) with the sign that carries the mirrored joint axis
  -M a onto the partner's axis: -1 for the yaw joints, +1 for pitch, knee and ankle;
* an actuator maps to its partner with the sign its length takes under the mirrored configuration:
  -1 for the yaw actuators, +1 for the lift and extend tendons; the actuators' first-order filter
  state (`act`) moves with them.

Observations: `QuadrupedEnv` returns the last 3 rendered 64×64 RGB frames, channel-first as (9, 64, 64)
uint8 (oldest frame first); s acts on them by flipping the width (last) axis. `QuadrupedStateEnv` has the
same dynamics and returns qpos ⊕ qvel (45 numbers), on which s is a signed permutation.
`QuadrupedGoalEnv` adds a goal: {"pixels": (9, 64, 64), "goal": (x, y)}, reward 1 per step within 1.5 of it;
`QuadrupedStateGoalEnv` is the same task on the state observation, qpos ⊕ qvel ⊕ goal (47 numbers).

Rendering is headless: if MUJOCO_GL is unset when this module is imported, it is set to "egl" on a
machine with an NVIDIA GPU, else to "osmesa" (software) when libOSMesa is installed, else to "egl" (Mesa's
llvmpipe); `scripts/install-system-deps.sh` installs both libraries. `MirrorCamera` makes its own GL
context for that backend, so it works even when MuJoCo was imported earlier with another default.
Shadows and multisampling are off because neither is mirror-symmetric; 2×2 supersampling antialiases
instead. What remains is rasterisation at sub-pixel edges: the rendered mirror image differs from the
flipped image by a mean of ~0.08/255 per pixel and at most a quarter of an edge's contrast in a few
isolated pixels (`PIXEL_TOL`), against a mean of ~3/255 for the (x, y) floor near the origin.
"""

from __future__ import annotations

import ctypes.util
import functools
import os
import re
import sys
import weakref


def _default_gl_backend() -> str | None:
    """An installed headless OpenGL backend: EGL with an NVIDIA GPU, else OSMesa, else EGL (Mesa llvmpipe)."""
    gpu = os.path.exists("/proc/driver/nvidia/version")
    order = ("egl", "osmesa") if gpu else ("osmesa", "egl")
    library = {"egl": "EGL", "osmesa": "OSMesa"}
    return next((b for b in order if ctypes.util.find_library(library[b])), None)


if "MUJOCO_GL" not in os.environ and _default_gl_backend():
    # Set before MuJoCo is imported, so that other environments' renderers in this process are headless too.
    os.environ["MUJOCO_GL"] = _default_gl_backend()

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from dm_control.suite import common as dmc_common  # noqa: E402
from dm_control.suite import quadruped as dmc_quadruped  # noqa: E402
from lxml import etree  # noqa: E402

from gisd.envs.symmetry import Symmetry  # noqa: E402
from gisd.groups import DihedralGroup, GroupElement, Representation, signed_permutation_representation  # noqa: E402

C2 = DihedralGroup(1)
SKILL_IRREPS = "trivial,flip,trivial,flip"  # the paper's 4-D skills: two (invariant, sign-flip) pairs
CONTROL_SUBSTEPS = 4  # dm_control's control timestep 0.02 s over the physics timestep 0.005 s
ACTION_REPEAT = 2
EPISODE_STEPS = 200
IMAGE_SIZE = 64
FRAME_STACK = 3
SUPERSAMPLE = 2  # render at 128×128 and average 2×2 blocks: antialiasing that keeps the mirror exact
RESET_JOINT_NOISE = 0.1  # hinge joints + U(-0.1, 0.1) rad

FLOOR_HALF_SIZE = 32.0  # m; the view reaches ~6 m ahead of the torso, so the floor fills it while |x| < 26
FLOOR_TEXELS = 2048  # 3 cm per texel
FLOOR_RADIUS = 16.0  # m; the colour ramp saturates at this distance from the origin
CAMERA = "mirror"
# 2.6 m behind and 1.8 m above the centre of mass, looking 40° down along +x; image right is world -y.
CAMERA_POS = "-2.6 0 1.8"
CAMERA_XYAXES = "0 -1 0 .643 0 .766"

# One of a pixel's four samples may fall on the other side of an edge in the mirror image: at most a
# quarter of the full contrast. The symmetry checker's observation tolerance for the pixel envs.
PIXEL_TOL = 64.0
PIXEL_MEAN_TOL = 1.0  # mean error per pixel (of 255): ~0.08 measured; an (x, y) floor gives 2-3, unrelabelled legs 4+

GOAL_RANGE = 7.5
GOAL_RADIUS = 1.5

MIRROR_XY = np.diag([1.0, -1.0, 1.0])  # M: the world mirror y → -y


# ---------------------------------------------------------------------------------------- the model
@functools.lru_cache(maxsize=2)
def floor_texture(kind: str = "radial", texels: int = FLOOR_TEXELS, half_size: float = FLOOR_HALF_SIZE) -> np.ndarray:
    """The floor's image (texels, texels, 3) uint8 over [-half_size, half_size]², at texel centres (read-only).

    "radial": hue running from yellow-green at the origin through blue to red at FLOOR_RADIUS (skipping
    the robot's orange), a function of √(x² + y²) alone; "xy": METRA's kind, red growing with x and
    green with y. Both carry the same checkerboard of 1 m cells centred on the integer points (their
    borders at ±0.5, ±1.5, …: symmetric about both axes, and never on a texel centre, so rounding cannot
    break the symmetry).
    """
    c = (np.arange(texels) + 0.5) * (2 * half_size / texels) - half_size  # exactly antisymmetric for texels = 2^k
    x, y = c[None, :].astype(np.float32), c[:, None].astype(np.float32)
    checker = ((np.rint(x) + np.rint(y)) % 2).astype(np.intp)
    shades = np.array([0.85, 0.65])
    if kind == "radial":
        radii = np.linspace(0.0, FLOOR_RADIUS, 1024)
        palette = shades[:, None, None] * _hsv_to_rgb(0.2 + 0.75 * radii / FLOOR_RADIUS, saturation=0.65)
        ring = np.minimum(np.rint(np.hypot(x, y) * ((radii.size - 1) / FLOOR_RADIUS)), radii.size - 1).astype(np.intp)
        image = np.round(255 * palette).astype(np.uint8)[checker, ring]
    elif kind == "xy":

        def ramp(u):
            return np.clip(0.5 + 0.5 * u / FLOOR_RADIUS, 0.0, 1.0)

        rgb = np.stack(np.broadcast_arrays(ramp(x), ramp(y), np.float32(0.4)), axis=-1)
        image = np.round(255 * rgb * shades[checker][..., None]).astype(np.uint8)
    else:
        raise ValueError(f"floor must be 'radial' or 'xy', got {kind!r}")
    image.flags.writeable = False
    return image


def _hsv_to_rgb(hue: np.ndarray, saturation: float) -> np.ndarray:
    """Fully bright colours of the given hues, (..., 3) in [0, 1]."""
    h6 = hue[..., None] * 6.0 + np.array([5.0, 3.0, 1.0])
    k = h6 % 6
    return 1 - saturation * np.clip(np.minimum(k, 4 - k), 0.0, 1.0)


def build_model(floor: str = "radial") -> mujoco.MjModel:
    """The suite's quadruped on a `floor_texture(floor)` floor, with the mirror-plane camera `mirror`."""
    mjcf = etree.fromstring(dmc_quadruped.make_model(floor_size=FLOOR_HALF_SIZE))
    for texture in mjcf.iter("texture"):
        if texture.get("type") == "skybox":
            texture.attrib.update(mark="none", width="64", height="64")  # barely visible: keep it small
    # The shadow map's sampling pattern is not mirror-symmetric (acne on the far floor, up to 11/255 per
    # pixel) and costs 8× the rest of a 64×64 frame on a CPU, so the light casts none.
    mjcf.find(".//light[@name='light']").set("castshadow", "false")
    asset = etree.SubElement(mjcf, "asset")
    # A placeholder of the right size; its pixels are written after compiling (see below).
    etree.SubElement(
        asset,
        "texture",
        name="floor",
        type="2d",
        builtin="flat",
        rgb1="0 0 0",
        width=str(FLOOR_TEXELS),
        height=str(FLOOR_TEXELS),
    )
    etree.SubElement(asset, "material", name="floor", texture="floor", texrepeat="1 1", texuniform="false")
    mjcf.find(".//geom[@name='floor']").set("material", "floor")
    torso = mjcf.find(".//body[@name='torso']")
    torso.insert(1, etree.Element("camera", name=CAMERA, pos=CAMERA_POS, xyaxes=CAMERA_XYAXES, mode="trackcom"))
    visual = etree.SubElement(mjcf, "visual")
    render_size = str(IMAGE_SIZE * SUPERSAMPLE)
    etree.SubElement(visual, "global", offwidth=render_size, offheight=render_size)
    # Multisampling's sample positions are not mirror-symmetric; 2×2 supersampling (see MirrorCamera) is.
    etree.SubElement(visual, "quality", offsamples="0")
    model = mujoco.MjModel.from_xml_string(etree.tostring(mjcf).decode(), dmc_common.ASSETS)
    tex = model.texture("floor").id
    start = model.tex_adr[tex]
    model.tex_data[start : start + FLOOR_TEXELS * FLOOR_TEXELS * 3] = floor_texture(floor).ravel()
    return model


# ---------------------------------------------------------------------------------------- the mirror
def _partner(name: str) -> str:
    """The name of the mirror-image part: left ↔ right."""
    return re.sub("left|right", lambda m: "right" if m.group() == "left" else "left", name)


def sagittal_mirror(model: mujoco.MjModel) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(perm, signs) of the mirror s on qpos, qvel and the actuators (ctrl and act), read off the model.

    ``new[perm[j]] = signs[j] * old[j]``. Raises ValueError when the model is not mirror-symmetric
    (a joint's partner does not sit at the mirrored anchor about the mirrored axis, an actuator's
    length is not ± its partner's, or a negated actuator has an asymmetric control range).
    """
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    qpos = (np.arange(model.nq), np.ones(model.nq))
    qvel = (np.arange(model.nv), np.ones(model.nv))
    for j in range(model.njnt):
        qa, va = model.jnt_qposadr[j], model.jnt_dofadr[j]
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            qpos[1][qa : qa + 7] = [1, -1, 1, 1, -1, 1, -1]
            qvel[1][va : va + 6] = [1, -1, 1, -1, 1, -1]
            continue
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise ValueError(f"joint {model.joint(j).name!r}: only free and hinge joints are supported")
        k = model.joint(_partner(model.joint(j).name)).id
        # A rotation axis is a pseudo-vector: the mirror maps a rotation about a to one about -M a.
        sign = float(np.dot(-MIRROR_XY @ data.xaxis[j], data.xaxis[k]))
        if abs(abs(sign) - 1) > 1e-9 or not np.allclose(MIRROR_XY @ data.xanchor[j], data.xanchor[k], atol=1e-9):
            raise ValueError(f"joint {model.joint(j).name!r} has no mirror image in {model.joint(k).name!r}")
        qpos[0][qa], qpos[1][qa] = model.jnt_qposadr[k], np.sign(sign)
        qvel[0][va], qvel[1][va] = model.jnt_dofadr[k], np.sign(sign)

    # An actuator's length at the mirrored configuration is ± its partner's length: that sign is its own.
    q = model.qpos0 + np.random.default_rng(0).uniform(-0.3, 0.3, model.nq)
    lengths = []
    for config in (q, _apply(qpos, q)):
        data.qpos[:] = config
        mujoco.mj_forward(model, data)
        lengths.append(data.actuator_length.copy())
    ctrl = (np.zeros(model.nu, dtype=np.int64), np.ones(model.nu))
    for a in range(model.nu):
        b = model.actuator(_partner(model.actuator(a).name)).id
        sign = lengths[1][b] / lengths[0][a]
        lo, hi = model.actuator_ctrlrange[a]
        if abs(abs(sign) - 1) > 1e-9 or (sign < 0 and abs(lo + hi) > 1e-12):
            raise ValueError(f"actuator {model.actuator(a).name!r} has no mirror image in {model.actuator(b).name!r}")
        ctrl[0][a], ctrl[1][a] = b, np.sign(sign)
    act = (np.arange(model.na), np.ones(model.na))
    for a in range(model.nu):
        if model.actuator_actnum[a]:
            act[0][model.actuator_actadr[a]] = model.actuator_actadr[ctrl[0][a]]
            act[1][model.actuator_actadr[a]] = ctrl[1][a]
    return {"qpos": qpos, "qvel": qvel, "ctrl": ctrl, "act": act}


def _apply(perm_signs: tuple[np.ndarray, np.ndarray], x: np.ndarray) -> np.ndarray:
    perm, signs = perm_signs
    out = np.empty_like(x)
    out[perm] = signs * x
    return out


def _concat(*parts: tuple[np.ndarray, np.ndarray]) -> tuple[list[int], list[float]]:
    perms, signs, offset = [], [], 0
    for perm, sign in parts:
        perms.extend((np.asarray(perm) + offset).tolist())
        signs.extend(np.asarray(sign).tolist())
        offset += len(perm)
    return perms, signs


def flip_pixels(g: GroupElement, obs: np.ndarray) -> np.ndarray:
    """s on images (..., H, W): a left-right flip of the width axis; e leaves them unchanged."""
    return np.ascontiguousarray(obs[..., ::-1]) if g.flip else obs


def xy_representation() -> Representation:
    """The mirror on the plane, (x, y) → (x, -y): how the torso's position and the goal move."""
    return signed_permutation_representation(C2, [([0, 1], [1, -1])], name="xy")


def quadruped_state_groups(model: mujoco.MjModel) -> dict[str, list[int]]:
    """Named parts of the state qpos ⊕ qvel ⊕ act, for the symmetry checker's reports."""
    nq, nv = model.nq, model.nv
    yaw = [model.jnt_qposadr[j] for j in range(model.njnt) if model.joint(j).name.startswith("yaw")]
    legs = [i for i in range(7, nq) if i not in yaw]
    return {
        "torso xy": [0, 1],
        "torso z": [2],
        "quaternion": [3, 4, 5, 6],
        "yaw joints": yaw,
        "pitch, knee, ankle joints": legs,
        "linear velocity": [nq, nq + 1, nq + 2],
        "angular velocity": [nq + 3, nq + 4, nq + 5],
        "joint velocities": list(range(nq + 6, nq + nv)),
        "actuator state": list(range(nq + nv, nq + nv + model.na)),
    }


# ---------------------------------------------------------------------------------------- rendering
def _gl_context_class():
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
        self._gl = _gl_context_class()(full, full)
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
        self._free = weakref.finalize(self, _free_gl, self._gl, self._context)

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


def _free_gl(gl, context: mujoco.MjrContext) -> None:
    egl = sys.modules.get("mujoco.egl")
    if egl is not None and isinstance(gl, egl.GLContext) and egl.EGL_DISPLAY is None:
        return  # MuJoCo terminated its EGL display at exit, and every context with it
    gl.make_current()
    context.free()
    gl.free()


# ---------------------------------------------------------------------------------------- environments
class _QuadrupedBase(gym.Env):
    """Dynamics, reset and symmetry shared by the Quadruped environments; subclasses choose the observation."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1 / (0.005 * CONTROL_SUBSTEPS * ACTION_REPEAT)))}

    def __init__(self, floor: str = "radial", render_mode: str | None = None):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode must be one of {[None, *self.metadata['render_modes']]}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.model = build_model(floor)
        self.data = mujoco.MjData(self.model)
        self.dt = self.model.opt.timestep * CONTROL_SUBSTEPS * ACTION_REPEAT
        self.mirror = sagittal_mirror(self.model)
        self._ctrl_mid = self.model.actuator_ctrlrange.mean(axis=1)
        self._ctrl_half = np.diff(self.model.actuator_ctrlrange, axis=1)[:, 0] / 2
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(self.model.nu,), dtype=np.float32)
        self.observation_space = self._observation_space()
        self._camera: MirrorCamera | None = None
        self.symmetry = self._default_symmetry()
        self.symmetry.validate(self)

    # ------------------------------------------------------------------ symmetry
    def _representations(self) -> tuple[Representation, Representation]:
        """s on actions and on the state qpos ⊕ qvel ⊕ act."""
        m = self.mirror
        action = signed_permutation_representation(C2, [m["ctrl"]], name="quadruped_action")
        state = signed_permutation_representation(C2, [_concat(m["qpos"], m["qvel"], m["act"])], name="quadruped_state")
        return action, state

    # ------------------------------------------------------------------ hooks
    def _observation_space(self) -> gym.Space:
        raise NotImplementedError

    def _default_symmetry(self) -> Symmetry:
        raise NotImplementedError

    def _observation(self):
        raise NotImplementedError

    def _reset_observation(self):
        return self._observation()

    def _task_reset(self) -> None:
        """Draw the task's own state (none for skill discovery)."""

    def _task_step(self, info: dict) -> float:
        return 0.0

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        qpos = self.model.qpos0.copy()
        qpos[7:] += self.np_random.uniform(-RESET_JOINT_NOISE, RESET_JOINT_NOISE, self.model.nq - 7)
        qpos[2] = self._lowest_free_height(qpos)
        self._set_physics(qpos, np.zeros(self.model.nv), np.zeros(self.model.na))
        self._task_reset()
        return self._reset_observation(), self._info()

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(
                f"action contains NaN or infinite values at indices {np.flatnonzero(~np.isfinite(a)).tolist()}"
            )
        self.data.ctrl[:] = self._ctrl_mid + self._ctrl_half * np.clip(a, -1.0, 1.0)
        mujoco.mj_step(self.model, self.data, nstep=CONTROL_SUBSTEPS * ACTION_REPEAT)
        info = self._info()
        reward = self._task_step(info)
        return self._observation(), reward, False, False, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; make the env with render_mode='rgb_array'")
            return None
        return self._frame()

    def close(self):
        if self._camera is not None:
            self._camera.close()
            self._camera = None

    def _frame(self) -> np.ndarray:
        if self._camera is None:
            self._camera = MirrorCamera(self.model)
        return self._camera.render(self.data)

    def _info(self) -> dict:
        return {"xy": self.xy}

    def _lowest_free_height(self, qpos: np.ndarray) -> float:
        """dm_control's start: raise the torso in 1 cm steps from z = 0 until nothing touches."""
        for z in np.arange(0.0, 2.0, 0.01):
            self.data.qpos[:] = qpos
            self.data.qpos[2] = z
            mujoco.mj_forward(self.model, self.data)
            if self.data.ncon == 0:
                return float(z)
        raise RuntimeError("no contact-free height below 2 m for the initial pose")

    # ------------------------------------------------------------------ SymmetricEnv
    @property
    def xy(self) -> np.ndarray:
        return self.data.qpos[:2].copy()

    def get_state(self) -> np.ndarray:
        """qpos ⊕ qvel ⊕ act (23 + 22 + 12) as one float64 vector."""
        return np.concatenate([self.data.qpos, self.data.qvel, self.data.act]).astype(np.float64)

    def _physics_size(self) -> int:
        return self.model.nq + self.model.nv + self.model.na

    def set_state(self, state: np.ndarray):
        """Set qpos ⊕ qvel ⊕ act and return the observation there (a pixel stack is filled with that one frame)."""
        state = np.asarray(state, dtype=np.float64)
        m = self.model
        if state.shape != (self._physics_size(),):
            raise ValueError(
                f"a Quadruped state is a vector of size {self._physics_size()} "
                f"(qpos {m.nq} + qvel {m.nv} + act {m.na}), got shape {state.shape}"
            )
        self._set_physics(state[: m.nq], state[m.nq : m.nq + m.nv], state[m.nq + m.nv :])
        return self._reset_observation()

    def _set_physics(self, qpos: np.ndarray, qvel: np.ndarray, act: np.ndarray) -> None:
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        self.data.act[:] = act
        # The constraint solver starts from the last step's accelerations; clearing them makes the next
        # step a function of the state alone, so that s and g·s are stepped alike.
        self.data.qacc_warmstart[:] = 0.0
        mujoco.mj_forward(self.model, self.data)


class QuadrupedStateEnv(_QuadrupedBase):
    """The Quadruped with the proprioceptive observation qpos ⊕ qvel (45-d): fast, for tests and state-based runs.

    :param floor: "radial" (symmetric) or "xy" (METRA's floor; only matters for `render`).
    :param render_mode: None or "rgb_array" (the 64×64 mirror-plane camera).
    """

    def _observation_space(self) -> gym.Space:
        return gym.spaces.Box(-np.inf, np.inf, shape=(self.model.nq + self.model.nv,), dtype=np.float64)

    def _default_symmetry(self) -> Symmetry:
        action, state = self._representations()
        obs = signed_permutation_representation(
            C2, [_concat(self.mirror["qpos"], self.mirror["qvel"])], name="quadruped_obs"
        )
        groups = quadruped_state_groups(self.model)
        return Symmetry(
            C2,
            action_rep=action,
            state_rep=state,
            obs_rep=obs,
            skill_irreps=SKILL_IRREPS,
            xy_rep=xy_representation(),
            state_groups=groups,
            obs_groups={k: v for k, v in groups.items() if k != "actuator state"},
        )

    def _observation(self) -> np.ndarray:
        return np.concatenate([self.data.qpos, self.data.qvel])


class QuadrupedEnv(_QuadrupedBase):
    """The pixel Quadruped of METRA's benchmark with a radial floor: observations (9, 64, 64) uint8.

    The observation stacks the frames rendered after the last 3 steps, oldest first, RGB within each;
    after `reset` and `set_state` all 3 are the current frame.

    :param floor: "radial" (mirror-symmetric, the default) or "xy" (METRA's floor, which breaks the mirror).
    :param render_mode: None or "rgb_array" (the newest frame, (64, 64, 3)).
    """

    _pixel_space = gym.spaces.Box(0, 255, shape=(3 * FRAME_STACK, IMAGE_SIZE, IMAGE_SIZE), dtype=np.uint8)

    def __init__(self, floor: str = "radial", render_mode: str | None = None):
        self._frames = np.zeros(self._pixel_space.shape, dtype=np.uint8)
        super().__init__(floor, render_mode)

    def _observation_space(self) -> gym.Space:
        return self._pixel_space

    def _default_symmetry(self) -> Symmetry:
        action, state = self._representations()
        return Symmetry(
            C2,
            action_rep=action,
            state_rep=state,
            obs_transform=flip_pixels,
            skill_irreps=SKILL_IRREPS,
            xy_rep=xy_representation(),
            state_groups=quadruped_state_groups(self.model),
            obs_tol=PIXEL_TOL,
            obs_mean_tol=PIXEL_MEAN_TOL,
        )

    def _pixels(self, fill: bool) -> np.ndarray:
        frame = self._frame().transpose(2, 0, 1)
        if fill:
            self._frames[:] = np.tile(frame, (FRAME_STACK, 1, 1))
        else:
            self._frames = np.concatenate([self._frames[3:], frame])
        return self._frames.copy()

    def _observation(self):
        return self._pixels(fill=False)

    def _reset_observation(self):
        return self._pixels(fill=True)


class _GoalTask:
    """QuadrupedGoal's task on either observation: one goal drawn uniformly in [-7.5, 7.5]² at reset, reward 1
    for every step that ends within 1.5 of it. The state appends the goal to qpos ⊕ qvel ⊕ act, and s maps the
    goal to (x, -y) like the torso's (x, y), which leaves the goal distribution and the reward invariant."""

    def __init__(self, floor: str = "radial", render_mode: str | None = None):
        self.goal = np.zeros(2)  # before the base class validates the symmetry against get_state()
        super().__init__(floor, render_mode)

    def _goal_state_symmetry(self) -> tuple[Representation, dict[str, list[int]]]:
        """s on the state qpos ⊕ qvel ⊕ act ⊕ goal, and the state's named parts."""
        m = self.mirror
        state = signed_permutation_representation(
            C2, [_concat(m["qpos"], m["qvel"], m["act"], ([0, 1], [1, -1]))], name="quadruped_goal_state"
        )
        n = self._physics_size()
        return state, quadruped_state_groups(self.model) | {"goal": [n, n + 1]}

    def _task_reset(self) -> None:
        self.goal = self.np_random.uniform(-GOAL_RANGE, GOAL_RANGE, 2)

    def _task_step(self, info: dict) -> float:
        return float(info["distance"] <= GOAL_RADIUS)

    def _info(self) -> dict:
        xy = self.xy
        return {"xy": xy, "goal": self.goal.copy(), "distance": float(np.linalg.norm(xy - self.goal))}

    def get_state(self) -> np.ndarray:
        """qpos ⊕ qvel ⊕ act ⊕ goal (x, y)."""
        return np.concatenate([super().get_state(), self.goal])

    def set_state(self, state: np.ndarray):
        state = np.asarray(state, dtype=np.float64)
        n = self._physics_size()
        if state.shape != (n + 2,):
            raise ValueError(
                f"a QuadrupedGoal state is a vector of size {n + 2} (physics {n} + goal 2), got shape {state.shape}"
            )
        self.goal = state[n:].copy()
        return super().set_state(state[:n])


class QuadrupedGoalEnv(_GoalTask, QuadrupedEnv):
    """QuadrupedGoal: reach one goal drawn uniformly in [-7.5, 7.5]²; reward 1 for every step within 1.5 of it.

    Observation {"pixels": (9, 64, 64) uint8, "goal": (x, y) float64}; s flips the pixels and maps the goal
    to (x, -y).
    """

    def _observation_space(self) -> gym.Space:
        goal = gym.spaces.Box(-GOAL_RANGE, GOAL_RANGE, shape=(2,), dtype=np.float64)
        return gym.spaces.Dict({"pixels": self._pixel_space, "goal": goal})

    def _default_symmetry(self) -> Symmetry:
        action, _ = self._representations()
        state, groups = self._goal_state_symmetry()
        return Symmetry(
            C2,
            action_rep=action,
            state_rep=state,
            obs_transform=self._act_on_obs,
            skill_irreps=SKILL_IRREPS,
            xy_rep=xy_representation(),
            state_groups=groups,
            obs_tol=PIXEL_TOL,
            obs_mean_tol=PIXEL_MEAN_TOL,
        )

    @staticmethod
    def _act_on_obs(g: GroupElement, obs: dict) -> dict:
        return {"pixels": flip_pixels(g, obs["pixels"]), "goal": xy_representation().apply(g, obs["goal"])}

    def _observation(self):
        return {"pixels": super()._observation(), "goal": self.goal.copy()}

    def _reset_observation(self):
        return {"pixels": super()._reset_observation(), "goal": self.goal.copy()}


class QuadrupedStateGoalEnv(_GoalTask, QuadrupedStateEnv):
    """QuadrupedGoal on state observations: qpos ⊕ qvel ⊕ goal (x, y), 47 numbers, on which s is a signed
    permutation (the goal's (x, y) mirrored like the torso's); dynamics, goals and reward as `QuadrupedGoalEnv`.

    :param floor: "radial" (symmetric) or "xy" (METRA's floor; only matters for `render`).
    :param render_mode: None or "rgb_array" (the 64×64 mirror-plane camera).
    """

    def _observation_space(self) -> gym.Space:
        return gym.spaces.Box(-np.inf, np.inf, shape=(self.model.nq + self.model.nv + 2,), dtype=np.float64)

    def _default_symmetry(self) -> Symmetry:
        action, _ = self._representations()
        state, groups = self._goal_state_symmetry()
        m, n = self.mirror, self.model.nq + self.model.nv
        obs = signed_permutation_representation(
            C2, [_concat(m["qpos"], m["qvel"], ([0, 1], [1, -1]))], name="quadruped_goal_obs"
        )
        obs_groups = {k: v for k, v in groups.items() if k not in ("actuator state", "goal")} | {"goal": [n, n + 1]}
        return Symmetry(
            C2,
            action_rep=action,
            state_rep=state,
            obs_rep=obs,
            skill_irreps=SKILL_IRREPS,
            xy_rep=xy_representation(),
            state_groups=groups,
            obs_groups=obs_groups,
        )

    def _observation(self) -> np.ndarray:
        return np.concatenate([super()._observation(), self.goal])
