"""Configuration: `config.toml` → pydantic models, with environment overrides.

Load order: the TOML file (``--config FILE`` or the packaged default), then every
environment variable ``GRASPLOOK_<SECTION>__<KEY>`` (upper case, ``__`` between levels)
replaces that key. Values in the environment are parsed as TOML values when they
parse (``3``, ``true``, ``[1, 2]``, ``"x"``) and taken as plain strings otherwise.

Unknown keys and bad values raise :class:`grasplook.errors.ConfigError` naming the key
(``twin.port: Input should be less than or equal to 65535``); the CLI exits 2 on it.
"""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path
from typing import Any, Literal, Mapping

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from grasplook.calibration.settings import CalibrationSettings
from grasplook.errors import ConfigError
from grasplook.io.robotiq.protocol import URCAP_PORT
from grasplook.io.ur.ports import DASHBOARD_PORT, RTDE_PORT, SECONDARY_PORT
from grasplook.io.ur.servo_program import (
    SERVO_GAIN_DEFAULT,
    SERVO_GAIN_RANGE,
    SERVO_LOOKAHEAD_DEFAULT_S,
    SERVO_LOOKAHEAD_RANGE_S,
)
from grasplook.remote.settings import RemoteSettings
from grasplook.teleop.force_settings import ForceFeedbackSettings
from grasplook.teleop.mapping import SCALE_MAX, SCALE_MIN
from grasplook.video.settings import DEFAULT_CAMERAS, VideoSettings, check_unique_ids
from grasplook.vision.settings import CameraSettings, PerceptionSettings

ENV_PREFIX = "GRASPLOOK_"
DEFAULT_CONFIG_PATH = Path(__file__).resolve().parent.parent / "config.toml"

Vec3 = tuple[float, float, float]
Axis = Literal["x", "y", "z"]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _is_finite(values) -> bool:
    return all(math.isfinite(v) for v in values)


class RobotSettings(_Section):
    model: str = "ur3"
    host: str = "127.0.0.1"
    rtde_port: int = Field(RTDE_PORT, ge=0, le=65535)
    script_port: int = Field(SECONDARY_PORT, ge=0, le=65535)
    dashboard_port: int = Field(DASHBOARD_PORT, ge=0, le=65535)
    frequency_hz: float = Field(0.0, ge=0.0, le=500.0)
    register_offset: Literal[0, 24] = 0
    servo_lookahead_s: float = Field(SERVO_LOOKAHEAD_DEFAULT_S, ge=SERVO_LOOKAHEAD_RANGE_S[0],
                                     le=SERVO_LOOKAHEAD_RANGE_S[1])
    servo_gain: float = Field(SERVO_GAIN_DEFAULT, ge=SERVO_GAIN_RANGE[0], le=SERVO_GAIN_RANGE[1])
    watchdog_s: float = Field(0.1, gt=0.0, le=1.0)
    stop_accel_rad_s2: float = Field(15.0, ge=1.0, le=40.0)
    tcp2flange_m: Vec3 = (0.0, 0.0, 0.174)
    ik_weights: tuple[float, float, float, float, float, float] = (1.0, 1.0, 1.0, 0.6, 0.6, 0.4)
    velocity_policy: Literal["refuse", "scale"] = "scale"
    joint_speed_fraction: float = Field(0.5, gt=0.0, le=1.0)
    power_on_at_start: bool = False

    @field_validator("model")
    @classmethod
    def _known_model(cls, value: str) -> str:
        from grasplook.kinematics import MODELS

        name = value.lower()
        if name not in MODELS:
            raise ValueError(f"unknown robot model {value!r}; known: {', '.join(sorted(MODELS))}")
        return name

    @field_validator("ik_weights")
    @classmethod
    def _positive_weights(cls, value):
        if not all(math.isfinite(w) and w > 0 for w in value):
            raise ValueError("every IK weight must be a positive finite number")
        return value


class GripperSettings(_Section):
    enabled: bool = True
    host: str = "127.0.0.1"
    port: int = Field(URCAP_PORT, ge=0, le=65535)
    speed: int = Field(255, ge=0, le=255)
    force: int = Field(100, ge=0, le=255)
    change_threshold: float = Field(0.02, gt=0.0, le=1.0)


class HapticSettings(_Section):
    udp_host: str = "127.0.0.1"
    udp_port: int = Field(5005, ge=0, le=65535)
    tcp_host: str = "127.0.0.1"
    tcp_port: int = Field(5006, ge=0, le=65535)
    stale_s: float = Field(0.1, gt=0.0, le=5.0)
    allowed_sources: tuple[str, ...] = ()
    # Which input device may drive at start-up: the haptic endpoints, or a WebXR controller on
    # the twin websocket (xr_input). The twin command select_input switches (haptic/tracker.py).
    input_device: Literal["haptic", "xr"] = "haptic"


class MappingSettings(_Section):
    mode: Literal["clutch", "absolute"] = "clutch"
    scale: int = Field(3, ge=SCALE_MIN, le=SCALE_MAX)
    locks: tuple[Axis, ...] = ()
    haptic2base_rotation: tuple[Vec3, Vec3, Vec3] = ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    absolute_haptic_origin_m: Vec3 = (0.0, 0.0, 0.0)
    absolute_base_origin_m: Vec3 = (0.0, -0.40, 0.15)
    tool_rotvec: tuple[float, float, float] | None = None
    ramp_speed_m_s: float = Field(0.05, gt=0.0, le=0.25)
    ramp_angular_speed_rad_s: float = Field(0.3, gt=0.0, le=1.0)

    @field_validator("locks")
    @classmethod
    def _two_locks_at_most(cls, value):
        if len(set(value)) != len(value):
            raise ValueError("an axis is listed twice")
        if len(value) > 2:
            raise ValueError("at most two of x, y, z can be locked")
        return value

    @field_validator("haptic2base_rotation")
    @classmethod
    def _rotation(cls, value):
        rows = [list(r) for r in value]
        if not _is_finite(v for r in rows for v in r):
            raise ValueError("must be finite")
        for i in range(3):
            for j in range(3):
                dot = sum(rows[i][k] * rows[j][k] for k in range(3))
                if abs(dot - (1.0 if i == j else 0.0)) > 1e-6:
                    raise ValueError("must be a rotation matrix (orthonormal rows)")
        det = (rows[0][0] * (rows[1][1] * rows[2][2] - rows[1][2] * rows[2][1])
               - rows[0][1] * (rows[1][0] * rows[2][2] - rows[1][2] * rows[2][0])
               + rows[0][2] * (rows[1][0] * rows[2][1] - rows[1][1] * rows[2][0]))
        if det < 0:
            raise ValueError("must be a proper rotation (determinant +1), not a reflection")
        return value


class WorkspaceSettings(_Section):
    center_m: Vec3 | None = None  # None → the shoulder, (0, 0, d1) of the model
    radius_m: float = Field(0.50, gt=0.05, le=2.0)
    floor_z_m: float = Field(0.02, ge=-1.0, le=2.0)
    keepout_radius_m: float = Field(0.12, ge=0.0, le=1.0)
    max_tool_speed_m_s: float = Field(0.25, gt=0.0, le=2.0)


class TwinSettings(_Section):
    host: str = "127.0.0.1"
    port: int = Field(8765, ge=0, le=65535)
    rate_hz: float = Field(50.0, ge=1.0, le=200.0)
    queue_size: int = Field(2, ge=1, le=64)
    max_clients: int = Field(32, ge=1, le=1024)
    max_message_bytes: int = Field(65536, ge=256, le=16 * 1024 * 1024)
    command_rate_hz: float = Field(50.0, gt=0.0, le=1000.0)
    allowed_origins: tuple[str, ...] = ("http://127.0.0.1:8765", "http://localhost:8765")
    # xr_input messages a client may send per second (their own bucket: a headset streams at 72-120 Hz).
    input_rate_hz: float = Field(250.0, gt=0.0, le=2000.0)
    # HTTPS + wss on the same port (WebXR needs a secure origin beyond localhost): PEM files.
    tls_cert: str = ""
    tls_key: str = ""

    @model_validator(mode="after")
    def _cert_and_key(self):
        if bool(self.tls_cert) != bool(self.tls_key):
            raise ValueError("tls_cert and tls_key go together: set both (grasplook tls make-cert) or neither")
        for name in ("tls_cert", "tls_key"):
            path = getattr(self, name)
            if path and not Path(path).is_file():
                raise ValueError(f"{name}: no such file: {path}")
        return self

    @property
    def tls(self) -> bool:
        return bool(self.tls_cert)


class ViewerSettings(_Section):
    """The browser viewer's VR view (docs/xr.md)."""

    # Where the operator stands in VR: the point on the floor under the headset's starting
    # position, robot base frame, m (z: the floor's height below the base, e.g. -0.75 for a table).
    standing_offset_m: Vec3 = (0.0, -0.7, 0.0)

    @field_validator("standing_offset_m")
    @classmethod
    def _near(cls, value):
        if not _is_finite(value) or max(abs(v) for v in value) > 10.0:
            raise ValueError("each coordinate must be finite and within 10 m of the base")
        return value


class SecuritySettings(_Section):
    control_token: str = Field("", repr=False)


class LoggingSettings(_Section):
    level: Literal["debug", "info", "warning", "error"] = "info"
    format: Literal["text", "json"] = "text"


class RecordingSettings(_Section):
    enabled: bool = True
    directory: str = "sessions"
    max_bytes: int = Field(256 * 2**20, ge=2**20, le=2**40)
    max_total_bytes: int = Field(0, ge=0)
    flush_interval_s: float = Field(1.0, ge=0.01, le=1.0)
    record_twin_state: bool = False


class MockSettings(_Section):
    robot_start_q_rad: tuple[float, float, float, float, float, float] = (
        2.2856, -1.3328, 1.6115, 0.0011, 2.6883, -2.8888)
    gripper_object_width_mm: float = Field(0.0, ge=0.0, le=85.0)
    camera: bool = True
    devices_process: bool = True


class DaemonSettings(_Section):
    """Operating-system scheduling of the daemon (grasplook/realtime.py, docs/deployment.md)."""

    realtime_priority: int = Field(40, ge=0, le=99)
    cpu: int = Field(-1, ge=-1, le=4095)
    child_class: Literal["idle", "normal"] = "idle"
    helper_nice: int = Field(-10, ge=-20, le=19)
    helper_priority: int = Field(1, ge=0, le=98)
    gil_switch_interval_ms: float = Field(0.5, gt=0.0, le=100.0)
    gc_young_interval_ms: float = Field(10.0, ge=0.0, le=1000.0)
    gc_full_interval_s: float = Field(600.0, ge=0.0)
    cpu_wakeup_latency_us: int = Field(0, ge=-1, le=100_000)


class Settings(_Section):
    daemon: DaemonSettings = DaemonSettings()
    robot: RobotSettings = RobotSettings()
    gripper: GripperSettings = GripperSettings()
    haptic: HapticSettings = HapticSettings()
    mapping: MappingSettings = MappingSettings()
    workspace: WorkspaceSettings = WorkspaceSettings()
    force_feedback: ForceFeedbackSettings = ForceFeedbackSettings()
    twin: TwinSettings = TwinSettings()
    viewer: ViewerSettings = ViewerSettings()
    security: SecuritySettings = SecuritySettings()
    logging: LoggingSettings = LoggingSettings()
    recording: RecordingSettings = RecordingSettings()
    perception: PerceptionSettings = PerceptionSettings()
    camera: CameraSettings = CameraSettings()
    calibration: CalibrationSettings = CalibrationSettings()
    mock: MockSettings = MockSettings()
    remote: RemoteSettings = RemoteSettings()
    video: tuple[VideoSettings, ...] = DEFAULT_CAMERAS

    @field_validator("video")
    @classmethod
    def _unique_camera_ids(cls, value):
        return check_unique_ids(value)

    @model_validator(mode="after")
    def _remote_needs_token(self):
        remote = [name for name, host in (("twin.host", self.twin.host), ("haptic.udp_host", self.haptic.udp_host),
                                          ("haptic.tcp_host", self.haptic.tcp_host)) if not _is_loopback(host)]
        if remote and not self.security.control_token:
            raise ValueError(f"{remote[0]} binds beyond loopback, which needs security.control_token to be set")
        if self.remote.enabled and not (self.security.control_token and self.twin.tls):
            raise ValueError("remote.enabled needs security.control_token and [twin] tls_cert / tls_key "
                             "(docs/remote.md)")
        return self


def _is_loopback(host: str) -> bool:
    return host in ("127.0.0.1", "localhost", "::1") or host.startswith("127.")


def _parse_env_value(raw: str) -> Any:
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def apply_env_overrides(data: dict, environ: Mapping[str, str]) -> dict:
    """Return a copy of `data` with every GRASPLOOK_A__B=value applied as data[a][b]."""
    merged = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for name, raw in sorted(environ.items()):
        if not name.startswith(ENV_PREFIX):
            continue
        path = name[len(ENV_PREFIX):].lower().split("__")
        if any(not part for part in path):
            raise ConfigError(name, "malformed variable name; use GRASPLOOK_<SECTION>__<KEY>")
        node = merged
        for part in path[:-1]:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            elif not isinstance(child, dict):
                raise ConfigError(".".join(path), f"{name} addresses inside a value that is not a table")
            else:
                child = node[part] = dict(child)
            node = child
        node[path[-1]] = _parse_env_value(raw)
    return merged


def _error_key(error: Mapping[str, Any]) -> str:
    key = ""
    for part in error["loc"]:
        if isinstance(part, int):
            key += f"[{part}]"
        elif not part.startswith("function-"):
            key += f".{part}" if key else part
    return key


def settings_from_dict(data: dict) -> Settings:
    try:
        return Settings.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        key = _error_key(first) or "(top level)"
        message = first["msg"].removeprefix("Value error, ")
        if first["type"] == "extra_forbidden":
            message = "unknown key"
        raise ConfigError(key, message) from None


def load_settings(path: str | os.PathLike | None = None, environ: Mapping[str, str] | None = None) -> Settings:
    """Read the TOML file (default: the repository's config.toml), apply the environment."""
    config_path = Path(path) if path is not None else DEFAULT_CONFIG_PATH
    data: dict = {}
    if path is not None or config_path.exists():
        try:
            data = tomllib.loads(config_path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError("--config", f"no such file: {config_path}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError("--config", f"{config_path} is not valid TOML: {exc}") from None
    data = apply_env_overrides(data, os.environ if environ is None else environ)
    return settings_from_dict(data)
