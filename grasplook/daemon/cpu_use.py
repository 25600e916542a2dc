"""CPU use of the daemon's process and of every process it started, for `/health`.

Read from ``/proc/<pid>/stat`` (utime + stime, in clock ticks) at each `/health` request:
the share of one CPU each process used since the previous request (at least
``MIN_INTERVAL_S`` apart; the first request reports the average since the process started).
Linux only; elsewhere :meth:`CpuUse.status` says it is not available.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

PROC = Path("/proc")
MIN_INTERVAL_S = 0.5


def _stat(pid: int) -> tuple[str, int, float, float] | None:
    """(name, parent pid, CPU seconds, start time s since boot) of *pid*, None when it is gone."""
    try:
        raw = (PROC / str(pid) / "stat").read_text()
    except OSError:
        return None
    name = raw[raw.index("(") + 1:raw.rindex(")")]
    fields = raw[raw.rindex(")") + 2:].split()
    tick = os.sysconf("SC_CLK_TCK")
    return name, int(fields[1]), (int(fields[11]) + int(fields[12])) / tick, int(fields[19]) / tick


def _uptime_s() -> float:
    return float((PROC / "uptime").read_text().split()[0])


def _descendants(root: int) -> list[int]:
    parents: dict[int, int] = {}
    for entry in PROC.iterdir():
        if entry.name.isdigit():
            stat = _stat(int(entry.name))
            if stat is not None:
                parents[int(entry.name)] = stat[1]
    found, frontier = [], [root]
    while frontier:
        parent = frontier.pop()
        children = [pid for pid, ppid in parents.items() if ppid == parent]
        found.extend(children)
        frontier.extend(children)
    return sorted(found)


class CpuUse:
    def __init__(self, pid: int | None = None, clock=time.monotonic) -> None:
        self.pid = os.getpid() if pid is None else pid
        self._clock = clock
        self._previous: dict[int, tuple[float, float]] = {}  # pid → (CPU s, at clock s)
        self._cached: dict | None = None
        self._cached_at = -1e9

    def status(self) -> dict:
        """{"daemon": {...}, "children": [{pid, name, cpu_percent}]}; cpu_percent of one CPU."""
        if not (PROC / str(self.pid) / "stat").exists():
            return {"available": False, "reason": "no /proc (Linux only)"}
        now = self._clock()
        if self._cached is not None and now - self._cached_at < MIN_INTERVAL_S:
            return self._cached
        out: dict = {"available": True, "interval_s": None, "daemon": None, "children": []}
        current: dict[int, tuple[float, float]] = {}
        for pid in [self.pid, *_descendants(self.pid)]:
            stat = _stat(pid)
            if stat is None:
                continue
            name, _ppid, cpu_s, started_s = stat
            current[pid] = (cpu_s, now)
            if pid in self._previous:
                was_cpu, was_t = self._previous[pid]
                interval = now - was_t
            else:  # first sight: the average since the process started
                was_cpu, interval = 0.0, max(_uptime_s() - started_s, 1e-3)
            entry = {"pid": pid, "name": name, "cpu_percent": round(100.0 * (cpu_s - was_cpu) / max(interval, 1e-3), 1),
                     "cpu_s": round(cpu_s, 2)}
            if pid == self.pid:
                out["daemon"] = entry
                out["interval_s"] = round(interval, 3)
            else:
                out["children"].append(entry)
        self._previous = current
        self._cached, self._cached_at = out, now
        return out
