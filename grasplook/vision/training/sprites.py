"""Procedural RGBA cut-outs of the eight instrument classes.

The paper pasted web photos with their backgrounds removed; offline we draw our own.
Each instrument is built from *lathe* bodies (surfaces of revolution about the vertical
axis, shaded as cylinders with a specular stripe and Fresnel-like transparent edges) and
flat *plates* (polygons shaded from their distance transform, for steel and blades).
Everything is drawn at 2x and area-downsampled, so edges are anti-aliased.

``render_cutout(class_name, rng, height_px=256)`` -> ``(H, W, 4) uint8`` RGBA, the object
upright (long axis vertical, filling the height), alpha 0 outside it. The same
generator state always gives the same image.
"""

from __future__ import annotations

import cv2
import numpy as np

from grasplook.vision.classes import CLASS_NAMES, CLASS_SIZE_M

_SS = 2  # supersampling factor

_CAP_COLOURS = {
    "blue": (40, 90, 200), "green": (50, 160, 70), "yellow": (235, 205, 40),
    "red": (200, 40, 40), "purple": (130, 60, 170), "orange": (240, 130, 30),
    "white": (235, 235, 230), "pink": (235, 120, 170), "clear": (225, 230, 235),
}
_VACUTAINER_CAPS = {
    "lavender": (150, 110, 190), "red": (190, 30, 35), "gold": (215, 170, 50),
    "green": (40, 140, 70), "light_blue": (120, 180, 225), "grey": (150, 150, 155),
    "yellow": (240, 215, 60), "royal_blue": (30, 60, 170),
}
_LIQUIDS = {
    "water": (200, 215, 230), "yellow": (225, 200, 80), "red": (190, 40, 40),
    "blue": (60, 110, 210), "pink": (230, 140, 170), "amber": (190, 120, 40),
}


class _Canvas:
    """Premultiplied float RGBA canvas with a random light (shared by all its layers)."""

    def __init__(self, h: int, w: int, rng: np.random.Generator) -> None:
        self.h, self.w = h, w
        self.rgb = np.zeros((h, w, 3), np.float32)   # premultiplied
        self.a: np.ndarray = np.zeros((h, w), np.float32)
        self.x = np.arange(w, dtype=np.float32)[None, :] - (w - 1) / 2.0
        self.light = float(rng.uniform(-0.7, 0.7))    # horizontal light direction
        self.ambient = float(rng.uniform(0.35, 0.55))
        self.gain = float(rng.uniform(0.85, 1.12))
        self.tint = rng.uniform(0.94, 1.06, 3).astype(np.float32)
        self.spec_width = float(rng.uniform(0.12, 0.3))

    def over(self, rgb: np.ndarray, alpha: np.ndarray) -> None:
        """Composite straight-alpha *rgb* (H,W,3 in 0..255) with *alpha* (H,W) over."""
        alpha = np.clip(alpha, 0.0, 1.0)
        self.rgb = rgb * alpha[..., None] + self.rgb * (1.0 - alpha[..., None])
        self.a = alpha + self.a * (1.0 - alpha)

    def lathe(self, radius: np.ndarray, colour, alpha_centre, alpha_edge=None,
              spec: float = 0.6, texture: np.ndarray | None = None, cx: float = 0.0) -> None:
        """A body of revolution: *radius* per row (px, 0 = absent), shaded as a cylinder.

        *colour* is RGB or (H,3); *alpha_centre*/*alpha_edge* scalars or (H,) arrays:
        transparent plastic is more opaque at its silhouette, as real tubes look.
        """
        r = np.asarray(radius, np.float32)[:, None]
        xr = self.x - cx
        present = r > 0.25
        n = np.where(present, xr / np.maximum(r, 1e-3), 2.0)
        cover = np.clip(r - np.abs(xr) + 0.5, 0.0, 1.0) * present
        n = np.clip(n, -1.0, 1.0)
        nz = np.sqrt(np.maximum(0.0, 1.0 - n * n))
        diffuse = np.clip(n * self.light + nz * np.sqrt(1 - self.light ** 2), 0.0, 1.0)
        shade = self.ambient + (1.0 - self.ambient) * diffuse
        hpos = -0.55 * self.light - 0.25
        highlight = spec * np.exp(-(((n - hpos) / self.spec_width) ** 2))
        col = np.broadcast_to(np.asarray(colour, np.float32), (self.h, 3))
        col = np.asarray(col, np.float32).reshape(self.h, 1, 3)
        base = col * shade[..., None]
        if texture is not None:
            base = base * texture[..., None]
        rgb = base + 255.0 * highlight[..., None]
        ac = np.broadcast_to(np.asarray(alpha_centre, np.float32), (self.h,))[:, None]
        ae = ac if alpha_edge is None else np.broadcast_to(
            np.asarray(alpha_edge, np.float32), (self.h,))[:, None]
        alpha = (ac + (ae - ac) * n * n + 0.6 * highlight * (1 - ac)) * cover
        self.over(rgb, alpha)

    def plate(self, mask: np.ndarray, colour, alpha: float = 1.0, metal: bool = False,
              spec: float = 0.5) -> None:
        """A flat part from a uint8 *mask*, bevel-shaded from its distance transform."""
        m = (mask > 0).astype(np.uint8)
        if not m.any():
            return
        dist = cv2.distanceTransform(m, cv2.DIST_L2, 3).astype(np.float32)
        d = dist / max(float(dist.max()), 1.0)
        gx = cv2.Sobel(dist, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(dist, cv2.CV_32F, 0, 1, ksize=3)
        norm = np.sqrt(gx * gx + gy * gy) + 1e-3
        facing = (gx * self.light - gy * 0.5) / norm  # edge normals toward the light
        shade = self.ambient + (1 - self.ambient) * (0.55 + 0.3 * np.sqrt(d) + 0.25 * facing * (1 - d))
        rgb = np.asarray(colour, np.float32)[None, None, :] * shade[..., None]
        if metal:  # brushed steel: anisotropic streaks and a soft ridge reflection
            streak = 0.9 + 0.1 * np.sin(np.arange(self.w, dtype=np.float32) * 0.9)[None, :]
            rgb = rgb * streak[..., None] + 255.0 * spec * np.exp(-((d - 0.8) / 0.15) ** 2)[..., None]
        soft = cv2.GaussianBlur(m.astype(np.float32), (3, 3), 0.7)
        self.over(rgb, alpha * soft)

    def finish(self, out_h: int, rng: np.random.Generator) -> np.ndarray:
        rgb = self.rgb * self.gain * self.tint[None, None, :]
        rgb = rgb + np.asarray(rng.normal(0.0, 2.5, rgb.shape), dtype=np.float32) * self.a[..., None]
        out_w = max(3, int(round(self.w / _SS)))
        rgb = cv2.resize(rgb, (out_w, out_h), interpolation=cv2.INTER_AREA)
        a = cv2.resize(self.a, (out_w, out_h), interpolation=cv2.INTER_AREA)
        straight = rgb / np.maximum(a[..., None], 1e-4)
        out = np.zeros((out_h, out_w, 4), np.uint8)
        out[..., :3] = np.clip(straight, 0, 255).astype(np.uint8)
        alpha = np.clip(a * 255.0 + 0.5, 0, 255).astype(np.uint8)
        alpha[alpha < 8] = 0  # no near-invisible fringe: the mask is alpha > 0
        out[..., 3] = alpha
        out[alpha == 0, :3] = 0
        return out


def _rows(h: int, y0: float, y1: float) -> slice:
    return slice(int(round(y0 * h)), int(round(y1 * h)))


def _profile(h: int, knots: list[tuple[float, float]]) -> np.ndarray:
    """Radius per row by linear interpolation of (y, r) knots; 0 outside."""
    ys = (np.arange(h, dtype=np.float32) + 0.5) / h
    ky = np.array([k[0] for k in knots], np.float32)
    kr = np.array([k[1] for k in knots], np.float32)
    r = np.interp(ys, ky, kr).astype(np.float32)
    r[(ys < ky[0]) | (ys > ky[-1])] = 0.0
    return r


def _pick(rng: np.random.Generator, table: dict) -> tuple:
    return table[list(table)[int(rng.integers(len(table)))]]


def _ridges(canvas: _Canvas, rows: slice, period: float, depth: float = 0.25) -> np.ndarray:
    tex = np.ones((canvas.h, canvas.w), np.float32)
    tex[rows] = 1.0 - depth * (0.5 + 0.5 * np.sin(canvas.x * (2 * np.pi / period)))
    return tex


# --- one function per class: (canvas, rng, half-width px R, length px L) -----------

def _micro_tube(c: _Canvas, rng, R, L):
    h = c.h
    cap_end = rng.uniform(0.12, 0.17)
    shoulder = rng.uniform(0.5, 0.62)
    tip = rng.uniform(0.18, 0.3)
    body = _profile(h, [(cap_end, 0.8 * R), (shoulder, 0.8 * R), (0.97, tip * R), (1.0, 0.05 * R)])
    plastic = _pick(rng, {"clear": (228, 232, 236), "tinted": _pick(rng, _CAP_COLOURS)})
    a_c = rng.uniform(0.2, 0.45)
    if rng.random() < 0.7:
        level = rng.uniform(shoulder - 0.25, 0.9)
        liquid = body.copy() * 0.85
        liquid[: int(level * h)] = 0
        c.lathe(liquid, _pick(rng, _LIQUIDS), rng.uniform(0.6, 0.9), spec=0.2)
    c.lathe(body, plastic, a_c, 0.85, spec=0.7)
    cap = _profile(h, [(0.0, 0.82 * R), (0.02, 0.88 * R), (cap_end - 0.02, 0.88 * R), (cap_end, 0.8 * R)])
    cap_col = _pick(rng, _CAP_COLOURS)
    c.lathe(cap, cap_col, rng.uniform(0.55, 0.95), 0.95, spec=0.5)
    hinge = np.zeros((h, c.w), np.uint8)  # the lid's hinge tab to one side
    side = 1 if rng.random() < 0.5 else -1
    x0 = c.w / 2 + side * 0.85 * R
    x1 = c.w / 2 + side * 0.99 * R
    cv2.rectangle(hinge, (int(min(x0, x1)), int(0.02 * h)), (int(max(x0, x1)), int((cap_end + 0.04) * h)), 1, -1)
    c.plate(hinge, cap_col, alpha=0.85)


def _centrifuge_tube(c: _Canvas, rng, R, L):
    h = c.h
    cap_end = rng.uniform(0.1, 0.14)
    cone = rng.uniform(0.8, 0.86)
    body = _profile(h, [(cap_end, 0.86 * R), (cone, 0.86 * R), (0.985, 0.16 * R), (1.0, 0.05 * R)])
    if rng.random() < 0.6:
        level = rng.uniform(0.3, 0.9)
        liquid = body * 0.88
        liquid[: int(level * h)] = 0
        c.lathe(liquid, _pick(rng, _LIQUIDS), rng.uniform(0.5, 0.85), spec=0.2)
    tex = np.ones((h, c.w), np.float32)
    for k in range(int(rng.integers(6, 12))):  # graduation marks
        y = int((cap_end + 0.1 + k * (cone - cap_end - 0.12) / 11) * h)
        tex[y: y + max(1, _SS), : int(c.w * 0.5)] = 0.45
    c.lathe(body, (232, 234, 236), rng.uniform(0.3, 0.55), 0.9, spec=0.7, texture=tex)
    if rng.random() < 0.6:  # frosted writing patch
        patch = np.zeros(h, np.float32)
        patch[_rows(h, cap_end + 0.1, cap_end + rng.uniform(0.25, 0.4))] = 0.84 * R
        c.lathe(patch, (245, 245, 242), 0.8, 0.85, spec=0.2, cx=float(rng.uniform(-0.1, 0.1) * R))
    cap = _profile(h, [(0.0, 0.9 * R), (0.01, R), (cap_end, R)])
    c.lathe(cap, _pick(rng, _CAP_COLOURS), 0.97, 1.0, spec=0.4,
            texture=_ridges(c, _rows(h, 0.01, cap_end), period=max(3.0, R / 4)))


def _vacuum_tube(c: _Canvas, rng, R, L):
    h = c.h
    cap_end = rng.uniform(0.16, 0.23)
    body = _profile(h, [(cap_end - 0.03, 0.86 * R), (0.96, 0.86 * R), (0.985, 0.6 * R), (1.0, 0.15 * R)])
    level = rng.uniform(0.35, 0.8)
    blood = body * 0.9
    blood[: int(level * h)] = 0
    if rng.random() < 0.85:
        c.lathe(blood, (int(rng.integers(110, 170)), 15, 20), 0.95, spec=0.3)
    c.lathe(body, (236, 238, 240), rng.uniform(0.15, 0.35), 0.8, spec=0.8)
    if rng.random() < 0.8:  # paper label, wrapped part way round
        lab = np.zeros(h, np.float32)
        lab[_rows(h, cap_end + 0.05, rng.uniform(0.75, 0.92))] = 0.87 * R
        tex = np.ones((h, c.w), np.float32)
        if rng.random() < 0.7:  # barcode
            bars = rng.random(c.w) < 0.45
            tex[_rows(h, cap_end + 0.12, cap_end + 0.35)] = np.where(bars, 0.2, 1.0)[None, :]
        c.lathe(lab, (240, 240, 235), 0.97, 1.0, spec=0.15, texture=tex,
                cx=float(rng.uniform(-0.35, 0.35) * R))
    cap = _profile(h, [(0.0, 0.8 * R), (0.03, R), (cap_end * 0.55, R), (cap_end * 0.6, 0.93 * R), (cap_end, 0.93 * R)])
    c.lathe(cap, _pick(rng, _VACUTAINER_CAPS), 0.98, 1.0, spec=0.45,
            texture=_ridges(c, _rows(h, 0.03, cap_end * 0.55), period=max(3.0, R / 3), depth=0.18))


def _pasteur_pipette(c: _Canvas, rng, R, L):
    h = c.h
    if rng.random() < 0.5:  # glass with rubber teat
        bulb_end = rng.uniform(0.16, 0.22)
        body_end = rng.uniform(0.42, 0.5)
        cap_r = rng.uniform(0.12, 0.2) * R
        glass = _profile(h, [(bulb_end - 0.02, 0.55 * R), (body_end, 0.55 * R),
                             (body_end + 0.06, cap_r), (0.995, cap_r * 0.8), (1.0, 0.0)])
        c.lathe(glass, (225, 235, 232), rng.uniform(0.08, 0.25), 0.75, spec=0.9)
        teat = _profile(h, [(0.0, 0.5 * R), (0.03, 0.95 * R), (bulb_end * 0.7, R),
                            (bulb_end - 0.02, 0.62 * R), (bulb_end, 0.62 * R)])
        rubber = _pick(rng, {"red": (170, 40, 35), "black": (40, 40, 42), "blue": (60, 90, 170),
                             "natural": (205, 170, 120)})
        c.lathe(teat, rubber, 0.98, 1.0, spec=0.25)
    else:  # plastic transfer pipette, bulb moulded in one piece
        bulb_end = rng.uniform(0.2, 0.3)
        stem = rng.uniform(0.3, 0.45) * R
        prof = _profile(h, [(0.0, 0.4 * R), (0.03, 0.92 * R), (bulb_end * 0.6, R), (bulb_end, 0.7 * R),
                            (bulb_end + 0.06, stem), (0.75, stem * 0.9), (0.995, stem * 0.45), (1.0, 0.0)])
        if rng.random() < 0.4:
            liq = prof * 0.8
            liq[: int(rng.uniform(0.5, 0.9) * h)] = 0
            c.lathe(liq, _pick(rng, _LIQUIDS), 0.8, spec=0.2)
        c.lathe(prof, (238, 238, 234), rng.uniform(0.45, 0.75), 0.92, spec=0.6)


def _swab(c: _Canvas, rng, R, L):
    h = c.h
    tip_len = rng.uniform(0.1, 0.16)
    stick_r = rng.uniform(0.3, 0.45) * R
    stick = _profile(h, [(0.0, stick_r * 1.1), (0.3, stick_r), (1.0 - tip_len * 0.5, stick_r * 0.9)])
    stick_col = _pick(rng, {"white": (240, 240, 236), "wood": (205, 170, 120), "blue": (60, 110, 200),
                            "red": (200, 60, 60), "green": (80, 160, 90)})
    tex = None
    if rng.random() < 0.5:  # breakpoint ring
        tex = np.ones((h, c.w), np.float32)
        yb = int(rng.uniform(0.55, 0.75) * h)
        tex[yb: yb + 2 * _SS] = 0.5
    c.lathe(stick, stick_col, 0.98, 1.0, spec=0.5, texture=tex)
    t0 = 1.0 - tip_len
    tip = _profile(h, [(t0, 0.5 * R), (t0 + 0.03, 0.95 * R), (1.0 - 0.04, R), (1.0, 0.3 * R)])
    fibres = 0.85 + 0.15 * rng.random((h, c.w)).astype(np.float32)
    fibres = cv2.GaussianBlur(fibres, (3, 3), 0.8)
    tip_col = _pick(rng, {"cotton": (246, 246, 240), "flock_white": (235, 235, 235),
                          "flock_blue": (110, 150, 220), "flock_pink": (235, 160, 190)})
    c.lathe(tip, tip_col, 1.0, 1.0, spec=0.1, texture=fibres)


def _cell_scraper(c: _Canvas, rng, R, L):
    h = c.h
    blade_h = rng.uniform(0.05, 0.09)
    handle_r = rng.uniform(0.28, 0.4) * R
    col = _pick(rng, {"clear": (225, 232, 238), "white": (240, 240, 236), "blue": (70, 120, 210),
                      "yellow": (235, 210, 90)})
    handle = _profile(h, [(0.0, handle_r * 0.8), (0.01, handle_r), (1.0 - blade_h, handle_r * 0.85),
                          (1.0 - blade_h * 0.6, handle_r * 1.3)])
    alpha = 0.45 if col[0] == 225 else 0.95
    c.lathe(handle, col, alpha, 1.0, spec=0.6)
    blade = np.zeros((h, c.w), np.uint8)
    cx = c.w / 2
    y0, y1 = (1.0 - blade_h) * h, h - 1
    skew = rng.uniform(-0.15, 0.15) * R
    R = R - abs(skew)  # keep the skewed blade inside the canvas
    pts = np.array([[cx - handle_r, y0], [cx + handle_r, y0], [cx + R + skew, y1 - 0.01 * h],
                    [cx + R + skew, y1], [cx - R + skew, y1], [cx - R + skew, y1 - 0.01 * h]], np.int32)
    cv2.fillPoly(blade, [pts], 1)
    c.plate(blade, _pick(rng, {"white": (245, 245, 240), "blue": (90, 140, 220), "grey": (180, 185, 190)}),
            alpha=0.95)


def _pipettor(c: _Canvas, rng, R, L):
    h = c.h
    col = _pick(rng, {"grey": (170, 172, 175), "white": (232, 232, 228), "blue": (70, 110, 180),
                      "dark": (70, 72, 78)})
    button = _pick(rng, {"blue": (40, 90, 200), "yellow": (235, 200, 40), "green": (60, 170, 80),
                         "red": (200, 50, 50), "grey": (150, 150, 150)})
    body_end = rng.uniform(0.5, 0.58)
    shaft_end = rng.uniform(0.76, 0.82)
    br = rng.uniform(0.36, 0.46) * R
    c.lathe(_profile(h, [(0.0, 0.25 * br), (0.01, 0.32 * br), (0.05, 0.32 * br)]), col, 1.0, spec=0.4)
    c.lathe(_profile(h, [(0.0, 0.55 * br), (0.005, 0.7 * br), (0.035, 0.7 * br)]), button, 1.0, spec=0.5)
    body = _profile(h, [(0.05, 0.7 * br), (0.09, br), (body_end - 0.05, br * 0.92), (body_end, 0.6 * br)])
    tex = np.ones((h, c.w), np.float32)  # volume display window
    tex[_rows(h, 0.25, 0.32), int(c.w / 2 - 0.4 * br): int(c.w / 2 + 0.2 * br)] = 0.25
    c.lathe(body, col, 1.0, spec=0.45, texture=tex)
    hook = np.zeros((h, c.w), np.uint8)  # the finger rest sticking out to one side
    side = 1 if rng.random() < 0.5 else -1
    cx = c.w / 2
    pts = np.array([[cx, 0.1 * h], [cx + side * (R - 1), 0.12 * h], [cx + side * (R - 1), 0.16 * h],
                    [cx + side * 0.8 * br, 0.2 * h], [cx, 0.2 * h]], np.int32)
    cv2.fillPoly(hook, [pts], 1)
    c.plate(hook, col, alpha=1.0)
    shaft = _profile(h, [(body_end - 0.01, 0.5 * br), (shaft_end, 0.3 * br)])
    c.lathe(shaft, (200, 200, 195) if col[0] < 100 else col, 1.0, spec=0.5)
    tip_col = _pick(rng, {"clear": (230, 230, 220), "yellow": (240, 215, 90), "blue": (100, 150, 230)})
    tip = _profile(h, [(shaft_end - 0.02, 0.33 * br), (shaft_end + 0.01, 0.3 * br), (0.995, 0.06 * br), (1.0, 0.0)])
    c.lathe(tip, tip_col, rng.uniform(0.35, 0.6), 0.85, spec=0.7)


def _needle_holder(c: _Canvas, rng, R, L):
    h, w = c.h, c.w
    cx = w / 2
    mask = np.zeros((h, w), np.uint8)
    ring_r = int(0.48 * R)
    thick = max(3, int(rng.uniform(0.16, 0.24) * R))
    ring_y = int(ring_r + 2)
    ring_dx = R - ring_r - 1
    joint_y = int(rng.uniform(0.66, 0.74) * h)
    for s in (-1, 1):
        centre = (int(cx + s * ring_dx), ring_y)
        cv2.circle(mask, centre, ring_r - thick // 2, 1, thick, lineType=cv2.LINE_AA)
        cv2.line(mask, (int(cx + s * ring_dx * 0.55), ring_y + ring_r - thick), (int(cx + s * 0.06 * R), joint_y),
                 1, max(3, int(thick * 1.1)), lineType=cv2.LINE_AA)
    if rng.random() < 0.8:  # ratchet teeth between the rings
        cv2.rectangle(mask, (int(cx - 0.25 * R), ring_y + ring_r - thick),
                      (int(cx + 0.25 * R), ring_y + ring_r), 1, -1)
    cv2.ellipse(mask, (int(cx), joint_y), (max(2, int(0.22 * R)), max(2, int(0.025 * h))), 0, 0, 360, 1, -1)
    jaw_w = rng.uniform(0.13, 0.2) * R
    pts = np.array([[cx - jaw_w, joint_y], [cx + jaw_w, joint_y], [cx + 0.45 * jaw_w, h - 2],
                    [cx - 0.45 * jaw_w, h - 2]], np.int32)
    cv2.fillPoly(mask, [pts], 1)
    steel = (int(rng.integers(165, 205)),) * 3
    c.plate(mask, steel, alpha=1.0, metal=True, spec=rng.uniform(0.3, 0.6))
    if rng.random() < 0.4:  # tungsten-carbide models have gold rings
        gold = np.zeros((h, w), np.uint8)
        for s in (-1, 1):
            cv2.circle(gold, (int(cx + s * ring_dx), ring_y), ring_r - thick // 2, 1, thick, lineType=cv2.LINE_AA)
        c.plate(gold, (215, 175, 70), alpha=1.0, metal=True, spec=0.5)


_DRAW = {
    "cell_scraper": _cell_scraper, "micro_tube": _micro_tube, "needle_holder": _needle_holder,
    "pasteur_pipette": _pasteur_pipette, "pipettor": _pipettor, "centrifuge_tube": _centrifuge_tube,
    "vacuum_tube": _vacuum_tube, "swab": _swab,
}
assert tuple(sorted(_DRAW)) == tuple(sorted(CLASS_NAMES))


def render_cutout(class_name: str, rng: np.random.Generator, height_px: int = 256) -> np.ndarray:
    """One procedural cut-out of *class_name*: (H, W, 4) uint8 RGBA, H == *height_px*.

    The object stands upright along the vertical axis and fills the height; its width
    follows ``CLASS_SIZE_M`` with random proportions (±15 %). Alpha is 0 outside it.
    Deterministic for a given *rng* state.
    """
    if class_name not in _DRAW:
        raise ValueError(f"unknown class {class_name!r}; expected one of {', '.join(CLASS_NAMES)}")
    if height_px < 16:
        raise ValueError(f"height_px must be >= 16, got {height_px}")
    h_m, w_m = CLASS_SIZE_M[class_name]
    aspect = (w_m / h_m) * float(rng.uniform(0.85, 1.15))
    hs = height_px * _SS
    half_w = max(3.0 * _SS, 0.5 * aspect * hs)
    ws = int(2 * np.ceil(half_w) + 4 * _SS)  # >= 2 clear output columns each side
    ws += ws % _SS  # an exact multiple of the supersampling factor
    canvas = _Canvas(hs, ws, rng)
    _DRAW[class_name](canvas, rng, half_w, hs)
    return canvas.finish(height_px, rng)
