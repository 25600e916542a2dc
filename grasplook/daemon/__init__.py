"""The daemon: what runs in `grasplook serve`'s process.

The spine that builds the parts (app.py), the task supervisor, the start-up banner and
ready file (endpoints.py), the metrics, the frame and video sources `[camera]` and
`[[video]]` name (sources.py), the `serve --mock` wiring (mock_devices.py), the host-stall
monitor (stalls.py), systemd integration (service.py) and the `serve` command (cli.py).

Below it, shared with the mocks, the video workers and the perception children: the
scheduling helpers (grasplook/realtime.py, grasplook/cpu_wakeup.py) and the listener helper
(grasplook/runner.py).
"""
