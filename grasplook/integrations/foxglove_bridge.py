"""`grasplook foxglove`: the twin, republished over the Foxglove WebSocket protocol.

A twin client (grasplook.twin.client) reads ``hello``/``state`` (and camera JPEGs with
``camera=True``), in the compact encoding (``grasplook.msgpack``) where the server has it; a
``foxglove-sdk`` server (``pip install 'grasplook[foxglove]'``) publishes them for the Foxglove app
("Open connection" → ``ws://127.0.0.1:8766``):

| topic | schema | from |
|---|---|---|
| ``/robot/joint_states`` | foxglove.JointStates | ``robot.q`` (UR joint names) |
| ``/tf`` | foxglove.FrameTransforms | ``base`` → ``tcp`` from ``robot.tcp``; ``base`` → ``target`` when engaged |
| ``/robot/tcp`` | foxglove.PoseInFrame | ``robot.tcp`` in frame ``base`` |
| ``/objects`` | foxglove.SceneUpdate | per object a cylinder and a "class score · distance" label; the workspace |
| ``/camera/image`` | foxglove.CompressedImage | the camera JPEGs, frame ``camera`` |
| ``/twin/state`` | JSON, schemaless | the whole ``state`` message, for plots |

The ``*_message`` functions are pure (twin dict in, foxglove message out). The bridge
reconnects to the twin every second while it is away; the Foxglove server stays up.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from typing import Any

from grasplook.integrations.errors import MissingExtraError

log = logging.getLogger("grasplook.foxglove")

JOINT_NAMES = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
               "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
BASE_FRAME = "base"


def _foxglove() -> Any:
    try:
        import foxglove
    except ImportError as exc:
        raise MissingExtraError(f"the Foxglove bridge needs foxglove-sdk: {exc}; "
                                "pip install 'grasplook[foxglove]'") from exc
    return foxglove


def rotvec_to_quaternion(rx: float, ry: float, rz: float) -> tuple[float, float, float, float]:
    """Rotation vector (rad) -> unit quaternion (x, y, z, w)."""
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle < 1e-12:
        return 0.0, 0.0, 0.0, 1.0
    s = math.sin(angle / 2) / angle
    return rx * s, ry * s, rz * s, math.cos(angle / 2)


def _timestamp(m: Any, t_ns: int) -> Any:
    return m.Timestamp(t_ns // 1_000_000_000, t_ns % 1_000_000_000)


def _pose(m: Any, xyz, quaternion=(0.0, 0.0, 0.0, 1.0)) -> Any:
    qx, qy, qz, qw = quaternion
    return m.Pose(position=m.Vector3(x=xyz[0], y=xyz[1], z=xyz[2]),
                  orientation=m.Quaternion(x=qx, y=qy, z=qz, w=qw))


def joint_states_message(m: Any, state: dict, t_ns: int) -> Any:
    q = state["robot"]["q"]
    return m.JointStates(timestamp=_timestamp(m, t_ns),
                         joints=[m.JointState(name=name, position=float(angle)) for name, angle in zip(JOINT_NAMES, q)])


def transforms_message(m: Any, state: dict, t_ns: int) -> Any:
    tcp = state["robot"]["tcp"]
    transforms = [m.FrameTransform(timestamp=_timestamp(m, t_ns), parent_frame_id=BASE_FRAME, child_frame_id="tcp",
                                   translation=m.Vector3(x=tcp[0], y=tcp[1], z=tcp[2]),
                                   rotation=m.Quaternion(**dict(zip("xyzw", rotvec_to_quaternion(*tcp[3:6])))))]
    target = (state.get("teleop") or {}).get("target")
    if target:
        transforms.append(m.FrameTransform(timestamp=_timestamp(m, t_ns), parent_frame_id=BASE_FRAME,
                                           child_frame_id="target",
                                           translation=m.Vector3(x=target[0], y=target[1], z=target[2]),
                                           rotation=m.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)))
    return m.FrameTransforms(transforms=transforms)


def tcp_pose_message(m: Any, state: dict, t_ns: int) -> Any:
    tcp = state["robot"]["tcp"]
    return m.PoseInFrame(timestamp=_timestamp(m, t_ns), frame_id=BASE_FRAME,
                         pose=_pose(m, tcp[:3], rotvec_to_quaternion(*tcp[3:6])))


def object_label(obj: dict) -> str:
    """"centrifuge_tube 0.97 · 40.9 cm", as the browser viewer writes it."""
    distance = obj.get("distance_mask")
    if distance is None:
        distance = obj.get("distance_bbox")
    where = f" · {distance * 100:.1f} cm" if distance is not None else ""
    return f"{obj['class']} {obj['score']:.2f}{where}"


def scene_update_message(m: Any, state: dict, hello: dict | None, t_ns: int) -> Any:
    stamp = _timestamp(m, t_ns)
    lifetime = m.Duration(0, 500_000_000)  # objects vanish in Foxglove if the stream stops
    entities = []
    for obj in state.get("objects") or []:
        x, y, z = obj["position"]
        entities.append(m.SceneEntity(
            timestamp=stamp, frame_id=BASE_FRAME, id=f"object/{obj['id']}", lifetime=lifetime,
            metadata=[m.KeyValuePair(key="class", value=obj["class"]),
                      m.KeyValuePair(key="score", value=f"{obj['score']:.3f}")],
            cylinders=[m.CylinderPrimitive(pose=_pose(m, (x, y, z)), size=m.Vector3(x=0.024, y=0.024, z=0.06),
                                           bottom_scale=1.0, top_scale=1.0,
                                           color=m.Color(r=0.0, g=0.71, b=0.78, a=1.0))],
            texts=[m.TextPrimitive(pose=_pose(m, (x, y, z + 0.06)), billboard=True, font_size=14.0,
                                   scale_invariant=True, color=m.Color(r=1.0, g=1.0, b=1.0, a=1.0),
                                   text=object_label(obj))]))
    workspace = (hello or {}).get("workspace")
    if workspace:
        d = 2 * workspace["radius_m"]
        entities.append(m.SceneEntity(
            timestamp=stamp, frame_id=BASE_FRAME, id="workspace", lifetime=lifetime,
            spheres=[m.SpherePrimitive(pose=_pose(m, workspace["center_m"]), size=m.Vector3(x=d, y=d, z=d),
                                       color=m.Color(r=0.3, g=0.56, b=0.84, a=0.12))]))
    return m.SceneUpdate(entities=entities)


class FoxgloveBridge:
    """Twin client in, Foxglove WebSocket server out. ``port`` is the bound port once started."""

    def __init__(self, twin_url: str, *, host: str = "127.0.0.1", port: int = 8766, camera: bool = False,
                 mcap_path: str | None = None, reconnect_s: float = 1.0, encoding: str = "msgpack") -> None:
        self.twin_url = twin_url
        self.encoding = encoding  # the twin's: "msgpack" (compact, JSON where the server has none) or "json"
        self.host = host
        self.port = port
        self.camera = camera
        self.mcap_path = mcap_path
        self.reconnect_s = reconnect_s
        self.states_published = 0
        self.frames_published = 0
        self.started = asyncio.Event()
        self._server: Any = None  # foxglove.WebSocketServer while serving
        self._mcap: Any = None

    def _open(self) -> None:
        fg = _foxglove()
        from foxglove import channels

        self._m = fg.messages
        self._context = fg.Context()
        self._mcap = fg.open_mcap(self.mcap_path, allow_overwrite=True, context=self._context) \
            if self.mcap_path else None
        self._server = fg.start_server(name="grasplook", host=self.host, port=self.port, context=self._context)
        self.port = self._server.port
        c = self._context
        self._joints = channels.JointStatesChannel("/robot/joint_states", context=c)
        self._tf = channels.FrameTransformsChannel("/tf", context=c)
        self._tcp = channels.PoseInFrameChannel("/robot/tcp", context=c)
        self._objects = channels.SceneUpdateChannel("/objects", context=c)
        self._image = channels.CompressedImageChannel("/camera/image", context=c)
        self._state = fg.Channel("/twin/state", message_encoding="json", context=c)
        log.info("Foxglove WebSocket on ws://%s:%d (foxglove.websocket.v1), twin %s", self.host, self.port,
                 self.twin_url)

    def close(self) -> None:
        if self._server is not None:
            self._server.stop()
            self._server = None
        if getattr(self, "_mcap", None) is not None:
            self._mcap.close()
            self._mcap = None

    def publish_state(self, state: dict, hello: dict | None) -> None:
        m, t_ns = self._m, time.time_ns()
        self._joints.log(joint_states_message(m, state, t_ns), log_time=t_ns)
        self._tf.log(transforms_message(m, state, t_ns), log_time=t_ns)
        self._tcp.log(tcp_pose_message(m, state, t_ns), log_time=t_ns)
        self._objects.log(scene_update_message(m, state, hello, t_ns), log_time=t_ns)
        self._state.log(state, log_time=t_ns)
        self.states_published += 1

    def publish_jpeg(self, jpeg: bytes) -> None:
        m, t_ns = self._m, time.time_ns()
        self._image.log(m.CompressedImage(timestamp=_timestamp(m, t_ns), frame_id="camera", data=jpeg,
                                          format="jpeg"), log_time=t_ns)
        self.frames_published += 1

    async def run(self) -> None:
        """Forever (until cancelled): serve Foxglove, follow the twin, reconnect when it goes away."""
        from grasplook.twin.client import TwinClient, TwinClientError

        self._open()
        self.started.set()
        try:
            while True:
                client = TwinClient(self.twin_url, encoding=self.encoding)
                try:
                    hello = await client.connect()
                    if self.camera:
                        await client.camera(True)
                    await asyncio.gather(self._pump_states(client, hello), self._pump_frames(client))
                except (TwinClientError, TimeoutError, OSError) as exc:
                    log.warning("twin %s: %s; retrying in %.1f s", self.twin_url, exc, self.reconnect_s)
                finally:
                    await client.close()
                await asyncio.sleep(self.reconnect_s)
        finally:
            self.close()

    async def _pump_states(self, client, hello: dict) -> None:
        from grasplook.twin.client import TwinClientError

        async for state in client.states():
            self.publish_state(state, hello)
        raise TwinClientError(f"twin {client.url}: connection closed")  # -> reconnect

    async def _pump_frames(self, client) -> None:
        if not self.camera:
            return
        from grasplook.twin.client import TwinClientError

        while True:
            try:
                frame = await client.next_frame(timeout_s=3600.0)
            except TwinClientError:
                return
            self.publish_jpeg(frame.jpeg)

