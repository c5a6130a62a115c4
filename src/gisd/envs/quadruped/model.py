"""The Quadruped's model: dm_control's `quadruped.xml` on a mirror-symmetric floor, with a camera on the mirror plane.

The suite's model (timestep 0.005 s) without walls, ball, terrain and rangefinders
(`dm_control.suite.quadruped.make_model`), changed in code where the symmetry needs it:

* the floor is one procedurally generated texture whose colour depends on the distance from the origin
  only (with a checkerboard of 1 m cells centred on the integer points, so motion shows), so it is
  mirror-symmetric about y = 0; METRA colours it by (x, y), which the mirror does not preserve
  (`floor="xy"` builds that variant, for comparison);
* the camera `mirror` sits on the torso's mirror plane y = 0, behind and above it, looking along +x and
  tracking the centre of mass with a fixed orientation: the mirror image of a scene is then the scene of
  the mirrored state seen from the mirrored camera, i.e. the same image flipped left to right;
* the skybox loses its random stars, the light its shadows and the offscreen buffer its multisampling
  (none of them is mirror-symmetric; see `gisd.envs.quadruped.rendering`).

dm_control and lxml are imported when the first model is built, not with the package.
"""

from __future__ import annotations

import functools

import numpy as np

from gisd.envs.spec import lazy_import

mujoco = lazy_import("mujoco")  # loaded with the first model: importing gisd.envs stays light

IMAGE_SIZE = 64
SUPERSAMPLE = 2  # render at 128×128 and average 2×2 blocks: antialiasing that keeps the mirror exact

FLOOR_HALF_SIZE = 32.0  # m; the view reaches ~6 m ahead of the torso, so the floor fills it while |x| < 26
FLOOR_TEXELS = 2048  # 3 cm per texel
FLOOR_RADIUS = 16.0  # m; the colour ramp saturates at this distance from the origin
CAMERA = "mirror"
# 2.6 m behind and 1.8 m above the centre of mass, looking 40° down along +x; image right is world -y.
CAMERA_POS = "-2.6 0 1.8"
CAMERA_XYAXES = "0 -1 0 .643 0 .766"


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
    from dm_control.suite import common as dmc_common
    from dm_control.suite import quadruped as dmc_quadruped
    from lxml import etree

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
