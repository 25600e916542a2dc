"""MockRobot: a simulated UR controller on real sockets (RTDE, script ports, dashboard).

    mock = MockRobot("ur3e", rtde_port=0, script_port=0, dashboard_port=0)
    await mock.start()            # ports given as 0 are bound to free ones:
    mock.ports.rtde               # ... read them after start
    mock.history()                # [JointSample(t_s, q_rad, qd_rad_s, target_q_rad), ...]
    mock.protective_stop(); mock.set_streaming(False); mock.drop_connections(); mock.slow_down(4)
    mock.set_remote_control(False); mock.set_tcp((0, 0, 0.174, 0, 0, 0), payload_kg=0.925)
    await mock.stop()             # start() again rebinds the same ports

The clock (mocks/ur/clock.py: a thread on absolute monotonic deadlines) runs one control
cycle per 1/rtde_rate_hz (8 ms CB3, 2 ms e-Series): arm step, then a data package to every
started RTDE client. When the event loop falls behind it catches up (every cycle still sent,
with its own timestamp); beyond ``max_catch_up_s`` it skips, as an overloaded controller
does. ``clock_priority`` > 0 runs the clock thread under SCHED_FIFO where permitted, as a
real controller's is.
"""

from __future__ import annotations

import asyncio
import json
import logging
from dataclasses import dataclass, replace
from typing import Any

from grasplook import aio
from grasplook.io.ur import rtde_codec as codec
from grasplook.io.ur.ports import DASHBOARD_PORT, RTDE_PORT, SECONDARY_PORT
from grasplook.io.ur.rtde_fields import MessageLevel
from grasplook.mocks.ur.arm import HOME_Q_RAD, JointSample, MockArm, MockEvent
from grasplook.mocks.ur.clock import CycleClock
from grasplook.mocks.ur.dashboard_server import DashboardSession
from grasplook.mocks.ur.rtde_server import RtdeServer
from grasplook.mocks.ur.script_server import ScriptSession

log = logging.getLogger(__name__)

CONTROLLER_VERSIONS = {
    "cb3": codec.ControllerVersion(3, 15, 7, 106331),
    "e-series": codec.ControllerVersion(5, 11, 1, 108318),
}


@dataclass(frozen=True)
class MockRobotPorts:
    """TCP ports; None means that server is not started."""

    rtde: int | None = RTDE_PORT
    script: int | None = SECONDARY_PORT  # secondary interface
    dashboard: int | None = DASHBOARD_PORT
    primary: int | None = None          # 30001 on a real controller; also accepts scripts
    realtime: int | None = None         # 30003 on a real controller; also accepts scripts
    control: int | None = None          # mock-only fault-injection side channel (text lines)


class MockRobot:
    def __init__(
        self,
        model="ur3e",
        host: str = "127.0.0.1",
        *,
        rtde_port: int | None = RTDE_PORT,
        script_port: int | None = SECONDARY_PORT,
        dashboard_port: int | None = DASHBOARD_PORT,
        primary_port: int | None = None,
        realtime_port: int | None = None,
        control_port: int | None = None,
        q_rad: tuple[float, ...] = HOME_Q_RAD,
        powered: bool = True,
        mode_transition_s: float = 0.3,
        protective_stop_unlock_delay_s: float = 5.0,
        history_s: float = 60.0,
        max_catch_up_s: float = 0.5,
        clock_priority: int = 0,
    ) -> None:
        if isinstance(model, str):
            from grasplook.kinematics import get_model

            model = get_model(model)
        self.model = model
        self.host = host
        self.ports = MockRobotPorts(rtde_port, script_port, dashboard_port, primary_port,
                                    realtime_port, control_port)
        self.cycle_s = 1.0 / float(model.rtde_rate_hz)
        self.max_catch_up_s = max_catch_up_s
        self._arm_args: dict[str, Any] = dict(q_rad=q_rad, powered=powered, mode_transition_s=mode_transition_s,
                              protective_stop_unlock_delay_s=protective_stop_unlock_delay_s,
                              history_len=max(1, int(history_s * model.rtde_rate_hz)))
        self.arm = MockArm(model, on_event=self._on_arm_event, **self._arm_args)
        self.rtde = RtdeServer(self.arm, CONTROLLER_VERSIONS[model.series], float(model.rtde_rate_hz),
                               on_event=self._on_server_event)
        self.events: list[MockEvent] = self.arm.events
        self.skipped_cycles = 0
        self._servers: list[asyncio.AbstractServer] = []
        self.clock_priority = clock_priority
        self._max_behind = max(1, int(max_catch_up_s / self.cycle_s))
        self._clock: CycleClock | None = None
        self._next_ns = 0
        self._transports: set[asyncio.BaseTransport] = set()

    # --- lifecycle ---------------------------------------------------------------------------

    @property
    def running(self) -> bool:
        return self._clock is not None

    async def start(self) -> None:
        """Bind every configured port (0 = any free port; read ``ports`` afterwards) and start
        the clock. The arm state (position, modes, history) survives stop()/start()."""
        if self.running:
            return
        loop = asyncio.get_running_loop()
        bound: dict[str, int | None] = {}
        factories = {
            "rtde": self.rtde.protocol_factory,
            "script": lambda: ScriptSession(self.arm, "secondary"),
            "dashboard": lambda: DashboardSession(self.arm),
            "primary": lambda: ScriptSession(self.arm, "primary"),
            "realtime": lambda: ScriptSession(self.arm, "realtime"),
            "control": lambda: _ControlSession(self),
        }
        try:
            for name, factory in factories.items():
                port = getattr(self.ports, name)
                if port is None:
                    bound[name] = None
                    continue
                server = await loop.create_server(factory, self.host, port, reuse_address=True)
                self._servers.append(server)
                bound[name] = server.sockets[0].getsockname()[1]
        except OSError:
            await self._close_servers()
            raise
        self.ports = replace(self.ports, **bound)
        self._clock = CycleClock(loop, self.cycle_s, self._on_tick, priority=self.clock_priority)
        self._clock.start()
        self._next_ns = self._clock.start_ns + self._clock.period_ns
        self.arm._event("mock_started", json.dumps(bound))

    async def stop(self) -> None:
        """Close every server and connection (clients see the connection drop)."""
        if self._clock is not None:
            clock, self._clock = self._clock, None
            clock.stop()
        self.rtde.drop_all()
        await self._close_servers()
        self.arm._event("mock_stopped")

    async def _close_servers(self) -> None:
        servers, self._servers = self._servers, []
        for server in servers:
            server.close()
        for server in servers:
            await aio.close_server(server)

    async def __aenter__(self) -> "MockRobot":
        await self.start()
        return self

    async def __aexit__(self, *exc_info) -> None:
        await self.stop()

    def _on_tick(self, now_ns: int) -> None:
        """One wake-up of the cycle clock: run every cycle that is due (normally one)."""
        if self._clock is None:
            return
        period_ns = self._clock.period_ns
        arm, rtde = self.arm, self.rtde
        behind = (now_ns - self._next_ns) // period_ns
        if behind > self._max_behind:
            # Overloaded: simulate the missed cycles but send nothing for them.
            for _ in range(behind):
                arm.step()
            self.skipped_cycles += behind
            self._next_ns += behind * period_ns
        while self._next_ns <= now_ns:
            arm.step()
            rtde.tick(arm.tick)
            self._next_ns += period_ns

    # --- record ------------------------------------------------------------------------------

    def history(self, since_s: float = -1.0) -> list[JointSample]:
        """Joint samples (controller time, q, qd, servo target), one per control cycle."""
        return [s for s in self.arm.history if s.t_s > since_s]

    def clear_history(self) -> None:
        self.arm.history.clear()

    def event_kinds(self) -> list[str]:
        return [e.kind for e in self.events]

    def _on_arm_event(self, event: MockEvent) -> None:
        pass

    def _on_server_event(self, kind: str, detail: str) -> None:
        self.arm._event(kind, detail)

    # --- fault injection ---------------------------------------------------------------------

    def drop_connections(self) -> None:
        """Abort every RTDE connection (as a pulled cable / controller reboot looks)."""
        self.rtde.drop_all()
        self.arm._event("fault", "drop_connections")

    def protective_stop(self, reason: str = "injected") -> None:
        self.arm.protective_stop(reason)

    def pendant_stop(self) -> bool:
        """The operator presses stop on the teach pendant: the program stops, safety stays NORMAL."""
        return self.arm.stop_program("pendant stop")

    def set_streaming(self, on: bool) -> None:
        """Off: connections stay open but no data packages are sent."""
        self.rtde.streaming = on
        self.arm._event("fault", f"streaming {'on' if on else 'off'}")

    def slow_down(self, every_n_cycles: int) -> None:
        """Send a data package only every n-th cycle (1 = normal), as an overloaded controller."""
        self.rtde.send_every_n_ticks = max(1, int(every_n_cycles))
        self.arm._event("fault", f"slow_down {every_n_cycles}")

    def set_speed_scaling(self, fraction: float) -> None:
        self.arm.speed_slider = min(1.0, max(0.0, float(fraction)))

    def reserve_inputs(self, names, owner: str = "EtherNet/IP") -> None:
        """Mark inputs as owned by someone else (a fieldbus, a URCap): IN_USE for every client."""
        for name in names:
            self.rtde.reserved_inputs[name] = owner

    def set_remote_control(self, on: bool) -> None:
        """e-Series: the pendant switched to Remote Control (True, the default) or Local (False)."""
        self.arm.remote_control = bool(on)
        self.arm._event("fault", f"remote_control {'on' if on else 'off'}")

    def set_tcp(self, tcp_offset: tuple[float, ...], payload_kg: float | None = None) -> None:
        """What the pendant's installation holds: the TCP (p[x, y, z, rx, ry, rz], flange frame) and payload."""
        if len(tcp_offset) != 6:
            raise ValueError(f"tcp_offset needs 6 values, not {len(tcp_offset)}")
        self.arm.tcp_offset = tuple(float(v) for v in tcp_offset)
        if payload_kg is not None:
            self.arm.payload_kg = float(payload_kg)

    def send_text_message(self, message: str, level: int = MessageLevel.INFO) -> None:
        self.rtde.broadcast_text(message, level)

    def status(self) -> dict:
        arm = self.arm
        return {
            "model": self.model.name, "t_s": arm.t_s, "q_rad": list(arm.q_rad), "qd_rad_s": list(arm.qd_rad_s),
            "robot_mode": arm.robot_mode.name, "safety_mode": arm.safety_mode.name,
            "runtime_state": arm.runtime_state.name, "program": arm.program_name, "log": arm.log[-20:],
            "rtde_clients": len(self.rtde.sessions), "streaming": self.rtde.streaming,
            "skipped_cycles": self.skipped_cycles, "ports": self.ports.__dict__,
        }


class _ControlSession(asyncio.Protocol):
    """Side channel for the CLI mock: one command per line, one JSON reply per line.

    Commands: ``status``, ``drop``, ``protective_stop``, ``pendant_stop`` (the pendant's stop
    button), ``stream on|off``, ``slow N``, ``speed F``, ``power_off``, ``history N`` (last N
    samples), ``remote on|off`` (the pendant's Remote / Local Control), ``tcp X Y Z RX RY RZ [KG]``
    (the pendant's TCP and payload).
    """

    def __init__(self, mock: MockRobot) -> None:
        self.mock = mock
        self.buffer = b""

    def connection_made(self, transport) -> None:
        self.transport = transport

    def data_received(self, data: bytes) -> None:
        self.buffer += data
        while b"\n" in self.buffer:
            line, self.buffer = self.buffer.split(b"\n", 1)
            self.transport.write(json.dumps(self._run(line.decode("utf-8", "replace").split())).encode() + b"\n")

    def _run(self, words: list[str]) -> dict:
        mock = self.mock
        if not words:
            return {"ok": False, "error": "empty command"}
        cmd, args = words[0].lower(), words[1:]
        try:
            if cmd == "status":
                return {"ok": True, **mock.status()}
            if cmd == "drop":
                mock.drop_connections()
            elif cmd == "protective_stop":
                mock.protective_stop("control channel")
            elif cmd == "pendant_stop":
                if not mock.pendant_stop():
                    return {"ok": False, "error": "pendant_stop: no program is running"}
            elif cmd == "stream":
                mock.set_streaming(args[0].lower() == "on")
            elif cmd == "slow":
                mock.slow_down(int(args[0]))
            elif cmd == "speed":
                mock.set_speed_scaling(float(args[0]))
            elif cmd == "power_off":
                mock.arm.power_off()
            elif cmd == "remote":
                mock.set_remote_control(args[0].lower() == "on")
            elif cmd == "tcp":
                mock.set_tcp(tuple(float(v) for v in args[:6]), float(args[6]) if len(args) > 6 else None)
            elif cmd == "history":
                samples = mock.history()[-int(args[0]):]
                return {"ok": True, "history": [[s.t_s, list(s.q_rad)] for s in samples]}
            else:
                return {"ok": False, "error": f"unknown command {cmd!r}"}
        except (IndexError, ValueError) as exc:
            return {"ok": False, "error": f"{cmd}: {exc}"}
        return {"ok": True}
