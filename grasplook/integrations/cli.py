"""`grasplook haptic-bridge` and `grasplook foxglove`. Only argparse is imported here."""

from __future__ import annotations

import argparse


def _host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host or "127.0.0.1", int(port)


def _button(text: str) -> int | None:
    if text.lower() in ("none", "-", ""):
        return None
    if not text.isdigit() or int(text) > 31:
        raise argparse.ArgumentTypeError(f"expected a device button index 0..31 or 'none', got {text!r}")
    return int(text)


def add_commands(subparsers) -> None:
    haptic = subparsers.add_parser(
        "haptic-bridge", help="send a Force Dimension Omega.7 as haptic packets (needs the haptic extra)",
        description="Read a Force Dimension Omega.7 (forcedimension-core bindings) and send GraspLook haptic "
                    "packets (docs/protocol.md, v1) at the device's rate and apply the server's force replies. "
                    "Packet button bits: 0 engage (dead-man), 1 trial toggle, 2 scale up, 3 scale down.")
    target = haptic.add_mutually_exclusive_group()
    target.add_argument("--udp", type=_host_port, metavar="HOST:PORT", default=None,
                        help="send UDP datagrams here (default 127.0.0.1:5005)")
    target.add_argument("--tcp", type=_host_port, metavar="HOST:PORT", default=None,
                        help="send a length-prefixed TCP stream here instead (e.g. 127.0.0.1:5006)")
    target.add_argument("--webrtc", default=None, metavar="WHIP_URL",
                        help="reach a cell elsewhere over WebRTC (https://HOST:PORT/webrtc, docs/remote.md); "
                             "with --token or --token-file")
    haptic.add_argument("--token", default=None, help="--webrtc: the cell's control token")
    haptic.add_argument("--token-file", default=None, metavar="FILE", help="--webrtc: read the token from FILE")
    haptic.add_argument("--cafile", default=None, metavar="FILE", help="--webrtc: the cell's certificate, pinned")
    haptic.add_argument("--device", type=int, default=None, metavar="INDEX",
                        help="device index when several are connected (default: the first)")
    haptic.add_argument("--rate", type=float, default=None, metavar="HZ",
                        help="packets per second (default: the device's refresh rate, at most --max-rate)")
    haptic.add_argument("--max-rate", type=float, default=1000.0, metavar="HZ",
                        help="upper bound on the packet rate (default 1000)")
    haptic.add_argument("--gripper-open-m", type=float, default=0.025, metavar="M",
                        help="gripper gap read with the gripper fully open, metres (default 0.025)")
    haptic.add_argument("--gripper-closed-m", type=float, default=0.0, metavar="M",
                        help="gripper gap read with the gripper fully closed, metres (default 0.0)")
    haptic.add_argument("--engage-button", type=_button, default=0, metavar="N",
                        help="device button held to engage (dead-man), or 'none' (default 0)")
    haptic.add_argument("--trial-button", type=_button, default=None, metavar="N",
                        help="device button that toggles trial start/stop (default none)")
    haptic.add_argument("--scale-up-button", type=_button, default=None, metavar="N",
                        help="device button for scale up (default none)")
    haptic.add_argument("--scale-down-button", type=_button, default=None, metavar="N",
                        help="device button for scale down (default none)")
    haptic.add_argument("--no-gravity-compensation", action="store_true",
                        help="leave the device's forces off (the handle then drops when released)")
    haptic.add_argument("--no-force-feedback", action="store_true",
                        help="ignore the server's force replies (gravity compensation only)")
    haptic.add_argument("--max-force", type=float, default=10.0, metavar="N",
                        help="cap on the applied handle force, newtons, below the Omega.7's 12 (default 10)")
    haptic.add_argument("--max-gripper-force", type=float, default=5.0, metavar="N",
                        help="cap on the applied gripper force, newtons (default 5)")
    haptic.add_argument("--reply-timeout", type=int, default=50, metavar="PACKETS",
                        help="zero the replies' force when none has arrived for this many cycles (default 50)")
    haptic.add_argument("--count", type=int, default=None, metavar="N",
                        help="stop after N packets (default: run until Ctrl-C)")
    haptic.add_argument("--config", default=None, metavar="FILE",
                        help="read [force_feedback] passivity from this config file")
    haptic.add_argument("--passivity", choices=("off", "observer", "controller"), default=None,
                        help="passivity at the handle (docs/kinesthetic.md; default: the config's, else controller)")
    haptic.add_argument("--no-local-walls", action="store_true",
                        help="leave the walls to the server's replies instead of rendering them here (UDP)")
    haptic.add_argument("--health", type=_host_port, default=None, metavar="HOST:PORT",
                        help="serve GET /health (the bridge's status as JSON) here, e.g. 127.0.0.1:8770")
    haptic.add_argument("--csv", default=None, metavar="FILE", help="record one row per device cycle to FILE")
    sim = haptic.add_argument_group("simulated device (no hardware)")
    sim.add_argument("--simulate", action="store_true",
                     help="a simulated Omega.7 held by a simulated hand instead of the SDK (docs/kinesthetic.md)")
    sim.add_argument("--motion", choices=("floor", "wall", "grasp"), default=None,
                     help="what the simulated hand does (default floor)")
    sim.add_argument("--seconds", type=float, default=None, metavar="S",
                     help="stop after S seconds of simulation (default 5)")
    sim.add_argument("--hand", choices=("relaxed", "firm"), default="relaxed",
                     help="the simulated grip: relaxed 300 N/m 5 N·s/m, firm 300 N/m 15 N·s/m (default relaxed)")
    sim.add_argument("--left-handed", action="store_true", help="simulate a left-handed device")
    haptic.set_defaults(func=_run_haptic)

    fox = subparsers.add_parser(
        "foxglove", help="publish the twin over the Foxglove WebSocket protocol (needs the foxglove extra)",
        description="Connect to a GraspLook twin websocket and republish joint states, the tool pose, "
                    "objects and the camera over the Foxglove WebSocket protocol (foxglove.websocket.v1) "
                    "for the Foxglove app.")
    fox.add_argument("--twin", default="ws://127.0.0.1:8765/twin", metavar="URL",
                     help="twin websocket to read (default ws://127.0.0.1:8765/twin)")
    fox.add_argument("--host", default="127.0.0.1", help="Foxglove server address (default 127.0.0.1)")
    fox.add_argument("--port", type=int, default=8766, help="Foxglove server port; 0 = any free (default 8766)")
    fox.add_argument("--camera", action="store_true", help="also forward the camera JPEGs (/camera/image)")
    fox.add_argument("--mcap", default=None, metavar="FILE", help="also record what is published to this MCAP file")
    fox.set_defaults(func=_run_foxglove)


def _run_haptic(args: argparse.Namespace) -> int:
    from grasplook.errors import UsageError

    if args.rate is not None and not 1.0 <= args.rate <= 10000.0:
        raise UsageError("--rate: must be between 1 and 10000 packets per second")
    if not 1.0 <= args.max_rate <= 10000.0:
        raise UsageError("--max-rate: must be between 1 and 10000 packets per second")
    if not args.gripper_open_m > args.gripper_closed_m:
        raise UsageError("--gripper-open-m: must be larger than --gripper-closed-m")
    if not 0.0 <= args.max_force < 12.0:
        raise UsageError("--max-force: must be at least 0 and below the Omega.7's 12 N")
    if not 0.0 <= args.max_gripper_force < 12.0:
        raise UsageError("--max-gripper-force: must be at least 0 and below 12 N")
    if not 1 <= args.reply_timeout <= 1000:
        raise UsageError("--reply-timeout: must be 1..1000 packets")
    if args.count is not None and args.count < 1:
        raise UsageError("--count: must be at least 1")
    if not args.simulate:
        for name in ("motion", "seconds"):
            if getattr(args, name) is not None:
                raise UsageError(f"--{name}: only with --simulate")
        if args.left_handed:
            raise UsageError("--left-handed: only with --simulate (a real device reports its handedness)")
    if args.seconds is not None and not 0.0 < args.seconds <= 3600.0:
        raise UsageError("--seconds: must be more than 0 and at most 3600")
    passivity = args.passivity or _configured_passivity(args.config)
    connector = _webrtc_connector(args)
    if connector is None:
        transport, (host, port) = ("tcp", args.tcp) if args.tcp else ("udp", args.udp or ("127.0.0.1", 5005))
        return _stream(args, passivity, transport, host, port)
    try:  # a local UDP port that the link carries to the cell; whatever ends the stream stops it
        return _stream(args, passivity, "udp", *connector.start())
    finally:
        connector.stop()


def _stream(args: argparse.Namespace, passivity: str, transport: str, host: str, port: int) -> int:
    """The bridge from the device to HOST:PORT until --count, --seconds or SIGTERM."""
    import signal
    import threading

    from grasplook.errors import UsageError
    from grasplook.integrations.haptic_bridge import ButtonMap, HapticBridge, PacketSender

    device = _simulated_device(args) if args.simulate else _omega7(args)
    recorder = stream = health = None
    if args.csv:
        from grasplook.integrations.bridge_record import CycleRecorder

        try:
            stream = open(args.csv, "w", newline="")
        except OSError as exc:
            raise UsageError(f"--csv: cannot write {args.csv}: {exc.strerror}") from exc
        recorder = CycleRecorder(stream)
    bridge = HapticBridge(
        device, PacketSender(host, port, transport),
        buttons=ButtonMap(args.engage_button, args.trial_button, args.scale_up_button, args.scale_down_button),
        open_gap_m=args.gripper_open_m, closed_gap_m=args.gripper_closed_m, rate_hz=args.rate,
        max_rate_hz=args.max_rate, force_feedback=not args.no_force_feedback, max_force_n=args.max_force,
        max_gripper_force_n=args.max_gripper_force, reply_timeout_packets=args.reply_timeout,
        passivity=passivity, local_walls=not args.no_local_walls, on_cycle=recorder)
    if args.health:
        from grasplook.integrations.bridge_record import HealthServer

        try:
            health = HealthServer(bridge.status, *args.health)
        except OSError as exc:
            raise UsageError(f"--health: cannot listen on {args.health[0]}:{args.health[1]}: {exc.strerror}") from exc
        print(f"bridge health on http://{args.health[0]}:{health.port}/health", flush=True)
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    timer = None
    if args.simulate:
        timer = threading.Timer(args.seconds or 5.0, stop.set)
        timer.start()
    try:
        sent = bridge.run(stop, max_packets=args.count)
    finally:
        signal.signal(signal.SIGTERM, previous)
        if timer is not None:
            timer.cancel()
        if health is not None:
            health.close()
        if stream is not None:
            stream.close()
    energy = bridge.passivity.status()
    print(f"sent {sent} haptic packets from {bridge.device.name} to {host}:{port} over {transport} at "
          f"{bridge.rate_hz:.0f} Hz; {bridge.sender.received} force replies received, {bridge.sender.rejected} "
          f"rejected; passivity {passivity}: peak energy {max(energy['peak_energy_j']) * 1000:.2f} mJ, "
          f"dissipated {sum(energy['dissipated_j']) * 1000:.2f} mJ")
    if recorder is not None:
        print(f"{recorder.rows} cycles recorded to {args.csv}")
    return 0


def _webrtc_connector(args: argparse.Namespace):
    """`grasplook remote connect` as a child, for --webrtc (None without it); not started yet."""
    from grasplook.errors import UsageError

    if args.webrtc is None:
        if args.token or args.token_file:
            raise UsageError("--token: only with --webrtc")
        return None
    from grasplook.remote.connect import ConnectorProcess, checked_link

    return ConnectorProcess(*checked_link(args.webrtc, args.token, args.token_file), args.cafile)


def _configured_passivity(path: str | None) -> str:
    if path is None:
        return "controller"
    from grasplook.config import load_settings

    return load_settings(path).force_feedback.passivity


def _omega7(args: argparse.Namespace):
    from grasplook.integrations.haptic_bridge import Omega7

    return Omega7(device_index=args.device, gravity_compensation=not args.no_gravity_compensation)


def _simulated_device(args: argparse.Namespace):
    import time

    from grasplook.integrations.sim_device import HandParams, Motion, SimulatedHandle, SimulatedOmega7

    hand = HandParams.firm() if args.hand == "firm" else HandParams.relaxed()
    handle = SimulatedHandle(hand=hand, motion=Motion(args.motion or "floor"), left_handed=args.left_handed)
    return SimulatedOmega7(handle, time.monotonic, rate_hz=args.rate or 1000.0)


def _run_foxglove(args: argparse.Namespace) -> int:
    from grasplook.errors import UsageError
    from grasplook.integrations.foxglove_bridge import FoxgloveBridge
    from grasplook.runner import run_service, until_stopped

    if not 0 <= args.port < 65536:
        raise UsageError("--port: must be 0..65535")
    bridge = FoxgloveBridge(args.twin, host=args.host, port=args.port, camera=args.camera, mcap_path=args.mcap)

    async def main(stop) -> int:
        await until_stopped(bridge.run(), stop)
        return 0

    return run_service(main)
