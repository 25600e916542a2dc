"""A twin client at the cell, beside the daemon: what the arm really did, on the cell's clock.

Runs its own event loop in a thread (inside the cell's namespace when there is one), so it sees
the daemon over loopback whatever the link to the operator is doing.
"""

from __future__ import annotations

import asyncio
import json
import ssl
import threading
import time
from dataclasses import dataclass, field

from websockets.asyncio.client import connect

from tests.net import netns


@dataclass(frozen=True)
class Seen:
    t_s: float           # the state's own time (the daemon's monotonic clock)
    engaged: bool
    tcp_m: tuple         # tool position, base frame
    ready: bool


@dataclass
class StateObserver:
    twin_url: str
    cafile: str | None
    namespace: str | None = None
    seen: list = field(default_factory=list)
    _stop: bool = False
    _thread: threading.Thread | None = None
    _error: BaseException | None = None

    def start(self) -> StateObserver:
        self._thread = threading.Thread(target=self._run, name="state-observer", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + 10
        while not self.seen and time.monotonic() < deadline and self._error is None:
            time.sleep(0.02)
        if not self.seen:
            raise AssertionError(f"the observer saw no state: {self._error!r}")
        return self

    def _run(self) -> None:
        try:
            if self.namespace:
                with netns.inside(self.namespace):
                    asyncio.run(self._watch())
            else:
                asyncio.run(self._watch())
        except BaseException as exc:  # reported by start()/stop()
            self._error = exc

    async def _watch(self) -> None:
        context = None
        if self.twin_url.startswith("wss:"):
            context = ssl.create_default_context(cafile=self.cafile)
            context.check_hostname = False
        async with connect(self.twin_url, ssl=context, max_size=2 ** 24) as ws:
            while not self._stop:
                try:
                    message = await asyncio.wait_for(ws.recv(), 0.5)
                except TimeoutError:
                    continue
                if isinstance(message, str) and message.startswith('{"type":"state"'):
                    state = json.loads(message)
                    self.seen.append(Seen(state["t"], state["teleop"]["engaged"], tuple(state["robot"]["tcp"][:3]),
                                          state["robot"]["program_ready"]))

    def stop(self) -> None:
        self._stop = True
        if self._thread is not None:
            self._thread.join(5)

    @property
    def last(self) -> Seen:
        return self.seen[-1]

    def since(self, t_s: float) -> list:
        return [s for s in self.seen if s.t_s >= t_s]

    def wait(self, predicate, timeout_s: float) -> Seen | None:
        """The first state from now on for which *predicate* holds (None: none in time)."""
        start = len(self.seen)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for s in self.seen[start:]:
                if predicate(s):
                    return s
            time.sleep(0.01)
        return None
