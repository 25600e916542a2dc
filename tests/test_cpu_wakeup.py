"""The CPU wake-up latency request (grasplook/cpu_wakeup.py): written as the kernel reads it,
held while serving, dropped on release, and a refusal is one warning, never an error."""

import logging
import os
import struct

from grasplook.config import DaemonSettings
from grasplook.cpu_wakeup import CPU_DMA_LATENCY, WakeupLatency


def test_the_request_is_a_native_int32_held_until_released(tmp_path):
    path = tmp_path / "cpu_dma_latency"
    path.write_bytes(b"")
    request = WakeupLatency(0, str(path)).hold()
    try:
        assert request.held and request.reason is None
        assert path.read_bytes() == struct.pack("=i", 0)
        assert request.as_dict() == {"requested_us": 0, "held": True, "reason": None}
        request.hold()  # holding twice writes once
        assert path.read_bytes() == struct.pack("=i", 0)
    finally:
        request.release()
    assert not request.held
    request.release()  # idempotent


def test_a_refusal_is_one_warning_naming_the_fix(tmp_path, caplog):
    caplog.set_level(logging.WARNING, logger="grasplook")
    request = WakeupLatency(5, str(tmp_path / "missing" / "cpu_dma_latency")).hold()
    assert not request.held and "cannot open" in request.reason
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "udev rule" in warnings[0] and "cpupower" in warnings[0]


def test_minus_one_leaves_it_to_the_system(tmp_path):
    path = tmp_path / "cpu_dma_latency"
    path.write_bytes(b"")
    request = WakeupLatency(-1, str(path)).hold()
    assert not request.held and request.reason is None and path.read_bytes() == b""


def test_the_default_is_polling_and_the_real_device_is_used_where_permitted():
    assert DaemonSettings().cpu_wakeup_latency_us == 0
    assert CPU_DMA_LATENCY == "/dev/cpu_dma_latency"
    if os.access(CPU_DMA_LATENCY, os.W_OK):
        request = WakeupLatency(0).hold()
        try:
            assert request.held
        finally:
            request.release()
