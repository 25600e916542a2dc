"""Camera frames into the session recording from a child process (video_child.py).

Recording two cameras at 30 fps in the daemon's process meant base64 and JSON of ~50 KB
strings, tens of times a second, on a thread that shares the interpreter lock with the
control loop; that cost the loop controller cycles. Here the daemon's process keeps only the
hand-over: ``write()`` (a camera's worker thread) appends the finished JPEG to a bounded queue
and returns; a sender thread passes each frame down a pipe as raw bytes (video_frames.py) —
a write system call that releases the lock. The child does the encoding and the MCAP writing,
into ``SESSION_ID-video-NNNN.mcap`` beside the daemon's own parts, where the reader finds them.

The guarantees of SessionRecorder hold: nothing raises into the caller after construction;
``write()`` never waits for the child (a full queue or a dead child drops the frame and counts
it in ``status.dropped``); a write error in the child stops its recording, is logged once and
shows in ``status.error``; ``close()`` writes what is queued and waits for the child to finish
its file. A daemon killed outright leaves the child to see the pipe close and finish the file
itself; a child killed outright leaves a part cut off at its last flush, readable as today's.

The child is spawned (as every child of the daemon: it has threads) by the sender thread when
the first frame arrives, like the JPEG encoder children: by then the daemon has pinned its
control thread and published the helpers' CPUs, which the child moves to; and a session whose
cameras never deliver a frame starts no process.
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import os
import threading
import time
from pathlib import Path
from typing import Any, Mapping

from grasplook.trials.errors import RecordingError
from grasplook.trials.video_child import BYTES, COUNTERS, DROPPED, ERROR_BYTES, FILES, FINISHED, MESSAGES, serve
from grasplook.trials.video_frames import pack_frame

log = logging.getLogger("grasplook.trials.video_recorder")

#: JPEG bytes the daemon's process holds for the child before it drops frames: a few seconds
#: of two 30 fps cameras, so a short stall of the disk or of the child loses nothing.
MAX_QUEUED_BYTES = 32 * 2**20
PIPE_BYTES = 2**20  # asked for (Linux): fewer wake-ups of the child per frame than the default 64 KiB
CLOSE_TIMEOUT_S = 10.0


@dataclasses.dataclass(frozen=True)
class VideoRecorderStatus:
    """The ``video`` entry of the recording's status in /health."""

    recording: bool
    pid: int | None
    path: str | None          # the part file being written now
    files: int                # part files started so far
    bytes_written: int        # as far as flushed
    frames: int               # frames written to files
    sent: int                 # frames handed to the child
    dropped: int              # queue full, child gone, or its recording stopped on an error
    queued: int               # frames waiting in the daemon's process
    error: str | None

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _log_options() -> dict:
    """The daemon's log level and format, for the child's own handler on the same stderr."""
    from grasplook.logs import JsonFormatter

    root = logging.getLogger("grasplook")
    fmt = "json" if any(isinstance(h.formatter, JsonFormatter) for h in root.handlers) else "text"
    return {"log_level": logging.getLevelName(root.getEffectiveLevel()).lower(), "log_format": fmt}


def _widen_pipe(fd: int) -> None:
    try:
        import fcntl

        fcntl.fcntl(fd, fcntl.F_SETPIPE_SZ, PIPE_BYTES)
    except (ImportError, AttributeError, OSError):  # not Linux, or above pipe-max-size: the default will do
        pass


class VideoRecorderProcess:
    """Record ``video/<camera>`` frames of session ``session_id`` under ``directory`` in a child.

    ``max_bytes``, ``flush_interval_s``, ``compression``, ``fsync``: as SessionRecorder's, for
    the child's parts. ``metadata``: extra string values for the parts' ``grasplook_session``
    record. Raises RecordingError only when no shared memory can be had for the counters; a
    child that cannot be started, or that cannot create its file, shows in ``status.error``
    instead, and its frames are dropped and counted.
    """

    def __init__(self, directory: str | os.PathLike, session_id: str, *, max_bytes: int = 256 * 2**20,
                 flush_interval_s: float = 1.0, compression: str = "zstd", fsync: bool = True,
                 metadata: Mapping[str, Any] | None = None, max_queued_bytes: int = MAX_QUEUED_BYTES) -> None:
        from grasplook.vision.runtime.child import spawn_context

        if max_queued_bytes <= 0:
            raise ValueError(f"max_queued_bytes must be positive, got {max_queued_bytes}")
        self.session_dir = Path(directory) / session_id
        self.session_id = session_id
        self._max_queued_bytes = int(max_queued_bytes)
        self._options = {"directory": str(directory), "session_id": session_id, "max_bytes": int(max_bytes),
                         "flush_interval_s": float(flush_interval_s), "compression": compression,
                         "fsync": fsync, "metadata": dict(metadata or {}), **_log_options()}
        self._context = spawn_context()
        try:  # shared memory for the child's counters
            self._counters = self._context.Array("q", COUNTERS, lock=False)
            self._error = self._context.Array("c", ERROR_BYTES, lock=False)
        except OSError as exc:
            raise RecordingError(f"recording: no shared memory for the video recorder: {exc}") from exc
        self._process: Any = None  # multiprocessing's SpawnProcess, once the first frame came
        self._start_error: str | None = None
        self._queue: collections.deque[tuple[str, float, bytes]] = collections.deque()
        self._queued_bytes = 0
        self._wake = threading.Condition()
        self._accepting = True
        self._closing = False
        self._child_gone = False
        self._sent = 0
        self._dropped = 0
        self._thread = threading.Thread(target=self._send_loop, name="grasplook-video-rec-send", daemon=True)
        self._thread.start()

    # -- the camera threads -------------------------------------------------------------

    def write(self, channel: str, t_s: float, jpeg: bytes) -> None:
        """Queue one frame. Never raises; waits at most for the queue's lock (held only to
        append or take one entry). ``jpeg`` must not be mutated afterwards."""
        if not self._accepting:
            return
        with self._wake:
            if self._child_gone or self._queued_bytes + len(jpeg) > self._max_queued_bytes:
                self._dropped += 1
                return
            self._queue.append((channel, t_s, jpeg))
            self._queued_bytes += len(jpeg)
            self._wake.notify()

    # -- control ------------------------------------------------------------------------

    def bytes_written(self) -> int:
        """Bytes the child has flushed to its parts (for the session's ``max_total_bytes``)."""
        return int(self._counters[BYTES])

    @property
    def status(self) -> VideoRecorderStatus:
        c = self._counters
        files = int(c[FILES])
        error = bytes(self._error[:]).split(b"\0", 1)[0].decode(errors="replace") or None
        exitcode = self._process.exitcode if self._process is not None else None
        if error is None and exitcode is not None and not c[FINISHED]:
            error = f"the video recorder process exited (code {exitcode})"
        error = error or self._start_error
        writing = files > 0 and not c[FINISHED] and exitcode is None
        dropped = self._dropped + int(c[DROPPED])
        if exitcode is not None:  # what was in the pipe when the child ended is lost too
            dropped += max(0, self._sent - int(c[MESSAGES]) - int(c[DROPPED]))
        return VideoRecorderStatus(
            recording=self._accepting and not self._child_gone and exitcode is None and error is None,
            pid=self._process.pid if self._process is not None else None,
            path=str(self.session_dir / f"{self.session_id}-video-{files - 1:04d}.mcap") if writing else None,
            files=files, bytes_written=int(c[BYTES]), frames=int(c[MESSAGES]), sent=self._sent,
            dropped=dropped, queued=len(self._queue), error=error)

    def close(self, timeout_s: float = CLOSE_TIMEOUT_S) -> VideoRecorderStatus:
        """Send what is queued, let the child finish its file, and wait for it (bounded: a
        child that does not end in time is terminated, then killed). Blocks; safe to call twice."""
        deadline_s = time.monotonic() + timeout_s
        self._accepting = False
        with self._wake:
            self._closing = True
            self._wake.notify()
        self._thread.join(max(0.0, deadline_s - time.monotonic()))
        if self._process is None:  # no frame ever came (or it never started): nothing to wait for
            return self.status
        self._process.join(max(0.0, deadline_s - time.monotonic()))
        if self._process.is_alive():
            log.error("recording: the video recorder did not finish within %.1f s; stopping it "
                      "(its last part may lack its summary)", timeout_s)
            self._process.terminate()  # SIGTERM: the child still finishes its file if it can
            self._process.join(2.0)
            if self._process.is_alive():
                self._process.kill()
                self._process.join(1.0)
            self._thread.join(1.0)  # the pipe is closed now: a send blocked on it returns
        return self.status

    def __enter__(self) -> "VideoRecorderProcess":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    # -- the sender thread --------------------------------------------------------------

    def _start_child(self):
        """Spawn the child; its end of the pipe. None (and the reason in status) when it fails."""
        reader, conn = self._context.Pipe(duplex=False)
        self._process = self._context.Process(target=serve, args=(reader, self._counters, self._error, self._options),
                                              name="grasplook-video-recorder", daemon=True)
        try:
            self._process.start()
        except Exception as exc:  # OSError (no processes left), or a bug: frames are counted, not lost silently
            self._process = None
            conn.close()
            self._start_error = f"cannot start the video recorder process: {exc}"
            log.error("recording: %s; camera frames are dropped and counted", self._start_error)
            return None
        finally:
            reader.close()
        _widen_pipe(conn.fileno())
        return conn

    def _send_loop(self) -> None:
        try:
            self._send_frames()
        except Exception:  # a bug here must not go unnoticed; the frames from now on are counted
            log.exception("recording: the video recorder's sender thread crashed")
            self._lost_child(0)

    def _send_frames(self) -> None:
        conn = None
        try:
            while True:
                with self._wake:
                    while not self._queue and not self._closing:
                        self._wake.wait()
                    if not self._queue:
                        break  # closing, and everything is sent
                    channel, t_s, jpeg = self._queue.popleft()
                    self._queued_bytes -= len(jpeg)
                if conn is None and (conn := self._start_child()) is None:
                    self._lost_child(1)
                    return
                try:
                    conn.send_bytes(pack_frame(channel, t_s, jpeg))  # blocks while the child is behind
                except (OSError, ValueError):
                    self._lost_child(1)
                    return
                self._sent += 1
            if conn is not None:
                try:
                    conn.send_bytes(b"")  # the end marker: the child finishes its file
                except (OSError, ValueError):
                    pass
        finally:
            if conn is not None:
                conn.close()

    def _lost_child(self, in_flight: int) -> None:
        with self._wake:
            self._child_gone = True
            self._dropped += in_flight + len(self._queue)
            self._queue.clear()
            self._queued_bytes = 0
        if not self._closing and self._process is not None:
            log.error("recording: the video recorder process is gone (exit code %s); camera frames are "
                      "dropped and counted from now on", self._process.exitcode)
