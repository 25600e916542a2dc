"""The daemon as a systemd service: readiness notification and the unit file.

- :func:`notify` writes systemd's notification datagram ("READY=1", "STOPPING=1", ...) to the
  unix socket named by ``$NOTIFY_SOCKET`` (a path, or ``@name`` for the abstract namespace),
  as sd_notify(3) does; without that variable it does nothing. No libsystemd needed.
- ``grasplook service unit`` prints the shipped unit (grasplook/data/systemd/grasplook.service)
  filled in for this install: interpreter, configuration, user, real-time limit, CPUs.

docs/deployment.md explains each unit setting and how to install it.
"""

from __future__ import annotations

import argparse
import logging
import os
import shlex
import socket
import sys
from pathlib import Path

log = logging.getLogger(__name__)

NOTIFY_SOCKET_ENV = "NOTIFY_SOCKET"
UNIT_TEMPLATE = Path(__file__).resolve().parents[1] / "data" / "systemd" / "grasplook.service"
#: The longest our SIGTERM shutdown takes: robot stop acknowledged (2 s), tasks, perception
#: children (2 s each to exit), the recording's last flush, sockets.
SHUTDOWN_BOUND_S = 10
TIMEOUT_STOP_S = SHUTDOWN_BOUND_S + 5


def notify(*lines: str, environ=None) -> bool:
    """Send ``lines`` (e.g. "READY=1") as one datagram to $NOTIFY_SOCKET. True when sent;
    False when not running under systemd (no variable) or the socket refused (logged)."""
    address = (os.environ if environ is None else environ).get(NOTIFY_SOCKET_ENV)
    if not address or not hasattr(socket, "AF_UNIX"):
        return False
    if address[0] == "@":  # abstract namespace: a leading NUL byte instead of '@'
        target: str | bytes = "\0" + address[1:]
    elif address[0] == "/":
        target = address
    else:
        log.warning("ignoring %s=%r: neither a path nor an @abstract name", NOTIFY_SOCKET_ENV, address)
        return False
    message = "\n".join(lines).encode("utf-8")
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | getattr(socket, "SOCK_CLOEXEC", 0)) as sock:
            sock.sendto(message, target)
    except OSError as exc:
        log.warning("systemd notification %s to %s failed: %s", lines[0] if lines else "", address, exc)
        return False
    return True


def render_unit(*, python: str, config: Path | None, working_directory: Path, user: str | None,
                priority: int, cpus: list[int], nice: int = 0) -> str:
    """The unit text for these values (see the template's comments)."""
    command = [python, "-m", "grasplook", "serve"]
    if config is not None:
        command += ["--config", str(config)]
    return UNIT_TEMPLATE.read_text(encoding="utf-8").format(
        exec_start=shlex.join(command), working_directory=working_directory,
        user_line=f"User={user}\n" if user else "", priority=priority, rtprio=max(priority, 1),
        cpus=" ".join(map(str, cpus)), nice=nice, stop_bound_s=SHUTDOWN_BOUND_S, timeout_stop_s=TIMEOUT_STOP_S)


def add_commands(subparsers) -> None:
    parser = subparsers.add_parser("service", help="run the daemon as a systemd service",
                                   description="systemd integration (docs/deployment.md).")
    commands = parser.add_subparsers(dest="service_command", metavar="SUBCOMMAND")
    unit = commands.add_parser(
        "unit", help="print the systemd unit for this install",
        description="Print grasplook.service filled in for this install. Install it with: "
                    "grasplook service unit > /etc/systemd/system/grasplook.service && "
                    "systemctl daemon-reload && systemctl enable --now grasplook")
    unit.add_argument("--config", type=Path, default=None,
                      help="configuration file the service reads (default: the packaged config.toml)")
    unit.add_argument("--user", default=None, help="run as this user (default: root, systemd's default)")
    unit.add_argument("--working-directory", type=Path, default=None,
                      help="where relative paths (recordings) go (default: the current directory)")
    unit.add_argument("--nice", type=int, default=0, help="Nice= for everything but the control path (default 0)")
    unit.set_defaults(func=_print_unit)
    parser.set_defaults(func=lambda args: parser.print_help() or 2)


def _print_unit(args: argparse.Namespace) -> int:
    from grasplook.config import load_settings
    from grasplook.errors import UsageError

    if not -20 <= args.nice <= 19:
        raise UsageError(f"--nice: {args.nice} is not in -20..19")
    config = args.config.resolve() if args.config is not None else None
    settings = load_settings(config)
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else list(range(os.cpu_count() or 1))
    directory = (args.working_directory or Path.cwd()).resolve()
    print(render_unit(python=sys.executable, config=config, working_directory=directory, user=args.user,
                      priority=settings.daemon.realtime_priority, cpus=cpus, nice=args.nice), end="")
    return 0
