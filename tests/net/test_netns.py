"""The namespaced test network measured: each profile's round trip, spread and loss between the
operator's and the cell's namespaces, and tbf's rate, against the profile's figures
(tests/net/netns.py). Root only; skipped with the reason elsewhere."""

import os
import socket
import statistics
import struct
import sys
import threading
import time

import pytest

from tests.net import netns
from tests.net.impairment import PROFILES
from tests.unstalled import Unstalled

pytestmark = pytest.mark.skipif(netns.available() is not None, reason=str(netns.available()))
# `make test` measures lan and continental; `make test-wan` every profile (as tests/remote)
MEASURED = {"lan", *os.environ.get("WAN_PROFILES", "continental").split()}


def measured(name):
    if name not in MEASURED:
        pytest.skip(f"{name}: `make test-wan` measures every profile (WAN_PROFILES)")

PACKET = struct.Struct("!Id40x")  # sequence, send time: 52 bytes like a GLH1 packet
PATH_S = 0.003  # what the path itself may add to a round trip (see the profile test)


@pytest.fixture(autouse=True)
def fine_gil_switching():
    """The echo thread and the sender share this process: at the default 5 ms GIL switch
    interval the echo would wait up to 5 ms for its turn (the daemon runs at 0.5 ms too)."""
    previous = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)
    yield
    sys.setswitchinterval(previous)


class Echo:
    """A UDP echo in the cell's namespace; `received` counts bytes that arrived, by arrival time."""

    def __init__(self, net, port=9000):
        with net.inside(net.cell):
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.bind((netns.CELL_IP, port))
        self.sock.settimeout(0.05)
        self.address = (netns.CELL_IP, port)
        self.arrivals = []  # (monotonic s, bytes)
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="netns-echo", daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop:
            try:
                data, source = self.sock.recvfrom(65536)
            except TimeoutError:
                continue
            self.arrivals.append((time.monotonic(), len(data)))
            if len(data) == PACKET.size:
                self.sock.sendto(data, source)

    def close(self):
        self._stop = True
        self._thread.join(2)
        self.sock.close()


def operator_socket(net):
    with net.inside(net.operator):
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    return sock


def stream(sock, address, count, rate_hz=500.0, drain_s=1.0):
    """{sequence: round trip s} of *count* echoed packets sent at *rate_hz*."""
    rtts = {}

    def receive():
        while True:
            try:
                data = sock.recv(2048)
            except BlockingIOError:
                return
            seq, sent = PACKET.unpack(data)
            rtts[seq] = time.monotonic() - sent

    start = time.monotonic()
    for i in range(count):
        while (now := time.monotonic()) < start + i / rate_hz:
            receive()
            time.sleep(min(0.0005, start + i / rate_hz - now))
        sock.sendto(PACKET.pack(i, time.monotonic()), address)
    deadline = time.monotonic() + drain_s
    while time.monotonic() < deadline and len(rtts) < count:
        receive()
        time.sleep(0.001)
    return rtts


@pytest.mark.parametrize("name", ["lan", "metro", "continental", "poor"])
def test_each_profile_measures_as_it_claims_between_the_namespaces(name):
    measured(name)
    p = PROFILES[name]
    count = 1500
    with netns.TwoPlaces(p, tag=f"m{name[:3]}", seed=2) as net, Unstalled() as unstalled:
        echo = Echo(net)
        sock = operator_socket(net)
        try:
            stream(sock, echo.address, 20, drain_s=0.5)  # ARP and routes settled first
            unstalled.since_now()
            rtts = stream(sock, echo.address, count)
        finally:
            sock.close()
            echo.close()
        counts = net.counts()
    unstalled.or_skip()
    rtt = list(rtts.values())
    mean = statistics.fmean(rtt)
    # Order-preserving jitter drifts between targets one jitter period apart, so a run of
    # `seconds` holds only seconds / period independent delays a direction: the mean's standard
    # error is the round trip's spread * sqrt(3/2) * sqrt(period / seconds).
    seconds = count / 500.0
    standard_error = p.rtt_jitter_s * 1.5 ** 0.5 * (p.jitter_period_s / seconds) ** 0.5
    # The path itself adds four wake-ups a round trip (the stage's process twice, the echo, the
    # sender): ~0.1 ms each on an idle machine, up to a few ms on a shared VM whose host steals
    # CPU time. PATH_S allows for that; the median is held to it, the mean to it and the profile.
    median = sorted(rtt)[len(rtt) // 2]
    assert median <= p.rtt_s + 4 * standard_error + PATH_S, f"median round trip {median * 1e3:.2f} ms"
    tolerance = max(0.05 * p.rtt_s, 4 * standard_error) + PATH_S / 2
    assert mean == pytest.approx(p.rtt_s + PATH_S / 2, abs=tolerance), f"mean round trip {mean * 1e3:.2f} ms"
    if p.rtt_jitter_s:
        assert statistics.pstdev(rtt) == pytest.approx(p.rtt_jitter_s, rel=0.4), "round-trip spread"
    lost = count - len(rtt)
    expected = count * (1 - (1 - p.mean_loss) ** 2)
    slack = 5 * (expected ** 0.5) * (3 if p.ge_p_good_to_bad else 1) + 3  # bursts widen it
    assert expected - slack <= lost <= expected + slack, f"{lost} of {count} lost, expected {expected:.0f}"
    assert counts["up"].dropped + counts["down"].dropped == pytest.approx(lost, abs=2)


@pytest.mark.parametrize("name", ["continental", "poor"])
def test_tbf_holds_the_profile_rate(name):
    measured(name)
    p = PROFILES[name].without_rate().__class__(**{**PROFILES[name].__dict__, "loss": 0.0, "ge_p_good_to_bad": 0.0})
    rate = p.rate_bit_s
    size = 1200
    with netns.TwoPlaces(p, tag=f"r{name[:3]}") as net, Unstalled() as unstalled:
        echo = Echo(net)
        sock = operator_socket(net)
        try:
            stream(sock, echo.address, 10, drain_s=0.3)
            echo.arrivals.clear()
            unstalled.since_now()
            seconds, offered = 1.5, 1.5 * rate  # half as much again as the link carries
            interval = size * 8 / offered
            start = time.monotonic()
            n = int(seconds / interval)
            for i in range(n):
                while time.monotonic() < start + i * interval:
                    time.sleep(0.0002)
                sock.sendto(bytes(size), echo.address)
            time.sleep(p.delay_s + 0.2)
        finally:
            sock.close()
            echo.close()
    unstalled.or_skip()
    arrivals = [(t, b) for t, b in echo.arrivals if b == size]
    assert len(arrivals) > 50
    # the carried rate over the steady part (after the bucket's first burst)
    steady = [(t, b) for t, b in arrivals if t > arrivals[0][0] + 0.2]
    carried = sum(b + 28 for _, b in steady) * 8 / (steady[-1][0] - steady[0][0])  # + IP and UDP headers
    assert carried == pytest.approx(rate, rel=0.1), f"carried {carried / 1e6:.2f} Mbit/s of {rate / 1e6:.0f}"
    assert len(arrivals) < n * 0.85, "the offered excess must be dropped, not carried"


def test_cut_drops_everything_and_the_link_comes_back():
    with netns.TwoPlaces(PROFILES["lan"], tag="cut") as net:
        echo = Echo(net)
        sock = operator_socket(net)
        try:
            assert len(stream(sock, echo.address, 50, rate_hz=200.0, drain_s=0.3)) >= 48
            net.cut(True)
            assert not stream(sock, echo.address, 50, rate_hz=200.0, drain_s=0.3)
            net.cut(False)
            assert len(stream(sock, echo.address, 50, rate_hz=200.0, drain_s=0.3)) == 50
        finally:
            sock.close()
            echo.close()
        assert net.counts()["up"].cut == 50
