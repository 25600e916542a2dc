"""Run the checks in the order a lab brings a cell up; the fast subset ``serve`` logs at start."""

from __future__ import annotations

import asyncio
import importlib
import logging
from types import ModuleType
from typing import Callable

from grasplook.config import Settings
from grasplook.doctor import network, pc
from grasplook.doctor.result import SECTIONS, Check, Status


def fast_checks(s: Settings, host: pc.Host | None = None) -> list[Check]:
    """The checks that read only this machine and the config, in milliseconds: serve runs them at start."""
    host = host or pc.Host()
    return [pc.rtprio_check(s, host), pc.governor_check(host), pc.dma_latency_check(s, host), pc.clock_check(host),
            pc.disk_check(s, host), *network.check_network(s)]


def log_fast_checks(s: Settings, logger: logging.Logger) -> list[Check]:
    """Each fast check as one log line: ok at info, warn at warning, fail at error."""
    checks = fast_checks(s)
    levels = {Status.OK: logging.INFO, Status.WARN: logging.WARNING, Status.FAIL: logging.ERROR}
    for check in checks:
        logger.log(levels[check.status], "doctor: %s", check.line())
    return checks


async def run_checks(s: Settings, *, host: pc.Host | None = None, skip: tuple[str, ...] = (),
                     timeout_s: float = 2.0, listen_s: float = 1.0, stall_s: float = 3.0,
                     importer: Callable[[str], ModuleType] = importlib.import_module) -> list[Check]:
    """Every check of every section not in ``skip``, run concurrently, returned in SECTIONS order."""
    from grasplook.doctor.cameras import check_cameras
    from grasplook.doctor.gripper import check_gripper
    from grasplook.doctor.haptic import check_haptic
    from grasplook.doctor.robot import check_robot

    host = host or pc.Host()

    async def pc_checks() -> list[Check]:
        stalls = await asyncio.to_thread(pc.stalls_check, host, stall_s)
        return [pc.rtprio_check(s, host), pc.governor_check(host), pc.dma_latency_check(s, host),
                pc.clock_check(host), pc.disk_check(s, host), stalls, pc.ports_check(s)]

    async def network_checks() -> list[Check]:
        return network.check_network(s)

    runs = {"robot": lambda: check_robot(s.robot, gripper_enabled=s.gripper.enabled, timeout_s=timeout_s),
            "gripper": lambda: check_gripper(s.gripper, timeout_s=timeout_s),
            "haptic": lambda: check_haptic(s.haptic, listen_s=listen_s, importer=importer),
            "camera": lambda: check_cameras(s, importer=importer),
            "pc": pc_checks, "net": network_checks}
    chosen = [name for name in SECTIONS if name not in skip]
    results = await asyncio.gather(*(runs[name]() for name in chosen))
    return [check for section in results for check in section]
