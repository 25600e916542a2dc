"""Mask R-CNN builders (torchvision) for the three backbones GraspLook trains.

``build_model(arch, num_classes, **model_kwargs)`` with ``arch`` one of ``ARCHS``:

- ``resnet101_fpn``: the paper's ResNet-101-FPN;
- ``resnet50_fpn``: torchvision's standard Mask R-CNN;
- ``mobilenet_v3_fpn``: MobileNetV3-Large with an FPN over its stride-8/16/32 stages
  (torchvision has no MobileNet Mask R-CNN; assembled here), for CPU training.
  ``mask_fine_level=True`` adds a stride-4 level that only the mask head pools from
  (``MaskLevelFPN``): thin instruments (a swab is a few pixels wide) get masks from
  features twice as fine, while the RPN and the box head keep the three levels.

Nothing is downloaded unless ``pretrained_backbone=True`` (torchvision's ImageNet
weights; needs network or a populated torch hub cache). From scratch, BatchNorm is
ordinary trainable ``nn.BatchNorm2d`` and every backbone layer trains (a frozen BN
with no pretrained statistics would be an identity, see vision.md).
"""

from __future__ import annotations

import functools
from typing import Any

import torch
from torch import nn
from torch.nn import functional as F

ARCHS = ("resnet101_fpn", "resnet50_fpn", "mobilenet_v3_fpn")


def build_model(arch: str, num_classes: int, *, pretrained_backbone: bool = False,
                fpn_channels: int = 256, box_head_dim: int = 1024, mask_head_dim: int = 256,
                anchor_sizes: tuple[int, ...] | None = None,
                aspect_ratios: tuple[float, ...] = (0.5, 1.0, 2.0), mask_fine_level: bool = False,
                **maskrcnn_kwargs: Any) -> nn.Module:
    """A torchvision ``MaskRCNN`` for *num_classes* (background included).

    ``maskrcnn_kwargs`` go to ``MaskRCNN`` (``min_size``, ``max_size``,
    ``box_score_thresh``, ``rpn_pre_nms_top_n_train``, ...).
    """
    from torchvision.models.detection import MaskRCNN
    from torchvision.models.detection.anchor_utils import AnchorGenerator
    from torchvision.models.detection.faster_rcnn import TwoMLPHead
    from torchvision.ops import misc as misc_ops

    if arch not in ARCHS:
        raise ValueError(f"unknown arch {arch!r}; expected one of {', '.join(ARCHS)}")
    if mask_fine_level and arch != "mobilenet_v3_fpn":
        raise ValueError(f"mask_fine_level is for mobilenet_v3_fpn; {arch}'s FPN has a stride-4 level already")
    norm = misc_ops.FrozenBatchNorm2d if pretrained_backbone else nn.BatchNorm2d
    trainable = 3 if pretrained_backbone else 5
    if arch.startswith("resnet"):
        from torchvision.models import ResNet50_Weights, ResNet101_Weights
        from torchvision.models.detection.backbone_utils import resnet_fpn_backbone

        name = arch.split("_")[0]
        weights = None
        if pretrained_backbone:
            weights = ResNet101_Weights.IMAGENET1K_V1 if name == "resnet101" else ResNet50_Weights.IMAGENET1K_V1
        backbone = resnet_fpn_backbone(backbone_name=name, weights=weights, norm_layer=norm,
                                       trainable_layers=trainable)
        sizes = anchor_sizes or (32, 64, 128, 256, 512)
        n_maps = 5
        anchors = AnchorGenerator(tuple((s,) for s in sizes), (aspect_ratios,) * n_maps)
    else:
        from torchvision.models import MobileNet_V3_Large_Weights, mobilenet_v3_large
        from torchvision.models.detection.backbone_utils import BackboneWithFPN
        from torchvision.ops.feature_pyramid_network import LastLevelMaxPool

        weights = MobileNet_V3_Large_Weights.IMAGENET1K_V1 if pretrained_backbone else None
        features = mobilenet_v3_large(weights=weights, norm_layer=norm).features
        # stride 8, 16, 32 stages (+ a max-pool level) so that thin, small instruments
        # still cover feature cells; torchvision's default uses only 16 and 32.
        stages = [0] + [i for i, b in enumerate(features) if getattr(b, "_is_cn", False)] + [len(features) - 1]
        # C3, C4, C5: the last block before each of the last two down-samplings, and the end
        returned = [stages[-3] - 1, stages[-2] - 1, stages[-1]]
        if pretrained_backbone:  # freeze the early stages, as torchvision does
            for b in features[: stages[-4]]:
                for p in b.parameters():
                    p.requires_grad_(False)
        return_layers = {str(k): str(v) for v, k in enumerate(returned)}
        in_channels = [features[k].out_channels for k in returned]
        if mask_fine_level:
            c2 = stages[-4] - 1  # the last stride-4 block
            backbone = MaskLevelFPN(features, return_layers, in_channels, fpn_channels,
                                    c2_layer=c2, c2_channels=features[c2].out_channels)
        else:
            backbone = BackboneWithFPN(features, return_layers, in_channels, fpn_channels,
                                       extra_blocks=LastLevelMaxPool())
        sizes = anchor_sizes or (16, 32, 64, 128, 256)
        n_maps = 4
        anchors = AnchorGenerator((tuple(sizes),) * n_maps, (aspect_ratios,) * n_maps)
    from torchvision.models.detection.faster_rcnn import FastRCNNPredictor
    from torchvision.models.detection.mask_rcnn import MaskRCNNHeads, MaskRCNNPredictor

    c = backbone.out_channels
    if mask_fine_level:
        from torchvision.ops import MultiScaleRoIAlign

        maskrcnn_kwargs["mask_roi_pool"] = MultiScaleRoIAlign([MASK_LEVEL], output_size=14, sampling_ratio=2)
    model = MaskRCNN(backbone, num_classes=num_classes, rpn_anchor_generator=anchors,
                     box_head=TwoMLPHead(c * 7 * 7, box_head_dim),
                     mask_head=MaskRCNNHeads(c, (mask_head_dim,) * 4, 1), **maskrcnn_kwargs)
    if mask_fine_level:
        model.rpn.__class__ = _rpn_class()  # same state and parameters, one more filter
    model.roi_heads.box_predictor = FastRCNNPredictor(box_head_dim, num_classes)
    model.roi_heads.mask_predictor = MaskRCNNPredictor(mask_head_dim, mask_head_dim, num_classes)
    return model


MASK_LEVEL = "mask4"  # the key of MaskLevelFPN's stride-4 map in the feature dict


class MaskLevelFPN(nn.Module):
    """``BackboneWithFPN`` (same parameter names) plus a stride-4 map for the mask head.

    ``mask4 = smooth(lateral(C2) + upsample(P3))``, a 1x1 lateral from the stride-4 stage
    and a 3x3 smoothing conv, like one more FPN step taken from P3. It starts as P3
    upsampled (lateral zero, smoothing an identity), so that a model trained without it
    (``load_weights_into``) starts where it was and learns the finer detail from there.
    """

    def __init__(self, features: nn.Module, return_layers: dict[str, str], in_channels: list[int],
                 out_channels: int, *, c2_layer: int, c2_channels: int):
        from torchvision.models._utils import IntermediateLayerGetter
        from torchvision.ops.feature_pyramid_network import FeaturePyramidNetwork, LastLevelMaxPool

        super().__init__()
        self.body = IntermediateLayerGetter(features, return_layers={str(c2_layer): "c2", **return_layers})
        self.fpn = FeaturePyramidNetwork(in_channels, out_channels, extra_blocks=LastLevelMaxPool())
        self.mask_lateral = nn.Conv2d(c2_channels, out_channels, 1)
        self.mask_smooth = nn.Conv2d(out_channels, out_channels, 3, padding=1)
        self.out_channels = out_channels
        reset_mask_level(self)

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        feats = self.body(x)
        c2 = feats.pop("c2")
        out = self.fpn(feats)
        p3_up = F.interpolate(out["0"], size=c2.shape[-2:], mode="bilinear", align_corners=False)
        out[MASK_LEVEL] = self.mask_smooth(self.mask_lateral(c2) + p3_up)
        return out


def reset_mask_level(backbone: MaskLevelFPN) -> None:
    """The starting point: mask4 = P3 upsampled (see ``MaskLevelFPN``)."""
    with torch.no_grad():
        nn.init.zeros_(backbone.mask_lateral.weight)
        nn.init.dirac_(backbone.mask_smooth.weight)
        for conv in (backbone.mask_lateral, backbone.mask_smooth):
            if conv.bias is not None:
                nn.init.zeros_(conv.bias)


MASK_LEVEL_PREFIX = "backbone.mask_"  # the state-dict keys a model without the level lacks


@functools.cache
def _rpn_class():
    from torchvision.models.detection.rpn import RegionProposalNetwork

    class _RPN(RegionProposalNetwork):
        """The RPN over the box levels only: proposals and anchors as without the mask level."""

        def forward(self, images, features, targets=None):
            return super().forward(images, {k: v for k, v in features.items() if k != MASK_LEVEL}, targets)

    return _RPN


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def load_state(model: nn.Module, state: dict[str, torch.Tensor], *, allow_new_mask_level: bool = False) -> nn.Module:
    """Load a (possibly float16) state dict into *model*, casting to the model's dtypes.

    Strict, except that with *allow_new_mask_level* a state without ``MaskLevelFPN``'s
    own layers (a model trained without the level) loads into a model with it; those
    layers keep their starting point. Returns *model*.
    """
    own = model.state_dict()
    cast = {k: (v.to(own[k].dtype) if k in own and v.is_floating_point() else v) for k, v in state.items()}
    new = [k for k in own if k.startswith(MASK_LEVEL_PREFIX) and k not in cast]
    if new and allow_new_mask_level and not any(k.startswith(MASK_LEVEL_PREFIX) for k in cast):
        cast.update({k: own[k] for k in new})
    model.load_state_dict(cast, strict=True)
    return model
