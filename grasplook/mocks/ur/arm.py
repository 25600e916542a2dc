"""The simulated UR arm behind the mock robot: joints, modes, registers, protective stops. No
I/O: ``step()`` advances one control cycle; the servers in ``mocks/ur`` call it from their clock.

The program is not modelled here: whatever URScript arrives on a script port is compiled and
run by ``urscript`` through ``program_host``, which calls ``servoj``/``stopj`` below.

Motion model (a model of the controller, not its published algorithm):

* ``servoj(q, lookahead_time, gain)``: the setpoint follows the target through a first-order
  filter with time constant ``lookahead_time`` (divided by the speed slider), and the joints
  follow the setpoint with a proportional loop of rate ``gain`` (1/s), integrated exactly per
  cycle. Following a ramp, the arm lags by about ``lookahead_time + 1/gain`` (0.03 s + 1/1200
  gives 31 ms, near the 34 ms reported publicly for a UR10e with those settings).
* The motion that results is checked every cycle: a joint faster than its speed limit, or
  accelerating beyond ``accel_trip_rad_s2``, is a **protective stop** (program stopped,
  brake at twice the model's acceleration figure), as a real controller stops on an
  infeasible servoj step. Nothing is clamped. A target outside the joint limits is one too.
* ``stopj(a)`` decelerates every joint at ``a`` to rest.
"""

from __future__ import annotations

import functools
import logging
import math
from collections import deque
from dataclasses import dataclass
from typing import Callable, Sequence

from grasplook.io.ur.rtde_fields import (
    BIT_REGISTER_FIRST,
    N_REGISTERS,
    OUTPUT_FIELDS,
    RobotMode,
    RuntimeState,
    SafetyMode,
)
from grasplook.mocks.ur.program_host import ProgramHost

log = logging.getLogger(__name__)

HOME_Q_RAD = (0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0)
PROTECTIVE_STOP_ACCEL_FACTOR = 2.0  # a protective stop brakes at twice the model's figure
# The model's acceleration figures are planning placeholders (kinematics/models.py); the trip
# point of the mock sits well above them, so smooth teleoperation never trips it and a jump does.
ACCEL_TRIP_FACTOR = 60.0


@dataclass(frozen=True, slots=True)
class JointSample:
    """What the arm did in one control cycle (controller time ``t_s``)."""

    t_s: float
    q_rad: tuple[float, ...]
    qd_rad_s: tuple[float, ...]
    target_q_rad: tuple[float, ...]


def _constant(value: object) -> Callable[[], object]:
    return lambda: value


def _bit_word(bits, first: int) -> int:
    """Bits first … first + 31 of a bit-register list as one integer (bit 0 = register `first`)."""
    return sum(1 << i for i in range(32) if bits[first + i])


@dataclass(frozen=True, slots=True)
class MockEvent:
    t_s: float
    kind: str      # "program_started", "program_rejected", "stopj", "textmsg", "protective_stop", "mode", ...
    detail: str = ""


class MockArm:
    def __init__(
        self,
        model,
        *,
        q_rad: tuple[float, ...] = HOME_Q_RAD,
        powered: bool = True,
        mode_transition_s: float = 0.3,
        protective_stop_unlock_delay_s: float = 5.0,
        history_len: int = 60 * 500,
        on_event: Callable[[MockEvent], None] | None = None,
        accel_trip_rad_s2: Sequence[float] | None = None,
    ) -> None:
        self.model = model
        self.cycle_s = 1.0 / float(model.rtde_rate_hz)
        self.t_s = 0.0
        self.tick = 0
        self.q_rad = list(map(float, q_rad))
        self.qd_rad_s = [0.0] * 6
        self.target_q_rad = list(self.q_rad)
        self.max_speed_rad_s = tuple(model.max_joint_speed_rad_s)
        self.max_accel_rad_s2 = tuple(model.max_joint_accel_rad_s2)
        self.accel_trip_rad_s2 = tuple(accel_trip_rad_s2 if accel_trip_rad_s2 is not None
                                       else (a * ACCEL_TRIP_FACTOR for a in self.max_accel_rad_s2))
        self.joint_limits_rad = tuple(tuple(lim) for lim in model.joint_limits_rad)
        self.robot_mode = RobotMode.RUNNING if powered else RobotMode.POWER_OFF
        self.safety_mode = SafetyMode.NORMAL
        self.runtime_state = RuntimeState.STOPPED
        self.speed_slider = 1.0
        self.mode_transition_s = mode_transition_s
        self.protective_stop_unlock_delay_s = protective_stop_unlock_delay_s
        self.input_int = [0] * N_REGISTERS
        self.input_double = [0.0] * N_REGISTERS
        self.input_bits = [False] * 128
        self.output_int = [0] * N_REGISTERS
        self.output_double = [0.0] * N_REGISTERS
        self.output_bits = [False] * 128
        self.other_inputs: dict[str, object] = {}
        # What the pendant holds (Installation > General): the TCP (p[x, y, z, rx, ry, rz] in the
        # flange frame, m / rad) and the payload (kg). Read-only over RTDE, as on the controller.
        self.tcp_offset: tuple[float, ...] = (0.0,) * 6
        self.payload_kg = 0.0
        # e-Series: the pendant's Local / Remote Control switch (the dashboard's "is in remote control").
        self.remote_control = True
        self.input_written_t_s: dict[str, float] = {}   # controller time of each input's last write
        self.history: deque[JointSample] = deque(maxlen=history_len)
        self.events: list[MockEvent] = []
        self.on_event = on_event
        self._motion = "idle"          # idle | servo | stopping
        self._stop_accel = 1.0
        self._setpoint_q_rad = list(self.q_rad)   # servoj's filtered setpoint
        self._lookahead_s = 0.1
        self._gain = 300.0
        self._pending_mode: tuple[RobotMode, float] | None = None
        self._protective_stop_s = -math.inf
        self.log: list[str] = []       # the controller's log: textmsg, popups, errors
        self.program = ProgramHost(self)
        self._fk_tick = -1
        self._fk_pose = (0.0,) * 6
        self._getters = self._build_getters()

    # --- events, modes -----------------------------------------------------------------------

    def _event(self, kind: str, detail: str = "") -> None:
        event = MockEvent(self.t_s, kind, detail)
        self.events.append(event)
        log.info("mock robot: %s %s", kind, detail)
        if self.on_event is not None:
            self.on_event(event)

    def power_on(self) -> bool:
        if self.robot_mode not in (RobotMode.POWER_OFF, RobotMode.IDLE, RobotMode.POWER_ON):
            return self.robot_mode in (RobotMode.RUNNING,)
        if self.robot_mode == RobotMode.POWER_OFF:
            self.robot_mode = RobotMode.POWER_ON
            self._pending_mode = (RobotMode.IDLE, self.t_s + self.mode_transition_s)
        return True

    def power_off(self) -> None:
        self.stop_program("power off")
        self.qd_rad_s = [0.0] * 6
        self._motion = "idle"
        self._pending_mode = None
        self.robot_mode = RobotMode.POWER_OFF
        self._event("mode", "POWER_OFF")

    def brake_release(self) -> bool:
        if self.robot_mode not in (RobotMode.IDLE, RobotMode.RUNNING):
            return False
        if self.robot_mode == RobotMode.IDLE:
            self._pending_mode = (RobotMode.RUNNING, self.t_s + self.mode_transition_s)
        return True

    def protective_stop(self, reason: str = "injected") -> None:
        """Safety system stop: brake at the acceleration limit, program stopped."""
        self.safety_mode = SafetyMode.PROTECTIVE_STOP
        self._protective_stop_s = self.t_s
        self._stop_program_only()
        self._begin_stop(max(self.max_accel_rad_s2) * PROTECTIVE_STOP_ACCEL_FACTOR)
        self._event("protective_stop", reason)

    def unlock_protective_stop(self) -> str | None:
        """None when unlocked, else the controller's refusal text."""
        if self.safety_mode != SafetyMode.PROTECTIVE_STOP:
            return None
        if self.t_s - self._protective_stop_s < self.protective_stop_unlock_delay_s:
            return ("Cannot unlock protective stop until 5s after occurrence. "
                    "Always inspect cause of protective stop before unlocking")
        self.safety_mode = SafetyMode.NORMAL
        self._event("protective_stop_unlocked")
        return None

    # --- programs ----------------------------------------------------------------------------

    @property
    def program_running(self) -> bool:
        return self.runtime_state == RuntimeState.PLAYING

    @property
    def program_name(self) -> str:
        return self.program.name

    def load_program(self, text: str) -> bool:
        """URScript text arrived on a script port: compile it and run it in place of any running
        program. False (and the controller's log says why) when it does not start."""
        return self.program.load(text)

    def stop_program(self, reason: str = "stop") -> bool:
        """Stop the running program (dashboard ``stop``, the pendant's stop button)."""
        if not self.program_running:
            return False
        self.program.halt()
        self.runtime_state = RuntimeState.STOPPED
        self._begin_stop(max(self.max_accel_rad_s2))
        self._event("program_stopped", reason)
        return True

    def _stop_program_only(self) -> None:
        # The output registers keep their last values, as on the real controller.
        self.program.halt()
        self.runtime_state = RuntimeState.STOPPED

    def _begin_stop(self, accel_rad_s2: float) -> None:
        if self._motion != "idle":
            self._motion = "stopping"
            self._stop_accel = accel_rad_s2

    # --- motion commands (called by the running program) --------------------------------------

    def servoj(self, q_rad: Sequence[float], lookahead_s: float, gain: float) -> None:
        """Follow ``q_rad`` from this cycle on (see the module doc for the model)."""
        for i, (lo, hi) in enumerate(self.joint_limits_rad):
            if not lo <= q_rad[i] <= hi:
                self.protective_stop(f"servoj target joint {i} = {q_rad[i]:.3f} rad outside [{lo:.3f}, {hi:.3f}]")
                return
        if self._motion != "servo":
            self._setpoint_q_rad = list(self.q_rad)
            self._motion = "servo"
        self.target_q_rad = list(map(float, q_rad))
        self._lookahead_s = float(lookahead_s)
        self._gain = float(gain)

    def stopj(self, accel_rad_s2: float) -> None:
        if self._motion == "servo" and not any(self.qd_rad_s):
            self._motion = "idle"
        self._begin_stop(float(accel_rad_s2))

    @property
    def stopping(self) -> bool:
        return self._motion == "stopping"

    def write_log(self, line: str) -> None:
        self.log.append(line)
        log.info("mock robot log: %s", line)

    # --- the clock ---------------------------------------------------------------------------

    def step(self) -> None:
        """Advance one control cycle."""
        dt = self.cycle_s
        self.tick += 1
        self.t_s = self.tick * dt
        if self._pending_mode is not None and self.t_s >= self._pending_mode[1]:
            self.robot_mode = self._pending_mode[0]
            self._pending_mode = None
            self._event("mode", self.robot_mode.name)
        if self.program_running and not self.program.step():
            self.runtime_state = RuntimeState.STOPPED
        self._move(dt)
        self.history.append(JointSample(self.t_s, tuple(self.q_rad), tuple(self.qd_rad_s), tuple(self.target_q_rad)))

    def _move(self, dt: float) -> None:
        motion = self._motion
        if motion == "servo":
            self._servo_cycle(dt)
            return
        if motion != "stopping":
            return
        q, qd, accel = self.q_rad, self.qd_rad_s, self._stop_accel * dt
        for i in range(6):
            v = qd[i]
            v -= max(-accel, min(accel, v))
            qd[i] = v
            q[i] += v * dt
        if not any(qd):
            self._motion = "idle"

    def _servo_cycle(self, dt: float) -> None:
        setpoint, target, q, qd = self._setpoint_q_rad, self.target_q_rad, self.q_rad, self.qd_rad_s
        follow = 1.0 - math.exp(-dt * self.speed_slider / self._lookahead_s)
        track = 1.0 - math.exp(-self._gain * dt)
        new_qd = []
        for i in range(6):
            setpoint[i] += (target[i] - setpoint[i]) * follow
            new_qd.append((setpoint[i] - q[i]) * track / dt)
        for i, v in enumerate(new_qd):
            accel = (v - qd[i]) / dt
            if abs(v) > self.max_speed_rad_s[i] * (1 + 1e-9):
                self.protective_stop(f"joint {i} speed {abs(v):.2f} rad/s above its limit "
                                     f"{self.max_speed_rad_s[i]:.2f} rad/s (servoj step too large)")
                self._move(dt)
                return
            if abs(accel) > self.accel_trip_rad_s2[i]:
                self.protective_stop(f"joint {i} acceleration {abs(accel):.1f} rad/s^2 above "
                                     f"{self.accel_trip_rad_s2[i]:.1f} rad/s^2 (servoj step too large)")
                self._move(dt)
                return
        for i, v in enumerate(new_qd):
            qd[i] = v
            q[i] += v * dt

    # --- RTDE fields -------------------------------------------------------------------------

    def tcp_pose(self) -> tuple[float, ...]:
        if self._fk_tick != self.tick:
            from grasplook.kinematics import flange2base, transform_to_pose

            x, y, z, rx, ry, rz = (float(v) for v in transform_to_pose(flange2base(self.model, self.q_rad)))
            self._fk_pose = (x, y, z, rx, ry, rz)
            self._fk_tick = self.tick
        return self._fk_pose

    def target_tcp_pose(self) -> tuple[float, ...]:
        from grasplook.kinematics import flange2base, transform_to_pose

        return tuple(float(x) for x in transform_to_pose(flange2base(self.model, self.target_q_rad)))

    def getter(self, name: str) -> Callable[[], object]:
        """A zero-argument function giving the current value of output ``name``."""
        return self._getters[name]

    def _build_getters(self) -> dict[str, Callable[[], object]]:
        defaults: dict[str, object] = {"BOOL": False, "UINT8": 0, "UINT32": 0, "UINT64": 0, "INT32": 0,
                                       "DOUBLE": 0.0, "VECTOR3D": (0.0,) * 3, "VECTOR6D": (0.0,) * 6,
                                       "VECTOR6INT32": (0,) * 6, "VECTOR6UINT32": (0,) * 6}
        g: dict[str, Callable[[], object]] = {name: _constant(defaults[t]) for name, t in OUTPUT_FIELDS.items()}
        live: dict[str, Callable[[], object]] = {
            "timestamp": lambda: self.t_s,
            "actual_q": lambda: tuple(self.q_rad),
            "actual_qd": lambda: tuple(self.qd_rad_s),
            "target_q": lambda: tuple(self.target_q_rad),
            "target_qd": lambda: tuple(self.qd_rad_s),
            "actual_TCP_pose": self.tcp_pose,
            "target_TCP_pose": self.target_tcp_pose,
            "robot_mode": lambda: int(self.robot_mode),
            "safety_mode": lambda: int(self.safety_mode),
            "safety_status": lambda: int(self.safety_mode),
            "runtime_state": lambda: int(self.runtime_state),
            "speed_scaling": lambda: self.speed_slider,
            "target_speed_fraction": lambda: self.speed_slider,
            "joint_mode": lambda: (253,) * 6 if self.robot_mode == RobotMode.RUNNING else (255,) * 6,
            "tcp_offset": lambda: tuple(self.tcp_offset),
            "payload": lambda: self.payload_kg,
            "actual_main_voltage": lambda: 48.0,
            "actual_robot_voltage": lambda: 48.0 if self.robot_mode >= RobotMode.POWER_ON else 0.0,
            "joint_temperatures": lambda: (30.0,) * 6,
            "actual_execution_time": lambda: 0.1,
            "robot_status_bits": self._robot_status_bits,
            "safety_status_bits": lambda: (1 if self.safety_mode == SafetyMode.NORMAL else
                                           1 << 2 if self.safety_mode == SafetyMode.PROTECTIVE_STOP else 0),
        }
        g.update(live)
        for i in range(N_REGISTERS):
            g[f"output_int_register_{i}"] = functools.partial(self.output_int.__getitem__, i)
            g[f"output_double_register_{i}"] = functools.partial(self.output_double.__getitem__, i)
            g[f"input_int_register_{i}"] = functools.partial(self.input_int.__getitem__, i)
            g[f"input_double_register_{i}"] = functools.partial(self.input_double.__getitem__, i)
        for i in range(BIT_REGISTER_FIRST, 128):
            g[f"output_bit_register_{i}"] = functools.partial(self.output_bits.__getitem__, i)
            g[f"input_bit_register_{i}"] = functools.partial(self.input_bits.__getitem__, i)
        for prefix, bits in (("output", self.output_bits), ("input", self.input_bits)):
            g[f"{prefix}_bit_registers0_to_31"] = functools.partial(_bit_word, bits, 0)
            g[f"{prefix}_bit_registers32_to_63"] = functools.partial(_bit_word, bits, 32)
        return g

    def _robot_status_bits(self) -> int:
        # bit 0 power on, bit 1 program running, bit 2 teach button, bit 3 power button
        return (int(self.robot_mode >= RobotMode.POWER_ON)) | (int(self.program_running) << 1)

    def write_input(self, name: str, value) -> None:
        """Apply one input variable a client wrote (name already checked against INPUT_FIELDS)."""
        self.input_written_t_s[name] = self.t_s
        if name.startswith("input_int_register_"):
            self.input_int[int(name[19:])] = int(value)
        elif name.startswith("input_double_register_"):
            self.input_double[int(name[22:])] = float(value)
        elif name.startswith("input_bit_register_"):
            self.input_bits[int(name[19:])] = bool(value)
        elif name in ("input_bit_registers0_to_31", "input_bit_registers32_to_63"):
            base = 0 if name.endswith("0_to_31") else 32
            for i in range(32):
                self.input_bits[base + i] = bool((int(value) >> i) & 1)
        else:
            self.other_inputs[name] = value
            if name == "speed_slider_fraction" and self.other_inputs.get("speed_slider_mask") == 1:
                self.speed_slider = min(1.0, max(0.0, float(value)))

