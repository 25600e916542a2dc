"""Read recorded sessions back, tolerating files cut off mid-write.

A daemon that crashed (or is still running) leaves a part file without its summary and
footer, possibly cut inside a record. ``read_recording`` reads every record up to the cut
and reports where it stopped in ``Recording.problems``; it never needs the summary.

A session directory holds one or more series of parts: the daemon's (``SESSION_ID-0000.mcap``,
...) and the camera frames' (``SESSION_ID-video-0000.mcap``, ..., written by the video
recorder's child process). In name order the daemon's parts come first, so the session's
metadata is theirs; each series is in time order per channel, and a channel that more than one
series holds is merged by time.
"""

from __future__ import annotations

import dataclasses
import json
import re
import struct
from pathlib import Path
from typing import IO, Iterable, Iterator, cast

from grasplook.trials.errors import SessionReadError

MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclasses.dataclass
class Recording:
    """Messages of one session, per channel, in file order (which is time order per channel;
    a channel found in more than one series of parts is merged by time).

    ``messages[channel]`` is a list of ``(t_s, message_dict)``; ``metadata`` is the first
    part's ``grasplook_session`` record (string values, JSON where the recorder encoded them);
    ``problems`` lists each file that ended early or held an undecodable message.
    """

    name: str
    paths: list[Path]
    metadata: dict[str, str]
    messages: dict[str, list[tuple[float, dict]]]
    problems: list[str]

    def channel(self, name: str) -> list[tuple[float, dict]]:
        return self.messages.get(name, [])

    def meta_json(self, key: str, default=None):
        """A metadata value that the recorder stored as JSON (e.g. ``hello``), decoded."""
        raw = self.metadata.get(key)
        if raw is None:
            return default
        try:
            return json.loads(raw)
        except ValueError:
            return raw


class _Truncated(Exception):
    def __init__(self, offset: int, clean: bool) -> None:
        super().__init__(f"ends at byte {offset} without its summary (unfinished: still being written, "
                         "or the recorder stopped abruptly)" if clean
                         else f"cut off at byte {offset} (file ends inside a record); read up to there")
        self.offset = offset
        self.clean = clean


class _ExactReader:
    """A file wrapper whose short read means 'the file ends here', not 'partial data'."""

    def __init__(self, raw) -> None:
        self._raw = raw
        self.offset = 0

    def read(self, n: int = -1) -> bytes:
        data = self._raw.read(n)
        if n is not None and n >= 0 and len(data) < n:
            # An empty one-byte read is the opcode of the next record: the file ends between records.
            raise _Truncated(self.offset + len(data), clean=(n == 1 and not data))
        self.offset += len(data)
        return data


def session_groups(path: str | Path) -> list[list[Path]]:
    """The sessions under a path: a ``.mcap`` file is one session (that part alone: a session's
    camera frames are in its ``-video-`` parts, so name the directory to read them too); a
    directory holding part files is one session (parts in name order: the daemon's series, then
    the cameras'); a directory of session directories is one session per subdirectory. Raises
    SessionReadError if nothing is found."""
    path = Path(path)
    if path.is_file():
        return [[path]]
    if not path.is_dir():
        raise SessionReadError(f"{path}: no such file or directory")
    direct = sorted(p for p in path.glob("*.mcap") if p.is_file())
    if direct:
        return [direct]
    groups = []
    for sub in sorted(p for p in path.iterdir() if p.is_dir()):
        parts = sorted(p for p in sub.glob("*.mcap") if p.is_file())
        if parts:
            groups.append(parts)
    if not groups:
        raise SessionReadError(f"{path}: no .mcap files in it or in its subdirectories")
    return groups


def iter_file(path: Path, channels: Iterable[str] | None, problems: list[str],
              metadata: dict[str, str]) -> Iterator[tuple[str, float, dict]]:
    """Yield ``(channel, t_s, message)`` from one MCAP file up to where it is readable.

    ``channels``: names to keep; a name ending in ``/`` keeps every channel under it (``video/``)."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import CRCValidationError, StreamReader

    wanted = set(channels) if channels is not None else None
    prefixes = tuple(c for c in wanted if c.endswith("/")) if wanted is not None else ()
    topics: dict[int, str] = {}
    bad_json = 0
    try:
        raw = open(path, "rb")
    except OSError as exc:
        raise SessionReadError(f"{path}: cannot open: {exc.strerror or exc}") from exc
    with raw:
        head = raw.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC[: len(head)]:
            raise SessionReadError(f"{path}: not an MCAP file (bad magic)")
        if len(head) < len(MCAP_MAGIC):
            problems.append(f"{path}: cut off at byte {len(head)} (inside the file magic); nothing recorded")
            return
        raw.seek(0)
        exact = _ExactReader(raw)
        reader = StreamReader(cast(IO[bytes], exact), validate_crcs=True, record_size_limit=2**30)
        try:
            for record in reader.records:
                if isinstance(record, Message):
                    topic = topics.get(record.channel_id)
                    if topic is None or (wanted is not None and topic not in wanted
                                         and not topic.startswith(prefixes or "\0")):
                        continue
                    try:
                        message = json.loads(record.data)
                    except ValueError:
                        bad_json += 1
                        continue
                    yield topic, record.log_time / 1e9, message
                elif isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Metadata) and record.name == "grasplook_session":
                    if not metadata:
                        metadata.update(record.metadata)
        except _Truncated as exc:
            problems.append(f"{path}: {exc}")
        except (struct.error, CRCValidationError, McapError, EOFError, RuntimeError, ValueError) as exc:
            # A damaged tail rather than a clean cut: a CRC mismatch or garbage length.
            problems.append(f"{path}: unreadable after byte {exact.offset} ({type(exc).__name__}: {exc}); "
                            "read up to there")
        except Exception as exc:  # zstandard.ZstdError and lz4 errors have no common base
            if type(exc).__module__.split(".")[0] not in ("zstandard", "zstd", "lz4", "mcap"):
                raise
            problems.append(f"{path}: unreadable chunk after byte {exact.offset} ({exc}); read up to there")
    if bad_json:
        problems.append(f"{path}: {bad_json} message(s) were not valid JSON and were skipped")


def part_series(path: Path) -> str:
    """The series a part file belongs to: its name without the part number
    (``S-0003.mcap`` → ``S``, ``S-video-0000.mcap`` → ``S-video``)."""
    return re.sub(r"-\d{4,}$", "", path.stem)


def read_recording(paths: list[Path] | str | Path, channels: Iterable[str] | None = None) -> Recording:
    """Read one session (its part files, in order). ``channels`` limits what is decoded."""
    if not isinstance(paths, list):
        groups = session_groups(paths)
        if len(groups) != 1:
            raise SessionReadError(f"{paths}: holds {len(groups)} sessions; read them one by one")
        paths = groups[0]
    channels = list(channels) if channels is not None else None
    messages: dict[str, list[tuple[float, dict]]] = {}
    problems: list[str] = []
    metadata: dict[str, str] = {}
    series_of: dict[str, set[str]] = {}  # channel → the series of parts it came from
    for path in paths:
        series, seen = part_series(Path(path)), set()
        for topic, t_s, message in iter_file(Path(path), channels, problems, metadata):
            messages.setdefault(topic, []).append((t_s, message))
            seen.add(topic)
        for topic in seen:
            series_of.setdefault(topic, set()).add(series)
    for topic, series_set in series_of.items():
        if len(series_set) > 1:
            messages[topic].sort(key=lambda entry: entry[0])  # stable: equal times keep file order
    name = metadata.get("session_id") or Path(paths[0]).parent.name or Path(paths[0]).stem
    return Recording(name=name, paths=[Path(p) for p in paths], metadata=metadata,
                     messages=messages, problems=problems)
