"""Operating-system scheduling for the control path: SCHED_FIFO, CPU pinning, lowest class
for helpers, and garbage-collector pauses (docs/deployment.md).

- :func:`raise_priority` puts the *calling thread* (the event loop's) under ``SCHED_FIFO``
  with ``SCHED_RESET_ON_FORK``: every thread and process it creates afterwards starts at
  ``SCHED_OTHER`` (Linux threads otherwise inherit the creator's policy), so only the control
  path is real-time. With a CPU given, the calling thread is pinned to it and threads started
  later through :mod:`threading` (thread pools, the recorder's writer) move to the other CPUs.
- :func:`lowest_priority` is for perception's child processes: ``SCHED_IDLE`` (they run only
  when nothing else wants the core), else nice 19.
- :class:`GcPauses` measures every collection (``gc.callbacks``): the longest pause is the
  figure that matters to a 2 ms cycle.

Linux only for the policies; elsewhere each call reports why it did nothing.
"""

from __future__ import annotations

import gc
import logging
import os
import sys
import threading
import time
from dataclasses import asdict, dataclass, field, replace

from grasplook.cpu_wakeup import WakeupLatency

log = logging.getLogger(__name__)

RTPRIO_HINT = ("allow it with a line '<user> - rtprio 99' in /etc/security/limits.conf (log in again), "
               "LimitRTPRIO=99 in a systemd unit, or run as root")
FALLBACK_NICENESS = 19
#: Set by :func:`raise_priority` when it pins the control thread: the CPUs a child process
#: started from that thread moves to (:func:`lowest_priority`), as "0,2,3".
HELPER_CPUS_ENV = "GLRT_HELPER_CPUS"  # not GRASPLOOK_*: those are configuration keys

#: The class perception's children run in (``[daemon] child_class``), handed to them in the
#: environment under its own override name, so a child spawned by a test or a tool that never
#: read the config file still honours it. "idle": SCHED_IDLE (the default, for a lab PC);
#: "normal": the normal class — for machines where other CPU-bound programs would starve an
#: idle-class child completely (the test suite, run beside CPU hogs).
CHILD_CLASS_ENV = "GRASPLOOK_DAEMON__CHILD_CLASS"
CHILD_CLASSES = ("idle", "normal")


def set_child_class(child_class: str) -> str | None:
    """The class for child processes started from now on (see CHILD_CLASS_ENV). Returns what
    was set before (None: nothing), for :func:`restore_child_class`."""
    if child_class not in CHILD_CLASSES:
        raise ValueError(f"child class {child_class!r} is not one of {CHILD_CLASSES}")
    previous = os.environ.get(CHILD_CLASS_ENV)
    os.environ[CHILD_CLASS_ENV] = child_class
    return previous


def restore_child_class(previous: str | None) -> None:
    """Undo :func:`set_child_class`: a daemon run inside a longer-lived process (a test, a
    tool) must not leave its class to the children that process starts later."""
    if previous is None:
        os.environ.pop(CHILD_CLASS_ENV, None)
    else:
        os.environ[CHILD_CLASS_ENV] = previous


@dataclass(frozen=True)
class Scheduling:
    """What :func:`raise_priority` achieved, for /health and the start-up log."""

    policy: str                 # "fifo" or "other"
    priority: int               # SCHED_FIFO priority, 0 under SCHED_OTHER
    cpu: int | None             # the CPU the control thread is pinned to
    other_cpus: tuple[int, ...] | None  # where threads started later run (None: not restricted)
    reason: str | None = None   # why it is not what was asked
    previous: tuple | None = field(default=None, repr=False, compare=False)  # for restore()
    wakeup: WakeupLatency | None = field(default=None, repr=False, compare=False)  # held while serving

    def as_dict(self) -> dict:
        out = {k: v for k, v in asdict(self).items() if k not in ("previous", "wakeup")}
        out["cpu_wakeup_latency"] = None if self.wakeup is None else self.wakeup.as_dict()
        return out


def restore(scheduling: Scheduling) -> None:
    """Undo :func:`raise_priority` for the calling thread (a daemon run inside a longer-lived
    process, e.g. a test, must not leave it real-time), and drop the wake-up latency request."""
    if scheduling.wakeup is not None:
        scheduling.wakeup.release()
    if scheduling.previous is None:
        return
    policy, param, cpus = scheduling.previous
    try:
        if scheduling.policy == "fifo":
            os.sched_setscheduler(0, policy, param)
        threading.setprofile(None)
        if cpus is not None:
            os.sched_setaffinity(0, cpus)
            os.environ.pop(HELPER_CPUS_ENV, None)
    except OSError as exc:
        log.warning("could not restore the thread's scheduling: %s", exc)


def raise_priority(priority: int, cpu: int | None = None, helper_nice: int | None = None,
                   helper_priority: int = 0) -> Scheduling:
    """SCHED_FIFO at *priority* (1-99; 0 = leave the policy alone) for the calling thread,
    pinned to *cpu* (None = not pinned). With *helper_nice*, every other thread of the process,
    now and later, gets that niceness: they share the GIL with the control thread, and one
    the scheduler preempts while it holds the GIL stalls the loop until it runs again (a
    negative value needs root, CAP_SYS_NICE or LimitNICE=). With *helper_priority* (1 to
    *priority* - 1) they run under SCHED_FIFO at that priority instead: below the control
    thread, but never preempted by ordinary programs while they hold the GIL. Never raises: a
    refusal is logged and returned."""
    reason = None
    policy, applied = "other", 0
    other: tuple[int, ...] | None = None
    pinned = None
    previous = None
    if hasattr(os, "sched_getscheduler"):
        previous = (os.sched_getscheduler(0), os.sched_getparam(0),
                    os.sched_getaffinity(0) if cpu is not None else None)
    if cpu is not None:
        pinned, other, reason = _pin(cpu)
    nice_reason = None
    helper_priority = helper_priority if 0 < helper_priority < priority else 0
    if helper_nice is not None or helper_priority:
        nice_reason = _renice_helpers(helper_nice, helper_priority)
        _install_thread_hook(other, helper_nice, helper_priority)
    elif other is not None:
        _install_thread_hook(other, None, 0)
    if priority > 0:
        if not hasattr(os, "SCHED_FIFO"):
            reason = f"SCHED_FIFO is not available on {sys.platform}"
        else:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority))
                policy, applied = "fifo", priority
            except PermissionError:
                reason = f"SCHED_FIFO priority {priority} refused (no rtprio limit): {RTPRIO_HINT}"
            except OSError as exc:
                reason = f"SCHED_FIFO priority {priority} refused: {exc}"
    if nice_reason is not None:
        log.warning("helper threads keep their niceness: %s", nice_reason)
    if reason is not None:
        log.warning("control loop runs without real-time scheduling: %s", reason)
    elif applied:
        log.info("control loop thread under SCHED_FIFO priority %d%s", applied,
                 f", pinned to CPU {pinned}" if pinned is not None else "")
    return Scheduling(policy, applied, pinned, other, reason, previous)


def _pin(cpu: int) -> tuple[int | None, tuple[int, ...] | None, str | None]:
    if not hasattr(os, "sched_setaffinity"):
        return None, None, f"CPU pinning is not available on {sys.platform}"
    allowed = os.sched_getaffinity(0)
    if cpu not in allowed:
        return None, None, f"CPU {cpu} is not among this process's CPUs {sorted(allowed)}"
    os.sched_setaffinity(0, {cpu})  # pid 0: this thread only
    other = tuple(sorted(allowed - {cpu})) or None
    if other is not None:
        os.environ[HELPER_CPUS_ENV] = ",".join(map(str, other))
    return cpu, other, None


_OPTED_OUT: set[int] = set()  # native ids of threads that asked to stay ordinary (leave_realtime)


def leave_realtime() -> None:
    """For a thread that does bulk work (video encoding): ordinary scheduling for it alone,
    now and whatever raise_priority does to the helpers later."""
    _OPTED_OUT.add(threading.get_native_id())
    if hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass


def _helper_settings(tid: int, nice: int | None, priority: int) -> None:
    if tid in _OPTED_OUT:
        return
    if priority:
        os.sched_setscheduler(tid, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority))
    elif nice is not None:
        os.setpriority(os.PRIO_PROCESS, tid, nice)


def _renice_helpers(nice: int | None, priority: int) -> str | None:
    """Give every other live thread of this process the helpers' niceness or SCHED_FIFO priority
    (Linux: per thread)."""
    me = threading.get_native_id()
    for thread in threading.enumerate():
        tid = thread.native_id
        if tid is None or tid == me:
            continue
        try:
            _helper_settings(tid, nice, priority)
        except PermissionError:
            return (f"SCHED_FIFO {priority}" if priority else f"niceness {nice}") + \
                " refused: set LimitNICE=/LimitRTPRIO= in the unit, 'nice'/'rtprio' in /etc/security/limits.conf, " \
                "or run as root"
        except (OSError, AttributeError) as exc:
            return str(exc)
    return None


def _install_thread_hook(cpus: tuple[int, ...] | None, nice: int | None, priority: int) -> None:
    """A profile hook that runs once at the start of each new threading.Thread: off the
    control CPU, at the helpers' niceness; then it removes itself (no profiling cost)."""
    def hook(frame, event, arg):
        sys.setprofile(None)
        try:
            if cpus is not None:
                os.sched_setaffinity(0, set(cpus))
            _helper_settings(threading.get_native_id(), nice, priority)
        except OSError:
            pass
    threading.setprofile(hook)


def off_the_control_cpu() -> None:
    """Move the calling thread (or a child's main thread) off the control CPU when the daemon
    pinned one (HELPER_CPUS_ENV)."""
    helper_cpus = os.environ.get(HELPER_CPUS_ENV)
    if helper_cpus and hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(0, {int(c) for c in helper_cpus.split(",")})
        except (OSError, ValueError):
            pass


def lowest_priority() -> str:
    """Put the calling process (a perception child) in the lowest class: SCHED_IDLE where
    there is one, else nice 19 (``[daemon] child_class = "normal"``: unchanged); off the control
    CPU when the parent pinned one. Returns the class."""
    off_the_control_cpu()
    if os.environ.get(CHILD_CLASS_ENV, "idle") == "normal":
        return "normal"
    if hasattr(os, "SCHED_IDLE"):
        try:
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
            return "idle"
        except OSError:
            pass
    try:
        os.nice(FALLBACK_NICENESS - os.nice(0))
        return f"nice {FALLBACK_NICENESS}"
    except (AttributeError, OSError):
        return "unchanged"


def thread_policy() -> str:
    """The calling thread's policy name (for tests and /health)."""
    if not hasattr(os, "sched_getscheduler"):
        return "unknown"
    policy = os.sched_getscheduler(0) & ~getattr(os, "SCHED_RESET_ON_FORK", 0)
    names = {getattr(os, n): n.removeprefix("SCHED_").lower()
             for n in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH", "SCHED_IDLE") if hasattr(os, n)}
    return names.get(policy, str(policy))


class GcPauses:
    """Every garbage collection's duration, from ``gc.callbacks`` (per generation), and the
    longest one run by the thread that installed it (the event loop's) apart from those other
    threads ran: a collection holds the GIL, so one in a thread the scheduler preempts stalls
    the loop for longer than it takes."""

    def __init__(self) -> None:
        self.count = [0, 0, 0]
        self.max_s = [0.0, 0.0, 0.0]
        self.max_loop_s = 0.0
        self.max_other_s = 0.0
        self.total_s = 0.0
        self.max_cpu_s = 0.0  # CPU time of the longest: the collection's own cost, without preemption
        self._started = 0
        self._started_cpu = 0
        self._loop_thread = threading.get_ident()
        self._installed = False

    def install(self) -> GcPauses:
        if not self._installed:
            self._loop_thread = threading.get_ident()
            gc.callbacks.append(self._callback)
            self._installed = True
        return self

    def uninstall(self) -> None:
        if self._installed:
            gc.callbacks.remove(self._callback)
            self._installed = False

    def _callback(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._started = time.perf_counter_ns()
            self._started_cpu = time.thread_time_ns()
            return
        dt = (time.perf_counter_ns() - self._started) * 1e-9
        cpu = (time.thread_time_ns() - self._started_cpu) * 1e-9
        g = info["generation"]
        self.count[g] += 1
        self.total_s += dt
        self.max_s[g] = max(self.max_s[g], dt)
        self.max_cpu_s = max(self.max_cpu_s, cpu)
        if threading.get_ident() == self._loop_thread:
            self.max_loop_s = max(self.max_loop_s, dt)
        else:
            self.max_other_s = max(self.max_other_s, dt)

    def status(self) -> dict:
        return {"collections": list(self.count), "max_pause_ms": [round(v * 1e3, 3) for v in self.max_s],
                "max_pause_loop_thread_ms": round(self.max_loop_s * 1e3, 3),
                "max_pause_other_threads_ms": round(self.max_other_s * 1e3, 3),
                "max_cpu_ms": round(self.max_cpu_s * 1e3, 3), "automatic": gc.isenabled(),
                "total_ms": round(self.total_s * 1e3, 1), "frozen_objects": gc.get_freeze_count(),
                "thresholds": list(gc.get_threshold())}


def serving(daemon, heavy_threads: bool = False) -> Scheduling:
    """What the daemon does once it serves, from ``[daemon]`` (*daemon*: DaemonSettings):
    everything built at start-up frozen out of the collector's generations, the GIL switch
    interval, :func:`raise_priority`, and the CPU wake-up latency request (:func:`restore`
    undoes the last two). *heavy_threads*: some helper thread does bulk CPU
    work (an in-thread detector), so helpers get only the niceness, never SCHED_FIFO."""
    settle_heap()
    sys.setswitchinterval(daemon.gil_switch_interval_ms * 1e-3)
    scheduling = raise_priority(daemon.realtime_priority, None if daemon.cpu < 0 else daemon.cpu,
                                daemon.helper_nice if daemon.realtime_priority else None,
                                0 if heavy_threads else daemon.helper_priority)
    return replace(scheduling, wakeup=WakeupLatency(daemon.cpu_wakeup_latency_us).hold())


class LoopCollector:
    """Automatic collection off; the event loop thread collects instead, at its own pace.

    Python's collector runs in whichever thread allocates past the threshold, holding the GIL
    for the whole collection. In a helper thread the scheduler may preempt it mid-way, and
    the control loop then waits for the GIL for as long as the helper is off the CPU (we saw
    hundreds of milliseconds beside other programs). Here the young generation is collected
    every ``young_interval_s`` on the loop thread (real-time, never preempted by ordinary
    programs, so each takes what it costs: well under a millisecond), the middle one every
    ``middle_every`` of those, and everything every ``full_interval_s`` (0 = never).
    """

    def __init__(self, young_interval_s: float = 0.01, middle_every: int = 10, full_interval_s: float = 600.0) -> None:
        self.young_interval_s = young_interval_s
        self.middle_every = max(1, middle_every)
        self.full_interval_s = full_interval_s

    @classmethod
    def from_settings(cls, daemon) -> LoopCollector | None:
        """From ``[daemon]``; None when ``gc_young_interval_ms`` is 0 (Python's own collector)."""
        if daemon.gc_young_interval_ms <= 0:
            return None
        return cls(daemon.gc_young_interval_ms * 1e-3, full_interval_s=daemon.gc_full_interval_s)

    async def run(self) -> None:
        import asyncio

        was_enabled = gc.isenabled()
        gc.disable()
        n = 0
        next_full = time.monotonic() + self.full_interval_s
        try:
            while True:
                await asyncio.sleep(self.young_interval_s)
                n += 1
                if self.full_interval_s > 0 and time.monotonic() >= next_full:
                    gc.collect(2)
                    next_full = time.monotonic() + self.full_interval_s
                else:
                    gc.collect(1 if n % self.middle_every == 0 else 0)
        finally:
            if was_enabled:
                gc.enable()


def status(scheduling: Scheduling | None, gc_pauses: GcPauses) -> dict:
    """For /health: how the control thread is scheduled (None until serving) and GC pauses."""
    return {"scheduling": None if scheduling is None else scheduling.as_dict(), "gc": gc_pauses.status()}


def settle_heap() -> None:
    """After start-up: collect once, then freeze what survives (modules, models, the app's
    objects) so later collections never walk it."""
    gc.collect()
    gc.freeze()
