"""A mock RealSense D435 on the tool: renders a lab table with the eight instruments.

Each instrument is an upright textured plane (``sprites.render_cutout``, cropped to its
opaque pixels, scaled to the class's real height) standing on a table in front of the arm,
facing the arm's home camera position. A frame is ray-cast from the camera pose at capture
time (``flange2base(t) @ cam2flange``; the pose comes from a callable such as
``JointHistory.pose_at``), with D435-like depth: noise growing with range squared (per pixel
plus a smooth low-frequency part), holes in small blobs, stereo shadows left of objects,
1 mm quantisation, nothing nearer than MinZ or beyond max range.

Ground truth goes with every frame (``RGBDFrame.ground_truth``, tests/benchmarks only): each
instrument's centre in the base frame (the centre of its plane's opaque rectangle), its
visible box and mask, the visible fraction and whether the image border cuts it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np

from grasplook.vision.classes import CLASS_NAMES, CLASS_SIZE_M
from grasplook.vision.deproject import pixel_rays, project
from grasplook.vision.frames import GroundTruthObject, Intrinsics

ALPHA_SOLID = 64          # sprite alpha at or above this is solid (depth, mask)
STEREO_BASELINE_M = 0.050  # D435
SHADOW_SCALE = 0.5         # shadows are cast on the table a little behind, not at infinity
WALL_Y_M = -1.9            # a wall behind the table (beyond the default workspace range)
TABLE_X_M = (-0.9, 0.9)
TABLE_Y_M = (-1.3, 0.35)
FLOOR_Z_M = -0.75



def look_at(camera_base_m, target_base_m) -> np.ndarray:
    """``cam2base`` of a camera at *camera_base_m* looking at *target_base_m*, image upright
    (camera x right and y down, y in the vertical plane through the optical axis)."""
    c = np.asarray(camera_base_m, dtype=np.float64)
    z = np.asarray(target_base_m, dtype=np.float64) - c
    z /= np.linalg.norm(z)
    x = np.cross((0.0, 0.0, -1.0), z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, c
    return T


#: The home camera pose (the mock robot's start pose with the default cam2flange
#: (0, 0.075, 0.03, 0, 0, 0)): at base (0.20, -0.20, 0.16), to the right of and above the
#: instruments, looking 7 degrees down at (0, -0.65, 0.10) above the scene centre, about
#: 0.5 m away, so the upright instruments are seen from the side, as the detector's cut-outs
#: show them, the tallest (26 cm) still inside the image. The tool (along the camera's axis)
#: is then at (0.138, -0.339, 0.217), where the fixed-orientation IK reaches 10 cm in every
#: direction (tests/kinematics/test_mock_start_pose.py).
HOME_TARGET_BASE_M = (0.0, -0.65, 0.10)
HOME_CAM2BASE = look_at((0.20, -0.20, 0.16), HOME_TARGET_BASE_M)


@dataclass
class SceneObject:
    class_name: str
    rgba: np.ndarray              # cropped sprite, (h, w, 4) uint8
    centre_base_m: np.ndarray     # (3,)
    height_m: float
    width_m: float
    right_base: np.ndarray        # (3,) unit: sprite +x direction in the base frame
    normal_base: np.ndarray       # (3,) unit: plane normal (towards the viewer)


def _xyz(v) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _crop_solid(rgba: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(rgba[..., 3] >= ALPHA_SOLID)
    return rgba[ys.min():ys.max() + 1, xs.min():xs.max() + 1]


def _paint_markers(rgba: np.ndarray) -> np.ndarray:
    """Upper third red, lower third blue (shading kept), as the paper's marked tube."""
    out = rgba.copy()
    h = out.shape[0]
    lum = out[..., :3].astype(np.float32).mean(axis=2, keepdims=True) / 255.0
    shade = 0.45 + 0.55 * lum
    third = h // 3
    out[:third, :, :3] = (np.array([210, 25, 25], np.float32) * shade[:third]).astype(np.uint8)
    out[h - third:, :, :3] = (np.array([25, 50, 215], np.float32) * shade[h - third:]).astype(np.uint8)
    out[:third, :, 3] = np.maximum(out[:third, :, 3], np.where(out[:third, :, 3] > 0, 230, 0).astype(np.uint8))
    alpha = out[h - third:, :, 3]
    out[h - third:, :, 3] = np.maximum(alpha, np.where(alpha > 0, 230, 0).astype(np.uint8))
    return out


def build_scene(seed: int = 0, classes: Sequence[str] | None = None, table_height_m: float = 0.0,
                centre_xy_m: tuple[float, float] = (0.0, -0.65), spread_m: float = 0.45,
                viewpoint_base_m: Sequence[float] = (0.20, -0.20, 0.16), marker_class: str | None = None,
                sprite_height_px: int = 384) -> list[SceneObject]:
    """Instruments in two staggered rows on the table, upright, facing *viewpoint_base_m*."""
    from grasplook.vision.training.sprites import render_cutout

    rng = np.random.default_rng(seed)
    names = list(classes) if classes is not None else list(CLASS_NAMES)
    order = rng.permutation(len(names))
    n = len(names)
    objects = []
    for slot, idx in enumerate(order):
        name = names[idx]
        raw = render_cutout(name, rng, height_px=sprite_height_px)
        m_per_px = CLASS_SIZE_M[name][0] / raw.shape[0]
        rgba = _crop_solid(raw)
        if marker_class == name:
            rgba = _paint_markers(rgba)
        h_m, w_m = rgba.shape[0] * m_per_px, rgba.shape[1] * m_per_px
        x = centre_xy_m[0] + (slot - (n - 1) / 2.0) * (spread_m / max(n - 1, 1)) + rng.uniform(-0.005, 0.005)
        y = centre_xy_m[1] + (0.05 if slot % 2 == 0 else -0.05) + rng.uniform(-0.02, 0.02)
        centre = np.array([x, y, table_height_m + h_m / 2.0])
        to_view = np.asarray(viewpoint_base_m, float) - centre
        yaw = math.atan2(to_view[1], to_view[0]) + rng.uniform(-0.15, 0.15)
        normal = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        right = np.cross(np.array([0.0, 0.0, 1.0]), normal)  # viewer's right when facing the plane
        objects.append(SceneObject(name, rgba, centre, h_m, w_m, right / np.linalg.norm(right), normal))
    return objects


class SceneRenderer:
    """Ray-casts the scene for one camera pose. Not thread-safe (use one per thread)."""

    def __init__(self, objects: list[SceneObject], intrinsics: Intrinsics, table_height_m: float = 0.0,
                 depth_noise_m_per_m2: float = 0.002, hole_fraction: float = 0.02, min_range_m: float = 0.17,
                 max_range_m: float = 4.0, shadow: bool = True, seed: int = 0, depth_scale_m: float = 0.001,
                 board=None) -> None:
        self.objects = objects
        self.board = board  # a board_texture.BoardTexture on the table, or None
        self.intrinsics = intrinsics
        self.table_height_m = table_height_m
        self.depth_noise_m_per_m2 = depth_noise_m_per_m2
        self.hole_fraction = hole_fraction
        self.min_range_m = min_range_m
        self.max_range_m = max_range_m
        self.shadow = shadow
        self.depth_scale_m = depth_scale_m
        self._rng = np.random.default_rng(seed + 1000)
        self._rx, self._ry = pixel_rays(intrinsics)
        self._bg_key: bytes | None = None
        self._bg: tuple[np.ndarray, np.ndarray] | None = None

    def reseed(self, seed) -> None:
        """Draw the next frames' sensor noise from *seed* (``numpy.random.default_rng``'s), so that
        a frame need not depend on the ones rendered before it (``dataset scene``)."""
        self._rng = np.random.default_rng(seed)

    def render(self, cam2base: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple[GroundTruthObject, ...]]:
        """-> colour (H, W, 3) uint8 RGB, depth (H, W) uint16, ground truth."""
        colour, depth_m, labels, gt = self._render_colour(cam2base)
        if self.shadow:
            self._shadows(depth_m, labels, gt)
        depth = self._sensor_depth(depth_m)
        col = colour + self._rng.normal(0.0, 2.0, size=colour.shape).astype(np.float32)
        return np.clip(col, 0, 255).astype(np.uint8), depth, tuple(gt)

    def render_colour(self, cam2base: np.ndarray) -> np.ndarray:
        """Only the colour image (H, W, 3) uint8 RGB, without sensor noise or depth: a video view
        (grasplook/mocks/camera/views.py), about half the cost of ``render``."""
        colour = self._render_colour(cam2base)[0]
        return np.clip(colour, 0, 255).astype(np.uint8)

    def _render_colour(self, cam2base: np.ndarray):
        intr = self.intrinsics
        h, w = intr.height, intr.width
        o = cam2base[:3, 3].astype(np.float64)
        d = self._directions(cam2base)
        zbuf, colour = self._background(cam2base, d, o)
        labels = np.full((h, w), -1, dtype=np.int16)
        base2cam = np.linalg.inv(cam2base)
        # Farthest object first so that semi-transparent edges blend over what is behind.
        dists = [float(np.linalg.norm(obj.centre_base_m - o)) for obj in self.objects]
        drawn = {}
        for i in sorted(range(len(self.objects)), key=lambda k: -dists[k]):
            drawn[i] = self._object(i, d, o, base2cam, zbuf, colour, labels)

        depth_m = zbuf
        gt = []
        for i, obj in enumerate(self.objects):
            n_full, trunc, roi = drawn[i]
            if roi is None:
                continue
            c_cam = base2cam[:3, :3] @ obj.centre_base_m + base2cam[:3, 3]
            u0, v0, u1, v1 = roi
            vis_roi = labels[v0:v1, u0:u1] == i
            ys, xs = np.nonzero(vis_roi)
            if xs.size == 0:
                continue
            y0, y1, x0, x1 = int(ys.min()), int(ys.max()) + 1, int(xs.min()), int(xs.max()) + 1
            n_vis = int(xs.size)
            mask_roi = vis_roi[y0:y1, x0:x1].copy()
            y0, y1, x0, x1 = y0 + v0, y1 + v0, x0 + u0, x1 + u0
            gt.append(GroundTruthObject(
                class_name=obj.class_name, position_base_m=_xyz(obj.centre_base_m),
                box=(x0, y0, x1, y1), mask_roi=mask_roi,
                visible_fraction=n_vis / max(n_full, 1), depth_m=float(c_cam[2]), truncated=trunc))
        return colour, depth_m, labels, gt

    # -- pieces -------------------------------------------------------------------------

    def _directions(self, cam2base: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-pixel ray direction in base, three (H, W) arrays, scaled so camera z = 1 (t == depth)."""
        rx, ry = self._rx, self._ry
        r = cam2base[:3, :3].astype(np.float32)
        return (r[0, 0] * rx + r[0, 1] * ry + r[0, 2], r[1, 0] * rx + r[1, 1] * ry + r[1, 2],
                r[2, 0] * rx + r[2, 1] * ry + r[2, 2])

    def _background(self, cam2base, d, o):
        """Floor, wall and table for this pose (cached while the camera does not move)."""
        key = cam2base.tobytes()
        if self._bg_key != key:
            h, w = self.intrinsics.height, self.intrinsics.width
            zbuf = np.full((h, w), np.inf, dtype=np.float32)
            colour = np.empty((h, w, 3), dtype=np.float32)
            colour[:] = (120.0, 125.0, 135.0)
            self._plane(d, o, 2, FLOOR_Z_M, zbuf, colour, lambda x, y, z: np.array([90.0, 85.0, 80.0], np.float32))
            self._plane(d, o, 1, WALL_Y_M, zbuf, colour, self._wall_colour)
            self._plane(d, o, 2, self.table_height_m, zbuf, colour, self._table_colour,
                        bounds=lambda x, y, z: ((x > TABLE_X_M[0]) & (x < TABLE_X_M[1])
                                                & (y > TABLE_Y_M[0]) & (y < TABLE_Y_M[1])))
            if self.board is not None:
                self.board.paint(d, o, zbuf, colour)
            self._bg_key, self._bg = key, (zbuf, colour)
        zbuf, colour = self._bg
        return zbuf.copy(), colour.copy()

    @staticmethod
    def _wall_colour(x, y, z):
        stripe = 20.0 * np.sin(z * 25.0)
        return np.stack([175.0 + stripe, 180.0 + 0.5 * stripe, np.full_like(z, 172.0)], axis=-1)

    @staticmethod
    def _table_colour(x, y, z):
        check = ((np.floor(x / 0.05) + np.floor(y / 0.05)) % 2).astype(np.float32)
        base = np.array([196.0, 188.0, 170.0], np.float32)
        return base * (0.92 + 0.08 * check[..., None])

    @staticmethod
    def _plane(d, o, axis: int, value: float, zbuf, colour, shade, bounds=None) -> None:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (np.float32(value - o[axis]) / d[axis]).astype(np.float32)
        hit = (t > 1e-6) & (t < zbuf)
        if not hit.any():
            return
        x, y, z = (np.float32(o[a]) + d[a] * t for a in range(3))
        if bounds is not None:
            hit &= bounds(x, y, z)
        np.copyto(zbuf, t, where=hit)
        np.copyto(colour, np.broadcast_to(shade(x, y, z), colour.shape), where=hit[..., None])

    def _object(self, i: int, d, o, base2cam, zbuf, colour, labels) -> tuple[int, bool, tuple | None]:
        obj = self.objects[i]
        intr = self.intrinsics
        up = np.array([0.0, 0.0, 1.0])
        hw, hh = obj.width_m / 2.0, obj.height_m / 2.0
        corners = np.array([obj.centre_base_m + sx * hw * obj.right_base + sy * hh * up
                            for sx in (-1, 1) for sy in (-1, 1)])
        cc = corners @ base2cam[:3, :3].T + base2cam[:3, 3]
        if np.any(cc[:, 2] <= 0.02):
            return 0, True, None
        px = project(intr, cc)
        u0, v0 = np.floor(px.min(axis=0) - 1).astype(int)
        u1, v1 = np.ceil(px.max(axis=0) + 2).astype(int)
        truncated = u0 < 0 or v0 < 0 or u1 > intr.width or v1 > intr.height
        u0, v0 = max(u0, 0), max(v0, 0)
        u1, v1 = min(u1, intr.width), min(v1, intr.height)
        if u1 <= u0 or v1 <= v0:
            return 0, True, None
        dr = [da[v0:v1, u0:u1] for da in d]
        n = obj.normal_base
        denom = dr[0] * n[0] + dr[1] * n[1] + dr[2] * n[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (((obj.centre_base_m - o) @ n) / denom).astype(np.float32)
        rel = [o[a] - obj.centre_base_m[a] + dr[a] * t for a in range(3)]
        s = rel[0] * obj.right_base[0] + rel[1] * obj.right_base[1] + rel[2] * obj.right_base[2]  # m right of centre
        vert = rel[2]               # metres above centre
        hs, ws = obj.rgba.shape[:2]
        map_x = ((s / obj.width_m + 0.5) * ws - 0.5).astype(np.float32)
        map_y = ((0.5 - vert / obj.height_m) * hs - 0.5).astype(np.float32)
        samp = cv2.remap(obj.rgba, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        alpha = samp[..., 3].astype(np.float32) / 255.0
        inside = (t > 0) & (alpha > 0)
        solid = inside & (samp[..., 3] >= ALPHA_SOLID)
        n_full = int(solid.sum())
        front = t < zbuf[v0:v1, u0:u1]
        draw = inside & front
        a = np.where(draw, alpha, 0.0)[..., None]
        colour[v0:v1, u0:u1] = samp[..., :3].astype(np.float32) * a + colour[v0:v1, u0:u1] * (1.0 - a)
        write = solid & front
        zb = zbuf[v0:v1, u0:u1]
        zb[write] = t[write]
        lb = labels[v0:v1, u0:u1]
        lb[write] = i
        return n_full, bool(truncated), (int(u0), int(v0), int(u1), int(v1))

    def _shadows(self, depth_m: np.ndarray, labels: np.ndarray, gt) -> None:
        """Stereo occlusion shadow: the band left of a near object where the other imager can't see."""
        fx = self.intrinsics.fx
        for g in gt:
            x0, y0, x1, y1 = g.box
            shift = int(round(fx * STEREO_BASELINE_M * max(0.0, 1.0 / g.depth_m - 1.0 / 1.5) * SHADOW_SCALE))
            if shift <= 0:
                continue
            sx0 = max(0, x0 - shift)
            m = np.zeros((y1 - y0, x1 - sx0), dtype=bool)
            m[:, x0 - sx0:] = g.mask_roi
            shifted = np.zeros_like(m)
            shifted[:, :-shift] = m[:, shift:]
            region = depth_m[y0:y1, sx0:x1]
            band = shifted & ~m & (region > g.depth_m + 0.02)
            region[band] = 0.0

    def _sensor_depth(self, depth_m: np.ndarray) -> np.ndarray:
        h, w = depth_m.shape
        z = depth_m.astype(np.float32)
        finite = np.isfinite(z) & (z > 0)
        z2 = np.where(finite, z * z, 0.0).astype(np.float32)
        sigma = np.float32(self.depth_noise_m_per_m2)
        if sigma > 0:
            fine = self._rng.standard_normal((h, w), dtype=np.float32)
            coarse = cv2.resize(self._rng.standard_normal((6, 10), dtype=np.float32), (w, h),
                                interpolation=cv2.INTER_CUBIC)
            z = z + sigma * z2 * (fine + 0.3 * coarse)
        valid = finite & (z >= self.min_range_m) & (z <= self.max_range_m)
        if self.hole_fraction > 0:
            lowres = self._rng.random((h // 8, w // 8), dtype=np.float32)
            blobs = cv2.resize(lowres, (w, h), interpolation=cv2.INTER_LINEAR)
            valid &= blobs >= np.float32(np.quantile(lowres, self.hole_fraction))
        units = np.where(valid, np.rint(z / self.depth_scale_m), 0.0)
        return np.clip(units, 0, 65535).astype(np.uint16)
