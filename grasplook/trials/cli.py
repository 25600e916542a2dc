"""`grasplook analyze`, `grasplook replay`, and `grasplook export lerobot`. Only argparse at module level.

`export` is the model export's command (vision/training/cli.py, registered before this module);
the dataset formats attach under it as `export FORMAT`."""

from __future__ import annotations

import argparse


def add_commands(subparsers) -> None:
    p = subparsers.add_parser(
        "analyze", help="trial metrics, the paper's tables and figures from recorded sessions",
        description="Read recorded sessions (a .mcap file, a session directory, or a directory of "
                    "sessions) and write Tables II and III (markdown + CSV), per-trial CSV, Fig. 7 "
                    "trajectories and, with --likert, the questionnaire summary and Fig. 8.")
    p.add_argument("sessions", nargs="+", metavar="SESSION", help="session .mcap file or directory")
    p.add_argument("--out", default="analysis", metavar="DIR", help="output directory (default: ./analysis)")
    p.add_argument("--likert", metavar="CSV", help="questionnaire answers, 7-point Likert (see docs/trials.md)")
    p.add_argument("--baseline", metavar="MODE", help="mode the others are compared against (default: the first)")
    p.add_argument("--grasp-threshold", type=float, default=0.5, metavar="F",
                   help="gripper command (closed fraction) whose upward crossing is the grasp (default 0.5)")
    p.add_argument("--no-figures", action="store_true", help="tables only")
    p.set_defaults(func=_analyze)

    r = subparsers.add_parser(
        "replay", help="play a recorded session back through a twin websocket",
        description="Serve a recorded session on ws://HOST:PORT/twin as the live server would "
                    "(hello, then state messages), at real speed or faster.")
    r.add_argument("session", metavar="SESSION", help="session .mcap file or directory")
    r.add_argument("--speed", type=float, default=1.0, metavar="X", help="playback speed factor (default 1)")
    r.add_argument("--port", type=int, default=8765, metavar="P", help="port (default 8765; 0 = any free)")
    r.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    r.add_argument("--rate", type=float, default=50.0, metavar="HZ",
                   help="state rate when states are rebuilt from robot samples (default 50)")
    r.add_argument("--loop", action="store_true", help="start again from the beginning when done")
    r.set_defaults(func=_replay)

    from grasplook.trials.lerobot.cli import add_format

    export = subparsers.choices.get("export")
    if export is None:  # the model export is not built: `export` holds the dataset formats only
        export = subparsers.add_parser("export", help="recorded sessions -> a dataset (export lerobot)")
    add_format(export.add_subparsers(dest="export_format", metavar="FORMAT", parser_class=type(export)))


def _existing(paths) -> None:
    from pathlib import Path

    from grasplook.errors import UsageError

    for path in paths:
        if not Path(path).exists():
            raise UsageError(f"SESSION {path}: no such file or directory")


def _analyze(args: argparse.Namespace) -> int:
    from pathlib import Path

    from grasplook.errors import UsageError

    _existing(args.sessions)
    if args.likert is not None and not Path(args.likert).is_file():
        raise UsageError(f"--likert {args.likert}: no such file")
    if not 0.0 < args.grasp_threshold <= 1.0:
        raise UsageError(f"--grasp-threshold {args.grasp_threshold}: must be within (0, 1]")
    from grasplook.trials.analysis import analyze
    from grasplook.trials.errors import UnknownModeError

    try:
        result = analyze(args.sessions, args.out, likert_csv=args.likert, baseline=args.baseline,
                         grasp_threshold=args.grasp_threshold, figures=not args.no_figures)
    except UnknownModeError as exc:
        raise UsageError(f"--baseline: {exc}") from exc
    print(result.report_markdown.split("\n### Per participant")[0].rstrip())
    for problem in result.problems:
        print(f"note: {problem}")
    print(f"\nwrote {len(result.outputs)} files to {args.out} (report: {Path(args.out) / 'report.md'})")
    return 0


def _replay(args: argparse.Namespace) -> int:
    from grasplook.errors import UsageError

    _existing([args.session])
    if not args.speed > 0:
        raise UsageError(f"--speed {args.speed}: must be > 0")
    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port {args.port}: must be 0 … 65535")
    if not args.rate > 0:
        raise UsageError(f"--rate {args.rate}: must be > 0")
    from grasplook.errors import ListenError
    from grasplook.runner import run_service
    from grasplook.twin.replay import ReplayServer

    async def main(stop) -> int:
        server = ReplayServer(args.session, host=args.host, port=args.port, speed=args.speed,
                              rate_hz=args.rate, loop=args.loop)
        try:
            await server.start()
        except OSError as exc:
            raise ListenError(f"replay: cannot listen on {args.host}:{args.port} (--port): "
                              f"{exc.strerror or exc}") from None
        try:
            duration = (server.states[-1][0] - server.states[0][0]) if server.states else 0.0
            print(f"replaying {server.recording.name}: {len(server.states)} states, {duration:.1f} s "
                  f"at {args.speed:g}x on {server.url} (Ctrl-C stops)", flush=True)
            await stop.wait()
        finally:
            await server.close()
        return 0

    return run_service(main)
