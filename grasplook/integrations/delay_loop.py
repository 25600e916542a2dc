"""The force loop closed across a delayed link, in simulated time: sim device → bridge → link → cell.

Everything here is the real code but the clock and the sockets: the simulated Omega.7 and
hand (integrations/sim_device.py), the real `HapticBridge` with its passivity controller and
local walls, and at the cell the real `ForceLink` over the real `ForceRenderer` and
`WorkspaceMapper`. Between them a `DelayedLink` carries the encoded datagrams with a one-way
delay, order-preserving jitter and random loss from a seeded generator, so a run is exactly
repeatable and takes a fraction of the time it simulates. The arm is not simulated: the cell
engages with the tool at `tcp_base_m` and never moves it, which is what the walls need.

`run_floor(...)` is what the tests and bench/bench_kinesthetic.py use: push into the floor at
5 cm/s and hold, and report what the hand felt (`FloorRun`).
"""

from __future__ import annotations

import heapq
import math
import random
from dataclasses import dataclass, field

from grasplook.haptic import force_reply
from grasplook.haptic.force_reply import decode as decode_reply
from grasplook.haptic.packet import HapticPacket
from grasplook.haptic.packet import decode as decode_packet
from grasplook.haptic.packet import encode as encode_packet
from grasplook.haptic.tracker import HapticSample
from grasplook.integrations.haptic_bridge import Cycle, HapticBridge
from grasplook.integrations.sim_device import HandParams, Motion, SimulatedHandle, SimulatedOmega7
from grasplook.teleop import wall_model
from grasplook.teleop.force_feedback import ForceRenderer
from grasplook.teleop.force_link import ForceLink
from grasplook.teleop.force_settings import ForceFeedbackSettings
from grasplook.teleop.mapping import WorkspaceMapper
from grasplook.teleop.workspace import Vec3, Workspace

HAPTIC2BASE = ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))  # config.toml's default
UR3_WORKSPACE = Workspace((0.0, 0.0, 0.1519), 0.50, 0.02, 0.12)     # config.toml's default for a UR3
TCP_START_M = (0.30, 0.0, 0.07)                                     # 5 cm above the floor


class SimClock:
    def __init__(self) -> None:
        self.t_s = 0.0

    def __call__(self) -> float:
        return self.t_s


@dataclass(slots=True)
class DelayedLink:
    """Datagrams each way after ``rtt_s / 2`` ± ``jitter`` (a fraction of it), order kept, ``loss`` dropped."""

    rtt_s: float
    jitter: float = 0.0
    loss: float = 0.0
    seed: int = 1
    _rng: random.Random = field(init=False)
    _queue: list = field(default_factory=list)
    _n: int = 0
    _last_out: dict = field(default_factory=dict)
    dropped: int = 0

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)

    def put(self, now_s: float, direction: str, data: bytes) -> None:
        if self.loss > 0.0 and self._rng.random() < self.loss:
            self.dropped += 1
            return
        one_way = self.rtt_s / 2.0
        delay = one_way * (1.0 + self.jitter * (2.0 * self._rng.random() - 1.0))
        due = max(now_s + delay, self._last_out.get(direction, 0.0))  # order-preserving
        self._last_out[direction] = due
        self._n += 1
        heapq.heappush(self._queue, (due, self._n, direction, data))

    def due(self, now_s: float) -> list[tuple[str, bytes]]:
        out = []
        while self._queue and self._queue[0][0] <= now_s + 1e-12:
            _, _, direction, data = heapq.heappop(self._queue)
            out.append((direction, data))
        return out


class _Control:
    engaged = False
    outcome = None


class _Robot:
    state = None


class SimulatedCell:
    """The cell's force side: packets in, GLF1 (and GLW1) datagrams out, with the daemon's own parts."""

    def __init__(self, settings: ForceFeedbackSettings, *, workspace: Workspace = UR3_WORKSPACE,
                 scale: int = 3, tcp_base_m: Vec3 = TCP_START_M) -> None:
        self.tcp_base_m = tcp_base_m
        self.control = _Control()
        self.mapper = WorkspaceMapper(haptic2base_rotation=HAPTIC2BASE, scale=scale, locks=(), mode="clutch",
                                      workspace=workspace)
        self.link = ForceLink(ForceRenderer(settings, workspace), control=self.control, mapper=self.mapper,
                              haptic2base_rotation=HAPTIC2BASE, tool_position_at=lambda q: tcp_base_m,
                              robot=_Robot())

    def on_datagram(self, data: bytes, now_s: float) -> list[bytes]:
        packet = decode_packet(data)
        if packet.engaged and not self.mapper.engaged:
            self.mapper.engage(packet.position_m, self.tcp_base_m, packet.t_s)
        elif not packet.engaged and self.mapper.engaged:
            self.mapper.disengage()
        self.control.engaged = packet.engaged
        sample = HapticSample(packet, "udp:127.0.0.1:40000", now_s)
        out = [force_reply.encode(self.link.reply(sample))]
        extra = self.link.wall_model_datagram(sample)
        if extra is not None:
            out.append(extra)
        return out


class LinkSender:
    """`PacketSender`'s interface over a `DelayedLink` (UDP semantics)."""

    transport = "udp"
    address = ("sim", 0)

    def __init__(self, link: DelayedLink, clock: SimClock) -> None:
        self.link = link
        self.clock = clock
        self.sent = self.failed = self.received = self.rejected = 0
        self.inbox: list[bytes] = []
        self._models: list = []

    def send(self, packet: HapticPacket) -> bool:
        self.link.put(self.clock(), "up", encode_packet(packet))
        self.sent += 1
        return True

    def receive(self):
        replies = []
        for data in self.inbox:
            if wall_model.is_wall_model(data):
                self._models.append(wall_model.decode(data))
            else:
                replies.append(decode_reply(data))
        self.inbox = []
        self.received += len(replies)
        return replies

    def take_models(self):
        models, self._models = self._models, []
        return models

    def close(self) -> None:
        pass


@dataclass
class FloorRun:
    """What one push into the floor did; forces in N, positions in m, energy in J."""

    rtt_s: float
    passivity: str
    local_walls: bool
    t_s: list[float]
    z_m: list[float]
    fz_n: list[float]
    energy_z_j: list[float]
    contact_at_s: float | None    # when the hand felt the floor
    hold_at_s: float | None       # when the hand's set-point stopped, pressing in
    surface_z_m: float            # the floor, in handle coordinates (where the wall starts)
    peak_energy_j: float          # the observer's largest E over the run (z axis; <= 0 passive)
    max_force_n: float            # the largest force the bridge commanded

    def window(self, after_hold_s: float) -> tuple[list[float], list[float]]:
        """z and fz from ``after_hold_s`` into the hold to the end."""
        t0 = (self.hold_at_s if self.hold_at_s is not None else math.inf) + after_hold_s
        idx = [i for i, t in enumerate(self.t_s) if t >= t0]
        return [self.z_m[i] for i in idx], [self.fz_n[i] for i in idx]

    def peak_to_peak_m(self, after_hold_s: float = 0.5) -> float:
        """Peak-to-peak of the handle's z from ``after_hold_s`` into the hold (nan: never held)."""
        z, _ = self.window(after_hold_s)
        return max(z) - min(z) if z else math.nan

    def hold_stiffness_n_m(self) -> float:
        """Mean force over the last 0.5 s / the handle's depth below the floor's surface then."""
        t_end = self.t_s[-1]
        pts = [(z, f) for t, z, f in zip(self.t_s, self.z_m, self.fz_n) if t >= t_end - 0.5]
        depth = self.surface_z_m - sum(p[0] for p in pts) / len(pts)
        return sum(p[1] for p in pts) / len(pts) / depth if depth > 0.0 else math.nan

    def stiffness_n_m(self) -> float:
        """ΔF/Δx the hand felt pressing in: the regression slope of fz on −z over the loading phase
        (from contact until the hand's set-point stops), N per metre of handle."""
        if self.contact_at_s is None or self.hold_at_s is None:
            return math.nan
        t0, t1 = self.contact_at_s + 0.02, self.hold_at_s
        pts = [(-z, f) for t, z, f in zip(self.t_s, self.z_m, self.fz_n) if t0 <= t <= t1]
        if len(pts) < 3:
            return math.nan
        mx = sum(p[0] for p in pts) / len(pts)
        my = sum(p[1] for p in pts) / len(pts)
        sxx = sum((p[0] - mx) ** 2 for p in pts)
        sxy = sum((p[0] - mx) * (p[1] - my) for p in pts)
        return sxy / sxx if sxx > 0.0 else math.nan


def run_floor(rtt_s: float, *, passivity: str = "controller", local_walls: bool = False,
              hand: HandParams | None = None, seconds: float = 3.0, device_hz: float = 1000.0,
              jitter: float = 0.0, loss: float = 0.0, seed: int = 1,
              settings: ForceFeedbackSettings | None = None) -> FloorRun:
    """Push into the floor at 5 cm/s and hold, through ``rtt_s`` of round trip."""
    clock = SimClock()
    handle = SimulatedHandle(hand=hand or HandParams.relaxed(), motion=Motion("floor"))
    device = SimulatedOmega7(handle, clock, rate_hz=device_hz)
    link = DelayedLink(rtt_s, jitter, loss, seed)
    cell = SimulatedCell(settings or ForceFeedbackSettings())
    surface_z_m = (cell.mapper.workspace.floor_z_m - cell.tcp_base_m[2]) / cell.mapper.scale
    sender = LinkSender(link, clock)
    cycles: list[Cycle] = []
    bridge = HapticBridge(device, sender, clock=clock, passivity=passivity, local_walls=local_walls,
                          max_force_n=10.0, max_gripper_force_n=5.0, on_cycle=cycles.append)
    device.open()
    period = 1.0 / device_hz
    for n in range(int(seconds * device_hz)):
        clock.t_s = n * period
        for direction, data in link.due(clock.t_s):
            if direction == "up":
                for out in cell.on_datagram(data, clock.t_s):
                    link.put(clock.t_s, "down", out)
            else:
                sender.inbox.append(data)
        bridge.step()
    return FloorRun(rtt_s, passivity, local_walls, [c.t_s for c in cycles],
                    [c.reading.position_m[2] for c in cycles], [c.force_n[2] for c in cycles],
                    [c.energy_j[2] for c in cycles], handle.motion.contact_at_s,
                    None if handle.motion.contact_at_s is None
                    else handle.motion.contact_at_s + handle.motion.press_m / handle.motion.speed_m_s, surface_z_m,
                    max((c.energy_j[2] for c in cycles), default=0.0),
                    max((math.sqrt(sum(f * f for f in c.force_n)) for c in cycles), default=0.0))
