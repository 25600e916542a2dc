"""The WebRTC gateway: its own process, signalling, channels, link figures (docs/remote.md).

Only `settings` and `whip` may be imported by the daemon's process; `gateway` and `peer` run
in the gateway's (aiortc lives there).
"""
