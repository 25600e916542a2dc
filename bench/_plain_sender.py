"""A plain operator script, as a lab would write one: normal priority, no real-time class,
`time.sleep` pacing. Sends a 3 cm circle with the engage button held at --rate Hz to a
GraspLook server over UDP, lets go for 0.2 s every --release-every s, and after a disengage
it did not ask for (the force replies say "not engaged") releases for 50 ms and presses again.

    python bench/_plain_sender.py HOST PORT --rate 250 --seconds 600

Prints one JSON line at the end: packets sent, its own releases, re-engages.
"""

import argparse
import json
import math
import socket
import struct
import time

PACKET = struct.Struct("<4sIdddddI")   # docs/protocol.md, haptic packet version 1
REPLY = struct.Struct("<4sIddddI")     # force reply version 1
ENGAGE = 1


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("host")
    p.add_argument("port", type=int)
    p.add_argument("--rate", type=float, default=250.0)
    p.add_argument("--seconds", type=float, default=600.0)
    p.add_argument("--release-every", type=float, default=30.0)
    args = p.parse_args()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.connect((args.host, args.port))
    sock.setblocking(False)
    period = 1.0 / args.rate
    start = time.monotonic()
    seq = sent = own_releases = re_engages = 0
    engaged = followed = False
    not_engaged_since = None
    release_until = 0.0
    next_release = start + 2.0 + args.release_every
    while (now := time.monotonic()) - start < args.seconds:
        while True:  # newest reply's engaged flag
            try:
                data = sock.recv(64)
            except (BlockingIOError, ConnectionRefusedError):
                break
            if len(data) == REPLY.size and data[:4] == b"GLF1":
                engaged = bool(REPLY.unpack(data)[6] & 1)
                not_engaged_since = None if engaged else (not_engaged_since or now)
                followed = followed or engaged
        if now >= next_release:
            release_until, next_release = now + 0.2, now + args.release_every
            own_releases += 1
        elif (followed and not engaged and not_engaged_since is not None and now - not_engaged_since > 0.2
              and now >= release_until + 0.25):
            release_until = now + 0.05
            re_engages += 1
        t = now - start
        buttons = ENGAGE if t > 1.0 and now >= release_until else 0
        x, y = 0.03 * (math.cos(t) - 1.0), 0.03 * math.sin(t)
        seq += 1
        try:
            sock.send(PACKET.pack(b"GLH1", seq, time.monotonic(), x, y, 0.0, 0.0, buttons))
            sent += 1
        except OSError:
            pass
        time.sleep(max(0.0, start + seq * period - time.monotonic()))
    print(json.dumps({"sent": sent, "own_releases": own_releases, "re_engages": re_engages}))


if __name__ == "__main__":
    main()
