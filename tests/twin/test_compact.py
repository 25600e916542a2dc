"""The compact encoding (twin/compact.py) on literal bytes, and its deltas (twin/deltas.py)."""

import copy
import json
import math

import msgpack
import pytest

from grasplook.twin import compact
from grasplook.twin.deltas import ROUNDING, DeltaDecoder, DeltaEncoder, ObjectThresholds
from grasplook.twin.messages import CompactState, ObjectsMessage, State


def test_state_bytes_intern_keys_and_pack_floats_as_float32_but_t_as_float64():
    data = compact.encode({"type": "state", "seq": 7, "t": 12.5, "robot": {"gripper": 0.5}})
    assert data == bytes([
        0x84,
        0x00, 0xA5, *b"state",                      # 0 = "type"
        0x01, 0x07,                                 # 1 = "seq"
        0x02, 0xCB, *bytes.fromhex("4029000000000000"),                  # 2 = "t": float64
        0x04, 0x81, 0x0D, 0xCA, *bytes.fromhex("3f000000"),              # robot.gripper: float32
    ])
    assert compact.decode(data) == {"type": "state", "seq": 7, "t": 12.5, "robot": {"gripper": 0.5}}


def test_other_messages_keep_float64_and_unknown_keys_stay_strings():
    data = compact.encode({"type": "pong", "server_t": 0.1, "client_t": None})
    assert data[:1] == b"\x83" and bytes.fromhex("cb3fb999999999999a") in data  # 0.1 as float64
    assert b"server_t" in data
    assert compact.decode(data) == {"type": "pong", "server_t": 0.1, "client_t": None}


def test_an_index_this_client_does_not_know_is_kept_and_video_frames_are_told_apart():
    future = msgpack.packb({0: "state", 120: 3})
    assert compact.decode(future) == {"type": "state", 120: 3}
    assert compact.is_video_frame(b"GLV1\x00\x00") and not compact.is_video_frame(compact.encode({"type": "x"}))


@pytest.mark.parametrize("data", [b"", b"\xc1", msgpack.packb([1, 2]), b"\x92\x01"])
def test_bytes_that_are_not_one_map_are_refused(data):
    with pytest.raises(compact.CompactDecodeError):
        compact.decode(data)


def test_the_key_table_is_append_only():
    # Indices are part of the protocol (docs/protocol.md; twin_codec.js and the Unity kit hold copies).
    assert compact.KEYS[:12] == ("type", "seq", "t", "full", "robot", "teleop", "objects", "perception", "trial",
                                 "removed", "connected", "q")
    assert len(set(compact.KEYS)) == len(compact.KEYS)


# --- deltas --------------------------------------------------------------------------------
def _object(i, t, *, seen_t, x=0.3, score=0.9, stale=False):
    return {"id": i, "class": "micro_tube", "score": score, "position": [x + 0.01 * i, 0.1, 0.05],
            "distance_bbox": 0.41, "distance_mask": None, "age": round(t - seen_t, 4), "visible": True,
            "stale": stale}


def _state(seq, t, *, q0=0.0, objects=(), engaged=False):
    return {"type": "state", "seq": seq, "t": t,
            "robot": {"connected": True, "q": [q0, -1.5707963, 0.0, -1.5707963, 0.0, 0.0],
                      "tcp": [0.3, 0.1, 0.2, 3.14159265, 0.0, 0.0], "gripper": 0.0, "gripper_object": False,
                      "gripper_connected": True, "mode": "RUNNING", "safety": "NORMAL", "program_ready": True,
                      "program_stopped_by_user": False},
            "teleop": {"engaged": engaged, "scale": 3, "locks": [], "mode": "clutch", "target": None,
                       "hold_reason": None if engaged else "not_engaged", "following": False, "limit": None,
                       "following_error_m": 0.0, "input": "haptic"},
            "objects": list(objects), "perception": {"enabled": True, "reason": None, "fps": 2.6}}


def _roundtrip(encoder, decoder, state):
    views = [decoder.apply(compact.decode(compact.encode(m))) for m in encoder.messages(copy.deepcopy(state))]
    assert views[-1] is not None and all(v is None for v in views[:-1])
    return views[-1]


def assert_same_within_rounding(view, state):
    """Every field of ``state`` (the JSON form) in ``view`` (rebuilt from compact), within ROUNDING
    and float32."""
    def same(a, b, key, slack=None):
        if isinstance(b, dict):
            assert isinstance(a, dict) and set(a) >= set(b), key
            for k in b:
                same(a[k], b[k], k, slack)
        elif isinstance(b, list):
            assert isinstance(a, list) and len(a) == len(b), key
            for x, y in zip(a, b):
                same(x, y, key, slack)
        elif isinstance(b, float) and not isinstance(b, bool):
            places = ROUNDING.get(key)
            tol = (0.5 * 10.0 ** -places if places is not None else 0.0) + 1e-6 * max(1.0, abs(b))
            tol += (slack or {}).get(key, 0.0)
            assert a == pytest.approx(b, abs=tol), (key, a, b)
        else:
            assert a == b, (key, a, b)
    # An object is re-sent when it moves beyond the thresholds, so it is within them.
    th = ObjectThresholds()
    slack = {"position": th.position_m, "distance_bbox": th.position_m, "distance_mask": th.position_m,
             "score": th.score}
    objects = {o["id"]: o for o in state["objects"]}
    rebuilt = {o["id"]: o for o in view["objects"]}
    assert set(rebuilt) == set(objects)
    for key, obj in objects.items():
        got = dict(rebuilt[key])
        assert got["age"] == pytest.approx(obj["age"], abs=th.age_s + 1e-3)
        got["age"] = obj["age"]
        same(got, obj, "object", slack)
    same({k: v for k, v in view.items() if k != "objects"}, {k: v for k, v in state.items() if k != "objects"}, "")


def test_a_still_state_is_sent_as_its_clock_only_and_rebuilt_whole():
    encoder, decoder = DeltaEncoder(), DeltaDecoder()
    first = encoder.messages(_state(1, 10.0))
    assert [m["type"] for m in first] == ["objects", "state"] and first[1]["full"] is True
    decoder.apply(first[0])
    decoder.apply(first[1])
    second = encoder.messages(_state(2, 10.02))
    assert second == [{"type": "state", "seq": 2, "t": 10.02}]
    view = decoder.apply(second[0])
    assert_same_within_rounding(view, _state(2, 10.02))
    State.model_validate(view)  # the rebuilt state is a schema-valid JSON state


def test_only_changed_fields_travel_rounded_and_a_full_state_comes_once_a_second():
    encoder, decoder = DeltaEncoder(), DeltaDecoder()
    _roundtrip(encoder, decoder, _state(1, 10.0))
    below = encoder.messages(_state(2, 10.02, q0=0.00004))  # less than q's rounding: not a change
    assert below == [{"type": "state", "seq": 2, "t": 10.02}]
    moved = encoder.messages(_state(3, 10.04, q0=0.12345678, engaged=True))[-1]
    assert moved["robot"] == {"q": [0.1235, -1.5708, 0.0, -1.5708, 0.0, 0.0]}
    assert moved["teleop"] == {"engaged": True, "hold_reason": None}
    full = [m for m in encoder.messages(_state(4, 11.0, q0=0.12345678, engaged=True)) if m["type"] == "state"]
    assert full[0]["full"] is True and full[0]["robot"]["mode"] == "RUNNING"


def test_objects_travel_when_they_change_and_in_full_once_a_second():
    encoder, decoder = DeltaEncoder(), DeltaDecoder()
    a, b = _object(1, 10.0, seen_t=9.9), _object(2, 10.0, seen_t=9.95)
    _roundtrip(encoder, decoder, _state(1, 10.0, objects=[a, b]))
    # Neither moved nor was seen again: nothing but the state.
    same = [_object(1, 10.02, seen_t=9.9), _object(2, 10.02, seen_t=9.95)]
    assert [m["type"] for m in encoder.messages(_state(2, 10.02, objects=same))] == ["state"]
    # One moved 5 mm, the other only 1 mm (below 2 mm): one record travels.
    step = [_object(1, 10.04, seen_t=9.9, x=0.305), _object(2, 10.04, seen_t=9.95, x=0.301)]
    out = encoder.messages(_state(3, 10.04, objects=step))
    assert out[0]["type"] == "objects" and [o["id"] for o in out[0]["objects"]] == [1] and out[0]["removed"] == []
    # Seen again (age restarts), then gone.
    seen = encoder.messages(_state(4, 10.06, objects=[_object(1, 10.06, seen_t=10.06, x=0.305)]))
    assert seen[0]["objects"][0]["age"] == 0.0 and seen[0]["removed"] == [2]
    view = decoder.apply(encoder.messages(_state(5, 10.3, objects=[_object(1, 10.3, seen_t=10.06, x=0.305)]))[-1])
    assert view is not None and [o["id"] for o in view["objects"]] == [1, 2]  # it missed messages 2..4 ...
    for seq, t in ((6, 10.5), (7, 11.0)):  # ... and converges on the next full table, within 1 s
        for m in encoder.messages(_state(seq, t, objects=[_object(1, t, seen_t=10.06, x=0.305)])):
            view = decoder.apply(m)
    assert [o["id"] for o in view["objects"]] == [1] and view["objects"][0]["age"] == pytest.approx(0.94)


def test_a_second_of_moving_states_rebuilds_to_the_json_within_the_rounding():
    encoder, decoder = DeltaEncoder(), DeltaDecoder()
    json_bytes = compact_bytes = 0
    for i in range(60):
        t = 100.0 + i * 0.02
        objects = [_object(k, t, seen_t=t - (i % 8) * 0.02 - 0.01 * k, x=0.3 + 0.001 * i) for k in range(9)]
        state = _state(i + 1, t, q0=math.sin(i / 10), objects=objects, engaged=i > 30)
        json_bytes += len(json.dumps(state, separators=(",", ":")))
        parts = [compact.encode(m) for m in encoder.messages(copy.deepcopy(state))]
        compact_bytes += sum(map(len, parts))
        for part in parts:
            message = compact.decode(part)
            (ObjectsMessage if message["type"] == "objects" else CompactState).model_validate(message)  # the schema
            view = decoder.apply(message)
        assert_same_within_rounding(view, state)
        State.model_validate(view)
    assert compact_bytes < json_bytes / 5, (compact_bytes, json_bytes)


def test_a_field_that_leaves_arrives_as_null():
    encoder, decoder = DeltaEncoder(), DeltaDecoder()
    with_trial = {**_state(1, 1.0), "trial": {"running": True, "elapsed_s": 0.5}}
    _roundtrip(encoder, decoder, with_trial)
    out = encoder.messages(_state(2, 1.02))[-1]
    assert out["trial"] is None
    assert decoder.apply(out)["trial"] is None


def test_a_bare_state_of_a_small_server_still_encodes():
    # grasplook calibrate hand-eye's twin sends states with no fields but seq (state=dict)
    out = DeltaEncoder().messages({"seq": 3})
    assert out[-1] == {"type": "state", "seq": 3, "t": 0.0, "full": True}
