"""The loopback UDP relay measured over real sockets: a haptic-like stream (52-byte datagrams at
500 Hz, a 44-byte reply to each) through each profile, its round trip, spread and loss against
the profile's figures, and the relay's own counters against what the ends saw."""

import math
import socket
import statistics
import struct
import threading
import time

import pytest

from tests.net.impairment import PROFILES, Profile, from_rtt
from tests.net.udp_relay import UdpRelay
from tests.unstalled import Unstalled

REQUEST = struct.Struct("!Id44x")  # sequence, send time: 52 bytes like a GLH1 packet
REPLY = struct.Struct("!Id32x")  # 44 bytes like a GLF1 reply


class EchoServer:
    """Answers every request with a reply carrying its sequence and send time; records arrival order."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.address = self.sock.getsockname()
        self.sequences = []
        self.sources = set()
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="echo-server")

    def _run(self):
        while not self._stop:
            try:
                data, source = self.sock.recvfrom(2048)
            except TimeoutError:
                continue
            seq, sent = REQUEST.unpack_from(data)  # the rate test pads its requests
            self.sequences.append(seq)
            self.sources.add(source)
            self.sock.sendto(REPLY.pack(seq, sent), source)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop = True
        self._thread.join(5)
        self.sock.close()


def stream(address, count=1000, rate_hz=500.0, drain_s=1.0):
    """Send *count* requests at *rate_hz* to *address*; {sequence: round trip s} of the replies."""
    rtts = {}
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.setblocking(False)
        start = time.monotonic()

        def receive():
            while True:
                try:
                    data = sock.recv(2048)
                except BlockingIOError:
                    return
                seq, sent = REPLY.unpack(data)
                rtts[seq] = time.monotonic() - sent

        for i in range(count):
            due = start + i / rate_hz
            while (now := time.monotonic()) < due:
                receive()
                time.sleep(min(0.001, due - now))
            sock.sendto(REQUEST.pack(i, time.monotonic()), address)
        deadline = time.monotonic() + drain_s
        while time.monotonic() < deadline and len(rtts) < count:
            receive()
            time.sleep(0.001)
        receive()
    return rtts


def binomial_bounds(p, n, sigmas=4.5):
    sd = math.sqrt(n * p * (1 - p))
    return max(0.0, n * p - sigmas * sd), n * p + sigmas * sd


@pytest.mark.parametrize("name", ["continental", "poor"])
def test_round_trip_through_the_relay_measures_as_the_profile(name):
    p = PROFILES[name]
    count = 1500
    with EchoServer() as server, UdpRelay(server.address, p, seed=4) as relay, Unstalled() as unstalled:
        rtts = stream(relay.address, count=count)
        up, down = relay.upstream.snapshot(), relay.downstream.snapshot()
    unstalled.or_skip()  # a frozen sender or relay (make test-stalls) holds packets past any profile
    rtt = list(rtts.values())
    assert statistics.fmean(rtt) == pytest.approx(p.rtt_s, abs=0.1 * p.rtt_s), "mean round trip"
    assert statistics.pstdev(rtt) == pytest.approx(p.rtt_jitter_s, rel=0.35), "round-trip spread"
    lost = count - len(rtts)
    expected = 1 - (1 - p.mean_loss) ** 2
    low, high = binomial_bounds(expected, count, sigmas=4.5 if p.loss else 10)  # bursts widen it
    assert low <= lost <= high, f"{lost} of {count} lost, expected {expected:.2%}"
    # the relay's counters add up with what the ends saw
    assert up.received == count and up.overflow == 0 and up.send_errors == 0
    assert up.received == up.dropped + up.delivered == len(server.sequences) + up.dropped
    assert down.received == up.delivered and down.delivered == len(rtts)
    assert up.late_max_s < 0.02 and down.late_max_s < 0.02  # sent when scheduled, give or take a busy CPU
    assert statistics.fmean(up.delays_s) + statistics.fmean(down.delays_s) == pytest.approx(p.rtt_s, rel=0.1)
    # order-preserving jitter: the server saw the sequence in order
    assert server.sequences == sorted(server.sequences)


def test_lan_through_the_relay_adds_little():
    with EchoServer() as server, UdpRelay(server.address, PROFILES["lan"]) as relay:
        rtts = stream(relay.address, count=500, rate_hz=1000.0)
    rtt = sorted(rtts.values())
    assert len(rtt) == 500
    assert rtt[len(rtt) // 2] < 0.0005 + 0.002, f"median round trip {rtt[len(rtt) // 2] * 1e3:.2f} ms"


def test_reordering_jitter_reorders_over_the_relay():
    p = from_rtt("wifi", 0.080, jitter=0.375, reorder=True)
    with EchoServer() as server, UdpRelay(server.address, p, seed=1) as relay:
        stream(relay.address, count=500, rate_hz=1000.0, drain_s=0.5)
        assert relay.upstream.snapshot().delivered == 500
    seqs = server.sequences
    assert len(seqs) == 500
    swaps = sum(1 for a, b in zip(seqs, seqs[1:]) if b < a)
    assert swaps > 100, f"only {swaps} of 500 arrived before an earlier one"


def test_each_client_gets_its_own_replies_and_its_own_source():
    with EchoServer() as server, UdpRelay(server.address, PROFILES["metro"].without_rate()) as relay, \
            Unstalled() as unstalled:
        results = []
        threads = [threading.Thread(target=lambda: results.append(stream(relay.address, count=100, rate_hz=200.0)))
                   for _ in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(10)
        assert relay.clients == 3
    assert len(server.sources) == 3
    unstalled.or_skip()  # the round trips and the replies in time are figures a frozen host breaks
    assert all(90 <= len(r) <= 100 for r in results)  # each got (nearly) all of its own replies
    assert all(0.009 < statistics.fmean(r.values()) < 0.015 for r in results)


def test_too_many_clients_are_counted_not_served():
    with EchoServer() as server, UdpRelay(server.address, PROFILES["lan"], max_clients=1) as relay:
        first = stream(relay.address, count=20, rate_hz=1000.0, drain_s=0.3)
        second = stream(relay.address, count=20, rate_hz=1000.0, drain_s=0.3)
        up = relay.upstream.snapshot()
    assert len(first) == 20 and not second
    assert up.overflow == 20


def _settled(stats):
    return stats.delivered, stats.dropped


def test_rate_limits_a_burst_over_the_relay():
    p = Profile("narrow", delay_s=0.001, rate_bit_s=1e6)
    with EchoServer() as server, UdpRelay(server.address, p, downstream=PROFILES["lan"]) as relay:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            for i in range(50):  # 50 x 1052 bytes at once: 0.42 s on a 1 Mbit/s link (queue 0.1 s)
                sock.sendto(REQUEST.pack(i, 0.0) + bytes(1000), relay.address)
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and sum(_settled(relay.upstream.snapshot())) < 50:
            time.sleep(0.01)
        up = relay.upstream.snapshot()
    # what fits the 0.1 s queue behind the link is 0.1 s * 1 Mbit/s / 8416 bit + the one on the wire
    assert 11 <= up.delivered <= 14 and up.dropped == 50 - up.delivered


def test_stop_is_prompt_with_datagrams_in_flight():
    p = Profile("slow", delay_s=5.0)
    with EchoServer() as server:
        relay = UdpRelay(server.address, p).start()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            for i in range(10):
                sock.sendto(REQUEST.pack(i, 0.0), relay.address)
        time.sleep(0.05)
        began = time.monotonic()
        relay.stop()
        assert time.monotonic() - began < 0.5
        assert not server.sequences  # nothing delivered early; in flight at stop is discarded
        assert all(t.name != f"udp-relay-{relay.address[1]}" for t in threading.enumerate())
