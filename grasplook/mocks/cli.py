"""`grasplook mock robot|gripper|haptic|camera`: one mock device on its own.

Only argparse at module level (each handler imports its device). The services (robot,
gripper, haptic) run on grasplook.runner: uvloop, SIGINT/SIGTERM stop them with status 0,
and a service prints one `NAME on HOST: port-name PORT, ...` line once it listens.
"""

from __future__ import annotations

import argparse
from typing import Any


def add_commands(subparsers) -> None:
    parser = subparsers.add_parser("mock", help="run one mock device (robot, gripper, haptic, camera)")
    devices = parser.add_subparsers(dest="device", metavar="DEVICE", required=True)
    _add_robot(devices)
    _add_gripper(devices)
    _add_haptic(devices)
    _add_camera(devices)


def _port(text: str) -> int:
    value = int(text)
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{value} is not a TCP port (0..65535, 0 = any free)")
    return value


# --- robot -------------------------------------------------------------------------------
def _add_robot(devices) -> None:
    p = devices.add_parser(
        "robot", help="mock UR controller: RTDE, secondary/primary/realtime script ports, dashboard",
        description="A simulated UR controller that any RTDE client can connect to. "
                    "Compiles and runs the URScript sent to its script ports (the subset in docs/robot.md). "
                    "Ports default to a real controller's; 0 = any free.")
    p.add_argument("--model", default="ur3e", help="UR model (ur3, ur3e, ur5e, ...); default ur3e")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    for name in ("rtde", "primary", "secondary", "realtime", "dashboard"):
        p.add_argument(f"--{name}-port", type=_port, default=None, metavar="PORT")
    p.add_argument("--control-port", type=_port, default=None, metavar="PORT",
                   help="fault-injection side channel (text lines: status, drop, protective_stop, "
                        "pendant_stop, stream on|off, slow N, speed F, power_off, history N); off by default")
    p.add_argument("--power-off", action="store_true", help="start powered off (exercise the dashboard start-up)")
    p.add_argument("--q", default=None, metavar="Q0,Q1,Q2,Q3,Q4,Q5",
                   help="joint angles to start at, rad, comma-separated (default: the arm's home pose)")
    p.add_argument("--unlock-delay", type=float, default=5.0,
                   help="seconds before a protective stop can be unlocked (default 5)")
    _add_realtime_priority(p, "run the event loop and the cycle clock", "as a real controller's are")
    p.set_defaults(func=_run_robot)


def _run_robot(args: argparse.Namespace) -> int:
    from grasplook.errors import UsageError
    from grasplook.io.ur import ports
    from grasplook.kinematics import MODELS
    from grasplook.mocks.ur.controller import MockRobot
    from grasplook.runner import run_service

    if args.model.strip().lower() not in MODELS:
        raise UsageError(f"--model: unknown UR model {args.model!r}; known: {', '.join(MODELS)}")
    start: dict[str, Any] = {}  # MockRobot keywords
    if args.q is not None:
        try:
            q = tuple(float(v) for v in args.q.split(","))
        except ValueError:
            raise UsageError(f"--q: {args.q!r} is not six comma-separated numbers") from None
        if len(q) != 6:
            raise UsageError(f"--q: needs six joint angles, got {len(q)}")
        start["q_rad"] = q
    _check_realtime_priority(args)

    def port(value: int | None, default: int) -> int:
        return default if value is None else value

    async def main(stop) -> int:
        if args.realtime_priority:
            from grasplook.realtime import raise_priority

            raise_priority(args.realtime_priority)
        mock = MockRobot(
            args.model, args.host, rtde_port=port(args.rtde_port, ports.RTDE_PORT),
            script_port=port(args.secondary_port, ports.SECONDARY_PORT),
            dashboard_port=port(args.dashboard_port, ports.DASHBOARD_PORT),
            primary_port=port(args.primary_port, ports.PRIMARY_PORT),
            realtime_port=port(args.realtime_port, ports.REALTIME_PORT), control_port=args.control_port,
            powered=not args.power_off, protective_stop_unlock_delay_s=args.unlock_delay,
            clock_priority=args.realtime_priority, **start)
        return await _serve_until_stopped(mock, stop, "mock robot", args.host,
                                          lambda: (f"mock robot {mock.model.name}", vars(mock.ports)))

    return run_service(main)


async def _serve_until_stopped(mock, stop, what: str, host: str, ports) -> int:
    """Start *mock*, print its ports line (``ports()`` -> (name, {port name: port}), read once
    listening: ports may be ephemeral), serve until *stop* is set, then stop the mock."""
    from grasplook.runner import ports_line

    await _listen(mock.start(), what, host)
    name, listening = ports()
    print(ports_line(name, host, listening), flush=True)
    try:
        await stop.wait()
    finally:
        await mock.stop()
    return 0


async def _listen(starting, what: str, host: str) -> None:
    """Await a server's start; a port that cannot be bound is a one-line ListenError (exit 1)."""
    from grasplook.errors import ListenError

    try:
        await starting
    except OSError as exc:
        raise ListenError(f"{what}: cannot listen on {host}: {exc}") from None


# --- gripper -----------------------------------------------------------------------------
def _add_gripper(devices) -> None:
    p = devices.add_parser(
        "gripper", help="mock Robotiq 2F-85 gripper (URCap socket, ASCII SET/GET)",
        description="Serve the Robotiq URCap gripper socket protocol with simulated finger "
                    "motion (20-150 mm/s by SPE), activation and object detection. Runs until Ctrl-C.")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default: %(default)s)")
    p.add_argument("--port", type=_port, default=None, help="TCP port, 0 = any free (default: the URCap port)")
    p.add_argument("--object-width-mm", type=_width, default=None, metavar="MM",
                   help="width of a simulated object between the fingers; closing stops on it with "
                        "OBJ=2 (default: no object)")
    p.add_argument("--activation-s", type=float, default=2.0, metavar="S",
                   help="how long activation takes (default: %(default)s)")
    p.set_defaults(func=_run_gripper)


def _width(text: str) -> float:
    value = float(text)
    if not 0.0 <= value <= 85.0:
        raise argparse.ArgumentTypeError(f"{text} mm is outside the 2F-85 stroke 0..85 mm")
    return value


def _run_gripper(args: argparse.Namespace) -> int:
    from grasplook.io.robotiq.protocol import URCAP_PORT
    from grasplook.mocks.robotiq.gripper import MockGripper
    from grasplook.runner import run_service

    async def main(stop) -> int:
        mock = MockGripper(args.host, URCAP_PORT if args.port is None else args.port,
                           object_width_mm=args.object_width_mm, activation_s=args.activation_s)
        return await _serve_until_stopped(mock, stop, "mock gripper", args.host,
                                          lambda: ("mock gripper", {"urcap": mock.port}))

    return run_service(main)


def _add_realtime_priority(p, what: str, why: str) -> None:
    p.add_argument("--realtime-priority", type=int, default=0, metavar="N",
                   help=f"{what} under SCHED_FIFO priority N (1-99) when permitted, {why}; "
                        "default 0 (normal scheduling)")


def _check_realtime_priority(args: argparse.Namespace) -> None:
    from grasplook.errors import UsageError

    if not 0 <= args.realtime_priority <= 99:
        raise UsageError(f"--realtime-priority: {args.realtime_priority} is not in 0-99")


# --- haptic ------------------------------------------------------------------------------
def _add_haptic(devices) -> None:
    p = devices.add_parser(
        "haptic", help="play a scripted or recorded operator motion as haptic packets",
        description="Send haptic packets (docs/protocol.md, version 1) to a GraspLook server.")
    p.add_argument("--host", default="127.0.0.1", help="server address (default 127.0.0.1)")
    p.add_argument("--port", type=_port, default=None, help="server port (default: the [haptic] UDP / TCP port)")
    p.add_argument("--tcp", action="store_true", help="send over TCP instead of UDP")
    p.add_argument("--webrtc", default=None, metavar="WHIP_URL",
                   help="reach a cell elsewhere over WebRTC (https://HOST:PORT/webrtc) with --token (docs/remote.md)")
    p.add_argument("--token", default=None, help="--webrtc: the cell's control token")
    p.add_argument("--cafile", default=None, help="--webrtc: the cell's certificate, pinned")
    p.add_argument("--motion", default="reach",
                   help="reach, survey, circle, hold, wall (push into the floor), or a CSV file "
                        "t,x,y,z,gripper,buttons (default reach)")
    p.add_argument("--rate", type=float, default=500.0, help="packets per second (default 500)")
    p.add_argument("--loops", type=int, default=1, help="passes to play; 0 = forever (default 1)")
    p.add_argument("--delay", type=float, default=0.0, help="seconds to wait before starting")
    p.add_argument("--forces-csv", default=None, metavar="FILE",
                   help="record the server's force replies here (one CSV row per reply)")
    p.add_argument("--re-engage", action="store_true",
                   help="after the server disengages while the motion holds the engage button (a stale input, "
                        "a host stall, a robot fault), release it and press again, as an operator does")
    _add_realtime_priority(p, "send from the event loop", "as a haptic device's own servo loop runs on a lab PC")
    p.set_defaults(func=_run_haptic)


def _run_haptic(args: argparse.Namespace) -> int:
    import asyncio

    from grasplook.config import HapticSettings
    from grasplook.errors import UsageError
    from grasplook.mocks.haptic.motions import get_motion
    from grasplook.mocks.haptic.player import play
    from grasplook.runner import run_service, until_stopped

    if not 1.0 <= args.rate <= 2000.0:
        raise UsageError("--rate: must be between 1 and 2000 packets per second")
    if args.loops < 0:
        raise UsageError("--loops: must be 0 (forever) or a positive count")
    _check_realtime_priority(args)
    try:
        motion = get_motion(args.motion)
    except ValueError as exc:
        raise UsageError(f"--motion: {exc}") from None
    defaults = HapticSettings()
    port = args.port if args.port is not None else (defaults.tcp_port if args.tcp else defaults.udp_port)
    host, connector = args.host, None
    if args.webrtc is not None:
        from grasplook.remote.connect import ConnectorProcess, checked_link

        if args.tcp:
            raise UsageError("--webrtc: the link carries UDP datagrams, not --tcp")
        connector = ConnectorProcess(*checked_link(args.webrtc, args.token, None), args.cafile)

    force_log = None
    if args.forces_csv is not None:
        from grasplook.mocks.haptic.force_log import ForceLog

        try:
            force_log = ForceLog(args.forces_csv)
        except OSError as exc:
            raise UsageError(f"--forces-csv: {exc}") from None

    async def send() -> int:
        if args.realtime_priority:
            from grasplook.realtime import raise_priority

            raise_priority(args.realtime_priority)
        await asyncio.sleep(args.delay)
        return await play(motion, host, port, transport="tcp" if args.tcp else "udp", rate_hz=args.rate,
                          loops=None if args.loops == 0 else args.loops, on_reply=force_log,
                          re_engage=args.re_engage)

    async def main(stop) -> int:
        finished, sent = await until_stopped(send(), stop)
        print((f"sent {sent} packets of motion {motion.name!r}" if finished else
               f"stopped playing motion {motion.name!r}")
              + (f"; {force_log.rows} force replies recorded to {force_log.path}" if force_log else ""))
        return 0

    try:
        if connector is not None:  # started last: whatever stops us from here on stops it too
            host, port = connector.start()
        return run_service(main)
    finally:
        if force_log is not None:
            force_log.close()
        if connector is not None:
            connector.stop()


# --- camera ------------------------------------------------------------------------------
def _add_camera(devices) -> None:
    p = devices.add_parser(
        "camera", help="render the mock D435 lab scene to an RGB-D recording",
        description="Render the mock camera's lab scene (the eight instruments on a table, seen from the "
                    "camera on the tool) into a recording directory (docs/perception.md: recording format), "
                    "with ground truth. `serve` can replay it ([camera] source = \"recording\").")
    p.add_argument("--out", required=True, help="recording directory to create")
    p.add_argument("--frames", type=int, default=30, help="number of frames (default 30)")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate of the timestamps (default 30)")
    p.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    p.add_argument("--width", type=int, default=848)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--sweep-m", type=float, default=0.0,
                   help="move the camera sideways by this much (sine, one period over the recording)")
    p.add_argument("--markers", action="store_true", help="paint the centrifuge tube's marker colours")
    p.add_argument("--preview", help="also write the first frame's colour|depth side by side to this PNG")
    p.set_defaults(func=_run_camera)


def _run_camera(args) -> int:
    from grasplook.errors import UsageError
    from grasplook.mocks.camera.record import render_recording

    if args.frames < 1:
        raise UsageError("--frames must be at least 1")
    if args.fps <= 0:
        raise UsageError("--fps must be positive")
    render_recording(args.out, frames=args.frames, fps=args.fps, seed=args.seed, width=args.width,
                     height=args.height, sweep_m=args.sweep_m, markers=args.markers, preview=args.preview)
    print(f"wrote {args.frames} frames to {args.out}")
    return 0
