"""The cameras' checks: each ``[[video]]`` source opens and gives a frame at the configured size
and rate, on a USB 3 port where it needs one; the RealSense's firmware, USB speed and depth scale."""

from __future__ import annotations

import asyncio
import importlib
import os
import threading
from pathlib import Path
from types import ModuleType
from typing import Callable

from grasplook.config import Settings
from grasplook.doctor.result import Check, fail, ok, warn
from grasplook.video.settings import VideoSettings

OPEN_TIMEOUT_S = 5.0
V4L_SYSFS = Path("/sys/class/video4linux")


def usb_speed_mbps(device: str, sysfs: Path = V4L_SYSFS) -> int | None:
    """The USB link speed of a V4L2 node (/sys/.../speed: 480 = USB 2, 5000 and up = USB 3)."""
    node = sysfs / Path(device).name / "device"
    try:
        interface = node.resolve()
        for directory in (interface, *interface.parents):
            speed = directory / "speed"
            if speed.is_file():
                return int(float(speed.read_text().strip()))
    except (OSError, ValueError):
        return None
    return None


def open_uvc(entry: VideoSettings, spec: str) -> Check:
    from grasplook.video.errors import VideoSourceError
    from grasplook.video.sources import UvcSource, resolve_uvc_device

    name = f"camera.{entry.id}"
    try:
        device = resolve_uvc_device(spec)
    except VideoSourceError as exc:
        return fail(name, str(exc), "plug the camera in, check `v4l2-ctl --list-devices`, and fix [[video]] source")
    source = UvcSource(spec, entry.width, entry.height, entry.fps, entry.max_width_px or None)
    try:
        source.open()
        frame = source.read(2.0)
    except (VideoSourceError, OSError) as exc:
        return fail(name, str(exc), "close other programs using it; check `v4l2-ctl --list-formats-ext`")
    except ImportError as exc:
        return fail(name, f"OpenCV is not importable: {exc}", "pip install opencv-python-headless")
    finally:
        source.close()
    width, height = source.size or (0, 0)
    node = f"/dev/video{device}" if isinstance(device, int) else device
    speed = usb_speed_mbps(node)
    found = f"{node} {width}x{height}" + (f", USB {speed} Mb/s" if speed else "")
    if frame is None and not source.passthrough:
        return warn(name, f"{found}: opened but gave no frame", "check the camera's format list (v4l2-ctl)")
    if (width, height) != (entry.width, entry.height):
        return warn(name, f"{found}, not the {entry.width}x{entry.height} asked for",
                    "set [[video]] width/height to a size the camera has (v4l2-ctl --list-formats-ext)")
    if speed is not None and speed < 5000 and width * height >= 1280 * 720 and not source.passthrough:
        return warn(name, f"{found}: uncompressed frames on USB 2", "use a USB 3 port, or a camera with MJPEG")
    return ok(name, found + (", MJPEG" if source.passthrough else ""))


def check_video_entry(entry: VideoSettings) -> Check:
    name = f"camera.{entry.id}"
    kind, _, rest = entry.source.partition(":")
    if kind == "mock":
        return ok(name, f"{entry.source}: a mock view (nothing to open)")
    if kind == "file":
        if not os.path.isfile(rest):
            return fail(name, f"{rest}: no such file", "fix [[video]] source = \"file:PATH\"")
        return ok(name, f"{rest} exists")
    if entry.source == "realsense":
        return ok(name, "the RealSense's colour (camera.perception checks the camera)")
    if kind == "uvc":
        return open_uvc(entry, rest)
    return fail(name, f"unknown source {entry.source!r}", "see config.toml's [[video]] comment for the sources")


def check_realsense(s: Settings, importer: Callable[[str], ModuleType] = importlib.import_module) -> Check:
    name = "camera.perception"
    cam = s.camera
    try:
        rs = importer("pyrealsense2")
    except ImportError as exc:
        return fail(name, f"pyrealsense2 not importable ({exc})", "pip install 'grasplook[realsense]'")
    devices = list(rs.context().query_devices())
    if cam.serial:
        devices = [d for d in devices if d.get_info(rs.camera_info.serial_number) == cam.serial]
    if not devices:
        which = f"serial {cam.serial}" if cam.serial else "any RealSense"
        return fail(name, f"no device found ({which})", "plug it into a USB 3 port; check `rs-enumerate-devices`")
    device = devices[0]
    info = rs.camera_info
    serial = device.get_info(info.serial_number)
    firmware = device.get_info(info.firmware_version)
    usb = device.get_info(info.usb_type_descriptor) if device.supports(info.usb_type_descriptor) else "?"
    depth = [sensor for sensor in device.query_sensors() if sensor.is_depth_sensor()]
    scale = depth[0].as_depth_sensor().get_depth_scale() if depth else None
    found = f"{device.get_info(info.name)} {serial}, firmware {firmware}, USB {usb}" + (
        f", depth scale {scale:.4g} m" if scale else "")
    if not usb.startswith("3"):
        return fail(name, f"{found}: not on USB 3", f"plug it into a USB 3 port ({cam.width}x{cam.height} depth at "
                                                    f"{cam.fps} fps needs one)")
    streams = [p for sensor in device.query_sensors() for p in sensor.get_stream_profiles()
               if p.is_video_stream_profile()]
    profiles = {(p.as_video_stream_profile().width(), p.as_video_stream_profile().height(), p.fps()) for p in streams}
    if profiles and (cam.width, cam.height, cam.fps) not in profiles:
        return fail(name, f"{found}: no {cam.width}x{cam.height} at {cam.fps} fps",
                    "set [camera] width/height/fps to a mode it has (rs-enumerate-devices)")
    return ok(name, found)


def _in_thread(function: Callable[[], Check], name: str, timeout_s: float) -> asyncio.Future:
    """Run a blocking probe in a daemon thread (a stuck driver must not keep doctor from exiting)."""
    loop = asyncio.get_running_loop()
    future: asyncio.Future = loop.create_future()

    def run() -> None:
        try:
            result = function()
        except Exception as exc:  # noqa: BLE001 - a driver's error becomes the check's fail line
            result = fail(name, f"{type(exc).__name__}: {exc}", "see the camera's driver log (dmesg)")
        def deliver() -> None:
            if not future.done():
                future.set_result(result)

        loop.call_soon_threadsafe(deliver)

    threading.Thread(target=run, name=f"doctor-{name}", daemon=True).start()

    async def bounded() -> Check:
        try:
            async with asyncio.timeout(timeout_s):
                return await asyncio.shield(future)
        except TimeoutError:
            return fail(name, f"no answer within {timeout_s:g} s", "replug the camera; check dmesg")

    return asyncio.ensure_future(bounded())


async def check_cameras(s: Settings, *, timeout_s: float = OPEN_TIMEOUT_S,
                        importer: Callable[[str], ModuleType] = importlib.import_module) -> list[Check]:
    probes = [_in_thread(lambda e=entry: check_video_entry(e), f"camera.{entry.id}", timeout_s)  # type: ignore[misc]
              for entry in s.video]
    if s.camera.source == "realsense":
        probes.append(_in_thread(lambda: check_realsense(s, importer), "camera.perception", timeout_s))
    checks = list(await asyncio.gather(*probes))
    if s.camera.source in ("mock", "none"):
        checks.append(ok("camera.perception", f"[camera] source = {s.camera.source}"))
    elif s.camera.source == "recording":
        path = s.camera.recording or ""
        checks.append(ok("camera.perception", f"recording {path}") if path and os.path.isdir(path) else
                      fail("camera.perception", f"recording {path!r} is not a folder", "fix [camera] recording"))
    return checks
