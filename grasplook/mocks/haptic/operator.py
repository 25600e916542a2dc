"""The operator's hand on the engage button: one model for every scripted sender, sans-I/O.

The mock player (`grasplook mock haptic --re-engage`, `make demo`), the tests' haptic senders
(tests/e2e/daemon.py, the browser tests' sender) and the safety harness all drive the
dead-man through an `OperatorHand`. The rules, stated once:

1. **The script decides when the button is meant to be held**; the hand only ever *lets go*
   of a held button, never presses one the script released.
2. **Noticing.** The server has stopped honouring the press when its replies to packets sent
   while pressed say "not engaged" for `notice_s` (counted on the packets' send times, so
   replies held up by a pause to packets sent before the press do not count). With
   ``require_followed`` the hand reacts only after the server had followed this press (a
   press that never took is the test's business, not the hand's).
3. **Carrying on** — only when ``carry_on()`` says so (the tests: only after a disengage the
   *machine* caused, a host stall; the demo: after anything) and while ``may_carry_on`` is
   set (a test clears it before a stop of its own: the operator does not fight the test):
   let go for `release_s`, press again. The server engages only on a press after a release
   (docs/safety.md); nothing here makes it resume by itself. A press that does not take is
   tried again after `retry_s`.
4. **Making up lost travel** (``clutch``): in clutch mode the handle's travel while
   disengaged is lost, so once engaged again the hand adds it back, ramped in over
   `catch_up_s` — where the script was when the server stopped following, to where it was when
   the server followed again — as an operator watching the arm would.

`buttons(wanted, now_s)` says what to send; `reply(seq, engaged)` takes each force reply;
`remember(seq, sent_s, position)` each packet sent; `position(script_position, now_s)` the
handle position with the make-up added.
"""

from __future__ import annotations

from typing import Callable

from grasplook.haptic.packet import BUTTON_ENGAGE

Vec3 = tuple[float, float, float]
ZERO: Vec3 = (0.0, 0.0, 0.0)
KEEP_SENT = 4096  # packets whose send time and position are kept for their replies


class OperatorHand:
    def __init__(self, *, carry_on: Callable[[], bool] = lambda: True, notice_s: float = 0.0,
                 require_followed: bool = True, release_s: float = 0.05, retry_s: float = 0.25,
                 clutch: bool | Callable[[], bool] = False, catch_up_s: float = 0.2) -> None:
        self.carry_on = carry_on
        self.notice_s = notice_s
        self.require_followed = require_followed
        self.release_s = release_s
        self.retry_s = retry_s
        self.clutch = clutch
        self.catch_up_s = catch_up_s
        self.may_carry_on = True       # cleared by a test before a stop of its own
        self.engaged = False           # the newest reply's engaged flag
        self.followed = False          # engaged since the script last let go of the button
        self.re_engages = 0
        self._sent: dict[int, tuple[float, Vec3]] = {}   # seq → (send time, script position)
        self._pressed_since_s: float | None = None
        self._not_engaged_sent_s: tuple[float, float] | None = None  # first, last send time answered "not engaged"
        self._releasing_until_s = -1e9
        self._engaged_at: Vec3 | None = None      # the script's position of the newest packet answered engaged
        self._lost_from: Vec3 | None = None       # … where the server stopped following
        self._offset: Vec3 = ZERO
        self._pending: tuple[Vec3, Vec3, float] | None = None  # make-up ramping in: (from, to, t0)

    # --- what the sender tells the hand -------------------------------------------------
    def remember(self, seq: int, sent_s: float, script_position_m: Vec3) -> None:
        self._sent[seq] = (sent_s, script_position_m)
        self._sent.pop(seq - KEEP_SENT, None)

    def reply(self, seq: int, engaged: bool) -> None:
        self.engaged = engaged
        sent = self._sent.get(seq)
        if engaged:
            self._not_engaged_sent_s = None
            if sent is not None:
                self._engaged_at = sent[1]
        elif sent is not None:
            first = sent[0] if self._not_engaged_sent_s is None else self._not_engaged_sent_s[0]
            self._not_engaged_sent_s = (first, sent[0])

    # --- what the hand does -------------------------------------------------------------
    def buttons(self, wanted: int, now_s: float) -> int:
        """The buttons to send now for the script's ``wanted`` ones."""
        if not wanted & BUTTON_ENGAGE:
            self.followed = False
            self._pressed_since_s = None
            return wanted
        if now_s < self._releasing_until_s:
            return wanted & ~BUTTON_ENGAGE
        if self._pressed_since_s is None:
            self._pressed_since_s = now_s
        if self.engaged:
            self._caught(now_s)
            return wanted
        if self._noticed() and now_s >= self._releasing_until_s + self.retry_s \
                and self.may_carry_on and self.carry_on():
            if self._lost_from is None:
                self._lost_from = self._engaged_at
            self._releasing_until_s = now_s + self.release_s
            self._pressed_since_s = None
            self._not_engaged_sent_s = None
            self.re_engages += 1
            return wanted & ~BUTTON_ENGAGE
        return wanted

    def position(self, script_position_m: Vec3, now_s: float) -> Vec3:
        """Where the handle is: the script's position plus the travel being made up."""
        o = self._current_offset(now_s)
        return (script_position_m[0] + o[0], script_position_m[1] + o[1], script_position_m[2] + o[2])

    # --- inside -------------------------------------------------------------------------
    def _noticed(self) -> bool:
        if self.require_followed and not self.followed:
            return False
        run = self._not_engaged_sent_s
        if self.notice_s <= 0.0:
            return run is not None or self.followed
        return (run is not None and self._pressed_since_s is not None
                and run[1] - max(run[0], self._pressed_since_s) >= self.notice_s)

    def _caught(self, now_s: float) -> None:
        clutch = self.clutch() if callable(self.clutch) else self.clutch
        if self._lost_from is not None and clutch and self._engaged_at is not None:
            lost = tuple(b - a for a, b in zip(self._lost_from, self._engaged_at))
            start = self._current_offset(now_s)
            self._pending = (start, (start[0] + lost[0], start[1] + lost[1], start[2] + lost[2]), now_s)
        self._lost_from = None
        self.followed = True

    def _current_offset(self, now_s: float) -> Vec3:
        if self._pending is None:
            return self._offset
        start, end, t0 = self._pending
        u = min(1.0, (now_s - t0) / self.catch_up_s)
        if u >= 1.0:
            self._offset, self._pending = end, None
            return end
        return (start[0] + (end[0] - start[0]) * u, start[1] + (end[1] - start[1]) * u,
                start[2] + (end[2] - start[2]) * u)
