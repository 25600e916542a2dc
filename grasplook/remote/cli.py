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
