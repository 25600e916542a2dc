"""The mock controller's program slot: compiles the URScript that arrives on a script port, runs
it one cycle per ``step()`` against the arm's registers and motion, and reports as a controller
does — a compile error or a runtime error stops the program and is written to the controller's
log and sent to every script-port client as a primary-interface robot message.
"""

from __future__ import annotations

import logging
from typing import Callable, Protocol, Sequence

from grasplook.io.ur import primary_messages as pm
from grasplook.io.ur.rtde_fields import RobotMode, RuntimeState, SafetyMode
from grasplook.mocks.ur.urscript import ProgramRun, URScriptCompileError, compile_program
from grasplook.mocks.ur.urscript_ast import ProgramAst

log = logging.getLogger(__name__)


class Arm(Protocol):
    """What a program reaches of the arm (``mocks.ur.arm.MockArm`` is the one): its modes, the
    RTDE registers, the joints and motion, its log. Named here so that this module does not
    import the arm that owns it."""

    cycle_s: float
    t_s: float
    robot_mode: RobotMode
    safety_mode: SafetyMode
    runtime_state: RuntimeState
    input_int: list[int]
    input_double: list[float]
    input_bits: list[bool]
    output_int: list[int]
    output_double: list[float]
    output_bits: list[bool]

    @property
    def max_accel_rad_s2(self) -> Sequence[float]: ...
    @property
    def program_running(self) -> bool: ...
    @property
    def q_rad(self) -> Sequence[float]: ...
    @property
    def stopping(self) -> bool: ...
    def servoj(self, q_rad: Sequence[float], lookahead_s: float, gain: float) -> None: ...
    def stopj(self, accel_rad_s2: float) -> None: ...
    def write_log(self, text: str) -> None: ...
    def _event(self, kind: str, detail: str = "") -> None: ...
    def _begin_stop(self, accel_rad_s2: float) -> None: ...


class ProgramHost:
    """The ``urscript.Controller`` a program sees, bound to one arm (``MockArm``)."""

    def __init__(self, arm: Arm) -> None:
        self.arm = arm
        self.cycle_s = arm.cycle_s
        self.name = ""
        self.run: ProgramRun | None = None
        self.program: ProgramAst | None = None   # the last that compiled (dashboard "play" restarts it)
        self.listeners: list[Callable[[bytes], None]] = []   # script-port sessions
        self.programs_started = 0

    # --- lifecycle -------------------------------------------------------------------------

    def load(self, text: str) -> bool:
        arm = self.arm
        if arm.robot_mode != RobotMode.RUNNING or arm.safety_mode not in (SafetyMode.NORMAL, SafetyMode.REDUCED):
            reason = f"robot mode {arm.robot_mode.name}, safety {arm.safety_mode.name}"
            arm._event("program_rejected", reason)
            self._report_error(0, 0, f"cannot start a program: {reason}")
            return False
        if arm.program_running:   # a new program replaces the running one
            self.halt()
            arm.runtime_state = RuntimeState.STOPPED
            arm._begin_stop(max(arm.max_accel_rad_s2))
        try:
            program = compile_program(text)
        except URScriptCompileError as exc:
            arm._event("program_rejected", f"compile error: {exc}")
            self._report_error(exc.line, exc.column, f"compile error: {exc.message}")
            return False
        self.name = program.name
        self.program = program
        self.run = ProgramRun(program, self)
        self.programs_started += 1
        arm.runtime_state = RuntimeState.PLAYING
        arm._event("program_started", program.name)
        return True

    def halt(self) -> None:
        self.run = None

    def restart(self) -> bool:
        """Dashboard ``play``: the last program from its first line."""
        if self.program is None:
            return False
        self.run = ProgramRun(self.program, self)
        self.arm.runtime_state = RuntimeState.PLAYING
        self.arm._event("program_started", f"{self.name} (play)")
        return True

    def step(self) -> bool:
        """One cycle of the running program; False when it has ended (or none runs)."""
        run = self.run
        if run is None:
            return False
        if run.step():
            return True
        self.run = None
        if run.error is not None:
            self.arm._event("runtime_error", str(run.error))
            self._report_error(run.error.line, 0, run.error.message)
        else:
            self.arm._event("program_ended", self.name)
        return False

    def _report_error(self, line: int, column: int, text: str) -> None:
        self.arm.write_log(f"{self.name or 'program'}: {text}")
        self._broadcast(pm.encode(pm.RuntimeException(self._timestamp_us(), line, column, text)))

    def _broadcast(self, frame: bytes) -> None:
        for send in tuple(self.listeners):
            send(frame)

    def _timestamp_us(self) -> int:
        return int(self.arm.t_s * 1e6)

    # --- urscript.Controller ---------------------------------------------------------------

    def read_input_int(self, index: int) -> int:
        return self.arm.input_int[index]

    def read_input_float(self, index: int) -> float:
        return self.arm.input_double[index]

    def read_input_bool(self, index: int) -> bool:
        return self.arm.input_bits[index]

    def write_output_int(self, index: int, value: int) -> None:
        self.arm.output_int[index] = value

    def write_output_float(self, index: int, value: float) -> None:
        self.arm.output_double[index] = value

    def write_output_bool(self, index: int, value: bool) -> None:
        self.arm.output_bits[index] = value

    def actual_q(self) -> list[float]:
        return list(self.arm.q_rad)

    def servoj(self, q_rad: Sequence[float], lookahead_s: float, gain: float, line: int) -> None:
        self.arm.servoj(q_rad, lookahead_s, gain)

    def stopj(self, accel_rad_s2: float, line: int) -> None:
        self.arm.stopj(accel_rad_s2)
        self.arm._event("stopj", f"line {line}, a = {accel_rad_s2:g} rad/s^2")

    def is_stopping(self) -> bool:
        return self.arm.stopping

    def textmsg(self, text: str) -> None:
        self.arm.write_log(text)
        self.arm._event("textmsg", text)
        self._broadcast(pm.encode(pm.TextMessage(self._timestamp_us(), text)))

    def popup(self, text: str, title: str, level: str) -> None:
        self.arm.write_log(f"popup ({level}) {title}: {text}")
        self.arm._event("popup", f"{title}: {text}")
