"""A camera worker thread is one of the daemon's helpers: once the loop is real-time it runs
in the helpers' SCHED_FIFO class (it shares the GIL with the control loop; at nice +10 beside
CPU hogs a preempted worker held the loop up to 23 ms, docs/benchmarks.md)."""

import json
import os
import subprocess
import sys

import pytest

SCRIPT = r"""
import json, threading, time
from grasplook import realtime
from grasplook.video.errors import VideoSourceError
from grasplook.video.settings import VideoSettings
from grasplook.video.worker import CameraWorker

seen = []
def make_source(stop):
    seen.append(realtime.thread_policy())  # runs in the worker thread, once per (re)try
    raise VideoSourceError("no camera here")

worker = CameraWorker(0, VideoSettings(id="cam", source="file:/nonexistent"), make_source,
                      publish=lambda i, f: None, wanted=lambda i: False,
                      backoff_initial_s=0.02, backoff_max_s=0.02)
worker.start()
time.sleep(0.2)
sched = realtime.raise_priority(20, helper_nice=None, helper_priority=1)
time.sleep(0.3)
worker.stop()
realtime.restore(sched)
print(json.dumps({"loop": sched.policy, "worker": seen[-1], "worker_before": seen[0]}))
"""


@pytest.mark.skipif(not hasattr(os, "SCHED_FIFO"), reason="Linux scheduling policies")
def test_a_camera_worker_runs_in_the_helpers_real_time_class():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=30, check=True)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    if result["loop"] != "fifo":
        pytest.skip("SCHED_FIFO not permitted here")
    assert result["worker_before"] == "other" and result["worker"] == "fifo"
