"""The top-level config file: one section per concern, all but ``gimbal`` optional."""
from __future__ import annotations

from dataclasses import dataclass

from .gimbal import Gimbal
from .hardware import Hardware
from .schema import spec


@dataclass(frozen=True)
class Config:
    gimbal: Gimbal = spec(doc="kinematic chain and camera (required)")
    hardware: Hardware = spec(Hardware())
