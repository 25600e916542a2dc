"""``export_lerobot``: recorded sessions → one LeRobot v3.0 dataset directory.

First every session is read (streams.py), cut into spans (episodes.py) and planned onto the
fps grid (plan.py), so a refused gap or a missing stream stops the export before any video
is encoded. Then writer.py writes the episodes, session by session. All of it goes into a
hidden directory beside ``out`` that is renamed to ``out`` only once complete: after a failure
(or Ctrl-C) nothing named ``out`` exists.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import time
from pathlib import Path
from typing import Callable

from grasplook.trials.lerobot import layout
from grasplook.trials.lerobot.episodes import MODES, cut
from grasplook.trials.lerobot.errors import DamagedSessionError, MissingStreamError, NoEpisodesError, OutputExistsError
from grasplook.trials.lerobot.plan import GAP_POLICIES, EpisodePlan, SpanRequest, plan_span
from grasplook.trials.lerobot.streams import SessionStreams, read_streams
from grasplook.trials.lerobot.video import CODECS
from grasplook.trials.lerobot.writer import DatasetWriter
from grasplook.trials.reader import session_groups


@dataclasses.dataclass(frozen=True)
class ExportOptions:
    """The command's options (cli.py documents each). ``cameras`` None: every camera that all
    sessions recorded."""

    fps: int = 30
    cameras: tuple[str, ...] | None = None
    episodes: str = "trials"
    task: str | None = None
    repo_id: str = "local/grasplook"
    max_gap_ms: float = 100.0
    on_gap: str = "refuse"
    successful_only: bool = False
    allow_truncated: bool = False
    vcodec: str = "h264"
    min_episode_frames: int = 2

    def check(self) -> None:
        """ValueError naming the option, for our own misuse (the CLI checks first)."""
        if not 1 <= self.fps <= 1000:
            raise ValueError(f"fps must be 1 … 1000, got {self.fps}")
        if self.episodes not in MODES:
            raise ValueError(f"episodes must be one of {MODES}, got {self.episodes!r}")
        if self.on_gap not in GAP_POLICIES:
            raise ValueError(f"on_gap must be one of {GAP_POLICIES}, got {self.on_gap!r}")
        if self.vcodec not in CODECS:
            raise ValueError(f"vcodec must be one of {sorted(CODECS)}, got {self.vcodec!r}")
        if not self.max_gap_ms > 0:
            raise ValueError(f"max_gap_ms must be > 0, got {self.max_gap_ms}")


@dataclasses.dataclass
class ExportSummary:
    out: Path
    sessions: int
    episodes: int
    frames: int
    fps: int
    cameras: tuple[str, ...]
    tasks: list[str]
    skipped: list[str]
    elapsed_s: float

    @property
    def duration_s(self) -> float:
        return self.frames / self.fps


def _check_session(streams: SessionStreams, options: ExportOptions, notes: list[str]) -> None:
    if streams.problems:
        if not options.allow_truncated:
            raise DamagedSessionError("; ".join(streams.problems) + ". The recording is damaged (a daemon killed "
                                      "mid-write?); pass --allow-truncated to export what is readable")
        notes.extend(f"{streams.name}: read up to a damaged tail: {p}" for p in streams.problems)
    if len(streams.robot) == 0:
        raise MissingStreamError(f"{streams.name} ({streams.paths[0]}): no robot state recorded")
    if streams.commands_without_q:
        raise MissingStreamError(f"{streams.name}: its {streams.commands_without_q} target messages lack q_rad (the "
                                 "joint targets sent): recorded by a GraspLook older than the LeRobot export")


def _cameras(all_streams: list[SessionStreams], requested: tuple[str, ...] | None, notes: list[str]) -> tuple[str, ...]:
    if requested is not None:
        for streams in all_streams:
            missing = [c for c in requested if c not in streams.frames_t_s]
            if missing:
                recorded = ", ".join(sorted(streams.frames_t_s)) or "none"
                raise MissingStreamError(f"{streams.name}: camera(s) {', '.join(missing)} not recorded "
                                         f"(recorded: {recorded}; [[video]] record_rate_hz)")
        return requested
    common = sorted(c for c in all_streams[0].frames_t_s if all(c in s.frames_t_s for s in all_streams))
    left_out = sorted({c for s in all_streams for c in s.frames_t_s} - set(common))
    if left_out:
        notes.append(f"cameras {', '.join(left_out)} left out: not recorded in every session")
    return tuple(common)


def plan_sessions(groups: list[list[Path]], options: ExportOptions,
                  notes: list[str]) -> tuple[list[tuple[SessionStreams, list[EpisodePlan]]], tuple[str, ...]]:
    """Read and plan every session; raises before anything is written."""
    all_streams = []
    for paths in groups:
        streams = read_streams(paths)
        _check_session(streams, options, notes)
        all_streams.append(streams)
    cameras = _cameras(all_streams, options.cameras, notes)
    request = SpanRequest(options.fps, cameras, options.max_gap_ms / 1000.0, options.on_gap,
                          options.min_episode_frames)
    planned = []
    for streams in all_streams:
        spans = cut(streams, options.episodes, options.task, notes)
        if options.episodes == "trials" and not spans:
            notes.append(f"{streams.name}: no finished trial (trial_start … trial_stop) in it")
        if options.successful_only:
            for span in spans:
                if not span.success:
                    notes.append(f"{span.describe()} left out: outcome {span.outcome} (--successful-only)")
            spans = [s for s in spans if s.success]
        planned.append((streams, [p for span in spans for p in plan_span(streams, span, request, notes)]))
    return planned, cameras


def export_lerobot(sessions: list[str | Path], out: str | Path, options: ExportOptions | None = None,
                   on_total: Callable[[int], None] = lambda n: None,
                   on_rows: Callable[[int], None] = lambda n: None) -> ExportSummary:
    """Export ``sessions`` (files, session directories or directories of sessions) to ``out``.
    ``on_total(rows)`` is called once planning is done, ``on_rows(n)`` as rows are written (progress)."""
    options = options or ExportOptions()
    options.check()
    started = time.monotonic()
    out = Path(out)
    if out.exists() or out.is_symlink():
        raise OutputExistsError(f"--out {out}: exists already; the export writes a new directory only "
                                "(remove it or choose another name)")
    groups = [group for session in sessions for group in session_groups(session)]
    notes: list[str] = []
    planned, cameras = plan_sessions(groups, options, notes)
    n_rows = sum(len(p) for _, plans in planned for p in plans)
    if n_rows == 0:
        what = {"trials": "no finished trial", "engaged": "no engagement",
                "session": "no robot state"}[options.episodes]
        raise NoEpisodesError(f"nothing to export: {what} in {len(groups)} session(s) under --episodes "
                              f"{options.episodes}" + "".join(f"\n  {n}" for n in notes))
    on_total(n_rows * max(1, len(cameras)))
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.parent / f".{out.name}.partial-{os.getpid()}"
    partial.mkdir()
    try:
        writer = DatasetWriter(partial, options.fps, cameras, options.vcodec, on_rows)
        for streams, plans in planned:
            writer.add_session(streams, plans)
        model = planned[0][0].metadata.get("robot_model", "ur")
        provenance = {"generator": "grasplook export lerobot", "repo_id": options.repo_id,
                      "sessions": [s.name for s, _ in planned], "options": dataclasses.asdict(options),
                      "skipped": notes}
        writer.finish(layout.ROBOT_TYPE.format(model=model), provenance)
        os.rename(partial, out)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    return ExportSummary(out, len(groups), len(writer.episode_rows), writer.total_frames, options.fps, cameras,
                         list(writer.tasks), notes, time.monotonic() - started)
