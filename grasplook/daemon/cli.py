"""`grasplook serve`: the teleoperation daemon."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_commands(subparsers) -> None:
    parser = subparsers.add_parser(
        "serve", help="run the teleoperation daemon",
        description="Run the GraspLook daemon: haptic input, control loop, robot driver, twin websocket.")
    parser.add_argument("--config", type=Path, default=None,
                        help="configuration file (default: the repository's config.toml)")
    parser.add_argument("--mock", action="store_true",
                        help="also start the mock robot, gripper and camera and point the server at them")
    parser.add_argument("--ready-file", type=Path, default=None,
                        help="write the bound endpoints as JSON to this file once serving (for scripts and tests)")
    parser.set_defaults(func=_serve)


def _serve(args: argparse.Namespace) -> int:
    import asyncio
    import logging

    from grasplook import logs
    from grasplook.config import load_settings
    from grasplook.daemon.serving import serve
    from grasplook.doctor.runner import log_fast_checks

    settings = load_settings(args.config)
    logs.configure(settings.logging.level, settings.logging.format)
    log_fast_checks(settings, logging.getLogger("grasplook.daemon"))  # this PC and the network edge, in ms
    try:
        import uvloop
    except ImportError:  # Windows: the standard loop
        return asyncio.run(serve(settings, mock=args.mock, ready_file=args.ready_file, config_path=args.config))
    return uvloop.run(serve(settings, mock=args.mock, ready_file=args.ready_file, config_path=args.config))
