"""Time-domain passivity at the haptic device's port, sans-I/O (no sockets, no clocks).

The force channel — everything behind the handle: the link each way, the cell's renderer —
must not give the operator's hand more energy than the hand gave it. A spring wall felt one
round trip late does (a delayed spring is a spring plus *negative* damping, −k·T), and with a
relaxed grip that energy grows into an oscillation. Ryu & Hannaford's observer/controller
(IEEE TCST 2002; ICRA 2004 for the one-port form used here) measures it at the port and
dissipates exactly the excess:

    observer:    E(n) = E(n−1) + f(n)·v(n)·ΔT        energy the channel has delivered to the hand
    controller:  when E(n) > 0:  α(n) = E(n) / (v(n)²·ΔT),   f_out = f(n) − α(n)·v(n)
                 then E(n) −= α(n)·v(n)²·ΔT  (what the damper just took back)

per translational axis and for the gripper (each a port of its own, so the sum is passive
too). **E ≤ 0 is passive** (the channel has absorbed at least what it returned); ``E > 0``
is energy the channel made up. The damper is capped at ``max_damping_n_s_m`` (0.9 × 2·m/T,
the discrete limit for the device's mass at its rate, as sai2's POPC caps at 0.9 × the
device's maximum) and by the force cap — reducing the force is always allowed, pushing it
past ±cap never — so what the caps leave undissipated stays in E and is taken back on the
next cycles. Below ``min_speed_m_s`` no damper is added (α would be unbounded), as in sai2.

Energy the channel absorbed is a budget only for a while: the controller acts on
``control_energy_j``, E with its negative part forgotten over ``forget_s`` (an oscillation
must not be paid for by the energy the hand spent pressing in a second ago), while
``energy_j`` keeps the whole sum — the observer's figure, the one reported.

`Port` is one axis; `PortSet` the three axes and the gripper, as the bridge uses it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

MODES = ("off", "observer", "controller")
MIN_SPEED_M_S = 1e-4         # below this the damper is not added (sai2-primitives' velocity floor)
MAX_DAMPING_N_S_M = 360.0     # handle axes: 0.9 × 2·m/T, m = 0.2 kg at T = 1 ms
MAX_GRIPPER_DAMPING_N_S_M = 20.0
FORGET_S = 0.2              # the controller forgets absorbed energy over this (s)


@dataclass(slots=True)
class Port:
    """One power port: a force (N) on a coordinate whose velocity (m/s) is measured here."""

    max_damping_n_s_m: float = MAX_DAMPING_N_S_M
    min_speed_m_s: float = MIN_SPEED_M_S
    forget_s: float = FORGET_S
    control_energy_j: float = 0.0  # what the controller acts on: E with absorbed energy forgotten over forget_s
    energy_j: float = 0.0        # E: delivered to the hand minus taken from it, after the damper
    dissipated_j: float = 0.0    # what the damper has taken back in all
    damping_n_s_m: float = 0.0   # α of the last step
    peak_energy_j: float = 0.0   # the largest E seen after a step (≤ 0 when the port stayed passive)

    def step(self, force_n: float, velocity_m_s: float, dt_s: float, *, control: bool,
             max_force_n: float = math.inf) -> float:
        """Observe one cycle of ``force_n`` applied at ``velocity_m_s`` for ``dt_s``; return
        the force to apply (``force_n`` unless the controller adds a damper)."""
        if dt_s <= 0.0 or not math.isfinite(force_n) or not math.isfinite(velocity_m_s):
            self.damping_n_s_m = 0.0
            return force_n
        work_j = force_n * velocity_m_s * dt_s
        self.energy_j += work_j
        held = self.control_energy_j
        if held < 0.0:  # absorbed energy is a budget only for a while: it cannot pay for a lasting oscillation
            held *= math.exp(-dt_s / self.forget_s)
        self.control_energy_j = held + work_j
        alpha = 0.0
        v = velocity_m_s
        if control and self.control_energy_j > 0.0 and abs(v) > self.min_speed_m_s:
            alpha = min(self.control_energy_j / (v * v * dt_s), self.max_damping_n_s_m)
            if max_force_n < math.inf:  # the total may not leave ±max_force_n: reducing |f| is always allowed
                room_n = max_force_n + abs(force_n) if force_n * v > 0.0 else max_force_n - abs(force_n)
                alpha = min(alpha, max(0.0, room_n) / abs(v))
            taken_j = alpha * v * v * dt_s
            self.energy_j -= taken_j
            self.control_energy_j -= taken_j
            self.dissipated_j += taken_j
        self.damping_n_s_m = alpha
        self.peak_energy_j = max(self.peak_energy_j, self.energy_j)
        return force_n - alpha * v

    def reset(self) -> None:
        self.energy_j = self.dissipated_j = self.damping_n_s_m = self.peak_energy_j = self.control_energy_j = 0.0


@dataclass(slots=True)
class PortSet:
    """The handle's three axes and the gripper, in one mode (``off`` / ``observer`` / ``controller``).

    ``off`` passes every force through and observes nothing; ``observer`` measures E without
    acting; ``controller`` measures and dissipates."""

    mode: str = "controller"
    max_force_n: float = 12.0          # the device's cap on the handle's force (per axis here: conservative)
    max_gripper_force_n: float = 12.0
    axes: tuple[Port, Port, Port] = field(default_factory=lambda: (Port(), Port(), Port()))
    gripper: Port = field(default_factory=lambda: Port(max_damping_n_s_m=MAX_GRIPPER_DAMPING_N_S_M))

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"passivity mode must be one of {MODES}, got {self.mode!r}")

    def step(self, force_n: tuple[float, float, float], velocity_m_s: tuple[float, float, float],
             gripper_force_n: float, gripper_velocity_m_s: float,
             dt_s: float) -> tuple[tuple[float, float, float], float]:
        """One device cycle: the channel's force and gripper force in, what to apply out.

        ``gripper_velocity_m_s`` is the rate at which the gripper *opens* (its gap grows), the
        direction a positive gripper force pushes."""
        if self.mode == "off":
            return force_n, gripper_force_n
        control = self.mode == "controller"
        out = tuple(port.step(f, v, dt_s, control=control, max_force_n=self.max_force_n)
                    for port, f, v in zip(self.axes, force_n, velocity_m_s))
        grip = self.gripper.step(gripper_force_n, gripper_velocity_m_s, dt_s, control=control,
                                 max_force_n=self.max_gripper_force_n)
        return (out[0], out[1], out[2]), grip

    def reset(self) -> None:
        for port in (*self.axes, self.gripper):
            port.reset()

    @property
    def energy_j(self) -> tuple[float, float, float, float]:
        """E per port: x, y, z, gripper (J; ≤ 0 is passive)."""
        return (self.axes[0].energy_j, self.axes[1].energy_j, self.axes[2].energy_j, self.gripper.energy_j)

    @property
    def damping_n_s_m(self) -> tuple[float, float, float, float]:
        """The damper each port added on the last cycle (N·s/m)."""
        return (self.axes[0].damping_n_s_m, self.axes[1].damping_n_s_m, self.axes[2].damping_n_s_m,
                self.gripper.damping_n_s_m)

    def status(self) -> dict:
        ports = (*self.axes, self.gripper)
        return {"mode": self.mode,
                "energy_j": [round(p.energy_j, 6) for p in ports],
                "peak_energy_j": [round(p.peak_energy_j, 6) for p in ports],
                "dissipated_j": [round(p.dissipated_j, 6) for p in ports],
                "damping_n_s_m": [round(p.damping_n_s_m, 3) for p in ports],
                "ports": ["x", "y", "z", "gripper"]}
