"""`grasplook haptic-bridge`: a Force Dimension Omega.7 as GraspLook haptic packets.

The device (integrations/omega7.py: the SDK, the only code that calls it) is read each cycle:

    handle position (m, the device's own frame) ─┐
    gripper gap (m) → 0 open … 1 closed ─────────┼─> HapticPacket v1 (docs/protocol.md) ─> UDP/TCP
    device button mask → packet button bits ─────┘

at the device's own refresh rate (``dhd.getComFreq``), capped by ``max_rate_hz``. The
packet's bits (docs/protocol.md): 0 engage (dead-man), 1 trial toggle, 2 scale up,
3 scale down; which device button drives which is :class:`ButtonMap`.

Force feedback: the server answers each accepted packet with a force reply (GLF1,
docs/protocol.md) on the same socket. Each cycle the bridge takes the newest reply's force
and gripper force, passes them through the passivity controller (integrations/passivity.py:
the energy a delayed channel would add is dissipated at the handle), adds the walls it
renders itself from the cell's wall model (integrations/local_walls.py; UDP only), caps the
sum by ``max_force_n`` and applies it through ``dhd.setForceAndGripperForce`` (the SDK adds
gravity compensation on top). Replies are judged by the bridge's own clock, whatever the
round trip: when none has *arrived* during the last ``reply_timeout_packets`` cycles, or the
newest answers a packet sent more than ``max_reply_age_s`` ago, the reply's part is zero.
The local walls (passive, computed here) last while the newest reply says the cell is
engaged and one arrived within ``max_reply_age_s``, so a jittery link's gaps do not drop
the floor from under the hand; they go at once with the engage button. A left-handed device
(``dhd.isLeftHanded``) has its gripper force negated, as Force Dimension's own examples do.
With forces off (``gravity_compensation=False``) nothing is applied. On exit the force is
zeroed and a last packet with the engage bit clear releases the dead-man at once.

Three backends share this loop: :class:`Omega7` (the SDK), the same class over faked
bindings (the tests), and integrations/sim_device.py's simulated device and hand.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Callable, Protocol

from grasplook.haptic.force_reply import ZERO_FORCE, ForceReply
from grasplook.haptic.packet import BUTTON_ENGAGE, BUTTON_LOCAL_WALLS, HapticPacket
from grasplook.haptic.tracker import seq_after
from grasplook.integrations.errors import HapticDeviceError
from grasplook.integrations.local_walls import LocalWalls
from grasplook.integrations.omega7 import ButtonMap, DeviceReading, Omega7, gripper_fraction
from grasplook.integrations.packet_sender import PacketSender
from grasplook.integrations.passivity import PortSet
from grasplook.teleop.wall_model import WallModel

__all__ = ["ButtonMap", "Cycle", "DeviceReading", "HapticBridge", "Omega7", "PacketSender", "gripper_fraction"]

log = logging.getLogger("grasplook.haptic_bridge")


class HapticDevice(Protocol):
    """What the bridge needs of a device: `Omega7`, or integrations/sim_device.py's `SimulatedOmega7`."""

    device_id: int | None
    name: str

    def open(self) -> None: ...
    def rate_hz(self) -> float | None: ...
    def read(self) -> DeviceReading: ...
    def apply(self, force_n: tuple[float, float, float], gripper_force_n: float) -> None: ...
    def close(self) -> None: ...


class PacketLink(Protocol):
    """What the bridge needs of its socket: `PacketSender`, or a test's link."""

    transport: str
    address: tuple[str, int]
    sent: int
    failed: int
    received: int
    rejected: int

    def send(self, packet: HapticPacket) -> bool: ...
    def receive(self) -> list[ForceReply]: ...
    def take_models(self) -> list[WallModel]: ...
    def close(self) -> None: ...


def _cap(force_n: tuple[float, float, float], max_n: float) -> tuple[float, float, float]:
    norm = math.sqrt(force_n[0] ** 2 + force_n[1] ** 2 + force_n[2] ** 2)
    if norm <= max_n:
        return force_n
    k = max_n / norm
    return (force_n[0] * k, force_n[1] * k, force_n[2] * k)


VELOCITY_FILTER_S = 0.004  # the wall damper's velocity: low-passed like the cell's (teleop/force_feedback.py)
DEFAULT_BUTTONS = ButtonMap()
MAX_STEP_S = 0.05          # a longer pause between cycles restarts the velocity estimate
SENT_TIMES_KEPT = 8192     # packets whose send time is kept for their reply's age (8 s at 1 kHz)
RELEASE_REPEATS = 3         # release packets sent on stop: one lost on a lossy link must not hold the dead-man


class HapticBridge:
    """Reads ``device``, sends one packet per cycle and applies the force replies;
    ``run`` blocks until ``stop`` is set.

    ``passivity`` (``off`` / ``observer`` / ``controller``) acts on what the replies ask for;
    ``local_walls`` asks the cell for its wall model and renders the walls here (UDP only);
    ``on_cycle`` (a recorder) sees every cycle's `Cycle`."""

    def __init__(self, device: HapticDevice, sender: PacketLink, *, buttons: ButtonMap = DEFAULT_BUTTONS,
                 open_gap_m: float = 0.025, closed_gap_m: float = 0.0, rate_hz: float | None = None,
                 max_rate_hz: float = 1000.0, clock: Callable[[], float] = time.monotonic,
                 force_feedback: bool = True, max_force_n: float = 10.0, max_gripper_force_n: float = 5.0,
                 reply_timeout_packets: int = 50, max_reply_age_s: float = 0.5, passivity: str = "controller",
                 local_walls: bool = False, on_cycle: Callable[[Cycle], None] | None = None) -> None:
        self.device = device
        self.sender = sender
        self.buttons = buttons
        self.open_gap_m = open_gap_m
        self.closed_gap_m = closed_gap_m
        self.requested_rate_hz = rate_hz
        self.max_rate_hz = max_rate_hz
        self.rate_hz = 0.0
        self.clock = clock
        self.seq = 0
        self.last: HapticPacket | None = None
        self.force_feedback = force_feedback
        self.max_force_n = max_force_n
        self.max_gripper_force_n = max_gripper_force_n
        self.reply_timeout_packets = reply_timeout_packets
        self.max_reply_age_s = max_reply_age_s
        self.reply: ForceReply | None = None   # the newest reply received
        self.last_reply_cycle: int | None = None   # the cycle (packet seq) in which a reply last arrived
        self._sent_at: dict[int, float] = {}     # packet seq -> send time, for the reply's age
        self.applied: tuple[tuple[float, float, float], float] = (ZERO_FORCE, 0.0)
        self.passivity = PortSet(passivity, max_force_n=max_force_n, max_gripper_force_n=max_gripper_force_n)
        self.local_walls = local_walls and sender.transport == "udp"
        self.walls = LocalWalls()
        self.on_cycle = on_cycle
        self.cycles = 0
        self._engaged = False
        self._last_t: float | None = None
        self._last_reading: DeviceReading | None = None
        self._velocity = ZERO_FORCE      # raw finite difference, m/s (the observer's)
        self._velocity_filtered = ZERO_FORCE
        self._gap_rate_m_s = 0.0

    @property
    def left_handed(self) -> bool:
        return bool(getattr(self.device, "left_handed", False))

    def step(self) -> HapticPacket:
        """One cycle: read the device, send the packet, apply the newest reply; return the packet."""
        reading = self.device.read()
        now = self.clock()
        bits = self.buttons.packet_buttons(reading.button_mask)
        engaged = bool(bits & BUTTON_ENGAGE)
        if self.local_walls:
            bits |= BUTTON_LOCAL_WALLS
        packet = HapticPacket(self.seq & 0xFFFFFFFF, now, reading.position_m,
                              gripper_fraction(reading.gripper_gap_m, self.open_gap_m, self.closed_gap_m), bits)
        self.seq += 1
        if engaged and not self._engaged:
            self.walls.pressed(packet.seq)
            self.passivity.reset()  # each engagement is a new contact episode: no stored budget
        elif not engaged and self._engaged:
            self.walls.released()
        self._engaged = engaged
        self.sender.send(packet)
        self.last = packet
        self._sent_at[packet.seq] = now
        self._sent_at.pop((packet.seq - SENT_TIMES_KEPT) & 0xFFFFFFFF, None)
        dt = self._measure(reading, now)
        self._apply_replies(packet, reading, dt)
        return packet

    def _measure(self, reading: DeviceReading, now: float) -> float:
        """Seconds since the last cycle; updates the handle's and the gripper's velocities."""
        last_t, last = self._last_t, self._last_reading
        self._last_t, self._last_reading = now, reading
        if last_t is None or last is None or not 0.0 < now - last_t <= MAX_STEP_S:
            self._velocity = self._velocity_filtered = ZERO_FORCE
            self._gap_rate_m_s = 0.0
            return 0.0
        dt = now - last_t
        p, q = reading.position_m, last.position_m
        raw = ((p[0] - q[0]) / dt, (p[1] - q[1]) / dt, (p[2] - q[2]) / dt)
        a = dt / (VELOCITY_FILTER_S + dt)
        f = self._velocity_filtered
        self._velocity = raw
        self._velocity_filtered = (f[0] + a * (raw[0] - f[0]), f[1] + a * (raw[1] - f[1]), f[2] + a * (raw[2] - f[2]))
        self._gap_rate_m_s = (reading.gripper_gap_m - last.gripper_gap_m) / dt
        return dt

    def _apply_replies(self, packet: HapticPacket, reading: DeviceReading, dt: float) -> None:
        sent_seq = packet.seq
        for received in self.sender.receive():
            if seq_after(received.seq, sent_seq):
                continue  # answers a packet not sent yet: not ours
            self.last_reply_cycle = sent_seq
            if self.reply is None or seq_after(received.seq, self.reply.seq):
                self.reply = received
        for model in self.sender.take_models():
            self.walls.offer(model, sent_seq)
        channel, gripper = ZERO_FORCE, 0.0
        reply = self.reply
        fresh = walls_live = False
        if reply is not None and self.last_reply_cycle is not None:
            sent_at = self._sent_at.get(reply.seq)
            young = sent_at is not None and packet.t_s - sent_at <= self.max_reply_age_s
            fresh = young and (sent_seq - self.last_reply_cycle) & 0xFFFFFFFF <= self.reply_timeout_packets
            walls_live = young and reply.engaged and self._engaged
        if self.force_feedback and fresh and reply is not None:
            channel = _cap(reply.force_n, self.max_force_n)
            gripper = max(-self.max_gripper_force_n, min(self.max_gripper_force_n, reply.gripper_force_n))
        if dt > 0.0:  # the channel's part through the observer / controller
            channel, gripper = self.passivity.step(channel, self._velocity, gripper, self._gap_rate_m_s, dt)
        local = ZERO_FORCE
        if self.force_feedback and self.local_walls:
            local = self.walls.force(reading.position_m, self._velocity_filtered, dt, cell_engaged=walls_live)
        force = _cap((channel[0] + local[0], channel[1] + local[1], channel[2] + local[2]), self.max_force_n)
        gripper = max(-self.max_gripper_force_n, min(self.max_gripper_force_n, gripper))
        self.applied = (force, gripper)
        self.device.apply(force, -gripper if self.left_handed else gripper)
        self.cycles += 1
        if self.on_cycle is not None:
            self.on_cycle(Cycle(packet.t_s, reading, self._velocity, force, gripper, channel, local,
                                self.passivity.energy_j, self.passivity.damping_n_s_m))

    def release(self) -> None:
        """Zero the force, then send the last position with every button clear (over UDP
        RELEASE_REPEATS times: a lossy link may take one, and the cell would then stop only at
        staleness): the robot stops following now."""
        self.applied = (ZERO_FORCE, 0.0)
        self.walls.released()
        self._engaged = False
        if self.device.device_id is not None:
            try:
                self.device.apply(ZERO_FORCE, 0.0)
            except HapticDeviceError as exc:
                log.warning("zeroing the force on release: %s", exc)
        if self.last is not None:
            for _ in range(RELEASE_REPEATS if self.sender.transport == "udp" else 1):  # TCP loses none
                packet = HapticPacket(self.seq & 0xFFFFFFFF, self.clock(), self.last.position_m, self.last.gripper, 0)
                self.seq += 1
                self.sender.send(packet)

    def status(self) -> dict:
        """The bridge's `/health`: device, link counters, passivity, local walls."""
        return {"device": self.device.name, "left_handed": self.left_handed, "rate_hz": self.rate_hz,
                "cycles": self.cycles, "engaged": self._engaged,
                "link": {"address": f"{self.sender.address[0]}:{self.sender.address[1]}",
                         "transport": self.sender.transport, "sent": self.sender.sent, "failed": self.sender.failed,
                         "replies": self.sender.received, "rejected": self.sender.rejected,
                         "last_reply_seq": None if self.reply is None else self.reply.seq},
                "applied": {"force_n": [round(c, 4) for c in self.applied[0]], "gripper_n": round(self.applied[1], 4)},
                "passivity": self.passivity.status(),
                "local_walls": {"enabled": self.local_walls, **self.walls.status()}}

    def run(self, stop: threading.Event, max_packets: int | None = None) -> int:
        """Open the device, stream until ``stop`` (or ``max_packets``), release, close; return packets sent."""
        self.device.open()
        try:
            device_hz = self.device.rate_hz()
            self.rate_hz = min(self.max_rate_hz, self.requested_rate_hz or device_hz or self.max_rate_hz)
            log.info("streaming %s at %.0f Hz to %s:%d over %s (passivity %s, local walls %s)", self.device.name,
                     self.rate_hz, *self.sender.address, self.sender.transport, self.passivity.mode,
                     "on" if self.local_walls else "off")
            period_s = 1.0 / self.rate_hz
            next_s = time.monotonic()
            count = 0
            try:
                while not stop.is_set() and (max_packets is None or count < max_packets):
                    self.step()
                    count += 1
                    next_s += period_s
                    delay_s = next_s - time.monotonic()
                    if delay_s > 0:
                        time.sleep(delay_s)
                    elif delay_s < -period_s:  # fell behind (a slow SDK call): resynchronise, no burst
                        next_s = time.monotonic()
            except KeyboardInterrupt:  # Ctrl-C is the normal way to stop: release, then close
                log.info("interrupted after %d packets", count)
            return count
        finally:
            self.release()  # also when the device failed: drop the dead-man now, not at staleness
            self.device.close()
            self.sender.close()


@dataclass(frozen=True, slots=True)
class Cycle:
    """One device cycle as the recorder sees it (haptic frame; N, m, m/s, J, N·s/m)."""

    t_s: float
    reading: DeviceReading
    velocity_m_s: tuple[float, float, float]
    force_n: tuple[float, float, float]           # commanded to the device (before its servo delay)
    gripper_n: float                              # positive resists closing (before the handedness sign)
    channel_n: tuple[float, float, float]         # the replies' part after the passivity controller
    local_n: tuple[float, float, float]           # the walls rendered here
    energy_j: tuple[float, float, float, float]   # observer: x, y, z, gripper (<= 0 passive)
    damping_n_s_m: tuple[float, float, float, float]
