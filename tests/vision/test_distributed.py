"""Multi-process training on CPU: two ranks (torchrun, gloo) on tiny data, as `torchrun
--nproc-per-node N -m grasplook train` runs on N GPUs (docs/vision-training.md)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from grasplook.vision.training import engine
from grasplook.vision.training.dataset import DatasetParams, generate

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
PARAMS = DatasetParams(images=8, seed=11, width=128, height=96, cutouts_per_class=2, backgrounds=2,
                       sprite_height_px=96)


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("ddp_ds")
    generate(out, PARAMS, workers=1, progress=False)
    return out


def torchrun(*args: str, timeout_s: float = 240.0) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
                           *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout_s)


def test_two_ranks_split_every_batch_and_keep_identical_replicas(data_dir, tmp_path):
    done = torchrun(str(ROOT / "tests" / "vision" / "_ddp_worker.py"), str(data_dir), str(tmp_path))
    assert done.returncode == 0, done.stderr[-3000:]
    ranks = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in (0, 1)]
    assert all(r["world"] == 2 and r["iteration"] == 3 for r in ranks)
    assert ranks[0]["before"] == ranks[1]["before"]              # the same start …
    assert ranks[0]["after"] == ranks[1]["after"]                # … and DDP kept the replicas equal
    assert ranks[0]["after"] != ranks[0]["before"]               # while they trained
    for it in range(3):                                          # each global batch split between the ranks
        batch = engine.batch_indices(it, ranks[0]["batch_size"], ranks[0]["images"], seed=ranks[0]["seed"])
        mine = [ranks[r]["seen"][2 * it:2 * it + 2] for r in (0, 1)]
        assert sorted(mine[0] + mine[1]) == sorted(batch)   # together exactly the global batch
    assert ranks[0]["losses"] != ranks[1]["losses"]              # each rank's own images, its own loss


def test_the_cli_under_torchrun_trains_and_only_rank_0_writes(data_dir, tmp_path):
    out = tmp_path / "run"
    done = torchrun("-m", "grasplook", "train", "--data", str(data_dir), "--out", str(out), "--preset", "tiny",
                    "--iterations", "2", "--batch-size", "2", "--device", "cpu", "--quiet")
    assert done.returncode == 0, done.stderr[-3000:]
    log = [json.loads(line) for line in (out / engine.LOG).read_text().splitlines()]
    assert [r["iteration"] for r in log][-1] == 2            # one log, written once per iteration
    assert len({r["iteration"] for r in log}) == len(log)
    assert engine.load_checkpoint(out / engine.CHECKPOINT)["iteration"] == 2
    odd = torchrun("-m", "grasplook", "train", "--data", str(data_dir), "--out", str(tmp_path / "odd"),
                   "--preset", "tiny", "--iterations", "1", "--batch-size", "3", "--device", "cpu", "--quiet")
    assert odd.returncode != 0 and "not divisible by the 2 processes" in odd.stderr   # each rank said why
