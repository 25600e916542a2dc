"""`grasplook doctor`: read-only bring-up checks of the robot, gripper, haptic input, cameras, PC
and network edge. Exit 0 all ok, 1 any warn, 2 any fail (a config that does not load is a fail)."""

from __future__ import annotations

import argparse
from pathlib import Path

from grasplook.doctor.result import SECTIONS


def add_commands(subparsers) -> None:
    parser = subparsers.add_parser(
        "doctor", help="check the robot, gripper, haptic device, cameras and PC before anything moves",
        description="Read-only bring-up checks, in the order a lab brings a cell up: each ok / warn / fail with "
                    "what to do. Nothing is moved or powered. Exit status 0 all ok, 1 any warn, 2 any fail.")
    parser.add_argument("--config", type=Path, default=None,
                        help="configuration file (default: the repository's config.toml)")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout (for scripts)")
    parser.add_argument("--skip", default="", metavar="SECTION,...",
                        help=f"sections not to check: {', '.join(SECTIONS)}")
    parser.add_argument("--listen-s", type=float, default=1.0, help="how long to listen for haptic packets (s)")
    parser.add_argument("--stall-s", type=float, default=3.0, help="how long to watch for host stalls (s)")
    parser.add_argument("--timeout-s", type=float, default=2.0, help="how long each device may take to answer (s)")
    parser.set_defaults(func=_doctor)


def _doctor(args: argparse.Namespace) -> int:
    import asyncio
    import logging
    import sys
    import time

    from grasplook.config import load_settings
    from grasplook.doctor.result import exit_status, fail, to_json, to_text
    from grasplook.doctor.runner import run_checks
    from grasplook.errors import ConfigError, UsageError

    skip = tuple(part.strip() for part in args.skip.split(",") if part.strip())
    unknown = [name for name in skip if name not in SECTIONS]
    if unknown:
        raise UsageError(f"--skip: unknown section {unknown[0]!r} (sections: {', '.join(SECTIONS)})")
    # The report says what the devices said; their clients' own warnings (a host stall the
    # monitor saw, a refused connection) would only repeat it on stderr.
    logging.getLogger("grasplook").setLevel(logging.ERROR)
    started = time.monotonic()
    try:
        settings = load_settings(args.config)
    except ConfigError as exc:
        checks = [fail("config.load", str(exc), "fix the configuration; the other checks need it")]
    else:
        checks = asyncio.run(run_checks(settings, skip=skip, timeout_s=args.timeout_s, listen_s=args.listen_s,
                                        stall_s=args.stall_s))
    duration_s = time.monotonic() - started
    print(to_json(checks, duration_s) if args.json else to_text(checks, duration_s), file=sys.stdout, flush=True)
    return exit_status(checks)
