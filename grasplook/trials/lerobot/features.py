"""The dataset's columns: name, dtype, shape and the name of every element (meta/info.json).

Every vector is float32. Joint angles are rad, positions m, rotations rotation vectors (rad),
the gripper a closed fraction 0 (open) … 1 (closed), forces N. Frames:

- ``observation.state``: the six *measured* joints (RTDE ``actual_q``) + the gripper's *reported*
  closed fraction.
- ``action``: the six joint targets the daemon *sent* (``servoj``, absolute, as lerobot's own
  recorder stores actions) + the gripper *command*. While the operator is not engaged the arm
  holds where it stopped, and the action is the measured joints (no target is being sent).
- ``teleop.tcp_pose``: the measured TCP pose p[x, y, z, rx, ry, rz], robot base frame.
- ``teleop.handle``: the haptic handle position, haptic frame (m), and its gripper lever 0 … 1.
- ``teleop.flags``: engaged (the arm follows the handle) and following (on the target), 0 or 1.
- ``teleop.force``: the force reply sent to the handle, haptic frame (N), and the gripper force.

The extras start with ``teleop.``, not ``observation.``: lerobot's policies take every
``observation.*`` column as robot state, and these are not inputs a policy should get by default.
"""

from __future__ import annotations

JOINTS = ("base", "shoulder", "elbow", "wrist_1", "wrist_2", "wrist_3")

STATE = "observation.state"
ACTION = "action"
TCP_POSE = "teleop.tcp_pose"
HANDLE = "teleop.handle"
FLAGS = "teleop.flags"
FORCE = "teleop.force"
IMAGE_PREFIX = "observation.images."

#: name → element names; the order of the columns in the data files.
VECTOR_NAMES: dict[str, tuple[str, ...]] = {
    STATE: (*(f"{j}.pos_rad" for j in JOINTS), "gripper.closed_fraction"),
    ACTION: (*(f"{j}.target_rad" for j in JOINTS), "gripper.command_closed_fraction"),
    TCP_POSE: ("x_m", "y_m", "z_m", "rx_rad", "ry_rad", "rz_rad"),
    HANDLE: ("x_m", "y_m", "z_m", "gripper_lever"),
    FLAGS: ("engaged", "following"),
    FORCE: ("fx_n", "fy_n", "fz_n", "gripper_n"),
}

#: lerobot's five index columns (lerobot/datasets/utils.py DEFAULT_FEATURES), in its order.
INDEX_FEATURES: dict[str, dict] = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}


def video_key(camera_id: str) -> str:
    return IMAGE_PREFIX + camera_id


def video_feature(height_px: int, width_px: int, info: dict) -> dict:
    """A video column as lerobot describes it: (height, width, channels) and the stream's info."""
    return {"dtype": "video", "shape": [height_px, width_px, 3], "names": ["height", "width", "channels"],
            "info": info}


def features(videos: dict[str, dict]) -> dict[str, dict]:
    """info.json ``features``: the vectors, the videos (``{key: video_feature(...)}``), then the
    index columns, as lerobot's ``LeRobotDataset.create`` orders them (user features first)."""
    out: dict[str, dict] = {name: {"dtype": "float32", "shape": [len(names)], "names": list(names)}
                            for name, names in VECTOR_NAMES.items()}
    out.update(videos)
    out.update({name: dict(spec) for name, spec in INDEX_FEATURES.items()})
    return out
