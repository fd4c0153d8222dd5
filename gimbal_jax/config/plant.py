"""The ``plant:`` section: rigid bodies, friction, backlash, gravity, base motion.

Everything the plant model (``gimbal_jax.model.plant``) needs beyond the chain
geometry (``gimbal:``) and the drive-train data sheet values (``hardware:``).
Units are SI; the inertia tensor of a body is about its centre of mass (COM) in
the frame of its joint (the frame after the joint's rotation,
docs/conventions.md#frames).  Defaults describe the two-axis example gimbal
(docs/conventions.md#example-geometry) and are engineering estimates (no measured
build exists): see ``configs/gimbal/two_axis.yaml`` for the reasoning behind each
number.

Imports only the standard library (the NumPy-only runtime reads these objects).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .schema import ConfigError, spec

Vec = tuple[float, ...]


def _sym_eigenvalues(a: list[list[float]]) -> list[float]:
    """Eigenvalues (ascending) of a symmetric 3x3 matrix, closed form.

    Trigonometric solution of the characteristic cubic of A = p·B + q·I with
    q = tr(A)/3, p = sqrt(tr((A - qI)^2)/6), det(B)/2 = cos(3φ) (Smith 1961).
    """
    p1 = a[0][1] ** 2 + a[0][2] ** 2 + a[1][2] ** 2
    q = (a[0][0] + a[1][1] + a[2][2]) / 3.0
    if p1 == 0.0:
        return sorted([a[0][0], a[1][1], a[2][2]])
    p2 = (a[0][0] - q) ** 2 + (a[1][1] - q) ** 2 + (a[2][2] - q) ** 2 + 2.0 * p1
    p = math.sqrt(p2 / 6.0)
    b = [[(a[i][j] - (q if i == j else 0.0)) / p for j in range(3)] for i in range(3)]
    det_b = (b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1])
             - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0])
             + b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]))
    r = max(-1.0, min(1.0, det_b / 2.0))
    phi = math.acos(r) / 3.0
    e_hi = q + 2.0 * p * math.cos(phi)
    e_lo = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    e_mid = 3.0 * q - e_hi - e_lo
    return sorted([e_lo, e_mid, e_hi])


@dataclass(frozen=True)
class Body:
    """One rigid link, attached to the frame of its joint (after the joint rotation).

    Give the inertia about the COM either as six numbers ``inertia_kg_m2``
    [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] (tensor entries, so Ixy = -∫xy dm) or as a
    3x3 matrix ``inertia_matrix_kg_m2`` — exactly one of the two.
    """

    mass_kg: float = spec(0.1, gt=0, doc="kg")
    com_m: Vec = spec((0.0, 0.0, 0.0), length=3, doc="m, centre of mass, joint frame")
    inertia_kg_m2: Vec | None = spec(None, length=6,
                                     doc="kg m^2 about the COM: Ixx, Iyy, Izz, Ixy, Ixz, Iyz")
    inertia_matrix_kg_m2: tuple[Vec, ...] | None = spec(
        None, doc="kg m^2 about the COM, 3x3 symmetric (alternative to inertia_kg_m2)")

    def __validate__(self, path: str) -> None:
        six, mat = self.inertia_kg_m2, self.inertia_matrix_kg_m2
        if six is not None and mat is not None:
            raise ConfigError(f"{path}.inertia_matrix_kg_m2",
                              "expected either inertia_kg_m2 or inertia_matrix_kg_m2, "
                              "found both")
        if six is None and mat is None:
            raise ConfigError(f"{path}.inertia_kg_m2",
                              "missing required key (or give inertia_matrix_kg_m2)")
        key = "inertia_kg_m2" if six is not None else "inertia_matrix_kg_m2"
        where = f"{path}.{key}"
        if mat is not None:
            if len(mat) != 3 or any(len(row) != 3 for row in mat):
                raise ConfigError(where, f"expected a 3x3 matrix, found rows of lengths "
                                         f"{[len(r) for r in mat]}")
            scale = max(abs(x) for row in mat for x in row) or 1.0
            for i in range(3):
                for j in range(i + 1, 3):
                    if abs(mat[i][j] - mat[j][i]) > 1e-9 * scale:
                        raise ConfigError(where, f"expected a symmetric matrix, found "
                                                 f"[{i}][{j}] = {mat[i][j]!r} but "
                                                 f"[{j}][{i}] = {mat[j][i]!r}")
        tensor = self.inertia_tensor
        for i in range(3):
            if tensor[i][i] < 0:
                raise ConfigError(where, f"expected non-negative moments of inertia, "
                                         f"found I{'xyz'[i]}{'xyz'[i]} = {tensor[i][i]!r}")
        eig = _sym_eigenvalues(tensor)
        scale = max(abs(e) for e in eig) or 1.0
        if eig[0] <= 1e-12 * scale or eig[0] <= 0.0:
            raise ConfigError(where, f"expected a positive-definite inertia tensor, found "
                                     f"principal moments {[float(f'{e:.6g}') for e in eig]}")
        # A real body's principal moments obey I1 + I2 >= I3 (they are sums of
        # second moments: Ixx = ∫(y²+z²)dm etc.); allow round-off of the input.
        if eig[0] + eig[1] < eig[2] * (1.0 - 1e-9):
            raise ConfigError(where, f"expected principal moments obeying the triangle "
                                     f"inequality I1 + I2 >= I3, found "
                                     f"{[float(f'{e:.6g}') for e in eig]}")

    @property
    def inertia_tensor(self) -> list[list[float]]:
        """3x3 inertia tensor about the COM (kg m^2), joint frame."""
        if self.inertia_matrix_kg_m2 is not None:
            return [list(row) for row in self.inertia_matrix_kg_m2]
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia_kg_m2
        return [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]


# The two-axis example gimbal's links, engineering estimates [E]: an aluminium
# yoke carrying the elevation motor (azimuth link) and a small camera payload
# (elevation link) with a few millimetres of residual mass imbalance.
DEFAULT_BODIES = (
    Body(mass_kg=0.35, com_m=(0.015, 0.0, 0.03),
         inertia_kg_m2=(6.0e-4, 5.0e-4, 4.0e-4, 0.0, 0.0, 0.0)),
    Body(mass_kg=0.25, com_m=(0.005, 0.0, 0.002),
         inertia_kg_m2=(1.5e-4, 2.5e-4, 2.5e-4, 0.0, 0.0, 0.0)),
)


@dataclass(frozen=True)
class Friction:
    """Joint friction, same on every axis.

    Load side (bearings, seals, cable wrap), torque at the joint:
        τ_f(v) = b·v + [τ_C + τ_S·exp(-(v/v_S)²)]·sgn(v)
    (viscous + Coulomb + optional Stribeck; Armstrong-Hélouvry 1991 form).
    Motor side: Coulomb torque k_t·I_0 from the data sheet no-load current
    (``hardware.motor.no_load_current_A``).  ``smooth`` replaces sgn(v) by
    tanh(v/width) so the plant is differentiable; ``width`` is in load rad/s
    (motor side: ratio × width).
    """

    viscous_Nm_s_per_rad: float = spec(1.0e-3, ge=0, doc="N m s/rad, load side")
    coulomb_Nm: float = spec(4.0e-3, ge=0, doc="N m, load side")
    stribeck_Nm: float = spec(0.0, ge=0, doc="N m, extra breakaway torque above Coulomb")
    stribeck_velocity_rad_s: float = spec(0.01, gt=0, doc="rad/s, Stribeck decay speed")
    smooth: bool = spec(False, doc="tanh instead of sign (for gradients)")
    smooth_width_rad_s: float = spec(1.0e-3, gt=0, doc="rad/s, tanh width at the load")


@dataclass(frozen=True)
class Backlash:
    """Contact between gear output and load when the free play is taken up.

    Dead zone of total width ``hardware.gearhead.backlash_deg``; in contact the
    torque is k·(δ ∓ b/2) + c·δ̇ (never pulling), δ = θ_motor/N − q.
    """

    stiffness_Nm_per_rad: float = spec(30.0, gt=0, doc="N m/rad, output torsional stiffness")
    damping_Nm_s_per_rad: float = spec(2.0e-3, ge=0, doc="N m s/rad, contact damping")


@dataclass(frozen=True)
class StructuralMode:
    """The first structural mode between the motor and the payload (and its gyro): a
    two-mass resonance of the rotor (reflected, N² J_m) against the payload's inertia
    about each joint axis at the zero pose, through the coupling of ``plant.backlash``.
    Present, it sets that coupling's stiffness and damping so the mode sits at
    ``frequency_hz`` with ``damping_ratio``: k = (2π f)² μ, c = 2 ζ √(k μ), μ the
    reduced inertia (components/plant_arrays.py)."""

    present: bool = spec(False)
    frequency_hz: float = spec(250.0, gt=0, le=20000.0)
    damping_ratio: float = spec(0.02, ge=0, le=2.0)


@dataclass(frozen=True)
class Cable:
    """The cable harness across each joint: a torsional spring about the power-on pose
    and a hysteresis torque (modelled as Coulomb-like friction, the large-motion limit
    of a Dahl model), per joint, load side."""

    stiffness_Nm_per_rad: float = spec(0.0, ge=0, le=1000.0)
    hysteresis_Nm: float = spec(0.0, ge=0, le=10.0)


@dataclass(frozen=True)
class BaseMotion:
    """Motion of the platform the gimbal sits on, base frame axes x, y, z.

    ``none``: a fixed base.  ``sinusoid``: ω_b,j(t) = amplitude_j · sin(2π f_j t).
    A profile name (``vehicle``, ``ship``, ``multirotor``, ``fixed_wing``: the shipped
    PSD tables, gimbal_jax/data/base_profiles/) or a profile .yaml path: angular rate
    and linear acceleration drawn per case from the PSDs (config/base_profile.py);
    linear acceleration acts through the bodies' mass imbalance (``com_m``).
    """

    kind: str = spec("none", doc="none, sinusoid, a shipped profile name or a profile .yaml")
    amplitude_deg_s: Vec = spec((0.0, 0.0, 0.0), length=3, ge=0, doc="deg/s per base axis")
    frequency_hz: Vec = spec((1.0, 1.0, 1.0), length=3, ge=0, doc="Hz per base axis")

    def __validate__(self, path: str) -> None:
        if self.kind != "sinusoid" and any(a != 0.0 for a in self.amplitude_deg_s):
            raise ConfigError(f"{path}.amplitude_deg_s",
                              f"expected zeros (kind is {self.kind!r}), found "
                              f"{list(self.amplitude_deg_s)}; set kind: sinusoid")
        if self.kind not in ("none", "sinusoid"):
            from .base_profile import load_profile
            load_profile(self.kind, f"{path}.kind")   # one error naming the key or file

    def psd_profile(self):
        """The PSD profile ``kind`` names (components/base_motion.Profile); None for
        ``none`` and ``sinusoid``."""
        if self.kind in ("none", "sinusoid"):
            return None
        from .base_profile import load_profile
        return load_profile(self.kind)[0]


@dataclass(frozen=True)
class Plant:
    """Physical plant beyond geometry and data sheet: bodies, losses, environment.

    ``bodies`` lists one rigid body per joint, outermost first; left out, the
    two-axis example's estimated bodies (:data:`DEFAULT_BODIES`) are used, which
    is only valid for a two-joint gimbal.
    """

    bodies: tuple[Body, ...] | None = spec(None, min_items=1,
                                           doc="one per joint, outermost first")
    friction: Friction = spec(Friction())
    backlash: Backlash = spec(Backlash())
    gravity_m_s2: Vec = spec((0.0, 0.0, -9.81), length=3, doc="m/s^2, base frame at t=0")
    base_motion: BaseMotion = spec(BaseMotion())
    structural_mode: StructuralMode = spec(StructuralMode())
    cable: Cable = spec(Cable())
    substeps: int = spec(10, ge=1, le=10000,
                         doc="integration sub-steps per control period")
    rigid_every: int | None = spec(None, ge=1, le=10000,
                                   doc="sub-steps per evaluation of the rigid-body terms "
                                       "M(q), h(q, q̇) and their q-derivatives (continued to "
                                       "first order in between); default: once per control "
                                       "period (= substeps); 1 = exact at every sub-step; "
                                       "must divide substeps")

    @property
    def rigid_every_resolved(self) -> int:
        return int(self.rigid_every or self.substeps)

    def __validate__(self, path: str) -> None:
        if self.rigid_every is not None and self.substeps % self.rigid_every:
            where = f"{path}.rigid_every" if path else "rigid_every"
            raise ConfigError(where, f"expected a divisor of substeps ({self.substeps}), "
                                     f"found {self.rigid_every}")

    def bodies_for(self, n_joints: int, path: str = "plant") -> tuple[Body, ...]:
        """The bodies for a chain of ``n_joints`` joints, or a ConfigError."""
        if self.bodies is None:
            if n_joints != len(DEFAULT_BODIES):
                raise ConfigError(f"{path}.bodies",
                                  f"missing required key for a {n_joints}-joint gimbal "
                                  f"(the defaults describe the two-axis example)")
            return DEFAULT_BODIES
        if len(self.bodies) != n_joints:
            raise ConfigError(f"{path}.bodies",
                              f"expected {n_joints} bodies (one per joint), "
                              f"found {len(self.bodies)}")
        return self.bodies
