"""The ``gimbal:`` section: a chain of revolute joints and the camera
(docs/conventions.md#kinematic-chain).

Joint i has ``origin`` (m, parent frame), ``axis`` (unit vector, parent frame)
and ``limits_deg`` [lo, hi]; its transform is Trans(origin_i) · Rot(axis_i, q_i).
The camera sits at ``camera.origin`` in the last joint's frame and looks along
``camera.los``; ``camera.up`` is its image "up" direction, used for roll.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .schema import ConfigError, spec

Vec3 = tuple[float, ...]


@dataclass(frozen=True)
class Joint:
    name: str = spec(doc="joint name, e.g. azimuth")
    axis: Vec3 = spec(length=3, unit_vector=True, doc="rotation axis, parent frame")
    origin: Vec3 = spec((0.0, 0.0, 0.0), length=3, doc="m, parent frame")
    limits_deg: tuple[float, ...] = spec((-180.0, 180.0), length=2, increasing=True,
                                         ge=-360.0, le=360.0, doc="deg, [lo, hi]")


#: largest |los·up| accepted (sin 1°); within it, up is made exactly perpendicular to los
UP_TOLERANCE = math.sin(math.radians(1.0))


def _unit(v):
    n = math.sqrt(sum(x * x for x in v))
    return tuple(x / n for x in v)


def _perpendicular(up, los):
    """up minus its component along los (Gram–Schmidt), normalised."""
    d = sum(a * b for a, b in zip(up, los))
    return _unit(tuple(u - d * lv for u, lv in zip(up, los)))


@dataclass(frozen=True)
class Camera:
    origin: Vec3 = spec((0.0, 0.0, 0.0), length=3, doc="m, last joint frame")
    los: Vec3 = spec((1.0, 0.0, 0.0), length=3, unit_vector=True,
                     doc="line of sight, last joint frame")
    up: Vec3 | None = spec(None, length=3, unit_vector=True,
                           doc="image up direction, last joint frame (roll reference); "
                               "default: the frame's z axis made perpendicular to los")

    def __post_init__(self) -> None:
        if self.up is None:
            # not written: z (or x for a camera looking along z) made perpendicular to los
            ref = (0.0, 0.0, 1.0) if abs(self.los[2]) < 0.9 else (1.0, 0.0, 0.0)
            object.__setattr__(self, "up", _perpendicular(ref, self.los))
        elif abs(self._dot()) <= UP_TOLERANCE:
            object.__setattr__(self, "up", _perpendicular(self.up, self.los))

    def _dot(self) -> float:
        return sum(a * b for a, b in zip(self.los, self.up))

    def __validate__(self, path: str) -> None:
        dot = self._dot()
        if abs(dot) > UP_TOLERANCE:
            raise ConfigError(f"{path}.up" if path else "up",
                              f"expected a direction perpendicular to camera.los (within "
                              f"1 deg), found {list(self.up)} (los·up = {dot:.3g})")


@dataclass(frozen=True)
class Gimbal:
    joints: tuple[Joint, ...] = spec(min_items=1, doc="outermost first")
    camera: Camera = spec(Camera())

    def __validate__(self, path: str) -> None:
        names = [j.name for j in self.joints]
        for i, n in enumerate(names):
            if n in names[:i]:
                raise ConfigError(f"{path}.joints[{i}].name",
                                  f"expected a unique joint name, found {n!r} twice")
        for i, j in enumerate(self.joints):
            lo, hi = j.limits_deg
            if hi - lo > 720.0:
                raise ConfigError(f"{path}.joints[{i}].limits_deg",
                                  f"expected a range of at most 720 deg, found {hi - lo:g}")

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def limits_rad(self) -> tuple[tuple[float, float], ...]:
        return tuple((math.radians(j.limits_deg[0]), math.radians(j.limits_deg[1]))
                     for j in self.joints)
