"""The bridge's own walls (integrations/local_walls.py): when a model may be used, and the ramp."""

from __future__ import annotations

import pytest

from grasplook.integrations.local_walls import LocalWalls
from grasplook.teleop.wall_model import WallModel
from grasplook.teleop.workspace import Workspace

R = ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
WS = Workspace((0.0, 0.0, 0.1519), 0.5, 0.02, 0.12)
# tool at (0.3, 0, 0.07) for the handle at the origin, scale 3: the floor is 1/60 m below the handle
MODEL = WallModel(10, 3.0, R, (0.3, 0.0, 0.07), (), WS, 300.0, 0.0, 8.0, 8.0, 0.2)
BELOW = (0.0, 0.0, -0.05 / 3 - 0.01)   # 1 cm of handle under the floor
STILL = (0.0, 0.0, 0.0)


def test_no_wall_before_a_press_or_from_a_model_older_than_it():
    walls = LocalWalls()
    assert not walls.offer(MODEL, sent_seq=20)           # never pressed
    walls.pressed(11)
    assert not walls.offer(MODEL, sent_seq=20)           # computed from packet 10, before the press at 11
    assert walls.force(BELOW, STILL, 0.001, cell_engaged=True) == (0.0, 0.0, 0.0)
    assert walls.models_ignored == 2


def test_the_wall_fades_in_then_holds_and_stops_at_once():
    walls = LocalWalls()
    walls.pressed(10)
    assert walls.offer(MODEL, sent_seq=12)
    first = walls.force(BELOW, STILL, 0.001, cell_engaged=True)
    assert first[2] == pytest.approx(3.0 * 0.001 / 0.2)  # 300 N/m × 1 cm, ramped over 0.2 s
    for _ in range(300):
        held = walls.force(BELOW, STILL, 0.001, cell_engaged=True)
    assert held[2] == pytest.approx(3.0)
    assert walls.force(BELOW, STILL, 0.001, cell_engaged=False) == (0.0, 0.0, 0.0)  # the cell let go
    assert walls.gain == 0.0
    walls.released()
    assert walls.force(BELOW, STILL, 0.001, cell_engaged=True) == (0.0, 0.0, 0.0)
    assert walls.status()["active"] is False


def test_a_model_for_a_packet_not_sent_yet_or_older_than_the_one_in_use_is_ignored():
    walls = LocalWalls()
    walls.pressed(5)
    assert not walls.offer(MODEL, sent_seq=9)            # seq 10 was never sent
    newer = WallModel(12, *[getattr(MODEL, f) for f in MODEL.__slots__][1:])
    assert walls.offer(newer, sent_seq=12)
    assert not walls.offer(MODEL, sent_seq=12)           # 10 after 12: stale
    assert walls.model is newer
