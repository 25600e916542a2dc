"""One camera's worker thread: open the source, read, encode, hand frames on; retry on failure.

Per camera, in its own thread, in the daemon's helper class (SCHED_FIFO 1 while the loop is
real-time, grasplook/realtime.py): the thread shares the GIL with the control loop, and at
nice +10 beside CPU hogs it was preempted while holding it — 23 of 30 000 controller cycles
answered more than 10 ms late, up to 23 ms, with the camera streaming (none with video off;
docs/benchmarks.md, "Control cycle under load")::

    open source ──► read (want?) ──► JPEG (passed through, or encoded in a child) ──► publish(index, frame)
        ▲                                                                   └─► record(...) at record_rate_hz
        └── VideoSourceError / no frame for stall_s: available=false + reason, wait (0.5 s doubling to 10 s)

Nothing is decoded or encoded while no client wants the camera and no recording is due.
A recorded frame is handed on as the finished JPEG (``record(channel, t_s, jpeg)``): the session's
video recorder queues it for its child process, which base64- and JSON-encodes and writes it
(grasplook/trials/video_recorder.py); nothing of that runs in the daemon's process.
Raw frames are encoded in a child process of the camera's own (encoder.py; `encode_in_child`,
on in the daemon), so the work per frame on this thread is a hand-over, short and bounded.
A failing camera only ever affects its own thread: the others and the control loop go on.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from typing import Callable

from grasplook.trials.video_frames import compressed_image
from grasplook.video.encoder import EncoderProcess
from grasplook.video.errors import VideoSourceError
from grasplook.video.header import FrameHeader, encode_frame
from grasplook.video.jpeg import encode_jpeg, shrunk_size
from grasplook.video.priority import THREAD_NICENESS, lower_thread_priority
from grasplook.video.settings import VideoSettings
from grasplook.video.sources import VideoSource

log = logging.getLogger("grasplook.video")

STALL_S = 2.0
BACKOFF_INITIAL_S = 0.5
BACKOFF_MAX_S = 10.0

SourceFactory = Callable[[threading.Event], VideoSource]
Publish = Callable[[int, bytes], None]
#: ``record(channel, t_s, jpeg)``: never blocks for long, never raises (VideoRecorderProcess.write)
Record = Callable[[str, float, bytes], None]

__all__ = ["CameraWorker", "Publish", "Record", "SourceFactory", "THREAD_NICENESS", "compressed_image",
           "lower_thread_priority"]


class CameraWorker:
    def __init__(self, index: int, settings: VideoSettings, make_source: SourceFactory, *, publish: Publish,
                 wanted: Callable[[int], bool], record: Record | None = None, stall_s: float = STALL_S,
                 backoff_initial_s: float = BACKOFF_INITIAL_S, backoff_max_s: float = BACKOFF_MAX_S,
                 encode_in_child: bool = False) -> None:
        self.index = index
        self.encode_in_child = encode_in_child
        self._encoder: EncoderProcess | None = None  # started with the first raw frame
        self.settings = settings
        self.make_source = make_source
        self.publish = publish
        self.wanted = wanted
        self.record = record
        self.stall_s = stall_s
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self.available = False
        self.reason: str | None = "starting"
        self.source_description = settings.source
        self.passthrough = False
        self.size: tuple[int, int] | None = None
        self.frames = 0          # frames sent to clients
        self.recorded = 0        # frames written to the recording
        self.failures = 0        # times the source failed (each followed by a retry)
        self.last_capture_s: float | None = None
        self._sent_s: collections.deque[float] = collections.deque(maxlen=64)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # --- lifecycle ---------------------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name=f"grasplook-video-{self.settings.id}", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 3.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)

    # --- what clients see --------------------------------------------------------------
    def stream_size(self) -> tuple[int, int]:
        s = self.settings
        if self.passthrough and self.size is not None:
            return self.size
        width, height = self.size or (s.width, s.height)
        return shrunk_size(width, height, s.max_width_px or None)

    def info(self) -> dict:
        """This camera's entry in the hello's ``cameras`` list."""
        width, height = self.stream_size()
        s = self.settings
        return {"id": s.id, "name": s.label, "width": width, "height": height, "fps": s.fps,
                "available": self.available, "reason": self.reason}

    def status(self, now_s: float | None = None) -> dict:
        """For /health: the hello's fields plus counters, measured rate and the newest frame's age."""
        now_s = time.monotonic() if now_s is None else now_s
        sent = [t for t in self._sent_s if now_s - t <= 2.0]
        fps = (len(sent) - 1) / (sent[-1] - sent[0]) if len(sent) > 2 and sent[-1] > sent[0] else 0.0
        age = None if self.last_capture_s is None else round(now_s - self.last_capture_s, 3)
        return {**self.info(), "source": self.source_description, "passthrough": self.passthrough,
                "frames": self.frames, "recorded": self.recorded, "failures": self.failures,
                "fps_measured": round(fps, 2), "last_frame_age_s": age}

    # --- the thread --------------------------------------------------------------------
    def _run(self) -> None:
        from grasplook.realtime import off_the_control_cpu

        off_the_control_cpu()  # and the helpers' class: raise_priority gives it to every thread
        backoff_s = self.backoff_initial_s
        last_logged: str | None = None
        while not self._stop.is_set():
            source: VideoSource | None = None
            try:
                source = self.make_source(self._stop)
                self.source_description = source.description
                source.open()
                self._stream(source)
                if self._stop.is_set():
                    break
            except VideoSourceError as exc:
                self.reason = str(exc)
            except Exception as exc:  # noqa: BLE001 — a bug in one source must not end the others
                self.reason = f"{self.source_description}: {type(exc).__name__}: {exc}"
                log.exception("camera %s: unexpected error", self.settings.id)
            finally:
                if source is not None:
                    try:
                        source.close()
                    except Exception:  # noqa: BLE001 — the device is already failing
                        log.debug("camera %s: close failed", self.settings.id, exc_info=True)
                self._close_encoder()
            if self._stop.is_set():
                break
            if self.available:
                backoff_s = self.backoff_initial_s  # it had worked: start the back-off again
            self.available = False
            self.passthrough = False
            self.failures += 1
            if self.reason != last_logged:
                log.warning("camera %s unavailable: %s (retrying with back-off up to %.0f s)",
                            self.settings.id, self.reason, self.backoff_max_s)
                last_logged = self.reason
            self._stop.wait(backoff_s)
            backoff_s = min(self.backoff_max_s, backoff_s * 2.0)

    def _stream(self, source: VideoSource) -> None:
        s = self.settings
        min_gap_s = 0.9 / s.fps  # a camera faster than configured is thinned, not queued
        record_period_s = 1.0 / s.record_rate_hz if s.record_rate_hz > 0 and self.record is not None else None
        next_record_s = 0.0
        last_sent_t = -1e9
        last_frame_s = time.monotonic()
        while not self._stop.is_set():
            to_clients = self.wanted(self.index)
            to_record = record_period_s is not None and time.monotonic() >= next_record_s
            capture = source.read(min(0.5, self.stall_s), to_clients or to_record)
            now_s = time.monotonic()
            if capture is None:
                if now_s - last_frame_s > self.stall_s:
                    raise VideoSourceError(f"{source.description}: no frame for {self.stall_s:g} s")
                continue
            last_frame_s = now_s
            if not self.available:
                self.available, self.reason = True, None
                log.info("camera %s streaming from %s%s", s.id, source.description,
                         " (camera JPEG passed through)" if source.passthrough else "")
            self.passthrough = source.passthrough
            self.size = source.size
            if capture.jpeg is None and capture.image is None:
                continue  # drained, nobody wanted it
            if to_clients and capture.t_monotonic_s - last_sent_t < min_gap_s and not to_record:
                continue
            jpeg = capture.jpeg
            if jpeg is None and capture.image is not None:
                jpeg = self._encode(capture.image, quality=s.jpeg_quality, max_width_px=s.max_width_px or None,
                                    rgb=capture.rgb)
            if jpeg is None:  # neither JPEG nor image: nothing to send (checked above; for the type checker)
                continue
            self.last_capture_s = capture.t_monotonic_s
            if to_clients and capture.t_monotonic_s - last_sent_t >= min_gap_s:
                last_sent_t = capture.t_monotonic_s
                header = FrameHeader(self.index, capture.t_monotonic_s, capture.t_wall_s)
                self.publish(self.index, encode_frame(header, jpeg))
                self.frames += 1
                self._sent_s.append(now_s)
            if to_record and self.record is not None and record_period_s is not None:
                next_record_s = max(next_record_s + record_period_s, now_s - record_period_s)
                self.record(f"video/{s.id}", capture.t_monotonic_s, jpeg)
                self.recorded += 1

    def _encode(self, image, **kwargs) -> bytes:
        if not self.encode_in_child:
            return encode_jpeg(image, **kwargs)
        if self._encoder is None:
            self._encoder = EncoderProcess(f"grasplook-jpeg-{self.settings.id}")
        return self._encoder.encode(image, **kwargs)

    def _close_encoder(self) -> None:
        encoder, self._encoder = self._encoder, None
        if encoder is not None:
            encoder.close()
