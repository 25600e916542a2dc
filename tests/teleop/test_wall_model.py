"""GLW1, the wall model (teleop/wall_model.py), and the cell's side of it (ForceLink)."""

from __future__ import annotations

import dataclasses
import struct

import pytest

from grasplook.haptic.packet import BUTTON_ENGAGE, BUTTON_LOCAL_WALLS, HapticPacket
from grasplook.haptic.tracker import HapticSample
from grasplook.teleop import wall_model
from grasplook.teleop.force_feedback import ForceRenderer
from grasplook.teleop.force_link import ForceLink
from grasplook.teleop.force_settings import FollowingSettings, ForceFeedbackSettings
from grasplook.teleop.mapping import WorkspaceMapper
from grasplook.teleop.wall_model import WallModel, WallModelError
from grasplook.teleop.workspace import Workspace
from tests.teleop.test_force_link import R_DEFAULT, TOOL, UR3, Control, Robot

FLOOR_HANDLE_Z = -(TOOL[2] - UR3.floor_z_m) / 3   # the floor in handle terms at scale 3


DEFAULTS = ForceFeedbackSettings()


def make_link(mode="clutch", locks=(), settings=DEFAULTS):
    mapper = WorkspaceMapper(haptic2base_rotation=R_DEFAULT, scale=3, locks=locks, mode=mode, workspace=UR3,
                             absolute_base_origin_m=(0.0, -0.25, 0.15))
    mapper.engage((0.0, 0.0, 0.0), TOOL, 0.0)
    return ForceLink(ForceRenderer(settings, UR3), control=Control(), mapper=mapper,
                     haptic2base_rotation=R_DEFAULT, tool_position_at=lambda q: TOOL, robot=Robot())


def sample(seq, position, t_s=None, local=True, source="udp:127.0.0.1:40000"):
    buttons = BUTTON_ENGAGE | (BUTTON_LOCAL_WALLS if local else 0)
    return HapticSample(HapticPacket(seq, seq * 0.002 if t_s is None else t_s, position, 0.0, buttons), source, 0.0)


def test_round_trip_and_the_cells_wall_reproduced_exactly():
    link = make_link()
    below = (0.003, -0.002, FLOOR_HANDLE_Z - 0.01)
    model = wall_model.decode(wall_model.encode(link.wall_model(sample(5, below))))
    assert model.seq == 5 and model.scale == 3.0 and model.workspace == UR3
    # the cell's own wall for the same packet without the flag (before its engage ramp)
    cell_wall = link.renderer.render(link.inputs(sample(6, below, local=False))).wall_n
    assert cell_wall[2] > 2.9
    assert model.wall_n(below, (0.0, 0.0, 0.0)) == pytest.approx(cell_wall, abs=1e-9)
    assert model.wall_n((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)


def test_locks_and_the_absolute_mapping_offset_are_carried():
    link = make_link(mode="absolute", locks=("z",))
    h = (0.01, 0.02, -0.05)
    model = wall_model.decode(wall_model.encode(link.wall_model(sample(1, h))))
    assert model.locks == ("z",)
    assert model.target_base(h) == pytest.approx(link._target(h), abs=1e-12)


def test_a_flagged_udp_sender_gets_replies_without_the_wall_and_tcp_gets_the_wall():
    link = make_link(settings=ForceFeedbackSettings(following=FollowingSettings(enabled=False)))
    below = (0.0, 0.0, FLOOR_HANDLE_Z - 0.01)
    for seq in range(150):  # past the engage ramp (0.2 s)
        link.reply(sample(seq, below, local=False))
    assert link.reply(sample(150, below, local=False)).force_n[2] == pytest.approx(3.0, rel=0.02)
    assert link.reply(sample(151, below)).force_n == (0.0, 0.0, 0.0)
    assert link.reply(sample(152, below, source="tcp:127.0.0.1:40002")).force_n[2] > 2.9  # no GLW1 on TCP


def test_the_model_goes_on_engage_on_change_and_every_period_only():
    link = make_link()
    h = (0.0, 0.0, 0.0)
    sent = [seq for seq in range(200) if link.wall_model_datagram(sample(seq, h)) is not None]
    # 200 packets at 2 ms = 0.4 s: the first, then one each PERIOD_S (0.1 s = 50 packets)
    assert sent[0] == 0 and len(sent) == 4 and all(50 <= b - a <= 51 for a, b in zip(sent, sent[1:]))
    link.mapper.set_scale(4)    # a change goes at once
    assert link.wall_model_datagram(sample(200, h)) is not None
    assert link.wall_model_datagram(sample(201, h)) is None
    assert link.wall_model_datagram(sample(202, h, local=False)) is None
    assert link.wall_model_datagram(sample(203, h, source="tcp:127.0.0.1:1")) is None
    link.control.engaged = False
    assert link.wall_model_datagram(sample(204, h)) is None
    link.control.engaged = True  # re-engaged: sent again at once
    assert link.wall_model_datagram(sample(205, h)) is not None


@pytest.mark.parametrize("mutate, reason", [
    (lambda b: b[:-1], "bad_length"),
    (lambda b: b"GLX1" + b[4:], "bad_magic"),
    (lambda b: b[:8] + struct.pack("<I", 1 << 7) + b[12:], "bad_flags"),
    (lambda b: b[:12] + struct.pack("<d", float("nan")) + b[20:], "non_finite"),
    (lambda b: b[:12] + struct.pack("<d", 9.0) + b[20:], "bad_scale"),
    (lambda b: b[:20] + struct.pack("<d", 2.0) + b[28:], "bad_rotation"),
])
def test_a_model_that_cannot_be_trusted_is_rejected_with_its_reason(mutate, reason):
    good = wall_model.encode(make_link().wall_model(sample(1, (0.0, 0.0, 0.0))))
    with pytest.raises(WallModelError) as err:
        wall_model.decode(mutate(good))
    assert err.value.reason == reason


def test_caps_at_or_over_the_device_limit_are_rejected():
    model = make_link().wall_model(sample(1, (0.0, 0.0, 0.0)))
    with pytest.raises(WallModelError, match="bad_limits"):
        wall_model.decode(wall_model.encode(dataclasses.replace(model, max_force_n=12.0)))
    with pytest.raises(WallModelError, match="bad_limits"):
        wall_model.decode(wall_model.encode(dataclasses.replace(
            model, workspace=Workspace((0.0, 0.0, 0.15), 0.0, 0.02, 0.12))))


def test_encode_refuses_our_own_non_finite_numbers():
    model = make_link().wall_model(sample(1, (0.0, 0.0, 0.0)))
    with pytest.raises(ValueError, match="finite"):
        wall_model.encode(dataclasses.replace(model, scale=float("inf")))
    assert isinstance(model, WallModel) and wall_model.MODEL_SIZE == 204
