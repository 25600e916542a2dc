"""Configuration of the force feedback (``[force_feedback]`` and its fixture tables).

The root config mounts ``ForceFeedbackSettings``; unknown keys are errors. Units are in the
key names (N, N/m, N·s/m, s). docs/safety.md says how the limits interact.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

# The Omega.7 renders at most 12 N of translational force; every cap here stays below it.
DEVICE_MAX_FORCE_N = 12.0


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class WallSettings(_Section):
    enabled: bool = True
    stiffness_n_m: float = Field(300.0, ge=0.0, le=3000.0)
    damping_n_s_m: float = Field(2.0, ge=0.0, le=50.0)
    max_force_n: float = Field(8.0, gt=0.0, lt=DEVICE_MAX_FORCE_N)


class FollowingSettings(_Section):
    enabled: bool = True
    stiffness_n_m: float = Field(150.0, ge=0.0, le=3000.0)
    damping_n_s_m: float = Field(1.0, ge=0.0, le=50.0)
    max_force_n: float = Field(5.0, gt=0.0, lt=DEVICE_MAX_FORCE_N)


class GraspSettings(_Section):
    enabled: bool = True
    stiffness_n: float = Field(10.0, ge=0.0, le=100.0)  # N per unit of squeeze (closed fraction 0…1)
    max_force_n: float = Field(3.0, gt=0.0, lt=DEVICE_MAX_FORCE_N)


class ForceFeedbackSettings(_Section):
    enabled: bool = True
    max_force_n: float = Field(8.0, gt=0.0, lt=DEVICE_MAX_FORCE_N)
    max_gripper_force_n: float = Field(3.0, gt=0.0, lt=DEVICE_MAX_FORCE_N)
    ramp_s: float = Field(0.2, gt=0.0, le=5.0)
    # the operator's side: the haptic bridge's passivity observer/controller (integrations/passivity.py)
    passivity: Literal["off", "observer", "controller"] = "controller"
    workspace: WallSettings = WallSettings()
    following: FollowingSettings = FollowingSettings()
    grasp: GraspSettings = GraspSettings()

    @model_validator(mode="after")
    def _fixture_caps_within_global(self):
        for name, cap in (("workspace", self.workspace.max_force_n), ("following", self.following.max_force_n)):
            if cap > self.max_force_n:
                raise ValueError(f"{name}.max_force_n ({cap} N) exceeds max_force_n ({self.max_force_n} N)")
        if self.grasp.max_force_n > self.max_gripper_force_n:
            raise ValueError(f"grasp.max_force_n ({self.grasp.max_force_n} N) exceeds max_gripper_force_n "
                             f"({self.max_gripper_force_n} N)")
        return self
