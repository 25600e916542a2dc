"""`grasplook calibrate board | hand-eye`. Only argparse at module level."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_commands(subparsers) -> None:
    parser = subparsers.add_parser("calibrate", help="camera calibration: print the board, hand-eye",
                                   description="Camera calibration (docs/perception.md, 'Calibrating the camera').")
    sub = parser.add_subparsers(dest="calibrate_command", metavar="WHAT", required=True)

    board = sub.add_parser("board", help="write the ChArUco board to print (PNG or PDF, true scale)",
                           description="Write the [calibration.board] ChArUco board as a PNG or PDF at true scale.")
    board.add_argument("--out", type=Path, required=True, help="file to write: .png or .pdf")
    board.add_argument("--dpi", type=int, default=300, help="print resolution recorded in the file (default 300)")
    board.add_argument("--config", type=Path, default=None, help="configuration file (default: config.toml)")
    board.set_defaults(func=_board)

    he = sub.add_parser(
        "hand-eye", help="measure camera.cam2flange: the arm views the board from many poses",
        description="Eye-in-hand calibration: the arm visits generated (or given) poses slowly, only while the "
                    "haptic engage button is held, the camera pictures the ChArUco board on the table, and "
                    "cv2.calibrateHandEye gives cam2flange. Exit 1 with the reason when it cannot be trusted.")
    he.add_argument("--config", type=Path, default=None, help="configuration file (default: config.toml)")
    he.add_argument("--mock", action="store_true",
                    help="run against the mock robot and mock camera (board on the table, camera mounted at "
                         "[camera.mock] true_cam2flange) with a mock operator holding the dead-man")
    he.add_argument("--poses", type=Path, default=None,
                    help='joint targets to visit, JSON {"q_rad": [[6 angles], ...]} (default: generated)')
    he.add_argument("--out", type=Path, default=None, help="write the [camera] cam2flange TOML snippet here")
    he.add_argument("--print", dest="print_snippet", action="store_true", help="print the TOML snippet")
    he.add_argument("--intrinsics", action="store_true",
                    help="also check the camera's factory intrinsics against the board (reprojection error)")
    he.set_defaults(func=_hand_eye)


def _board(args: argparse.Namespace) -> int:
    from grasplook.calibration.board import board_size_m, write_board
    from grasplook.config import load_settings
    from grasplook.errors import UsageError

    if not 72 <= args.dpi <= 1200:
        raise UsageError("--dpi must be between 72 and 1200")
    settings = load_settings(args.config)
    b = settings.calibration.board
    try:
        w, h = write_board(b, args.out, args.dpi)
    except ValueError as exc:
        raise UsageError(f"--out: {exc}") from None
    w_m, h_m = board_size_m(b)
    print(f"wrote {args.out}: {b.squares_x}x{b.squares_y} squares of {1e3 * b.square_m:g} mm, markers "
          f"{1e3 * b.marker_m:g} mm ({b.dictionary}), {1e3 * w_m:g}x{1e3 * h_m:g} mm plus margin, {w}x{h} px at "
          f"{args.dpi} dpi. Print at 100 % (no 'fit to page') and measure a square: set "
          "[calibration.board] square_m to what you measure.")
    return 0


def _hand_eye(args: argparse.Namespace) -> int:
    import asyncio

    from grasplook import logs
    from grasplook.config import load_settings

    settings = load_settings(args.config)
    logs.configure(settings.logging.level, settings.logging.format)
    return asyncio.run(_run_hand_eye(settings, args))


async def _run_hand_eye(settings, args) -> int:
    from grasplook.calibration.report import snippet, summary

    report, truth = await run_hand_eye(settings, mock=args.mock, poses_file=args.poses,
                                       with_intrinsics=args.intrinsics)
    print(summary(report, truth))
    text = snippet(report)
    if args.out is not None:
        args.out.write_text(text, encoding="utf-8")
        print(f"wrote {args.out}")
    if args.print_snippet:
        print(text, end="")
    return 0


def make_deadman(settings):
    """The `[calibration] deadman` the settings name (not started)."""
    from grasplook.calibration.deadman import HapticDeadMan, TwinDeadMan

    cal = settings.calibration
    if cal.deadman == "haptic":
        return HapticDeadMan(settings.haptic, cal.deadman_timeout_s)
    import uuid

    from grasplook.calibration.session import workspace_of
    from grasplook.kinematics import get_model
    from grasplook.twin.views import build_hello

    model = get_model(settings.robot.model)
    session_id = uuid.uuid4().hex

    def hello(authorized: bool) -> dict:
        return build_hello(session_id=session_id, model=model, tcp2flange_m=settings.robot.tcp2flange_m,
                           twin_hz=settings.twin.rate_hz, control_hz=float(model.rtde_rate_hz),
                           workspace=workspace_of(settings), token_required=bool(settings.security.control_token),
                           authorized=authorized, server="grasplook calibrate hand-eye")
    return TwinDeadMan(settings.twin, settings.security, cal.deadman_timeout_s, hello)


async def run_hand_eye(settings, *, mock: bool, poses_file=None, with_intrinsics: bool = False):
    """(Report, true cam2flange or None): the calibration against the real or mock devices."""
    from grasplook.calibration.session import calibrate
    from grasplook.kinematics import pose_to_transform

    def prompt(text: str) -> None:
        print(text, flush=True)

    if not mock:
        from grasplook.daemon.sources import make_frame_source

        deadman = make_deadman(settings)
        await deadman.start()
        try:
            print(f"dead-man: {deadman.where}", flush=True)
            report = await calibrate(settings, lambda pose_at: make_frame_source(settings.camera, pose_at),
                                     deadman, poses_file=poses_file, with_intrinsics=with_intrinsics,
                                     on_prompt=prompt)
        finally:
            await deadman.close()
        return report, None

    from grasplook.calibration.mock_rig import MockRig

    async with MockRig(settings) as rig:
        s = rig.settings
        deadman = make_deadman(s)
        await deadman.start()
        rig.start_operator(deadman)
        try:
            report = await calibrate(s, rig.source_factory, deadman, poses_file=poses_file,
                                     with_intrinsics=with_intrinsics, on_prompt=lambda text: None)
        finally:
            await deadman.close()
    m = s.camera.mock
    return report, pose_to_transform(m.true_cam2flange if m.true_cam2flange is not None else s.camera.cam2flange)
