"""The dead-man for calibration motion: the arm moves only while an operator holds a button.

:class:`HapticDeadMan` listens on the ``[haptic]`` endpoints (the same packet codec and
sequence/staleness rules as teleoperation) and is *held* while fresh packets arrive with
the engage button down. The rules, as in teleoperation (docs/safety.md): a release, a
stale input (no packet for ``timeout_s``) or a source change releases it, and only a new
press (a rising edge of the button) holds it again, so a fault never resumes motion.

:class:`TwinDeadMan` serves a twin websocket (``[twin]`` host and port, the twin protocol
and its control token) on which a client holds the dead-man by repeating the ``deadman``
command at least every ``timeout_s`` while its button is down; a gap releases it, the next
``deadman`` after a gap is a new press, ``stop`` releases it at once.
"""

from __future__ import annotations

import time
from typing import Callable, Protocol

from grasplook.haptic.endpoints import HapticInput
from grasplook.haptic.packet import BUTTON_ENGAGE
from grasplook.haptic.tracker import HapticSample, HapticTracker


class DeadMan(Protocol):
    def held(self, now_s: float) -> bool: ...
    def release(self) -> None: ...


class ButtonLatch:
    """Sans-I/O dead-man state: ``sample(t, pressed, source)`` in, ``held(now)`` out."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = float(timeout_s)
        self._armed = False
        self._last_pressed = True     # a button already down at start needs a fresh press
        self._last_s = -float("inf")
        self._source: str | None = None
        self.presses = 0

    def sample(self, t_s: float, pressed: bool, source: str = "") -> None:
        if source != self._source:
            self._armed = False
            self._last_pressed = True
            self._source = source
        if pressed and not self._last_pressed:
            self._armed = True
            self.presses += 1
        elif not pressed:
            self._armed = False
        self._last_pressed = pressed
        self._last_s = t_s

    def release(self) -> None:
        """Released by a fault: only a new press (rising edge) holds it again."""
        self._armed = False

    def held(self, now_s: float) -> bool:
        if self._armed and now_s - self._last_s > self.timeout_s:
            self._armed = False       # stale: a new press is needed
        return self._armed


class _LatchedDeadMan:
    """What both dead-man sources answer from their latch."""

    latch: ButtonLatch

    def held(self, now_s: float | None = None) -> bool:
        return self.latch.held(time.monotonic() if now_s is None else now_s)

    def release(self) -> None:
        """A new press (after a release or a gap) is needed."""
        self.latch.release()


class HapticDeadMan(_LatchedDeadMan):
    """The haptic device's engage button over the haptic UDP/TCP endpoints."""

    def __init__(self, haptic_settings, timeout_s: float) -> None:
        self.latch = ButtonLatch(timeout_s)
        self.tracker = HapticTracker(haptic_settings.stale_s)
        h = haptic_settings
        self.input = HapticInput(self.tracker, udp_host=h.udp_host, udp_port=h.udp_port, tcp_host=h.tcp_host,
                                 tcp_port=h.tcp_port, allowed_sources=h.allowed_sources, on_sample=self._on_sample)

    def _on_sample(self, sample: HapticSample) -> None:
        self.latch.sample(sample.received_s, bool(sample.packet.buttons & BUTTON_ENGAGE), sample.source)

    async def start(self) -> None:
        await self.input.start()

    async def close(self) -> None:
        await self.input.close()

    @property
    def where(self) -> str:
        return f"haptic udp {self.input.udp_port} / tcp {self.input.tcp_port}"


class TwinDeadMan(_LatchedDeadMan):
    """``deadman`` commands on a twin websocket of the calibration's own."""

    def __init__(self, twin_settings, security_settings, timeout_s: float, hello: Callable[[bool], dict]) -> None:
        from grasplook.twin.server import TwinServer

        self.latch = ButtonLatch(timeout_s)
        self._last_command_s = -float("inf")
        self.server = TwinServer(twin_settings, security_settings, hello=hello, state=dict, on_command=self._on_command,
                                 health=lambda: {"status": "ok", "calibration": {"deadman_held": self.held()}},
                                 metrics=lambda: (b"", "text/plain; version=0.0.4"))

    def _on_command(self, message) -> str | None:
        now = time.monotonic()
        if message.command == "deadman":
            if now - self._last_command_s > self.latch.timeout_s:
                self.latch.sample(now, False, "twin")   # a gap ended the last hold: this one is a new press
            self.latch.sample(now, True, "twin")
            self._last_command_s = now
            return None
        if message.command == "stop":
            self.latch.sample(now, False, "twin")
            self._last_command_s = -float("inf")
            return None
        return f"{message.command} is not available while calibrating (deadman, stop)"

    async def start(self) -> None:
        await self.server.start()

    async def close(self) -> None:
        await self.server.close()

    @property
    def where(self) -> str:
        return f"twin ws://{self.server.settings.host}:{self.server.port}/twin, command deadman"
