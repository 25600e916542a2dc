// The compact twin encoding, "grasplook.msgpack" (docs/protocol.md, "Compact encoding"): the
// browser's half of grasplook/twin/compact.py and grasplook/twin/deltas.py. No sockets here.
//
// decodeCompact(arrayBuffer) -> the JSON-shaped message; DeltaDecoder.apply(message) -> the JSON
// form of a state (objects included) for a "state" message, null for any other.

import { decode } from "./vendor/msgpack.bundle.min.js";

export const COMPACT_SUBPROTOCOL = "grasplook.msgpack";

// Interned map keys, index -> name: the same append-only table as grasplook/twin/compact.py KEYS.
export const KEYS = [
  "type", "seq", "t", "full", "robot", "teleop", "objects", "perception", "trial", "removed",
  "connected", "q", "tcp", "gripper", "gripper_object", "gripper_connected", "mode", "safety",
  "program_ready", "program_stopped_by_user",
  "engaged", "scale", "locks", "target", "hold_reason", "force", "haptic_n", "base_n", "gripper_n",
  "following", "limit", "following_error_m", "input",
  "id", "class", "score", "position", "distance_bbox", "distance_mask", "age", "visible", "stale",
  "enabled", "reason", "state", "detector", "weights", "source", "fps", "frames", "tracks",
  "latency_ms", "inference_ms", "centering_ms", "frames_without_pose", "restarts", "last_error",
];

const keyName = (key) => (typeof key === "number" && key >= 0 && key < KEYS.length ? KEYS[key] : key);

// A GLV1 video frame (grasplook/video/header.py) rather than a compact message (always a map).
export function isVideoFrame(buffer) {
  if (!(buffer instanceof ArrayBuffer) || buffer.byteLength < 4) return false;
  const b = new Uint8Array(buffer, 0, 4);
  return b[0] === 0x47 && b[1] === 0x4c && b[2] === 0x56 && b[3] === 0x31;  // "GLV1"
}

// Throws on bytes that are not one MessagePack map.
export function decodeCompact(buffer) {
  const message = decode(new Uint8Array(buffer), { mapKeyConverter: keyName });
  if (message === null || typeof message !== "object" || Array.isArray(message)) {
    throw new Error("a compact twin message must be a map");
  }
  return message;
}

function merge(into, delta) {
  for (const [key, value] of Object.entries(delta)) {
    const current = into[key];
    if (value !== null && typeof value === "object" && !Array.isArray(value)
        && current !== null && typeof current === "object" && !Array.isArray(current)) {
      merge(current, value);
    } else {
      into[key] = value;
    }
  }
}

export class DeltaDecoder {
  constructor() {
    this.state = null;
    this.objects = new Map();  // id -> [record, its message's t]
    this.objectsMessages = 0;
  }

  apply(message) {
    if (message.type === "objects") {
      this.objectsMessages += 1;
      const t = typeof message.t === "number" ? message.t : 0;
      if (message.full) this.objects.clear();
      for (const record of message.objects || []) this.objects.set(record.id, [record, t]);
      for (const id of message.removed || []) this.objects.delete(id);
      return null;
    }
    if (message.type !== "state") return null;
    const delta = { ...message };
    delete delta.full;
    if (message.full || this.state === null) this.state = delta;
    else merge(this.state, delta);
    const view = structuredClone(this.state);  // listeners may keep or change it
    const t = typeof view.t === "number" ? view.t : 0;
    view.objects = [...this.objects.values()]
      .sort((a, b) => a[0].id - b[0].id)
      .map(([record, sentT]) => ({ ...structuredClone(record),
        age: Math.round(((record.age || 0) + Math.max(0, t - sentT)) * 1e4) / 1e4 }));
    return view;
  }
}

// A compact connection gets each video frame as GLVP parts (grasplook/video/header.py,
// split_frame): little-endian <4sHIHH (magic "GLVP", camera index uint16, frame number uint32,
// part index uint16, part count uint16), then a slice of the GLV1 frame. add() returns the whole
// GLV1 frame (an ArrayBuffer) once its last part is in, else null.
export function isFramePart(buffer) {
  if (!(buffer instanceof ArrayBuffer) || buffer.byteLength < 14) return false;
  const b = new Uint8Array(buffer, 0, 4);
  return b[0] === 0x47 && b[1] === 0x4c && b[2] === 0x56 && b[3] === 0x50;  // "GLVP"
}

export class FrameAssembler {
  constructor() {
    this.open = new Map();  // camera -> {number, count, parts}
    this.incomplete = 0;
  }

  add(buffer) {
    const view = new DataView(buffer);
    const camera = view.getUint16(4, true), number = view.getUint32(6, true);
    const index = view.getUint16(10, true), count = view.getUint16(12, true);
    if (count === 0 || index >= count) return null;
    let current = this.open.get(camera);
    if (!current || current.number !== number) {
      if (current) this.incomplete += 1;
      this.open.delete(camera);
      if (index !== 0) return null;  // joined or lost mid-frame: wait for the next one
      current = { number, count, parts: [] };
      this.open.set(camera, current);
    }
    if (index !== current.parts.length || count !== current.count) {
      this.open.delete(camera);
      this.incomplete += 1;
      return null;
    }
    current.parts.push(new Uint8Array(buffer, 14));
    if (current.parts.length < count) return null;
    this.open.delete(camera);
    const size = current.parts.reduce((n, p) => n + p.byteLength, 0);
    const whole = new Uint8Array(size);
    let at = 0;
    for (const p of current.parts) { whole.set(p, at); at += p.byteLength; }
    return whole.buffer;
  }
}
