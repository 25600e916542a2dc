"""Keeping idle CPUs quick to wake while the daemon serves (Linux PM QoS, /dev/cpu_dma_latency).

An idle CPU in a deep C-state, or a virtual CPU its hypervisor has halted, takes from tens of
microseconds to milliseconds to run a thread that a network packet woke: the controller's
next package is then answered late even though nothing else wanted the CPU. On the 2-vCPU
development VM this was the largest cause of missed cycles on a quiet machine (173 of 30 000
with nothing running beside the daemon, 3 of 15 000 with the request held; docs/benchmarks.md).
Writing a 32-bit latency in microseconds to /dev/cpu_dma_latency and keeping the file open
is the kernel's interface for it (Documentation/power/pm_qos_interface.rst); 0 makes idle
CPUs poll. tuned's latency-performance profile and cyclictest use the same request.
"""

from __future__ import annotations

import logging
import os
import struct

log = logging.getLogger("grasplook.realtime")

CPU_DMA_LATENCY = "/dev/cpu_dma_latency"
LATENCY_HINT = ("a udev rule giving the daemon's user write access to /dev/cpu_dma_latency, run as root, "
                "or set it system-wide (tuned's latency-performance profile, or 'cpupower idle-set -D 0')")


class WakeupLatency:
    """A PM QoS request: no CPU enters an idle state slower than ``us`` to wake from, for as
    long as the request is held (the kernel drops it when the file is closed, also when the
    process dies)."""

    def __init__(self, us: int, path: str = CPU_DMA_LATENCY) -> None:
        self.us = us
        self.path = path
        self._fd: int | None = None
        self.reason: str | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def hold(self) -> WakeupLatency:
        """Never raises: a refusal is logged once and kept in ``reason``."""
        if self.us < 0 or self._fd is not None:
            return self
        try:
            fd = os.open(self.path, os.O_WRONLY | getattr(os, "O_CLOEXEC", 0))
        except OSError as exc:
            self.reason = f"cannot open {self.path}: {exc.strerror}"
        else:
            try:
                os.write(fd, struct.pack("=i", self.us))
                self._fd = fd
            except OSError as exc:
                os.close(fd)
                self.reason = f"{self.path} refused {self.us} us: {exc.strerror}"
        if self._fd is not None:
            log.info("CPU wake-up latency held at %d us while serving (%s)", self.us, self.path)
        else:
            log.warning("CPU wake-up latency left to the system: %s; allow it with %s", self.reason, LATENCY_HINT)
        return self

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def as_dict(self) -> dict:
        return {"requested_us": self.us, "held": self.held, "reason": self.reason}
