"""One session's recorded streams as time-sorted numpy arrays (the export's first pass).

Everything but the video pixels is held in memory: robot state, joint targets, gripper, haptic
samples with their force replies, events, and for each camera the capture time of every
recorded frame. The JPEGs stay in the file; a second pass (``iter_jpegs``) reads the ones the
episodes use. Times are the daemon's monotonic clock (the MCAP log time), s.
"""

from __future__ import annotations

import base64
import dataclasses
from pathlib import Path
from typing import Iterator

import numpy as np

from grasplook.trials.channels import VIDEO_PREFIX
from grasplook.trials.reader import iter_file

_CHANNELS = ("robot", "target", "gripper", "haptic", "events")


@dataclasses.dataclass
class Series:
    """Samples of one stream: ``t_s`` (N,) sorted, ``values`` (N, D) float64 in the same order."""

    t_s: np.ndarray
    values: np.ndarray

    @classmethod
    def build(cls, times: list[float], rows: list, width: int) -> "Series":
        t_s = np.asarray(times, dtype=np.float64)
        values = np.asarray(rows, dtype=np.float64).reshape(len(times), width)
        order = np.argsort(t_s, kind="stable")
        return cls(t_s[order], values[order])

    def __len__(self) -> int:
        return len(self.t_s)


@dataclasses.dataclass
class SessionStreams:
    """``robot`` q (6) rad + tcp pose (6); ``commands`` sent joint targets (6) rad; ``gripper``
    command, reported position (closed fractions); ``haptic`` position (3) m + lever, force (3) N +
    gripper force N, engaged, following (NaN where the recording has no reply fields);
    ``events`` (t_s, event dict) in time order; ``frames_t_s[camera]`` capture times in file order."""

    name: str
    paths: list[Path]
    robot: Series
    commands: Series
    commands_without_q: int
    gripper: Series
    haptic: Series
    events: list[tuple[float, dict]]
    frames_t_s: dict[str, np.ndarray]
    problems: list[str]
    metadata: dict[str, str]

    @property
    def start_s(self) -> float:
        return float(self.robot.t_s[0]) if len(self.robot) else 0.0

    @property
    def end_s(self) -> float:
        return float(self.robot.t_s[-1]) if len(self.robot) else 0.0


def _number(value, default: float = np.nan) -> float:
    return default if value is None else float(value)


def read_streams(paths: list[Path]) -> SessionStreams:
    """Read one session's part files (in order). Cut-off files are read up to the cut; each
    such place is listed in ``problems``."""
    robot_t: list[float] = []
    robot_rows: list[list[float]] = []
    cmd_t: list[float] = []
    cmd_rows: list = []
    cmd_missing = 0
    grip_t: list[float] = []
    grip_rows: list[tuple[float, float]] = []
    hap_t: list[float] = []
    hap_rows: list[list[float]] = []
    events: list[tuple[float, dict]] = []
    frames: dict[str, list[float]] = {}
    problems: list[str] = []
    metadata: dict[str, str] = {}
    for path in paths:
        for channel, t_s, m in iter_file(Path(path), (*_CHANNELS, VIDEO_PREFIX), problems, metadata):
            if channel == "robot":
                robot_t.append(t_s)
                robot_rows.append([*m["q_rad"], *m["tcp_pose"]])
            elif channel == "target":
                if m.get("q_rad") is None:
                    cmd_missing += 1
                else:
                    cmd_t.append(t_s)
                    cmd_rows.append(m["q_rad"])
            elif channel == "gripper":
                position = _number(m.get("position"))
                command = _number(m.get("command"), position)
                grip_t.append(t_s)
                grip_rows.append((command, position))
            elif channel == "haptic":
                force = m.get("force_n") or (np.nan,) * 3
                hap_t.append(t_s)
                hap_rows.append([*m["position_m"], _number(m.get("gripper"), 0.0), *force,
                                 _number(m.get("gripper_force_n")), _number(m.get("engaged")),
                                 _number(m.get("following"))])
            elif channel == "events":
                events.append((t_s, m))
            else:
                frames.setdefault(channel[len(VIDEO_PREFIX):], []).append(t_s)
    events.sort(key=lambda e: e[0])
    name = metadata.get("session_id") or Path(paths[0]).parent.name
    return SessionStreams(
        name=name, paths=[Path(p) for p in paths],
        robot=Series.build(robot_t, robot_rows, 12), commands=Series.build(cmd_t, cmd_rows, 6),
        commands_without_q=cmd_missing, gripper=Series.build(grip_t, grip_rows, 2),
        haptic=Series.build(hap_t, hap_rows, 10), events=events,
        frames_t_s={camera: np.asarray(t, dtype=np.float64) for camera, t in frames.items()}, problems=problems,
        metadata=metadata)


def iter_jpegs(paths: list[Path], cameras: set[str]) -> Iterator[tuple[str, int, bytes]]:
    """``(camera, ordinal, JPEG bytes)`` for every recorded frame of ``cameras``, in file order;
    ``ordinal`` counts that camera's frames from 0, as ``frames_t_s`` lists them."""
    counts = {camera: 0 for camera in cameras}
    problems: list[str] = []
    for path in paths:
        for channel, _t_s, m in iter_file(Path(path), [VIDEO_PREFIX + c for c in cameras], problems, {}):
            camera = channel[len(VIDEO_PREFIX):]
            ordinal = counts[camera]
            counts[camera] = ordinal + 1
            yield camera, ordinal, base64.b64decode(m["data"])
