"""``grasplook export lerobot SESSION... --out DIR``. Only argparse at module level.

``grasplook export`` itself is the model export (vision/training/cli.py: ``--checkpoint``);
this adds ``lerobot`` as a format under it (trials/cli.py attaches it).
"""

from __future__ import annotations

import argparse


def add_format(formats) -> None:
    p = formats.add_parser(
        "lerobot", help="recorded sessions -> a LeRobot v3.0 dataset (docs/datasets.md)",
        description="Export recorded sessions (a .mcap file, a session directory, or a directory of sessions) to "
                    "one LeRobot dataset, format v3.0: parquet rows resampled onto a fixed fps grid, one mp4 per "
                    "camera. Columns, frames and units: docs/datasets.md.")
    p.add_argument("sessions", nargs="+", metavar="SESSION", help="session .mcap file or directory")
    p.add_argument("--out", required=True, metavar="DIR", help="dataset directory to create (must not exist)")
    p.add_argument("--fps", type=int, default=30, help="rows per second (integer, as lerobot needs; default 30)")
    p.add_argument("--cameras", metavar="ID,ID", help="cameras to include (default: every camera all sessions "
                   "recorded); '' for none")
    p.add_argument("--episodes", choices=("trials", "engaged", "session"), default="trials",
                   help="one episode per trial (default), per engage … release, or per session")
    p.add_argument("--task", metavar="TEXT", help="task text of every episode (default: the trial's note, or "
                   "'teleoperated reach and grasp')")
    p.add_argument("--repo-id", default="local/grasplook", metavar="NAME",
                   help="dataset name, e.g. my-lab/ur3-pick (used by --push-to-hub)")
    p.add_argument("--max-gap-ms", type=float, default=100.0, metavar="N",
                   help="a stream (robot state, a camera) with samples further apart than this inside an episode "
                        "is a gap (default 100)")
    p.add_argument("--on-gap", choices=("refuse", "split"), default="refuse",
                   help="at a gap: stop with where it is (default), or split the episode there")
    p.add_argument("--successful-only", action="store_true", help="leave out trials whose outcome is not success "
                   "(default: keep them, flagged in the episode metadata)")
    p.add_argument("--allow-truncated", action="store_true",
                   help="export a damaged (cut-off) recording up to the damage instead of stopping")
    p.add_argument("--vcodec", choices=("h264", "av1"), default="h264",
                   help="video codec (default h264: decodes everywhere; av1: smaller, needs a recent FFmpeg)")
    p.add_argument("--push-to-hub", action="store_true", help="upload the dataset as --repo-id (huggingface_hub, "
                   "logged in)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_export_lerobot)


def _options(args: argparse.Namespace):
    from grasplook.errors import UsageError
    from grasplook.trials.lerobot.export import ExportOptions
    from grasplook.video.settings import CAMERA_ID

    if not 1 <= args.fps <= 1000:
        raise UsageError(f"--fps {args.fps}: must be an integer 1 … 1000")
    if not args.max_gap_ms > 0:
        raise UsageError(f"--max-gap-ms {args.max_gap_ms:g}: must be > 0")
    if args.max_gap_ms < 1000.0 / args.fps:
        raise UsageError(f"--max-gap-ms {args.max_gap_ms:g}: below one grid step at --fps {args.fps} "
                         f"({1000.0 / args.fps:.1f} ms); every stream would have gaps")
    cameras = None
    if args.cameras is not None:
        cameras = tuple(c.strip() for c in args.cameras.split(",") if c.strip())
        bad = [c for c in cameras if not CAMERA_ID.match(c)]
        if bad:
            raise UsageError(f"--cameras: {', '.join(map(repr, bad))} is not a camera id")
    if args.push_to_hub and "/" not in args.repo_id:
        raise UsageError(f"--repo-id {args.repo_id!r}: --push-to-hub needs OWNER/NAME")
    return ExportOptions(fps=args.fps, cameras=cameras, episodes=args.episodes, task=args.task,
                         repo_id=args.repo_id, max_gap_ms=args.max_gap_ms, on_gap=args.on_gap,
                         successful_only=args.successful_only, allow_truncated=args.allow_truncated,
                         vcodec=args.vcodec)


def _export_lerobot(args: argparse.Namespace) -> int:
    from pathlib import Path

    from grasplook.errors import UsageError

    for session in args.sessions:
        if not Path(session).exists():
            raise UsageError(f"SESSION {session}: no such file or directory")
    options = _options(args)
    try:
        import av  # noqa: F401
        import pyarrow  # noqa: F401
    except ImportError as exc:
        from grasplook.errors import GraspLookError

        raise GraspLookError(f"export lerobot needs {exc.name}: pip install 'grasplook[lerobot]'") from None
    from tqdm import tqdm

    from grasplook.trials.lerobot.export import export_lerobot

    bar = tqdm(total=0, unit="frame", disable=args.quiet, desc="export", dynamic_ncols=True)

    def on_total(n: int) -> None:
        bar.total = n
        bar.refresh()

    try:
        summary = export_lerobot(args.sessions, args.out, options, on_total=on_total, on_rows=bar.update)
    finally:
        bar.close()
    cameras = ", ".join(summary.cameras) or "none"
    speed = summary.duration_s / 60 / (summary.elapsed_s / 60) if summary.elapsed_s > 0 else float("inf")
    print(f"wrote {summary.out}: {summary.episodes} episodes, {summary.frames} frames, "
          f"{summary.duration_s:.1f} s at {summary.fps} fps from {summary.sessions} session(s); "
          f"cameras: {cameras}; tasks: {len(summary.tasks)}; {summary.elapsed_s:.1f} s "
          f"({speed:.1f} min of recording per min)")
    for note in summary.skipped:
        print(f"note: {note}")
    if args.push_to_hub:
        from grasplook.trials.lerobot.hub import push_to_hub

        print(f"uploaded: {push_to_hub(summary.out, args.repo_id)}")
    return 0
