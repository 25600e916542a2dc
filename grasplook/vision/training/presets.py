"""Training presets: the resolved configuration a checkpoint stores.

- ``paper``: ResNet-101-FPN, 10 000 iterations, lr 0.002, 4 images per batch, SGD with
  momentum 0.9 and linear warm-up (the paper's settings; steps and warm-up length are
  detectron2's defaults scaled to 10k iterations), torchvision's 800/1333 input size.
- ``resnet50``: the same schedule with ResNet-50-FPN.
- ``cpu-base``: MobileNetV3-Large-FPN (C3-C5) with slim heads (128-channel FPN, 512-d box
  head, 128-channel mask head), inputs resized to 256x341, fewer proposals; 750 iterations
  from scratch, step decay, horizontal flips only (the first detector GraspLook shipped;
  about 40 minutes on one torch thread of a busy 2-core machine).
- ``cpu``: the same network with anchors matched to the instruments' pixel sizes, trained
  from a ``cpu-base`` model (``--init-weights``) with warm-up + cosine decay, scale jitter
  (inputs 224..288), horizontal/vertical flips, colour jitter and blur (``augment.py``).
- ``tiny``: a few iterations on 64-pixel inputs, for tests.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class TrainConfig:
    arch: str = "mobilenet_v3_fpn"
    preset: str = "cpu"
    iterations: int = 750
    batch_size: int = 4
    lr: float = 0.02
    momentum: float = 0.9
    weight_decay: float = 1e-4
    warmup_iters: int = 100
    warmup_factor: float = 0.001
    lr_schedule: str = "step"                  # "step" (lr_steps, gamma) or "cosine"
    lr_steps: tuple[float, ...] = (0.7, 0.9)   # fractions of iterations
    gamma: float = 0.1
    min_lr_frac: float = 0.01                  # cosine: final lr as a fraction of lr
    clip_grad_norm: float | None = 10.0
    pretrained_backbone: bool = False
    # model
    min_size: int = 256
    max_size: int = 342
    fpn_channels: int = 128
    box_head_dim: int = 512
    mask_head_dim: int = 128
    anchor_sizes: tuple[int, ...] = (16, 32, 64, 128, 256)
    aspect_ratios: tuple[float, ...] = (0.33, 1.0, 3.0)
    mask_fine_level: bool = False              # mobilenet: masks pooled from an added stride-4 level
    rpn_pre_nms_top_n_train: int = 600
    rpn_post_nms_top_n_train: int = 300
    rpn_pre_nms_top_n_test: int = 300
    rpn_post_nms_top_n_test: int = 100
    box_batch_size_per_image: int = 128
    box_detections_per_img: int = 30
    box_score_thresh: float = 0.05
    # run
    seed: int = 0
    hflip_prob: float = 0.5
    vflip_prob: float = 0.0
    colour_jitter: float = 0.0    # brightness/contrast/saturation factors in 1 +- this
    blur_prob: float = 0.0
    blur_sigma: tuple[float, float] = (0.5, 1.8)   # pixels of the dataset image
    train_min_sizes: tuple[int, ...] = ()          # scale jitter: input sizes drawn per image
    checkpoint_every: int = 100
    log_every: int = 10
    amp: bool = True              # mixed precision: float16 + GradScaler on CUDA; off on CPU
    amp_dtype: str = "auto"       # auto (float16 on CUDA) | float16 | bfloat16 (also on CPU)
    torch_threads: int = 1
    max_minutes: float | None = None
    extra: dict = field(default_factory=dict)

    def model_kwargs(self) -> dict:
        """Keyword arguments for ``models.build_model`` besides arch and num_classes."""
        return {
            "pretrained_backbone": self.pretrained_backbone, "fpn_channels": self.fpn_channels,
            "box_head_dim": self.box_head_dim, "mask_head_dim": self.mask_head_dim,
            "anchor_sizes": tuple(self.anchor_sizes), "aspect_ratios": tuple(self.aspect_ratios),
            "mask_fine_level": self.mask_fine_level,
            "min_size": self.min_size, "max_size": self.max_size,
            "rpn_pre_nms_top_n_train": self.rpn_pre_nms_top_n_train,
            "rpn_post_nms_top_n_train": self.rpn_post_nms_top_n_train,
            "rpn_pre_nms_top_n_test": self.rpn_pre_nms_top_n_test,
            "rpn_post_nms_top_n_test": self.rpn_post_nms_top_n_test,
            "box_batch_size_per_image": self.box_batch_size_per_image,
            "box_detections_per_img": self.box_detections_per_img,
            "box_score_thresh": self.box_score_thresh,
        }

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        names = {f.name: f for f in dataclasses.fields(cls)}
        kw: dict[str, Any] = {}
        for k, v in d.items():
            if k not in names:
                raise KeyError(k)
            kw[k] = tuple(v) if isinstance(v, list) else v
        return cls(**kw)


_RESNET: dict[str, Any] = dict(iterations=10_000, batch_size=4, lr=0.002, warmup_iters=250, lr_steps=(0.75,),
               min_size=800, max_size=1333, fpn_channels=256, box_head_dim=1024, mask_head_dim=256,
               anchor_sizes=(32, 64, 128, 256, 512), aspect_ratios=(0.5, 1.0, 2.0),
               rpn_pre_nms_top_n_train=2000, rpn_post_nms_top_n_train=2000,
               rpn_pre_nms_top_n_test=1000, rpn_post_nms_top_n_test=1000,
               box_batch_size_per_image=512, box_detections_per_img=100, checkpoint_every=1000,
               log_every=20, clip_grad_norm=None)

# The shipped CPU detector's recipe: fine-tuning of a ``cpu-base`` model (``--init-weights``)
# (about 2 epochs of 3500 images), see docs/vision-training.md. Anchors span the instruments' box sizes at
# the 256-pixel input (sqrt(w*h) 2nd..98th percentile 12..121 px, micro tube median 15 px);
# inputs 224..288 px drawn per image (scale jitter), evaluated at 256. 0.75x the cpu-base anchors,
# so that the fine-tuned RPN starts close to what it learnt. At test time the RPN keeps 1000 proposals
# a level before NMS and 300 after (cpu-base: 300 / 100): with ~8 instruments a frame, the fewer
# proposals lost the small ones (mask AP50 66.4 -> 71.3 on the held-out 60, same weights; 1.3x the
# time in `evaluate`, 1.02x in the perception runtime, which kept 300 after NMS already).
_CPU: dict[str, Any] = dict(iterations=1800, lr=0.02, warmup_iters=50, lr_schedule="cosine", min_lr_frac=0.01,
            anchor_sizes=(12, 24, 48, 96, 192), max_size=384, train_min_sizes=(224, 256, 288),
            hflip_prob=0.5, vflip_prob=0.5, colour_jitter=0.3, blur_prob=0.3,
            rpn_pre_nms_top_n_test=1000, rpn_post_nms_top_n_test=300,
            checkpoint_every=50)

PRESETS: dict[str, TrainConfig] = {
    "paper": TrainConfig(arch="resnet101_fpn", preset="paper", **_RESNET),
    "resnet50": TrainConfig(arch="resnet50_fpn", preset="resnet50", **_RESNET),
    "cpu-base": TrainConfig(preset="cpu-base"),
    "cpu": TrainConfig(**_CPU),
    "tiny": TrainConfig(preset="tiny", iterations=6, batch_size=2, lr=0.01, warmup_iters=2,
                        min_size=64, max_size=96, fpn_channels=16, box_head_dim=32, mask_head_dim=16,
                        rpn_pre_nms_top_n_train=100, rpn_post_nms_top_n_train=50,
                        rpn_pre_nms_top_n_test=50, rpn_post_nms_top_n_test=20,
                        box_batch_size_per_image=32, checkpoint_every=3, log_every=1),
}


def get_preset(name: str) -> TrainConfig:
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(name) from None


def parse_assignments(items, flag: str) -> dict[str, str]:
    """``["KEY=VALUE", ...]`` (a repeatable ``--set``) -> {KEY: VALUE}, both stripped, split at the
    first ``=``; a UsageError naming *flag* for an item without one."""
    from grasplook.errors import UsageError

    pairs = {}
    for item in items or ():
        if "=" not in item:
            raise UsageError(f"{flag}: expected KEY=VALUE, got {item!r}")
        key, value = item.split("=", 1)
        pairs[key.strip()] = value.strip()
    return pairs


def apply_overrides(cfg: TrainConfig, overrides: dict) -> TrainConfig:
    """A copy of *cfg* with *overrides* (field -> value, values parsed to the field's type)."""
    fields = {f.name: f for f in dataclasses.fields(TrainConfig)}
    kw = {}
    for k, v in overrides.items():
        if k not in fields or k == "extra":
            raise KeyError(k)
        current = getattr(cfg, k)
        if isinstance(v, str):
            v = _parse(v, current)
            if k == "train_min_sizes":
                v = tuple(int(x) for x in v)
        kw[k] = v
    return dataclasses.replace(cfg, **kw)


def _parse(text: str, current):
    if isinstance(current, bool):
        if text.lower() in ("1", "true", "yes", "on"):
            return True
        if text.lower() in ("0", "false", "no", "off"):
            return False
        raise ValueError(f"expected true/false, got {text!r}")
    if isinstance(current, int):
        return int(text)
    if isinstance(current, float) or current is None:
        return None if text.lower() == "none" else float(text)
    if isinstance(current, tuple):
        items = [t for t in text.replace(" ", "").split(",") if t]
        kind = type(current[0]) if current else float
        return tuple(kind(t) for t in items)
    return text
