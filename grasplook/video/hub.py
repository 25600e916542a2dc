"""The video hub: one CameraWorker per ``[[video]]`` entry, frames handed to the event loop.

The spine builds it with a source factory (it alone knows the perception camera and the
mocks), attaches the twin server, and starts it::

    hub = VideoHub(settings.video, make_source)
    hub.attach(loop, broadcast=server.broadcast_camera, wanted=server.camera_wanted)
    hub.start()
    hello["cameras"] = hub.cameras()        # [{id, name, width, height, fps, available, reason}]
    health["video"] = hub.status()
    hub.stop()

Workers publish from their threads; the hub moves each frame onto the loop with
``call_soon_threadsafe``, so the server only ever touches its clients on the loop.
"""

from __future__ import annotations

import asyncio
import functools
import threading
import time
from typing import Callable

from grasplook.video.settings import VideoSettings
from grasplook.video.sources import VideoSource
from grasplook.video.worker import CameraWorker, Record

MakeSource = Callable[[VideoSettings, threading.Event], VideoSource]


class VideoHub:
    def __init__(self, entries: tuple[VideoSettings, ...] | list[VideoSettings], make_source: MakeSource, *,
                 stall_s: float = 2.0, encode_in_child: bool = False) -> None:
        self._loop: asyncio.AbstractEventLoop | None = None
        self._broadcast: Callable[[int, bytes], None] | None = None
        self._wanted: Callable[[int], bool] = lambda index: False
        self._record: Record | None = None
        self.workers = [CameraWorker(i, entry, functools.partial(make_source, entry), publish=self._publish,
                                     wanted=self._is_wanted, record=self._write_record, stall_s=stall_s,
                                     encode_in_child=encode_in_child)
                        for i, entry in enumerate(entries)]

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(w.settings.id for w in self.workers)

    def attach(self, loop: asyncio.AbstractEventLoop, *, broadcast: Callable[[int, bytes], None],
               wanted: Callable[[int], bool]) -> None:
        self._loop, self._broadcast, self._wanted = loop, broadcast, wanted

    def set_recorder(self, write: Record | None) -> None:
        """``write(channel, t_s, jpeg)``: the recording tap's ``video_frame`` (thread-safe, never blocks
        for long; the JPEG goes to the video recorder's child process)."""
        self._record = write

    def start(self) -> None:
        for worker in self.workers:
            worker.start()

    def stop(self, timeout_s: float = 3.0) -> None:
        """Stop every worker, waiting at most ``timeout_s`` in all (the threads are daemon threads:
        one stuck in a device call cannot hold the daemon's exit)."""
        deadline_s = time.monotonic() + timeout_s
        for worker in self.workers:
            worker._stop.set()
        for worker in self.workers:
            worker.stop(max(0.0, deadline_s - time.monotonic()))

    def cameras(self) -> list[dict]:
        return [w.info() for w in self.workers]

    def status(self) -> list[dict]:
        return [w.status() for w in self.workers]

    # --- from the worker threads -------------------------------------------------------
    def _is_wanted(self, index: int) -> bool:
        return self._wanted(index)

    def _publish(self, index: int, frame: bytes) -> None:
        loop, broadcast = self._loop, self._broadcast
        if loop is None or broadcast is None:
            return
        try:
            loop.call_soon_threadsafe(broadcast, index, frame)
        except RuntimeError:  # the loop closed during shutdown
            pass

    def _write_record(self, channel: str, t_s: float, jpeg: bytes) -> None:
        write = self._record
        if write is not None:
            write(channel, t_s, jpeg)
