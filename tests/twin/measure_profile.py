"""The twin, its video and the haptic stream across one of the test network's profiles (root; Linux).

    .venv/bin/python -m tests.twin.measure_profile poor [--seconds 8] [--encoding msgpack]

The cell and the operator in namespaces of their own with the profile's router between them
(tests/net/netns.py: delay, jitter, bursty loss, tbf for the rate). In the cell, `serve --mock`
with its defaults (perception, the wrist and isometric cameras), the twin and the haptic UDP
input on the cell's address (a control token, the operator's address allowed). In the
operator's namespace, `grasplook mock haptic` sends a 500 Hz survey across the link for the
whole run, and the twin client of tests/twin/measure_link.py opts in to both cameras and
measures for --seconds. Prints one JSON line: the client's figures (states/s, state age p50 /
p99, video fps and frame age), the profile's one-way delay, and the haptic stream: packets
sent, accepted by the cell, the uplink's measured loss, and accepted / (sent × (1 − loss)).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from grasplook.runner import stop_child
from tests.net import netns
from tests.net.impairment import profile

ROOT = Path(__file__).resolve().parents[2]
TOKEN = "measure-profile-token"
TWIN_PORT = 8765
HAPTIC_PORT = 5005


def _in(namespace: str, *command: str) -> list[str]:
    return ["ip", "netns", "exec", namespace, *command]


def _accepted(namespace: str) -> tuple[float, int]:
    """(when, s: the request's midpoint; the cell's haptic packets accepted so far), asked from *namespace*."""
    sent_s = time.monotonic()
    with netns.inside(namespace):
        text = urllib.request.urlopen(f"http://{netns.CELL_IP}:{TWIN_PORT}/metrics", timeout=5).read().decode()
    return (sent_s + time.monotonic()) / 2.0, haptic_accepted(text)


def haptic_accepted(metrics_text: str) -> int:
    """grasplook_haptic_accepted_total from the daemon's /metrics text (0 before any)."""
    match = re.search(r"^grasplook_haptic_accepted_total (\S+)$", metrics_text, re.M)
    return int(float(match.group(1))) if match else 0


def measure(name: str, seconds: float, encoding: str) -> dict:
    problem = netns.available()
    if problem is not None:
        raise SystemExit(f"measure_profile: {problem}")
    p = profile(name)
    with tempfile.TemporaryDirectory(prefix="gl-profile-") as scratch, \
            netns.TwoPlaces(p, tag="tw39", seed=7) as net:
        ready, log = Path(scratch) / "ready.json", Path(scratch) / "serve.log"
        env = {"GRASPLOOK_TWIN__HOST": netns.CELL_IP, "GRASPLOOK_TWIN__PORT": str(TWIN_PORT),
               "GRASPLOOK_HAPTIC__UDP_HOST": netns.CELL_IP, "GRASPLOOK_HAPTIC__UDP_PORT": str(HAPTIC_PORT),
               "GRASPLOOK_HAPTIC__ALLOWED_SOURCES": json.dumps([netns.OPERATOR_IP]),
               "GRASPLOOK_SECURITY__CONTROL_TOKEN": TOKEN, "GRASPLOOK_RECORDING__DIRECTORY": str(Path(scratch) / "s")}
        with open(log, "wb") as out:
            daemon = subprocess.Popen(_in(net.cell, "env", *(f"{k}={v}" for k, v in env.items()), sys.executable,
                                          "-m", "grasplook", "serve", "--mock", "--ready-file", str(ready)),
                                      cwd=ROOT, stdout=out, stderr=subprocess.STDOUT)
        operator = None
        try:
            deadline = time.monotonic() + 90
            while not ready.exists():
                if daemon.poll() is not None or time.monotonic() > deadline:
                    raise SystemExit(f"serve --mock did not become ready:\n{log.read_text(errors='replace')[-3000:]}")
                time.sleep(0.1)
            time.sleep(3.0)  # perception's first frames
            operator = subprocess.Popen(_in(net.operator, sys.executable, "-m", "grasplook", "mock", "haptic",
                                            "--host", netns.CELL_IP, "--port", str(HAPTIC_PORT), "--motion", "survey",
                                            "--loops", "0", "--rate", "500", "--re-engage", "--delay", "0"),
                                        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
            time.sleep(2.0)
            before_up = net.counts()["up"]
            t0_s, accepted0 = _accepted(net.operator)
            client = subprocess.run(_in(net.operator, sys.executable, str(ROOT / "tests" / "twin" / "measure_link.py"),
                                        "client", f"ws://{netns.CELL_IP}:{TWIN_PORT}/twin", "--encoding", encoding,
                                        "--cameras", "wrist,isometric", "--seconds", str(seconds)),
                                    cwd=ROOT, capture_output=True, text=True, timeout=seconds + 60)
            if client.returncode != 0:
                raise SystemExit(f"the twin client failed:\n{client.stderr[-3000:]}")
            t1_s, accepted1 = _accepted(net.operator)
            after_up = net.counts()["up"]
        finally:
            stop_child(operator)
            stop_child(daemon, 20.0)
    figures = json.loads(client.stdout.strip().splitlines()[-1])
    packets_up = after_up.received - before_up.received
    lost_up = after_up.dropped - before_up.dropped
    loss = lost_up / packets_up if packets_up else 0.0
    accepted = accepted1 - accepted0
    sent = 500.0 * (t1_s - t0_s)  # the player's rate over the same window (it paces on absolute deadlines)
    return {"profile": name, "one_way_ms": round(p.delay_s * 1e3, 1), "rate_bit_s": p.rate_bit_s, **figures,
            "haptic_sent_in_window": round(sent), "haptic_accepted": accepted, "uplink_loss": round(loss, 4),
            "accepted_over_sent_minus_loss": round(accepted / (sent * (1.0 - loss)), 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("profile", help="lan, metro, continental or poor (tests/net/impairment.py)")
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--encoding", default="msgpack", choices=("json", "msgpack"))
    args = parser.parse_args()
    print(json.dumps(measure(args.profile, args.seconds, args.encoding)))


if __name__ == "__main__":
    main()
