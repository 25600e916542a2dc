"""A simulated Omega.7 handle against the rendered workspace wall, defaults only.

The handle is a point mass (the Omega.7's moving mass is a few hundred grams; 0.2 kg is
the harder, lighter case) integrated at 10 kHz. Its device loop runs at 1 kHz like the
bridge: it reads the position, sends a packet every `1000 / rate` cycles, and applies
the newest reply, which arrives one packet period after the packet it answers (the
network round trip of a real link). Between replies the force is held (zero-order hold)
— the sampled, delayed wall that makes haptic rendering go unstable when its damping is
too low for its stiffness.
"""

from __future__ import annotations

import pytest

from grasplook.teleop.force_feedback import ForceInputs, ForceRenderer
from grasplook.teleop.force_settings import ForceFeedbackSettings
from grasplook.teleop.mapping import WorkspaceMapper
from grasplook.teleop.workspace import Workspace

R_DEFAULT = ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
UR3 = Workspace(center_m=(0.0, 0.0, 0.1519), radius_m=0.5, floor_z_m=0.02, keepout_radius_m=0.12)
SCALE = 3
MASS_KG = 0.2
PHYSICS_HZ = 10_000
DEVICE_HZ = 1_000
WALL_X = -(0.5 - 0.40) / SCALE   # handle x of the sphere boundary (engaged at base y = −0.40)


def simulate(rate_hz: int, seconds: float, x0: float, v0: float, push_n: float):
    """Handle along haptic x (pushing toward −x is into the wall); return [(t, x, v, fx)] per device cycle."""
    settings = ForceFeedbackSettings()
    renderer = ForceRenderer(settings, UR3)
    mapper = WorkspaceMapper(haptic2base_rotation=R_DEFAULT, scale=SCALE, locks=(), mode="clutch", workspace=UR3)
    mapper.engage((0.0, 0.0, 0.0), (0.0, -0.40, 0.1519), 0.0)
    # engaged long enough before the run that the engage ramp is done
    for k in range(int(0.3 * rate_hz)):
        renderer.render(ForceInputs(seq=k, t_s=-0.3 + k / rate_hz, handle_m=(x0, 0.0, 0.0), engaged=True))
    x, v = x0, v0
    applied = 0.0
    pending: list[tuple[float, float]] = []   # (arrival time, fx)
    every = DEVICE_HZ // rate_hz
    substeps = PHYSICS_HZ // DEVICE_HZ
    h = 1.0 / PHYSICS_HZ
    seq = 1000
    trace = []
    for cycle in range(int(seconds * DEVICE_HZ)):
        t = cycle / DEVICE_HZ
        while pending and pending[0][0] <= t + 1e-12:
            applied = pending.pop(0)[1]
        if cycle % every == 0:
            handle = (x, 0.0, 0.0)
            raw = mapper.raw_target(handle)
            inside = UR3.clamp(raw)
            out = renderer.render(ForceInputs(seq=seq, t_s=t, handle_m=handle, engaged=True, following=True,
                                              clamped=inside != raw, raw_target_base_m=raw, commanded_base_m=inside,
                                              actual_base_m=inside, haptic2base_rotation=R_DEFAULT, scale=SCALE))
            seq += 1
            pending.append((t + every / DEVICE_HZ, out.reply.force_n[0]))
        for _ in range(substeps):
            v += (applied - push_n) / MASS_KG * h
            x += v * h
        trace.append((t, x, v, applied))
    return trace


@pytest.mark.parametrize("rate_hz", [500, 1000])
def test_pushing_into_the_wall_settles_at_force_over_stiffness(rate_hz):
    push_n = 3.0
    trace = simulate(rate_hz, 3.0, x0=WALL_X + 0.005, v0=0.0, push_n=push_n)
    depth = [WALL_X - x for _, x, _, _ in trace]
    stiffness = ForceFeedbackSettings().workspace.stiffness_n_m
    expected = push_n / stiffness                     # 1 cm
    assert depth[-1] == pytest.approx(expected, rel=0.05)
    # oscillation about the rest depth dies out: each 0.5 s window swings less than the one before
    windows = [depth[i:i + 500] for i in range(500, 3000, 500)]
    swings = [max(w) - min(w) for w in windows]
    assert all(b <= a * 1.01 + 1e-7 for a, b in zip(swings, swings[1:])), swings
    assert swings[-1] < 0.05 * expected, swings
    assert max(f for *_, f in trace) < ForceFeedbackSettings().max_force_n + 1e-9


@pytest.mark.parametrize("rate_hz", [500, 1000])
def test_a_free_handle_bouncing_off_the_wall_gains_no_energy(rate_hz):
    v_in = -0.15                                       # m/s into the wall, nobody holding the handle
    trace = simulate(rate_hz, 1.0, x0=WALL_X + 0.002, v0=v_in, push_n=0.0)
    leaving = [v for _, x, v, _ in trace if x > WALL_X + 0.001 and v > 0]
    assert leaving, "the wall did not push the handle back out"
    assert max(leaving) < abs(v_in)                    # passive: it leaves slower than it came
    assert max(WALL_X - x for _, x, _, _ in trace) < 0.05


def test_a_pause_between_packets_does_not_step_the_grasp_force():
    """After a host stall the grasp force goes on fading in: one packet advances a ramp by at
    most MAX_RAMP_DT_S, however long the pause before it."""
    from grasplook.teleop.force_feedback import MAX_RAMP_DT_S

    settings = ForceFeedbackSettings()
    renderer = ForceRenderer(settings, UR3)

    def squeeze(seq, t_s):
        return renderer.render(ForceInputs(seq, t_s, (0.0, 0.0, 0.0), True, following=True,
                                           commanded_base_m=(0.1, -0.3, 0.2), actual_base_m=(0.1, -0.3, 0.2),
                                           gripper_command=1.0, gripper_position=0.6, gripper_object=True))

    forces = [squeeze(k, 0.002 * k).reply.gripper_force_n for k in range(1, 11)]  # 18 ms of fade-in
    after_pause = squeeze(11, 0.002 * 10 + 0.3).reply.gripper_force_n          # then 300 ms without packets
    full = max(squeeze(12 + k, 0.5 + 0.002 * k).reply.gripper_force_n for k in range(400))
    assert 0.0 < forces[-1] < after_pause < full
    assert after_pause - forces[-1] <= full * MAX_RAMP_DT_S / settings.ramp_s * 1.01
