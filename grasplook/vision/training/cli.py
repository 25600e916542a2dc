"""``grasplook dataset generate`` / ``scene``, ``train``, ``evaluate``, ``export``.

Only argparse at module level: torch, cv2 and pycocotools load inside the handlers.
"""

from __future__ import annotations

import argparse


def add_commands(subparsers) -> None:
    ds = subparsers.add_parser("dataset", help="training datasets (COCO format): cut-and-paste composites, "
                                               "mock-camera frames")
    ds_sub = ds.add_subparsers(dest="dataset_command", metavar="ACTION")
    gen = ds_sub.add_parser("generate", help="generate images and COCO annotations")
    _add_dataset_arguments(gen, "images", 8000, "640x480", 0.75,
                           "number of images (default 8000: 6000 train / 2000 test)")
    gen.add_argument("--cutouts", help="folder of RGBA PNG cut-outs, one subfolder per class name")
    gen.add_argument("--backgrounds", help="folder of background photos (.jpg/.png)")
    gen.add_argument("--cutouts-per-class", type=int, default=30, help="procedural cut-outs per class (default 30)")
    gen.set_defaults(func=_dataset_generate)
    sc = ds_sub.add_parser("scene", help="mock-camera frames of the lab scene with their ground truth",
                           description="Frames the mock camera renders of the lab scene (scene seeds 1000 and up, "
                                       "cameras around the arm's home view), as COCO instances in the layout of "
                                       "`dataset generate`; train on both with --data A --data B.")
    _add_dataset_arguments(sc, "frames", 2000, "848x480", 1.0, "number of frames (default 2000)")
    sc.add_argument("--frames-per-scene", type=int, default=4, help="frames of each scene layout (default 4)")
    sc.set_defaults(func=_dataset_scene)
    ds.set_defaults(func=lambda args: (ds.print_help(), 2)[1])

    tr = subparsers.add_parser("train", help="train Mask R-CNN on a COCO dataset")
    from grasplook.vision.training.train import add_arguments

    add_arguments(tr)
    tr.set_defaults(func=_train)

    ev = subparsers.add_parser("evaluate", help="COCO AP/AP50/AP75/APm and TP/FP/FN per class (Table I)")
    ev.add_argument("--data", required=True, help="dataset folder")
    ev.add_argument("--weights", required=True, help="inference weights file (or a training checkpoint)")
    ev.add_argument("--out", help="folder for table.md / table.csv / metrics.json (default: print only)")
    ev.add_argument("--split", default="test", help="train or test (default test)")
    ev.add_argument("--score-threshold", type=float, default=0.5,
                    help="minimum score of detections counted as TP/FP (default 0.5); AP uses all")
    ev.add_argument("--mask-threshold", type=float, default=None,
                    help="mask probability above which a pixel is the instance's "
                         "(default: the weights file's, 0.5 for a checkpoint)")
    ev.add_argument("--mask-sweep", metavar="T1,T2,...",
                    help="also score mask AP at these mask thresholds (same detections), "
                         "to choose the one export stores")
    ev.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="a test-time setting (repeatable): rpn_pre_nms_top_n_test, rpn_post_nms_top_n_test, "
                         "box_detections_per_img, box_score_thresh, box_nms_thresh (default: the file's)")
    ev.add_argument("--max-images", type=int, help="evaluate only the first N images")
    ev.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    ev.add_argument("--device", default=None, help="cpu or cuda (default: cuda if available)")
    ev.add_argument("--quiet", action="store_true", help="no progress bar")
    ev.set_defaults(func=_evaluate)

    ex = subparsers.add_parser("export", help="training checkpoint -> inference weights file; "
                                              "`export lerobot`: sessions -> a LeRobot dataset",
                               description="With --checkpoint: a training checkpoint -> an inference weights file. "
                                           "With a FORMAT (lerobot): recorded sessions -> a dataset.")
    ex.add_argument("--checkpoint", help="checkpoint.pt from `grasplook train` (required for the model export)")
    ex.add_argument("--out", help="weights file to write, e.g. grasplook/data/models/cpu_mobilenet.pt")
    ex.add_argument("--float32", action="store_true", help="keep float32 tensors (default float16, half the size)")
    ex.add_argument("--score-threshold", type=float, default=0.5,
                    help="suggested detection threshold stored in the file")
    ex.add_argument("--mask-threshold", type=float, default=0.5,
                    help="mask probability above which a pixel is the instance's, stored in the file "
                         "(default 0.5; choose it with `evaluate --mask-sweep` on a held-out set)")
    ex.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="a test-time setting (repeatable): rpn_pre_nms_top_n_test, rpn_post_nms_top_n_test, "
                         "box_detections_per_img, box_score_thresh, box_nms_thresh, stored in the file "
                         "(default: the checkpoint's; try them first with `evaluate --set`)")
    ex.set_defaults(func=_export)


def _add_dataset_arguments(p, unit: str, images: int, size: str, train_fraction: float, images_help: str) -> None:
    p.add_argument("--out", required=True, help="output folder (re-run to resume)")
    p.add_argument("--images", type=int, default=images, help=images_help)
    p.add_argument("--seed", type=int, default=0, help=f"random seed (same seed, same {unit})")
    p.add_argument("--size", default=size, help=f"{unit[:-1]} size WIDTHxHEIGHT (default {size})")
    p.add_argument("--train-fraction", type=float, default=train_fraction,
                   help=f"share of {unit} in train (default {train_fraction})")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _parse_size(text: str) -> tuple[int, int]:
    from grasplook.errors import UsageError

    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--size: expected WIDTHxHEIGHT, got {text!r}") from None
    if w < 32 or h < 32:
        raise UsageError(f"--size: {text} is too small (minimum 32x32)")
    return w, h


def _check_common(args: argparse.Namespace) -> None:
    from grasplook.errors import UsageError

    if args.images <= 0:
        raise UsageError(f"--images: must be positive, got {args.images}")
    if not 0.0 <= args.train_fraction <= 1.0:
        raise UsageError(f"--train-fraction: must be within 0..1, got {args.train_fraction}")
    if args.workers <= 0:
        raise UsageError(f"--workers: must be positive, got {args.workers}")


def _run_generate(args: argparse.Namespace, params) -> int:
    import time

    from grasplook.vision.training.dataset import generate

    t0 = time.monotonic()
    counts = generate(args.out, params, workers=args.workers, progress=not args.quiet)
    dt = time.monotonic() - t0
    rate = counts["generated"] / dt if dt > 0 else 0.0
    print(f"{args.out}: {counts['train']} train + {counts['test']} test images "
          f"({counts['generated']} generated now, {rate:.1f} images/s)")
    return 0


def _dataset_scene(args: argparse.Namespace) -> int:
    from grasplook.errors import UsageError

    _check_common(args)
    if args.frames_per_scene <= 0:
        raise UsageError(f"--frames-per-scene: must be positive, got {args.frames_per_scene}")
    w, h = _parse_size(args.size)
    from grasplook.mocks.camera.dataset import SceneFrameParams

    return _run_generate(args, SceneFrameParams(images=args.images, seed=args.seed, width=w, height=h,
                                                train_fraction=args.train_fraction,
                                                frames_per_scene=args.frames_per_scene))


def _dataset_generate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from grasplook.errors import UsageError

    _check_common(args)
    if args.cutouts_per_class <= 0:
        raise UsageError(f"--cutouts-per-class: must be positive, got {args.cutouts_per_class}")
    for opt in ("cutouts", "backgrounds"):
        p = getattr(args, opt)
        if p and not Path(p).is_dir():
            raise UsageError(f"--{opt}: {p} is not a directory")
    w, h = _parse_size(args.size)
    from grasplook.vision.training.dataset import DatasetParams

    params = DatasetParams(images=args.images, seed=args.seed, width=w, height=h,
                           train_fraction=args.train_fraction, cutouts_per_class=args.cutouts_per_class,
                           cutouts_dir=str(Path(args.cutouts).resolve()) if args.cutouts else None,
                           backgrounds_dir=str(Path(args.backgrounds).resolve()) if args.backgrounds else None)
    return _run_generate(args, params)


def _train(args: argparse.Namespace) -> int:
    from grasplook.vision.training.train import main

    return main(args)


def _evaluate(args: argparse.Namespace) -> int:
    from grasplook.vision.training.evaluate import main

    return main(args)


def _export(args: argparse.Namespace) -> int:
    from pathlib import Path

    from grasplook.errors import UsageError

    if args.checkpoint is None or args.out is None:
        raise UsageError("export: the model export needs --checkpoint and --out; "
                         "to export sessions as a dataset: grasplook export lerobot SESSION... --out DIR")
    from grasplook.vision.training.inference_settings import check_mask_threshold, parse_inference_settings
    from grasplook.vision.weights import export_checkpoint

    mask_threshold = check_mask_threshold(args.mask_threshold, "--mask-threshold")
    settings = parse_inference_settings(args.set)
    doc = export_checkpoint(args.checkpoint, args.out, half=not args.float32, score_threshold=args.score_threshold,
                            mask_threshold=mask_threshold, inference_settings=settings)
    size_mb = Path(args.out).stat().st_size / 1e6
    print(f"{args.out}: {doc['arch']} ({doc['preset']}), {doc['trained']['iterations']} iterations, "
          f"masks at > {doc['mask_threshold']:g}, {size_mb:.1f} MB")
    return 0
