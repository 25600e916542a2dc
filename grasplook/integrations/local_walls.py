"""The walls rendered at the operator's side, from the cell's wall model (teleop/wall_model.py).

The bridge renders the workspace walls at the device rate from its own handle position, so
no network delay sits inside that loop (model-mediated teleoperation); the cell leaves them
out of its replies. A model is used only when all of these hold, and the wall force is zero
otherwise:

- the engage button is held now (the bridge knows at once, no round trip);
- the model was computed from a packet sent *since the last press* (a press in clutch mode
  re-anchors the mapping, so an older model would put the walls in the wrong place);
- the newest force reply says the cell is engaged and is recent (the bridge's reply timeout):
  when the cell disengages — a stale verdict, a fault, a stop — the walls go with it.

The force fades in over the model's ``ramp_s`` after it becomes usable, as the cell's own
walls do, and stops at once when it is not. Sans-I/O.
"""

from __future__ import annotations

from grasplook.haptic.tracker import seq_after
from grasplook.teleop.wall_model import WallModel

Vec3 = tuple[float, float, float]
ZERO: Vec3 = (0.0, 0.0, 0.0)


class LocalWalls:
    def __init__(self) -> None:
        self.model: WallModel | None = None
        self.press_seq: int | None = None   # the first engaged packet since the last release
        self.gain = 0.0
        self.models_received = 0
        self.models_ignored = 0              # computed before the last press, or for a packet not sent yet
        self.last_n: Vec3 = ZERO

    def pressed(self, seq: int) -> None:
        """The engage button went down with packet ``seq``: the old mapping no longer holds."""
        self.press_seq = seq
        self.model = None
        self.gain = 0.0

    def released(self) -> None:
        self.press_seq = None
        self.model = None
        self.gain = 0.0
        self.last_n = ZERO

    def offer(self, model: WallModel, sent_seq: int) -> bool:
        """A model from the cell; True when it is now the one in use."""
        self.models_received += 1
        if (self.press_seq is None or seq_after(self.press_seq, model.seq) or seq_after(model.seq, sent_seq)
                or (self.model is not None and seq_after(self.model.seq, model.seq))):
            self.models_ignored += 1
            return False
        self.model = model
        return True

    def force(self, handle_m: Vec3, velocity_m_s: Vec3, dt_s: float, *, cell_engaged: bool) -> Vec3:
        """The wall force on the handle this cycle (haptic frame, N)."""
        model = self.model
        if model is None or self.press_seq is None or not cell_engaged:
            self.gain = 0.0
            self.last_n = ZERO
            return ZERO
        step = dt_s / model.ramp_s if model.ramp_s > 0.0 else 1.0
        self.gain = min(1.0, self.gain + max(0.0, step))
        fx, fy, fz = model.wall_n(handle_m, velocity_m_s)
        g = self.gain
        self.last_n = (g * fx, g * fy, g * fz)
        return self.last_n

    def status(self) -> dict:
        return {"active": self.model is not None and self.press_seq is not None,
                "model_seq": None if self.model is None else self.model.seq,
                "gain": round(self.gain, 3), "force_n": [round(c, 4) for c in self.last_n],
                "models_received": self.models_received, "models_ignored": self.models_ignored}
