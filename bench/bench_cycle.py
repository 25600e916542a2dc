"""What the controller sees: did the daemon's reply arrive before the next control cycle?

    .venv/bin/python bench/bench_cycle.py [--seconds 60] [--perception off|on] [--hogs 0|2]
                                          [--fifo on|off] [--detector-in-thread] [--json FILE]
                                          [--operator haptic|xr|webrtc] [--xr-rate 90]
                                          [--cameras FPS [--record-hz HZ]]

Processes, as on a lab PC: the mock UR3e controller (bench/_cycle_robot.py: `MockRobot` with
its precise cycle clock, under SCHED_FIFO 45 when permitted, as a real controller is
real-time), the daemon (`grasplook serve`, not --mock: it connects to that controller), the
operator, and optionally two CPU-bound programs at normal priority. With perception on, the
daemon runs the shipped Mask R-CNN on the mock camera's frames (detector and renderer in their
SCHED_IDLE children unless --detector-in-thread).

The operator (--operator): `haptic` (the default) is a 500 Hz engaged haptic circle over UDP
(`grasplook mock haptic --motion circle`, SCHED_FIFO --haptic-priority, as a haptic device's
servo loop runs). `xr` is a WebXR controller on the twin websocket instead
(bench/_xr_sender.py): `select_input xr`, then one `xr_input` per headset frame at --xr-rate Hz
(72-90 Hz on today's headsets; default 90) at normal priority, as a browser runs, with the
same circle and the same release before each 12 s pass; it reads every reply (`xr_feedback`,
the 50 Hz `state`). Its counts (samples sent, xr_feedback and errors it received, feedback
round trip, its own send interval) are in the result under operator.sender.

Cameras (--cameras FPS): the default `[[video]]` entries (config.toml: two USB cameras that do
not exist here, retried with back-off, and the RealSense tap) are replaced by two mock views
(`wrist` = mock:tool, `isometric` = mock:isometric; asked for 1280x720, the mock draws at most
640 px wide) at FPS frames per second, recorded into the session at --record-hz Hz each
(default 0: not recorded; no twin client asks for frames, so with 0 nothing is drawn). The
recording itself is on as by default (in a temporary directory); reported: frames recorded per
camera in the window (from /health `video[].recorded`) and the recorder's messages, bytes and
dropped messages in the window (/health `recording`).

Per controller cycle (500 Hz) the controller side records when package k left and when the
daemon's answer to it (heartbeat k, which the servo program's watchdog checks) arrived; the
cycle is missed when it arrives after package k+1 left. Joint targets follow the haptic
packets (500 Hz on the operator's own clock): reported as the age of the newest target at
each cycle's start. Reported: missed cycles, reply time p50/p99/p99.9/max, the controller's own
send-interval spread, the daemon's scheduling and its longest GC pause (from /health), the
perception frames processed, the machine's steal time over the run (/proc/stat) and the load
average.

    # the two measurements these options are for (see docs/benchmarks.md, issue 15):
    .venv/bin/python bench/bench_cycle.py --seconds 60 --operator xr --xr-rate 90
    .venv/bin/python bench/bench_cycle.py --seconds 60 --cameras 30 --record-hz 30   # vs --record-hz 0
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench._wire import WireMeter, now_ns  # noqa: E402
from grasplook.config import load_settings  # noqa: E402
from grasplook.io.ur.servo_program import RegisterMap  # noqa: E402

SHIPPED_WEIGHTS = ROOT / "grasplook" / "data" / "models" / "cpu_mobilenet.pt"
HOG = "while True: pass"


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def cpu_times() -> list[int]:
    with open("/proc/stat") as f:
        return [int(v) for v in f.readline().split()[1:]]


def steal_percent(before: list[int], after: list[int]) -> float:
    delta = [b - a for a, b in zip(before, after)]
    total = sum(delta[:8])  # user nice system idle iowait irq softirq steal (guest is inside user)
    return 100.0 * delta[7] / total if total else 0.0


def load_average() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def percentiles(values: list[float]) -> dict:
    v = sorted(values)
    if not v:
        return {}

    def p(q):
        return round(v[min(len(v) - 1, int(q * len(v)))], 3)
    return {"p50": p(0.5), "p99": p(0.99), "p99.9": p(0.999), "max": round(v[-1], 3)}


def wait_for(predicate, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise SystemExit(f"bench_cycle: {what} not within {timeout_s:g} s")
        time.sleep(0.05)


TLS: dict = {}  # --operator webrtc: the daemon serves TLS; "context" trusts its certificate


def health(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=5, context=TLS.get("context")) as response:
        return json.loads(response.read())


CAMERAS = (("wrist", "mock:tool"), ("isometric", "mock:isometric"))


def video_env(fps: float, record_hz: float) -> str:
    """GRASPLOOK_VIDEO for two mock cameras: a TOML array of inline tables (the environment
    overrides are parsed as TOML values, grasplook/config.py; a JSON list is not one)."""
    return "[" + ", ".join(f'{{id = "{camera}", source = "{source}", width = 1280, height = 720, '
                           f'fps = {float(fps)!r}, record_rate_hz = {float(record_hz)!r}}}'
                           for camera, source in CAMERAS) + "]"


def camera_counts(before: dict, after: dict) -> dict:
    """Per camera (from /health video): frames recorded in the window, in all, and its state."""
    was = {c["id"]: c for c in before.get("video") or []}
    out = {}
    for c in after.get("video") or []:
        b = was.get(c["id"], {})
        out[c["id"]] = {"recorded": c.get("recorded", 0) - b.get("recorded", 0), "recorded_total": c.get("recorded"),
                        "source": c.get("source"), "available": c.get("available"), "reason": c.get("reason")}
    return out


def recording_counts(before: dict, after: dict) -> dict:
    b, a = before.get("recording") or {}, after.get("recording") or {}
    return {"recording": a.get("recording"), "error": a.get("error"),
            **{k: (a.get(k) or 0) - (b.get(k) or 0) for k in ("messages", "bytes_written", "dropped", "bad_messages")}}


def stop_operator(operator: subprocess.Popen | None) -> dict | None:
    """Terminate a helper process (the operator, the camera viewer); its JSON line (what it saw), if any."""
    if operator is None:
        return None
    if operator.poll() is None:
        operator.terminate()
    try:
        out, _ = operator.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        operator.kill()
        out, _ = operator.communicate()
    lines = [line for line in (out or "").splitlines() if line.startswith("{")]
    try:
        return json.loads(lines[-1]) if lines else None
    except json.JSONDecodeError:
        return {"unparsed": lines[-1]}


WEBRTC_TOKEN = "bench-cycle-webrtc-token"


def start_operator(args: argparse.Namespace, endpoints: dict, env: dict) -> subprocess.Popen:
    if args.operator == "xr":  # a browser: normal priority, its replies read
        return subprocess.Popen([sys.executable, str(ROOT / "bench" / "_xr_sender.py"), endpoints["twin_url"],
                                 "--rate", str(args.xr_rate)], env=env, stdout=subprocess.PIPE, text=True, cwd=ROOT)
    if args.operator == "webrtc":  # the same sender, its packets through the gateway (the twin port's /webrtc)
        whip = endpoints["twin_url"].replace("wss://", "https://").removesuffix("/twin") + "/webrtc"
        return subprocess.Popen([sys.executable, "-m", "grasplook", "mock", "haptic", "--webrtc", whip,
                                 "--token", WEBRTC_TOKEN, "--cafile", TLS["cafile"], "--motion", "circle",
                                 "--rate", "500", "--loops", "0", "--realtime-priority", str(args.haptic_priority)],
                                cwd=ROOT)
    udp_port = endpoints["haptic_udp"].rsplit(":", 1)[1]
    return subprocess.Popen([sys.executable, "-m", "grasplook", "mock", "haptic", "--port", udp_port,
                             "--motion", "circle", "--rate", "500", "--loops", "0",
                             "--realtime-priority", str(args.haptic_priority)], cwd=ROOT)


def run(args: argparse.Namespace) -> dict:
    ports = {name: free_port() for name in ("rtde", "secondary", "dashboard")}
    wire = None if WireMeter.available() else WireMeter(ports["rtde"])
    if wire is not None:
        wire.start()
    q = ",".join(str(v) for v in load_settings(None, environ={}).mock.robot_start_q_rad)
    robot = subprocess.Popen(
        [sys.executable, str(ROOT / "bench" / "_cycle_robot.py"), "--rtde-port", str(ports["rtde"]),
         "--secondary-port", str(ports["secondary"]), "--dashboard-port", str(ports["dashboard"]), "--q", q,
         "--realtime-priority", str(args.robot_priority)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=ROOT)
    assert robot.stdout is not None and robot.stdin is not None
    if robot.stdout.readline().strip() != "ready":
        raise SystemExit("bench_cycle: the mock controller did not start")
    tmp = Path(tempfile.mkdtemp(prefix="grasplook-bench-cycle-"))
    env = {**os.environ, "GRASPLOOK_TWIN__PORT": "0", "GRASPLOOK_HAPTIC__UDP_PORT": "0",
           "GRASPLOOK_HAPTIC__TCP_PORT": "0", "GRASPLOOK_ROBOT__RTDE_PORT": str(ports["rtde"]),
           "GRASPLOOK_ROBOT__SCRIPT_PORT": str(ports["secondary"]),
           "GRASPLOOK_ROBOT__DASHBOARD_PORT": str(ports["dashboard"]), "GRASPLOOK_ROBOT__POWER_ON_AT_START": "true",
           "GRASPLOOK_ROBOT__MODEL": "ur3e", "GRASPLOOK_GRIPPER__ENABLED": "false", "GRASPLOOK_RECORDING__DIRECTORY": str(tmp / "sessions"),
           "GRASPLOOK_DAEMON__REALTIME_PRIORITY": str(args.daemon_priority) if args.fifo == "on" else "0",
           "GRASPLOOK_CAMERA__SOURCE": "mock" if args.perception == "on" else "none",
           "GRASPLOOK_PERCEPTION__WEIGHTS": str(SHIPPED_WEIGHTS), "GRASPLOOK_PERCEPTION__SCORE_THRESHOLD": "0.25"}
    if args.cameras > 0:
        env["GRASPLOOK_VIDEO"] = video_env(args.cameras, args.record_hz)
    if args.operator == "webrtc":  # TLS, a token and the gateway beside the daemon (docs/remote.md)
        import ssl

        from grasplook.twin.tls import make_cert

        cert, key = make_cert(["127.0.0.1", "localhost"], tmp / "tls")
        TLS["cafile"] = str(cert)
        TLS["context"] = ssl.create_default_context(cafile=str(cert))
        TLS["context"].check_hostname = False
        env.update({"GRASPLOOK_SECURITY__CONTROL_TOKEN": WEBRTC_TOKEN, "GRASPLOOK_TWIN__TLS_CERT": str(cert),
                    "GRASPLOOK_TWIN__TLS_KEY": str(key), "GRASPLOOK_REMOTE__ENABLED": "true",
                    "GRASPLOOK_REMOTE__PORT": "0"})
    if args.detector_in_thread:
        env["GRASPLOOK_PERCEPTION__DETECTOR_PROCESS"] = "false"
        env["GRASPLOOK_CAMERA__MOCK__RENDER_PROCESS"] = "false"
    ready = tmp / "ready.json"
    log = open(tmp / "serve.log", "wb")
    daemon = subprocess.Popen([sys.executable, "-m", "grasplook", "serve", "--ready-file", str(ready)], env=env,
                              stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
    hogs: list[subprocess.Popen] = []
    operator = viewer = None
    sender = watched = None
    try:
        wait_for(lambda: ready.exists() or daemon.poll() is not None, 120, "the daemon")
        endpoints = json.loads(ready.read_text())
        wait_for(lambda: health(endpoints["health_url"])["robot"]["connected"], 30, "the robot connection")
        if args.watch_cameras:  # the frames rendered and sent whether recorded or not
            viewer = subprocess.Popen([sys.executable, str(ROOT / "bench" / "_camera_viewer.py"),
                                       endpoints["twin_url"]], stdout=subprocess.PIPE, text=True, cwd=ROOT)
        operator = start_operator(args, endpoints, env)
        wait_for(lambda: operator.poll() is not None or health(endpoints["health_url"])["teleop"]["engaged"], 30,
                 "engaged teleop")
        if operator.poll() is not None:
            code, sender, operator = operator.returncode, stop_operator(operator), None
            raise SystemExit(f"bench_cycle: the {args.operator} operator exited ({code}) before teleop engaged: "
                             f"{sender}")
        hogs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(args.hogs)]
        time.sleep(args.warmup)
        before_health = health(endpoints["health_url"])
        stat0, load0 = cpu_times(), load_average()
        window_start = now_ns()
        robot.stdin.write("start\n")
        robot.stdin.flush()
        time.sleep(args.seconds)
        robot.stdin.write("stop\n")
        robot.stdin.flush()
        window = (window_start, now_ns())
        stat1, load1 = cpu_times(), load_average()
        result = json.loads(robot.stdout.readline())
        after_health = health(endpoints["health_url"])
    finally:
        for process in hogs:
            process.terminate()
        sender, watched = stop_operator(operator), stop_operator(viewer)
        if sender is not None and sys.exc_info()[0] is not None:
            print(f"bench_cycle: the operator saw {json.dumps(sender)}", file=sys.stderr)
        daemon.send_signal(signal.SIGINT)
        try:
            daemon.wait(20)
        except subprocess.TimeoutExpired:
            daemon.kill()
        robot.stdin.write("quit\n")
        robot.stdin.close()
        robot.wait(10)
        for process in hogs:
            process.wait(5)
        if wire is not None:
            wire.stop()
    loop_seen = {"missed": result["missed"], "reply_ms": percentiles(result["replies_ms"]),
                 "over_10ms": sum(1 for v in result["replies_ms"] if v > 10.0),
                 "controller_send_interval_ms": percentiles(result["send_interval_ms"])}
    measured = "the mock controller's event loop (no packet socket: " + str(WireMeter.available()) + ")"
    if wire is not None:
        result = {**result, **wire.result(RegisterMap(0).heartbeat, window)}
        measured = "the loopback wire (kernel timestamps)"
    frames = after_health["perception"]["frames"] - before_health["perception"]["frames"]
    realtime = after_health.get("realtime") or {}
    teleop = after_health.get("teleop") or {}
    operator_info = {"kind": args.operator, "rate_hz": args.xr_rate if args.operator == "xr" else 500.0,
                     "transport": "twin websocket (xr_input)" if args.operator == "xr" else "udp (haptic packets)",
                     "priority": "normal" if args.operator == "xr" else
                     (f"SCHED_FIFO {args.haptic_priority}" if args.haptic_priority else "normal"),
                     "engaged_at_end": teleop.get("engaged"), "hold_reason_at_end": teleop.get("hold_reason"),
                     "samples_accepted": (after_health.get("haptic") or {}).get("accepted", 0)
                     - (before_health.get("haptic") or {}).get("accepted", 0),
                     "haptic_dropped_at_end": (after_health.get("haptic") or {}).get("dropped"),
                     "sender": sender}
    cameras = {"fps": args.cameras, "record_hz": args.record_hz,
               "video": "two mock views (GRASPLOOK_VIDEO)" if args.cameras > 0 else "config.toml's [[video]]",
               "per_camera": camera_counts(before_health, after_health),
               "watched": watched,
               "recorder": recording_counts(before_health, after_health)}
    return {
        "seconds": args.seconds, "perception": args.perception + (" (in thread)" if args.detector_in_thread else ""),
        "children": os.environ.get("GRASPLOOK_DAEMON__CHILD_CLASS", "idle"),
        "hogs": args.hogs, "fifo": args.fifo, "haptic_priority": args.haptic_priority, "measured_at": measured,
        "operator": operator_info, "cameras": cameras,
        "cycles": result["cycles"], "missed": result["missed"],
        "missed_within_a_period": result.get("missed_within_a_period"),
        "unanswered": result["unanswered"], "heartbeat_gaps": result["heartbeat_gaps"],
        "reply_ms": percentiles(result["replies_ms"]),
        "over_10ms": sum(1 for v in result["replies_ms"] if v > 10.0),
        "target_age_ms": percentiles(result["target_age_ms"]),
        "controller_send_interval_ms": percentiles(result["send_interval_ms"]),
        "controller_skipped_cycles": result["skipped_cycles"],
        "perception_frames": frames, "perception_fps": round(frames / args.seconds, 2),
        "scheduling": (realtime.get("scheduling") or {}), "gc": realtime.get("gc"),
        "steal_percent": round(steal_percent(stat0, stat1), 2), "load_average": f"{load0} -> {load1}",
        "watchdog_rearms": after_health.get("robot", {}).get("rearms"),
        "as_the_mock_loop_saw_it": loop_seen,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=60.0, help="measuring window (default 60)")
    parser.add_argument("--warmup", type=float, default=3.0, help="seconds engaged before measuring")
    parser.add_argument("--perception", choices=("off", "on"), default="on")
    parser.add_argument("--hogs", type=int, default=0, help="CPU-bound programs at normal priority beside it")
    parser.add_argument("--fifo", choices=("on", "off"), default="on", help="the daemon's SCHED_FIFO")
    parser.add_argument("--daemon-priority", type=int, default=40,
                        help="the daemon's [daemon] realtime_priority with --fifo on (default 40, its default)")
    parser.add_argument("--robot-priority", type=int, default=45,
                        help="SCHED_FIFO priority of the mock controller (0 = normal scheduling)")
    parser.add_argument("--haptic-priority", type=int, default=30,
                        help="SCHED_FIFO priority of the mock operator's 500 Hz sender, as a haptic device's "
                             "own servo loop runs (0 = normal, then a CPU hog can starve it past the 100 ms "
                             "stale limit and teleop disengages: the operator's side, not the daemon)")
    parser.add_argument("--detector-in-thread", action="store_true",
                        help="detector and renderer in the daemon's perception thread (torch in the daemon)")
    parser.add_argument("--operator", choices=("haptic", "xr", "webrtc"), default="haptic",
                        help="haptic (default): `grasplook mock haptic`, 500 Hz UDP at --haptic-priority; xr: a WebXR "
                             "controller on the twin websocket (bench/_xr_sender.py: select_input xr, then xr_input "
                             "at --xr-rate, normal priority, as a browser); webrtc: the haptic sender over WebRTC "
                             "(`mock haptic --webrtc`), the daemon with TLS, a token and [remote] enabled, so the "
                             "gateway runs beside it")
    parser.add_argument("--xr-rate", type=float, default=90.0,
                        help="with --operator xr: xr_input per second, a headset's frame rate (72-90 Hz; default 90)")
    parser.add_argument("--cameras", type=float, default=0.0, metavar="FPS",
                        help="replace config.toml's [[video]] with two mock cameras (wrist = mock:tool, isometric = "
                             "mock:isometric, 1280x720 asked, drawn at most 640 px wide) at FPS (0, the default: "
                             "config.toml's cameras, as before)")
    parser.add_argument("--record-hz", type=float, default=0.0, metavar="HZ",
                        help="with --cameras: frames per second each camera writes to the session recording "
                             "(record_rate_hz; default 0 = none, then nothing is drawn: no client wants frames)")
    parser.add_argument("--watch-cameras", action="store_true",
                        help="a twin client opted in to every camera (bench/_camera_viewer.py), so that frames "
                             "are rendered and sent with recording on or off alike")
    parser.add_argument("--json", type=Path, default=None, help="append the result as one JSON line")
    args = parser.parse_args()
    if args.record_hz and args.cameras <= 0:
        parser.error("--record-hz needs --cameras FPS")
    if not 0 <= args.cameras <= 60 or not 0 <= args.record_hz <= args.cameras:
        parser.error("need 0 <= --record-hz <= --cameras <= 60 (VideoSettings' limits)")
    if args.xr_rate <= 0:
        parser.error("--xr-rate must be > 0")
    result = run(args)
    r = result["reply_ms"]
    print(f"perception {result['perception']}, {result['hogs']} hogs, daemon SCHED_FIFO {result['fifo']} "
          f"({result['scheduling'].get('policy')}), at {result['measured_at']}: "
          f"missed {result['missed']} of {result['cycles']} "
          f"({result['missed_within_a_period']} of them answered within a period of a late package) "
          f"(unanswered {result['unanswered']}); reply p50 {r.get('p50')} p99 {r.get('p99')} "
          f"p99.9 {r.get('p99.9')} max {r.get('max')} ms; >10 ms {result['over_10ms']}; "
          f"target age at cycle start {result['target_age_ms']}; "
          f"controller send interval {result['controller_send_interval_ms']}; "
          f"perception {result['perception_fps']} fps; GC max pause loop/other threads "
          f"{(result['gc'] or {}).get('max_pause_loop_thread_ms')}/"
          f"{(result['gc'] or {}).get('max_pause_other_threads_ms')} ms; steal {result['steal_percent']} %; "
          f"load {result['load_average']}; as the mock's loop saw it: missed "
          f"{result['as_the_mock_loop_saw_it']['missed']}, reply {result['as_the_mock_loop_saw_it']['reply_ms']}")
    o = result["operator"]
    sender = o["sender"] or {}
    print(f"operator {o['kind']} at {o['rate_hz']:g} Hz over {o['transport']} ({o['priority']}): "
          f"{o['samples_accepted']} samples accepted in the window, engaged at the end {o['engaged_at_end']} "
          f"(hold reason {o['hold_reason_at_end']})"
          + (f"; the sender sent {sender.get('sent')}, got {sender.get('xr_feedback')} xr_feedback "
             f"({sender.get('feedback_engaged')} engaged; engaged -> not {sender.get('feedback_disengages')} times, "
             f"its own releases {sender.get('own_releases')}) and errors {sender.get('errors')}, "
             f"{sender.get('states')} states; feedback round trip {sender.get('feedback_rtt_ms')}; "
             f"its send interval {sender.get('send_interval_ms')}" if o["kind"] == "xr" else ""))
    c = result["cameras"]
    print(f"cameras: {c['video']}" + (f" at {c['fps']:g} fps, recorded at {c['record_hz']:g} Hz" if c["fps"] else "")
          + "; recorded in the window per camera "
          + (", ".join(f"{k} {v['recorded']}" for k, v in c["per_camera"].items()) or "(none)")
          + f"; recorder in the window: {c['recorder']['messages']} messages, "
            f"{c['recorder']['bytes_written'] / 1e6:.1f} MB, {c['recorder']['dropped']} dropped"
          + (f"; camera viewer (whole run): {c['watched']}" if c.get("watched") else ""))
    if args.json is not None:
        with args.json.open("a") as f:
            f.write(json.dumps(result) + "\n")


if __name__ == "__main__":
    main()
