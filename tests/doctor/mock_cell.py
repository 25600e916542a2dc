"""A mock cell for doctor: `serve --mock`'s robot and gripper (in this event loop, so a test can
make a fault real), the mock haptic sender on a free UDP port, and a lab PC described by a
:class:`~grasplook.doctor.pc.Host` instead of the machine the tests run on.

The cell is set up as a lab would leave it before serving: the pendant's TCP and payload
entered, the gripper activated, the sender running. Every check is then ok.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
from dataclasses import dataclass
from pathlib import Path

from grasplook.config import Settings, settings_from_dict
from grasplook.doctor.pc import Host

TCP2FLANGE_M = (0.0, 0.0, 0.174)
GRIPPER_KG = 0.925


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def healthy_host(root: Path) -> Host:
    """A lab PC set up as docs/deployment.md says: performance governor, PM QoS writable, rtprio allowed."""
    for cpu in ("cpu0", "cpu1"):
        governor = root / "sys/devices/system/cpu" / cpu / "cpufreq/scaling_governor"
        governor.parent.mkdir(parents=True)
        governor.write_text("performance\n")
    (root / "dev").mkdir()
    (root / "dev/cpu_dma_latency").write_bytes(b"")
    return Host(root=root, euid=lambda: 1000, rtprio_limit=lambda: 99, cap_sys_nice=lambda: False,
                clock_synchronised=lambda: True, disk_free_bytes=lambda path: 500 * 2**30,
                stalls=lambda duration_s: (0, 0.0, ""))


def cell_config(tmp_path: Path, *, model: str = "ur3e", udp_port: int) -> dict:
    """The mock cell's configuration (robot and gripper ports are the mocks', filled in once bound)."""
    return {
        "robot": {"model": model, "host": "127.0.0.1", "rtde_port": 0, "script_port": 0, "dashboard_port": 0,
                  "tcp2flange_m": list(TCP2FLANGE_M)},
        "gripper": {"host": "127.0.0.1", "port": 0},
        "haptic": {"udp_host": "127.0.0.1", "udp_port": udp_port, "tcp_host": "127.0.0.1",
                   "tcp_port": free_port()},
        "twin": {"host": "127.0.0.1", "port": free_port(), "allowed_origins": ["http://127.0.0.1:8765"]},
        "camera": {"source": "mock"},
        "video": [{"id": "wrist", "source": "mock:tool"}, {"id": "isometric", "source": "mock:isometric"}],
        "recording": {"directory": str(tmp_path / "sessions")},
        "mock": {"devices_process": False},
        "daemon": {"realtime_priority": 0},  # the mock controller's clock at normal priority in tests
    }


def to_toml(data: dict) -> str:
    """Enough TOML for cell_config: tables of scalars and lists, and one array of tables."""
    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    lines: list[str] = []
    for section, body in data.items():
        for table in body if isinstance(body, list) else [body]:
            lines.append(f"[[{section}]]" if isinstance(body, list) else f"[{section}]")
            lines.extend(f"{key} = {value(v)}" for key, v in table.items())
            lines.append("")
    return "\n".join(lines)


@dataclass
class Cell:
    settings: Settings
    config: dict          # what settings came from, with the mocks' ports
    robot: object         # grasplook.mocks.ur.controller.MockRobot
    gripper: object       # grasplook.mocks.robotiq.gripper.MockGripper
    host: Host
    sender: asyncio.Task

    def with_config(self, **sections) -> Settings:
        """The cell's settings with some sections' keys replaced: with_config(robot={"model": "ur5e"})."""
        data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.config.items()}
        for section, keys in sections.items():
            data[section] = keys if isinstance(keys, list) else {**data.get(section, {}), **keys}
        return settings_from_dict(data)

    async def stop_sender(self) -> None:
        self.sender.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await self.sender
