import numpy as np
import pytest

from grasplook.calibration.deadman import ButtonLatch
from grasplook.calibration.motion import JointMove, Mover


@pytest.mark.parametrize("delta", [0.02, 0.3, 1.5])
def test_move_respects_speed_and_accel_and_arrives(delta):
    q0 = (0.1, -1.0, 1.2, -0.5, 0.3, 0.0)
    q1 = tuple(a + delta * f for a, f in zip(q0, (1.0, -0.5, 0.2, 0.0, 0.7, -1.0)))
    move = JointMove(q0, q1, 0.25, 0.5)
    dt = 0.008
    ts = np.arange(0.0, move.duration_s + 0.1, dt)
    qs = np.array([move.at(t) for t in ts])
    assert np.allclose(qs[0], q0) and np.allclose(qs[-1], q1)
    v = np.diff(qs, axis=0) / dt
    assert np.max(np.abs(v)) <= 0.25 + 1e-6
    assert np.max(np.abs(np.diff(v, axis=0)) / dt) <= 0.5 + 1e-3
    assert np.all(np.diff([move.progress(t) for t in ts]) >= 0)


def test_zero_move_is_done_at_once():
    q = (0.0,) * 6
    assert JointMove(q, q, 0.25, 0.5).duration_s == 0.0


def test_latch_needs_a_press_after_start_release_stale_and_source_change():
    latch = ButtonLatch(0.15)
    latch.sample(0.0, True, "udp:a")
    assert not latch.held(0.0)                 # already down at start: no press seen
    latch.sample(0.01, False, "udp:a")
    latch.sample(0.02, True, "udp:a")
    assert latch.held(0.03)
    assert not latch.held(0.2)                 # stale
    latch.sample(0.21, True, "udp:a")
    assert not latch.held(0.21)                # still down after stale: not enough
    latch.sample(0.22, False, "udp:a")
    latch.sample(0.23, True, "udp:a")
    assert latch.held(0.24)
    latch.sample(0.25, True, "udp:b")          # another sender takes over
    assert not latch.held(0.25)
    latch.sample(0.26, False, "udp:b")
    assert not latch.held(0.26)
    assert latch.presses == 2


class _Arm:
    """A driver whose arm is wherever it was last sent, at rest; a state package per tick."""

    connected = ready = True

    def __init__(self, q_rad):
        self.state = _State(tuple(q_rad))
        self.sent = []

    def servo_to(self, q_rad):
        self.sent.append(tuple(q_rad))
        self.state = _State(tuple(q_rad))

    def hold(self):
        pass


class _State:
    safety_mode, robot_mode = 1, 7
    qd_rad_s = (0.0,) * 6

    def __init__(self, q_rad):
        self.q_rad = q_rad


class _Held:
    def held(self, now_s):
        return True

    def release(self):
        raise AssertionError("nothing here should release the dead-man")


async def test_a_pause_between_packages_does_not_jump_the_commanded_joints():
    import asyncio

    clock = [0.0]
    arm = _Arm((0.0,) * 6)
    mover = Mover(arm, _Held(), speed_rad_s=0.5, accel_rad_s2=2.0, max_step_s=0.02, clock=lambda: clock[0])
    task = asyncio.create_task(mover.move_to((1.0, 0.0, 0.0, 0.0, 0.0, 0.0)))
    for i in range(600):
        await asyncio.sleep(0)
        clock[0] += 0.25 if i == 200 else 0.008      # one package arrives 250 ms late
        mover.on_state(arm.state)
        if task.done():
            break
    await asyncio.wait_for(task, 1.0)
    steps = np.abs(np.diff([q[0] for q in arm.sent]))
    assert steps.max() <= 0.5 * 0.02 + 1e-9          # never more than the top speed times max_step_s
    assert np.isclose(arm.sent[-1][0], 1.0)
