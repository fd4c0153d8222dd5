"""The top-level config file: one section per concern, all but ``gimbal`` optional
(``checks:`` silences plausibility warnings per key, config/plausibility.py)."""
from __future__ import annotations

from dataclasses import dataclass

from .controller import Controller
from .gimbal import Gimbal
from .hardware import Hardware
from .plant import Plant
from .plausibility import Checks
from .schema import ConfigError, spec


@dataclass(frozen=True)
class Config:
    gimbal: Gimbal = spec(doc="kinematic chain and camera (required)")
    hardware: Hardware = spec(Hardware())
    plant: Plant = spec(Plant())
    controller: Controller = spec(Controller())
    checks: Checks = spec(Checks(), doc="plausibility warnings silenced per key "
                                        "(config/plausibility.py)")

    def __validate__(self, path: str) -> None:
        # One rigid body per joint, checked where both sections are known.
        where = f"{path}.plant" if path else "plant"
        if self.plant.bodies is not None and len(self.plant.bodies) != self.gimbal.n_joints:
            raise ConfigError(f"{where}.bodies",
                              f"expected {self.gimbal.n_joints} bodies (one per joint of "
                              f"gimbal.joints), found {len(self.plant.bodies)}")
        self.controller.gain_values(self.gimbal.n_joints,
                                    f"{path}.controller" if path else "controller")
