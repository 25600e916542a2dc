"""Mock Robotiq 2F-85 behind the URCap socket (port 63352), for tests and mock mode.

`GripperSimulation` is the gripper itself (registers, finger motion, object contact),
driven by an explicit clock so it can be tested without sleeping. `MockGripper` puts
it behind a TCP server speaking `grasplook.io.robotiq.protocol`, so any standard
client (ur_rtde's ``robotiq_gripper.py``, the URCap's own script functions'
protocol) works against it unchanged.

Behaviour modelled on the 2F-85 manual:

- POS 0..255 requested; the fingers reach about 3 (fully open, 85 mm) to 230 (closed),
  so asking for 0 or 255 ends at the stroke end with OBJ = 3 (AT_DEST), which is what
  the standard clients' auto-calibration expects.
- Finger speed 20..150 mm/s, linear in SPE 0..255.
- Activation (ACT 0 -> 1) takes ``activation_s`` with STA = 1, then STA = 3.
  GTO = 1 before ACT = 1 gives FLT 0x07; during activation FLT 0x05 (action delayed).
- Closing onto an object of ``object_width_mm`` stops at contact (plus a force-
  dependent squeeze of a few counts) with OBJ = 2; no object: OBJ = 3 at the target.
- ATR = 1 (auto-release) moves slowly to the ADR end (1 = open), FLT 0x0B then 0x0F.
- Simplifications: no finger motion during activation; no outer (opening) grips, so
  OBJ = 1 never occurs; GTO = 0 freezes the fingers and OBJ keeps its last value.

Fault injection: `MockGripper.drop_connections`, `refuse_connections`,
`inject_reply` (malformed bytes), `set_unreadable` ("VAR ?" as in e-stop),
`inject_fault`; a restart is ``stop()`` then a new mock on the same port. `activate_now`
starts it activated, as a gripper some client activated before.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import time
from typing import Any, Callable

from grasplook import aio
from grasplook.io.robotiq.protocol import (
    URCAP_PORT,
    Fault,
    GetCommand,
    GripperStatus,
    InvalidCommand,
    ObjectStatus,
    RobotiqServerProtocol,
    SetCommand,
    encode_ack,
    encode_rejected,
    encode_value,
)

log = logging.getLogger(__name__)

STROKE_MM = 85.0
MIN_POSITION = 3        # POS the fingers reach fully open
MAX_POSITION = 230      # POS the fingers reach fully closed, nothing between them
SPEED_MIN_MM_S = 20.0   # at SPE 0
SPEED_MAX_MM_S = 150.0  # at SPE 255
ACTIVATION_S = 2.0      # activation stroke [approximate]
SQUEEZE_MAX_COUNTS = 4.0  # extra travel into a compliant object at FOR 255
_MAJOR_FAULTS = frozenset(range(0x08, 0x10))


class GripperSimulation:
    """One 2F-85: registers plus finger kinematics, advanced lazily to ``now_s``."""

    def __init__(
        self,
        *,
        now_s: float = 0.0,
        object_width_mm: float | None = None,
        activation_s: float = ACTIVATION_S,
        stroke_mm: float = STROKE_MM,
        min_position: int = MIN_POSITION,
        max_position: int = MAX_POSITION,
        initial_position: float | None = None,
    ) -> None:
        self.activation_s = activation_s
        self.stroke_mm = stroke_mm
        self.min_position = min_position
        self.max_position = max_position
        self.object_width_mm = object_width_mm
        self.unreadable = False
        self.regs = {"ACT": 0, "GTO": 0, "ATR": 0, "ADR": 0, "FOR": 0, "SPE": 0, "POS": 0}
        self.sta = GripperStatus.RESET
        self.obj = ObjectStatus.MOVING
        self.flt = Fault.NONE
        self.pre = 0
        self.position = float(min_position if initial_position is None else initial_position)
        self._t = now_s
        self._activation_done_s: float | None = None

    # -- geometry
    @property
    def counts_per_mm(self) -> float:
        return (self.max_position - self.min_position) / self.stroke_mm

    def opening_mm(self, position: float | None = None) -> float:
        """Distance between the fingertips at ``position`` (default: now), mm."""
        pos = self.position if position is None else position
        return (self.max_position - pos) / self.counts_per_mm

    def position_for_opening(self, opening_mm: float) -> float:
        return self.max_position - opening_mm * self.counts_per_mm

    def speed_counts_s(self, spe: int) -> float:
        mm_s = SPEED_MIN_MM_S + (SPEED_MAX_MM_S - SPEED_MIN_MM_S) * spe / 255.0
        return mm_s * self.counts_per_mm

    # -- protocol
    def set(self, pairs: tuple[tuple[str, int], ...], now_s: float) -> None:
        self.advance(now_s)
        for var, value in pairs:
            old = self.regs[var]
            self.regs[var] = value
            if var == "ACT":
                if value == 0:
                    self._reset()
                elif old == 0:
                    self.sta = GripperStatus.ACTIVATING
                    self.flt = Fault.NONE
                    self._activation_done_s = now_s + self.activation_s
            elif var == "POS":
                self.pre = value
            elif var == "GTO" and value == 1:
                if self.regs["ACT"] == 0:
                    self.flt = Fault.NOT_ACTIVATED
                elif self.sta == GripperStatus.ACTIVATING:
                    self.flt = Fault.ACTION_DELAYED
            elif var == "ATR" and value == 1 and self.sta == GripperStatus.ACTIVE:
                self.flt = Fault.AUTO_RELEASE_ACTIVE
        self.advance(now_s)

    def get(self, var: str, now_s: float) -> int | None:
        self.advance(now_s)
        if self.unreadable:
            return None
        if var == "POS":
            return int(round(self.position))
        special = {"STA": self.sta, "OBJ": self.obj, "FLT": self.flt, "PRE": self.pre}
        return int(special[var]) if var in special else self.regs[var]

    def _reset(self) -> None:
        self.sta = GripperStatus.RESET
        self.flt = Fault.NONE
        self.obj = ObjectStatus.MOVING
        self.regs["GTO"] = 0
        self._activation_done_s = None

    # -- physics
    def advance(self, now_s: float) -> None:
        dt = max(0.0, now_s - self._t)
        self._t = max(self._t, now_s)
        if self.sta == GripperStatus.ACTIVATING and self._activation_done_s is not None:
            if now_s < self._activation_done_s:
                return
            self.sta = GripperStatus.ACTIVE
            if self.flt == Fault.ACTION_DELAYED:
                self.flt = Fault.NONE
            dt = now_s - self._activation_done_s
            self._activation_done_s = None
        if self.sta != GripperStatus.ACTIVE:
            return
        if self.flt in (Fault.AUTO_RELEASE_ACTIVE, Fault.AUTO_RELEASE_DONE):
            self._auto_release(dt)
            return
        if self.regs["GTO"] != 1 or self.flt in _MAJOR_FAULTS:
            return
        goal = float(min(max(self.pre, self.min_position), self.max_position))
        stop_at, result = goal, ObjectStatus.AT_DEST
        if goal > self.position and self.object_width_mm is not None:
            squeeze = SQUEEZE_MAX_COUNTS * self.regs["FOR"] / 255.0
            contact = self.position_for_opening(self.object_width_mm) + squeeze
            if self.position <= contact + 1e-9 and goal > contact:
                stop_at, result = contact, ObjectStatus.STOPPED_INNER_OBJECT
        self.obj = self._move_toward(stop_at, self.speed_counts_s(self.regs["SPE"]) * dt, result)

    def _move_toward(self, stop_at: float, step: float, result: ObjectStatus) -> ObjectStatus:
        if abs(stop_at - self.position) <= step + 1e-9:
            self.position = stop_at
            return result
        self.position += step if stop_at > self.position else -step
        return ObjectStatus.MOVING

    def _auto_release(self, dt: float) -> None:
        end = float(self.min_position if self.regs["ADR"] == 1 else self.max_position)
        done = self._move_toward(end, self.speed_counts_s(0) * dt, ObjectStatus.AT_DEST)
        if done == ObjectStatus.AT_DEST:
            self.flt = Fault.AUTO_RELEASE_DONE


class MockGripper:
    """A TCP server on ``host:port`` that behaves as the Robotiq URCap socket.

    ``port=0`` picks a free port; read `port` after `start`. State is shared by all
    connections, as on the real controller.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = URCAP_PORT,
        *,
        object_width_mm: float | None = None,
        activation_s: float = ACTIVATION_S,
        clock: Callable[[], float] = time.monotonic,
        **simulation_options: Any,
    ) -> None:
        self.host = host
        self._port = port
        self._clock = clock
        self.sim = GripperSimulation(
            now_s=clock(),
            object_width_mm=object_width_mm,
            activation_s=activation_s,
            **simulation_options,
        )
        self.commands_received: collections.Counter[str] = collections.Counter()
        self.set_log: list[tuple[tuple[str, int], ...]] = []
        self.connections_accepted = 0
        self._server: asyncio.Server | None = None
        self._writers: set[asyncio.StreamWriter] = set()
        self._injected: collections.deque[bytes] = collections.deque()

    # -- lifecycle
    @property
    def port(self) -> int:
        """The bound port (the real one after `start` when constructed with 0)."""
        return self._port

    async def start(self) -> None:
        self._server = await asyncio.start_server(self._handle, self.host, self._port)
        self._port = self._server.sockets[0].getsockname()[1]
        log.info("mock gripper listening on %s:%d", self.host, self._port)

    async def stop(self) -> None:
        self.drop_connections()
        server, self._server = self._server, None
        await aio.close_server(server)

    async def __aenter__(self) -> MockGripper:
        await self.start()
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.stop()

    # -- simulated world and fault injection
    @property
    def object_width_mm(self) -> float | None:
        return self.sim.object_width_mm

    @object_width_mm.setter
    def object_width_mm(self, width_mm: float | None) -> None:
        """Put an object of this width between the fingers (None: take it away)."""
        self.sim.advance(self._clock())
        self.sim.object_width_mm = width_mm

    def read(self, var: str) -> int | None:
        """Current value of a register, as a GET would return it."""
        return self.sim.get(var, self._clock())

    @property
    def open_connections(self) -> int:
        return len(self._writers)

    def drop_connections(self) -> int:
        """Abort every open client connection (RST); returns how many."""
        writers = list(self._writers)
        for writer in writers:
            writer.transport.abort()
        self._writers.clear()
        return len(writers)

    async def refuse_connections(self, refuse: bool = True) -> None:
        """Stop listening (connects get ECONNREFUSED), or listen again on the same port."""
        if refuse and self._server is not None:
            self._server.close()
            self._server = None
        elif not refuse and self._server is None:
            await self.start()

    def inject_reply(self, data: bytes) -> None:
        """Answer the next command with ``data`` instead of the real reply."""
        self._injected.append(data)

    def set_unreadable(self, unreadable: bool = True) -> None:
        """Answer every GET with ``VAR ?``, as the URCap does under emergency stop."""
        self.sim.unreadable = unreadable

    def activate_now(self) -> None:
        """Start out activated (STA 3), as a gripper a client activated earlier; no finger motion."""
        self.sim.advance(self._clock())
        self.sim.regs["ACT"] = 1
        self.sim.sta = GripperStatus.ACTIVE
        self.sim.flt = Fault.NONE
        self.sim.obj = ObjectStatus.AT_DEST

    def inject_fault(self, code: int) -> None:
        """Raise FLT ``code``; major faults (0x08..) stop the fingers until ACT 0 -> 1."""
        self.sim.advance(self._clock())
        self.sim.flt = Fault(code)

    # -- connection handling
    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self._writers.add(writer)
        self.connections_accepted += 1
        peer = writer.get_extra_info("peername")
        protocol = RobotiqServerProtocol()
        try:
            while data := await reader.read(1024):
                protocol.receive_data(data)
                out = bytearray()
                while (command := protocol.next_command()) is not None:
                    out += self._answer(command)
                if out:  # pipelined GETs are answered in one segment, as ur_rtde expects
                    writer.write(bytes(out))
                    await writer.drain()
        except ConnectionError as exc:
            log.debug("mock gripper: client %s gone: %s", peer, exc)
        finally:
            self._writers.discard(writer)
            writer.close()

    def _answer(self, command: SetCommand | GetCommand | InvalidCommand) -> bytes:
        now = self._clock()
        if isinstance(command, SetCommand):
            self.commands_received["SET"] += 1
            self.set_log.append(command.pairs)
            self.sim.set(command.pairs, now)
            reply = encode_ack()
        elif isinstance(command, GetCommand):
            self.commands_received["GET"] += 1
            reply = encode_value(command.var, self.sim.get(command.var, now))
        else:
            self.commands_received["invalid"] += 1
            log.warning("mock gripper: rejected %r: %s", command.line, command.reason)
            reply = encode_rejected()
        return self._injected.popleft() if self._injected else reply
