"""The host-stall monitor: a gap in which the process used no CPU is a stall, one it spent
holding the GIL is not; stalls are found by time window; a real SIGSTOP is seen as one."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from grasplook.daemon.stalls import Stall, StallMonitor


class Clocks:
    """Wall, process CPU and steal clocks; ``cpus``: each CPU's steal (the machine's is their mean)."""

    def __init__(self):
        self.t = 100.0
        self.cpu = 5.0
        self.cpus = [1.0, 1.0]

    @property
    def steal(self):
        return sum(self.cpus) / len(self.cpus)

    def advance(self, wall_s, cpu_s=0.0, steal_s=0.0, cpu_steal=None):
        """``steal_s`` on every CPU, or ``cpu_steal`` = (CPU, s) on one."""
        self.t += wall_s
        self.cpu += cpu_s
        self.cpus = [c + steal_s for c in self.cpus]
        if cpu_steal is not None:
            self.cpus[cpu_steal[0]] += cpu_steal[1]


def monitor(clocks, **kw):
    return StallMonitor(clock=lambda: clocks.t, cpu_clock=lambda: clocks.cpu, steal=lambda: clocks.steal,
                        cpu_steal=lambda: tuple(clocks.cpus), **kw)


def test_a_gap_without_cpu_is_a_stall_and_one_with_cpu_is_not():
    c = Clocks()
    m = monitor(c)
    c.advance(0.002, cpu_s=0.0001)
    assert m.check() is None  # an ordinary wake-up
    c.advance(0.120, cpu_s=0.001)
    stall = m.check()
    assert stall is not None and stall.duration_s == pytest.approx(0.120) and stall.kind == "guest"
    c.advance(0.120, cpu_s=0.110)  # a thread held the GIL the whole time: the daemon's own doing
    assert m.check() is None
    assert m.count == 1 and m.status()["longest_ms"] == pytest.approx(120.0)


def test_steal_time_over_the_gap_marks_a_vm_stall():
    c = Clocks()
    m = monitor(c)
    c.advance(0.100, steal_s=0.095)
    stall = m.check()
    assert stall.kind == "vm" and stall.steal_s == pytest.approx(0.095)
    assert "host steal +95 ms" in stall.describe()
    assert m.status()["by_kind"] == {"vm": 1}


def test_a_gap_with_one_cpu_stolen_is_a_vm_stall_too():
    c = Clocks()
    m = monitor(c)
    c.advance(0.100, cpu_steal=(1, 0.100))  # the mean over two CPUs is half the gap: one CPU's is all of it
    stall = m.check()
    assert stall.kind == "vm" and stall.steal_s == pytest.approx(0.05) and stall.cpu_steal_s == pytest.approx(0.1)


def test_one_cpu_taken_while_the_process_ran_is_a_vcpu_stall():
    c = Clocks()
    seen = []
    m = monitor(c, on_stall=seen.append)
    for _ in range(30):  # running: wake-ups, per-CPU steal sampled every 50 ms
        c.advance(0.002, cpu_s=0.001)
        m.check()
    t0 = c.t  # the sender's last packet; then its CPU is taken for 110 ms, this process runs on
    for _ in range(60):
        c.advance(0.002, cpu_s=0.001)
        m.check()
    assert m.vcpu_stall_between(t0, c.t, 0.05) is None and m.count == 0  # not accounted yet
    c.advance(0.002, cpu_s=0.001, cpu_steal=(0, 0.110))  # the CPU runs again: its steal shows
    m.check()
    stall = m.vcpu_stall_between(t0, c.t, 0.05)
    assert stall is not None and stall.kind == "vcpu" and stall.cpu == 0
    assert stall.duration_s == pytest.approx(0.110) and "CPU 0 taken by the host for 110 ms" in stall.describe()
    assert m.count == 1 and m.status()["by_kind"] == {"vcpu": 1} and seen == [stall]
    assert stall.as_event()["kind"] == "vcpu" and stall.as_event()["cpu"] == 0
    c.advance(0.02, cpu_s=0.01)
    assert m.vcpu_stall_between(t0, c.t, 0.05) is None and m.count == 1  # that steal is counted once


def test_steal_before_the_silence_or_too_little_of_it_is_no_vcpu_stall():
    c = Clocks()
    m = monitor(c)
    c.advance(0.06, cpu_s=0.05, cpu_steal=(1, 0.2))  # stolen long before the window
    m.check()
    c.advance(0.06, cpu_s=0.05)
    m.check()
    t0 = c.t
    c.advance(0.15, cpu_s=0.1, cpu_steal=(1, 0.03))  # 30 ms: too little to explain 100 ms of silence
    m.check()
    assert m.vcpu_stall_between(t0, c.t, 0.05) is None and m.count == 0


def test_a_gap_shorter_than_the_threshold_is_not_a_stall():
    c = Clocks()
    m = monitor(c, min_stall_s=0.04)
    c.advance(0.039)
    assert m.check() is None and m.count == 0


def test_stall_between_finds_a_stall_overlapping_the_window_only():
    c = Clocks()
    m = monitor(c)
    c.advance(0.150)  # stalled over (100.0, 100.15]
    m.check()
    c.advance(1.0, cpu_s=0.5)
    m.check()
    assert m.stall_between(99.9, 100.05) is not None
    assert m.stall_between(100.10, 101.0) is not None
    assert m.stall_between(100.2, 101.1) is None
    assert m.stall_between(99.0, 99.99) is None


def test_stall_between_sees_a_stall_the_thread_has_not_woken_to_see_yet():
    c = Clocks()
    m = monitor(c)
    c.advance(0.200)  # the control loop runs first after the stall
    assert isinstance(m.stall_between(c.t - 0.15, c.t), Stall)
    assert m.count == 1
    assert m.check() is None  # the monitor's own wake-up does not count it twice


def test_period_must_be_below_the_threshold():
    with pytest.raises(ValueError, match="period_s"):
        StallMonitor(period_s=0.05, min_stall_s=0.04)


def test_a_thread_holding_the_gil_is_not_a_host_stall():
    """sum() over a long range holds the GIL: the monitor thread wakes late, but the process
    used the CPU all along. Tried up to three times: a real host stall (or the suite's stall
    emulator) may land inside a try."""
    for _ in range(3):
        m = StallMonitor(period_s=0.002, min_stall_s=0.03)
        m.start()
        try:
            time.sleep(0.02)
            started = time.monotonic()
            sum(range(6_000_000))  # ~100 ms with the GIL held
            held_s = time.monotonic() - started
            time.sleep(0.02)
        finally:
            m.stop()
        if held_s > 0.04 and m.count == 0:
            return
    pytest.fail(f"a GIL-holding thread counted as a host stall (held {held_s * 1e3:.0f} ms, {m.status()})")


CHILD = """
import json, sys, time
from grasplook.daemon.stalls import StallMonitor
m = StallMonitor()
m.start()
print("ready", flush=True)
sys.stdin.readline()
time.sleep(0.05)
m.stop()
print(json.dumps([[s.start_s, s.end_s, s.cpu_s] for s in m.recent]), flush=True)
"""


def test_a_stopped_process_counts_the_stop_as_a_stall():
    """SIGSTOP freezes every thread of the process, as a host stall or a cgroup freezer does."""
    child = subprocess.Popen([sys.executable, "-c", CHILD], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "ready"
        time.sleep(0.05)
        stopped = time.monotonic()
        os.kill(child.pid, signal.SIGSTOP)
        time.sleep(0.15)
        os.kill(child.pid, signal.SIGCONT)
        resumed = time.monotonic()
        child.stdin.write("\n")
        child.stdin.flush()
        stalls = json.loads(child.stdout.readline())
    finally:
        child.kill()
        child.wait(5)
    covering = [s for s in stalls if s[0] <= stopped + 0.01 and s[1] >= resumed - 0.01]
    assert covering, f"the 150 ms stop is not among the stalls {stalls} (stopped {stopped}, resumed {resumed})"
    assert covering[0][2] < 0.5 * (covering[0][1] - covering[0][0])
