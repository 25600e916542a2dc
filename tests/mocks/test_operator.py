"""The one operator model (grasplook/mocks/haptic/operator.py): each of its rules, in plain time."""

from __future__ import annotations

import pytest

from grasplook.haptic.packet import BUTTON_ENGAGE, BUTTON_TRIAL
from grasplook.mocks.haptic.operator import OperatorHand

PRESS = BUTTON_ENGAGE
DT = 0.002


class Link:
    """Packets every 2 ms answered at once; the server engaged while `engaged`."""

    def __init__(self, hand: OperatorHand) -> None:
        self.hand, self.t, self.seq, self.engaged, self.sent = hand, 0.0, 0, True, []

    def step(self, wanted: int = PRESS, position=(0.0, 0.0, 0.0)) -> int:
        buttons = self.hand.buttons(wanted, self.t)
        self.seq += 1
        self.hand.remember(self.seq, self.t, position)
        self.sent.append((self.t, buttons, self.hand.position(position, self.t)))
        self.hand.reply(self.seq, self.engaged and bool(buttons & BUTTON_ENGAGE))
        self.t += DT
        return buttons

    def run(self, seconds: float, **kw) -> list[int]:
        return [self.step(**kw) for _ in range(round(seconds / DT))]


def test_the_hand_never_presses_what_the_script_released():
    link = Link(OperatorHand())
    assert set(link.run(0.5, wanted=BUTTON_TRIAL)) == {BUTTON_TRIAL}
    link.engaged = False
    assert set(link.run(0.5, wanted=0)) == {0}


def test_after_a_disengage_it_lets_go_for_release_s_and_presses_again():
    link = Link(OperatorHand(release_s=0.05))
    link.run(0.1)                      # followed
    link.engaged = False               # the server stops honouring the press
    buttons = link.run(0.2)
    released = [b for b in buttons if not b & PRESS]
    assert 24 <= len(released) <= 26   # 50 ms at 2 ms a packet
    assert buttons[-1] & PRESS and link.hand.re_engages == 1


def test_a_press_that_does_not_take_is_tried_again_after_retry_s():
    link = Link(OperatorHand(release_s=0.05, retry_s=0.25))
    link.run(0.1)
    link.engaged = False
    link.run(1.0)                      # re-presses at 0, 0.30, 0.60, 0.90 s
    assert link.hand.re_engages == 4


def test_no_carrying_on_unless_carry_on_says_so_or_while_the_test_forbids_it():
    verdict = {"ok": False}
    link = Link(OperatorHand(carry_on=lambda: verdict["ok"]))
    link.run(0.1)
    link.engaged = False
    assert set(link.run(0.5)) == {PRESS} and link.hand.re_engages == 0
    link.hand.may_carry_on = False
    verdict["ok"] = True
    assert set(link.run(0.5)) == {PRESS}
    link.hand.may_carry_on = True
    assert 0 in link.run(0.1)


def test_require_followed_ignores_a_press_that_never_took():
    followed_only = Link(OperatorHand())
    followed_only.engaged = False
    assert set(followed_only.run(0.5)) == {PRESS}
    any_press = Link(OperatorHand(require_followed=False, notice_s=0.15, retry_s=0.0))
    any_press.engaged = False
    buttons = any_press.run(0.2)
    first_release = buttons.index(0)
    assert first_release * DT == pytest.approx(0.15, abs=0.01)   # noticed after 0.15 s of "not engaged"


def test_notice_counts_the_packets_send_times_from_the_press():
    hand = OperatorHand(require_followed=False, notice_s=0.15, retry_s=0.0)
    hand.remember(1, 0.0, (0.0, 0.0, 0.0))           # sent before the press, answered late
    hand.buttons(PRESS, 1.0)                         # pressed at 1.0 s
    hand.reply(1, False)
    assert hand.buttons(PRESS, 1.2) == PRESS         # a stale "not engaged" does not count


def test_clutch_makes_up_the_travel_lost_while_disengaged_ramped_in():
    link = Link(OperatorHand(clutch=True, catch_up_s=0.2))
    z = 0.0
    for _ in range(50):                              # engaged, moving up 1 mm per 10 ms
        link.step(position=(0.0, 0.0, z))
        z += 0.0002
    link.engaged = False
    for _ in range(100):                             # 0.2 s disengaged: the script moves 2 cm
        link.step(position=(0.0, 0.0, z))
        z += 0.0002
    link.engaged = True
    for _ in range(150):
        link.step(position=(0.0, 0.0, z))
        z += 0.0002
    offset = link.sent[-1][2][2] - (z - 0.0002)
    # lost: from the last position followed (step 49) to where the script was when followed again
    # (step 150): 101 packets of 0.2 mm
    assert offset == pytest.approx(101 * 0.0002, abs=1e-6)
    # ramped, not stepped: no packet moves the handle more than the ramp's share
    jumps = [b[2][2] - a[2][2] for a, b in zip(link.sent, link.sent[1:])]
    assert max(jumps) < 0.004


def test_without_clutch_nothing_is_made_up():
    link = Link(OperatorHand(clutch=False))
    link.run(0.1, position=(0.0, 0.0, 0.0))
    link.engaged = False
    link.run(0.2, position=(0.0, 0.0, 0.01))
    link.engaged = True
    link.run(0.3, position=(0.0, 0.0, 0.02))
    assert link.sent[-1][2] == (0.0, 0.0, 0.02)
