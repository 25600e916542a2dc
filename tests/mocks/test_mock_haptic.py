"""The mock haptic device: the wall motion, and the force replies it records to CSV.

A loopback server stands in for GraspLook: it decodes each packet with the haptic codec
and answers with a force reply built from the packet's own position, so the CSV rows can
be checked against what was sent.
"""

from __future__ import annotations

import asyncio
import math

import pytest

from grasplook.cli import main
from grasplook.haptic.force_reply import FLAG_CLAMPED, FLAG_ENGAGED, ForceReply
from grasplook.haptic.force_reply import encode as encode_reply
from grasplook.haptic.force_reply import encode_tcp as encode_reply_tcp
from grasplook.haptic.packet import BUTTON_ENGAGE, TcpDeframer, decode
from grasplook.mocks.haptic.force_log import COLUMNS, ForceLog, read_force_log
from grasplook.mocks.haptic.motions import Motion, get_motion, wall
from grasplook.mocks.haptic.player import MAX_BEHIND_PERIODS, play


def reply_for(packet):
    fz = max(0.0, -300.0 * (packet.position_m[2] + 0.04))          # a floor 4 cm below the start
    return ForceReply(packet.seq, (0.0, 0.0, fz), 0.0, (FLAG_ENGAGED if packet.engaged else 0)
                      | (FLAG_CLAMPED if fz else 0))


class _Udp(asyncio.DatagramProtocol):
    def connection_made(self, transport):
        self.transport = transport

    def datagram_received(self, data, addr):
        self.transport.sendto(encode_reply(reply_for(decode(data))), addr)
        self.transport.sendto(b"not a reply", addr)       # counted and dropped by the player


async def udp_server():
    transport, _ = await asyncio.get_running_loop().create_datagram_endpoint(_Udp, local_addr=("127.0.0.1", 0))
    return transport, transport.get_extra_info("sockname")[1]


def test_wall_motion_pushes_down_and_releases_while_in():
    motion = get_motion("wall")
    assert motion.at(0.0)[2] == 0 and motion.at(0.6)[2] == BUTTON_ENGAGE
    assert motion.at(4.5)[0] == pytest.approx((0.0, 0.0, -0.07))
    assert motion.at(6.5)[0] == pytest.approx((0.0, 0.0, -0.035))
    deep, _, buttons = motion.at(9.2)
    assert deep == pytest.approx((0.0, 0.0, -0.07)) and buttons == 0
    sideways = wall(0.05, direction=(-1.0, 0.0, 0.0))
    assert sideways.at(4.5)[0] == pytest.approx((-0.05, 0.0, 0.0))


def _skipped_slots(rows, rate_hz):
    """The slots a player skipped where it was paused (a host stall), from its packets' times."""
    period = 1.0 / rate_hz
    return sum(max(0.0, (b["t_s"] - a["t_s"]) / period - 1) for a, b in zip(rows, rows[1:])
               if b["t_s"] - a["t_s"] > MAX_BEHIND_PERIODS * period)


async def test_udp_replies_are_recorded_with_the_answered_packets_position(tmp_path):
    transport, port = await udp_server()
    log = ForceLog(tmp_path / "forces.csv")
    try:
        sent = await asyncio.wait_for(play(wall(), "127.0.0.1", port, rate_hz=200.0, on_reply=log), 30)
    finally:
        log.close()
        transport.close()
    rows = read_force_log(tmp_path / "forces.csv")
    assert list(rows[0]) == list(COLUMNS)
    assert sent > 1900 - _skipped_slots(rows, 200.0) and len(rows) >= 0.95 * sent  # 10 s at 200 Hz
    for row in rows:
        assert row["fz_n"] == pytest.approx(max(0.0, -300.0 * (row["z_m"] + 0.04)), abs=1e-3)  # 6 decimals in the CSV
    assert max(r["fz_n"] for r in rows) == pytest.approx(300.0 * 0.03, rel=0.01)
    assert all(a["t_s"] <= b["t_s"] for a, b in zip(rows, rows[1:]))
    assert rows[-1]["engaged"] == 0 and rows[len(rows) // 2]["engaged"] == 1


async def test_tcp_replies_are_recorded(tmp_path):
    async def serve(reader, writer):
        deframer = TcpDeframer()
        while data := await reader.read(4096):
            for payload in deframer.feed(data):
                writer.write(encode_reply_tcp(reply_for(decode(payload))))

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    got = []
    try:
        motion = wall()
        short = type(motion)("wall-short", 4.5, motion.at)
        sent = await asyncio.wait_for(play(short, "127.0.0.1", port, transport="tcp", rate_hz=200.0,
                                           on_reply=lambda r, p, t: got.append((r, p))), 30)
    finally:
        server.close()
        await server.wait_closed()
    assert len(got) >= sent - 2
    assert all(p is not None and r.seq == p.seq for r, p in got)
    assert got[-1][0].force_n[2] == pytest.approx(9.0, rel=0.01)


def test_cli_records_forces_csv(tmp_path, capsys):
    async def run_cli():
        transport, port = await udp_server()
        try:
            return port, await asyncio.get_running_loop().run_in_executor(None, lambda: main([
                "mock", "haptic", "--port", str(port), "--motion", "hold", "--rate", "100",
                "--forces-csv", str(tmp_path / "f.csv")]))
        finally:
            transport.close()

    port, status = asyncio.run(asyncio.wait_for(run_cli(), 30))
    assert status == 0
    rows = read_force_log(tmp_path / "f.csv")
    assert len(rows) >= 450 - _skipped_slots(rows, 100.0)
    assert all(r["fz_n"] == 0.0 and not math.isnan(r["x_m"]) for r in rows)
    assert "force replies recorded to" in capsys.readouterr().out


def test_cli_unwritable_csv_is_a_usage_error(tmp_path, capsys):
    assert main(["mock", "haptic", "--forces-csv", str(tmp_path / "missing" / "f.csv")]) == 2
    assert "--forces-csv" in capsys.readouterr().err


class _Disengaging(asyncio.DatagramProtocol):
    """A server that engages on a press after a release and disengages once, `drop_after` packets
    into the press (as after a stale input or a host stall): replies carry its engaged flag."""

    def __init__(self, drop_after=60):
        self.packets = []
        self.engaged = False
        self.armed = False
        self.dropped = False
        self.pressed_count = 0
        self.drop_after = drop_after

    def connection_made(self, transport):
        self.transport = transport

    def datagram_received(self, data, addr):
        packet = decode(data)
        self.packets.append(packet)
        pressed = packet.engaged
        if not pressed:
            self.armed, self.engaged = True, False
        elif self.armed and not self.engaged:
            self.engaged, self.armed = True, False
        if self.engaged:
            self.pressed_count += 1
            if self.pressed_count == self.drop_after and not self.dropped:
                self.engaged, self.dropped = False, True
        self.transport.sendto(encode_reply(ForceReply(packet.seq, (0.0, 0.0, 0.0), 0.0,
                                                      FLAG_ENGAGED if self.engaged else 0)), addr)


async def _play_against_a_disengaging_server(re_engage):
    server = _Disengaging()
    transport, _ = await asyncio.get_running_loop().create_datagram_endpoint(lambda: server,
                                                                             local_addr=("127.0.0.1", 0))
    try:
        held = get_motion("hold")
        motion = Motion("hold", 3.0, held.at)   # time to re-engage even between emulated host stalls
        await asyncio.wait_for(play(motion, "127.0.0.1", transport.get_extra_info("sockname")[1], rate_hz=200.0,
                                    re_engage=re_engage), 30)
    finally:
        transport.close()
    return server


def _presses(packets):
    return sum(1 for a, b in zip(packets, packets[1:]) if b.engaged and not a.engaged)


async def test_re_engage_releases_and_presses_again_after_the_server_disengaged():
    server = await _play_against_a_disengaging_server(re_engage=True)
    assert server.dropped and server.engaged, "the player did not get the server engaged again"
    assert _presses(server.packets) == 2  # the motion's own press, and one after the disengage
    first_press = next(i for i, p in enumerate(server.packets) if p.engaged)
    later = server.packets[first_press:]
    released = [i for i, p in enumerate(later) if not p.engaged]
    assert released == list(range(released[0], released[-1] + 1))     # one release
    held_off_s = later[released[-1] + 1].t_s - later[released[0]].t_s
    window = later[max(0, released[0] - 1):released[-1] + 2]
    paused = any(b.t_s - a.t_s > 0.04 for a, b in zip(window, window[1:]))
    # ~50 ms; where a host stall froze the player meanwhile (`make test-stalls`: at most 300 ms)
    # the pause may have taken the place of part of it. Never a burst of stale packets (at most
    # MAX_BEHIND_PERIODS at once).
    assert (paused or held_off_s >= 0.045) and held_off_s < 0.5
    assert len(released) <= 0.05 * 200 + MAX_BEHIND_PERIODS + 1


def _frozen(at_s, pause_s):
    """The hold motion, in a process that freezes for *pause_s* once, at *at_s*."""
    import time

    held = get_motion("hold")
    pending = [True]

    def at(t):
        if pending and t >= at_s:
            pending.clear()
            time.sleep(pause_s)   # nothing runs: as a host stall looks from inside
        return held.at(t)

    return Motion("frozen", 0.8, at)


async def test_after_a_pause_the_player_skips_the_missed_slots_instead_of_bursting():
    server = _Disengaging(drop_after=10**6)
    transport, _ = await asyncio.get_running_loop().create_datagram_endpoint(lambda: server,
                                                                             local_addr=("127.0.0.1", 0))
    try:
        sent = await asyncio.wait_for(play(_frozen(0.3, 0.2), "127.0.0.1", transport.get_extra_info("sockname")[1],
                                           rate_hz=200.0), 10)
    finally:
        transport.close()
    stamps = [p.t_s for p in server.packets]
    assert len(stamps) == sent
    gap = max(range(1, len(stamps)), key=lambda i: stamps[i] - stamps[i - 1])
    assert stamps[gap] - stamps[gap - 1] >= 0.19                       # the pause
    burst = sum(1 for t in stamps[gap:] if t - stamps[gap] < 0.002)
    assert burst <= MAX_BEHIND_PERIODS + 1
    assert sent < 0.8 * 200 - 0.2 * 200 * 0.5                         # the missed slots were skipped


async def test_without_re_engage_the_player_keeps_pressing_and_stays_disengaged():
    server = await _play_against_a_disengaging_server(re_engage=False)
    assert server.dropped and not server.engaged and _presses(server.packets) == 1
