import itertools
import math

import pytest

from grasplook.teleop.mapping import WorkspaceMapper
from grasplook.teleop.workspace import Workspace

BIG = Workspace(center_m=(0.0, 0.0, 0.0), radius_m=2.0, floor_z_m=-2.0, keepout_radius_m=0.0)
IDENTITY = ((1, 0, 0), (0, 1, 0), (0, 0, 1))
TOOL = (-0.3, -0.1, 0.25)


def mapper(scale=1, locks=(), mode="clutch", rotation=IDENTITY, workspace=BIG, **kw):
    return WorkspaceMapper(haptic2base_rotation=rotation, scale=scale, locks=locks, mode=mode, workspace=workspace,
                           **kw)


@pytest.mark.parametrize("scale", [1, 2, 3, 4, 5])
def test_each_scale_multiplies_the_motion(scale):
    m = mapper(scale=scale)
    m.engage((0.01, 0.02, 0.03), TOOL, 0.0)
    out = m.map((0.02, 0.0, 0.03), 1.0).position_m
    assert out == pytest.approx((TOOL[0] + 0.01 * scale, TOOL[1] - 0.02 * scale, TOOL[2]))


@pytest.mark.parametrize("locks", [()] + [c for n in (1, 2) for c in itertools.combinations("xyz", n)])
def test_each_lock_combination_holds_its_axes(locks):
    m = mapper(scale=2, locks=locks)
    m.engage((0.0, 0.0, 0.0), TOOL, 0.0)
    out = m.map((0.01, 0.02, 0.03), 1.0).position_m
    for i, axis in enumerate("xyz"):
        expected = TOOL[i] if axis in locks else TOOL[i] + 2 * (0.01, 0.02, 0.03)[i]
        assert out[i] == pytest.approx(expected), axis


def test_three_locks_rejected():
    with pytest.raises(ValueError, match="at most two"):
        mapper(locks=("x", "y", "z"))


@pytest.mark.parametrize("bad", [0, 6, 2.5, True, "3"])
def test_bad_scale_rejected(bad):
    with pytest.raises(ValueError):
        mapper().set_scale(bad)


def test_rotation_applied():
    # haptic x → base -y, haptic y → base x, z → z
    m = mapper(rotation=((0, 1, 0), (-1, 0, 0), (0, 0, 1)))
    m.engage((0.0, 0.0, 0.0), TOOL, 0.0)
    out = m.map((0.01, 0.0, 0.0), 1.0).position_m
    assert out == pytest.approx((TOOL[0], TOOL[1] - 0.01, TOOL[2]))


def test_engage_does_not_jump_and_reengage_reindexes():
    m = mapper(scale=3)
    m.engage((0.05, 0.05, 0.05), TOOL, 0.0)
    assert m.map((0.05, 0.05, 0.05), 0.01).position_m == pytest.approx(TOOL)
    moved = m.map((0.06, 0.05, 0.05), 0.02).position_m
    assert moved == pytest.approx((TOOL[0] + 0.03, TOOL[1], TOOL[2]))
    m.disengage()
    # the handle returns to centre while released; engaging again starts from the tool's current spot
    m.engage((0.0, 0.0, 0.0), moved, 0.03)
    assert m.map((0.0, 0.0, 0.0), 0.04).position_m == pytest.approx(moved)


def test_scale_change_while_engaged_does_not_jump():
    m = mapper(scale=1)
    m.engage((0.0, 0.0, 0.0), TOOL, 0.0)
    before = m.map((0.02, 0.0, 0.0), 0.1).position_m
    m.set_scale(5)
    assert m.map((0.02, 0.0, 0.0), 0.2).position_m == pytest.approx(before)
    assert m.map((0.03, 0.0, 0.0), 0.3).position_m == pytest.approx((before[0] + 0.05, before[1], before[2]))


def test_lock_change_while_engaged_does_not_jump():
    m = mapper(scale=2)
    m.engage((0.0, 0.0, 0.0), TOOL, 0.0)
    before = m.map((0.01, 0.01, 0.01), 0.1).position_m
    m.set_locks(("z",))
    assert m.map((0.01, 0.01, 0.01), 0.2).position_m == pytest.approx(before)
    assert m.map((0.01, 0.01, 0.05), 0.3).position_m[2] == pytest.approx(before[2])


def test_absolute_mode_uses_fixed_origins_once_the_offset_has_ramped_out():
    m = mapper(scale=2, mode="absolute", absolute_haptic_origin_m=(0.0, 0.0, 0.0),
               absolute_base_origin_m=(-0.3, 0.0, 0.3), ramp_speed_m_s=0.05)
    m.engage((0.01, 0.0, 0.0), TOOL, 0.0)
    assert m.map((0.01, 0.0, 0.0), 0.0).position_m == pytest.approx(TOOL)  # engaging does not jump
    assert m.map((0.01, 0.0, 0.0), 10.0).position_m == pytest.approx((-0.28, 0.0, 0.3))


def _ramp(m, handle, t0, seconds, dt=0.002):
    """Map a still handle for `seconds`; the largest target step per second."""
    last, worst, t = m.map(handle, t0).target_m, 0.0, t0
    for _ in range(int(seconds / dt)):
        t += dt
        nxt = m.map(handle, t).target_m
        worst = max(worst, math.dist(nxt, last) / dt)
        last = nxt
    return last, worst


def test_absolute_engage_ramps_at_the_ramp_speed():
    m = mapper(mode="absolute", absolute_base_origin_m=(-0.3, 0.0, 0.3), ramp_speed_m_s=0.05)
    m.engage((0.0, 0.0, 0.0), TOOL, 0.0)
    distance = math.dist(TOOL, (-0.3, 0.0, 0.3))
    last, worst = _ramp(m, (0.0, 0.0, 0.0), 0.0, distance / 0.05 + 0.1)
    assert worst <= 0.05 + 1e-9
    assert last == pytest.approx((-0.3, 0.0, 0.3)) and m.offset_m == (0.0, 0.0, 0.0)


def test_a_pause_does_not_buy_a_long_ramp_step():
    """After a host stall the ramp goes on from where it was: one step counts at most max_dt_s."""
    m = mapper(mode="absolute", absolute_base_origin_m=(-0.3, 0.0, 0.3), ramp_speed_m_s=0.05, max_dt_s=0.016)
    m.engage((0.0, 0.0, 0.0), TOOL, 0.0)
    first = m.map((0.0, 0.0, 0.0), 0.008).target_m
    after_pause = m.map((0.0, 0.0, 0.0), 0.308).target_m  # 300 ms later
    assert math.dist(first, after_pause) == pytest.approx(0.05 * 0.016)
    unbounded = mapper(mode="absolute", absolute_base_origin_m=(-0.3, 0.0, 0.3), ramp_speed_m_s=0.05)
    unbounded.engage((0.0, 0.0, 0.0), TOOL, 0.0)
    jump = math.dist(unbounded.map((0.0, 0.0, 0.0), 0.008).target_m, unbounded.map((0.0, 0.0, 0.0), 0.308).target_m)
    assert jump == pytest.approx(0.05 * 0.3)
    with pytest.raises(ValueError, match="max_dt_s"):
        mapper(max_dt_s=0.0)


@pytest.mark.parametrize("change", ["scale", "locks", "mode"])
def test_changes_while_engaged_in_absolute_mode_ramp(change):
    m = mapper(scale=1, mode="absolute", absolute_base_origin_m=TOOL, ramp_speed_m_s=0.05)
    handle = (0.02, 0.01, 0.02)
    m.engage(handle, TOOL, 0.0)
    _ramp(m, handle, 0.0, 1.0)  # settled on the absolute target
    before = m.map(handle, 1.0).target_m
    {"scale": lambda: m.set_scale(5), "locks": lambda: m.set_locks(("x", "z")),
     "mode": lambda: m.set_mode("clutch")}[change]()
    assert m.map(handle, 1.0).target_m == pytest.approx(before)  # no jump
    _, worst = _ramp(m, handle, 1.0, 3.0)
    assert worst <= 0.05 + 1e-9


def test_clamping_reported_and_applied():
    ws = Workspace(center_m=(0.0, 0.0, 0.15), radius_m=0.45, floor_z_m=0.02, keepout_radius_m=0.12)
    m = mapper(scale=5, workspace=ws)
    m.engage((0.0, 0.0, 0.0), (-0.3, 0.0, 0.2), 0.0)
    result = m.map((0.0, 0.0, -0.1), 10.0)
    assert result.clamped and result.position_m[2] == pytest.approx(0.02)
    assert ws.contains(result.position_m)
