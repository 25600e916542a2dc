"""The browser's compact decoder (grasplook/web/twin_codec.js, run by Node) against the Python one.

The same compact bytes (a moving scene through grasplook.twin.deltas.DeltaEncoder) go through
twin_codec.js and through grasplook.twin.deltas.DeltaDecoder; every rebuilt state must agree.
"""

from __future__ import annotations

import base64
import copy
import json
import math
import shutil
import subprocess
from pathlib import Path

import pytest

from grasplook.twin import compact
from grasplook.twin.deltas import DeltaDecoder, DeltaEncoder
from grasplook.video.header import FrameHeader, encode_frame, split_frame
from tests.twin.test_compact import _object, _state

WEB = Path(__file__).resolve().parents[2] / "grasplook" / "web"
NODE = shutil.which("node")

SCRIPT = """
import { readFileSync } from "node:fs";
import { DeltaDecoder, FrameAssembler, decodeCompact, isFramePart, isVideoFrame, KEYS } from "%s/twin_codec.js";
const input = JSON.parse(readFileSync(0, "utf8"));
const assembler = new FrameAssembler();
const frames = [];
for (const b64 of input.parts) {
  const bytes = Buffer.from(b64, "base64");
  const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
  if (!isFramePart(buffer)) throw new Error("not a part");
  const whole = assembler.add(buffer);
  if (whole) frames.push(Buffer.from(whole).toString("base64"));
}
const decoder = new DeltaDecoder();
const out = { views: [], keys: KEYS, video: isVideoFrame(new TextEncoder().encode("GLV1xx").buffer),
              frames, incomplete: assembler.incomplete };
for (const b64 of input.messages) {
  const bytes = Buffer.from(b64, "base64");
  const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
  const view = decoder.apply(decodeCompact(buffer));
  if (view) out.views.push(view);
}
process.stdout.write(JSON.stringify(out));
"""


@pytest.mark.skipif(NODE is None, reason="needs node (apt-get install nodejs)")
def test_twin_codec_js_rebuilds_the_same_states_as_the_python_decoder():
    encoder, decoder = DeltaEncoder(), DeltaDecoder()
    messages, expected = [], []
    for i in range(70):  # 1.4 s: a full table, deltas, a removal and a second full table
        t = 50.0 + i * 0.02
        objects = [_object(k, t, seen_t=t - (i % 9) * 0.02, x=0.3 + 0.002 * i) for k in range(4 if i < 30 else 3)]
        state = _state(i + 1, t, q0=math.cos(i / 7), objects=objects, engaged=i > 20)
        for m in encoder.messages(copy.deepcopy(state)):
            data = compact.encode(m)
            messages.append(base64.b64encode(data).decode())
            view = decoder.apply(compact.decode(data))
            if view is not None:
                expected.append(view)
    # Video parts: frame 1 whole, frame 2 cut short by frame 3 (given up), frame 3 whole.
    frames = [encode_frame(FrameHeader(1, 10.0 + n, 1.7e9 + n), b"\xff\xd8" + bytes([n]) * 5000) for n in range(3)]
    one, two, three = (split_frame(f, n + 1, 2048) for n, f in enumerate(frames))
    parts = [base64.b64encode(p).decode() for p in one + two[:2] + three]
    done = subprocess.run([NODE, "--experimental-default-type=module", "--input-type=module", "-e",
                           SCRIPT % WEB.as_posix()], input=json.dumps({"messages": messages, "parts": parts}),
                          capture_output=True,
                          text=True, timeout=30, check=False)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out["keys"] == list(compact.KEYS)  # the JS copy of the key table is the Python one
    assert out["video"] is True
    assert [base64.b64decode(f) for f in out["frames"]] == [frames[0], frames[2]] and out["incomplete"] == 1
    assert len(out["views"]) == len(expected) == 70
    for got, want in zip(out["views"], expected):
        assert _close(got, want), (got, want)


def _close(a, b) -> bool:
    if isinstance(b, dict):
        return isinstance(a, dict) and set(a) == set(b) and all(_close(a[k], b[k]) for k in b)
    if isinstance(b, list):
        return isinstance(a, list) and len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b))
    if isinstance(b, float) and not isinstance(a, bool):
        return isinstance(a, (int, float)) and math.isclose(a, b, rel_tol=0, abs_tol=1e-9)
    return a == b
