"""JPEG encoding in a child process, for streams whose frames arrive raw (the RealSense colour
shared with perception, USB cameras without MJPEG, video files).

Encoding an 848x480 frame takes milliseconds of CPU; in the daemon's process it ran on the
camera's worker thread, a helper that shares the control loop's interpreter (and, while the
loop is real-time, a real-time class: a heavy real-time thread nothing below it can
interrupt). Here the worker only hands the raw frame over a pipe and gets the finished JPEG
back; the child runs at nice +10 (the operator watches these streams: not SCHED_IDLE).
Started with the first frame to encode, ended with the stream.
"""

from __future__ import annotations

import numpy as np

from grasplook.video.jpeg import encode_jpeg


def _serve(conn) -> None:
    from grasplook.video.priority import lower_thread_priority
    from grasplook.vision.runtime.child import requests

    lower_thread_priority()
    for request in requests(conn):
        image, kwargs = request
        try:
            conn.send(("ok", encode_jpeg(image, **kwargs)))
        except ValueError as exc:
            conn.send(("error", str(exc)))


class EncoderProcess:
    """`encode(image, quality=..., max_width_px=..., rgb=...)` as encode_jpeg, in a child process."""

    def __init__(self, name: str = "grasplook-jpeg") -> None:
        from grasplook.vision.runtime.child import ChildWorker

        self._child = ChildWorker(_serve, (), name)

    def encode(self, image: np.ndarray, **kwargs) -> bytes:
        if not self._child.alive:
            raise RuntimeError(f"the JPEG encoder process exited (code {self._child.exitcode})")
        kind, value = self._child.request((np.ascontiguousarray(image), kwargs))
        if kind == "error":
            raise ValueError(value)
        return value

    def close(self) -> None:
        self._child.close()
