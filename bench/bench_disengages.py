"""Every disengage of a long `serve --mock` run, by reason, against the host stalls.

    .venv/bin/python bench/bench_disengages.py --sender plain --rate 250 --seconds 600
    .venv/bin/python bench/bench_disengages.py --sender survey --seconds 600   # make demo's operator
    .venv/bin/python bench/bench_disengages.py --analyze sessions/SESSION      # any recording, e.g. make demo's

Runs `grasplook serve --mock` as `make demo` does (perception, the mock cameras) and one
operator: `plain` is bench/_plain_sender.py (normal priority, time.sleep pacing: what a lab's
own script does), `survey` is `grasplook mock haptic --motion survey --re-engage` (make
demo's). Then reads the session recording: disengages by reason, host stalls (count, total,
kinds), the disengages that are neither the operator's release nor a named host stall (the
verdict: 0), the survey loops done whole (engaged for the loop's 13 s and released by the
motion, no disengage on the way), and each process's CPU use from /health at the end.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.bench_cycle import wait_for  # noqa: E402
from grasplook.trials.reader import read_recording  # noqa: E402

OPERATOR_REASONS = {"released"}
SURVEY_ENGAGED_S = 13.0  # the survey motion holds the engage button 0.5 .. 13.5 s of its 14 s loop


def analyze(session: Path) -> dict:
    recording = read_recording(session)
    events = recording.channel("events")
    reasons = collections.Counter(m.get("reason") for _, m in events if m.get("event") == "disengage")
    stalls = [m for _, m in events if m.get("event") == "host_stall"]
    unexplained = {r: n for r, n in reasons.items() if r not in OPERATOR_REASONS | {"host_stall", "shutdown"}}
    engaged_s = 0.0
    since = None
    released_spans_s = []  # engaged spans the operator's release ended
    for t, m in events:
        if m.get("event") == "engage":
            since = t
        elif m.get("event") == "disengage" and since is not None:
            engaged_s += t - since
            if m.get("reason") in OPERATOR_REASONS:
                released_spans_s.append(t - since)
            since = None
    return {"session": str(session), "disengages": dict(reasons), "unexplained_disengages": unexplained,
            "engages": sum(1 for _, m in events if m.get("event") == "engage"),
            "engaged_s": round(engaged_s, 1),
            # make demo's operator: a survey loop done without a disengage on the way
            "whole_survey_loops": sum(1 for d in released_spans_s if d >= SURVEY_ENGAGED_S - 0.5),
            "host_stalls": len(stalls), "host_stall_s": round(sum(m["duration_s"] for m in stalls), 2),
            "host_stall_kinds": dict(collections.Counter(m.get("kind") for m in stalls)),
            "longest_host_stall_ms": round(max((m["duration_s"] for m in stalls), default=0.0) * 1e3, 1),
            "recording_problems": recording.problems}


def health(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=5) as response:
        return json.loads(response.read())


def run(args) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix="grasplook-bench-disengages-"))
    ready = tmp / "ready.json"
    env = {**os.environ, "GRASPLOOK_TWIN__PORT": "0", "GRASPLOOK_HAPTIC__UDP_PORT": "0",
           "GRASPLOOK_HAPTIC__TCP_PORT": "0", "GRASPLOOK_ROBOT__RTDE_PORT": "0", "GRASPLOOK_ROBOT__SCRIPT_PORT": "0",
           "GRASPLOOK_ROBOT__DASHBOARD_PORT": "0", "GRASPLOOK_GRIPPER__PORT": "0",
           "GRASPLOOK_RECORDING__DIRECTORY": str(tmp / "sessions")}
    with open(tmp / "serve.log", "wb") as log:
        daemon = subprocess.Popen([sys.executable, "-m", "grasplook", "serve", "--mock", "--ready-file", str(ready)],
                                  env=env, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
    sender = None
    try:
        wait_for(lambda: ready.exists() or daemon.poll() is not None, 120, "the daemon")
        endpoints = json.loads(ready.read_text())
        host, port = endpoints["haptic_udp"].rsplit(":", 1)
        if args.sender == "plain":
            command = [sys.executable, str(ROOT / "bench" / "_plain_sender.py"), host, port, "--rate", str(args.rate),
                       "--seconds", str(args.seconds)]
        else:
            command = [sys.executable, "-m", "grasplook", "mock", "haptic", "--port", port, "--motion", "survey",
                       "--loops", "0", "--re-engage", "--rate", str(args.rate)]
        sender = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, text=True)
        time.sleep(args.seconds)
        final = health(endpoints["health_url"])
    finally:
        if sender is not None and sender.poll() is None:
            sender.send_signal(signal.SIGINT)
        sender_out = sender.communicate(timeout=30)[0].strip() if sender is not None else ""
        daemon.send_signal(signal.SIGINT)
        daemon.wait(30)
    result = analyze(tmp / "sessions" / final["session_id"])
    result.update({"sender": args.sender, "rate_hz": args.rate, "seconds": args.seconds,
                   "sender_says": sender_out.splitlines()[-1] if sender_out else None,
                   "daemon_host_stalls": final.get("host_stalls"), "processes": final.get("processes"),
                   "perception_frames": final["perception"].get("frames")})
    if args.sender != "survey":
        del result["whole_survey_loops"]
    return result


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sender", choices=("plain", "survey"), default="plain")
    p.add_argument("--rate", type=float, default=250.0)
    p.add_argument("--seconds", type=float, default=600.0)
    p.add_argument("--analyze", type=Path, default=None, help="only read this session recording")
    args = p.parse_args()
    print(json.dumps(analyze(args.analyze) if args.analyze else run(args)))


if __name__ == "__main__":
    main()
