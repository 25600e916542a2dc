"""Runs the daemon's tasks under one failure policy.

Policy per task:
- ``restart``: an exception is logged and the task restarts after a backoff that doubles
  from 0.1 s up to 10 s (reset after 30 s of healthy running). Used for the robot and
  gripper drivers (which also reconnect on their own), the perception worker and the
  recorder — none of them can take the control loop down.
- ``fatal``: an exception stops the whole daemon (in order, robot halted first) with exit
  status 1. Used for the twin broadcaster and the input endpoints, without which the
  server cannot be sure what it should do.

A task that returns normally is finished (e.g. a bounded demo player); that is not an error.
"""

from __future__ import annotations

import asyncio
import logging
import time
from dataclasses import dataclass
from typing import Awaitable, Callable, Literal

from grasplook import aio

log = logging.getLogger("grasplook.daemon.supervisor")

Policy = Literal["restart", "fatal"]


@dataclass
class TaskSpec:
    name: str
    factory: Callable[[], Awaitable[None]]
    policy: Policy
    restarts: int = 0


class Supervisor:
    MIN_BACKOFF_S = 0.1
    MAX_BACKOFF_S = 10.0
    HEALTHY_S = 30.0

    def __init__(self) -> None:
        self.specs: list[TaskSpec] = []
        self._tasks: list[asyncio.Task] = []
        self.failure: BaseException | None = None
        self.stopping = asyncio.Event()

    def add(self, name: str, factory: Callable[[], Awaitable[None]], policy: Policy = "restart") -> None:
        self.specs.append(TaskSpec(name, factory, policy))

    def start(self) -> None:
        self._tasks = [asyncio.create_task(self._run(spec), name=spec.name) for spec in self.specs]

    async def _run(self, spec: TaskSpec) -> None:
        backoff = self.MIN_BACKOFF_S
        while True:
            started = time.monotonic()
            try:
                await spec.factory()
                log.debug("task %s finished", spec.name)
                return
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # noqa: BLE001 — the policy decides, and it is logged with its traceback
                if spec.policy == "fatal":
                    log.critical("task %s failed; stopping the daemon", spec.name, exc_info=True)
                    self.failure = exc
                    self.stopping.set()
                    return
                if time.monotonic() - started > self.HEALTHY_S:
                    backoff = self.MIN_BACKOFF_S
                spec.restarts += 1
                log.error("task %s failed (%s); restart %d in %.1f s", spec.name, exc, spec.restarts, backoff,
                          exc_info=log.isEnabledFor(logging.DEBUG))
                await asyncio.sleep(backoff)
                backoff = min(backoff * 2, self.MAX_BACKOFF_S)

    async def cancel_all(self, timeout_s: float = 2.0) -> list[str]:
        """Cancel every task; wait at most ``timeout_s``. Returns the names still running."""
        stuck = await aio.stop_tasks(self._tasks, timeout_s)
        if stuck:
            log.error("tasks still running %.1f s after cancellation: %s", timeout_s, ", ".join(stuck))
        return stuck

    def status(self) -> dict:
        return {spec.name: {"policy": spec.policy, "restarts": spec.restarts} for spec in self.specs}
