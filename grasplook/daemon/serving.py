"""`serve`: run the Application until a signal stops it, and the WebRTC gateway beside it.

The daemon's own process never carries WebRTC (no DTLS, SCTP or aiortc here: docs/remote.md).
With ``[remote] enabled`` the gateway runs as a child process (`grasplook remote gateway`),
started once the daemon listens, told the daemon's addresses through the ready file, and
stopped after the daemon's own shutdown; if it dies, the cell goes on serving its local
clients and ``POST /webrtc`` answers 502.
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
import signal
import sys
import tempfile
from pathlib import Path

from grasplook import __version__, aio, realtime
from grasplook.config import Settings
from grasplook.daemon import service
from grasplook.daemon.app import Application

log = logging.getLogger("grasplook.daemon")

GATEWAY_READY_S = 20.0   # aiortc's import and the first listen
GATEWAY_STOP_S = 5.0


async def serve(settings: Settings, *, mock: bool, ready_file: Path | None = None,
                config_path: Path | None = None) -> int:
    app = Application(settings, mock=mock)
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, app.request_stop)
    log.info("starting (pid %d)", os.getpid())
    starting = asyncio.create_task(app.start(), name="start-up")
    stop = asyncio.create_task(app._stop.wait(), name="stop-signal")
    await asyncio.wait({starting, stop}, return_when=asyncio.FIRST_COMPLETED)
    if not starting.done():
        log.info("stop requested during start-up")
        await aio.stop_task(starting, timeout_s=2.0)
    await aio.stop_task(stop)
    if not starting.done() or starting.cancelled():
        await app.shutdown()
        return app.exit_status
    if (error := starting.exception()) is not None:
        await app.shutdown()  # close what started before the failure (mocks, sockets)
        raise error
    endpoints = starting.result()
    p = app.settings.perception  # an in-thread detector must not run at a helper's real-time priority
    app.scheduling = realtime.serving(settings.daemon, heavy_threads=app.perception.enabled and
                                      p.detector == "maskrcnn" and not p.detector_process)
    app.gc_pauses.install()  # pauses while serving: not start-up's one full collection (settle_heap)
    # raise_priority gave every other thread the helpers' class: the monitor goes back to the
    # loop's, and the settling just done (a full collection holding the GIL) is no stall
    app.stalls.serving(settings.daemon.realtime_priority)
    print(endpoints.banner(__version__, mock=mock, cameras=app.video.ids), flush=True)
    gateway: Gateway | None = None
    with tempfile.TemporaryDirectory(prefix="grasplook-") as scratch:
        daemon_ready = ready_file or Path(scratch) / "daemon.json"
        endpoints.write_ready_file(daemon_ready)
        if settings.remote.enabled:
            gateway = Gateway(config_path, daemon_ready, Path(scratch) / "gateway.json")
            await gateway.start(app)
        service.notify("READY=1", f"STATUS=serving {endpoints.twin_url}")
        try:
            await app.wait()
        finally:
            service.notify("STOPPING=1")
            await app.shutdown()
            if gateway is not None:
                await gateway.stop()
            realtime.restore(app.scheduling)
    return app.exit_status


class Gateway:
    """The `grasplook remote gateway` child: started, waited for, stopped."""

    def __init__(self, config_path: Path | None, daemon_ready: Path, gateway_ready: Path) -> None:
        self.args = [sys.executable, "-m", "grasplook", "remote", "gateway", "--daemon-ready-file",
                     str(daemon_ready), "--ready-file", str(gateway_ready)]
        if config_path is not None:
            self.args += ["--config", str(config_path)]
        self.ready = gateway_ready
        self.process: asyncio.subprocess.Process | None = None

    async def start(self, app: Application) -> None:
        self.process = await asyncio.create_subprocess_exec(*self.args)  # inherits the environment and stdout
        deadline = asyncio.get_running_loop().time() + GATEWAY_READY_S
        while not self.ready.exists():
            if self.process.returncode is not None or asyncio.get_running_loop().time() > deadline:
                log.error("the WebRTC gateway did not start (exit %s): POST /webrtc answers 502; the cell serves "
                          "its local clients", self.process.returncode)
                return
            await asyncio.sleep(0.1)
        port = json.loads(self.ready.read_text())["port"]
        if app.gateway_relay is not None:
            app.gateway_relay.port = port   # [remote] port = 0 gives the gateway any free port
        log.info("WebRTC gateway (pid %d) takes offers on port %d, and through the twin's port at /webrtc",
                 self.process.pid, port)

    async def stop(self) -> None:
        process = self.process
        if process is None or process.returncode is not None:
            return
        process.send_signal(signal.SIGTERM)
        try:
            async with asyncio.timeout(GATEWAY_STOP_S):
                await process.wait()
        except TimeoutError:
            log.warning("the WebRTC gateway did not stop within %.0f s: killed", GATEWAY_STOP_S)
            process.kill()
            await process.wait()
