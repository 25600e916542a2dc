"""Twin `command` messages applied to the daemon: one `match` on the command models.

The twin server has already validated the message (messages.py) and checked control; the
`camera` command is the server's own. Returns None when applied, or the reason it was rejected
(sent to the client as an `error` with code `rejected`).
"""

from __future__ import annotations

import logging
import time
from typing import Callable

from grasplook.haptic.tracker import HapticTracker
from grasplook.trials.errors import TrialCommandError
from grasplook.twin.messages import (
    DisengageCommand,
    EngageCommand,
    ResendProgramCommand,
    SelectInputCommand,
    SetLocksCommand,
    SetModeCommand,
    SetScaleCommand,
    StopCommand,
    TrialLabelsCommand,
    TrialOutcomeCommand,
    TrialStartCommand,
    TrialStopCommand,
    UnlockProtectiveStopCommand,
)

log = logging.getLogger("grasplook.twin.commands")


class CommandDispatcher:
    """`record_event(t_s, event)` writes to the session recording; `unlock_protective_stop()` starts the
    documented recovery in the background (docs/safety.md); `resend_program()` starts the robot program
    again after it was stopped on the robot (docs/robot.md); `tracker` is the haptic tracker whose input
    device select_input switches."""

    def __init__(self, *, control, mapper, trials, record_event: Callable[[float, dict], None],
                 unlock_protective_stop: Callable[[], None],
                 resend_program: Callable[[], None] | None = None,
                 tracker: HapticTracker | None = None) -> None:
        self.control = control
        self.mapper = mapper
        self.trials = trials
        self.record_event = record_event
        self.unlock_protective_stop = unlock_protective_stop
        self.resend_program = resend_program
        self.tracker = tracker

    def __call__(self, message) -> str | None:
        changed: dict | None = None  # a mapping change, recorded as an event
        try:
            match message:
                case StopCommand():
                    self.control.stop("stop_command")
                case SetScaleCommand(value=value):
                    self.mapper.set_scale(value)
                    changed = {"event": "scale", "value": value}
                case SetLocksCommand(axes=axes):
                    self.mapper.set_locks(axes)
                    changed = {"event": "locks", "value": list(axes)}
                case SetModeCommand(value=value):
                    self.mapper.set_mode(value)
                    changed = {"event": "mode", "value": value}
                case EngageCommand():
                    self.control.set_software_enabled(True)
                case DisengageCommand():
                    self.control.set_software_enabled(False)
                case UnlockProtectiveStopCommand():
                    self.unlock_protective_stop()
                case ResendProgramCommand() if self.resend_program is not None:
                    self.resend_program()
                case SelectInputCommand(value=value) if self.tracker is not None:
                    if value != self.tracker.input_device:  # switching devices disengages and holds first
                        self.control.stop("source_change")
                        self.tracker.select(value)
                        changed = {"event": "input_device", "value": value}
                case TrialLabelsCommand() | TrialStartCommand() | TrialStopCommand() | TrialOutcomeCommand():
                    now = time.monotonic()
                    for event in self.trials.handle_command(now, message.model_dump(exclude_unset=True)):
                        self.record_event(now, event)
                case _:
                    return f"{message.command} is not available in this server"
        except (ValueError, TrialCommandError) as exc:
            return str(exc)
        log.info("twin command %s", message.command)
        if changed is not None:
            self.record_event(time.monotonic(), changed)
        return None
