"""`grasplook haptic-bridge` with the Force Dimension bindings faked at the module boundary.

A fake ``forcedimension_core.dhd`` module (the SDK calls the bridge makes, with the
bindings' signatures and return conventions) is put in sys.modules; everything above
it — the Omega7 adapter, packet building, rate, UDP/TCP sending, the CLI — is real, and
the packets are received on loopback and decoded with grasplook.haptic.packet.
"""

from __future__ import annotations

import socket
import sys
import threading
import types

import pytest

from grasplook.cli import main
from grasplook.haptic.packet import (
    BUTTON_ENGAGE,
    BUTTON_LOCAL_WALLS,
    BUTTON_SCALE_UP,
    BUTTON_TRIAL,
    PACKET_SIZE,
    TcpDeframer,
    decode,
)
from grasplook.integrations.haptic_bridge import ButtonMap, HapticBridge, Omega7, PacketSender, gripper_fraction


class FakeDhd(types.ModuleType):
    """forcedimension_core.dhd as far as the bridge uses it (forcedimension-core 1.0 signatures)."""

    def __init__(self, *, open_result: int = 0, com_freq_khz: float = 4.0) -> None:
        super().__init__("forcedimension_core.dhd")
        self.open_result = open_result
        self.com_freq_khz = com_freq_khz
        self.calls: list[tuple] = []
        self.reads = 0
        self.fail_position_at: int | None = None

    # each cycle's reading is a function of how many reads happened
    def _position(self, k: int) -> tuple[float, float, float]:
        return (0.001 * k, -0.002 * k, 0.05)

    def _gap(self, k: int) -> float:
        return 0.025 - 0.001 * k  # closing slowly from fully open

    def _mask(self, k: int) -> int:
        return (0b001 if k >= 3 else 0) | (0b010 if k == 5 else 0)  # button 0 held from k=3; 1 tapped at 5

    def open(self) -> int:
        self.calls.append(("open",))
        return self.open_result

    def openID(self, index: int) -> int:
        self.calls.append(("openID", index))
        return self.open_result

    def errorGetLastStr(self) -> str:
        return "no device found"

    def getSystemName(self, ID: int = -1):
        return "omega.7"

    def getComFreq(self, ID: int = -1) -> float:
        return self.com_freq_khz

    def enableForce(self, enable: bool, ID: int = -1) -> int:
        self.calls.append(("enableForce", enable))
        return 0

    def setForceAndGripperForce(self, f, fg: float, ID: int = -1) -> int:
        self.calls.append(("setForceAndGripperForce", tuple(f), fg))
        return 0

    def getPosition(self, out, ID: int = -1) -> int:
        if self.fail_position_at is not None and self.reads >= self.fail_position_at:
            return -1
        out[0], out[1], out[2] = self._position(self.reads)
        return 0

    def getGripperGap(self, out, ID: int = -1) -> int:
        out.value = self._gap(self.reads)
        return 0

    def getButtonMask(self, ID: int = -1) -> int:
        mask = self._mask(self.reads)
        self.reads += 1  # the last call of a cycle
        return mask

    def close(self, ID: int = -1) -> int:
        self.calls.append(("close",))
        return 0


@pytest.fixture
def fake_dhd(monkeypatch):
    dhd = FakeDhd()
    package = types.ModuleType("forcedimension_core")
    package.dhd = dhd
    monkeypatch.setitem(sys.modules, "forcedimension_core", package)
    monkeypatch.setitem(sys.modules, "forcedimension_core.dhd", dhd)
    return dhd


@pytest.fixture
def udp_receiver():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    yield sock
    sock.close()


def receive_udp(sock, n: int):
    return [decode(sock.recv(256)) for _ in range(n)]


def test_gripper_fraction_maps_gap_to_closed_fraction():
    assert gripper_fraction(0.025, open_gap_m=0.025) == 0.0
    assert gripper_fraction(0.0, open_gap_m=0.025) == 1.0
    assert gripper_fraction(0.0125, open_gap_m=0.025) == pytest.approx(0.5)
    assert gripper_fraction(0.04, open_gap_m=0.025) == 0.0       # clamped
    assert gripper_fraction(-0.01, open_gap_m=0.025) == 1.0
    assert gripper_fraction(float("nan"), open_gap_m=0.025) == 0.0


def test_button_map():
    buttons = ButtonMap(engage=0, trial=1, scale_up=4)
    assert buttons.packet_buttons(0b00001) == BUTTON_ENGAGE
    assert buttons.packet_buttons(0b10010) == BUTTON_TRIAL | BUTTON_SCALE_UP
    assert ButtonMap(engage=None).packet_buttons(0xFFFFFFFF) == 0


def test_cli_streams_packets_over_udp(fake_dhd, udp_receiver, capsys):
    port = udp_receiver.getsockname()[1]
    status = main(["haptic-bridge", "--udp", f"127.0.0.1:{port}", "--count", "8", "--rate", "500",
                   "--trial-button", "1"])
    assert status == 0
    packets = receive_udp(udp_receiver, 11)  # 8 + the release, three times over UDP (one may be lost)
    assert [p.seq for p in packets] == list(range(11))
    assert all(p.buttons == 0 and p.position_m == packets[7].position_m for p in packets[8:])
    assert packets[2].position_m == pytest.approx((0.002, -0.004, 0.05))
    assert packets[0].gripper == 0.0 and packets[5].gripper == pytest.approx(0.2)
    assert [p.buttons & ~BUTTON_LOCAL_WALLS for p in packets[:8]] == [0, 0, 0, 1, 1, 1 | BUTTON_TRIAL, 1, 1]
    assert all(p.buttons & BUTTON_LOCAL_WALLS for p in packets[:8])  # UDP: the walls are rendered here
    assert packets[8].buttons == 0 and packets[8].position_m == packets[7].position_m
    assert all(b.t_s > a.t_s for a, b in zip(packets, packets[1:]))
    # gravity compensation: forces on, zero force each cycle (nobody replies), forces off, then close
    assert fake_dhd.calls[0] == ("open",) and fake_dhd.calls[1] == ("enableForce", True)
    zero = ("setForceAndGripperForce", (0.0, 0.0, 0.0), 0.0)
    assert fake_dhd.calls.count(zero) >= 8
    assert all(c == zero for c in fake_dhd.calls if c[0] == "setForceAndGripperForce")
    assert fake_dhd.calls[-3:] == [zero, ("enableForce", False), ("close",)]
    assert "sent 8 haptic packets" in capsys.readouterr().out


def test_cli_tcp_stream_is_length_prefixed(fake_dhd):
    server = socket.create_server(("127.0.0.1", 0))
    server.settimeout(3.0)
    received = bytearray()

    def accept():
        conn, _ = server.accept()
        with conn:
            while chunk := conn.recv(4096):
                received.extend(chunk)

    thread = threading.Thread(target=accept)
    thread.start()
    status = main(["haptic-bridge", "--tcp", f"127.0.0.1:{server.getsockname()[1]}", "--count", "5",
                   "--no-gravity-compensation", "--device", "1"])
    thread.join(3.0)
    server.close()
    assert status == 0
    payloads = TcpDeframer().feed(bytes(received))
    assert len(payloads) == 6 and all(len(p) == PACKET_SIZE for p in payloads)
    assert [decode(p).seq for p in payloads] == list(range(6))
    assert ("openID", 1) in fake_dhd.calls and ("enableForce", True) not in fake_dhd.calls


def test_rate_follows_the_device_capped(fake_dhd, udp_receiver):
    port = udp_receiver.getsockname()[1]
    bridge = HapticBridge(Omega7(), PacketSender("127.0.0.1", port), max_rate_hz=1000.0)
    bridge.run(threading.Event(), max_packets=3)
    assert bridge.rate_hz == 1000.0            # device reports 4 kHz
    fake_dhd.com_freq_khz = 0.25
    bridge = HapticBridge(Omega7(), PacketSender("127.0.0.1", port))
    bridge.run(threading.Event(), max_packets=3)
    assert bridge.rate_hz == 250.0


def test_device_that_cannot_open_is_a_clear_error(fake_dhd, capsys):
    fake_dhd.open_result = -1
    assert main(["haptic-bridge", "--count", "1"]) == 1
    err = capsys.readouterr().err
    assert "cannot open the first device: no device found" in err


def test_failed_read_stops_with_the_sdk_reason_and_releases_the_device(fake_dhd, udp_receiver, capsys):
    fake_dhd.fail_position_at = 4
    port = udp_receiver.getsockname()[1]
    assert main(["haptic-bridge", "--udp", f"127.0.0.1:{port}", "--count", "10"]) == 1
    assert "dhd.getPosition failed: no device found" in capsys.readouterr().err
    assert fake_dhd.calls[-1] == ("close",)
    packets = receive_udp(udp_receiver, 5)  # 4 good ones, then the release
    assert packets[3].buttons & BUTTON_ENGAGE and packets[4].buttons == 0


def test_missing_bindings_say_what_to_install(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "forcedimension_core", None)  # import raises ImportError
    monkeypatch.delitem(sys.modules, "forcedimension_core.dhd", raising=False)
    assert main(["haptic-bridge", "--count", "1"]) == 1
    assert "pip install 'grasplook[haptic]'" in capsys.readouterr().err


def test_bad_arguments_exit_2(fake_dhd, capsys):
    assert main(["haptic-bridge", "--rate", "0"]) == 2
    with pytest.raises(SystemExit) as exc:
        main(["haptic-bridge", "--udp", "nowhere"])
    assert exc.value.code == 2


# --- force feedback --------------------------------------------------------------------------------------------

class ReplyingServer:
    """A loopback UDP server that answers packet n with force (n, 0, −n/10) N while `replying`."""

    def __init__(self, transport: str = "udp") -> None:
        self.transport = transport
        self.replying = True
        self.extra: list[bytes] = []        # raw datagrams sent after the next reply (bad replies)
        self.seen: list[int] = []
        if transport == "udp":
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.bind(("127.0.0.1", 0))
        else:
            self.sock = socket.create_server(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve_udp if transport == "udp" else self._serve_tcp)
        self._thread.start()

    def _reply_for(self, seq: int):
        from grasplook.haptic.force_reply import FLAG_ENGAGED, ForceReply

        return ForceReply(seq, (float(seq), 0.0, -seq / 10), 0.5, FLAG_ENGAGED)

    def _serve_udp(self) -> None:
        from grasplook.haptic.force_reply import encode as encode_reply

        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(256)
            except socket.timeout:
                continue
            packet = decode(data)
            self.seen.append(packet.seq)
            if self.replying:
                self.sock.sendto(encode_reply(self._reply_for(packet.seq)), addr)
                for raw in self.extra:
                    self.sock.sendto(raw, addr)
                self.extra.clear()

    def _serve_tcp(self) -> None:
        from grasplook.haptic.force_reply import encode_tcp as encode_reply_tcp

        try:
            conn, _ = self.sock.accept()
        except socket.timeout:
            return
        conn.settimeout(0.2)
        deframer = TcpDeframer()
        with conn:
            while not self._stop.is_set():
                try:
                    data = conn.recv(4096)
                except socket.timeout:
                    continue
                if not data:
                    return
                for payload in deframer.feed(data):
                    packet = decode(payload)
                    self.seen.append(packet.seq)
                    if self.replying:
                        conn.sendall(encode_reply_tcp(self._reply_for(packet.seq)))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


def applied_forces(fake_dhd):
    return [(c[1], c[2]) for c in fake_dhd.calls if c[0] == "setForceAndGripperForce"]


def run_steps(bridge, n: int, wait_s: float = 0.01) -> None:
    import time

    for _ in range(n):
        bridge.step()
        time.sleep(wait_s)   # time for the loopback reply, as one device period would give


@pytest.mark.parametrize("transport", ["udp", "tcp"])
def test_replies_are_applied_through_set_force_and_gripper_force(fake_dhd, transport):
    server = ReplyingServer(transport)
    try:
        bridge = HapticBridge(Omega7(), PacketSender("127.0.0.1", server.port, transport), passivity="off")
        bridge.device.open()
        run_steps(bridge, 6)
        forces = applied_forces(fake_dhd)
        assert len(forces) == 6
        # step k applies the newest reply it has, normally the one to packet k−1 (one period of round trip)
        answered = [force[0] for force, _ in forces[1:]]
        assert answered == sorted(answered) and answered[-1] >= 3
        for k, (force, gripper) in enumerate(forces[1:], start=1):
            seq = force[0]
            assert k - 3 <= seq <= k and force == (seq, 0.0, -seq / 10) and gripper == 0.5
        assert bridge.sender.received >= 5 and bridge.sender.rejected == 0
    finally:
        server.close()


def test_force_is_capped_by_the_bridge(fake_dhd):
    server = ReplyingServer()
    try:
        bridge = HapticBridge(Omega7(), PacketSender("127.0.0.1", server.port), max_force_n=2.0,
                              max_gripper_force_n=0.25, passivity="off")
        bridge.device.open()
        run_steps(bridge, 6)
        force, gripper = applied_forces(fake_dhd)[-1]
        assert (force[0] ** 2 + force[2] ** 2) ** 0.5 == pytest.approx(2.0) and force[0] > 0 > force[2]
        assert gripper == 0.25
    finally:
        server.close()


def test_no_reply_for_a_few_packets_zeroes_the_force(fake_dhd):
    server = ReplyingServer()
    try:
        bridge = HapticBridge(Omega7(), PacketSender("127.0.0.1", server.port), reply_timeout_packets=3,
                              passivity="off")
        bridge.device.open()
        run_steps(bridge, 5)
        assert applied_forces(fake_dhd)[-1][0] != (0.0, 0.0, 0.0)
        server.replying = False
        run_steps(bridge, 6)
        forces = [f for f, _ in applied_forces(fake_dhd)[-6:]]
        last_arrival = bridge.last_reply_cycle
        # still the last force while a reply arrived within the last 3 cycles (the bridge's own
        # clock, whatever the round trip), then zero
        for step_seq, force in zip(range(5, 11), forces):
            if step_seq - last_arrival > 3:
                assert force == (0.0, 0.0, 0.0), (step_seq, force)
            else:
                assert force != (0.0, 0.0, 0.0), (step_seq, force)
        assert forces[-1] == (0.0, 0.0, 0.0) and forces[0] != (0.0, 0.0, 0.0)
    finally:
        server.close()


def test_bad_replies_are_counted_and_never_applied(fake_dhd):
    import struct

    server = ReplyingServer()
    try:
        bridge = HapticBridge(Omega7(), PacketSender("127.0.0.1", server.port), passivity="off")
        bridge.device.open()
        run_steps(bridge, 2)
        # a NaN force and a wrong magic, both claiming to answer a later packet
        server.extra = [struct.pack("<4sIddddI", b"GLF1", 3, float("nan"), 0.0, 0.0, 0.0, 1),
                        struct.pack("<4sIddddI", b"XXXX", 3, 11.0, 0.0, 0.0, 0.0, 1)]
        run_steps(bridge, 4)
        assert bridge.sender.rejected == 2
        assert all(f[0] < 11.0 and f[0] == f[0] for f, _ in applied_forces(fake_dhd))
    finally:
        server.close()


def test_no_force_feedback_applies_zero_and_release_zeroes(fake_dhd):
    server = ReplyingServer()
    try:
        bridge = HapticBridge(Omega7(), PacketSender("127.0.0.1", server.port), force_feedback=False)
        bridge.run(threading.Event(), max_packets=5)
        assert all(f == (0.0, 0.0, 0.0) for f, _ in applied_forces(fake_dhd))
        fake_dhd.calls.clear()
        bridge = HapticBridge(Omega7(), PacketSender("127.0.0.1", server.port))
        bridge.device.open()
        run_steps(bridge, 4)
        assert applied_forces(fake_dhd)[-1][0] != (0.0, 0.0, 0.0)
        bridge.release()
        assert applied_forces(fake_dhd)[-1] == ((0.0, 0.0, 0.0), 0.0)
    finally:
        server.close()


# --- handedness, passivity, local walls, recording ----------------------------------------------------------

@pytest.mark.parametrize("left_handed", [False, True])
def test_the_gripper_force_is_negated_on_a_left_handed_device(fake_dhd, left_handed):
    fake_dhd.isLeftHanded = lambda ID=-1: left_handed
    server = ReplyingServer()  # gripper force 0.5 N, positive: resists closing
    try:
        bridge = HapticBridge(Omega7(), PacketSender("127.0.0.1", server.port), passivity="off")
        bridge.device.open()
        assert bridge.left_handed is left_handed and bridge.status()["left_handed"] is left_handed
        run_steps(bridge, 4)
        grippers = [g for _, g in applied_forces(fake_dhd)[1:]]
        assert grippers and all(g == (-0.5 if left_handed else 0.5) for g in grippers)
        assert bridge.applied[1] == 0.5   # what the hand feels is the same: resisting the squeeze
    finally:
        server.close()


def test_bindings_without_is_left_handed_are_taken_as_right_handed(fake_dhd, caplog):
    device = Omega7()
    device.open()
    assert device.left_handed is False and "no isLeftHanded" in caplog.text


def test_the_controller_takes_back_what_an_active_reply_puts_in(fake_dhd):
    """The fake handle moves +x at 1 mm a cycle and the replies push +x ever harder: an
    active channel. The controller brakes it; the observer alone reports it."""
    server = ReplyingServer()
    try:
        observed = HapticBridge(Omega7(), PacketSender("127.0.0.1", server.port), passivity="observer")
        observed.device.open()
        run_steps(observed, 8)
        plain = [f[0] for f, _ in applied_forces(fake_dhd)[1:]]
        assert observed.passivity.energy_j[0] > 0.0 and observed.status()["passivity"]["dissipated_j"][0] == 0.0
        fake_dhd.calls.clear()
        fake_dhd.reads = 0
        controlled = HapticBridge(Omega7(), PacketSender("127.0.0.1", server.port), passivity="controller")
        controlled.device.open()
        run_steps(controlled, 8)
        braked = [f[0] for f, _ in applied_forces(fake_dhd)[2:]]
        assert all(b < p for b, p in zip(braked, plain[1:]))
        status = controlled.status()["passivity"]
        assert status["mode"] == "controller" and status["dissipated_j"][0] > 0.0
        assert status["energy_j"][0] <= 1e-9
    finally:
        server.close()


def test_health_serves_the_bridge_status(fake_dhd):
    import json
    import urllib.request

    from grasplook.integrations.bridge_record import HealthServer

    server = ReplyingServer()
    bridge = HapticBridge(Omega7(), PacketSender("127.0.0.1", server.port))
    health = HealthServer(bridge.status)
    try:
        bridge.device.open()
        run_steps(bridge, 3)
        with urllib.request.urlopen(f"http://127.0.0.1:{health.port}/health", timeout=5) as response:
            body = json.loads(response.read())
        assert body["cycles"] == 3 and body["passivity"]["mode"] == "controller"
        assert len(body["passivity"]["energy_j"]) == 4 and body["link"]["replies"] >= 2
        with pytest.raises(urllib.error.HTTPError):
            urllib.request.urlopen(f"http://127.0.0.1:{health.port}/other", timeout=5)
    finally:
        health.close()
        server.close()


def test_cli_simulate_records_one_row_per_cycle(tmp_path, capsys):
    from grasplook.integrations.bridge_record import HEADER

    server = ReplyingServer()
    csv_path = tmp_path / "sim.csv"
    try:
        status = main(["haptic-bridge", "--simulate", "--motion", "floor", "--seconds", "0.3", "--rate", "500",
                       "--csv", str(csv_path), "--passivity", "observer", "--udp", f"127.0.0.1:{server.port}"])
    finally:
        server.close()
    assert status == 0
    lines = csv_path.read_text().splitlines()
    assert lines[0].split(",")[:10] == ["t_s", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s",
                                        "fx_n", "fy_n", "fz_n"]
    assert lines[0] == ",".join(HEADER)
    rows = [[float(v) for v in line.split(",")] for line in lines[1:]]
    assert 100 <= len(rows) <= 160                  # 0.3 s at 500 Hz, give or take a loaded machine
    assert rows[-1][3] < rows[0][3] - 0.002         # the hand pressed at 0.2 s and went down at 5 cm/s
    assert max(row[7] for row in rows) > 1.0        # the replies' force (seq N) reached the handle
    assert server.seen and "simulated omega.7" in capsys.readouterr().out


def test_cli_simulate_refuses_a_bad_motion_and_passivity(capsys):
    with pytest.raises(SystemExit):
        main(["haptic-bridge", "--simulate", "--motion", "dance"])
    with pytest.raises(SystemExit):
        main(["haptic-bridge", "--simulate", "--passivity", "wave"])
    assert main(["haptic-bridge", "--motion", "floor"]) == 2
    assert "--simulate" in capsys.readouterr().err
