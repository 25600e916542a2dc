"""Calibration motion: slow joint-space moves through our servo program, only under a dead-man.

:class:`JointMove` is a trapezoidal profile (sans-I/O): the fastest joint moves at most
``speed_rad_s`` with ``accel_rad_s2``, the others in proportion, along the straight
joint-space line. :class:`Mover` streams it with ``RobotDriver.servo_to`` once per robot
state package. Stop rules, checked on every package:

- the dead-man released (or stale): ``hold()`` (the program decelerates with stopj); a new
  press starts a fresh move from where the arm stopped, once it is still;
- the robot link lost (no state package for ``stale_s``, disconnected, or the servo program
  not ready — its watchdog stopped the arm): hold and release the dead-man; the move goes on
  only once the link is back *and* the operator presses again (at most ``max_link_faults``
  times per move, then :class:`MotionAborted`);
- not RUNNING, or a protective/safety stop: hold and abort (never resumed by itself);
- the arm more than ``max_tracking_rad`` behind the commanded target: hold and abort;
- nobody holding the dead-man (or no robot link) for ``wait_s``: abort.

The profile's clock advances by the time between packages, but by at most ``max_step_s`` per
package: after a pause of this process (a loaded machine, a host stall) the move goes on from
where it was instead of jumping ahead by the pause.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from dataclasses import dataclass
from typing import Callable, Sequence

from grasplook.calibration.deadman import DeadMan
from grasplook.calibration.errors import MotionAborted

log = logging.getLogger("grasplook.calibration")

ROBOT_MODE_RUNNING = 7
SAFETY_OK = (1, 2)            # NORMAL, REDUCED
ARRIVED_RAD = 2e-3
STILL_RAD_S = 0.01


@dataclass(frozen=True)
class JointMove:
    q_from: tuple[float, ...]
    q_to: tuple[float, ...]
    speed_rad_s: float
    accel_rad_s2: float

    @property
    def length_rad(self) -> float:
        return max(abs(b - a) for a, b in zip(self.q_from, self.q_to))

    @property
    def _ramp(self) -> tuple[float, float]:
        """(peak speed, ramp time) of the fastest joint."""
        v, a, d = self.speed_rad_s, self.accel_rad_s2, self.length_rad
        if v * v / a > d:            # triangular: never reaches the speed limit
            v = math.sqrt(a * d)
        return v, v / a

    @property
    def duration_s(self) -> float:
        v, tr = self._ramp
        return 0.0 if self.length_rad == 0.0 else tr + self.length_rad / v

    def progress(self, t_s: float) -> float:
        """Fraction 0..1 of the path at *t_s* after the start."""
        d = self.length_rad
        if d == 0.0 or t_s >= self.duration_s:
            return 1.0
        if t_s <= 0.0:
            return 0.0
        v, tr = self._ramp
        a = v / tr
        total = self.duration_s
        if t_s < tr:
            s = 0.5 * a * t_s * t_s
        elif t_s < total - tr:
            s = 0.5 * a * tr * tr + v * (t_s - tr)
        else:
            r = total - t_s
            s = d - 0.5 * a * r * r
        return min(1.0, s / d)

    def at(self, t_s: float) -> tuple[float, ...]:
        f = self.progress(t_s)
        return tuple(a + (b - a) * f for a, b in zip(self.q_from, self.q_to))


class Mover:
    """Moves a ``RobotDriver`` (``state``, ``ready``, ``connected``, ``servo_to``, ``hold``)."""

    def __init__(self, driver, deadman: DeadMan, *, speed_rad_s: float, accel_rad_s2: float,
                 max_tracking_rad: float = 0.2, stale_s: float = 0.5, wait_s: float = 120.0, max_link_faults: int = 3,
                 max_step_s: float = 0.02,
                 clock: Callable[[], float] = time.monotonic, on_prompt: Callable[[str], None] | None = None) -> None:
        self.driver = driver
        self.deadman = deadman
        self.speed_rad_s = speed_rad_s
        self.accel_rad_s2 = accel_rad_s2
        self.max_tracking_rad = max_tracking_rad
        self.stale_s = stale_s
        self.wait_s = wait_s
        self.max_link_faults = max_link_faults
        self.max_step_s = max_step_s
        self.clock = clock
        self.on_prompt = on_prompt or (lambda text: log.info("%s", text))
        self._tick = asyncio.Event()
        self.releases = 0
        self.link_faults = 0

    def on_state(self, state) -> None:
        """Wire to the driver's ``on_state``: one motion step per state package."""
        self._tick.set()

    async def _next_state(self):
        """The next state package, or None after ``stale_s`` without one."""
        self._tick.clear()
        try:
            async with asyncio.timeout(self.stale_s):
                await self._tick.wait()
        except TimeoutError:
            return None
        return self.driver.state

    def _link_problem(self, state) -> str | None:
        if state is None:
            return f"no robot state package for {self.stale_s:g} s"
        if not self.driver.connected:
            return "robot disconnected"
        if not self.driver.ready:
            return "servo program not ready (stopped, or halted by its watchdog)"
        return None

    def _check_fatal(self, state) -> None:
        problem = None
        if state.safety_mode not in SAFETY_OK:
            problem = f"robot safety mode {state.safety_mode} (protective or safety stop)"
        elif state.robot_mode != ROBOT_MODE_RUNNING:
            problem = f"robot mode {state.robot_mode}, not running"
        if problem is not None:
            self.driver.hold()
            raise MotionAborted(f"calibration motion stopped: {problem}")

    async def move_to(self, q_target: Sequence[float]) -> None:
        """Returns once the arm is still at *q_target* (holding). Raises MotionAborted."""
        target = tuple(float(v) for v in q_target)
        move: JointMove | None = None
        t = last_s = 0.0              # the profile's clock, and when it last advanced
        waiting_since = self.clock()
        prompted = False
        faults = 0
        while True:
            state = await self._next_state()
            now = self.clock()
            if state is not None:
                self._check_fatal(state)
            link = self._link_problem(state)
            if link is not None:
                self.driver.hold()
                if move is not None or not prompted:
                    faults += 1
                    self.link_faults += 1
                    if faults > self.max_link_faults:
                        raise MotionAborted(f"calibration motion stopped: {link}, {faults} times on this move")
                    self.deadman.release()
                    self.on_prompt(f"{link}: the arm holds; press the dead-man again once the robot is back")
                    move, prompted, waiting_since = None, True, now
                if now - waiting_since > self.wait_s:
                    raise MotionAborted(f"calibration motion stopped: {link} for {self.wait_s:g} s")
                continue
            still = max(map(abs, state.qd_rad_s)) < STILL_RAD_S
            if not self.deadman.held(now):
                if move is not None:
                    self.driver.hold()
                    self.releases += 1
                    move = None
                    waiting_since = now
                    prompted = False
                if not prompted:
                    self.on_prompt("hold the dead-man (engage button) to move; release it to stop")
                    prompted = True
                if now - waiting_since > self.wait_s:
                    raise MotionAborted(f"nobody held the dead-man for {self.wait_s:g} s")
                continue
            if move is None:
                if not still:
                    continue          # stopping from a release: start again from rest
                move = JointMove(tuple(state.q_rad), target, self.speed_rad_s, self.accel_rad_s2)
                t, last_s = 0.0, now
                commanded = move.q_from
            lag = max(abs(a - c) for a, c in zip(state.q_rad, commanded))
            if lag > self.max_tracking_rad:
                self.driver.hold()
                raise MotionAborted(f"the arm is {lag:.3f} rad behind its target (limit {self.max_tracking_rad} rad)")
            t += min(now - last_s, self.max_step_s)
            last_s = now
            commanded = move.at(t)
            self.driver.servo_to(commanded)
            if t >= move.duration_s and still and max(abs(a - b) for a, b in zip(state.q_rad, target)) < ARRIVED_RAD:
                self.driver.hold()
                return
