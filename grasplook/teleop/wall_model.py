"""Wall model version 1 (GLW1): what the operator's side needs to render the walls itself, sans-I/O.

A haptic sender that sets packet button bit 4 (``BUTTON_LOCAL_WALLS``, docs/protocol.md)
renders the workspace walls at its own device rate from its own handle position, with no
network delay in that loop (model-mediated teleoperation). The cell then leaves the walls out
of its force replies and sends this datagram instead, on the same UDP socket as the replies:
when the sender engages, whenever the mapping or the walls change, and at least every
`PERIOD_S` while engaged. The cell still clamps the arm to the same workspace; this only
moves where the *force* is computed.

Little-endian, 204 bytes, ``struct`` format ``<4sII`` + 24 × ``d``:

    magic b"GLW1", seq (uint32: the haptic packet it was computed from), flags (uint32:
    bit 0 x locked, bit 1 y locked, bit 2 z locked; the others 0),
    scale, haptic2base rotation (9, row-major), offset_base_m (3),
    workspace center_m (3), radius_m, floor_z_m, keepout_radius_m,
    wall stiffness_n_m, damping_n_s_m, max_force_n, max_force_n (all forces), ramp_s

The mapping is ``target_base = offset_base_m + scale · S(locks) · R · handle_haptic`` with
S zeroing the locked base axes: exactly the cell's (teleop.mapping) for this engagement,
the ramping offset of absolute mode included. `target_base` and `wall_n` compute it and the
wall force with the cell's own fixture functions (teleop.fixtures).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from grasplook.teleop.fixtures import AXES, base_to_haptic, cap, penetration_base, wall_force
from grasplook.teleop.workspace import Vec3, Workspace

MAGIC = b"GLW1"
MODEL = struct.Struct("<4sII" + "d" * 24)
MODEL_SIZE = MODEL.size  # 204
LOCK_BITS = {"x": 1 << 0, "y": 1 << 1, "z": 1 << 2}
FLAGS_DEFINED = 0b111
PERIOD_S = 0.1           # the cell repeats the model at least this often while engaged


class WallModelError(ValueError):
    """A wall model the device side must not use; `reason` names why."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"wall model rejected ({reason}): {detail}")
        self.reason = reason


@dataclass(frozen=True, slots=True)
class WallModel:
    seq: int
    scale: float
    haptic2base_rotation: tuple[Vec3, Vec3, Vec3]
    offset_base_m: Vec3
    locks: tuple[str, ...]
    workspace: Workspace
    stiffness_n_m: float
    damping_n_s_m: float
    wall_max_force_n: float
    max_force_n: float
    ramp_s: float

    def target_base(self, handle_haptic_m: Vec3) -> Vec3:
        r, s, o = self.haptic2base_rotation, self.scale, self.offset_base_m
        h = handle_haptic_m
        out = [o[i] + (0.0 if AXES[i] in self.locks else s * (r[i][0] * h[0] + r[i][1] * h[1] + r[i][2] * h[2]))
               for i in range(3)]
        return (out[0], out[1], out[2])

    def wall_n(self, handle_haptic_m: Vec3, velocity_haptic_m_s: Vec3) -> Vec3:
        """The cell's wall force for this handle position (haptic frame, N), capped as the cell caps it."""
        depth_base = penetration_base(self.workspace, self.target_base(handle_haptic_m))
        if depth_base == (0.0, 0.0, 0.0):
            return (0.0, 0.0, 0.0)
        depth_haptic = base_to_haptic(depth_base, self.haptic2base_rotation, self.scale, self.locks)
        wall = cap(wall_force(depth_haptic, velocity_haptic_m_s, self.stiffness_n_m, self.damping_n_s_m),
                   self.wall_max_force_n)
        return cap(wall, self.max_force_n)

    def same_geometry(self, other: WallModel | None, tol_m: float = 1e-4) -> bool:
        """Equal but for seq, within ``tol_m`` on the offset (the cell resends when not)."""
        if other is None:
            return False
        return (other.scale == self.scale and other.locks == self.locks
                and other.haptic2base_rotation == self.haptic2base_rotation and other.workspace == self.workspace
                and (other.stiffness_n_m, other.damping_n_s_m, other.wall_max_force_n, other.max_force_n,
                     other.ramp_s) == (self.stiffness_n_m, self.damping_n_s_m, self.wall_max_force_n,
                                       self.max_force_n, self.ramp_s)
                and math.dist(other.offset_base_m, self.offset_base_m) <= tol_m)


def encode(model: WallModel) -> bytes:
    flags = 0
    for axis in model.locks:
        flags |= LOCK_BITS[axis]
    ws = model.workspace
    values = (model.scale, *(c for row in model.haptic2base_rotation for c in row), *model.offset_base_m,
              *ws.center_m, ws.radius_m, ws.floor_z_m, ws.keepout_radius_m, model.stiffness_n_m,
              model.damping_n_s_m, model.wall_max_force_n, model.max_force_n, model.ramp_s)
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"wall model {model.seq}: every number must be finite")
    return MODEL.pack(MAGIC, model.seq & 0xFFFFFFFF, flags, *values)


def decode(data: bytes) -> WallModel:
    """Parse one model; what cannot be trusted raises WallModelError naming the reason."""
    if len(data) != MODEL_SIZE:
        raise WallModelError("bad_length", f"expected {MODEL_SIZE} bytes, got {len(data)}")
    magic, seq, flags, *v = MODEL.unpack(data)
    if magic != MAGIC:
        raise WallModelError("bad_magic", f"expected magic {MAGIC!r}, got {magic!r}")
    if flags & ~FLAGS_DEFINED:
        raise WallModelError("bad_flags", f"undefined flag bits {flags & ~FLAGS_DEFINED:#x}")
    if not all(math.isfinite(x) for x in v):
        raise WallModelError("non_finite", "a number is NaN or infinite")
    scale, rot, offset = v[0], v[1:10], v[10:13]
    center, (radius, floor_z, keepout, k, b, wall_cap, max_n, ramp_s) = v[13:16], v[16:24]
    rotation = ((rot[0], rot[1], rot[2]), (rot[3], rot[4], rot[5]), (rot[6], rot[7], rot[8]))
    if not 1.0 <= scale <= 5.0:
        raise WallModelError("bad_scale", f"scale {scale} is outside 1…5")
    for i in range(3):
        for j in range(3):
            dot = sum(rotation[k_][i] * rotation[k_][j] for k_ in range(3))
            if abs(dot - (1.0 if i == j else 0.0)) > 1e-6:
                raise WallModelError("bad_rotation", "haptic2base is not a rotation")
    if radius <= 0.0 or keepout < 0.0 or min(k, b, wall_cap, max_n, ramp_s) < 0.0 or max_n >= 12.0:
        raise WallModelError("bad_limits", "radius, gains, caps and ramp must be positive, caps under 12 N")
    locks = tuple(axis for axis in AXES if flags & LOCK_BITS[axis])
    return WallModel(seq, scale, rotation, (offset[0], offset[1], offset[2]), locks,
                     Workspace((center[0], center[1], center[2]), radius, floor_z, keepout),
                     k, b, wall_cap, max_n, ramp_s)


def is_wall_model(data: bytes) -> bool:
    """A datagram on the reply socket that claims to be a wall model (by its magic)."""
    return data[:4] == MAGIC
