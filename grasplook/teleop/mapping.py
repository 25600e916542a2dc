"""Haptic handle position → tool target in the robot base frame (the paper's workspace mapping).

    target_base = origin_base + S(locks) · scale · haptic2base · (handle_haptic − origin_haptic)

`S(locks)` zeroes the locked base-frame axes, so a locked axis holds the value it had
when the operator engaged. In **clutch** mode (indexing) the origins are the handle and
the tool positions at the moment of engaging, so nothing jumps; releasing engage, moving
the handle and engaging again re-indexes. In **absolute** mode the origins are fixed by
the configuration.

The target never jumps, whatever the mode (docs/safety.md, "Engage never moves the arm"):
whenever the formula would put it somewhere else than where it was — engaging in absolute
mode (the fixed origins against the tool's actual position), a change of scale, locks or
mode while engaged — the difference becomes an *offset* added to the target, and the
offset shrinks toward zero at `ramp_speed_m_s` (default 0.05 m/s). Handle motion passes
through at once; only the jump is ramped. In clutch mode such changes re-anchor the
origins instead, so there is no offset at all.

The result is clamped to the `Workspace`. Speed limits are the motion stepper's
(teleop/motion.py), relative to the arm's commanded pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from grasplook.teleop.workspace import Vec3, Workspace

AXES = ("x", "y", "z")
SCALE_MIN, SCALE_MAX = 1, 5  # the paper's motion scale steps


DEFAULT_RAMP_SPEED_M_S = 0.05


def _vec3(v) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


@dataclass(frozen=True, slots=True)
class MappedTarget:
    position_m: Vec3   # tool target inside the workspace, base frame, m
    target_m: Vec3     # the operator's target before the clamp (with the ramping offset), base frame, m
    clamped: bool      # the workspace moved it
    ramping: bool      # an offset is still ramping out


class WorkspaceMapper:
    def __init__(self, *, haptic2base_rotation, scale: int, locks, mode: str, workspace: Workspace,
                 ramp_speed_m_s: float = DEFAULT_RAMP_SPEED_M_S, absolute_haptic_origin_m: Vec3 = (0.0, 0.0, 0.0),
                 absolute_base_origin_m: Vec3 = (0.0, 0.0, 0.0), max_dt_s: float = math.inf) -> None:
        """``max_dt_s``: the most time one ramp step may count (two controller cycles in the
        daemon, like the motion stepper's): after a pause — a host stall — the ramp goes on
        from where it was instead of jumping by the time that passed."""
        if not (math.isfinite(ramp_speed_m_s) and ramp_speed_m_s > 0.0):
            raise ValueError(f"ramp_speed_m_s must be positive, got {ramp_speed_m_s!r}")
        self._r = tuple(tuple(float(v) for v in row) for row in haptic2base_rotation)
        self.workspace = workspace
        self.ramp_speed_m_s = float(ramp_speed_m_s)
        if not max_dt_s > 0.0:
            raise ValueError(f"max_dt_s must be positive, got {max_dt_s!r}")
        self.max_dt_s = float(max_dt_s)
        self._offset: Vec3 = (0.0, 0.0, 0.0)
        self._origin_base: Vec3 | None = None
        self.mode = mode
        self._abs_haptic_origin = _vec3(absolute_haptic_origin_m)
        self._abs_base_origin = _vec3(absolute_base_origin_m)
        self.scale = 1
        self.locks: tuple[str, ...] = ()
        self.set_scale(scale)
        self.set_locks(locks)
        self._origin_haptic: Vec3 | None = None
        self._origin_base = None
        self._held_base: Vec3 | None = None  # values for the locked axes
        self._last_target: Vec3 | None = None
        self._last_t_s: float | None = None
        self._last_handle: Vec3 | None = None

    # --- run-time settings -------------------------------------------------------------
    def set_scale(self, scale: int) -> None:
        if isinstance(scale, bool) or not isinstance(scale, int) or not SCALE_MIN <= scale <= SCALE_MAX:
            raise ValueError(f"scale must be an integer {SCALE_MIN}…{SCALE_MAX}, got {scale!r}")
        self.scale = scale
        self._reanchor()

    def set_locks(self, locks) -> None:
        locks = tuple(locks)
        if any(a not in AXES for a in locks) or len(set(locks)) != len(locks) or len(locks) > 2:
            raise ValueError(f"locks must be at most two distinct axes of x, y, z; got {list(locks)!r}")
        self.locks = tuple(a for a in AXES if a in locks)
        self._reanchor()

    def set_mode(self, mode: str) -> None:
        if mode not in ("clutch", "absolute"):
            raise ValueError(f"mode must be 'clutch' or 'absolute', got {mode!r}")
        self.mode = mode
        self._reanchor()

    # --- engagement --------------------------------------------------------------------
    @property
    def engaged(self) -> bool:
        return self._origin_base is not None

    @property
    def offset_m(self) -> Vec3:
        """The jump still ramping out, base frame, m ((0, 0, 0) when none)."""
        return self._offset

    def engage(self, handle_haptic_m: Vec3, tcp_base_m: Vec3, t_s: float) -> None:
        """Start following from the tool's current position: the target starts there."""
        tcp = (float(tcp_base_m[0]), float(tcp_base_m[1]), float(tcp_base_m[2]))
        self._held_base = tcp
        self._last_target = tcp
        self._last_t_s = t_s
        self._last_handle = _vec3(handle_haptic_m)
        self._offset = (0.0, 0.0, 0.0)
        if self.mode == "clutch":
            self._origin_haptic, self._origin_base = _vec3(handle_haptic_m), tcp
        else:  # the fixed origins put the target elsewhere: ramp from the tool to there
            self._origin_haptic, self._origin_base = self._abs_haptic_origin, self._abs_base_origin
            raw = self.raw_target(handle_haptic_m)
            self._offset = (tcp[0] - raw[0], tcp[1] - raw[1], tcp[2] - raw[2])

    def disengage(self) -> None:
        self._origin_haptic = self._origin_base = self._held_base = None
        self._last_t_s = None
        self._offset = (0.0, 0.0, 0.0)

    def _reanchor(self) -> None:
        if getattr(self, "_origin_base", None) is None or self._last_target is None or self._last_handle is None:
            return
        before = self._last_target  # where the target was (offset included)
        self._held_base = before
        if self.mode == "clutch":
            self._origin_haptic, self._origin_base = self._last_handle, before
        else:  # absolute: the fixed origins; locked axes hold where they are now
            self._origin_haptic, self._origin_base = self._abs_haptic_origin, self._abs_base_origin
        after = self.raw_target(self._last_handle)
        self._offset = (before[0] - after[0], before[1] - after[1], before[2] - after[2])

    # --- the mapping -------------------------------------------------------------------
    def raw_target(self, handle_haptic_m: Vec3) -> Vec3:
        """Scaled, rotated, locked target before clamping and rate limiting."""
        oh, ob, held, r, s = self._origin_haptic, self._origin_base, self._held_base, self._r, self.scale
        if oh is None or ob is None or held is None:
            raise RuntimeError("mapper is not engaged")
        dx, dy, dz = handle_haptic_m[0] - oh[0], handle_haptic_m[1] - oh[1], handle_haptic_m[2] - oh[2]
        out = [ob[i] + s * (r[i][0] * dx + r[i][1] * dy + r[i][2] * dz) for i in range(3)]
        for axis in self.locks:
            i = AXES.index(axis)
            out[i] = held[i]
        return (out[0], out[1], out[2])

    def commit(self, t_s: float) -> None:
        """The last mapped target left for the robot at t_s (later than the map() call, by the
        time the step took): the ramp's next step counts from t_s, so a ramp never runs
        faster than its speed between the robot's targets."""
        if self._last_t_s is not None and t_s > self._last_t_s:
            self._last_t_s = t_s

    def map(self, handle_haptic_m: Vec3, t_s: float) -> MappedTarget:
        """The operator's target at time t_s (monotonic, s) for this handle position."""
        raw = self.raw_target(handle_haptic_m)
        ox, oy, oz = self._offset
        ramping = ox != 0.0 or oy != 0.0 or oz != 0.0
        if ramping:
            last_t = self._last_t_s
            dt = 0.0 if last_t is None else min(max(t_s - last_t, 0.0), self.max_dt_s)
            size = math.sqrt(ox * ox + oy * oy + oz * oz)
            left = size - self.ramp_speed_m_s * dt
            if left <= 0.0:
                self._offset = (0.0, 0.0, 0.0)
                ramping = False
            else:
                k = left / size
                self._offset = (ox * k, oy * k, oz * k)
            ox, oy, oz = self._offset
            raw = (raw[0] + ox, raw[1] + oy, raw[2] + oz)
        target = self.workspace.clamp(raw)
        self._last_target, self._last_t_s, self._last_handle = raw, t_s, _vec3(handle_haptic_m)
        return MappedTarget(target, raw, target != raw, ramping)
