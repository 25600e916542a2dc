"""Configuration of the WebRTC gateway (``[remote]``, docs/remote.md).

The root config mounts ``RemoteSettings`` and refuses ``enabled`` without a control token and
TLS (grasplook/config.py). Importable by the daemon: no aiortc here.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, field_validator


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class IceServer(_Section):
    """One STUN or TURN server, as RTCIceServer: ``urls`` like ``stun:host:3478`` or
    ``turn:host:3478?transport=udp``; TURN needs ``username`` and ``credential``."""

    urls: tuple[str, ...] = Field(min_length=1)
    username: str = ""
    credential: str = Field("", repr=False)

    @field_validator("urls")
    @classmethod
    def _schemes(cls, value):
        for url in value:
            if not url.startswith(("stun:", "turn:", "turns:")):
                raise ValueError(f"{url!r}: an ICE server URL starts with stun:, turn: or turns:")
        return value


class RemoteSettings(_Section):
    # The WebRTC gateway (grasplook/remote/gateway.py): a process of its own beside the daemon.
    enabled: bool = False
    # Where the gateway takes WHIP offers (POST /webrtc, HTTPS with [twin] tls_cert): 0 = any free port.
    host: str = "127.0.0.1"
    port: int = Field(8766, ge=0, le=65535)
    # STUN/TURN servers for the gateway's side of ICE (the client brings its own).
    ice_servers: tuple[IceServer, ...] = ()
    # Read-only remote viewers without the token: twin states, commands that need no control,
    # cameras; never the haptic channel.
    allow_viewers: bool = False
    # At most this many peer connections at once (operators and viewers); beyond it, 503.
    max_peers: int = Field(4, ge=1, le=64)
    # An offer (SDP) larger than this is refused with 413 before it is read.
    max_offer_bytes: int = Field(16384, ge=1024, le=262144)
    # state.link.degraded (the viewer's "link degraded" banner) past either of these.
    degraded_rtt_ms: float = Field(150.0, gt=0.0, le=10000.0)
    degraded_loss: float = Field(0.05, gt=0.0, le=1.0)
    # The link figures (state.link) are measured over windows this long, s.
    report_interval_s: float = Field(0.5, ge=0.05, le=5.0)
    # A camera frame goes only onto an idle peer connection (nothing queued: haptic and twin first)
    # and only up to this size, so a haptic reply waits behind at most one such frame; others are
    # skipped, never queued.
    camera_max_frame_bytes: int = Field(65536, ge=4096, le=16 * 2**20)
    # A peer whose ICE stays disconnected or failed this long is closed (its UDP source goes away;
    # the daemon already stopped the arm after [haptic] stale_s).
    disconnected_close_s: float = Field(10.0, ge=0.5, le=300.0)
