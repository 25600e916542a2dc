"""Configuration of the perception runtime (``[perception]``) and the camera (``[camera]``).

The root config mounts ``PerceptionSettings`` and ``CameraSettings``; unknown keys are errors.
Units are in the key names. See docs/perception.md for how the fields interact.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

Vec3 = tuple[float, float, float]
Pose6 = tuple[float, float, float, float, float, float]


class MarkerSettings(BaseModel):
    """The paper's colour-marker experiment: the target's upper and lower parts are painted."""

    model_config = ConfigDict(extra="forbid")

    enabled: bool = Field(False, description="correct the vertical centre of `class_name` from its colour markers")
    class_name: str = Field("centrifuge_tube", description="the marked object's class")
    upper_hsv_lo: tuple[int, int, int] = Field((0, 120, 70), description="OpenCV HSV (H 0-179) lower bound of the upper part's colour; H lo > hi wraps around red")
    upper_hsv_hi: tuple[int, int, int] = Field((10, 255, 255), description="HSV upper bound of the upper part's colour")
    lower_hsv_lo: tuple[int, int, int] = Field((100, 120, 70), description="HSV lower bound of the lower part's colour (blue)")
    lower_hsv_hi: tuple[int, int, int] = Field((130, 255, 255), description="HSV upper bound of the lower part's colour")
    upper_offset_m: float = Field(0.04, description="object centre is this far BELOW the upper marker's centre (base z); 0.04 = top third of a 12 cm tube")
    lower_offset_m: float = Field(0.04, description="object centre is this far ABOVE the lower marker's centre (base z); 0.04 = bottom third of a 12 cm tube")
    min_pixels: int = Field(30, ge=1, description="a marker needs at least this many pixels with valid depth")


class PerceptionSettings(BaseModel):
    """Detection, depth centering, eye-in-hand transform, smoothing and tracking."""

    model_config = ConfigDict(extra="forbid")

    enabled: bool = Field(True, description="run perception (it is off anyway while no weights are configured)")
    detector: Literal["maskrcnn", "oracle"] = Field(
        "maskrcnn", description="maskrcnn: the trained model; oracle: the mock camera's ground truth (tests, benchmarks)")
    weights: str | None = Field(
        None, description="inference weights file from `grasplook export` (a .pt dict); empty/None = perception off")
    device: Literal["cpu", "cuda"] = Field("cpu", description="torch device for inference")
    torch_threads: int = Field(1, ge=1, description="torch intra-op threads; keep below the core count so the control loop keeps its timing")
    detector_process: bool = Field(True, description="run Mask R-CNN in a child process under SCHED_IDLE (false: in the daemon's perception thread, where torch shares the daemon's interpreter)")
    min_size: int | None = Field(None, ge=64, description="model input short side, px (None = from the weights file; 480 keeps 848x480 native)")
    max_size: int | None = Field(None, ge=64, description="model input long side limit, px (None = from the weights file)")
    score_threshold: float | None = Field(None, ge=0.0, le=1.0, description="drop detections below this score (None = from the weights file)")
    mask_threshold: float | None = Field(
        None, gt=0.0, lt=1.0, description="mask probability above which a pixel is the instance's (None = from the weights file; 0.5 where it names none)")
    detections_per_image: int = Field(20, ge=1, description="at most this many detections per frame (the mask head cost grows with it)")
    rpn_post_nms_top_n: int = Field(300, ge=10, description="region proposals kept per frame at test time (torchvision default 1000)")
    max_rate_hz: float = Field(3.0, gt=0.0, description="process at most this many frames per second (3: above the 2 Hz that stale_s = 0.5 s needs, with margin)")

    distance_method: Literal["bbox", "mask"] = Field("mask", description="which distance gives the object position")
    center_pixel: Literal["box", "mask_centroid"] = Field("box", description="object centre pixel: box centre or mask centroid")
    depth_statistic: Literal["mean", "median", "trimmed"] = Field("mean", description="how depths are averaged (the paper: mean)")
    trim_fraction: float = Field(0.1, ge=0.0, lt=0.5, description="for `trimmed`: fraction cut at each end")
    depth_min_m: float = Field(0.1, ge=0.0, description="workspace range: depths nearer than this are rejected")
    depth_max_m: float = Field(1.2, gt=0.0, description="workspace range: depths farther than this are rejected")
    workspace_min_base_m: Vec3 | None = Field(
        None, description="bbox method: keep only pixels whose base-frame point is inside [min, max] (e.g. above the table top); None = no box")
    workspace_max_base_m: Vec3 | None = Field(None, description="upper corner of that base-frame box")
    bbox_band_m: float | None = Field(
        0.04, gt=0.0, description="bbox method: keep only depths within this of the box's median (drops objects behind); None = the paper's plain range filter")
    min_pixels: int = Field(20, ge=1, description="a distance needs at least this many valid depth pixels")
    pose_max_gap_s: float = Field(0.1, gt=0.0, description="drop a frame whose timestamp has no joint state within this time")

    filter: Literal["alpha", "one_euro", "none"] = Field("alpha", description="position smoothing per track")
    alpha: float = Field(0.3, gt=0.0, le=1.0, description="alpha filter gain per detection (the paper's filter)")
    one_euro_min_cutoff_hz: float = Field(1.0, gt=0.0, description="One Euro: cutoff when still")
    one_euro_beta: float = Field(0.5, ge=0.0, description="One Euro: cutoff increase per m/s of speed")
    one_euro_d_cutoff_hz: float = Field(1.0, gt=0.0, description="One Euro: derivative cutoff")
    match_radius_m: float = Field(0.05, gt=0.0, description="a detection joins a track of its class within this distance")
    track_expiry_s: float = Field(1.0, gt=0.0, description="a track in the camera's view but undetected this long leaves the twin")
    track_expiry_misses: int = Field(
        2, ge=0, description="... and missed in at least this many frames that saw it (slow perception keeps its tracks)")
    out_of_view_expiry_s: float = Field(
        30.0, gt=0.0, description="a track outside the camera's view (visible: false) stays this long since last detected")
    stale_s: float = Field(0.5, gt=0.0, description="a track undetected this long is flagged stale: true")
    min_hits: int = Field(1, ge=1, description="a track appears in the twin after this many detections")

    restart_initial_s: float = Field(0.5, gt=0.0, description="first wait before restarting after an error")
    restart_max_s: float = Field(10.0, gt=0.0, description="longest wait between restarts")
    markers: MarkerSettings = Field(default_factory=MarkerSettings)

    @model_validator(mode="after")
    def _check(self) -> "PerceptionSettings":
        if self.depth_max_m <= self.depth_min_m:
            raise ValueError("depth_max_m must be greater than depth_min_m")
        if (self.workspace_min_base_m is None) != (self.workspace_max_base_m is None):
            raise ValueError("workspace_min_base_m and workspace_max_base_m go together")
        if self.workspace_min_base_m is not None and any(
                lo >= hi for lo, hi in zip(self.workspace_min_base_m, self.workspace_max_base_m)):  # type: ignore[arg-type]
            raise ValueError("workspace_min_base_m must be below workspace_max_base_m on every axis")
        return self


class MockCameraSettings(BaseModel):
    """The mock camera's scene and D435-like depth artefacts."""

    model_config = ConfigDict(extra="forbid")

    seed: int = Field(0, description="scene layout and sprite seed")
    classes: list[str] | None = Field(None, description="instrument classes to place (None = all eight)")
    table_height_m: float = Field(0.0, description="table top z in the base frame")
    scene_center_base_m: tuple[float, float] = Field((0.0, -0.65), description="base x, y around which the instruments stand")
    scene_spread_m: float = Field(0.45, gt=0.0, description="instruments are spread over a row this wide")
    depth_noise_m_per_m2: float = Field(0.002, ge=0.0, description="depth noise sigma = this * z^2 (D435 RMS error grows with range squared)")
    hole_fraction: float = Field(0.02, ge=0.0, le=0.5, description="fraction of depth pixels dropped (0), in small blobs")
    min_range_m: float = Field(0.17, ge=0.0, description="nearer than this the depth is 0 (D435 MinZ at 848x480)")
    max_range_m: float = Field(4.0, gt=0.0, description="farther than this the depth is 0")
    shadow: bool = Field(True, description="zero the stereo shadow left of each object")
    latency_s: float = Field(0.0, ge=0.0, description="frames are captured this long before they are delivered")
    markers: bool = Field(False, description="paint the marker class's upper third red and lower third blue")
    render_process: bool = Field(True, description="render in a child process under SCHED_IDLE (false: in the perception thread)")
    true_cam2flange: Pose6 | None = Field(
        None, description="where the mock camera really sits on the flange, p[x, y, z, rx, ry, rz] (None = camera.cam2flange); a different value gives the hand-eye calibration something to find")
    board: bool = Field(False, description="lay the ChArUco calibration board ([calibration.board]) on the table (`calibrate hand-eye --mock` turns it on)")
    board_center_base_m: tuple[float, float] = Field((0.0, -0.30), description="base x, y of the board's centre on the table")


class CameraSettings(BaseModel):
    """Where frames come from, and how the camera is mounted on the flange."""

    model_config = ConfigDict(extra="forbid")

    source: Literal["realsense", "mock", "recording", "none"] = Field(
        "realsense", description="realsense (needs grasplook[realsense]); mock (serve --mock uses it); recording; none")
    width: int = Field(848, ge=16, description="colour and aligned depth width, px")
    height: int = Field(480, ge=16, description="colour and aligned depth height, px")
    fps: int = Field(30, ge=1, description="camera frame rate")
    serial: str | None = Field(None, description="RealSense serial number (None = the first device)")
    recording: str | None = Field(None, description="recording directory to replay when source = recording")
    loop: bool = Field(True, description="replay the recording forever")
    cam2flange: Pose6 = Field(
        (0.0, 0.075, 0.03, 0.0, 0.0, 0.0),
        description="colour optical frame in the flange frame, p[x, y, z, rx, ry, rz] (m, rotation vector rad), from a hand-eye calibration")
    mock: MockCameraSettings = Field(default_factory=MockCameraSettings)
