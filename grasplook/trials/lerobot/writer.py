"""Write planned episodes into a dataset directory: data rows, videos, per-episode metadata and
stats, then the meta files. The second pass over each session's file happens here: only the
JPEGs some row shows are decoded, each once, and handed to that camera's encoder in row order."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from grasplook.trials.lerobot import features as F
from grasplook.trials.lerobot import layout, stats
from grasplook.trials.lerobot.errors import DamagedSessionError
from grasplook.trials.lerobot.plan import EpisodePlan
from grasplook.trials.lerobot.streams import SessionStreams, iter_jpegs
from grasplook.trials.lerobot.video import CameraVideo, video_info


def decode_jpeg(jpeg: bytes, size: tuple[int, int] | None) -> np.ndarray | None:
    """(H, W, 3) uint8 BGR, resized to ``size`` (width, height) if it differs; None if undecodable."""
    import cv2

    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        return None
    if size is not None and (image.shape[1], image.shape[0]) != size:
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    return image


class DatasetWriter:
    """``root``: the (temporary) dataset directory; ``on_rows(n)``: progress, rows written."""

    def __init__(self, root: Path, fps: int, cameras: tuple[str, ...], vcodec: str,
                 on_rows: Callable[[int], None] = lambda n: None) -> None:
        self.root = root
        self.fps = fps
        self.cameras = cameras
        self.vcodec = vcodec
        self.on_rows = on_rows
        self.schema = layout.data_schema({name: len(names) for name, names in F.VECTOR_NAMES.items()})
        self.data = layout.DataFiles(root, self.schema)
        self.videos: dict[str, CameraVideo] = {}
        self.sizes: dict[str, tuple[int, int]] = {}   # camera → (width, height) px of its first frame
        self.tasks: dict[str, int] = {}
        self.episode_rows: list[dict] = []
        self.episode_stats: list[dict] = []
        self.total_frames = 0

    # --- one session ---------------------------------------------------------------------
    def add_session(self, streams: SessionStreams, plans: list[EpisodePlan]) -> None:
        first_row = len(self.episode_rows)
        for plan in plans:
            self._add_rows(plan)
        if self.cameras and plans:
            self._add_videos(streams, plans, self.episode_rows[first_row:], self.episode_stats[first_row:])

    def _add_rows(self, plan: EpisodePlan) -> None:
        n = len(plan)
        episode_index = len(self.episode_rows)
        task_index = self.tasks.setdefault(plan.span.task, len(self.tasks))
        frame_index = np.arange(n, dtype=np.int64)
        index_columns: dict[str, np.ndarray] = {
            "timestamp": (frame_index / self.fps).astype(np.float32), "frame_index": frame_index,
            "episode_index": np.full(n, episode_index, dtype=np.int64), "index": self.total_frames + frame_index,
            "task_index": np.full(n, task_index, dtype=np.int64)}
        chunk_index, file_index = self.data.write(layout.episode_table(plan.vectors, index_columns, self.schema))
        ep_stats = {name: stats.vector_stats(values) for name, values in plan.vectors.items()}
        ep_stats.update({name: stats.vector_stats(values) for name, values in index_columns.items()})
        span = plan.span
        self.episode_rows.append({
            "episode_index": episode_index, "tasks": [span.task], "length": n,
            "data/chunk_index": chunk_index, "data/file_index": file_index,
            "dataset_from_index": self.total_frames, "dataset_to_index": self.total_frames + n,
            "grasplook/session": span.session, "grasplook/trial_id": span.trial_id,
            "grasplook/outcome": span.outcome, "grasplook/success": span.success,
            "grasplook/attempt": span.attempt, "grasplook/participant": span.participant,
            "grasplook/mode": span.mode, "grasplook/part": plan.part,
            "grasplook/start_s": float(plan.grid_s[0]),
        })
        self.episode_stats.append(ep_stats)
        self.total_frames += n
        if not self.cameras:
            self.on_rows(n)

    def _add_videos(self, streams: SessionStreams, plans: list[EpisodePlan], rows: list[dict],
                    ep_stats: list[dict]) -> None:
        lengths = [len(p) for p in plans]
        ends = np.cumsum(lengths)
        samples = [set(stats.sample_indices(n).tolist()) for n in lengths]
        for camera in self.cameras:
            schedule = np.concatenate([p.frames[camera] for p in plans])
            suffix_min = np.minimum.accumulate(schedule[::-1])[::-1]
            self._camera_pass(streams, camera, schedule, suffix_min, ends, samples, rows, ep_stats)

    def _camera_pass(self, streams, camera, schedule, suffix_min, ends, samples, rows, ep_stats) -> None:
        key = F.video_key(camera)
        needed = set(schedule.tolist())
        cache: dict[int, np.ndarray] = {}
        pos, episode, sampled = 0, 0, []
        for _camera, ordinal, jpeg in iter_jpegs(streams.paths, {camera}):
            if ordinal not in needed:
                continue
            image = decode_jpeg(jpeg, self.sizes.get(camera))
            if image is None:
                raise DamagedSessionError(f"{streams.name}: camera {camera!r} frame {ordinal} is not a decodable JPEG")
            self.sizes.setdefault(camera, (image.shape[1], image.shape[0]))
            cache[ordinal] = image
            while pos < len(schedule) and int(schedule[pos]) in cache:
                frame = cache[int(schedule[pos])]
                video = self._video(camera)
                video.add(frame)
                row_in_episode = pos - (int(ends[episode - 1]) if episode else 0)
                if row_in_episode in samples[episode]:
                    sampled.append(stats.shrink_for_stats(frame[: video.height_px, : video.width_px, ::-1]))
                pos += 1
                self.on_rows(1)
                if pos == ends[episode]:
                    segment = video.end_episode()
                    rows[episode].update({f"videos/{key}/chunk_index": segment.chunk_index,
                                          f"videos/{key}/file_index": segment.file_index,
                                          f"videos/{key}/from_timestamp": segment.from_timestamp,
                                          f"videos/{key}/to_timestamp": segment.to_timestamp})
                    ep_stats[episode][key] = stats.image_stats(sampled)
                    episode, sampled = episode + 1, []
                if pos < len(schedule):
                    for old in [o for o in cache if o < suffix_min[pos]]:
                        del cache[old]
        if pos < len(schedule):
            raise DamagedSessionError(f"{streams.name}: camera {camera!r} frame {int(schedule[pos])} could not be "
                                      "read back from the file")

    def _video(self, camera: str) -> CameraVideo:
        video = self.videos.get(camera)
        if video is None:
            width, height = self.sizes[camera]
            key = F.video_key(camera)
            video = CameraVideo(lambda c, f: self.root / layout.VIDEO_PATH.format(video_key=key, chunk_index=c,
                                                                                    file_index=f),
                                self.fps, width, height, self.vcodec, layout.VIDEO_FILES_SIZE_IN_MB, layout.CHUNKS_SIZE)
            self.videos[camera] = video
        return video

    # --- the end -------------------------------------------------------------------------
    def finish(self, robot_type: str, provenance: dict) -> dict:
        """Close every file and write meta/; returns info.json's document."""
        self.data.close()
        videos = {}
        for camera in self.cameras:
            video = self.videos[camera]
            video.close()
            assert video.first_path is not None
            videos[F.video_key(camera)] = F.video_feature(video.height_px, video.width_px, video_info(video.first_path))
        for row, ep_stats in zip(self.episode_rows, self.episode_stats):
            row.update(stats.flat_columns(ep_stats))
            row.update({"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
        info = layout.info_json(fps=self.fps, features=F.features(videos), total_episodes=len(self.episode_rows),
                                total_frames=self.total_frames, total_tasks=len(self.tasks), robot_type=robot_type,
                                has_videos=bool(self.cameras))
        layout.write_json(self.root / layout.INFO_PATH, info)
        layout.write_json(self.root / layout.STATS_PATH, stats.as_json(stats.aggregate(self.episode_stats)))
        layout.write_tasks(self.root, list(self.tasks))
        layout.write_episodes(self.root, self.episode_rows)
        layout.write_json(self.root / "meta" / "grasplook.json", provenance)
        return info
