"""One camera's video files: frames in, mp4 (H.264 or AV1, yuv420p) out, through PyAV.

Frame ``j`` of a file has pts ``j`` in a time base of ``1 / fps``, so it decodes at exactly
``j / fps`` s: an episode whose first frame is frame ``j0`` of the file has
``from_timestamp = j0 / fps``, and its row ``k`` is at ``from_timestamp + k / fps``, the time
lerobot's loader asks for. No B-frames (decode order = presentation order, no edit-list
shift) and a keyframe every 2 frames (``g=2``, lerobot's default: random access costs at most
one extra frame decoded).

A file is finished after the episode that takes it past ``video_files_size_in_mb`` and the
next episode starts ``file_index + 1`` (lerobot's rule; files never split an episode).
"""

from __future__ import annotations

import dataclasses
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

#: --vcodec → (PyAV encoder, options). H.264 is the default: every FFmpeg, OpenCV build, browser
#: and torchvision/torchcodec decodes it, where AV1 often needs a newer FFmpeg than a lab has.
CODECS: dict[str, tuple[str, dict[str, str]]] = {
    "h264": ("libx264", {"g": "2", "bf": "0", "crf": "23", "preset": "veryfast"}),
    "av1": ("libsvtav1", {"g": "2", "crf": "30", "preset": "12"}),
}
PIX_FMT = "yuv420p"


def even_size(width_px: int, height_px: int) -> tuple[int, int]:
    """yuv420p needs even sides: one column / row is dropped from odd ones."""
    return width_px - width_px % 2, height_px - height_px % 2


@dataclasses.dataclass(frozen=True)
class Segment:
    """Where one episode lies in this camera's files."""

    chunk_index: int
    file_index: int
    from_timestamp: float
    to_timestamp: float


class CameraVideo:
    """Write one camera's frames as consecutive episodes. ``path_for(chunk, file)`` names a file."""

    def __init__(self, path_for, fps: int, width_px: int, height_px: int, vcodec: str = "h264",
                 max_file_mb: float = 200.0, chunks_size: int = 1000) -> None:
        if vcodec not in CODECS:
            raise ValueError(f"vcodec must be one of {sorted(CODECS)}, got {vcodec!r}")
        self.path_for = path_for
        self.fps = fps
        self.width_px, self.height_px = even_size(width_px, height_px)
        self.vcodec = vcodec
        self.max_bytes = max_file_mb * 1e6
        self.chunks_size = chunks_size
        self.chunk_index = 0
        self.file_index = 0
        self._container: Any = None
        self._stream: Any = None
        self._frames_in_file = 0
        self._episode_first = 0
        self._bytes = 0
        self.first_path: Path | None = None

    def _open(self) -> None:
        import av

        path = Path(self.path_for(self.chunk_index, self.file_index))
        path.parent.mkdir(parents=True, exist_ok=True)
        self.first_path = self.first_path or path
        encoder, options = CODECS[self.vcodec]
        self._container = av.open(str(path), "w")
        stream = self._container.add_stream(encoder, rate=self.fps, options=dict(options))
        stream.width, stream.height, stream.pix_fmt = self.width_px, self.height_px, PIX_FMT
        stream.time_base = Fraction(1, self.fps)
        self._stream = stream
        self._frames_in_file = 0
        self._bytes = 0

    def add(self, bgr: np.ndarray) -> None:
        """One frame, (H, W, 3) uint8 BGR (as OpenCV decodes a JPEG), cropped to the even size."""
        import av

        if self._container is None:
            self._open()
        image = np.ascontiguousarray(bgr[: self.height_px, : self.width_px])
        frame = av.VideoFrame.from_ndarray(image, format="bgr24")
        frame.pts = self._frames_in_file
        frame.time_base = Fraction(1, self.fps)
        self._mux(self._stream.encode(frame))
        self._frames_in_file += 1

    def _mux(self, packets) -> None:
        for packet in packets:
            self._bytes += packet.size
            self._container.mux(packet)

    def end_episode(self) -> Segment:
        """Close the episode just added; start a new file for the next if this one is full."""
        first, last = self._episode_first, self._frames_in_file
        segment = Segment(self.chunk_index, self.file_index, first / self.fps, last / self.fps)
        self._episode_first = last
        if self._bytes >= self.max_bytes:
            self._finish()
            self.file_index += 1
            if self.file_index >= self.chunks_size:
                self.chunk_index, self.file_index = self.chunk_index + 1, 0
            self._episode_first = 0
        return segment

    def _finish(self) -> None:
        if self._container is not None:
            self._mux(self._stream.encode(None))
            self._container.close()
            self._container = None

    def close(self) -> None:
        self._finish()


def video_info(path: Path) -> dict:
    """The ``info`` of a video feature as lerobot's ``get_video_info`` reads it from the file."""
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        info = {"video.height": stream.height, "video.width": stream.width,
                "video.codec": stream.codec_context.codec.canonical_name, "video.pix_fmt": stream.pix_fmt,
                "video.is_depth_map": False, "video.fps": int(stream.base_rate or 0), "video.channels": 3}
        info["has_audio"] = bool(container.streams.audio)
    return info
