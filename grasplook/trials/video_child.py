"""The video recorder's child process: camera frames from the pipe into the session's
``SESSION_ID-video-NNNN.mcap`` parts.

It runs a SessionRecorder of its own (series ``video``: same flush and fsync cadence, part
size, compression and error handling as the daemon's recorder), so everything that costs CPU
per recorded frame — base64, JSON, chunk compression, the writes — happens here, at nice +10
and off the control CPU (lower_thread_priority), with an interpreter lock of its own.

Counters go back through shared memory (``counters``, ``error``), which the parent reads for
``/health`` without asking the child anything. The child ends on the parent's end marker or
when the pipe closes (the daemon gone), and on SIGTERM (a service stop that signals the whole
group): in each case it writes what it has and finishes its part file (summary and footer).
SIGINT is ignored: Ctrl-C reaches the whole process group, but the parent decides when the
recording ends and still sends frames while it shuts down.
"""

from __future__ import annotations

import logging
import signal
import time
from pathlib import Path

from grasplook.trials.video_frames import camera_of, compressed_image, unpack_frame

log = logging.getLogger("grasplook.trials.video_recorder")

# Slots of the shared counter array.
MESSAGES, BYTES, FILES, DROPPED, FINISHED = range(5)
COUNTERS = 5
ERROR_BYTES = 512

#: Frames the child's writer thread may have queued before the child stops reading the pipe:
#: a slow disk then fills the pipe and the parent's bounded queue, which drops and counts.
QUEUED_FRAMES_MAX = 64
POLL_S = 0.25


class _Terminated(Exception):
    """SIGTERM arrived: finish the file and exit."""


def _on_sigterm(signum, frame) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # one is enough; let the close run
    raise _Terminated()


def _set_error(error, text: str) -> None:
    data = text.encode(errors="replace")[: ERROR_BYTES - 1]
    error[: len(data)] = data
    error[len(data)] = b"\0"


def serve(conn, counters, error, options: dict) -> None:
    """The child's entry (spawned): see the module docstring. ``options``: the recorder's
    keyword arguments plus ``directory``, ``log_level`` and ``log_format``."""
    from grasplook import logs
    from grasplook.trials.errors import RecordingError
    from grasplook.trials.recorder import SessionRecorder
    from grasplook.video.priority import lower_thread_priority
    from grasplook.vision.runtime.child import set_process_name

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    options = dict(options)
    logs.configure(options.pop("log_level", "info"), options.pop("log_format", "text"))
    set_process_name("grasplook-video-rec")
    lower_thread_priority()
    directory = Path(options.pop("directory"))
    try:
        recorder = SessionRecorder(directory, series="video", queue_max=10 * QUEUED_FRAMES_MAX, **options)
    except (RecordingError, ValueError) as exc:
        log.error("video recording disabled: %s", exc)
        _set_error(error, str(exc))
        return
    signal.signal(signal.SIGTERM, _on_sigterm)  # from here on there is a file to finish
    dropped = 0

    def publish() -> None:
        status = recorder.status
        counters[MESSAGES], counters[BYTES], counters[FILES] = status.messages, status.bytes_written, status.files
        counters[DROPPED] = dropped + status.dropped
        if status.error:
            _set_error(error, status.error)

    try:
        while True:
            publish()
            if not conn.poll(POLL_S):
                continue
            data = conn.recv_bytes()
            if not data:
                break  # the parent's end marker
            try:
                channel, t_s, jpeg = unpack_frame(data)
            except ValueError as exc:  # a bug on the sending side; one frame lost, not the recording
                dropped += 1
                log.warning("video recorder: %s; frame dropped", exc)
                continue
            while recorder.queue_len >= QUEUED_FRAMES_MAX and recorder.recording:
                time.sleep(0.005)
            if not recorder.recording:  # stopped on a write error: counted, not silently lost
                dropped += 1
                continue
            recorder.write(channel, t_s, compressed_image(camera_of(channel), t_s, jpeg))
    except (EOFError, OSError):
        log.debug("video recorder: the daemon closed the pipe; finishing the file")
    except _Terminated:
        log.info("video recorder: SIGTERM; finishing the file")
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        recorder.close()
        publish()
        counters[FINISHED] = 1
