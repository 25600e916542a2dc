"""What the haptic bridge did, cycle by cycle: a CSV recorder and a `/health` endpoint.

The CSV has one row per device cycle. Its first ten columns are fixed (docs/kinesthetic.md):
``t_s,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,fx_n,fy_n,fz_n`` — the handle's position and velocity
in the haptic frame and the force the bridge commanded to it — and the columns after them
split that force (the replies' part after the passivity controller, the local walls) and
give the observer's energy and the damping it added, per axis and for the gripper.

`HealthServer` answers ``GET /health`` with the bridge's `status()` as JSON, from a thread
of its own (the device loop never waits on it).
"""

from __future__ import annotations

import csv
import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import IO, Callable

from grasplook.integrations.haptic_bridge import Cycle

HEADER = ("t_s", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s", "fx_n", "fy_n", "fz_n",
          "channel_fx_n", "channel_fy_n", "channel_fz_n", "local_fx_n", "local_fy_n", "local_fz_n",
          "gripper_gap_m", "gripper_n", "energy_x_j", "energy_y_j", "energy_z_j", "energy_gripper_j",
          "damping_x_n_s_m", "damping_y_n_s_m", "damping_z_n_s_m", "damping_gripper_n_s_m")


class CycleRecorder:
    """Writes each `Cycle` as one CSV row; `close()` flushes."""

    def __init__(self, stream: IO[str]) -> None:
        self._stream = stream
        self._writer = csv.writer(stream, lineterminator="\n")
        self._writer.writerow(HEADER)
        self.rows = 0
        self._t0: float | None = None

    def __call__(self, cycle: Cycle) -> None:
        if self._t0 is None:
            self._t0 = cycle.t_s
        r = cycle.reading
        self._writer.writerow((
            f"{cycle.t_s - self._t0:.6f}", *(f"{c:.7f}" for c in r.position_m),
            *(f"{c:.6f}" for c in cycle.velocity_m_s), *(f"{c:.5f}" for c in cycle.force_n),
            *(f"{c:.5f}" for c in cycle.channel_n), *(f"{c:.5f}" for c in cycle.local_n),
            f"{r.gripper_gap_m:.6f}", f"{cycle.gripper_n:.5f}", *(f"{c:.7f}" for c in cycle.energy_j),
            *(f"{c:.4f}" for c in cycle.damping_n_s_m)))
        self.rows += 1

    def close(self) -> None:
        self._stream.flush()


class HealthServer:
    """``GET /health`` → ``status()`` as JSON, on its own thread; `close()` stops it."""

    def __init__(self, status: Callable[[], dict], host: str = "127.0.0.1", port: int = 0) -> None:
        lock = threading.Lock()

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 (http.server's name)
                if self.path.split("?")[0] != "/health":
                    self.send_error(404, "only /health is served here")
                    return
                with lock:
                    body = json.dumps(status()).encode()
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, format: str, *args) -> None:  # noqa: A002 (http.server's signature)
                pass

        self._server = ThreadingHTTPServer((host, port), Handler)
        self.port = self._server.server_address[1]
        self._thread = threading.Thread(target=self._server.serve_forever, name="bridge-health", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._server.shutdown()
        self._server.server_close()
        self._thread.join(timeout=2.0)
