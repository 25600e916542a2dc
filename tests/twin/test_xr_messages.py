"""xr_input and select_input at the edge: each malformed message gets a specific error."""

import json

import pytest

from grasplook.twin.messages import MessageError, SelectInputCommand, XrInput, parse_client_message

GOOD = {"type": "xr_input", "id": 3, "seq": 5, "t": 12.5, "position_m": [0.1, -0.2, 0.3], "gripper": 0.4,
        "engage": True}


def test_a_good_sample_parses():
    message = parse_client_message(json.dumps(GOOD))
    assert isinstance(message, XrInput)
    assert message.position_m == (0.1, -0.2, 0.3) and message.engage is True and message.seq == 5


@pytest.mark.parametrize("change, where", [
    ({"position_m": [0.1, 0.2]}, "position_m.2"),
    ({"position_m": [0.1, 0.2, 11.0]}, "position_m.2"),
    ({"position_m": [0.1, "x", 0.3]}, "position_m.1"),
    ({"gripper": 1.5}, "gripper"),
    ({"engage": 1}, "engage"),            # strict: 1 is not a dead-man state
    ({"seq": -1}, "seq"),
    ({"seq": 2 ** 32}, "seq"),
    ({"seq": 1.5}, "seq"),
    ({"t": None}, "t"),
    ({"extra": 1}, "extra"),
])
def test_each_malformed_sample_is_a_bad_message_naming_the_field(change, where):
    with pytest.raises(MessageError) as info:
        parse_client_message(json.dumps({**GOOD, **change}))
    assert info.value.code == "bad_message" and info.value.message_id == 3
    assert str(info.value).startswith(f"{where}:"), str(info.value)


def test_non_finite_numbers_are_refused():
    text = json.dumps(GOOD).replace("12.5", "NaN")
    with pytest.raises(MessageError) as info:
        parse_client_message(text)
    assert info.value.code == "bad_message" and str(info.value).startswith("t:")


def test_missing_field_is_named():
    data = dict(GOOD)
    del data["engage"]
    with pytest.raises(MessageError, match="^engage: Field required"):
        parse_client_message(json.dumps(data))


def test_select_input():
    message = parse_client_message('{"type": "command", "command": "select_input", "value": "xr"}')
    assert isinstance(message, SelectInputCommand) and message.value == "xr"
    with pytest.raises(MessageError) as info:
        parse_client_message('{"type": "command", "command": "select_input", "value": "mouse"}')
    assert info.value.code == "bad_message" and str(info.value).startswith("value:")
