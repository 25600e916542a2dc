"""The Unity kit's compact decoder (clients/unity/Runtime/TwinCompact.cs, run by Mono) against Python's.

The same compact bytes (a moving scene through grasplook.twin.deltas.DeltaEncoder) go through
TwinCompact.cs and through grasplook.twin.deltas.DeltaDecoder; every rebuilt state must be the
same, and GLVP parts must come back as the same GLV1 frames.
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
from tests.clients.test_twin_codec_js import _close
from tests.twin.test_compact import _object, _state

SOURCE = Path(__file__).resolve().parents[2] / "clients" / "unity" / "Runtime" / "TwinCompact.cs"

HARNESS = """
using System;
using System.Collections.Generic;
using GraspLook.Twin;

public static class Harness
{
    public static void Main()
    {
        var decoder = new CompactDeltaDecoder();
        var parts = new FramePartAssembler();
        string line;
        var output = new List<string>();
        while ((line = Console.ReadLine()) != null)
        {
            if (line.Length == 0) continue;
            byte[] bytes = Convert.FromBase64String(line.Substring(2));
            if (line[0] == 'm')
            {
                var view = decoder.Apply(CompactCodec.Decode(bytes));
                if (view != null) output.Add(CompactCodec.ToJson(view));
            }
            else
            {
                byte[] whole = parts.Add(bytes);
                if (whole != null) output.Add("\\"" + Convert.ToBase64String(whole) + "\\"");
            }
        }
        string keys = CompactCodec.ToJson(new List<object>(CompactCodec.Keys));
        Console.Write("{\\"out\\":[" + string.Join(",", output) + "],\\"keys\\":" + keys
                      + ",\\"incomplete\\":" + parts.Incomplete + "}");
    }
}
"""


@pytest.mark.skipif(shutil.which("mcs") is None or shutil.which("mono") is None,
                    reason="needs Mono (apt-get install -y mono-mcs mono-runtime)")
def test_twin_compact_cs_rebuilds_the_same_states_and_frames(tmp_path):
    harness = tmp_path / "Harness.cs"
    harness.write_text(HARNESS)
    exe = tmp_path / "harness.exe"
    built = subprocess.run(["mcs", "-langversion:7.2", "-warnaserror+", f"-out:{exe}", str(SOURCE), str(harness)],
                           capture_output=True, text=True, timeout=120, check=False)
    assert built.returncode == 0, built.stdout + built.stderr

    encoder, decoder = DeltaEncoder(), DeltaDecoder()
    lines, expected = [], []
    for i in range(70):  # 1.4 s: a full table, deltas, a removal, a trial that comes and goes
        t = 50.0 + i * 0.02
        objects = [_object(k, t, seen_t=t - (i % 9) * 0.02, x=0.3 + 0.002 * i) for k in range(4 if i < 30 else 3)]
        state = _state(i + 1, t, q0=math.cos(i / 7), objects=objects, engaged=i > 20)
        if 10 <= i < 40:
            state["trial"] = {"running": True, "trial_id": 3, "elapsed_s": round(0.02 * (i - 10), 3)}
        for m in encoder.messages(copy.deepcopy(state)):
            data = compact.encode(m)
            lines.append("m " + base64.b64encode(data).decode())
            view = decoder.apply(compact.decode(data))
            if view is not None:
                expected.append(view)
    frames = [encode_frame(FrameHeader(1, 10.0 + n, 1.7e9 + n), b"\xff\xd8" + bytes([n]) * 5000) for n in range(3)]
    one, two, three = (split_frame(f, n + 1, 2048) for n, f in enumerate(frames))
    lines += ["p " + base64.b64encode(p).decode() for p in one + two[:2] + three]

    ran = subprocess.run(["mono", str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True,
                         timeout=60, check=False)
    assert ran.returncode == 0, ran.stderr
    result = json.loads(ran.stdout)
    assert result["keys"] == list(compact.KEYS) and result["incomplete"] == 1  # the C# key table is Python's
    states = [o for o in result["out"] if isinstance(o, dict)]
    got_frames = [base64.b64decode(o) for o in result["out"] if isinstance(o, str)]
    assert got_frames == [frames[0], frames[2]]
    assert len(states) == len(expected) == 70
    for got, want in zip(states, expected):
        assert _close(got, want), (got, want)
