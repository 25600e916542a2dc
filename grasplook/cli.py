"""The `grasplook` console script.

Each feature registers its subcommands from a small module that imports only
argparse at module level; the heavy work (torch, cv2, the daemon) is imported
inside the handler, so `grasplook --help` and `grasplook serve` never import torch.

A command module exposes ``add_commands(subparsers)`` and sets ``func`` on each
parser it adds; ``func(args)`` returns the exit status.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import NoReturn

from grasplook.errors import ConfigError, GraspLookError, UsageError

# Order is the order in `grasplook --help`.
COMMAND_MODULES = (
    "grasplook.doctor.cli",        # doctor (before serve: the first command on a new cell)
    "grasplook.daemon.cli",        # serve
    "grasplook.daemon.service",    # service unit
    "grasplook.mocks.cli",          # mock robot|gripper|haptic|camera
    "grasplook.vision.training.cli",        # dataset, train, evaluate, export
    "grasplook.trials.cli",        # analyze, replay
    "grasplook.calibration.cli",   # calibrate board|hand-eye
    "grasplook.integrations.cli",  # haptic-bridge, foxglove
    "grasplook.twin.tls",          # tls make-cert
    "grasplook.remote.cli",        # remote gateway
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # argparse's own exit code is already 2
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="grasplook", description="GraspLook teleoperation server")
    parser.add_argument("--version", action="version", version=_version())
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if not name.startswith(exc.name or "\0"):  # a missing dependency, not a feature not built yet
                raise
            continue
        module.add_commands(subparsers)
    return parser


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("grasplook")
    except PackageNotFoundError:
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ConfigError, UsageError) as exc:
        print(f"grasplook: {exc}", file=sys.stderr)
        return 2
    except GraspLookError as exc:
        print(f"grasplook: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
