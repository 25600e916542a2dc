"""A state as one self-contained compact message (deltas.whole_state): what the WebRTC `twin`
channel sends when opened with protocol grasplook.msgpack, where any message may be lost."""

from grasplook.twin import compact
from grasplook.twin.deltas import DeltaDecoder, whole_state

STATE = {"type": "state", "seq": 41, "t": 1234.5678901,
         "robot": {"connected": True, "q": [0.123456789, -1.5, 0, 0, 0, 0]},
         "teleop": {"engaged": False, "scale": 3},
         "link": {"rtt_ms": 152.25, "loss": 0.03, "degraded": True},
         "objects": [{"id": 7, "class": "pipette", "score": 0.91234, "position": [0.1234567, 0.2, 0.3], "age": 0.25}]}


def test_one_message_carries_the_whole_state_rounded_and_decodes_alone():
    message = compact.decode(compact.encode(whole_state(STATE)))
    assert message["type"] == "state" and message["seq"] == 41 and message["full"] is True
    assert message["t"] == STATE["t"]                                      # the clock stays float64
    assert abs(message["robot"]["q"][0] - 0.1235) < 1e-6                   # rounded once, then float32
    assert message["link"]["degraded"] is True and abs(message["link"]["rtt_ms"] - 152.25) < 1e-3
    assert [o["id"] for o in message["objects"]] == [7] and message["objects"][0]["class"] == "pipette"


def test_a_decoder_shows_each_whole_state_s_own_objects_whatever_was_lost_before():
    decoder = DeltaDecoder()
    first = decoder.apply(compact.decode(compact.encode(whole_state(STATE))))
    assert [o["id"] for o in first["objects"]] == [7] and abs(first["objects"][0]["age"] - 0.25) < 1e-6
    later = {**STATE, "seq": 45, "t": STATE["t"] + 0.08, "objects": [{**STATE["objects"][0], "id": 9}]}
    view = decoder.apply(compact.decode(compact.encode(whole_state(later))))   # 42-44 never arrived
    assert view["seq"] == 45 and [o["id"] for o in view["objects"]] == [9]     # no track left from before
    assert view["teleop"] == {"engaged": False, "scale": 3}
