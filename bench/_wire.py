"""The RTDE conversation on the loopback wire, with the kernel's timestamps.

A benchmark that stamps packages in the mock controller's own event loop measures the mock
too: when the hypervisor or anything else holds the mock up for a few milliseconds, a reply
that reached its socket on time is stamped late, and the mock's next package is stamped when
it finally runs. Here a packet socket on ``lo`` (AF_PACKET, needs root or CAP_NET_RAW) sees
every TCP segment to and from the controller's RTDE port, each stamped by the kernel as it
crossed the loopback device (SO_TIMESTAMPNS, CLOCK_REALTIME). That is what the controller
would see on its network port: when package k left, and when the daemon's answer to it
arrived — whatever either process's scheduler did.

Each direction is reassembled from TCP sequence numbers and cut into RTDE frames; a frame's
time is that of the segment carrying its last byte. Input recipes are named from the
daemon's SETUP_INPUTS requests and the controller's replies, in order, so the heartbeat's
data packages can be told from the joint targets'.
"""

from __future__ import annotations

import socket
import struct
import threading
import time

from grasplook.io.ur.rtde_codec import HEADER, HEADER_SIZE, PackageType

ETH_P_ALL = 0x0003
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
PACKET_OUTGOING = 4        # the transmit copy of a loopback packet: each one is seen twice
SOL_PACKET = 263
PACKET_STATISTICS = 6
TIMESPEC = struct.Struct("@qq")


class _Stream:
    """One direction of one TCP connection: bytes in order, cut into RTDE frames."""

    def __init__(self) -> None:
        self.next_seq: int | None = None
        self.buffer = bytearray()

    def feed(self, seq: int, payload: bytes) -> list[tuple[int, bytes]]:
        if self.next_seq is None:
            self.next_seq = seq
        offset = (seq - self.next_seq) % (1 << 32)
        if offset >= 1 << 31:  # a retransmission of bytes already seen
            skip = (self.next_seq - seq) % (1 << 32)
            payload, offset = payload[skip:], 0
        if offset:  # a hole: the capture lost a segment; start again at a frame boundary later
            self.buffer.clear()
            self.next_seq = seq
        self.buffer += payload
        self.next_seq = (self.next_seq + len(payload)) % (1 << 32)
        frames = []
        while len(self.buffer) >= HEADER_SIZE:
            size, kind = HEADER.unpack_from(self.buffer)
            if size < HEADER_SIZE or len(self.buffer) < size:
                break
            frames.append((kind, bytes(self.buffer[HEADER_SIZE:size])))
            del self.buffer[:size]
        return frames


class WireMeter(threading.Thread):
    """Captures the RTDE traffic of ``port`` on ``lo`` until :meth:`stop`."""

    def __init__(self, port: int) -> None:
        super().__init__(name="wire-meter", daemon=True)
        self.port = port
        self.sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 16 << 20)
        self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self.sock.bind(("lo", 0))
        self.sock.settimeout(0.2)
        self._stopping = threading.Event()
        self._streams: dict[tuple[int, int], _Stream] = {}
        self._pending_inputs: dict[int, list[tuple[str, ...]]] = {}  # daemon port -> requested recipes
        self.input_recipes: dict[int, tuple[str, ...]] = {}           # recipe id -> names
        self.sent_ns: list[int] = []        # controller -> daemon data packages (the cycles)
        self.inputs: list[tuple[int, int]] = []  # daemon -> controller data packages: (t_ns, recipe id)

    @staticmethod
    def available() -> str | None:
        """None when a packet socket can be opened here, else why not."""
        try:
            socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL)).close()
        except (OSError, AttributeError) as exc:
            return f"no packet socket ({exc}): run as root or with CAP_NET_RAW"
        return None

    def stop(self) -> None:
        self._stopping.set()
        self.join(2.0)
        self.sock.close()

    def dropped(self) -> int:
        """Packets the kernel dropped for this socket since the last call (its buffer was full)."""
        raw = self.sock.getsockopt(SOL_PACKET, PACKET_STATISTICS, 8)
        return struct.unpack("II", raw)[1]

    def run(self) -> None:
        while not self._stopping.is_set():
            try:
                data, ancillary, _flags, address = self.sock.recvmsg(65536, socket.CMSG_SPACE(TIMESPEC.size))
            except TimeoutError:
                continue
            except OSError:
                return
            if address[2] == PACKET_OUTGOING:
                continue
            t_ns = next((sec * 1_000_000_000 + nsec for level, kind, value in ancillary
                         if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS
                         for sec, nsec in [TIMESPEC.unpack_from(value)]), None)
            if t_ns is not None:
                self._segment(t_ns, data)

    def _segment(self, t_ns: int, frame: bytes) -> None:
        if len(frame) < 14 + 20 or frame[12:14] != b"\x08\x00" or frame[14 + 9] != socket.IPPROTO_TCP:
            return
        ip = 14
        ihl = (frame[ip] & 0x0F) * 4
        total = struct.unpack_from(">H", frame, ip + 2)[0]
        tcp = ip + ihl
        sport, dport, seq = struct.unpack_from(">HHI", frame, tcp)
        if self.port not in (sport, dport):
            return
        payload = frame[tcp + (frame[tcp + 12] >> 4) * 4: ip + total]
        if not payload:
            return
        for kind, body in self._streams.setdefault((sport, dport), _Stream()).feed(seq, payload):
            self._frame(t_ns, sport, dport, kind, body)

    def _frame(self, t_ns: int, sport: int, dport: int, kind: int, body: bytes) -> None:
        from_controller = sport == self.port
        if kind == PackageType.DATA_PACKAGE and body:
            if from_controller:
                self.sent_ns.append(t_ns)
            else:
                self.inputs.append((t_ns, body[0]))
        elif kind == PackageType.CONTROL_PACKAGE_SETUP_INPUTS:
            if not from_controller:  # the daemon's request: names
                names = tuple(body.decode("ascii", "replace").split(","))
                self._pending_inputs.setdefault(sport, []).append(names)
            elif body and self._pending_inputs.get(dport):  # the controller's reply: recipe id, types
                names = self._pending_inputs[dport].pop(0)
                if body[0]:
                    self.input_recipes[body[0]] = names
        elif kind == PackageType.CONTROL_PACKAGE_START and not from_controller:
            self.sent_ns.clear()  # cycles count from the daemon's (last) START
            self.inputs.clear()

    def result(self, heartbeat_name: str, window_ns: tuple[int, int]) -> dict:
        """Per controller cycle in the window: the heartbeat answering package k must arrive
        before package k+1 leaves (pairing by order, as the mock's own meter does).
        ``missed_within_a_period``: those of the missed whose answer still came within one
        period (the median interval) of package k — the controller sent k late and k+1 on
        time, which a real-time controller would not; the daemon had less than a cycle."""
        ids = {rid for rid, names in self.input_recipes.items() if names == (heartbeat_name,)}
        heartbeats = [t for t, rid in self.inputs if rid in ids]
        lo, hi = window_ns
        intervals = sorted(b - a for a, b in zip(self.sent_ns, self.sent_ns[1:]))
        period_ns = intervals[len(intervals) // 2] if intervals else 0
        replies_ms, missed, unanswered, cycles, short = [], 0, 0, 0, 0
        for k in range(len(self.sent_ns) - 1):
            sent, next_sent = self.sent_ns[k], self.sent_ns[k + 1]
            if not lo <= sent < hi:
                continue
            cycles += 1
            if k >= len(heartbeats):
                unanswered += 1
                missed += 1
                continue
            replies_ms.append((heartbeats[k] - sent) * 1e-6)
            if heartbeats[k] > next_sent:
                missed += 1
                if heartbeats[k] - sent <= period_ns:  # answered within a period of a package that left late
                    short += 1
        return {"cycles": cycles, "missed": missed, "missed_within_a_period": short,
                "unanswered": unanswered, "replies_ms": replies_ms,
                "send_interval_ms": [(b - a) * 1e-6 for a, b in zip(self.sent_ns, self.sent_ns[1:])
                                     if lo <= a < hi]}


def now_ns() -> int:
    """The clock the kernel stamps packets with."""
    return time.time_ns()
