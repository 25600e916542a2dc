// The viewer over WebRTC (`?remote=1`, docs/remote.md): a WebSocket-shaped object over a peer
// connection, so TwinConnection (connection.js) runs unchanged over it. Signalling is WHIP:
// POST /webrtc on the page's own origin (the gateway, or the twin's port), the answer back.
// Channels as docs/remote.md: `twin` and `camera` unordered with no retransmissions (`camera`
// in GLVP parts, put back together here), `command` reliable, `link` echoed (the gateway
// measures the round trip). No `haptic`: the viewer drives nothing by itself. The link's figures
// (state.link) are shown in a banner of its own.

import { FrameAssembler, isFramePart } from "./twin_codec.js";

const CONNECTING = 0, OPEN = 1, CLOSED = 3;
const LOSSY = { ordered: false, maxRetransmits: 0 };

function iceGathered(pc, timeoutMs = 8000) {
  if (pc.iceGatheringState === "complete") return Promise.resolve();
  return new Promise((resolve) => {
    const timer = setTimeout(resolve, timeoutMs);  // answer with what was gathered by then
    pc.addEventListener("icegatheringstatechange", () => {
      if (pc.iceGatheringState === "complete") { clearTimeout(timer); resolve(); }
    });
  });
}

function linkBanner() {
  let banner = document.getElementById("link-banner");
  if (!banner) {
    banner = document.createElement("div");
    banner.id = "link-banner";
    banner.setAttribute("role", "status");
    banner.style.cssText = "position:fixed;right:8px;bottom:8px;padding:4px 8px;border-radius:4px;"
      + "font:12px sans-serif;background:#223;color:#dde;z-index:10";
    document.body.appendChild(banner);
  }
  return banner;
}

export function showLink(link) {
  const banner = linkBanner();
  const rtt = link.rtt_ms == null ? "–" : `${link.rtt_ms.toFixed(1)} ms`;
  const loss = link.loss == null ? "–" : `${(link.loss * 100).toFixed(1)} %`;
  const rate = link.out_kbit_s == null ? "–" : `${Math.round(link.out_kbit_s)} kbit/s`;
  banner.textContent = `${link.degraded ? "link degraded · " : ""}WebRTC · RTT ${rtt} · loss ${loss} · ${rate}`;
  banner.dataset.degraded = String(Boolean(link.degraded));
  banner.style.background = link.degraded ? "#a33" : "#223";
}

export function whipUrl(location) {
  return new URL("/webrtc", location.href).href;
}

export class WebRtcSocket {
  constructor(url, { token = "", iceServers = [] } = {}) {
    this.url = url;
    this.readyState = CONNECTING;
    this.protocol = "";            // JSON, as over a websocket without a subprotocol
    this.binaryType = "arraybuffer";
    this.onopen = this.onmessage = this.onclose = this.onerror = null;
    this.link = null;              // the newest state.link
    this._token = token;
    this._location = null;
    const pc = this._pc = new RTCPeerConnection({ iceServers });
    this._twin = pc.createDataChannel("twin", LOSSY);
    this._command = pc.createDataChannel("command");
    this._camera = pc.createDataChannel("camera", LOSSY);
    this._link = pc.createDataChannel("link", LOSSY);
    for (const channel of [this._twin, this._command, this._camera, this._link]) channel.binaryType = "arraybuffer";
    this._twin.onmessage = (event) => this._state(event.data);
    this._command.onmessage = (event) => this._deliver(event.data);
    this._frames = new FrameAssembler();  // `camera` brings each frame as GLVP parts
    this._camera.onmessage = (event) => this._frame(event.data);
    this._link.onmessage = (event) => { if (this._link.readyState === "open") this._link.send(event.data); };
    this._command.onopen = () => {
      this.readyState = OPEN;
      if (this.onopen) this.onopen({});
    };
    this._command.onclose = () => this._closed();
    pc.onconnectionstatechange = () => {
      if (pc.connectionState === "failed" || pc.connectionState === "closed") this._closed();
    };
    this._connect().catch((err) => {
      console.warn("WebRTC: could not connect:", String(err));
      if (this.onerror) this.onerror({ message: String(err) });
      this._closed();
    });
  }

  async _connect() {
    const pc = this._pc;
    await pc.setLocalDescription(await pc.createOffer());
    await iceGathered(pc);  // WHIP without trickle: every candidate in the offer
    const headers = { "Content-Type": "application/sdp" };
    if (this._token) headers.Authorization = `Bearer ${this._token}`;
    const response = await fetch(this.url, { method: "POST", headers, body: pc.localDescription.sdp });
    const body = await response.text();
    if (response.status !== 201) throw new Error(`${response.status}: ${body.trim()}`);
    this._location = new URL(response.headers.get("Location"), this.url).href;
    await pc.setRemoteDescription({ type: "answer", sdp: body });
  }

  _state(text) {
    if (this.readyState !== OPEN) return;  // states before the hello's channel is open: newest wins anyway
    try {
      const link = JSON.parse(text).link;
      if (link) { this.link = link; showLink(link); }
    } catch (err) { /* passed on as it came: the connection reports it */ }
    this._deliver(text);
  }

  _frame(data) {
    if (!isFramePart(data)) return;
    const frame = this._frames.add(data);
    if (frame) this._deliver(frame);
  }

  _deliver(data) {
    if (this.readyState === OPEN && this.onmessage) this.onmessage({ data });
  }

  send(data) {
    if (this._command.readyState === "open") this._command.send(data);
  }

  close() {
    if (this._location) {
      const headers = this._token ? { Authorization: `Bearer ${this._token}` } : {};
      fetch(this._location, { method: "DELETE", headers }).catch(() => {});
      this._location = null;
    }
    this._pc.close();
    this._closed();
  }

  _closed() {
    if (this.readyState === CLOSED) return;
    this.readyState = CLOSED;
    if (this.onclose) this.onclose({ code: 1006, reason: "WebRTC connection closed" });
  }
}
