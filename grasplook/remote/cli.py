"""`grasplook remote gateway`: the WebRTC gateway on its own, beside a running daemon (docs/remote.md)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_commands(subparsers) -> None:
    remote = subparsers.add_parser("remote", help="reach the cell from elsewhere (WebRTC gateway)",
                                   description="The cell over WebRTC: docs/remote.md.")
    commands = remote.add_subparsers(dest="remote_command", metavar="COMMAND")
    gateway = commands.add_parser(
        "gateway", help="run the WebRTC gateway beside a daemon",
        description="Take WHIP offers (POST /webrtc) on [remote] host:port over HTTPS and move each peer's data "
                    "channels to the daemon's loopback endpoints. Needs security.control_token and [twin] tls_cert.")
    gateway.add_argument("--config", type=Path, default=None, help="configuration file (as for serve)")
    gateway.add_argument("--daemon-ready-file", type=Path, default=None,
                         help="the daemon's --ready-file: its twin URL and haptic UDP address (default: the config's)")
    gateway.add_argument("--ready-file", type=Path, default=None,
                         help="write {\"whip_url\": ...} here once listening (for scripts and tests)")
    gateway.set_defaults(func=_gateway)
    connect = commands.add_parser(
        "connect", help="a haptic device's end of the link: a local UDP port over WebRTC to the cell",
        description="Offer a peer connection to the cell's gateway (WHIP) and carry the datagrams sent to a local "
                    "UDP port on the `haptic` channel, the replies back: point `haptic-bridge --udp` or `mock haptic` "
                    "at it (both also start one themselves with --webrtc).")
    connect.add_argument("whip_url", metavar="WHIP_URL", help="the cell's offer URL, https://HOST:PORT/webrtc")
    secret = connect.add_mutually_exclusive_group(required=True)
    secret.add_argument("--token", default=None, help="the cell's control token")
    secret.add_argument("--token-file", type=Path, default=None, help="read the control token from this file")
    connect.add_argument("--cafile", default=None, help="the cell's certificate, pinned (a self-signed cell)")
    connect.add_argument("--listen", default="127.0.0.1:5005", metavar="HOST:PORT",
                         help="the local UDP port the device sends to (default 127.0.0.1:5005; port 0: any free)")
    connect.add_argument("--ice-servers", default=None, metavar="JSON",
                         help='STUN/TURN servers, e.g. \'[{"urls": ["turn:turn.example.org:3478"], "username": "u", '
                              '"credential": "c"}]\'')
    connect.add_argument("--relay-only", action="store_true", help="use TURN relay candidates only")
    connect.add_argument("--ready-file", type=Path, default=None,
                         help="write {\"udp\": \"HOST:PORT\"} here once connected (for scripts and tests)")
    connect.set_defaults(func=_connect)


def _connect(args: argparse.Namespace) -> int:
    from grasplook.errors import UsageError
    from grasplook.remote.connect import Endpoint, checked_link, run_connect

    whip_url, token = checked_link(args.whip_url, args.token, args.token_file)
    host, _, port = args.listen.rpartition(":")
    if not host or not port.isdigit() or int(port) > 65535:
        raise UsageError(f"--listen: expected HOST:PORT, got {args.listen!r}")
    try:
        ice = tuple(json.loads(args.ice_servers)) if args.ice_servers else ()
    except ValueError as exc:
        raise UsageError(f"--ice-servers: not JSON: {exc}") from None
    if args.relay_only and not ice:
        raise UsageError("--relay-only: needs --ice-servers with a TURN server")
    endpoint = Endpoint(whip_url, token, args.cafile, ice, args.relay_only)
    return run_connect(endpoint, host=host, port=int(port), ready_file=args.ready_file)


def _gateway(args: argparse.Namespace) -> int:
    from grasplook.config import load_settings
    from grasplook.errors import ConfigError
    from grasplook.remote.service import daemon_address, run_gateway

    settings = load_settings(args.config)
    if not settings.security.control_token or not settings.twin.tls:
        raise ConfigError("remote", "the remote path needs security.control_token and [twin] tls_cert / tls_key")
    ready = json.loads(args.daemon_ready_file.read_text()) if args.daemon_ready_file else None
    address = daemon_address(settings, ready)
    return run_gateway(settings, address, ready_file=args.ready_file)
