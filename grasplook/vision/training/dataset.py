"""Dataset generation driver: images rendered in parallel into a COCO folder, and the
cut-and-paste composites' source (cut-out bank, backgrounds). Another source, the mock
camera's frames of the lab scene, is ``grasplook/mocks/camera/dataset.py``; both are an
``ImageSource`` and write the same layout.

Layout written under ``out``::

    out/dataset.json                      generation parameters (seed, sizes, split, ...)
    out/train/000000.jpg ...              images (global index in the name)
    out/test/006000.jpg ...
    out/parts/000000.json ...             per-image annotations (resume markers)
    out/annotations/instances_train.json  COCO, written when every image exists
    out/annotations/instances_test.json

Determinism: image *i* draws from ``default_rng([seed, i])`` and the cut-out bank and
backgrounds from their own seed streams, so the output depends only on the seed and
parameters — not on the number of worker processes or on interruptions. Resume:
images whose part file exists are skipped (a part file is written after its image).
Split: the first ``round(train_fraction * N)`` indices are train (0.75: the paper's
6000/2000 of 8000).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar, Protocol

import numpy as np

from grasplook.vision.classes import CLASS_NAMES, category_id
from grasplook.vision.errors import DatasetError

ANNOTATIONS = "annotations"
_BANK_STREAM = 1_000_003
_BG_STREAM = 1_000_033


@dataclass(frozen=True)
class DatasetParams:
    images: int = 8000
    seed: int = 0
    width: int = 640
    height: int = 480
    train_fraction: float = 0.75
    cutouts_per_class: int = 30
    backgrounds: int = 10
    sprite_height_px: int = 320
    jpeg_quality: int = 92
    cutouts_dir: str | None = None
    backgrounds_dir: str | None = None

    FORMAT: ClassVar[str] = "grasplook-synthetic-1"
    DESCRIPTION: ClassVar[str] = "GraspLook synthetic lab instruments"

    @property
    def n_train(self) -> int:
        return int(round(self.train_fraction * self.images))

    def prepare(self):
        """What every image draws from (built once, sent to each worker): the cut-out bank."""
        return build_bank(self)

    def render(self, index: int, state) -> tuple[np.ndarray, list[tuple[str, np.ndarray]]]:
        return render_image(index, self, *state)


class ImageSource(Protocol):
    """What ``generate`` writes: a frozen dataclass of parameters (``images``, ``seed``,
    ``width``, ``height``, ``jpeg_quality``, ``n_train``; its fields are the dataset's
    identity in ``dataset.json``) that renders image *index* from ``prepare()``'s state."""

    FORMAT: ClassVar[str]
    DESCRIPTION: ClassVar[str]
    images: int
    seed: int
    width: int
    height: int
    jpeg_quality: int

    @property
    def n_train(self) -> int: ...

    def prepare(self) -> Any: ...

    def render(self, index: int, state: Any) -> tuple[np.ndarray, list[tuple[str, np.ndarray]]]: ...


def split_of(index: int, params: ImageSource) -> str:
    return "train" if index < params.n_train else "test"


def build_bank(params: DatasetParams) -> tuple[dict[str, list[np.ndarray]], list[np.ndarray]]:
    """(cut-outs per class, backgrounds) for *params*: user folders or procedural."""
    from grasplook.vision.training import backgrounds as bgmod
    from grasplook.vision.training import sprites, user_images

    if params.cutouts_dir:
        bank = user_images.load_cutouts(params.cutouts_dir)
    else:
        bank = {}
        for ci, name in enumerate(CLASS_NAMES):
            rng = np.random.default_rng([params.seed, _BANK_STREAM, ci])
            bank[name] = [sprites.render_cutout(name, rng, params.sprite_height_px)
                          for _ in range(params.cutouts_per_class)]
    if params.backgrounds_dir:
        bgs = user_images.load_backgrounds(params.backgrounds_dir)
    else:
        bgs = [bgmod.make_background(np.random.default_rng([params.seed, _BG_STREAM, k]),
                                     params.width, params.height)
               for k in range(params.backgrounds)]
    return bank, bgs


_WORKER: dict = {}


def _init_worker(out: str, params: ImageSource, state) -> None:
    import cv2

    cv2.setNumThreads(1)
    _WORKER.update(out=Path(out), params=params, state=state)


def render_image(index: int, params: DatasetParams, bank, bgs):
    """Image *index*: (RGB uint8 image, [(class_name, mask)]). Pure function of its inputs."""
    from grasplook.vision.training.backgrounds import fit_background
    from grasplook.vision.training.compositor import CompositeConfig, composite

    rng = np.random.default_rng([params.seed, index])
    bg = bgs[int(rng.integers(len(bgs)))]
    bg = fit_background(bg, rng, params.width, params.height)
    cutouts = [(name, bank[name][int(rng.integers(len(bank[name])))]) for name in CLASS_NAMES]
    cfg = CompositeConfig(width=params.width, height=params.height)
    img, instances = composite(bg, cutouts, rng, cfg)
    return img, [(inst.class_name, inst.mask) for inst in instances]


def _make_one(index: int) -> int:
    import cv2

    from grasplook.vision.training.coco import encode_instance

    out, params = _WORKER["out"], _WORKER["params"]
    split = split_of(index, params)
    img, instances = params.render(index, _WORKER["state"])
    name = f"{index:06d}.jpg"
    path = out / split / name
    tmp = path.with_suffix(".tmp.jpg")
    cv2.imwrite(str(tmp), cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, params.jpeg_quality])
    os.replace(tmp, path)
    anns = []
    for cls, mask in instances:
        seg, area, bbox = encode_instance(mask)
        anns.append({"category_id": category_id(cls), "segmentation": seg, "area": area,
                     "bbox": bbox, "iscrowd": 0})
    part = {"index": index, "file_name": f"{split}/{name}", "width": params.width,
            "height": params.height, "annotations": anns}
    ppath = out / "parts" / f"{index:06d}.json"
    ptmp = ppath.with_suffix(".tmp")
    ptmp.write_text(json.dumps(part))
    os.replace(ptmp, ppath)
    return index


def generate(out_dir, params: ImageSource, workers: int = 1, progress: bool = True) -> dict:
    """Generate (or finish generating) the dataset; returns {"train": n, "test": n, "generated": n}."""
    out = Path(out_dir)
    meta_path = out / "dataset.json"
    meta = {"format": params.FORMAT, "class_names": list(CLASS_NAMES), **asdict(params)}  # type: ignore[call-overload]
    if meta_path.exists():
        old = json.loads(meta_path.read_text())
        if old != meta:
            diff = sorted(k for k in meta if old.get(k) != meta[k])
            raise DatasetError(f"{meta_path}: an existing dataset with different parameters ({', '.join(diff)}); "
                               "use another --out or delete it")
    for sub in ("train", "test", "parts", ANNOTATIONS):
        (out / sub).mkdir(parents=True, exist_ok=True)
    meta_path.write_text(json.dumps(meta, indent=2))
    todo = [i for i in range(params.images) if not (out / "parts" / f"{i:06d}.json").exists()]
    if todo:
        state = params.prepare()
        from tqdm import tqdm

        bar = tqdm(total=params.images, initial=params.images - len(todo), unit="img",
                   desc="dataset", disable=not progress, dynamic_ncols=True)
        if workers <= 1:
            _init_worker(str(out), params, state)
            for i in todo:
                _make_one(i)
                bar.update(1)
        else:
            import multiprocessing as mp

            # spawn, not fork: prepare() ran OpenCV's thread pool in this process; a forked
            # child inherits the pool without its threads, and its cv2.setNumThreads(1) then
            # waits forever for them (pthread_cond_destroy, seen in gdb)
            ctx = mp.get_context("spawn")
            with ctx.Pool(workers, initializer=_init_worker, initargs=(str(out), params, state)) as pool:
                for _ in pool.imap_unordered(_make_one, todo, chunksize=4):
                    bar.update(1)
        bar.close()
    counts = write_coco(out, params)
    counts["generated"] = len(todo)
    return counts


def write_coco(out: Path, params: ImageSource) -> dict:
    """Merge the per-image parts into annotations/instances_{train,test}.json."""
    from grasplook.vision.training.coco import categories

    docs: dict[str, dict[str, Any]] = {s: {"info": {"description": params.DESCRIPTION,
                                                    "seed": params.seed},
                                           "images": [], "annotations": [], "categories": categories(CLASS_NAMES)}
                                       for s in ("train", "test")}
    ann_id = {"train": 1, "test": 1}
    for i in range(params.images):
        part = json.loads((out / "parts" / f"{i:06d}.json").read_text())
        split = split_of(i, params)
        doc = docs[split]
        doc["images"].append({"id": i + 1, "file_name": part["file_name"],
                              "width": part["width"], "height": part["height"]})
        for a in part["annotations"]:
            doc["annotations"].append({"id": ann_id[split], "image_id": i + 1, **a})
            ann_id[split] += 1
    for split, doc in docs.items():
        path = out / ANNOTATIONS / f"instances_{split}.json"
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(doc))
        os.replace(tmp, path)
    return {s: len(d["images"]) for s, d in docs.items()}


def annotation_file(data_dir, split: str) -> Path:
    """Path of a split's COCO file in a dataset folder; DatasetError if missing."""
    path = Path(data_dir) / ANNOTATIONS / f"instances_{split}.json"
    if not path.is_file():
        raise DatasetError(f"{path}: no such annotation file (is {data_dir} a dataset folder?)")
    return path
