"""Fast offscreen rendering of kitchen layouts through one pooled MuJoCo model.

Why pooled: a new ``mujoco.Renderer`` (GL context + MjrContext) costs tens of milliseconds
to create, and layouts change every episode. So one model is compiled with
MjSpec that holds a fixed number of geoms of every primitive type; loading a layout
only writes geom_pos/quat/size/rgba/matid/group in the compiled model and moves the
unused slots into a geom group the scene never draws. The GL context, MjrContext and
MjvScene live as long as the renderer. The pool grows (one recompile and new
MjrContext on the same GL context) only if a layout needs more slots.

Why depth: the target mask comes from the same render as the RGB frame. The depth
buffer is read together with the colour buffer, un-projected to world points, and the
points are tested against the target's primitives. A frustum test on the target's
bounding box skips the depth read entirely when the target cannot be in view, which
is most steps of a search. ``segmentation_mask`` gives the same mask from a real
segmentation render, for checking.
"""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")  # mujoco reads it once, at its own import

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

# CUDA torch segfaults if torch._dynamo is first imported after an EGL context exists;
# this module creates the contexts, so it imports both first.
import torch  # noqa: E402, F401
import torch._dynamo  # noqa: E402, F401

from .geometry import (  # noqa: E402
    axis_angle_quat,
    bounding_half_extents,
    points_inside,
    quat_mul,
    quat_to_mat,
    yaw_quat,
)
from .layout import CAMERA_HEIGHT_M, MATERIALS, Layout  # noqa: E402

SHAPES = ("box", "cylinder", "capsule", "ellipsoid")
_GEOM_TYPE = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID,
}
DEFAULT_CAPACITY = {"box": 320, "cylinder": 96, "capsule": 24, "ellipsoid": 48}
_VISIBLE_GROUP, _HIDDEN_GROUP = 0, 3
# Depth tolerance (m) when testing un-projected points against the target primitives:
# covers float error and the chords of tessellated round shapes.
MASK_TOLERANCE_M = 0.006
# Procedural textures: (builtin, mark, rgb2/markrgb, random, texrepeat per metre).
_TEXTURES = {
    "plaster": ("flat", "random", (0.82, 0.82, 0.82), 0.08, (2.0, 2.0)),
    "tiles": ("checker", "none", (0.78, 0.78, 0.78), 0.0, (2.0, 2.0)),
    "planks": ("flat", "edge", (0.55, 0.55, 0.55), 0.0, (1.0, 5.0)),
    "grout": ("flat", "edge", (0.6, 0.6, 0.6), 0.0, (6.0, 6.0)),
    "granite": ("flat", "random", (0.35, 0.35, 0.35), 0.25, (3.0, 3.0)),
    "wood": ("gradient", "none", (0.72, 0.72, 0.72), 0.0, (4.0, 0.7)),
}

_current_gl: object | None = None  # the GL context made current last, to skip redundant calls


def vertical_fov_deg(fov_deg: float, width: int, height: int) -> float:
    """MuJoCo's `fovy` for a horizontal field of view `fov_deg` on a width x height frame
    (square pixels); `fov_deg` itself on square frames."""
    if width == height:
        return float(fov_deg)
    return math.degrees(2.0 * math.atan(math.tan(math.radians(fov_deg) / 2) * height / width))


def pooled_spec(
    resolution: int, fov_deg: float, capacity: dict[str, int], height: int | None = None
) -> mujoco.MjSpec:
    """MjSpec of the pooled scene: primitive slots, materials, lights and the agent camera.
    Frames are `resolution` wide and `height` (default: `resolution`) high; `fov_deg` is the
    horizontal field of view."""
    width, height = int(resolution), int(height or resolution)
    spec = mujoco.MjSpec()
    spec.modelname = "kitchen_search_pool"
    vis = spec.visual
    vis.quality.shadowsize = 0  # shadows multiply the cost of a frame on software GL
    vis.quality.offsamples = 0  # no MSAA: ids and depth stay per-pixel exact, and it is faster
    # Coarse tessellation: per-geom vertex work dominates on software GL at these sizes, and
    # flat-lit boxes look the same with one quad per face.
    vis.quality.numquads = 1
    vis.quality.numslices = 12
    vis.quality.numstacks = 4
    vis.global_.offwidth = width
    vis.global_.offheight = height
    vis.headlight.ambient = [0.35, 0.35, 0.35]
    vis.headlight.diffuse = [0.45, 0.45, 0.45]
    vis.headlight.specular = [0.05, 0.05, 0.05]
    # Depth range: near = znear * extent = 2 cm, far = zfar * extent = 30 m.
    spec.stat.extent = 10.0
    vis.map.znear = 0.002
    vis.map.zfar = 3.0
    for name in MATERIALS:
        if name not in _TEXTURES:
            # Untextured, self-lit: the ceiling is only grazed by the lights otherwise.
            spec.add_material(name=name, emission=0.6, specular=0.0)
            continue
        builtin, mark, rgb2, rand, repeat = _TEXTURES[name]
        spec.add_texture(
            name=name,
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            builtin=getattr(mujoco.mjtBuiltin, f"mjBUILTIN_{builtin.upper()}"),
            mark=getattr(mujoco.mjtMark, f"mjMARK_{mark.upper()}"),
            rgb1=[1.0, 1.0, 1.0],
            rgb2=list(rgb2),
            markrgb=list(rgb2),
            random=rand,
            width=128,
            height=128,
        )
        mat = spec.add_material(name=name, texrepeat=list(repeat), texuniform=True, specular=0.1)
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = name
    for direction in ([0.3, 0.2, -1.0], [-0.4, -0.3, -1.0]):
        spec.worldbody.add_light(
            type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
            dir=direction,
            diffuse=[0.35, 0.35, 0.35],
            specular=[0.0, 0.0, 0.0],
            castshadow=False,
        )
    for shape in SHAPES:
        for _ in range(capacity[shape]):
            spec.worldbody.add_geom(
                type=_GEOM_TYPE[shape],
                size=[0.05, 0.05, 0.05],
                pos=[0.0, 0.0, -10.0],
                group=_HIDDEN_GROUP,
                contype=0,
                conaffinity=0,
            )
    agent = spec.worldbody.add_body(name="agent", mocap=True, pos=[0.0, 0.0, CAMERA_HEIGHT_M])
    # Body x is the view direction; MuJoCo cameras look along their -z with y up.
    agent.add_camera(
        name="eye", fovy=vertical_fov_deg(fov_deg, width, height), xyaxes=[0, -1, 0, 0, 0, 1]
    )
    return spec


def camera_quat(yaw_deg: float, pitch_deg: float) -> tuple[float, float, float, float]:
    """Agent body orientation: yaw about world z, then pitch (positive looks up)."""
    pitch = axis_angle_quat((0.0, 1.0, 0.0), -math.radians(pitch_deg))
    return quat_mul(yaw_quat(math.radians(yaw_deg)), pitch)


class KitchenRenderer:
    """One GL context + pooled model per env; renders RGB and the target mask."""

    def __init__(
        self,
        resolution: int,
        fov_deg: float,
        capacity: dict[str, int] | None = None,
        width: int | None = None,
        height: int | None = None,
    ):
        self.resolution = int(resolution)
        # frames are width x height (wide frames: env.width/env.height); fov_deg is horizontal
        self.width, self.height = int(width or resolution), int(height or resolution)
        self.fov_deg = float(fov_deg)
        self.capacity = dict(DEFAULT_CAPACITY if capacity is None else capacity)
        self._gl = None
        self._con: mujoco.MjrContext | None = None
        try:
            self._gl = mujoco.GLContext(self.width, self.height)
            self._make_current()
            self._build()
        except Exception as err:
            hint = ""
            if "glfw" in mujoco.GLContext.__module__ and not os.environ.get("DISPLAY"):
                hint = (
                    " mujoco picked GLFW (it was imported before MUJOCO_GL was set):"
                    " import gazebench first or export MUJOCO_GL=egl."
                )
            raise RuntimeError(
                f"cannot create an offscreen MuJoCo GL context: {err}.{hint}"
            ) from err
        w, h = self.width, self.height
        self._rect = mujoco.MjrRect(0, 0, w, h)
        self._rgb = np.empty((h, w, 3), dtype=np.uint8)
        self._depth = np.empty((h, w), dtype=np.float32)
        # Per-pixel view-ray slopes (x/z right, y/z up) of the flipped (top row first) image;
        # square pixels, so the vertical half-angle's tangent is the horizontal one's * h / w.
        tan_half = math.tan(math.radians(self.fov_deg) / 2)
        self._tan_half = tan_half
        self._ray_x = (((np.arange(w) + 0.5) / w * 2.0 - 1.0) * tan_half).astype(np.float32)
        tan_half_y = tan_half if h == w else tan_half * h / w
        self._ray_y = (-((np.arange(h) + 0.5) / h * 2.0 - 1.0) * tan_half_y).astype(np.float32)
        self._layout: Layout | None = None
        self._target: list[tuple[str, tuple, np.ndarray, np.ndarray]] = []
        self._target_geoms = np.zeros(0, dtype=np.int64)
        self._target_obb: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    # ---- setup
    def _make_current(self) -> None:
        global _current_gl
        if _current_gl is not self._gl:
            self._gl.make_current()
            _current_gl = self._gl

    def _build(self) -> None:
        self.model = pooled_spec(self.width, self.fov_deg, self.capacity, self.height).compile()
        # The compiler marks the identity-posed slots as "same frame as the world body", so
        # kinematics would ignore the quats written later; make every slot use its own frame.
        self.model.geom_sameframe[:] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE
        self.data = mujoco.MjData(self.model)
        starts, offset = {}, 0
        for shape in SHAPES:
            starts[shape] = offset
            offset += self.capacity[shape]
        self._slot_start = starts
        if self._con is not None:
            self._con.free()
        self._con = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._con.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR  # reversed Z: 1 near, 0 far
        self.scene = mujoco.MjvScene(self.model, maxgeom=sum(self.capacity.values()) + 8)
        for flag in (
            mujoco.mjtRndFlag.mjRND_SHADOW,
            mujoco.mjtRndFlag.mjRND_REFLECTION,
            mujoco.mjtRndFlag.mjRND_SKYBOX,
        ):
            self.scene.flags[flag] = 0
        self._opt = mujoco.MjvOption()
        self._opt.geomgroup[:] = 0
        self._opt.geomgroup[_VISIBLE_GROUP] = 1
        self._pert = mujoco.MjvPerturb()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = 0
        self._catmask = int(mujoco.mjtCatBit.mjCAT_ALL)
        self._camid = 0
        ext = self.model.stat.extent
        self._near = float(self.model.vis.map.znear * ext)
        self._far = float(self.model.vis.map.zfar * ext)
        self._depth_num = np.float32(self._far * self._near)
        self._depth_span = np.float32(self._far - self._near)
        self._layout = None

    # ---- layout and camera

    @property
    def part_geom_ids(self) -> np.ndarray:
        """The pooled geom id that shows each part of the loaded layout (layout.parts order);
        rebuilt on every `load`."""
        return np.asarray(self._geom_ids)

    def load(self, layout: Layout) -> None:
        """Show ``layout``: fill the pool's slots with its parts, hide the rest."""
        if layout is self._layout:
            return
        counts = {s: 0 for s in SHAPES}
        for part in layout.parts:
            counts[part.shape] += 1
        if any(counts[s] > self.capacity[s] for s in SHAPES):
            self._make_current()
            self.capacity = {s: max(self.capacity[s], int(counts[s] * 1.5)) for s in SHAPES}
            self._build()
        m = self.model
        m.geom_group[:] = _HIDDEN_GROUP
        m.geom_pos[:] = (0.0, 0.0, -10.0)
        mat_index = {name: k for k, name in enumerate(MATERIALS)}
        used = {s: 0 for s in SHAPES}
        geom_ids = np.empty(len(layout.parts), dtype=np.int64)
        for k, part in enumerate(layout.parts):
            gid = self._slot_start[part.shape] + used[part.shape]
            used[part.shape] += 1
            geom_ids[k] = gid
        m.geom_pos[geom_ids] = [p.pos for p in layout.parts]
        m.geom_quat[geom_ids] = [p.quat for p in layout.parts]
        m.geom_size[geom_ids] = [p.size for p in layout.parts]
        m.geom_rgba[geom_ids] = [p.rgba for p in layout.parts]
        m.geom_matid[geom_ids] = [
            -1 if p.material is None else mat_index[p.material] for p in layout.parts
        ]
        m.geom_group[geom_ids] = _VISIBLE_GROUP
        m.geom_rbound[geom_ids] = [
            float(np.linalg.norm(bounding_half_extents(p.shape, p.size))) for p in layout.parts
        ]
        mujoco.mj_kinematics(m, self.data)
        self._geom_ids = geom_ids
        self._target_geoms = geom_ids[list(layout.target_parts)]
        self._prepare_target(layout)
        self._layout = layout

    def set_camera(self, x: float, y: float, yaw_deg: float, pitch_deg: float) -> None:
        """Place the agent camera (at camera height) and update its world pose."""
        d = self.data
        d.mocap_pos[0] = (x, y, CAMERA_HEIGHT_M)
        d.mocap_quat[0] = camera_quat(yaw_deg, pitch_deg)
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_camlight(self.model, d)

    # ---- rendering
    def _draw(self) -> None:
        self._make_current()
        mujoco.mjv_updateScene(
            self.model, self.data, self._opt, self._pert, self._cam, self._catmask, self.scene
        )
        mujoco.mjr_render(self._rect, self.scene, self._con)

    def render_rgb(self) -> np.ndarray:
        """The raw path: update scene, render, read RGB (top row first). For benchmarks."""
        self._draw()
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._con)
        return self._rgb[::-1].copy()

    def _prepare_target(self, layout: Layout) -> None:
        """Per-layout constants of the depth mask, all in the target's own frame."""
        centre, rot = np.asarray(layout.target_centre), layout.target_rot
        half = np.asarray(layout.target_half) + MASK_TOLERANCE_M
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        self._target_corners = (signs * half) @ rot.T + centre
        self._target_frame = (centre, rot, half)
        tol = MASK_TOLERANCE_M
        boxes: list[list[np.ndarray]] = []
        tests = []
        for k in layout.target_parts:
            part = layout.parts[k]
            prot = rot.T @ quat_to_mat(part.quat)  # part frame -> target frame
            pos = rot.T @ (np.asarray(part.pos) - centre)
            upright = np.allclose(prot[:, 2], (0.0, 0.0, 1.0), atol=1e-9)
            if part.shape == "box" and np.allclose(np.abs(prot), np.eye(3), atol=1e-9):
                # Axis-aligned in the target frame: a plain interval test per axis.
                h = np.abs(prot) @ np.asarray(part.size) + tol
                lo, hi = pos - h, pos + h
                for box in boxes:
                    # Thin panels on a face are absorbed into the box they sit on: growing
                    # it by <= 1 cm costs less accuracy than the per-part test costs time.
                    merged_lo, merged_hi = np.minimum(box[0], lo), np.maximum(box[1], hi)
                    if np.all(box[0] - merged_lo <= 0.01) and np.all(merged_hi - box[1] <= 0.01):
                        box[0], box[1] = merged_lo, merged_hi
                        break
                else:
                    boxes.append([lo, hi])
            elif part.shape == "cylinder" and upright:
                c = tuple(float(v) for v in pos)
                tests.append(("zcyl", c, (part.size[0] + tol) ** 2, part.size[1] + tol))
            else:
                tests.append(("generic", pos, prot, part.shape, part.size))
        aabbs = [("aabb", tuple(map(float, lo)), tuple(map(float, hi))) for lo, hi in boxes]
        self._target_tests = aabbs + tests

    def _target_window(self) -> tuple[int, int, int, int] | None:
        """Pixel rows/cols [r0, r1) x [c0, c1) that the target's box may cover, or None."""
        cam_pos = self.data.cam_xpos[self._camid]
        cam_mat = self.data.cam_xmat[self._camid].reshape(3, 3)
        local = (self._target_corners - cam_pos) @ cam_mat  # columns: right, up, back
        depth = -local[:, 2]
        w, h = self.width, self.height
        if depth.max() <= self._near:
            return None
        if depth.min() <= self._near:
            return 0, h, 0, w  # straddles the camera plane: test the whole frame
        px = local[:, 0] / depth
        py = local[:, 1] / depth
        scale = w / 2 / self._tan_half  # pixels per unit slope, the same on both axes
        c0 = max(0, math.floor(px.min() * scale + w / 2))
        c1 = min(w, math.ceil(px.max() * scale + w / 2))
        r0 = max(0, math.floor(h / 2 - py.max() * scale))
        r1 = min(h, math.ceil(h / 2 - py.min() * scale))
        if c0 >= c1 or r0 >= r1:
            return None
        return r0, r1, c0, c1

    def render_rgb_and_mask(self) -> tuple[np.ndarray, np.ndarray]:
        """RGB frame and boolean target mask (target pixels visible in this frame)."""
        window = self._target_window()
        self._draw()
        h = self.height
        mask = np.zeros((h, self.width), dtype=bool)
        if window is None:
            mujoco.mjr_readPixels(self._rgb, None, self._rect, self._con)
            return self._rgb[::-1].copy(), mask
        mujoco.mjr_readPixels(self._rgb, self._depth, self._rect, self._con)
        r0, r1, c0, c1 = window
        # Rows of the GL buffer are bottom-up; the window is in top-down image rows.
        buf = self._depth[h - r1 : h - r0, c0:c1][::-1]
        # Reversed-Z buffer (1 at near, 0 at far) to metric depth along the view axis.
        z = self._depth_num / (buf * self._depth_span + self._near)
        mask[r0:r1, c0:c1] = self._inside_target(z, self._ray_x[c0:c1], self._ray_y[r0:r1])
        return self._rgb[::-1].copy(), mask

    def _inside_target(self, z: np.ndarray, ray_x: np.ndarray, ray_y: np.ndarray) -> np.ndarray:
        """Which pixels' surface points (depth z along the view axis) lie on the target.

        Works coordinate by coordinate on (h, w) arrays: numpy is slow on (N, 3) ops.
        """
        centre, rot, half = self._target_frame
        cam_mat = self.data.cam_xmat[self._camid].reshape(3, 3)
        # Target-frame point = o + z * (ray_x * ax + ray_y * ay - az).
        o = rot.T @ (self.data.cam_xpos[self._camid] - centre)
        axes = rot.T @ cam_mat  # camera right, up, back in the target frame (columns)
        coords = []
        inside = None
        for k in range(3):
            # Python floats keep the arithmetic in float32 (numpy 2 promotion rules).
            ax, ay, az, ok_ = float(axes[k, 0]), float(axes[k, 1]), float(axes[k, 2]), float(o[k])
            ck = (ray_y[:, None] * ay) + (ray_x * ax - az)[None, :]
            ck *= z
            ck += ok_
            ok = np.abs(ck) <= float(half[k])
            inside = ok if inside is None else np.logical_and(inside, ok, out=inside)
            coords.append(ck)
        if not inside.any():
            return inside
        # Only points inside the target's bounding box are tested against its parts.
        x, y, zz = (c[inside] for c in coords)
        hit = np.zeros(len(x), dtype=bool)
        for test in self._target_tests:
            if test[0] == "aabb":
                lo, hi = test[1], test[2]
                hit |= (
                    (x >= lo[0])
                    & (x <= hi[0])
                    & (y >= lo[1])
                    & (y <= hi[1])
                    & (zz >= lo[2])
                    & (zz <= hi[2])
                )
            elif test[0] == "zcyl":
                pos, r2, hh = test[1], test[2], test[3]
                hit |= ((x - pos[0]) ** 2 + (y - pos[1]) ** 2 <= r2) & (np.abs(zz - pos[2]) <= hh)
            else:
                pos, prot, shape, size = test[1:]
                pts = (np.stack([x, y, zz], axis=1) - pos) @ prot
                hit |= points_inside(pts, shape, size, MASK_TOLERANCE_M)
        inside[inside] = hit
        return inside

    def linear_depth(self) -> np.ndarray:
        """Metric depth along the view axis of the current camera (top row first)."""
        self._draw()
        mujoco.mjr_readPixels(self._rgb, self._depth, self._rect, self._con)
        buf = self._depth[::-1].astype(np.float64)
        return self._far * self._near / (buf * (self._far - self._near) + self._near)

    def segmentation(self) -> np.ndarray:
        """Geom id of every pixel (top row first) from a segmentation render; -1 for none."""
        flags = self.scene.flags
        seg, idc = mujoco.mjtRndFlag.mjRND_SEGMENT, mujoco.mjtRndFlag.mjRND_IDCOLOR
        self._make_current()
        mujoco.mjv_updateScene(
            self.model, self.data, self._opt, self._pert, self._cam, self._catmask, self.scene
        )
        flags[seg], flags[idc] = 1, 1
        try:
            mujoco.mjr_render(self._rect, self.scene, self._con)
            mujoco.mjr_readPixels(self._rgb, None, self._rect, self._con)
        finally:
            flags[seg], flags[idc] = 0, 0
        rgb = self._rgb[::-1].astype(np.int64)
        segid = rgb[..., 0] + (rgb[..., 1] << 8) + (rgb[..., 2] << 16)  # 0 = background
        lookup = np.full(self.scene.ngeom + 1, -1, dtype=np.int64)
        for i in range(self.scene.ngeom):
            g = self.scene.geoms[i]
            if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.segid >= 0:
                lookup[g.segid + 1] = g.objid
        return lookup[np.clip(segid, 0, self.scene.ngeom)]

    def segmentation_mask(self) -> np.ndarray:
        """Target mask from a real segmentation render (slower; for checks)."""
        return np.isin(self.segmentation(), self._target_geoms)

    def close(self) -> None:
        """Free the MjrContext and the GL context; safe to call twice."""
        global _current_gl
        if self._con is not None:
            self._make_current()
            self._con.free()
            self._con = None
        if self._gl is not None:
            self._gl.free()
            if _current_gl is self._gl:
                _current_gl = None
            self._gl = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
