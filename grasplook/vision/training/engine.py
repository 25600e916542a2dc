"""The training loop: data, one iteration, checkpoints, resume, logging.

Exact resume: the images of iteration *i* are a pure function of (seed, i) (an epoch
permutation from ``default_rng([seed, epoch])``), and the torch RNG (RPN/ROI sampling)
is re-seeded from (seed, i) before each iteration; the model, optimizer, scheduler and
AMP-scaler state are in the checkpoint. So training 0..N in one go and 0..k, stop,
resume k..N give the same losses and parameters (on the same device and thread count).

Distributed: under ``torchrun`` (WORLD_SIZE > 1) each rank takes its slice of every
global batch and the model is wrapped in DistributedDataParallel; the single-process
path is the same code with world size 1. Only rank 0 logs and writes checkpoints.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Callable, cast

import numpy as np
import torch

from grasplook.vision.errors import TrainingError
from grasplook.vision.training.augment import augment
from grasplook.vision.training.presets import TrainConfig

CHECKPOINT = "checkpoint.pt"
LOG = "log.jsonl"


class CocoInstances(torch.utils.data.Dataset):
    """A COCO instance-segmentation split as (image tensor, target dict) pairs."""

    def __init__(self, ann_file, image_root, class_names=None) -> None:
        import contextlib
        import io

        from pycocotools.coco import COCO

        with contextlib.redirect_stdout(io.StringIO()):  # pycocotools prints progress
            self.coco = COCO(str(ann_file))
        self.root = Path(image_root)
        self.ids = sorted(self.coco.getImgIds())
        cats = sorted(self.coco.getCatIds())
        names = [self.coco.loadCats(c)[0]["name"] for c in cats]
        if class_names is not None and list(class_names) != names:
            raise TrainingError(f"{ann_file}: categories {names} differ from {list(class_names)}")
        self.class_names = tuple(names)
        self.cat_to_label = {c: i + 1 for i, c in enumerate(cats)}

    def __len__(self) -> int:
        return len(self.ids)

    def load_image(self, image_id: int) -> np.ndarray:
        import cv2

        info = self.coco.loadImgs(image_id)[0]
        path = self.root / info["file_name"]
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise TrainingError(f"cannot read image {path}")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

    def __getitem__(self, idx: int):
        image_id = self.ids[idx]
        img = self.load_image(image_id)
        h, w = img.shape[:2]
        anns = [a for a in self.coco.loadAnns(self.coco.getAnnIds(imgIds=image_id)) if not a.get("iscrowd", 0)]
        masks = np.zeros((len(anns), h, w), np.uint8)
        boxes = np.zeros((len(anns), 4), np.float32)
        for i, a in enumerate(anns):
            masks[i] = self.coco.annToMask(a)
            x, y, bw, bh = a["bbox"]
            boxes[i] = (x, y, x + bw, y + bh)
        target = {
            "boxes": torch.from_numpy(boxes).reshape(-1, 4),
            "labels": torch.tensor([self.cat_to_label[a["category_id"]] for a in anns], dtype=torch.int64),
            "masks": torch.from_numpy(masks),
            "image_id": image_id,
        }
        image = torch.from_numpy(img).permute(2, 0, 1).float().div_(255.0)
        return image, target


class ConcatInstances(torch.utils.data.ConcatDataset):
    """Several COCO splits as one dataset (the same classes in the same order)."""

    def __init__(self, parts: list[CocoInstances]) -> None:
        super().__init__(parts)
        self.class_names = parts[0].class_names


def batch_indices(iteration: int, batch_size: int, n: int, seed: int) -> list[int]:
    """Dataset indices of global batch *iteration*: consecutive slices of per-epoch permutations."""
    out = []
    start = iteration * batch_size
    for pos in range(start, start + batch_size):
        epoch, k = divmod(pos, n)
        perm = _perm(seed, epoch, n)
        out.append(int(perm[k]))
    return out


_PERM_CACHE: dict = {}


def _perm(seed: int, epoch: int, n: int) -> np.ndarray:
    key = (seed, epoch, n)
    if key not in _PERM_CACHE:
        _PERM_CACHE.clear()
        _PERM_CACHE[key] = np.random.default_rng([seed, epoch]).permutation(n)
    return _PERM_CACHE[key]


def make_optimizer(model: torch.nn.Module, cfg: TrainConfig):
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.SGD(params, lr=cfg.lr, momentum=cfg.momentum, weight_decay=cfg.weight_decay)
    steps = sorted(int(round(f * cfg.iterations)) for f in cfg.lr_steps)

    if cfg.lr_schedule not in ("step", "cosine"):
        raise TrainingError(f"lr_schedule: expected step or cosine, got {cfg.lr_schedule!r}")

    def factor(it: int) -> float:  # linear warm-up, then step (detectron2 WarmupMultiStepLR) or cosine decay
        if cfg.lr_schedule == "cosine":
            t = min(1.0, it / max(1, cfg.iterations))
            f = cfg.min_lr_frac + (1 - cfg.min_lr_frac) * 0.5 * (1 + math.cos(math.pi * t))
        else:
            f = cfg.gamma ** sum(it >= s for s in steps)
        if it < cfg.warmup_iters:
            alpha = it / max(1, cfg.warmup_iters)
            f *= cfg.warmup_factor * (1 - alpha) + alpha
        return f

    sched = torch.optim.lr_scheduler.LambdaLR(opt, factor)
    return opt, sched


def amp_settings(cfg: TrainConfig, device) -> tuple[bool, "torch.dtype | None", bool]:
    """(autocast on, its dtype, GradScaler needed) for *cfg* on *device*.

    CUDA with ``amp``: float16 and a gradient scaler (``amp_dtype`` may pick bfloat16, which
    needs no scaler). CPU: off unless ``amp_dtype`` is bfloat16 (how the mixed-precision
    path is exercised without a GPU; float16 autocast is not offered on CPU).
    """
    device = torch.device(device)
    if not cfg.amp:
        return False, None, False
    if cfg.amp_dtype not in ("auto", "float16", "bfloat16"):
        raise TrainingError(f"amp_dtype: expected auto, float16 or bfloat16, got {cfg.amp_dtype!r}")
    if device.type == "cuda":
        dtype = torch.bfloat16 if cfg.amp_dtype == "bfloat16" else torch.float16
        return True, dtype, dtype == torch.float16
    if cfg.amp_dtype == "bfloat16":
        return True, torch.bfloat16, False
    return False, None, False


def dist_info() -> tuple[int, int, int]:
    """(rank, world_size, local_rank) from torchrun's environment; (0, 1, 0) otherwise."""
    return int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1)), int(os.environ.get("LOCAL_RANK", 0))


def save_checkpoint(path: Path, model, optimizer, scheduler, scaler, iteration: int, cfg: TrainConfig,
                    class_names, extra: dict | None = None) -> None:
    core = model.module if hasattr(model, "module") else model
    state = {
        "model": core.state_dict(), "optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(),
        "scaler": scaler.state_dict() if scaler is not None else None, "iteration": iteration,
        "config": cfg.to_dict(), "class_names": list(class_names), **(extra or {}),
    }
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


def load_checkpoint(path) -> dict:
    try:
        return torch.load(str(path), map_location="cpu", weights_only=True)
    except FileNotFoundError:
        from grasplook.vision.errors import WeightsError

        raise WeightsError(f"{path}: no such checkpoint") from None


def train(model, dataset: "CocoInstances | ConcatInstances", cfg: TrainConfig, out_dir, *, device="cpu",
          resume: dict | None = None, stop_at: int | None = None, progress: bool = True, extra_meta: dict | None = None,
          evaluator: Callable[..., dict] | None = None, eval_every: int = 0) -> dict:
    """Train *model* on *dataset* for ``cfg.iterations`` (or until *stop_at* / ``cfg.max_minutes``).

    With *evaluator* (a ``curve.HeldOutCurve``), every *eval_every* iterations and at the end
    the model is checkpointed and handed over in eval mode at its test input size:
    ``evaluator(model, iteration, checkpoint_path)``. Evaluation draws no random numbers, so
    the run trains exactly as without it.

    Returns {"iteration", "losses" (per-iteration total loss list of this run), "stopped", "curve"}.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rank, world, _ = dist_info()
    device = torch.device(device)
    model.to(device)
    optimizer, scheduler = make_optimizer(model, cfg)
    use_amp, amp_dtype, need_scaler = amp_settings(cfg, device)
    scaler = torch.amp.GradScaler("cuda") if need_scaler else None
    start = 0
    if resume is not None:
        core = model.module if hasattr(model, "module") else model
        core.load_state_dict(resume["model"])
        optimizer.load_state_dict(resume["optimizer"])
        scheduler.load_state_dict(resume["scheduler"])
        if scaler is not None and resume.get("scaler"):
            scaler.load_state_dict(resume["scaler"])
        start = int(resume["iteration"])
    train_model = model
    if world > 1:
        train_model = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None)
    train_model.train()
    core = model.module if hasattr(model, "module") else model
    test_sizes = core.transform.min_size
    if cfg.train_min_sizes:  # scale jitter: the resize draws one of these per image
        core.transform.min_size = tuple(int(v) for v in cfg.train_min_sizes)
    end = cfg.iterations if stop_at is None else min(stop_at, cfg.iterations)
    log_path = out / LOG
    t0 = time.monotonic()
    losses: list[float] = []
    stopped = "done"
    curve: list[dict] = []
    bar = None
    if progress and rank == 0:
        from tqdm import tqdm

        bar = tqdm(total=cfg.iterations, initial=start, unit="it", desc="train", dynamic_ncols=True)
    it = start
    while it < end:
        idx = batch_indices(it, cfg.batch_size, len(dataset), cfg.seed)[rank::world]
        torch.manual_seed(cfg.seed * 1_000_003 + it)
        images, targets = [], []
        for slot, i in enumerate(idx):
            img, tgt = dataset[i]
            img, tgt = augment(img, tgt, np.random.default_rng([cfg.seed, it, 7, rank, slot]), cfg)
            images.append(img.to(device))
            targets.append({k: (v.to(device) if torch.is_tensor(v) else v) for k, v in tgt.items()})
        tic = time.monotonic()
        with torch.autocast(device_type=device.type, dtype=amp_dtype, enabled=use_amp):
            loss_dict = train_model(images, targets)
            loss = cast(torch.Tensor, sum(loss_dict.values()))
        loss_value = float(loss.detach())
        if not math.isfinite(loss_value):
            raise TrainingError(f"iteration {it}: loss is {loss_value} "
                                f"({ {k: float(v.detach()) for k, v in loss_dict.items()} })")
        optimizer.zero_grad(set_to_none=True)
        if scaler is not None:
            scaler.scale(loss).backward()
            if cfg.clip_grad_norm:
                scaler.unscale_(optimizer)
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.clip_grad_norm)
            scaler.step(optimizer)
            scaler.update()
        else:
            loss.backward()
            if cfg.clip_grad_norm:  # from scratch, early iterations can spike
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.clip_grad_norm)
            optimizer.step()
        lr = optimizer.param_groups[0]["lr"]
        scheduler.step()
        it += 1
        losses.append(loss_value)
        if rank == 0:
            if it % cfg.log_every == 0 or it == end:
                rec = {"iteration": it, "lr": lr, "loss": loss_value, "time_s": round(time.monotonic() - tic, 3),
                       **{k: round(float(v.detach()), 5) for k, v in loss_dict.items()}}
                with open(log_path, "a") as f:
                    f.write(json.dumps(rec) + "\n")
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{loss_value:.3f}", lr=f"{lr:.2g}")
            evaluate_now = evaluator is not None and eval_every > 0 and (it % eval_every == 0 or it == end)
            if it % cfg.checkpoint_every == 0 or it == end or evaluate_now:
                save_checkpoint(out / CHECKPOINT, model, optimizer, scheduler, scaler, it, cfg,
                                dataset.class_names, extra_meta)
            if evaluate_now:
                assert evaluator is not None
                core.transform.min_size = test_sizes
                core.eval()
                rec = evaluator(core, it, out / CHECKPOINT)
                train_model.train()
                if cfg.train_min_sizes:
                    core.transform.min_size = tuple(int(v) for v in cfg.train_min_sizes)
                curve.append(rec)
                if bar is not None:
                    best = " - best so far" if rec["best"] else ""
                    bar.write(f"iteration {it}: held-out mask AP50 {rec['mask_AP50']:.1f}, box AP50 "
                              f"{rec['box_AP50']:.1f} ({rec['images']} images){best}")
        if cfg.max_minutes is not None and (time.monotonic() - t0) > cfg.max_minutes * 60 and it < end:
            stopped = "time"
            if rank == 0:
                save_checkpoint(out / CHECKPOINT, model, optimizer, scheduler, scaler, it, cfg,
                                dataset.class_names, extra_meta)
            break
    if bar is not None:
        bar.close()
    core.transform.min_size = test_sizes
    if it < cfg.iterations and stopped == "done":
        stopped = "stop_at"
    return {"iteration": it, "losses": losses, "stopped": stopped, "curve": curve}


def plot_losses(log_path, png_path) -> None:
    """Loss curves from the JSONL log to a PNG (matplotlib, headless)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    recs = [json.loads(line) for line in Path(log_path).read_text().splitlines() if line.strip()]
    if not recs:
        return
    its = [r["iteration"] for r in recs]
    fig, ax = plt.subplots(figsize=(7, 4))
    for key in ("loss", "loss_classifier", "loss_box_reg", "loss_mask", "loss_objectness", "loss_rpn_box_reg"):
        if key in recs[0]:
            ax.plot(its, [r[key] for r in recs], label=key, lw=1.5 if key == "loss" else 0.8)
    ax.set_xlabel("iteration")
    ax.set_ylabel("loss")
    ax.set_yscale("log")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(png_path, dpi=100)
    plt.close(fig)
