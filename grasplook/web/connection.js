// The twin websocket (docs/protocol.md): reconnects, pings once a second, matches replies by id.
//
// Events (EventTarget): "status" {detail: "connecting"|"connected"|"closed"},
// "hello", "state", "reply" (ack/error with our id), "error" (error without our id),
// "frame" {detail: a video frame, see parseVideoFrame}, "rtt" {detail: seconds},
// "xr_feedback" (the answer to an xr_input).
//
// It asks for the compact encoding (the "grasplook.msgpack" subprotocol, twin_codec.js) unless
// constructed with {encoding: "json"}; a server without it answers in JSON. Either way the
// "state" events carry whole states (objects included): encodingUsed says which was agreed.

import {
  COMPACT_SUBPROTOCOL, DeltaDecoder, FrameAssembler, decodeCompact, isFramePart, isVideoFrame,
} from "./twin_codec.js";

// The WebRTC transport instead of the websocket (`?remote=1`, docs/remote.md), loaded only then.
const REMOTE = typeof location !== "undefined" && new URLSearchParams(location.search).get("remote") === "1";
const webrtc = REMOTE ? await import("./webrtc.js") : null;

export const VIDEO_MAGIC = "GLV1";
export const VIDEO_HEADER_BYTES = 22;

// A binary twin message: little-endian <4sHdd header (magic "GLV1", camera index uint16,
// capture time on the server's monotonic clock and on its wall clock, float64 s), then a JPEG.
// Returns {camera, monotonicS, wallS, jpeg: Blob} or null when it is not a video frame.
export function parseVideoFrame(buffer) {
  if (!(buffer instanceof ArrayBuffer) || buffer.byteLength < VIDEO_HEADER_BYTES + 2) return null;
  const view = new DataView(buffer);
  const magic = String.fromCharCode(view.getUint8(0), view.getUint8(1), view.getUint8(2), view.getUint8(3));
  if (magic !== VIDEO_MAGIC || view.getUint8(22) !== 0xff || view.getUint8(23) !== 0xd8) return null;
  return {
    camera: view.getUint16(4, true),
    monotonicS: view.getFloat64(6, true),
    wallS: view.getFloat64(14, true),
    jpeg: new Blob([buffer.slice(VIDEO_HEADER_BYTES)], { type: "image/jpeg" }),
  };
}

export class TwinConnection extends EventTarget {
  constructor(url, { pingIntervalMs = 1000, maxBackoffMs = 5000, encoding = "msgpack" } = {}) {
    super();
    this.url = url;
    this.encoding = encoding;    // asked for: "msgpack" or "json"
    this.encodingUsed = null;    // agreed with the server, once open
    this.twinBytes = 0;          // twin messages received, bytes (video frames not counted)
    this._deltas = null;         // DeltaDecoder while the compact encoding is in use
    this._offerCompact = encoding === "msgpack";  // this attempt offers grasplook.msgpack
    this.pingIntervalMs = pingIntervalMs;
    this.maxBackoffMs = maxBackoffMs;
    this.status = "closed";
    this.hello = null;
    this.state = null;
    this.rttS = null;
    this.statesReceived = 0;
    this.droppedStates = 0;   // gaps in seq: the server skipped states for us
    this.framesReceived = 0;
    this.badFrames = 0;
    this.wantCameras = new Set();  // camera ids (null: the first camera) to stream, kept over reconnects
    this._stateAtMs = 0;
    this._nextId = 1;
    this._pending = new Map();  // id -> {resolve, timer}
    this._ws = null;
    this._backoffMs = 500;
    this._pingTimer = null;
    this._stopped = false;
  }

  start() {
    this._stopped = false;
    this._open();
  }

  stop() {
    this._stopped = true;
    if (this._ws) this._ws.close();
  }

  _setStatus(status) {
    this.status = status;
    this.dispatchEvent(new CustomEvent("status", { detail: status }));
  }

  _open() {
    this._setStatus("connecting");
    let ws;
    try {
      ws = webrtc ? new webrtc.WebRtcSocket(webrtc.whipUrl(location))
        : this._offerCompact ? new WebSocket(this.url, [COMPACT_SUBPROTOCOL]) : new WebSocket(this.url);
    } catch (err) {
      this._scheduleReconnect();
      return;
    }
    ws.binaryType = "arraybuffer";
    this._ws = ws;
    let opened = false;
    ws.onopen = () => {
      opened = true;
      this._backoffMs = 500;
      this.encodingUsed = ws.protocol === COMPACT_SUBPROTOCOL ? "msgpack" : "json";
      this._deltas = this.encodingUsed === "msgpack" ? new DeltaDecoder() : null;
      this._assembler = new FrameAssembler();
    };
    ws.onmessage = (event) => this._onMessage(event.data);
    ws.onclose = () => {
      clearInterval(this._pingTimer);
      this._pingTimer = null;
      this._ws = null;
      this.hello = null;
      for (const [, pending] of this._pending) {
        clearTimeout(pending.timer);
        pending.resolve({ type: "error", code: "closed", message: "connection closed" });
      }
      this._pending.clear();
      this._setStatus("closed");
      if (!opened && this.encoding === "msgpack") {
        // A browser fails the handshake of a server that answers no subprotocol (one without the
        // compact encoding): try once more at once without it, then offer it again after that.
        this._offerCompact = !this._offerCompact;
        if (!this._offerCompact && !this._stopped) {
          setTimeout(() => { if (!this._stopped) this._open(); }, 0);
          return;
        }
      }
      this._scheduleReconnect();
    };
  }

  _scheduleReconnect() {
    if (this._stopped) return;
    const delay = this._backoffMs;
    this._backoffMs = Math.min(this.maxBackoffMs, this._backoffMs * 2);
    setTimeout(() => { if (!this._stopped) this._open(); }, delay);
  }

  _onMessage(data) {
    if (typeof data !== "string" && this._deltas && isFramePart(data)) {
      data = this._assembler.add(data);  // a compact connection's video comes in parts
      if (!data) return;
    } else if (typeof data !== "string" && this._deltas && !isVideoFrame(data)) {
      this.twinBytes += data.byteLength;
      let msg;
      try {
        msg = decodeCompact(data);
      } catch (err) {
        console.warn("twin: bad compact message from server", err);
        return;
      }
      if (msg.type === "state" || msg.type === "objects") {
        msg = this._deltas.apply(msg);  // a whole state, or null after an objects message
        if (!msg) return;
      }
      this._dispatch(msg);
      return;
    }
    if (typeof data !== "string") {
      const frame = parseVideoFrame(data);
      if (!frame) { this.badFrames += 1; return; }
      const info = ((this.hello && this.hello.cameras) || [])[frame.camera] || {};
      frame.id = info.id;
      frame.receivedMs = performance.now();
      this.framesReceived += 1;
      this.dispatchEvent(new CustomEvent("frame", { detail: frame }));
      return;
    }
    this.twinBytes += data.length;
    let msg;
    try {
      msg = JSON.parse(data);
    } catch (err) {
      console.warn("twin: bad JSON from server", err);
      return;
    }
    this._dispatch(msg);
  }

  _dispatch(msg) {
    switch (msg.type) {
      case "hello":
        this.hello = msg;
        this._setStatus("connected");
        this._pingTimer = setInterval(() => this.ping(), this.pingIntervalMs);
        this.ping();
        for (const camera of this.wantCameras) this.request(cameraCommand(camera, true));
        this.dispatchEvent(new CustomEvent("hello", { detail: msg }));
        break;
      case "state":
        if (this.state && Number.isInteger(msg.seq) && Number.isInteger(this.state.seq)) {
          this.droppedStates += Math.max(0, msg.seq - this.state.seq - 1);
        }
        this.state = msg;
        this._stateAtMs = performance.now();
        this.statesReceived += 1;
        this.dispatchEvent(new CustomEvent("state", { detail: msg }));
        break;
      case "pong": {
        const pending = this._take(msg.id);
        if (typeof msg.client_t === "number") {
          this.rttS = performance.now() / 1000 - msg.client_t;
          this.dispatchEvent(new CustomEvent("rtt", { detail: this.rttS }));
        }
        if (pending) pending.resolve(msg);
        break;
      }
      case "ack":
      case "error": {
        const pending = this._take(msg.id);
        if (pending) {
          pending.resolve(msg);
          this.dispatchEvent(new CustomEvent("reply", { detail: msg }));
        } else if (msg.type === "error") {
          this.dispatchEvent(new CustomEvent("error", { detail: msg }));
        }
        break;
      }
      case "xr_feedback":
        this.dispatchEvent(new CustomEvent("xr_feedback", { detail: msg }));
        break;
      default:
        break;  // newer servers may add message types
    }
  }

  _take(id) {
    const pending = this._pending.get(id);
    if (pending) {
      clearTimeout(pending.timer);
      this._pending.delete(id);
    }
    return pending;
  }

  // Sends message with a fresh id; resolves with the ack/error/pong (or a local error).
  request(message, timeoutMs = 3000) {
    return new Promise((resolve) => {
      if (!this._ws || this._ws.readyState !== WebSocket.OPEN) {
        resolve({ type: "error", code: "not_connected", message: "not connected to the twin server" });
        return;
      }
      const id = this._nextId++;
      const timer = setTimeout(() => {
        this._pending.delete(id);
        resolve({ type: "error", id, code: "timeout", message: `no reply within ${timeoutMs} ms` });
      }, timeoutMs);
      this._pending.set(id, { resolve, timer });
      this._ws.send(JSON.stringify({ ...message, id }));
    });
  }

  // Fire and forget (xr_input at the headset's frame rate): false when not connected.
  send(message) {
    if (!this._ws || this._ws.readyState !== WebSocket.OPEN) return false;
    this._ws.send(JSON.stringify(message));
    return true;
  }

  command(name, fields = {}, token = "") {
    const message = { type: "command", command: name, ...fields };
    if (token) message.token = token;
    return this.request(message);
  }

  ping() {
    return this.request({ type: "ping", client_t: performance.now() / 1000 });
  }

  // Opt in to (or out of) one camera's frames; camera: an id of hello.cameras, or null for the first.
  setCamera(enabled, camera = null) {
    if (enabled) this.wantCameras.add(camera); else this.wantCameras.delete(camera);
    return this.request(cameraCommand(camera, enabled));
  }

  // Age of a frame now, s: the server's clock (the newest state's t, advanced by the time since it
  // arrived) minus the frame's capture time. Needs no clock agreement between the two machines, and
  // holds in a replay too, where states and frames carry recorded times. Null before any state.
  frameAgeS(frame, nowMs = performance.now()) {
    if (!this.state || typeof this.state.t !== "number") return null;
    return this.state.t + (nowMs - this._stateAtMs) / 1000 - frame.monotonicS;
  }
}

function cameraCommand(camera, enabled) {
  const message = { type: "command", command: "camera", enabled };
  if (camera !== null && camera !== undefined) message.camera = camera;
  return message;
}

// ws URL for the page: ?ws=... wins, else the /twin endpoint of the server that served the page.
export function defaultTwinUrl(location) {
  const params = new URLSearchParams(location.search);
  if (params.get("ws")) return params.get("ws");
  if (location.protocol === "http:" || location.protocol === "https:") {
    const scheme = location.protocol === "https:" ? "wss:" : "ws:";
    return `${scheme}//${location.host}/twin`;
  }
  return "ws://127.0.0.1:8765/twin";
}
