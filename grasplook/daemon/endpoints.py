"""Where a running daemon listens: the start-up banner and the `--ready-file` JSON."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence


@dataclass(frozen=True)
class Endpoints:
    twin_url: str
    health_url: str
    haptic_udp: str
    haptic_tcp: str
    robot: str
    mock_ports: dict

    def as_dict(self) -> dict:
        return dict(vars(self))

    def banner(self, version: str, *, mock: bool, cameras: Sequence[str]) -> str:
        viewer = self.health_url.removesuffix("health")
        return (f"GraspLook {version} serving{' in mock-hardware mode' if mock else ''}\n"
                f"  digital twin  {self.twin_url}\n"
                f"  health        {self.health_url}\n"
                f"  viewer        {viewer}\n"
                f"  camera mode   {viewer}?mode=camera ({', '.join(cameras) or 'no cameras configured'})\n"
                f"  haptic input  udp {self.haptic_udp}, tcp {self.haptic_tcp}\n"
                f"  robot         {self.robot}\n"
                f"Ctrl-C stops (robot motion first).")

    def write_ready_file(self, path: Path) -> None:
        """The endpoints as JSON, written atomically (scripts and tests wait for the file)."""
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.as_dict()))
        os.replace(tmp, path)
