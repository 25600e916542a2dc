"""Perception benchmarks: depth centering, localisation accuracy, inference per preset,
frame-to-twin latency, and the 500 Hz control loop's timing with perception running.

    nice -n 10 .venv/bin/python bench/bench_perception.py            # everything (~4 min on 2 cores)
    nice -n 10 .venv/bin/python bench/bench_perception.py centering accuracy
    nice -n 10 .venv/bin/python bench/bench_perception.py inference --presets cpu
    nice -n 10 .venv/bin/python bench/bench_perception.py loop --threads 1 2 --seconds 10
    nice -n 10 .venv/bin/python bench/bench_perception.py mounting --true-cam2flange 0.008 0.068 0.04 0.03 -0.04 0.05 \
        --calibrated c2f.toml     # the hand-eye calibration's effect (docs/perception.md)

Untrained (random) weights are used for inference timing: they produce many low-score
detections, which makes the mask head slow; the "runtime" rows use the service's settings
(score >= 0.5, <= 20 detections), which is what a trained model pays.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import statistics
import sys
import threading
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from grasplook.kinematics import flange2base, get_model, solve_all  # noqa: E402
from grasplook.mocks.camera.scene import HOME_CAM2BASE  # noqa: E402
from grasplook.mocks.camera.source import MockCamera  # noqa: E402
from grasplook.vision.runtime.centering import CenteringParams, measure  # noqa: E402
from grasplook.vision.runtime.handeye import JointHistory, cam2flange_from_pose, transform_points  # noqa: E402
from grasplook.vision.settings import CameraSettings, PerceptionSettings  # noqa: E402

MODEL = get_model("ur3")
CAM2FLANGE = cam2flange_from_pose(CameraSettings().cam2flange)
Q_HOME = np.array(solve_all(MODEL, HOME_CAM2BASE @ np.linalg.inv(CAM2FLANGE))[0])
WS = dict(workspace_min_base_m=(-1.0, -1.5, 0.005), workspace_max_base_m=(1.0, 0.5, 1.0))


def centering(**keys) -> CenteringParams:
    """The centering of [perception] with these keys (depth range 0.1 … 1.2 m, the paper's plain filter)."""
    return CenteringParams.from_settings(PerceptionSettings(**{"depth_min_m": 0.1, "depth_max_m": 1.2,
                                                               "bbox_band_m": None, **keys}))


def q_moving(t):
    q = Q_HOME.copy()
    q[0] += 0.07 * math.sin(2 * math.pi * 0.4 * t)
    q[1] += 0.04 * math.sin(2 * math.pi * 0.3 * t + 1.0)
    q[4] += 0.05 * math.sin(2 * math.pi * 0.5 * t + 2.0)
    return q


def pct(v, p):
    return float(np.percentile(v, p)) if len(v) else float("nan")


def bench_centering(args) -> None:
    cam = MockCamera(lambda t: flange2base(MODEL, Q_HOME), CAM2FLANGE, seed=0)
    frames = [cam.render_at(k * 0.1) for k in range(5)]
    variants = {
        "paper: range filter only": centering(),
        "range + workspace box + band (default)": centering(bbox_band_m=0.04, **WS),
        "median, range + workspace + band": centering(depth_statistic="median", bbox_band_m=0.04, **WS),
    }
    print("\n## Depth centering per object, 848x480 (both distances + both centre pixels)")
    print("| variant | mean us | p95 us | max us |\n|---|---|---|---|")
    for name, params in variants.items():
        times = []
        for _ in range(20):
            for f in frames:
                for g in f.ground_truth:
                    t0 = time.perf_counter()
                    measure(f.depth, f.depth_scale_m, f.intrinsics, g.box, g.mask_roi, params, f.cam2base)
                    times.append((time.perf_counter() - t0) * 1e6)
        print(f"| {name} | {statistics.mean(times):.0f} | {pct(times, 95):.0f} | {max(times):.0f} |")


def _errors(cam, history, times, params, cam2flange=CAM2FLANGE):
    out = {"bbox": [], "mask": []}
    for t in times:
        f = cam.render_at(t)
        c2b = history.pose_at(t) @ cam2flange
        for g in f.ground_truth:
            if g.truncated or g.visible_fraction < 0.98 or not 0.3 <= g.depth_m <= 0.6:
                continue
            m = measure(f.depth, f.depth_scale_m, f.intrinsics, g.box, g.mask_roi, params, c2b)
            for k in out:
                p = m.point_cam(f.intrinsics, k, "box")
                if p is not None:
                    out[k].append(1e3 * float(np.linalg.norm(transform_points(c2b, p) - g.position_base_m)))
    return out


def bench_accuracy(args) -> None:
    print("\n## Base-frame position error with ground-truth boxes/masks, objects at 0.3-0.6 m (mm)")
    print("| arm | centering | n | bbox p50 | bbox p95 | mask p50 | mask p95 |\n|---|---|---|---|---|---|---|")
    times = [0.5037, 1.1191, 1.7403, 2.3366, 2.9529]
    for arm in ("still", "moving", "moving, pose at t+150 ms (no timestamp)"):
        qf = (lambda t: Q_HOME) if arm == "still" else q_moving
        for cname, params in (("paper range filter", centering()),
                              ("default", centering(bbox_band_m=0.04, **WS))):
            acc = {"bbox": [], "mask": []}
            for seed in range(args.seeds):
                cam = MockCamera(lambda t, qf=qf: flange2base(MODEL, qf(t)), CAM2FLANGE, seed=seed)
                h = JointHistory(MODEL)
                lag = 0.15 if "no timestamp" in arm else 0.0
                for k in range(500):
                    h.add(k / 125.0 - lag, qf(k / 125.0))
                e = _errors(cam, h, times, params)
                for k in acc:
                    acc[k] += e[k]
            print(f"| {arm} | {cname} | {len(acc['mask'])} | {pct(acc['bbox'], 50):.1f} | {pct(acc['bbox'], 95):.1f} "
                  f"| {pct(acc['mask'], 50):.1f} | {pct(acc['mask'], 95):.1f} |")


MOUNTING_TARGET_MM = 5.0


def _cam2flange_from_toml(path: str):
    import tomllib

    with open(path, "rb") as f:
        return cam2flange_from_pose(tomllib.load(f)["cam2flange"])


def bench_mounting(args) -> None:
    """The camera really mounted at --true-cam2flange; perception assumes the configured value,
    then the value a hand-eye calibration wrote (--calibrated FILE from `calibrate hand-eye --out`)."""
    true_c2f = cam2flange_from_pose(args.true_cam2flange)
    params = CenteringParams.from_settings(PerceptionSettings(**WS))
    assumed = [("configured camera.cam2flange (uncalibrated)", CAM2FLANGE)]
    if args.calibrated:
        assumed.append((f"calibrated ({os.path.basename(args.calibrated)})", _cam2flange_from_toml(args.calibrated)))
    # The floor for this viewpoint: the error left with a perfect cam2flange (box-centre and depth
    # effects of seeing the scene from a slightly different pose).
    assumed.append(("the exact true mounting (reference)", true_c2f))
    print(f"\n## Base-frame error, mock camera mounted at {list(args.true_cam2flange)}, default centering, "
          f"objects at 0.3-0.6 m (mm), {args.seeds} scene seeds x 5 frames; target p95 <= {MOUNTING_TARGET_MM:g} mm")
    print("| cam2flange used by perception | arm | n | mask p50 | mask p95 | bbox p95 | target |\n|---|---|---|---|---|---|---|")
    times = [0.5037, 1.1191, 1.7403, 2.3366, 2.9529]
    for label, c2f in assumed:
        for arm in ("still", "moving"):
            qf = (lambda t: Q_HOME) if arm == "still" else q_moving
            acc = {"bbox": [], "mask": []}
            for seed in range(args.seeds):
                cam = MockCamera(lambda t, qf=qf: flange2base(MODEL, qf(t)), true_c2f, seed=seed)
                h = JointHistory(MODEL)
                for k in range(500):
                    h.add(k / 125.0, qf(k / 125.0))
                e = _errors(cam, h, times, params, cam2flange=c2f)
                for k in acc:
                    acc[k] += e[k]
            p95 = pct(acc["mask"], 95)
            ok = "met" if p95 <= MOUNTING_TARGET_MM else "NOT met"
            print(f"| {label} | {arm} | {len(acc['mask'])} | {pct(acc['mask'], 50):.1f} | {p95:.1f} "
                  f"| {pct(acc['bbox'], 95):.1f} | {ok} |", flush=True)


def _untrained_weights(preset: str, path: str) -> str:
    import torch

    from grasplook.vision.classes import CLASS_NAMES
    from grasplook.vision.models import build_model
    from grasplook.vision.training.presets import get_preset
    from grasplook.vision.weights import export_checkpoint

    cfg = get_preset(preset)
    torch.manual_seed(0)
    model = build_model(cfg.arch, len(CLASS_NAMES) + 1, **cfg.model_kwargs())
    ckpt = path + ".ckpt"
    torch.save({"model": model.state_dict(), "config": cfg.to_dict(), "class_names": list(CLASS_NAMES),
                "iteration": 0}, ckpt)
    export_checkpoint(ckpt, path, half=False)
    os.remove(ckpt)
    return path


def bench_inference(args) -> None:
    import tempfile

    import torch

    from grasplook.vision.runtime.inference import MaskRCNNDetector

    torch.set_num_threads(args.torch_threads)
    cam = MockCamera(lambda t: flange2base(MODEL, Q_HOME), CAM2FLANGE, seed=0)
    frame = cam.render_at(0.0)
    print(f"\n## Inference per 848x480 frame, CPU, {args.torch_threads} torch thread(s), untrained weights")
    print("| preset (arch) | input min/max | settings | s/frame (median of runs) | detections |\n|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        for preset in args.presets:
            w = _untrained_weights(preset, os.path.join(d, f"{preset}.pt"))
            from grasplook.vision.weights import read_weights

            meta = read_weights(w)
            sizes = [(meta["min_size"], meta["max_size"])]
            if meta["min_size"] != 480:
                sizes.append((480, 848))
            for mn, mx in sizes:
                for label, kw in (("torchvision defaults (score 0.05, 100 dets, 1000 props)",
                                   dict(score_threshold=0.05, detections_per_image=100, rpn_post_nms_top_n=None)),
                                  ("runtime (score 0.5, 20 dets, 300 props)",
                                   dict(score_threshold=0.5, detections_per_image=20, rpn_post_nms_top_n=300))):
                    if preset != "cpu" and "defaults" in label and args.quick:
                        continue
                    det = MaskRCNNDetector(w, "cpu", mn, mx, torch_threads=args.torch_threads, **kw)
                    det.detect(frame)  # warm-up
                    ts, n = [], 0
                    for _ in range(args.runs):
                        t0 = time.perf_counter()
                        n = len(det.detect(frame))
                        ts.append(time.perf_counter() - t0)
                    print(f"| {preset} ({meta['arch']}) | {mn}/{mx} | {label} | {statistics.median(ts):.2f} | {n} |",
                          flush=True)
                    del det


async def _latency(settings, seconds: float, weights: str | None = None):
    from grasplook.daemon.sources import make_frame_source
    from grasplook.vision.runtime.service import PerceptionService

    history = JointHistory(MODEL)
    camera = CameraSettings(source="mock")
    svc = PerceptionService.from_config(settings, camera, source=make_frame_source(camera, history.pose_at),
                                        pose_at=history.pose_at)
    lat = []
    orig = svc._apply

    def apply(r):
        orig(r)
        lat.append(svc._latency_s * 1e3)

    svc._apply = apply
    stop = asyncio.Event()

    async def rtde():
        while not stop.is_set():
            history.add(time.monotonic(), Q_HOME)
            await asyncio.sleep(0.002)

    feeder = asyncio.create_task(rtde())
    await asyncio.sleep(0.05)
    task = asyncio.create_task(svc.run())
    await asyncio.sleep(seconds)
    task.cancel()
    stop.set()
    await asyncio.gather(task, feeder, return_exceptions=True)
    return lat, svc.status


def bench_latency(args) -> None:
    import tempfile

    print("\n## Frame-to-twin latency (capture -> tracked object available to the twin), mock camera 848x480")
    print("| detector | frames | p50 ms | p95 ms | max ms |\n|---|---|---|---|---|")
    lat, st = asyncio.run(_latency(PerceptionSettings(detector="oracle", **WS), args.seconds))
    print(f"| oracle (ground truth; render + centering + tracking) | {len(lat)} | {pct(lat, 50):.1f} | {pct(lat, 95):.1f} | {max(lat):.1f} |")
    with tempfile.TemporaryDirectory() as d:
        w = _untrained_weights("cpu", os.path.join(d, "cpu.pt"))
        lat, st = asyncio.run(_latency(PerceptionSettings(weights=w, torch_threads=1, **WS), args.seconds * 2))
        print(f"| maskrcnn cpu preset, 1 thread (untrained) | {len(lat)} | {pct(lat, 50):.1f} | {pct(lat, 95):.1f} | {max(lat):.1f} |")


async def _control_loop(seconds: float, period_s: float = 0.002):
    """A coroutine waking every period on an absolute schedule; lateness per tick."""
    late = []
    nxt = time.perf_counter() + period_s
    end = nxt + seconds
    missed = 0
    while nxt < end:
        delay = nxt - time.perf_counter()
        if delay > 0:
            await asyncio.sleep(delay)
        now = time.perf_counter()
        lateness = now - nxt
        late.append(lateness * 1e3)
        if lateness > period_s:
            skipped = int(lateness // period_s)
            missed += skipped
            nxt += skipped * period_s
        # a little work like the control step (IK + codec), ~50 us
        x = 0.0
        for i in range(200):
            x += i * 1e-9
        nxt += period_s
    return late, missed


def bench_loop(args) -> None:
    import tempfile

    try:
        import uvloop
    except ImportError:
        uvloop = None
    import torch

    from grasplook.vision.runtime.inference import MaskRCNNDetector

    print(f"\n## 500 Hz loop ({'uvloop' if uvloop else 'asyncio'}) with perception running continuously, {args.seconds:.0f} s each")
    print("| perception in the worker thread | torch threads | inferences | lateness p50 ms | p99 ms | p99.9 ms | max ms | missed cycles | ticks > 1 ms late |")
    print("|---|---|---|---|---|---|---|---|---|")
    cam = MockCamera(lambda t: flange2base(MODEL, Q_HOME), CAM2FLANGE, seed=0)
    cam.open()
    with tempfile.TemporaryDirectory() as d:
        w = _untrained_weights("cpu", os.path.join(d, "cpu.pt"))
        configs = [("none", 1)] + [("mock render + Mask R-CNN cpu preset + centering", n) for n in args.threads]
        for name, n in configs:
            stop = threading.Event()
            count = [0]
            worker = None
            if name != "none":
                det = MaskRCNNDetector(w, "cpu", torch_threads=n, score_threshold=0.5)
                params = centering(bbox_band_m=0.04, **WS)

                def work(det=det, params=params, count=count, stop=stop):
                    while not stop.is_set():
                        f = cam.render_at(time.monotonic())
                        det.detect(f)
                        for g in f.ground_truth:
                            measure(f.depth, f.depth_scale_m, f.intrinsics, g.box, g.mask_roi, params, f.cam2base)
                        count[0] += 1

                worker = threading.Thread(target=work, daemon=True)
                worker.start()
                time.sleep(1.0)
            runner = uvloop.run if uvloop else asyncio.run
            late, missed = runner(_control_loop(args.seconds))
            stop.set()
            if worker:
                worker.join()
            over1 = sum(1 for v in late if v > 1.0)
            print(f"| {name} | {n if name != 'none' else '-'} | {count[0]} | {pct(late, 50):.3f} | {pct(late, 99):.3f} | "
                  f"{pct(late, 99.9):.2f} | {max(late):.2f} | {missed} | {over1} of {len(late)} |", flush=True)
        torch.set_num_threads(1)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", nargs="*", default=["centering", "accuracy", "inference", "latency", "loop"])
    p.add_argument("--presets", nargs="+", default=["cpu", "resnet50", "paper"])
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch threads for the loop bench")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--true-cam2flange", type=float, nargs=6, default=list(CameraSettings().cam2flange),
                   metavar="P", help="mounting: where the mock camera really sits (default: the configured pose)")
    p.add_argument("--calibrated", default=None,
                   help="mounting: a `grasplook calibrate hand-eye --out` file to compare with the configured pose")
    p.add_argument("--quick", action="store_true", help="skip the slow torchvision-default rows for ResNets")
    args = p.parse_args(argv)
    print(f"# bench_perception  ({os.cpu_count()} CPUs, python {sys.version.split()[0]})")
    for what in args.what:
        {"centering": bench_centering, "accuracy": bench_accuracy, "mounting": bench_mounting,
         "inference": bench_inference,
         "latency": bench_latency, "loop": bench_loop}[what](args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
