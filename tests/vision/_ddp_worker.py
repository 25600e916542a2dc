"""One rank of tests/vision/test_distributed.py's run: `python -m torch.distributed.run ... _ddp_worker.py DATA OUT`.

Trains the tiny preset for three iterations under DistributedDataParallel (gloo) through
`engine.train`, then writes this rank's parameters' checksum and the images it trained on, so
the test can check that the replicas stayed identical and the ranks split every batch."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import torch

from grasplook.vision.models import build_model
from grasplook.vision.training import engine
from grasplook.vision.training.dataset import annotation_file
from grasplook.vision.training.presets import PRESETS


def checksum(model: torch.nn.Module) -> str:
    """Of the parameters: DDP keeps them equal on every rank. (The BatchNorm running statistics
    are buffers, broadcast from rank 0 before each forward, so after the last forward each
    rank's reflect its own batch; rank 0's are the ones saved.)"""
    digest = hashlib.sha256()
    for _, tensor in sorted(model.named_parameters()):
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


def main() -> None:
    data, out = Path(sys.argv[1]), Path(sys.argv[2])
    torch.distributed.init_process_group("gloo")
    rank, world, _ = engine.dist_info()
    torch.set_num_threads(1)
    cfg = dataclasses.replace(PRESETS["tiny"], iterations=3, batch_size=2 * world, checkpoint_every=100)
    seen: list[int] = []

    class Counted(engine.CocoInstances):
        def __getitem__(self, idx: int):
            seen.append(int(idx))
            return super().__getitem__(idx)

    dataset = Counted(annotation_file(data, "train"), data)
    torch.manual_seed(cfg.seed)
    model = build_model(cfg.arch, len(dataset.class_names) + 1, **cfg.model_kwargs())
    before = checksum(model)
    result = engine.train(model, dataset, cfg, out / f"rank{rank}", progress=False)
    (out / f"rank{rank}.json").write_text(json.dumps({
        "before": before, "after": checksum(model), "seen": seen, "world": world,
        "seed": cfg.seed, "batch_size": cfg.batch_size, "images": len(dataset),
        "iteration": result["iteration"], "losses": result["losses"]}))
    torch.distributed.destroy_process_group()


if __name__ == "__main__":
    main()
