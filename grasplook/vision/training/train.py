"""``grasplook train``: argument handling plus ``main(args)`` (torchvision references style).

Writes into ``--out``: ``checkpoint.pt`` (model, optimizer, scheduler, scaler, iteration,
resolved config, class names), ``log.jsonl`` (losses every ``log_every`` iterations),
``config.json``, ``loss.png`` and, when training completes or stops on its time budget,
``model.pt`` (inference weights, see ``grasplook/vision/weights.py``); with ``--eval-data``, ``curve.jsonl``,
``curve.png`` and ``best.pt`` (the held-out curve, see ``curve.py``). Re-running with the same ``--out``
resumes from its checkpoint. Multi-GPU: ``torchrun --nproc-per-node N -m grasplook train ...``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from grasplook.errors import UsageError


def resolve_config(args):
    from grasplook.vision.training.presets import PRESETS, apply_overrides, parse_assignments

    if args.preset not in PRESETS:
        raise UsageError(f"--preset: unknown preset {args.preset!r}; expected one of {', '.join(PRESETS)}")
    overrides: dict = parse_assignments(args.set, "--set")
    for name in ("iterations", "batch_size", "lr", "seed", "max_minutes"):
        v = getattr(args, name, None)
        if v is not None:
            overrides[name] = v
    if getattr(args, "pretrained_backbone", False):
        overrides["pretrained_backbone"] = True
    if getattr(args, "threads", None) is not None:
        overrides["torch_threads"] = args.threads
    try:
        cfg = apply_overrides(PRESETS[args.preset], overrides)
    except KeyError as exc:
        raise UsageError(f"--set: unknown training option {exc.args[0]!r}") from None
    except ValueError as exc:
        raise UsageError(f"--set: {exc}") from None
    if cfg.iterations <= 0 or cfg.batch_size <= 0 or cfg.lr <= 0:
        raise UsageError("--iterations, --batch-size and --lr must be positive")
    return cfg


def main(args) -> int:
    import torch

    from grasplook.vision.errors import TrainingError
    from grasplook.vision.models import build_model
    from grasplook.vision.training import engine
    from grasplook.vision.training.dataset import annotation_file

    cfg = resolve_config(args)
    if args.eval_data and (args.eval_every <= 0 or args.eval_images <= 0):
        raise UsageError(f"--eval-every ({args.eval_every}) and --eval-images ({args.eval_images}) must be positive")
    if args.eval_data and not Path(args.eval_data).is_dir():
        raise UsageError(f"--eval-data: {args.eval_data} is not a directory")
    folders = [Path(d) for d in ([args.data] if isinstance(args.data, (str, Path)) else args.data)]
    for data in folders:
        if not data.is_dir():
            raise UsageError(f"--data: {data} is not a directory")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rank, world, local_rank = engine.dist_info()
    if args.device:
        device = args.device
    else:
        device = f"cuda:{local_rank}" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise UsageError(f"--device {device}: no CUDA device is available (torch {torch.__version__}); "
                         "use --device cpu")
    if world > 1:
        torch.distributed.init_process_group("nccl" if device.startswith("cuda") else "gloo")
        if device.startswith("cuda"):
            torch.cuda.set_device(local_rank)
    torch.set_num_threads(max(1, cfg.torch_threads))
    resume = None
    ckpt_path = Path(args.resume) if args.resume else out / engine.CHECKPOINT
    if ckpt_path.exists():
        resume = engine.load_checkpoint(ckpt_path)
        saved = resume["config"]
        if saved.get("arch") != cfg.arch:
            raise TrainingError(f"{ckpt_path}: checkpoint is {saved.get('arch')}, preset wants {cfg.arch}")
        if rank == 0:
            print(f"resuming from {ckpt_path} at iteration {resume['iteration']}")
    elif args.resume:
        raise UsageError(f"--resume: {ckpt_path} does not exist")
    parts = [engine.CocoInstances(annotation_file(folders[0], "train"), folders[0])]
    parts += [engine.CocoInstances(annotation_file(d, "train"), d, class_names=parts[0].class_names)
              for d in folders[1:]]
    dataset = parts[0] if len(parts) == 1 else engine.ConcatInstances(parts)
    if cfg.batch_size % world:
        raise UsageError(f"--batch-size {cfg.batch_size} is not divisible by the {world} processes")
    torch.manual_seed(cfg.seed)
    model = build_model(cfg.arch, len(dataset.class_names) + 1, **cfg.model_kwargs())
    if args.init_weights:
        from grasplook.vision.weights import load_weights_into

        load_weights_into(model, args.init_weights)
    if rank == 0:
        (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2))
    meta = {"dataset": " + ".join(str(d) for d in folders), "train_images": len(dataset)}
    evaluator = None
    if args.eval_data and rank == 0:
        from grasplook.vision.training.curve import HeldOutCurve

        held_out = engine.CocoInstances(annotation_file(Path(args.eval_data), "test"), Path(args.eval_data))
        if list(held_out.class_names) != list(dataset.class_names):
            raise UsageError(f"--eval-data: classes {list(held_out.class_names)} differ from the training "
                             f"data's {list(dataset.class_names)}")
        evaluator = HeldOutCurve(held_out, out, max_images=args.eval_images, device=device)
    if rank == 0:
        amp_on, amp_dtype, _ = engine.amp_settings(cfg, device)
        print(f"training {cfg.preset} ({cfg.arch}) on {device}, mixed precision "
              f"{str(amp_dtype).replace('torch.', '') if amp_on else 'off'}, {len(dataset)} images")
    t0 = time.monotonic()
    result = engine.train(model, dataset, cfg, out, device=device, resume=resume, stop_at=args.stop_at,
                          progress=not args.quiet, extra_meta=meta, evaluator=evaluator, eval_every=args.eval_every)
    wall = time.monotonic() - t0
    if rank == 0:
        engine.plot_losses(out / engine.LOG, out / "loss.png")
        if evaluator is not None:
            from grasplook.vision.training.curve import CURVE, plot_curve

            plot_curve(out / CURVE, out / "curve.png")
        from grasplook.vision.weights import export_checkpoint

        export_checkpoint(out / engine.CHECKPOINT, out / "model.pt")
        done = result["iteration"] - (resume["iteration"] if resume else 0)
        print(f"trained {done} iterations in {wall:.0f} s ({done / max(wall, 1e-9):.3f} it/s), "
              f"at iteration {result['iteration']}/{cfg.iterations} ({result['stopped']}); "
              f"weights: {out / 'model.pt'}")
    if world > 1:
        torch.distributed.destroy_process_group()
    return 0


def add_arguments(p) -> None:
    p.add_argument("--data", required=True, action="append",
                   help="dataset folder (from `grasplook dataset generate` or `dataset scene`); repeat to train "
                        "on several at once, each image drawn alike")
    p.add_argument("--out", required=True, help="run folder: checkpoint, logs, model.pt")
    p.add_argument("--preset", default="cpu", help="paper | resnet50 | cpu | cpu-base | tiny (default: cpu)")
    p.add_argument("--iterations", type=int, help="override the preset's iteration count")
    p.add_argument("--batch-size", type=int, help="images per iteration (all processes together)")
    p.add_argument("--lr", type=float, help="base learning rate")
    p.add_argument("--seed", type=int, help="data order and sampling seed")
    p.add_argument("--max-minutes", type=float, help="stop (with a checkpoint) after this much wall time")
    p.add_argument("--threads", type=int, help="torch CPU threads (default 1)")
    p.add_argument("--device", help="cpu, cuda, cuda:1 ... (default: cuda if available)")
    p.add_argument("--pretrained-backbone", action="store_true",
                   help="start from torchvision's ImageNet backbone weights (downloads them)")
    p.add_argument("--init-weights", help="start from an inference weights file or checkpoint (fine-tuning)")
    p.add_argument("--resume", help="checkpoint to resume from (default: OUT/checkpoint.pt if present)")
    p.add_argument("--stop-at", type=int, help="stop at this iteration (the schedule still spans --iterations)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override any preset field (repeatable)")
    p.add_argument("--eval-data", help="a dataset folder whose test split is the held-out set for the curve "
                   "(mask AP50 every --eval-every iterations into OUT/curve.jsonl; the best in OUT/best.pt)")
    p.add_argument("--eval-every", type=int, default=300, help="iterations between held-out evaluations (300)")
    p.add_argument("--eval-images", type=int, default=60, help="held-out images per evaluation (60)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
