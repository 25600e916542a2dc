"""`serve` runs doctor's fast subset (this PC, the network edge) at start and logs each line."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time

import pytest

from grasplook.config import settings_from_dict
from grasplook.doctor.runner import fast_checks, log_fast_checks
from tests.doctor.mock_cell import healthy_host

pytestmark = pytest.mark.timeout(60)


def test_fast_subset_is_fast_and_logged_by_status(tmp_path, caplog):
    s = settings_from_dict({"recording": {"directory": str(tmp_path)}})
    started = time.monotonic()
    checks = fast_checks(s, healthy_host(tmp_path))
    assert time.monotonic() - started < 0.5
    assert [c.name for c in checks] == ["pc.realtime", "pc.governor", "pc.cpu_dma_latency", "pc.clock", "pc.disk",
                                        "net.token", "net.tls", "net.origins"]
    caplog.set_level(logging.INFO, logger="test.doctor")
    logged = log_fast_checks(s, logging.getLogger("test.doctor"))
    levels = {"ok": logging.INFO, "warn": logging.WARNING, "fail": logging.ERROR}
    assert len(caplog.records) == len(logged)
    for record, check in zip(caplog.records, logged):
        assert record.levelno == levels[check.status.label] and check.name in record.getMessage()


def test_serve_logs_the_fast_subset_at_start(tmp_path):
    env = dict(os.environ, GRASPLOOK_TWIN__PORT="0", GRASPLOOK_HAPTIC__UDP_PORT="0", GRASPLOOK_HAPTIC__TCP_PORT="0",
               GRASPLOOK_ROBOT__RTDE_PORT="1", GRASPLOOK_ROBOT__DASHBOARD_PORT="1", GRASPLOOK_ROBOT__SCRIPT_PORT="1",
               GRASPLOOK_GRIPPER__ENABLED="false", GRASPLOOK_CAMERA__SOURCE="none", GRASPLOOK_VIDEO="[]",
               GRASPLOOK_RECORDING__ENABLED="false", GRASPLOOK_DAEMON__REALTIME_PRIORITY="0")
    proc = subprocess.Popen([sys.executable, "-m", "grasplook", "serve"], env=env, cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    try:
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline and not any("net.origins" in line for line in lines):
            line = proc.stderr.readline()  # type: ignore[union-attr]
            if not line:
                break
            lines.append(line)
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(20)
    doctor = [line for line in lines if "doctor: " in line]
    names = [line.split("doctor: ")[-1].split()[1] for line in doctor]
    assert names == ["pc.realtime", "pc.governor", "pc.cpu_dma_latency", "pc.clock", "pc.disk", "net.token",
                     "net.tls", "net.origins"], "".join(lines)
    assert "ok    pc.realtime" in doctor[0] and "realtime_priority = 0" in doctor[0]
    assert "recording off" in doctor[4]
