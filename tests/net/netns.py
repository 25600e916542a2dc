"""A network between two places, for tests: the cell and the operator in namespaces of their own,
a router between them whose impairment stage delays, jitters and loses packets, and tbf for the rate.

    cell ns                 middle ns (router)                      operator ns
    c0 10.77.1.2 ── veth ── c1 10.77.1.1 ─┐   ┌─ o1 10.77.2.1 ── veth ── o0 10.77.2.2
                                           └ stage ┘
                tbf on c1 (operator → cell), on o1 (cell → operator)

This kernel has no netem, so the router sends every forwarded packet through a TUN device per
direction (policy routing by the interface it came in on) to the impairment stage (stage.py, a
process of its own in the middle namespace), which holds each packet for as long as the
direction's `Impairment` (impairment.py) says, or drops it, and writes it back into the TUN
device, from where the router forwards it on. A TUN device
takes whole IP packets with their checksums complete (the kernel finishes offloaded checksums
and segments before a device without offloads), so nothing in the stage parses a packet.

The addresses exist only inside the namespaces this creates and `close()` removes (the veths go
with them). Root only: `available()` says why not.

    with TwoPlaces(profile("continental"), tag="t1") as net:
        with net.inside(net.cell): ...         # sockets made here live in the cell's namespace
        net.run(net.cell, "ip", "addr")        # a command inside a namespace
        net.cut(True)                          # the link drops everything until cut(False)
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

from tests.net.impairment import Profile
from tests.net.stage import StageCounts

CELL_IP, CELL_GW = "10.77.1.2", "10.77.1.1"
OPERATOR_IP, OPERATOR_GW = "10.77.2.2", "10.77.2.1"
CLONE_NEWNET = 0x40000000
TBF_LATENCY_MS = 100  # the rate's queue: a packet that would wait longer is dropped
REPO = Path(__file__).resolve().parents[2]

_libc = ctypes.CDLL(None, use_errno=True)


def available() -> str | None:
    """None when namespaces can be made here, else why not (for pytest.skip)."""
    if os.geteuid() != 0:
        return "network namespaces need root"
    if shutil.which("ip") is None or shutil.which("tc") is None:
        return "needs iproute2 (ip, tc)"
    if not os.path.exists("/dev/net/tun"):
        return "needs /dev/net/tun"
    probe = f"glprobe{os.getpid()}"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"cannot make a network namespace: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


@contextlib.contextmanager
def inside(namespace: str) -> Iterator[None]:
    """Run the block with this *thread* in *namespace*: sockets made in it stay there."""
    own = os.open("/proc/thread-self/ns/net", os.O_RDONLY)
    target = os.open(f"/var/run/netns/{namespace}", os.O_RDONLY)
    try:
        if _libc.setns(target, CLONE_NEWNET) != 0:
            raise OSError(ctypes.get_errno(), f"setns into {namespace}")
        try:
            yield
        finally:
            if _libc.setns(own, CLONE_NEWNET) != 0:
                raise OSError(ctypes.get_errno(), "setns back to this thread's namespace")
    finally:
        os.close(own)
        os.close(target)


class TwoPlaces:
    """The cell and the operator, each direction impaired by its own profile (one way).

    *upstream* impairs operator → cell, *downstream* (default: the same) cell → operator; their
    `rate_bit_s` goes to tbf, the rest to the stage."""

    def __init__(self, upstream: Profile, downstream: Profile | None = None, *, tag: str = "", seed: int = 0) -> None:
        tag = tag or str(os.getpid() % 100000)
        self.cell, self.middle, self.operator = f"glc{tag}", f"glm{tag}", f"glo{tag}"
        self.upstream, self.downstream = upstream, downstream or upstream
        self.seed = seed
        self.stage: subprocess.Popen | None = None
        self.inside = inside

    def run(self, namespace: str | None, *command: str) -> str:
        full = ["ip", "netns", "exec", namespace, *command] if namespace else list(command)
        result = subprocess.run(full, capture_output=True, text=True, timeout=10)
        if result.returncode != 0:
            raise RuntimeError(f"{' '.join(full)}: {result.stderr.strip()}")
        return result.stdout

    def _tbf(self, namespace: str, device: str, profile: Profile) -> None:
        if profile.rate_bit_s is None:
            return
        burst = max(4096, int(profile.rate_bit_s / 8 * 0.002))
        self.run(namespace, "tc", "qdisc", "add", "dev", device, "root", "tbf", "rate", f"{int(profile.rate_bit_s)}bit",
                 "burst", str(burst), "latency", f"{TBF_LATENCY_MS}ms")

    def open(self) -> TwoPlaces:
        c, m, o = self.cell, self.middle, self.operator
        for ns in (c, m, o):
            self.run(None, "ip", "netns", "add", ns)
            self.run(ns, "ip", "link", "set", "lo", "up")
            self.run(ns, "sysctl", "-qw", "net.ipv6.conf.all.disable_ipv6=1")
        self.run(None, "ip", "link", "add", "c0", "netns", c, "type", "veth", "peer", "name", "c1", "netns", m)
        self.run(None, "ip", "link", "add", "o0", "netns", o, "type", "veth", "peer", "name", "o1", "netns", m)
        for ns, dev, address, gateway in ((c, "c0", CELL_IP, CELL_GW), (o, "o0", OPERATOR_IP, OPERATOR_GW)):
            self.run(ns, "ip", "addr", "add", f"{address}/24", "dev", dev)
            self.run(ns, "ip", "link", "set", dev, "up")
            self.run(ns, "ip", "route", "add", "default", "via", gateway)
        self.run(m, "ip", "addr", "add", f"{CELL_GW}/24", "dev", "c1")
        self.run(m, "ip", "addr", "add", f"{OPERATOR_GW}/24", "dev", "o1")
        self.run(m, "sysctl", "-qw", "net.ipv4.ip_forward=1", "net.ipv4.conf.all.rp_filter=0",
                 "net.ipv4.conf.default.rp_filter=0")
        for direction, incoming, table in (("down", "c1", "101"), ("up", "o1", "102")):
            tun = f"t{direction}"
            self.run(m, "ip", "tuntap", "add", "dev", tun, "mode", "tun")
            self.run(m, "ip", "link", "set", tun, "up")
            self.run(m, "sysctl", "-qw", f"net.ipv4.conf.{tun}.rp_filter=0", f"net.ipv4.conf.{tun}.accept_local=1")
            self.run(m, "ip", "route", "add", "default", "dev", tun, "table", table)
            self.run(m, "ip", "rule", "add", "iif", incoming, "lookup", table)
        for dev in ("c1", "o1"):
            self.run(m, "ip", "link", "set", dev, "up")
        # the bottleneck in the network, as on a real path (on a sender's own device it would push back on
        # the sending socket instead of dropping): the router's egress toward each end
        self._tbf(m, "o1", self.downstream)
        self._tbf(m, "c1", self.upstream)
        spec = {"up": dataclasses.asdict(self.upstream.without_rate()),
                "down": dataclasses.asdict(self.downstream.without_rate()), "seed": self.seed}
        self.stage = subprocess.Popen(["ip", "netns", "exec", m, sys.executable, "-m", "tests.net.stage",
                                       json.dumps(spec)], cwd=REPO, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      text=True)
        assert self.stage.stdout is not None
        if self.stage.stdout.readline().strip() != "ready":
            raise RuntimeError("the impairment stage did not start")
        return self

    def _ask(self, command: str) -> dict[str, StageCounts]:
        assert self.stage is not None and self.stage.stdin is not None and self.stage.stdout is not None
        self.stage.stdin.write(command + "\n")
        self.stage.stdin.flush()
        answer = json.loads(self.stage.stdout.readline())
        return {direction: StageCounts(**counts) for direction, counts in answer.items()}

    def counts(self) -> dict[str, StageCounts]:
        """Each direction's counts so far ("up": operator → cell)."""
        return self._ask("counts")

    def cut(self, on: bool) -> None:
        """Drop every packet both ways (on) or carry them again (off)."""
        self._ask(f"cut {int(on)}")

    def close(self) -> None:
        if self.stage is not None:
            try:
                self._ask("stop")
            except (OSError, ValueError):
                pass
            try:
                self.stage.wait(5)
            except subprocess.TimeoutExpired:
                self.stage.kill()
                self.stage.wait()
            self.stage = None
        for ns in (self.cell, self.middle, self.operator):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)

    def __enter__(self) -> TwoPlaces:
        try:
            return self.open()
        except BaseException:
            self.close()
            raise

    def __exit__(self, *exc: object) -> None:
        self.close()
