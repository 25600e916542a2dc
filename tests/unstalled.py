"""Whether the host froze the test process while a figure was measured (`make test-stalls`)."""

from __future__ import annotations

import time

import pytest

from grasplook.daemon.stalls import StallMonitor


class Unstalled:
    """Whether the host froze this process (and the stage's, `make test-stalls`) while a figure
    was measured: a frozen sender or stage holds packets past any profile, so then the test is
    skipped, not judged. `since_now()` marks the measurement's start, `or_skip()` after the block;
    `count` (after the block) is how many stalls it saw, for a bound that allows for each."""

    def __enter__(self) -> "Unstalled":
        self.monitor = StallMonitor()
        self.monitor.start()
        self.since_s = time.monotonic()
        return self

    def since_now(self) -> None:
        self.since_s = time.monotonic()

    def __exit__(self, *exc) -> None:
        self.stall = self.monitor.stall_between(self.since_s, time.monotonic())
        self.count = self.monitor.count  # the stalls seen while the block ran, since_now() or not
        self.monitor.stop()

    def or_skip(self) -> None:
        if self.stall is not None:
            pytest.skip(f"a host stall of {self.stall.duration_s * 1e3:.0f} ms during the measurement")
