"""A simulated Omega.7 held by a simulated hand: the haptic bridge's third backend.

`grasplook haptic-bridge --simulate` drives the real bridge (packets, force replies, the
passivity controller, the local walls) with a device that has mass, a hand that has
compliance, and a script that moves the hand — so a force channel that injects energy makes
this handle oscillate exactly as it would a real one held loosely. The mock operator
(`grasplook mock haptic`) replays a path and cannot.

The model, per translational axis of the haptic frame (m, m/s, N)::

    (m_device + m_hand)·a = F_device(t − servo delay) + k_hand·(x_set − x) + b_hand·(v_set − v)
                            − b_device·v + F_end_stop(x)

- **Device** (Force Dimension Omega.7 data sheet): translational workspace ∅160 × 110 mm
  (a cylinder about the haptic x axis here, its end stops a stiff spring-damper), 12 N
  continuous force (the commanded force is saturated to that norm), closed-loop stiffness
  limit 14.5 N/mm. Force Dimension publishes no effective mass or damping: we take
  **0.2 kg** of moving mass (the order of a delta mechanism's end effector with its handle;
  the same figure the force tests here use) and **0.5 N·s/m** of viscous loss, and say so
  wherever they are used.
- **Hand** (the operator's hand and forearm holding the handle): 0.35 kg, stiffness
  100–400 N/m and damping 2–15 N·s/m. Measured human arm impedance at a hand-held handle
  spans this range: van Beek, Stegeman, Jonker & Abbink (Sci. Rep. 5:18004, 2015) report
  effective mass about 0.5 kg, damping 5–15 N·s/m and stiffness of a few hundred N/m
  depending on grip and task (one trial: M 0.554 kg, B 6.45 N·s/m, K 135 N/m); Hogan's and
  Mussa-Ivaldi's endpoint stiffness is of the same order for a relaxed arm. A *relaxed*
  grip (`HandParams.relaxed`: 300 N/m, 5 N·s/m) is the hard case for stability; a *firm*
  one (`HandParams.firm`: 300 N/m, 15 N·s/m) damps more.
- **Gripper**: the gap (0 … 0.025 m) is one more coordinate, 0.02 kg, held by the fingers'
  own spring-damper (60 N/m, 1.5 N·s/m) toward the script's gap. A positive device gripper
  force opens it on a right-handed device; a left-handed device has the opposite sign (the
  bridge negates, as Force Dimension's examples do).

Integrated with semi-implicit Euler at `substep_hz` (8 kHz by default, ≥ 4 kHz); the force
the device is told applies after `servo_delay_s` (one 1 kHz servo cycle), held in between.

The script (`Motion`) moves the hand's set-point and works the engage button — released for
the first `press_at_s` (the cell engages on a press, never on a button already held), then
held: ``floor`` goes
down at 5 cm/s until the hand feels more than 0.5 N, then 1.5 cm further, and holds;
``wall`` presses the same way and then sweeps 4 cm sideways and back along the floor;
``grasp`` closes the fingers over 1 s and holds. No I/O and no clocks here: `advance(dt)`
is called by whoever owns the time (the bridge's clock, or a test's).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from grasplook.integrations.omega7 import DeviceReading

Vec3 = tuple[float, float, float]

DEVICE_MASS_KG = 0.2             # assumed: Force Dimension publishes no effective mass
DEVICE_DAMPING_N_S_M = 0.5       # assumed viscous loss of the mechanism
DEVICE_MAX_FORCE_N = 12.0        # Omega.7 continuous force
DEVICE_STIFFNESS_LIMIT_N_M = 14500.0  # Omega.7 closed-loop stiffness, 14.5 N/mm
WORKSPACE_RADIUS_M = 0.080       # ∅160 mm …
WORKSPACE_HALF_DEPTH_M = 0.055   # … × 110 mm
END_STOP_N_M = 5000.0
END_STOP_N_S_M = 20.0
GRIPPER_OPEN_M = 0.025
MOTIONS = ("floor", "wall", "grasp")


@dataclass(frozen=True, slots=True)
class HandParams:
    mass_kg: float = 0.35
    stiffness_n_m: float = 300.0
    damping_n_s_m: float = 5.0
    finger_stiffness_n_m: float = 60.0
    finger_damping_n_s_m: float = 1.5
    finger_mass_kg: float = 0.02

    @classmethod
    def relaxed(cls) -> HandParams:
        return cls(stiffness_n_m=300.0, damping_n_s_m=5.0)

    @classmethod
    def firm(cls) -> HandParams:
        return cls(stiffness_n_m=300.0, damping_n_s_m=15.0)

    def __post_init__(self) -> None:
        for name in ("mass_kg", "stiffness_n_m", "damping_n_s_m", "finger_stiffness_n_m", "finger_mass_kg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"HandParams.{name} must be positive, got {value!r}")


@dataclass(slots=True)
class Motion:
    """The scripted hand: where it wants the handle (haptic frame) and the gripper gap."""

    kind: str = "floor"
    speed_m_s: float = 0.05          # approach speed, down (−z)
    contact_n: float = 0.5           # what the hand must feel to know it touched
    press_m: float = 0.015           # how far past the contact point the hand then aims
    sweep_m: float = 0.04            # `wall`: sideways travel (+y) and back
    sweep_speed_m_s: float = 0.03
    grasp_s: float = 1.0             # `grasp`: time to close the fingers
    start_m: Vec3 = (0.0, 0.0, 0.0)
    press_at_s: float = 0.2          # the engage button is pressed this long after the start
    contact_at_s: float | None = None
    contact_z_m: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in MOTIONS:
            raise ValueError(f"motion must be one of {MOTIONS}, got {self.kind!r}")

    def engaged(self, t_s: float) -> bool:
        return t_s >= self.press_at_s

    def setpoint(self, t_s: float, felt_n: Vec3) -> tuple[Vec3, Vec3, float]:
        """(position, velocity, gripper gap) the hand aims for at ``t_s``, given the force it feels."""
        x0, y0, z0 = self.start_m
        if t_s < self.press_at_s:
            return self.start_m, (0.0, 0.0, 0.0), GRIPPER_OPEN_M
        t_s -= self.press_at_s
        if self.kind == "grasp":
            gap = GRIPPER_OPEN_M * max(0.0, 1.0 - t_s / self.grasp_s)
            return self.start_m, (0.0, 0.0, 0.0), gap
        if self.contact_at_s is None and abs(felt_n[2]) > self.contact_n and t_s > 0.0:
            self.contact_at_s = t_s + self.press_at_s
            self.contact_z_m = z0 - self.speed_m_s * t_s
        if self.contact_at_s is None or self.contact_z_m is None:
            return (x0, y0, z0 - self.speed_m_s * t_s), (0.0, 0.0, -self.speed_m_s), GRIPPER_OPEN_M
        since = t_s + self.press_at_s - self.contact_at_s
        z_goal = self.contact_z_m - self.press_m
        z = max(z_goal, self.contact_z_m - self.speed_m_s * since)
        vz = -self.speed_m_s if z > z_goal else 0.0
        y, vy = y0, 0.0
        if self.kind == "wall":
            settle_s = self.press_m / self.speed_m_s + 0.5
            leg_s = self.sweep_m / self.sweep_speed_m_s
            s = since - settle_s
            if 0.0 < s < leg_s:
                y, vy = y0 + self.sweep_speed_m_s * s, self.sweep_speed_m_s
            elif leg_s <= s < 2 * leg_s:
                y, vy = y0 + self.sweep_m - self.sweep_speed_m_s * (s - leg_s), -self.sweep_speed_m_s
        return (x0, y, z), (0.0, vy, vz), GRIPPER_OPEN_M


def _norm(v: Vec3) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def _saturate(force_n: Vec3, max_n: float) -> Vec3:
    n = _norm(force_n)
    if n <= max_n or n == 0.0:
        return force_n
    k = max_n / n
    return (force_n[0] * k, force_n[1] * k, force_n[2] * k)


@dataclass(slots=True)
class SimulatedHandle:
    """Handle + hand + gripper dynamics; `advance` integrates, `command` sets the device force."""

    hand: HandParams = field(default_factory=HandParams.relaxed)
    motion: Motion = field(default_factory=Motion)
    device_mass_kg: float = DEVICE_MASS_KG
    device_damping_n_s_m: float = DEVICE_DAMPING_N_S_M
    servo_delay_s: float = 0.001
    substep_hz: float = 8000.0
    left_handed: bool = False
    t_s: float = 0.0
    position_m: Vec3 = (0.0, 0.0, 0.0)
    velocity_m_s: Vec3 = (0.0, 0.0, 0.0)
    gap_m: float = GRIPPER_OPEN_M
    gap_velocity_m_s: float = 0.0
    rendered_n: Vec3 = (0.0, 0.0, 0.0)      # what the device applies now (after delay, saturated)
    rendered_gripper_n: float = 0.0         # the device's own sign convention
    hand_n: Vec3 = (0.0, 0.0, 0.0)          # what the hand pushes with now
    _pending: deque = field(default_factory=deque)

    def __post_init__(self) -> None:
        if self.substep_hz < 4000.0:
            raise ValueError(f"substep_hz must be at least 4 kHz, got {self.substep_hz!r}")
        self.position_m = self.motion.start_m

    def command(self, force_n: Vec3, gripper_force_n: float) -> None:
        """What the bridge told the device (``setForceAndGripperForce``): effective after the servo delay."""
        if not all(math.isfinite(c) for c in (*force_n, gripper_force_n)):
            force_n, gripper_force_n = (0.0, 0.0, 0.0), 0.0  # the device refuses; so do we
        self._pending.append((self.t_s + self.servo_delay_s, _saturate(force_n, DEVICE_MAX_FORCE_N),
                              max(-DEVICE_MAX_FORCE_N, min(DEVICE_MAX_FORCE_N, gripper_force_n))))

    def advance(self, dt_s: float) -> None:
        """Integrate ``dt_s`` of simulated time in substeps."""
        if not dt_s > 0.0:
            return
        steps = max(1, math.ceil(dt_s * self.substep_hz))
        h = dt_s / steps
        for _ in range(steps):
            self._substep(h)

    def _substep(self, h: float) -> None:
        while self._pending and self._pending[0][0] <= self.t_s + 1e-12:
            _, self.rendered_n, self.rendered_gripper_n = self._pending.popleft()
        hand = self.hand
        set_p, set_v, set_gap = self.motion.setpoint(self.t_s, self.rendered_n)
        p, v = self.position_m, self.velocity_m_s
        mass = self.device_mass_kg + hand.mass_kg
        hand_n = tuple(hand.stiffness_n_m * (set_p[i] - p[i]) + hand.damping_n_s_m * (set_v[i] - v[i])
                       for i in range(3))
        self.hand_n = (hand_n[0], hand_n[1], hand_n[2])
        stop = self._end_stop(p, v)
        acc = [(self.rendered_n[i] + hand_n[i] - self.device_damping_n_s_m * v[i] + stop[i]) / mass
               for i in range(3)]
        v_new = (v[0] + acc[0] * h, v[1] + acc[1] * h, v[2] + acc[2] * h)
        self.velocity_m_s = v_new
        self.position_m = (p[0] + v_new[0] * h, p[1] + v_new[1] * h, p[2] + v_new[2] * h)
        # the gripper: a positive device force opens a right-handed device's gripper
        opening_n = -self.rendered_gripper_n if self.left_handed else self.rendered_gripper_n
        finger_n = (hand.finger_stiffness_n_m * (set_gap - self.gap_m)
                    - hand.finger_damping_n_s_m * self.gap_velocity_m_s)
        gv = self.gap_velocity_m_s + (opening_n + finger_n) / hand.finger_mass_kg * h
        gap = self.gap_m + gv * h
        if gap < 0.0 or gap > GRIPPER_OPEN_M:  # the gripper's own mechanical limits
            gap, gv = min(GRIPPER_OPEN_M, max(0.0, gap)), 0.0
        self.gap_m, self.gap_velocity_m_s = gap, gv
        self.t_s += h

    @staticmethod
    def _end_stop(p: Vec3, v: Vec3) -> Vec3:
        """The mechanism's limits: a cylinder of radius 80 mm in y-z, ±55 mm along x."""
        fx = fy = fz = 0.0
        over_x = abs(p[0]) - WORKSPACE_HALF_DEPTH_M
        if over_x > 0.0:
            fx = -math.copysign(END_STOP_N_M * over_x, p[0]) - END_STOP_N_S_M * v[0]
        r = math.hypot(p[1], p[2])
        over_r = r - WORKSPACE_RADIUS_M
        if over_r > 0.0:
            ny, nz = p[1] / r, p[2] / r
            v_out = v[1] * ny + v[2] * nz
            f = END_STOP_N_M * over_r + END_STOP_N_S_M * v_out
            fy, fz = -f * ny, -f * nz
        return (fx, fy, fz)


class SimulatedOmega7:
    """`Omega7`'s interface over a `SimulatedHandle`, integrating on ``clock``'s time.

    Each `read` first advances the simulation to ``clock()`` (at most ``max_gap_s`` at once:
    after a longer pause of the caller the simulation pauses too rather than jumping), then
    reports the handle as the SDK would; the engage button is device button 0, as the script
    works it."""

    def __init__(self, handle: SimulatedHandle, clock, *, rate_hz: float = 1000.0, max_gap_s: float = 0.05) -> None:
        self.handle = handle
        self.clock = clock
        self._rate_hz = rate_hz
        self.max_gap_s = max_gap_s
        self.device_id: int | None = None
        self.name = "simulated omega.7"
        self.left_handed = handle.left_handed
        self.gravity_compensation = True
        self._last_s: float | None = None

    def open(self) -> None:
        self.device_id = 0
        self._last_s = self.clock()

    def rate_hz(self) -> float | None:
        return self._rate_hz

    def read(self) -> DeviceReading:
        now = self.clock()
        if self._last_s is not None:
            self.handle.advance(min(now - self._last_s, self.max_gap_s))
        self._last_s = now
        h = self.handle
        return DeviceReading(h.position_m, h.gap_m, 0b1 if h.motion.engaged(h.t_s) else 0)

    def apply(self, force_n: Vec3, gripper_force_n: float) -> None:
        self.handle.command(force_n, gripper_force_n)

    def close(self) -> None:
        if self.device_id is not None:
            self.handle.command((0.0, 0.0, 0.0), 0.0)
            self.device_id = None
