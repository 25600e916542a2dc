"""Which disengages a host stall caused: named ``host_stall``, not blamed on the operator or the robot.

The control loop asks here whenever it disengages for a reason a stall can cause
(grasplook/daemon/stalls.py finds the stalls):

- the daemon was not scheduled (``stall_between``): input that went stale over that time, and
  the servo program halted by its watchdog just after a stall long enough to trip it
  (``program_not_ready`` within STALL_AFTERMATH_S of the stall's end);
- the host took the CPU the operator's sender ran on while the daemon ran on
  (``vcpu_stall_between``): the input went stale, and only that CPU's steal time says why. The
  guest accounts a CPU's steal when the CPU runs again, so a stale verdict is *pending* for up
  to VCPU_STEAL_WAIT_S (the arm is stopped meanwhile all the same) and named then, or at once
  when the operator engages again.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Protocol

log = logging.getLogger("grasplook.control")

# Faults a host stall causes on its own: the servo program's watchdog halts it when the
# daemon's heartbeats stop for its watchdog time (a stall at least `fault_min_s` long), and
# the daemon sees the halt in the first state packages after it runs again: within
# STALL_AFTERMATH_S of the stall's end. A fault later than that is the robot's.
STALL_FAULTS = ("program_not_ready",)
STALL_AFTERMATH_S = 0.25
VCPU_STEAL_WAIT_S = 0.3        # how long a stale verdict waits for a taken CPU's steal to show
VCPU_STEAL_FRACTION = 0.5      # of stale_s: the steal one CPU must show to explain the silence
VCPU_STEAL_ASK_EVERY_S = 0.02  # each ask reads /proc/stat (tens of µs): not every controller cycle


class Stall(Protocol):
    """What the stall finders return (grasplook.daemon.stalls.Stall)."""

    @property
    def duration_s(self) -> float: ...
    def describe(self) -> str: ...


class StallNames:
    """``stall_between(t0, t1)``: the stall of the daemon overlapping that time, if any;
    ``vcpu_stall_between(t0, t1, min_steal_s)``: a stall of one CPU since t0 the daemon ran
    through; ``fault_min_s``: a stall this long can trip the program's watchdog. Each found
    stall adds one to ``counters["host_stall"]``."""

    def __init__(self, counters: dict, *, stall_between: Callable[[float, float], Stall | None] | None = None,
                 vcpu_stall_between: Callable[[float, float, float], Stall | None] | None = None,
                 fault_min_s: float = 0.05) -> None:
        self.counters = counters
        self._stall_between = stall_between
        self._vcpu_stall_between = vcpu_stall_between
        self._fault_min_s = fault_min_s
        self._pending: tuple[float, float, float] | None = None  # (silent since, disengaged at, stale_s)
        self._asked_s = -math.inf

    @property
    def pending(self) -> bool:
        return self._pending is not None

    def fault(self, fault: str, now_s: float) -> str:
        """The name of a robot fault seen now."""
        if fault not in STALL_FAULTS:
            return fault
        return self._unless_stall(fault, now_s - STALL_AFTERMATH_S, now_s, self._fault_min_s)

    def stale(self, silent_since_s: float, now_s: float, stale_s: float) -> str | None:
        """The name of input silent since *silent_since_s*, judged stale now; None while it
        waits for a CPU's steal to show (then ask :meth:`name_pending`)."""
        reason = self._unless_stall("haptic_stale", silent_since_s, now_s)
        if reason != "haptic_stale" or self._vcpu_stall_between is None:
            return reason
        self._pending = (silent_since_s, now_s, stale_s)
        named = self.name_pending(now_s)
        return None if named is None else named[0]

    def name_pending(self, now_s: float, final: bool = False) -> tuple[str, float] | None:
        """(name, the disengage's time) once the pending stale verdict is named: ``host_stall``
        when a CPU's steal explains the silence, ``haptic_stale`` when VCPU_STEAL_WAIT_S passed
        (or ``final``: the operator engages again) without; None while it still waits."""
        assert self._pending is not None and self._vcpu_stall_between is not None
        silent_since_s, disengaged_s, stale_s = self._pending
        done = final or now_s - disengaged_s >= VCPU_STEAL_WAIT_S
        if not done and now_s - self._asked_s < VCPU_STEAL_ASK_EVERY_S:
            return None
        self._asked_s = now_s
        stall = self._vcpu_stall_between(silent_since_s, now_s, VCPU_STEAL_FRACTION * stale_s)
        if stall is None and not done:
            return None
        self._pending = None
        if stall is None:
            return "haptic_stale", disengaged_s
        self.counters["host_stall"] += 1
        log.info("haptic_stale after a host stall (%s)", stall.describe())
        return "host_stall", disengaged_s

    def _unless_stall(self, reason: str, t0_s: float, t1_s: float, min_s: float = 0.0) -> str:
        """``host_stall`` when the process was not scheduled in (t0_s, t1_s], for at least *min_s*."""
        if self._stall_between is None:
            return reason
        stall = self._stall_between(t0_s, t1_s)
        if stall is None or stall.duration_s < min_s:
            return reason
        self.counters["host_stall"] += 1
        log.info("%s after a host stall (%s)", reason, stall.describe())
        return "host_stall"
