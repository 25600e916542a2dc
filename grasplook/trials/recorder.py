"""Session recording to MCAP: one directory per session, one or more part files in it.

The control loop calls ``write()`` 500+ times a second, so ``write()`` only appends a tuple to
a deque (well under a microsecond of work). A background thread drains that deque: it
JSON-encodes each message, adds it to the current MCAP chunk, and at least every
``flush_interval_s`` (of wall time, and of recorded time) closes the chunk, flushes and fsyncs
the file, so a crash loses at most that much. A part file that reaches ``max_bytes`` is finished
(summary and footer written) and the next part begins. Nothing in here raises into the caller
after construction: a write error (disk full) stops the recording, is logged once and shows in
``status``.

Layout::

    DIRECTORY/SESSION_ID/SESSION_ID-0000.mcap, -0001.mcap, ...
    DIRECTORY/SESSION_ID/SESSION_ID-video-0000.mcap, ...   (the camera frames: video_recorder.py)

A recorder given a ``series`` name writes its own run of parts beside the daemon's; the
camera frames are such a series, written by a recorder in a child process, so that encoding
them costs the control loop's process nothing. The reader reads every ``*.mcap`` of the
directory (reader.py), so the series read back as one session.

Every part is a complete MCAP file on its own (header, all schemas and channels, a
``grasplook_session`` metadata record), so Foxglove opens any one of them.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import logging
import os
import secrets
import threading
import time
from pathlib import Path
from typing import Any, BinaryIO, Callable, Mapping

from grasplook.trials.channels import SCHEMAS, schema_bytes
from grasplook.trials.errors import RecordingError

log = logging.getLogger(__name__)

#: MCAP profile string: empty (no ROS profile); JSON messages with JSON Schemas.
_LIBRARY = "grasplook.trials.recorder"


@dataclasses.dataclass(frozen=True)
class RecorderStatus:
    """A snapshot for /health and the twin. ``error`` is set once recording has stopped on a failure."""

    recording: bool
    session_dir: str
    path: str | None          # the part file being written now
    files: int                # part files started so far
    bytes_written: int        # all parts, as far as flushed
    messages: int             # messages written to files
    dropped: int              # refused because the queue was full (writer thread behind)
    bad_messages: int         # not JSON-encodable (NaN, unknown types); dropped
    queue_len: int
    error: str | None

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _json_default(value: Any) -> Any:
    # numpy arrays and scalars, tuples of them: anything with tolist()/item().
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "item"):
        return value.item()
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def default_session_id(now_s: float | None = None) -> str:
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now_s))
    return f"{stamp}-{secrets.token_hex(2)}"


class SessionRecorder:
    """Record one session. See the module docstring for the file layout and guarantees.

    ``directory``: where session directories go (created if missing).
    ``max_bytes``: soft bound per part file: a part ends at the first flush after it reaches
    this size, so it exceeds it by at most one flush interval of data plus its summary.
    ``flush_interval_s``: at most this much data is lost in a crash (≤ 1 s by default).
    ``max_total_bytes``: optional bound for the whole session; recording stops past it.
    ``metadata``: string-keyed values stored in every part (robot model, config, the twin
    ``hello`` message under key ``"hello"``); non-string values are stored as JSON.
    ``queue_max``: messages held for the writer thread before ``write()`` starts dropping.
    ``opener``: opens a part file for binary writing (tests inject a failing file).
    ``series``: a name for a second run of parts in the same session directory
    (``SESSION_ID-SERIES-0000.mcap``; stored in the metadata as ``series``).
    ``extra_bytes``: the bytes another series of the session has written (also settable
    after construction), counted against ``max_total_bytes``.

    Raises RecordingError if the directory or first file cannot be created.
    """

    def __init__(
        self,
        directory: str | os.PathLike,
        max_bytes: int = 256 * 2**20,
        flush_interval_s: float = 1.0,
        *,
        session_id: str | None = None,
        metadata: Mapping[str, Any] | None = None,
        max_total_bytes: int | None = None,
        queue_max: int = 200_000,
        compression: str = "zstd",
        fsync: bool = True,
        opener: Callable[[str], BinaryIO] | None = None,
        series: str | None = None,
        extra_bytes: Callable[[], int] | None = None,
    ) -> None:
        if max_bytes < 64 * 1024:
            raise ValueError(f"max_bytes must be at least 65536, got {max_bytes}")
        if not 0.01 <= flush_interval_s <= 1.0:
            raise ValueError(f"flush_interval_s must be within 0.01 … 1.0 s, got {flush_interval_s}")
        self.session_id = session_id or default_session_id()
        self.session_dir = Path(directory) / self.session_id
        self._max_bytes = int(max_bytes)
        self._max_total_bytes = max_total_bytes
        self._flush_interval_s = float(flush_interval_s)
        self._drain_interval_s = min(0.05, self._flush_interval_s / 4)
        self._queue_max = int(queue_max)
        self._compression = _resolve_compression(compression)
        self._fsync = fsync
        self._opener = opener or (lambda path: open(path, "xb"))
        self._stem = f"{self.session_id}-{series}" if series else self.session_id
        self.extra_bytes = extra_bytes
        self._metadata = {
            "session_id": self.session_id,
            "started_unix_s": repr(time.time()),
            "started_monotonic_s": repr(time.monotonic()),
            "library": _LIBRARY,
        }
        if series:
            self._metadata["series"] = series
        for key, value in (metadata or {}).items():
            self._metadata[str(key)] = value if isinstance(value, str) else json.dumps(value, default=_json_default)
        self._encode = json.JSONEncoder(separators=(",", ":"), allow_nan=False, default=_json_default).encode

        self._queue: collections.deque = collections.deque()
        self._accepting = True
        self._dropped = 0
        self._bad = 0
        self._bad_channels: set[str] = set()
        self._messages = 0
        self._closed_bytes = 0    # bytes of finished parts
        self._part = -1
        self._file: BinaryIO | None = None
        self._writer: Any = None  # mcap.writer.Writer of the open part
        self._channel_ids: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self._error: str | None = None
        self._chunk_start_t: float | None = None
        self.files: list[Path] = []
        try:
            self.session_dir.mkdir(parents=True, exist_ok=True)
            self._open_part()
        except OSError as exc:
            raise RecordingError(f"recording: cannot create {self.session_dir}: {exc.strerror or exc}") from exc
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="grasplook-recorder", daemon=True)
        self._thread.start()

    # -- the hot path -------------------------------------------------------------------

    def write(self, channel: str, t_s: float, message: dict) -> None:
        """Queue one message. Never blocks, never raises; ``message`` must not be mutated afterwards."""
        if not self._accepting:
            return
        if len(self._queue) >= self._queue_max:
            self._dropped += 1
            return
        self._queue.append((channel, t_s, message))

    # -- control ------------------------------------------------------------------------

    @property
    def recording(self) -> bool:
        return self._accepting

    @property
    def queue_len(self) -> int:
        """Messages waiting for the writer thread (cheaper than ``status``)."""
        return len(self._queue)

    @property
    def status(self) -> RecorderStatus:
        current = 0
        if self._file is not None:
            try:
                current = self._file.tell()
            except (OSError, ValueError):
                current = 0
        return RecorderStatus(
            recording=self._accepting,
            session_dir=str(self.session_dir),
            path=str(self.files[-1]) if self._file is not None and self.files else None,
            files=len(self.files),
            bytes_written=self._closed_bytes + current,
            messages=self._messages,
            dropped=self._dropped,
            bad_messages=self._bad,
            queue_len=len(self._queue),
            error=self._error,
        )

    def close(self, timeout_s: float = 10.0) -> RecorderStatus:
        """Write what is queued, finish the current part and stop. Blocks (call it via
        ``asyncio.to_thread`` from the event loop). Safe to call twice."""
        self._accepting = False
        self._stop.set()
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            log.error("recording: writer thread did not finish within %.1f s; %s may lack its summary",
                      timeout_s, self.files[-1] if self.files else self.session_dir)
        return self.status

    def __enter__(self) -> "SessionRecorder":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    # -- the writer thread --------------------------------------------------------------

    def _run(self) -> None:
        next_flush = time.monotonic() + self._flush_interval_s
        try:
            while True:
                stopping = self._stop.wait(self._drain_interval_s)
                self._drain()
                if self._writer is None:      # failed
                    return
                now = time.monotonic()
                if stopping or now >= next_flush:
                    self._flush()
                    next_flush = now + self._flush_interval_s
                    self._maybe_roll()
                if stopping and not self._queue:
                    break
            self._finish_part()
        except OSError as exc:
            self._fail(exc)
        except Exception as exc:  # a bug here must not go unnoticed, nor reach the control loop
            log.exception("recording: writer thread crashed")
            self._fail(exc)

    def _drain(self) -> None:
        queue = self._queue
        n = 0
        while queue and self._writer is not None:
            channel, t_s, message = queue.popleft()
            self._write_one(channel, t_s, message)
            n += 1
            if n % 16 == 0:
                time.sleep(0)  # hand the GIL back so the control loop is never held for long

    def _write_one(self, channel: str, t_s: float, message: dict) -> None:
        try:
            data = self._encode(message).encode()
            log_time = max(0, int(t_s * 1e9))
        except (TypeError, ValueError, OverflowError) as exc:
            self._bad += 1
            if channel not in self._bad_channels:
                self._bad_channels.add(channel)
                log.warning("recording: dropping a %r message that is not JSON-encodable (%s); "
                            "further ones on this channel are only counted", channel, exc)
            return
        channel_id = self._channel_ids.get(channel)
        if channel_id is None:
            channel_id = self._register(channel)
        seq = self._sequence.get(channel, 0)
        self._sequence[channel] = seq + 1
        self._writer.add_message(channel_id, log_time, data, log_time, sequence=seq)
        self._messages += 1
        # Chunks also end by recorded time, so a file written faster than real time (a replay
        # or a synthetic session) is as recoverable as a live one.
        if self._chunk_start_t is None:
            self._chunk_start_t = t_s
        elif abs(t_s - self._chunk_start_t) >= self._flush_interval_s:
            self._flush()
            self._maybe_roll()

    def _register(self, channel: str) -> int:
        name, data = schema_bytes(channel)
        schema_id = self._writer.register_schema(name=name, encoding="jsonschema", data=data)
        channel_id = self._writer.register_channel(topic=channel, message_encoding="json", schema_id=schema_id)
        self._channel_ids[channel] = channel_id
        return channel_id

    def _open_part(self) -> None:
        from mcap.writer import CompressionType, Writer

        self._part += 1
        path = self.session_dir / f"{self._stem}-{self._part:04d}.mcap"
        self._file = self._opener(str(path))
        self.files.append(path)
        self._writer = Writer(
            self._file,
            chunk_size=8 * 2**20,  # chunks end at each flush, not by size
            compression={"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                         "none": CompressionType.NONE}[self._compression],
        )
        self._writer.start(profile="", library=_LIBRARY)
        self._channel_ids = {}
        for channel in SCHEMAS:  # every part lists the standard channels up front
            self._register(channel)
        self._writer.add_metadata("grasplook_session", {**self._metadata, "part": str(self._part)})
        self._flush()

    def _flush(self) -> None:
        self._chunk_start_t = None
        self._writer.flush()
        assert self._file is not None
        self._fsync_file(self._file)

    def _fsync_file(self, file: BinaryIO) -> None:
        if not self._fsync:
            return
        try:
            fd = file.fileno()
        except (AttributeError, OSError, ValueError):
            return  # not backed by a file descriptor (tests); flushed is all we can do
        os.fsync(fd)

    def _maybe_roll(self) -> None:
        assert self._file is not None  # a part is open
        size = self._file.tell()
        total = self._closed_bytes + size + (self.extra_bytes() if self.extra_bytes is not None else 0)
        if self._max_total_bytes is not None and total >= self._max_total_bytes:
            self._finish_part()
            self._stop_with(f"max_total_bytes {self._max_total_bytes} reached")
            log.warning("recording: stopped, session %s reached max_total_bytes", self.session_dir)
            return
        if size >= self._max_bytes:
            self._finish_part()
            self._open_part()

    def _finish_part(self) -> None:
        writer, file = self._writer, self._file
        self._writer = None
        if writer is None:
            return
        writer.finish()
        assert file is not None  # opened with the writer
        file.flush()
        self._fsync_file(file)
        self._closed_bytes += file.tell()
        file.close()
        self._file = None

    def _stop_with(self, reason: str) -> None:
        self._accepting = False
        self._error = reason
        self._queue.clear()
        self._writer = None

    def _fail(self, exc: BaseException) -> None:
        where = self.files[-1] if self.files else self.session_dir
        reason = f"{where}: {getattr(exc, 'strerror', None) or exc}"
        log.error("recording: stopped after a write error: %s (data up to the last flush is kept)", reason)
        self._stop_with(reason)
        file, self._file = self._file, None
        if file is not None:
            try:
                self._closed_bytes += file.tell()
                file.close()
            except OSError as close_exc:  # the disk is already failing; we logged the cause above
                log.debug("recording: closing %s after the error failed too: %s", where, close_exc)


def _resolve_compression(name: str) -> str:
    if name not in ("zstd", "lz4", "none"):
        raise ValueError(f"compression must be zstd, lz4 or none, got {name!r}")
    module = {"zstd": "zstandard", "lz4": "lz4"}.get(name)
    if module is not None:
        try:
            __import__(module)
        except ImportError:
            log.info("recording: %s not installed, writing uncompressed chunks", module)
            return "none"
    return name
