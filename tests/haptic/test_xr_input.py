"""A WebXR controller as the haptic handle: frames, the tracker's one-device rule, the gate."""

import pytest

from grasplook.haptic.force_reply import FLAG_CLAMPED, FLAG_ENGAGED, ForceReply
from grasplook.haptic.packet import BUTTON_ENGAGE
from grasplook.haptic.tracker import HapticTracker, input_device_of
from grasplook.haptic.xr_input import XrInputGate, base_to_haptic, haptic_to_base, to_packet, xr_source
from grasplook.twin.messages import parse_client_message

HAPTIC2BASE = ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))  # the default [mapping] rotation


def xr(seq=1, t=1.0, position=(0.1, 0.2, 0.3), gripper=0.0, engage=True):
    return parse_client_message(f'{{"type": "xr_input", "seq": {seq}, "t": {t}, "position_m": {list(position)}, '
                                f'"gripper": {gripper}, "engage": {str(engage).lower()}}}')


def test_base_position_goes_back_through_the_mapping_rotation():
    p_haptic = base_to_haptic((0.1, 0.2, 0.3), HAPTIC2BASE)
    assert p_haptic == pytest.approx((0.2, -0.1, 0.3))
    assert haptic_to_base(p_haptic, HAPTIC2BASE) == pytest.approx((0.1, 0.2, 0.3))


def test_message_becomes_the_packet_it_stands_for():
    packet = to_packet(xr(seq=7, t=2.5, gripper=0.75, engage=True), HAPTIC2BASE)
    assert (packet.seq, packet.t_s, packet.gripper, packet.buttons) == (7, 2.5, 0.75, BUTTON_ENGAGE)
    assert to_packet(xr(engage=False), HAPTIC2BASE).buttons == 0


def test_only_the_selected_device_drives_and_only_select_switches():
    tracker = HapticTracker(0.1)
    packet = to_packet(xr(), HAPTIC2BASE)
    assert tracker.offer(packet, xr_source(1), 0.0) is None
    assert tracker.last_drop == "not_selected_input" and tracker.dropped["not_selected_input"] == 1
    assert tracker.select("xr") is True and tracker.select("xr") is False
    assert tracker.offer(packet, xr_source(1), 0.0) is not None
    # the haptic endpoints are now the ones dropped, even long after the XR stream went stale
    assert tracker.offer(packet, "udp:127.0.0.1:4000", 5.0) is None
    assert tracker.last_drop == "not_selected_input"
    with pytest.raises(ValueError):
        tracker.select("mouse")
    assert input_device_of(xr_source(3)) == "xr" and input_device_of("tcp:1.2.3.4:5") == "haptic"


def test_select_forgets_the_current_sample():
    tracker = HapticTracker(0.1)
    sample = tracker.offer(to_packet(xr(), HAPTIC2BASE), "udp:127.0.0.1:4000", 0.0)
    assert sample is not None and tracker.fresh(0.01) is sample
    tracker.select("xr")
    assert tracker.fresh(0.01) is None


def test_gate_answers_with_feedback_in_the_base_frame_or_the_drop_reason():
    tracker = HapticTracker(0.1, "xr")
    seen = []

    def on_sample(sample):
        seen.append(sample)
        return ForceReply(sample.packet.seq, (1.0, 0.0, 0.0), 0.5, FLAG_ENGAGED | FLAG_CLAMPED)

    gate = XrInputGate(tracker, HAPTIC2BASE, on_sample)
    reply = gate.handle(4, xr(seq=1), 0.0)
    assert reply == {"type": "xr_feedback", "seq": 1, "force_n": [0.0, 1.0, 0.0], "gripper_n": 0.5,
                     "engaged": True, "following": False, "clamped": True}
    assert seen[0].source == "xr:twin:4"
    again = gate.handle(4, xr(seq=1), 0.01)
    assert again["type"] == "error" and again["message"] == "xr_input dropped: duplicate"
    other = gate.handle(5, xr(seq=9), 0.02)  # a second headset while the first is fresh
    assert other["message"] == "xr_input dropped: source_change"
    gate.forget(4)
    assert gate.handle(4, xr(seq=1, t=1.05), 0.03)["type"] == "xr_feedback"  # a reconnect starts a new sequence


def test_gate_says_how_to_select_the_device():
    gate = XrInputGate(HapticTracker(0.1), HAPTIC2BASE, lambda sample: None)
    reply = gate.handle(1, xr(), 0.0)
    assert "not_selected_input" in reply["message"] and "select_input xr" in reply["message"]
