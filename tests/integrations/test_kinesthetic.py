"""The force loop across a delayed link, in simulated time (integrations/delay_loop.py).

The simulated Omega.7 and a relaxed hand (300 N/m, 5 N·s/m) push into the cell's floor wall
(300 N/m, 2 N·s/m, 8 N cap) at 5 cm/s and hold; the real bridge, passivity controller and
local walls on one side, the real ForceLink/ForceRenderer/WorkspaceMapper on the other, a
link with delay, ±20 % order-preserving jitter and 1 % loss between them. Deterministic: the
same seed gives the same run.
"""

from __future__ import annotations

import pytest

from grasplook.integrations.delay_loop import run_floor
from grasplook.integrations.sim_device import DEVICE_MAX_FORCE_N

RTTS_S = (0.0, 0.010, 0.025, 0.050, 0.100, 0.200)
ENERGY_BOUND_J = 1e-3
STILL_M = 1e-3


def impaired(rtt_s, **kw):
    return run_floor(rtt_s, jitter=0.2, loss=0.01, **kw)


def test_at_100_ms_the_wall_goes_unstable_without_the_controller_and_stays_still_with_it():
    off = impaired(0.100, passivity="observer")  # acts like off, and measures what off would inject
    assert off.contact_at_s is not None
    assert off.peak_to_peak_m(0.5) > 0.02        # a growing oscillation: centimetres
    assert off.peak_energy_j > 0.1               # the channel made up energy, by the observer's count
    on = impaired(0.100, passivity="controller")
    assert on.peak_energy_j <= ENERGY_BOUND_J
    assert on.peak_to_peak_m(0.5) < STILL_M
    assert on.max_force_n <= DEVICE_MAX_FORCE_N
    # and it still feels the floor: the hand is held at the wall, not let through
    assert 250.0 < on.hold_stiffness_n_m() < 350.0


@pytest.mark.parametrize("rtt_s", RTTS_S)
def test_the_controller_keeps_the_port_passive_at_every_round_trip(rtt_s):
    run = impaired(rtt_s, passivity="controller")
    assert run.peak_energy_j <= ENERGY_BOUND_J, run.peak_energy_j
    assert run.peak_to_peak_m(0.5) < STILL_M
    assert run.max_force_n <= DEVICE_MAX_FORCE_N


def test_passivity_off_is_unstable_at_50_ms_and_stable_at_10():
    assert impaired(0.050, passivity="off").peak_to_peak_m(0.5) > 0.02
    assert impaired(0.010, passivity="off").peak_to_peak_m(0.5) < STILL_M


@pytest.mark.parametrize("rtt_s", (0.0, 0.100, 0.200))
def test_walls_rendered_at_the_handle_feel_the_same_at_any_round_trip(rtt_s):
    run = impaired(rtt_s, passivity="controller", local_walls=True)
    assert run.stiffness_n_m() == pytest.approx(300.0, rel=0.05)   # ΔF/Δx pressing in
    assert run.hold_stiffness_n_m() == pytest.approx(300.0, rel=0.02)
    assert run.peak_to_peak_m(0.5) < STILL_M and run.peak_energy_j <= ENERGY_BOUND_J


def test_reply_only_walls_lose_their_stiffness_with_delay():
    near = impaired(0.010, passivity="controller")
    far = impaired(0.100, passivity="controller")
    assert near.stiffness_n_m() > 250.0 and far.stiffness_n_m() < 150.0


def test_the_same_seed_gives_the_same_run():
    a, b = impaired(0.050, passivity="controller"), impaired(0.050, passivity="controller")
    assert a.z_m == b.z_m and a.fz_n == b.fz_n
