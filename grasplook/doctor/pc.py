"""The PC's checks: real-time priority allowed, CPU governor, /dev/cpu_dma_latency, clock sync,
free disk for recording, host stalls, the server's ports free (docs/deployment.md says why each).

Everything the checks read of the machine goes through :class:`Host`, so tests can describe a
machine instead of depending on the one they run on. Nothing is changed: no priority is raised,
/dev/cpu_dma_latency is not opened, the governor is only read.
"""

from __future__ import annotations

import ctypes
import errno
import os
import resource
import shutil
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from grasplook.config import Settings
from grasplook.doctor.result import Check, fail, ok, warn

CAP_SYS_NICE = 23
TIME_ERROR = 5          # adjtimex(2): the clock is not synchronised
DISK_WARN_H = 4.0       # less free disk than this many hours of recording: warn
DISK_FAIL_H = 0.5
JPEG_BYTES_PER_PIXEL = 0.12   # a 1280x720 camera frame at quality 80 is ~110 kB
STATE_BYTES = 400              # one recorded robot state (joints, targets, modes) with its framing
HAPTIC_RATE_HZ = 500.0
HAPTIC_BYTES = 120


def _capability_effective(bit: int) -> bool:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("CapEff:"):
                return bool(int(line.split()[1], 16) >> bit & 1)
    except (OSError, ValueError):
        pass
    return False


def _clock_synchronised() -> bool | None:
    """adjtimex(2) with modes = 0 only reads; TIME_ERROR means not synchronised. None: unknown."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        buffer = ctypes.create_string_buffer(512)  # struct timex is ~208 bytes; modes = 0: read only
        state = libc.adjtimex(buffer)
    except (OSError, AttributeError):
        return None
    return None if state < 0 else state != TIME_ERROR


def _sample_stalls(duration_s: float) -> tuple[int, float, str]:
    """Run the daemon's own stall monitor for ``duration_s``: (stalls, longest s, the longest described)."""
    from grasplook.daemon.stalls import StallMonitor

    monitor = StallMonitor()
    seen: list = []
    monitor.on_stall = seen.append
    monitor.start()
    try:
        time.sleep(duration_s)
    finally:
        monitor.stop()
    longest = max(seen, key=lambda s: s.duration_s, default=None)
    return len(seen), (longest.duration_s if longest else 0.0), (longest.describe() if longest else "")


@dataclass
class Host:
    """The machine as the checks see it; every field can be replaced in tests."""

    root: Path = Path("/")      # /sys, /dev are read below it
    euid: Callable[[], int] = os.geteuid
    rtprio_limit: Callable[[], int] = field(default=lambda: resource.getrlimit(resource.RLIMIT_RTPRIO)[0])
    cap_sys_nice: Callable[[], bool] = field(default=lambda: _capability_effective(CAP_SYS_NICE))
    clock_synchronised: Callable[[], bool | None] = _clock_synchronised
    disk_free_bytes: Callable[[Path], int] = field(default=lambda path: shutil.disk_usage(path).free)
    stalls: Callable[[float], tuple[int, float, str]] = _sample_stalls


def rtprio_check(s: Settings, host: Host) -> Check:
    name = "pc.realtime"
    want = s.daemon.realtime_priority
    if want == 0:
        return ok(name, "realtime_priority = 0: normal scheduling asked for")
    if host.euid() == 0:
        return ok(name, f"root: SCHED_FIFO {want} allowed")
    if host.cap_sys_nice():
        return ok(name, f"CAP_SYS_NICE: SCHED_FIFO {want} allowed")
    limit = host.rtprio_limit()
    if limit == resource.RLIM_INFINITY or limit >= want:
        return ok(name, f"RLIMIT_RTPRIO {limit if limit != resource.RLIM_INFINITY else 'unlimited'} >= {want}")
    return warn(name, f"RLIMIT_RTPRIO is {limit}: SCHED_FIFO {want} would be refused (the loop runs at normal "
                      "priority)", "run it as the systemd service (grasplook service unit sets LimitRTPRIO=) or add "
                               f"'USER - rtprio {want}' to /etc/security/limits.conf")


def governor_check(host: Host) -> Check:
    name = "pc.governor"
    files = sorted((host.root / "sys/devices/system/cpu").glob("cpu[0-9]*/cpufreq/scaling_governor"))
    governors: dict[str, list[str]] = {}
    for f in files:
        try:
            governors.setdefault(f.read_text().strip(), []).append(f.parent.parent.name)
        except OSError:
            continue
    if not governors:
        return ok(name, "no CPU frequency scaling exposed (a VM, or fixed in firmware)")
    if set(governors) == {"performance"}:
        return ok(name, f"performance on all {len(files)} CPUs")
    slow = ", ".join(f"{g} on {len(cpus)}" for g, cpus in governors.items() if g != "performance")
    return warn(name, f"governor {slow} CPU(s): wake-ups and steps run slower at low clocks",
                "cpupower frequency-set -g performance (docs/deployment.md)")


def dma_latency_check(s: Settings, host: Host) -> Check:
    name = "pc.cpu_dma_latency"
    want = s.daemon.cpu_wakeup_latency_us
    if want < 0:
        return ok(name, "cpu_wakeup_latency_us = -1: left to the system")
    path = host.root / "dev/cpu_dma_latency"
    if not path.exists():
        return warn(name, f"{path} does not exist: idle CPUs may wake late",
                    "use a kernel with PM QoS (every distribution kernel has it), or set cpu_wakeup_latency_us = -1")
    if not os.access(path, os.W_OK):
        return warn(name, f"{path} is not writable by this user: idle CPUs may wake late",
                    "run as root or the systemd service, or give the service user write access (a udev rule)")
    return ok(name, f"{path} writable: serve will hold idle CPUs to {want} us wake-up")


def clock_check(host: Host) -> Check:
    name = "pc.clock"
    synced = host.clock_synchronised()
    if synced is None:
        return warn(name, "cannot tell whether the clock is synchronised", "check `timedatectl` shows NTP active")
    if not synced:
        return warn(name, "the system clock is not synchronised (recordings' and certificates' times)",
                    "enable NTP: timedatectl set-ntp true (or chrony)")
    return ok(name, "system clock synchronised")


def recording_bytes_per_s(s: Settings) -> float:
    """An estimate of what a session writes per second at the configured rates."""
    from grasplook.kinematics import get_model

    rate_hz = s.robot.frequency_hz or get_model(s.robot.model).rtde_rate_hz
    video = sum(v.record_rate_hz * v.width * v.height * JPEG_BYTES_PER_PIXEL for v in s.video)
    return rate_hz * STATE_BYTES + HAPTIC_RATE_HZ * HAPTIC_BYTES + video


def disk_check(s: Settings, host: Host) -> Check:
    name = "pc.disk"
    if not s.recording.enabled:
        return ok(name, "recording off")
    directory = Path(s.recording.directory)
    existing = next((p for p in (directory, *directory.absolute().parents) if p.exists()), Path("/"))
    free = host.disk_free_bytes(existing)
    rate = recording_bytes_per_s(s)
    hours = free / rate / 3600.0
    found = f"{free / 2**30:.1f} GiB free for {directory}/: {hours:.1f} h at ~{rate * 60 / 2**20:.0f} MiB/min"
    if s.recording.max_total_bytes and free >= s.recording.max_total_bytes:
        return ok(name, f"{found} (sessions capped at max_total_bytes)")
    if hours < DISK_FAIL_H:
        return fail(name, found, "free disk or point [recording] directory elsewhere; recording stops when full")
    if hours < DISK_WARN_H:
        return warn(name, found, "free disk for a day of trials, or set [recording] max_total_bytes")
    return ok(name, found)


def stalls_check(host: Host, duration_s: float) -> Check:
    name = "pc.stalls"
    count, longest_s, longest = host.stalls(duration_s)
    if count:
        return warn(name, f"{count} host stall(s) in {duration_s:g} s, longest {longest}",
                    "give the VM dedicated CPUs or use bare metal (docs/deployment.md, Host stalls): each one "
                    "disengages the operator")
    return ok(name, f"no host stalls in {duration_s:g} s")


def _port_free(host: str, port: int) -> str:
    """"" when a TCP listener could bind (host, port) now; else why not."""
    if port == 0:
        return ""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server binds
        try:
            sock.bind((host, port))
            sock.listen(1)
        except OSError as exc:
            return "in use" if exc.errno == errno.EADDRINUSE else str(exc)
    return ""


def ports_check(s: Settings) -> Check:
    """The TCP listeners serve opens (the haptic UDP port is haptic.udp's)."""
    name = "pc.ports"
    wanted = [("twin", s.twin.host, s.twin.port), ("haptic tcp", s.haptic.tcp_host, s.haptic.tcp_port)]
    busy = [f"{what} {host}:{port} {why}" for what, host, port in wanted if (why := _port_free(host, port))]
    if busy:
        return fail(name, "; ".join(busy), "stop the program holding it (another grasplook serve?) or change the port")
    return ok(name, "free: " + ", ".join(f"{what} {host}:{port}" for what, host, port in wanted))

