"""Host stalls: the moments the daemon's process was not scheduled at all.

A virtual machine's host can take the whole guest off its CPUs (we measured ~100 ms at a
time, up to about once a second, on shared 2-vCPU VMs). Nothing in the guest runs then,
whatever its priority: the operator's packets stop with the daemon, the robot's heartbeat
stops, and when the guest resumes every clock has jumped. Without this module the daemon
would blame the operator (``haptic_stale``) or the robot (``program_not_ready``).

:class:`StallMonitor` is a thread that wakes every ``period_s`` (work per wake-up: two clock
reads under a lock, so it may run under SCHED_FIFO beside the control loop). A wake-up later
than ``min_stall_s`` is a *stall* when the process also used almost no CPU time over the gap
(less than ``CPU_FRACTION`` of it): nothing in the process ran. That tells a host stall (or a
frozen cgroup, SIGSTOP) from the daemon stalling itself — a thread holding the GIL uses CPU
the whole time. Each stall is classified by the host's steal time over it (``/proc/stat``):
``vm`` when steal rose by at least half the gap, ``guest`` when it did not (the process was
frozen or not scheduled inside this machine). Both stop the arm the same way.

:meth:`StallMonitor.check` does the same from the control loop's thread, so a stall that
ended a moment ago is known even when the loop runs before the monitor's thread wakes.

The host may also take one of the VM's CPUs and not the other: the daemon runs on, and
whatever ran on that CPU — the operator's sender on the same machine, the mock robot — stops
for ~100 ms. The daemon sees only the silence (input gone stale). The host's steal time of that
one CPU (``/proc/stat`` ``cpuN``) tells it: :meth:`StallMonitor.vcpu_stall_between` finds a CPU
whose steal rose by the silence, and the stall is counted as kind ``vcpu``. The guest accounts
a CPU's steal only once the CPU runs again, so the question is asked again for a moment after
the silence (teleop/stall_names.py waits for the answer before naming the disengage).
"""

from __future__ import annotations

import collections
import logging
import math
import os
import threading
import time
from dataclasses import dataclass
from typing import Callable

log = logging.getLogger(__name__)

CPU_FRACTION = 0.5      # a gap over which the process used less CPU than this share was a stall
STEAL_FRACTION = 0.5    # steal (per CPU) at least this share of the gap: the VM's host took it
STEAL_READ_EVERY_S = 0.5
CPU_STEAL_READ_EVERY_S = 0.05  # per-CPU steal samples kept for vcpu_stall_between (~20 µs a read)
CPU_STEAL_KEEP = 64            # ~3 s of them
ADVICE = ("the host took this machine off its CPUs, or one of them (a VM on shared CPUs, or a frozen cgroup); the "
          "arm was stopped and the operator must release and press the engage button again. For teleoperation "
          "give the VM dedicated CPUs (CPU pinning, no overcommit) or run the daemon on bare metal "
          "(docs/deployment.md, Host stalls)")


@dataclass(frozen=True, slots=True)
class Stall:
    start_s: float           # monotonic: the last moment the process was seen running before it
    end_s: float             # monotonic: the first moment after
    cpu_s: float             # CPU time the whole process used over the gap
    steal_s: float | None    # the host's steal time over the gap, per CPU (None: not readable)
    cpu_steal_s: float | None = None  # the most any one CPU's steal rose over the gap
    cpu: int | None = None   # a ``vcpu`` stall: the CPU the host took (the daemon ran on the others)

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    @property
    def kind(self) -> str:
        """``vm`` (the host's steal time accounts for it), ``guest`` (frozen or not scheduled
        here) or ``vcpu`` (one CPU taken by the host; this process ran on, what ran there did not)."""
        if self.cpu is not None:
            return "vcpu"
        stolen = max(self.steal_s or 0.0, self.cpu_steal_s or 0.0)
        if (self.steal_s is not None or self.cpu_steal_s is not None) and stolen >= STEAL_FRACTION * self.duration_s:
            return "vm"
        return "guest"

    def as_event(self) -> dict:
        """The recording's ``events`` entry (trials/channels.py)."""
        event = {"event": "host_stall", "start_s": round(self.start_s, 6), "duration_s": round(self.duration_s, 6),
                 "kind": self.kind, "steal_s": None if self.steal_s is None else round(self.steal_s, 6)}
        if self.cpu is not None:
            event["cpu"] = self.cpu
        return event

    def describe(self) -> str:
        if self.cpu is not None:
            return (f"CPU {self.cpu} taken by the host for {self.duration_s * 1e3:.0f} ms (vcpu: the daemon ran on; "
                    f"what ran on that CPU, such as the operator's sender, did not)")
        steal = "" if self.steal_s is None else f", host steal +{self.steal_s * 1e3:.0f} ms"
        one = "" if self.cpu_steal_s is None else f", most on one CPU +{self.cpu_steal_s * 1e3:.0f} ms"
        return f"not scheduled for {self.duration_s * 1e3:.0f} ms ({self.kind}{steal}{one})"


def read_steal_s() -> float | None:
    """The host's steal time so far, summed over CPUs and divided by their count (s); None off Linux."""
    try:
        with open("/proc/stat", "rb") as f:
            fields = f.readline().split()
    except OSError:
        return None
    if len(fields) < 9 or fields[0] != b"cpu":
        return None
    return int(fields[8]) / os.sysconf("SC_CLK_TCK") / (os.cpu_count() or 1)


def read_cpu_steal_s() -> tuple[float, ...] | None:
    """Each CPU's steal time so far (``cpuN`` lines of /proc/stat), s; None off Linux."""
    try:
        with open("/proc/stat", "rb") as f:
            lines = f.read().split(b"\n")
    except OSError:
        return None
    tick_s = 1.0 / os.sysconf("SC_CLK_TCK")
    steal = tuple(int(fields[8]) * tick_s for fields in (line.split() for line in lines[1:])
                  if len(fields) > 8 and fields[0].startswith(b"cpu"))
    return steal or None


class StallMonitor:
    def __init__(self, *, period_s: float = 0.002, min_stall_s: float = 0.04, keep: int = 256,
                 clock: Callable[[], float] = time.monotonic, cpu_clock: Callable[[], float] = time.process_time,
                 steal: Callable[[], float | None] = read_steal_s,
                 cpu_steal: Callable[[], tuple[float, ...] | None] = read_cpu_steal_s,
                 on_stall: Callable[[Stall], None] | None = None) -> None:
        if not 0 < period_s < min_stall_s:
            raise ValueError(f"need 0 < period_s ({period_s}) < min_stall_s ({min_stall_s})")
        self.period_s = period_s
        self.min_stall_s = min_stall_s
        self._clock = clock
        self._cpu_clock = cpu_clock
        self._steal = steal
        self.on_stall = on_stall  # called with each Stall, from the thread that found it
        self._lock = threading.Lock()
        self._last_s = clock()
        self._last_cpu_s = cpu_clock()
        self._steal_at: tuple[float, float | None] = (self._last_s, steal())
        self._cpu_steal = cpu_steal
        self._cpu_steals: collections.deque[tuple[float, tuple[float, ...]]] = collections.deque(maxlen=CPU_STEAL_KEEP)
        self._sample_cpu_steal(self._last_s)
        self._vcpu_counted_s = -math.inf  # when the newest vcpu stall was counted
        self.recent: collections.deque[Stall] = collections.deque(maxlen=keep)
        self.count = 0
        self.total_s = 0.0
        self.longest_s = 0.0
        self.by_kind: collections.Counter[str] = collections.Counter()
        self.policy = "not started"
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # --- the one place a gap is judged, from either thread -------------------------------
    def check(self, now_s: float | None = None) -> Stall | None:
        """Note the time the process was last seen running; return the stall that just ended, if any."""
        with self._lock:
            now = self._clock() if now_s is None else now_s
            cpu = self._cpu_clock()
            gap = now - self._last_s
            used = cpu - self._last_cpu_s
            stall = None
            if gap >= self.min_stall_s and used < CPU_FRACTION * gap:
                steal_before_t, steal_before = self._steal_at
                steal_now = self._steal()
                steal = None if steal_now is None or steal_before is None else steal_now - steal_before
                cpu_steal = self._cpu_steal_rise(self._last_s)
                stall = Stall(self._last_s, now, used, steal, None if cpu_steal is None else cpu_steal[1])
                self._note(stall)
                self._steal_at = (now, steal_now)
            elif now - self._steal_at[0] >= STEAL_READ_EVERY_S:
                self._steal_at = (now, self._steal())
            if not self._cpu_steals or now - self._cpu_steals[-1][0] >= CPU_STEAL_READ_EVERY_S:
                self._sample_cpu_steal(now)
            if now > self._last_s:
                self._last_s, self._last_cpu_s = now, cpu
        if stall is not None and self.on_stall is not None:
            self.on_stall(stall)
        return stall

    def _sample_cpu_steal(self, now_s: float) -> None:
        steal = self._cpu_steal()
        if steal is not None:
            self._cpu_steals.append((now_s, steal))

    def _cpu_steal_rise(self, since_s: float, now: tuple[float, ...] | None = None) -> tuple[int, float] | None:
        """(CPU, seconds): the CPU whose steal rose most from the newest sample at or before
        *since_s* to *now* (read if not given), and by how much; None without a sample that old
        (or off Linux). Called with the lock held."""
        base = None
        for t_s, steal in reversed(self._cpu_steals):
            if t_s <= since_s:
                base = steal
                break
        now = self._cpu_steal() if now is None else now
        if base is None or now is None or len(now) != len(base):
            return None
        rise = [b - a for a, b in zip(base, now)]
        cpu = max(range(len(rise)), key=rise.__getitem__)
        return cpu, rise[cpu]

    def vcpu_stall_between(self, t0_s: float, t1_s: float, min_steal_s: float) -> Stall | None:
        """A stall of one CPU that this process ran through: some CPU's steal rose by at least
        *min_steal_s* since *t0_s* (the last packet of an input that then went silent, say).
        Counted (kind ``vcpu``) and reported like any stall when found; ask again a moment later
        when not (a CPU's steal is accounted once it runs again)."""
        with self._lock:
            now = self._cpu_steal()
            if now is None:
                return None
            # the steal a vcpu stall found before is not found again by a silence that began earlier
            rise = self._cpu_steal_rise(max(t0_s, self._vcpu_counted_s), now)
            if rise is None or rise[1] < min_steal_s:
                return None
            cpu, stolen_s = rise
            stall = Stall(t0_s, min(t1_s, t0_s + stolen_s), 0.0, None, stolen_s, cpu)
            self._note(stall)
            self._vcpu_counted_s = self._clock()
            self._cpu_steals.append((self._vcpu_counted_s, now))
        if self.on_stall is not None:
            self.on_stall(stall)
        return stall

    def _note(self, stall: Stall) -> None:
        self.recent.append(stall)
        self.count += 1
        self.total_s += stall.duration_s
        self.longest_s = max(self.longest_s, stall.duration_s)
        self.by_kind[stall.kind] += 1
        what = stall.describe() if stall.cpu is not None else f"the daemon was {stall.describe()}"
        if self.count == 1:
            log.warning("host stall: %s; %s", what, ADVICE)
        else:
            log.info("host stall %d: %s", self.count, what)

    def stall_between(self, t0_s: float, t1_s: float) -> Stall | None:
        """The newest stall overlapping (t0_s, t1_s], after checking for one that just ended."""
        self.check()
        with self._lock:
            for stall in reversed(self.recent):  # not in end order: a vcpu stall is found after it ended
                if stall.end_s > t0_s and stall.start_s <= t1_s:
                    return stall
        return None

    # --- the thread ------------------------------------------------------------------------
    def start(self, priority: int = 0) -> None:
        """Start the monitor thread, under SCHED_FIFO at *priority* where allowed (0: as created)."""
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, args=(priority,), name="stall-monitor", daemon=True)
        self._thread.start()

    def serving(self, priority: int) -> None:
        """Once the daemon serves: the monitor thread at *priority* again (the daemon's
        start-up gave every helper its class) and the gap so far forgotten (start-up's
        settling holds the GIL; it is not the host's doing)."""
        thread = self._thread
        if thread is not None and thread.native_id is not None and priority > 0 and hasattr(os, "SCHED_FIFO"):
            try:
                os.sched_setscheduler(thread.native_id, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK,
                                      os.sched_param(priority))
                self.policy = f"fifo {priority}"
            except OSError as exc:
                log.debug("stall monitor keeps its class: %s", exc)
        with self._lock:
            self._last_s, self._last_cpu_s = self._clock(), self._cpu_clock()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None

    def _run(self, priority: int) -> None:
        self.policy = _set_own_priority(priority)
        with self._lock:  # time spent starting the thread is not a stall
            self._last_s, self._last_cpu_s = self._clock(), self._cpu_clock()
        while not self._stop.wait(self.period_s):
            self.check()

    def status(self) -> dict:
        """For /health: how many stalls, how long, the latest."""
        with self._lock:
            last = self.recent[-1] if self.recent else None
            return {"count": self.count, "total_ms": round(self.total_s * 1e3, 1),
                    "longest_ms": round(self.longest_s * 1e3, 1), "by_kind": dict(self.by_kind),
                    "last": None if last is None else {
                        "ago_s": round(self._clock() - last.end_s, 3), "duration_ms": round(last.duration_s * 1e3, 1),
                        "kind": last.kind,
                        "steal_ms": None if last.steal_s is None else round(last.steal_s * 1e3, 1)},
                    "min_stall_ms": round(self.min_stall_s * 1e3, 1), "monitor": self.policy}


def _set_own_priority(priority: int) -> str:
    if priority <= 0 or not hasattr(os, "SCHED_FIFO"):
        return "other"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority))
        return f"fifo {priority}"
    except OSError as exc:
        log.debug("stall monitor without SCHED_FIFO: %s", exc)
        return "other"
