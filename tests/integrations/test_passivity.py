"""The passivity observer and controller (integrations/passivity.py), one port and a set, sans-I/O."""

from __future__ import annotations

import math

import pytest

from grasplook.integrations.passivity import Port, PortSet

DT = 0.001


def test_observer_sums_the_work_the_channel_does_on_the_hand():
    port = Port()
    # pushing against the motion absorbs energy (E < 0), pushing with it returns it
    for _ in range(100):
        port.step(2.0, -0.01, DT, control=False)
    assert port.energy_j == pytest.approx(-2.0 * 0.01 * 0.1)
    for _ in range(50):
        port.step(2.0, 0.01, DT, control=False)
    assert port.energy_j == pytest.approx(-2.0 * 0.01 * 0.05)
    assert port.dissipated_j == 0.0 and port.damping_n_s_m == 0.0


def test_the_observer_alone_never_changes_the_force():
    port = Port()
    assert [port.step(3.0, 0.05, DT, control=False) for _ in range(20)] == [3.0] * 20
    assert port.energy_j > 0.0  # active, seen and reported, but not acted on


def test_the_controller_dissipates_exactly_the_energy_the_channel_made_up():
    port = Port(max_damping_n_s_m=1e9)
    out = port.step(3.0, 0.05, DT, control=True)
    # E would be +0.15 mJ; the damper takes it back in the same cycle: the force opposes v
    assert out == pytest.approx(3.0 - (3.0 * 0.05 * DT) / (0.05 ** 2 * DT) * 0.05)
    assert port.energy_j == pytest.approx(0.0, abs=1e-15)
    assert port.dissipated_j == pytest.approx(3.0 * 0.05 * DT)


def test_a_passive_port_gets_no_damper():
    port = Port()
    for _ in range(100):
        assert port.step(2.0, -0.02, DT, control=True) == 2.0
    assert port.dissipated_j == 0.0


def test_the_damper_respects_its_limit_and_the_force_cap():
    port = Port(max_damping_n_s_m=50.0)
    port.energy_j = port.control_energy_j = 1.0   # far more than one cycle's damper can take
    out = port.step(8.0, 0.5, DT, control=True)
    assert port.damping_n_s_m == 50.0 and out == pytest.approx(8.0 - 25.0)
    capped = Port(max_damping_n_s_m=1e6)
    capped.energy_j = capped.control_energy_j = 1.0
    out = capped.step(8.0, 0.5, DT, control=True, max_force_n=10.0)
    assert out == pytest.approx(-10.0)  # reducing the force is allowed down to −cap, not past it
    assert capped.energy_j > 0.0        # what the cap left undissipated stays to be taken later


def test_below_the_velocity_floor_no_damper_is_added():
    port = Port()
    port.energy_j = port.control_energy_j = 1e-3
    assert port.step(1.0, 5e-5, DT, control=True) == 1.0


def test_absorbed_energy_is_forgotten_by_the_controller_but_not_by_the_observer():
    port = Port(forget_s=0.1)
    for _ in range(100):                # 2 mJ absorbed
        port.step(2.0, -0.01, DT, control=True)
    for _ in range(1000):               # a second later, the same energy returned
        port.step(0.0, 0.0, DT, control=True)
    out = [port.step(2.0, 0.01, DT, control=True) for _ in range(100)]
    assert port.energy_j <= 1e-12       # the observer: still passive overall
    assert min(out) < 2.0               # the controller no longer lets the old budget pay for it


def test_nan_input_passes_nothing_through_the_observer():
    port = Port()
    assert math.isnan(port.step(float("nan"), 0.1, DT, control=True))
    assert port.energy_j == 0.0


def test_port_set_modes_and_the_gripper():
    off = PortSet("off")
    assert off.step((1.0, 2.0, 3.0), (0.1, 0.1, 0.1), 1.0, 0.1, DT) == ((1.0, 2.0, 3.0), 1.0)
    assert off.energy_j == (0.0, 0.0, 0.0, 0.0)
    ctrl = PortSet("controller")
    force, grip = ctrl.step((0.0, 0.0, 4.0), (0.0, 0.0, 0.02), 2.0, 0.01, DT)
    assert force[2] < 4.0 and grip < 2.0 and force[:2] == (0.0, 0.0)
    status = ctrl.status()
    assert status["mode"] == "controller" and status["ports"] == ["x", "y", "z", "gripper"]
    assert status["dissipated_j"][2] > 0.0 and status["dissipated_j"][3] > 0.0
    with pytest.raises(ValueError, match="passivity mode"):
        PortSet("wave")
