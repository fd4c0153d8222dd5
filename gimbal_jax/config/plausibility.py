"""Units and plausibility: the checks run over every loaded config and every sweep value.

The schema (:mod:`.schema`) checks types and hard bounds; these rules check that the
numbers describe one physical machine in the units the keys name.  Each rule cites its
physical basis.  Two levels:

* **error** — a clear contradiction between values (k_t 1000× k_e: no motor has that).
  :func:`check_config` raises a one-line :class:`~.schema.ConfigError` naming the file
  and key (the CLI: exit status 2).  Errors cannot be silenced: fix the value.
* **warning** — a value outside what the kind of part can be (a 3.8 kg·m² rotor), the
  usual sign of a unit slip.  Issued as a :class:`PlausibilityWarning` naming the key
  and the likely slip (the CLI prints ``gimbal-jax: warning: …`` on stderr) and silenced
  per key by the config's ``checks: {ignore: [KEY, …]}`` (a section such as
  ``hardware.motor`` silences every key under it; ``gimbal.joints[*].limits_deg`` every
  joint).

A sweep's ``plant.*`` values (SI units) are mapped onto the config key they change and
go through the same rules (:func:`check_sweep_axes`).

Imports only the standard library at module level (the NumPy-only commands load
configs too).
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import re
import warnings
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator

from .schema import ConfigError, spec

__all__ = ["Checks", "Finding", "PlausibilityWarning", "RULES", "check_config",
           "check_sweep_axes", "findings", "known_keys"]


class PlausibilityWarning(UserWarning):
    """A config value that is implausible for its kind (a likely unit slip)."""


@dataclass(frozen=True)
class Finding:
    key: str        # config key path, e.g. hardware.motor.rotor_inertia_kg_m2
    level: str      # "error" or "warning"
    message: str    # what is wrong (and the likely slip, or ``hint``)
    rule: str = ""  # the rule's name
    hint: str = ""  # the likely slip, when kept apart (a sweep value replaces it)

    @property
    def text(self) -> str:
        return f"{self.message}; {self.hint}" if self.hint else self.message


_MOTOR = "hardware.motor."
#: SI factor of each unit a value is commonly written in by mistake: written = SI / factor
_INERTIA_UNITS = (("g·cm²", 1e-7), ("kg·cm²", 1e-4), ("g·mm²", 1e-9), ("kg·mm²", 1e-6),
                  ("oz·in²", 1.82900e-5))
_KT_UNITS = (("mN·m/A", 1e-3), ("N·cm/A", 1e-2), ("oz·in/A", 7.06155e-3))
_KE_UNITS = (("mV·s/rad", 1e-3), ("V/krpm (= mV/rpm)", 60.0 / (2 * math.pi * 1000)),
             ("V/rpm", 60.0 / (2 * math.pi)))

RULES: list[Callable] = []


def rule(*keys: str):
    """Register a rule: ``fn(cfg) -> iterable of Finding``; ``keys`` are the config keys it
    can name (``[*]`` for any index), which ``checks.ignore`` may list."""
    def deco(fn):
        fn.keys = keys
        RULES.append(fn)
        return fn
    return deco


def _g(x: float) -> str:
    return f"{x:.4g}"


def _near(x: float, target: float, tol: float = 0.15) -> bool:
    return target > 0 and x > 0 and abs(math.log(x / target)) <= math.log1p(tol)


def _tau_m(m) -> float:
    """Mechanical time constant R·J/(k_t·k_e), s."""
    return m.resistance_ohm * m.rotor_inertia_kg_m2 / (m.torque_constant_Nm_per_A
                                                        * m.back_emf_V_s_per_rad)


# --------------------------------------------------------------------------- motor

#: k_t / k_e beyond which the pair contradicts itself (no convention explains it)
KT_KE_ERROR = 3.0
#: within this, a data sheet's rounding; between it and KT_KE_ERROR a warning
#: (a BLDC quoted line-to-line against phase, a peak against an RMS value: √3, 2/√3)
KT_KE_WARN = 1.10
#: no-load speed V_nom / k_e of any DC or torque motor, rad/s (20 rpm … 290 000 rpm)
NO_LOAD_SPEED_RAD_S = (2.0, 3.0e4)


@rule(_MOTOR + "torque_constant_Nm_per_A", _MOTOR + "back_emf_V_s_per_rad")
def kt_equals_ke(cfg) -> Iterator[Finding]:
    """k_t = k_e in SI units.  Basis: the energy balance of an ideal DC machine — the
    mechanical power k_t·i·ω equals the electrical power e·i = k_e·ω·i, so the torque
    constant in N·m/A and the back-EMF constant in V·s/rad are one number (data sheets
    agree to their rounding, a few %)."""
    m = cfg.hardware.motor
    kt, ke = m.torque_constant_Nm_per_A, m.back_emf_V_s_per_rad
    r = kt / ke
    if abs(math.log(r)) <= math.log(KT_KE_WARN):
        return
    # which one is off: the one whose implied no-load speed V/k is impossible
    lo, hi = NO_LOAD_SPEED_RAD_S
    bad_t = not lo <= m.nominal_voltage_V / kt <= hi
    bad_e = not lo <= m.nominal_voltage_V / ke <= hi
    name_e = bad_e and not bad_t
    key = _MOTOR + ("back_emf_V_s_per_rad" if name_e else "torque_constant_Nm_per_A")
    hint = ""
    for unit, f in _KT_UNITS:   # kt written in `unit`: kt_written = kt_SI / f
        if _near(r, 1.0 / f):
            key, hint = (_MOTOR + "torque_constant_Nm_per_A",
                         f"; a value in {unit}? ({_g(kt)} {unit} = {_g(kt * f)} N·m/A)")
            break
    else:
        for unit, f in _KE_UNITS:
            if _near(r, f):
                key, hint = (_MOTOR + "back_emf_V_s_per_rad",
                             f"; a value in {unit}? ({_g(ke)} {unit} = {_g(ke * f)} V·s/rad)")
                break
    ratio = f"{_g(r)}×" if r >= 1 else f"1/{_g(1 / r)} of"
    msg = (f"torque_constant_Nm_per_A {_g(kt)} is {ratio} back_emf_V_s_per_rad {_g(ke)}; "
           f"in SI units they are one constant (k_t [N·m/A] = k_e [V·s/rad], the motor's "
           f"energy balance){hint or '; one of them is in another unit'}")
    if abs(math.log(r)) > math.log(KT_KE_ERROR):
        yield Finding(key, "error", msg, "kt_equals_ke")
    else:
        yield Finding(key, "warning", msg + " (a line-to-line vs phase or peak vs RMS "
                                            "convention differs by √3 or 2/√3)",
                      "kt_equals_ke")


@rule(_MOTOR + "back_emf_V_s_per_rad")
def no_load_speed(cfg) -> Iterator[Finding]:
    """No-load speed V_nom/k_e within 20 rpm … 290 000 rpm.  Basis: ω₀ = V/k_e is where
    the back-EMF meets the supply; torque motors run at tens of rpm, micromotors at
    10⁴–10⁵ rpm, nothing outside."""
    m = cfg.hardware.motor
    w0 = m.nominal_voltage_V / m.back_emf_V_s_per_rad
    lo, hi = NO_LOAD_SPEED_RAD_S
    if not lo <= w0 <= hi:
        yield Finding(_MOTOR + "back_emf_V_s_per_rad", "warning",
                      f"{_g(m.back_emf_V_s_per_rad)} V·s/rad gives a no-load speed V/k_e = "
                      f"{_g(w0)} rad/s ({_g(w0 * 60 / (2 * math.pi))} rpm) at "
                      f"nominal_voltage_V {_g(m.nominal_voltage_V)}, outside any motor's "
                      f"{lo:g}–{hi:g} rad/s; a value in mV·s/rad or V/krpm?",
                      "no_load_speed")


#: rotor inertias of motors that drive gimbals, kg·m²: a 6 mm micromotor (~4e-10) to a
#: frameless torque motor of a large turret (~1e-2)
ROTOR_INERTIA_KG_M2 = (1e-10, 0.1)
#: mechanical time constants of catalogue motors, s (micromotors and torque motors: 1–50 ms)
TAU_M_S = (1e-4, 1.0)
#: a stated τ_m: agreement within this factor, else a warning; beyond TAU_M_ERROR an error
TAU_M_WARN, TAU_M_ERROR = 1.3, 3.0
_STEEL_KG_M3 = 7850.0


def _inertia_hint(m, want_tau: float | None = None) -> str:
    """The unit slip that brings τ_m to a catalogue value (or to ``want_tau``)."""
    tau = _tau_m(m)
    best = None
    for unit, f in _INERTIA_UNITS:
        t = tau * f
        goal = want_tau if want_tau else 6e-3
        if (want_tau and _near(t, want_tau, TAU_M_WARN - 1)) or (
                not want_tau and TAU_M_S[0] * 10 <= t <= TAU_M_S[1] / 10):
            score = abs(math.log(t / goal))
            if best is None or score < best[0]:
                best = (score, unit, f, t)
    if best is None:
        return ""
    _, unit, f, t = best
    return (f"; a value in {unit}? ({_g(m.rotor_inertia_kg_m2)} {unit} = "
            f"{_g(m.rotor_inertia_kg_m2 * f)} kg·m², τ_m = R·J/(k_t·k_e) then "
            f"{_g(t * 1e3)} ms)")


@rule(_MOTOR + "rotor_inertia_kg_m2")
def rotor_inertia_range(cfg) -> Iterator[Finding]:
    """Rotor inertia within 1e-10 … 0.1 kg·m².  Basis: J of a solid steel rotor as long as
    it is wide is π·ρ·r⁵ — 1e-10 kg·m² is a 1 mm rotor (a 6 mm micromotor's), 0.1 kg·m²
    a 0.4 m one (the torque motor of a large turret); a 22 mm motor's is ~4e-7."""
    m = cfg.hardware.motor
    j = m.rotor_inertia_kg_m2
    lo, hi = ROTOR_INERTIA_KG_M2
    if lo <= j <= hi:
        return
    d = 2.0 * (j / (math.pi * _STEEL_KG_M3)) ** 0.2
    yield Finding(_MOTOR + "rotor_inertia_kg_m2", "warning",
                  f"{_g(j)} kg·m² is the inertia of a solid steel rotor {_g(d * 1e3)} mm "
                  f"across, outside the {lo:g}–{hi:g} kg·m² of motors that drive gimbals"
                  f"{_inertia_hint(m) or '; a value in another unit?'}",
                  "rotor_inertia_range")


@rule(_MOTOR + "mechanical_time_constant_s", _MOTOR + "rotor_inertia_kg_m2")
def mechanical_time_constant(cfg) -> Iterator[Finding]:
    """τ_m = R·J/(k_t·k_e): near the data sheet's stated value (when the config gives
    ``mechanical_time_constant_s``), else within 0.1 ms … 1 s.  Basis: the unloaded
    motor's speed follows a voltage step with this time constant (the electrical one
    neglected); catalogue motors have 1–50 ms."""
    m = cfg.hardware.motor
    tau = _tau_m(m)
    stated = getattr(m, "mechanical_time_constant_s", None)
    parts = (f"R·J/(k_t·k_e) = {_g(m.resistance_ohm)}·{_g(m.rotor_inertia_kg_m2)}/"
             f"({_g(m.torque_constant_Nm_per_A)}·{_g(m.back_emf_V_s_per_rad)}) = "
             f"{_g(tau * 1e3)} ms")
    if stated is not None:
        r = tau / stated
        if abs(math.log(r)) <= math.log(TAU_M_WARN):
            return
        hint = _inertia_hint(m, stated) or "; one of resistance_ohm, rotor_inertia_kg_m2, " \
                                           "torque_constant_Nm_per_A, back_emf_V_s_per_rad " \
                                           "is in another unit"
        key = _MOTOR + ("rotor_inertia_kg_m2" if "kg·m²" in hint else
                        "mechanical_time_constant_s")
        level = "error" if abs(math.log(r)) > math.log(TAU_M_ERROR) else "warning"
        yield Finding(key, level, f"{parts}, but mechanical_time_constant_s states "
                                  f"{_g(stated * 1e3)} ms{hint}", "mechanical_time_constant")
        return
    lo, hi = TAU_M_S
    if not lo <= tau <= hi:
        yield Finding(_MOTOR + "rotor_inertia_kg_m2", "warning",
                      f"{parts}, outside the {lo * 1e3:g} ms … {hi:g} s of motors"
                      f"{_inertia_hint(m) or '; a value in another unit?'}",
                      "mechanical_time_constant")


#: electrical time constants L/R of small DC and gimbal motors, s (10 µs … a few ms)
TAU_E_S = (1e-6, 0.05)


@rule(_MOTOR + "inductance_H")
def electrical_time_constant(cfg) -> Iterator[Finding]:
    """L/R within 1 µs … 50 ms.  Basis: the winding's electrical time constant; small DC
    motors have 10–500 µs (the 2232's 178 µH / 4.09 Ω = 44 µs), gimbal BLDCs ~0.1 ms."""
    m = cfg.hardware.motor
    tau = m.inductance_H / m.resistance_ohm
    lo, hi = TAU_E_S
    if lo <= tau <= hi:
        return
    hint = ""
    for unit, f in (("µH", 1e-6), ("mH", 1e-3)):
        if 1e-5 <= tau * f <= 5e-3:
            hint = f"; a value in {unit}? ({_g(m.inductance_H)} {unit} = " \
                   f"{_g(m.inductance_H * f)} H)"
            break
    yield Finding(_MOTOR + "inductance_H", "warning",
                  f"{_g(m.inductance_H)} H gives L/R = {_g(tau)} s, outside the "
                  f"{lo * 1e6:g} µs … {hi * 1e3:g} ms of motor windings"
                  f"{hint or '; a value in another unit?'}", "electrical_time_constant")


#: stated rated current against the thermal data's continuous current: above
#: RATED_WARN a warning, above RATED_ERROR an error; below RATED_LOW a warning
RATED_WARN, RATED_ERROR, RATED_LOW = 1.2, 10.0, 0.1


def thermal_current(cfg) -> float:
    """The continuous current the thermal data allow: the winding at its maximum
    temperature in steady state (eq. T6 of components/thermal.py, R hot-corrected)."""
    from ..components.thermal import rated_current
    m, hw = cfg.hardware.motor, cfg.hardware
    return float(rated_current(m.thermal_resistance_winding_housing_K_per_W,
                               m.thermal_resistance_housing_ambient_K_per_W,
                               m.resistance_ohm, m.max_winding_temperature_C,
                               hw.ambient_temperature_C))


@rule(_MOTOR + "rated_current_A")
def rated_current_vs_thermal(cfg) -> Iterator[Finding]:
    """Rated current no more than the thermal data allow.  Basis: in steady state the
    copper loss R_hot·I² through R_th1 + R_th2 raises the winding by
    I²·R_hot·(R_th1 + R_th2); at the continuous (rated) current that rise may not pass
    max_winding_temperature_C − ambient (a data sheet's rating is at or below it)."""
    m = cfg.hardware.motor
    i_th = thermal_current(cfg)
    r = m.rated_current_A / i_th
    what = (f"rated_current_A {_g(m.rated_current_A)} A is {_g(r)}× the {_g(i_th)} A the "
            f"thermal data allow continuously (winding at max_winding_temperature_C "
            f"{_g(m.max_winding_temperature_C)} °C with R_th1 + R_th2 = "
            f"{_g(m.thermal_resistance_winding_housing_K_per_W + m.thermal_resistance_housing_ambient_K_per_W)}"
            f" K/W)")
    hint = "; a value in mA?" if _near(r / 1000.0, 1.0, 1.0) else ""
    if r > RATED_ERROR:
        yield Finding(_MOTOR + "rated_current_A", "error", what + (hint or
                      "; the rated current or the thermal data are in another unit"),
                      "rated_current_vs_thermal")
    elif r > RATED_WARN:
        yield Finding(_MOTOR + "rated_current_A", "warning",
                      what + ": running at it overheats the winding", "rated_current_vs_thermal")
    elif r < RATED_LOW:
        yield Finding(_MOTOR + "rated_current_A", "warning",
                      what + ": far below it; a value in another unit, or thermal data of "
                             "another motor?", "rated_current_vs_thermal")


@rule(_MOTOR + "no_load_current_A")
def no_load_current(cfg) -> Iterator[Finding]:
    """No-load current below half the rated current.  Basis: I₀ is the current of the
    motor's own friction and iron losses, a few % of the rated current (the 2232: 18 mA
    of 0.64 A); the model turns it into a Coulomb torque k_t·I₀."""
    m = cfg.hardware.motor
    if m.no_load_current_A > 0.5 * m.rated_current_A:
        yield Finding(_MOTOR + "no_load_current_A", "warning",
                      f"{_g(m.no_load_current_A)} A is more than half the rated current "
                      f"{_g(m.rated_current_A)} A (friction torque k_t·I₀ = "
                      f"{_g(m.torque_constant_Nm_per_A * m.no_load_current_A)} N·m); "
                      f"a value in mA?", "no_load_current")


@rule(_MOTOR + "thermal_time_constant_winding_s")
def thermal_time_constants(cfg) -> Iterator[Finding]:
    """Winding time constant below the housing's.  Basis: the winding's small heat
    capacity heats through R_th1 in seconds, the housing's large one in minutes (the
    2232: 9 s and 500 s)."""
    m = cfg.hardware.motor
    if m.thermal_time_constant_winding_s > m.thermal_time_constant_housing_s:
        yield Finding(_MOTOR + "thermal_time_constant_winding_s", "warning",
                      f"{_g(m.thermal_time_constant_winding_s)} s is longer than "
                      f"thermal_time_constant_housing_s {_g(m.thermal_time_constant_housing_s)}"
                      f" s; the two swapped?", "thermal_time_constants")


# --------------------------------------------------------------------------- drive train

#: free play of gearheads, deg: planetary heads 0.2–3°, spur heads up to ~5°
BACKLASH_MAX_DEG = 10.0


@rule("hardware.gearhead.backlash_deg")
def backlash_range(cfg) -> Iterator[Finding]:
    """Backlash at most 10°.  Basis: a small planetary gearhead's free play is 0.2–3°
    (data sheets quote it in arcmin: ≤ 60′ = 1°); over 10° is a loose coupling, not a
    gearhead."""
    b = cfg.hardware.gearhead.backlash_deg
    if b > BACKLASH_MAX_DEG:
        yield Finding("hardware.gearhead.backlash_deg", "warning",
                      f"{_g(b)}° of free play is over {BACKLASH_MAX_DEG:g}°, more than any "
                      f"gearhead's", "backlash_range",
                      hint=f"a value in arcmin? ({_g(b)}′ = {_g(b / 60)}°)")


@rule("hardware.gearhead.ratio")
def gear_ratio(cfg) -> Iterator[Finding]:
    """Ratio at least 1.  Basis: ``ratio`` is motor turns per load turn; a gimbal's
    gearhead reduces speed (14:1 is 14, not 1/14)."""
    n = cfg.hardware.gearhead.ratio
    if n < 1.0:
        yield Finding("hardware.gearhead.ratio", "warning",
                      f"{_g(n)} is below 1: ratio is motor turns per load turn (a 1:{_g(1 / n)}"
                      f" reduction is written {_g(1 / n)})", "gear_ratio")


@rule("plant.friction.coulomb_Nm")
def friction_vs_stall(cfg) -> Iterator[Finding]:
    """Load friction below the drive's stall torque at the load.  Basis: the most torque
    the drive delivers at standstill is N·η·k_t·min(V_supply/R, I_limit); friction above
    it (with the Stribeck breakaway) keeps the joint stuck — the usual mN·m-as-N·m slip."""
    hw, fr = cfg.hardware, cfg.plant.friction
    m, g = hw.motor, hw.gearhead
    if g.ratio < 1.0:
        return   # gear_ratio names that slip; the stall torque would follow from it
    stall = g.ratio * g.efficiency * m.torque_constant_Nm_per_A * min(
        hw.driver.supply_V / m.resistance_ohm, hw.driver.current_limit_A)
    f = fr.coulomb_Nm + fr.stribeck_Nm
    if f >= stall:
        yield Finding("plant.friction.coulomb_Nm", "warning",
                      f"friction {_g(f)} N·m (Coulomb + Stribeck) is at least the drive's "
                      f"stall torque at the load, {_g(stall)} N·m (N·η·k_t·min(V/R, I_limit)):"
                      f" the joint cannot move; a value in mN·m?", "friction_vs_stall")


# --------------------------------------------------------------------------- geometry, bodies

#: an axis' travel: every |limit| within π·1.01 and one at least this large looks like
#: radians in a degree key
RADIAN_LIMIT = math.pi * 1.01
RADIAN_LIMIT_MIN = 0.5


@rule("gimbal.joints[*].limits_deg")
def limits_in_radians(cfg) -> Iterator[Finding]:
    """Joint limits not all within ±π.  Basis: a gimbal axis travels tens to hundreds of
    degrees (the paper's ±170°, −45…90°); limits that all fit ±π·1.01 (±3.17), with
    values like π/4, π/2, π, are radians typed into the ``limits_deg`` keys."""
    lims = [v for j in cfg.gimbal.joints for v in j.limits_deg]
    if all(abs(v) <= RADIAN_LIMIT for v in lims) and max(abs(v) for v in lims) >= RADIAN_LIMIT_MIN:
        shown = "; ".join(f"{j.name} [{_g(j.limits_deg[0])}, {_g(j.limits_deg[1])}] rad = "
                          f"[{_g(math.degrees(j.limits_deg[0]))}, "
                          f"{_g(math.degrees(j.limits_deg[1]))}]°" for j in cfg.gimbal.joints)
        yield Finding("gimbal.joints[*].limits_deg", "warning",
                      f"every joint limit is within ±π ({RADIAN_LIMIT:.3g}): radians typed "
                      f"into degree keys? ({shown})", "limits_in_radians")


#: a link's radius of gyration sqrt(I_max/m), m: a 5 mm part to a 5 m turret
GYRATION_M = (2e-3, 2.0)
#: a length within a gimbal (joint offsets, camera offset, centre of mass), m
LENGTH_MAX_M = 2.0


def _body_key(cfg, i: int) -> str:
    b = cfg.plant.bodies[i]
    return f"plant.bodies[{i}]." + ("inertia_kg_m2" if b.inertia_kg_m2 is not None
                                    else "inertia_matrix_kg_m2")


@rule("plant.bodies[*].inertia_kg_m2", "plant.bodies[*].inertia_matrix_kg_m2",
      "plant.bodies[*].mass_kg")
def body_gyration(cfg) -> Iterator[Finding]:
    """A link's radius of gyration k = √(I_max/m) within 2 mm … 2 m.  Basis: I = m·k²
    with k about a third of the body's size (a box of side a: k = a/√6); a gimbal's links
    are millimetres to metres across, so a k of kilometres (I in g·cm²) or of microns
    (mass in grams) is a unit slip."""
    if cfg.plant.bodies is None:
        return
    lo, hi = GYRATION_M
    for i, b in enumerate(cfg.plant.bodies):
        i_max = max(b.inertia_tensor[k][k] for k in range(3))
        k = math.sqrt(i_max / b.mass_kg)
        if lo <= k <= hi:
            continue
        if k > hi:
            hints = [f"{u}? (×{f:g} gives k = {_g(k * math.sqrt(f) * 1e3)} mm)"
                     for u, f in _INERTIA_UNITS[:3] if lo <= k * math.sqrt(f) <= hi]
            yield Finding(_body_key(cfg, i), "warning",
                          f"radius of gyration √(I/m) = {_g(k)} m for {_g(b.mass_kg)} kg: "
                          f"a body {_g(k * 2.45)} m across; inertia in "
                          + (" or ".join(hints) if hints else "another unit?"), "body_gyration")
        else:
            k_g = k * math.sqrt(1000.0)
            yield Finding(f"plant.bodies[{i}].mass_kg", "warning",
                          f"radius of gyration √(I/m) = {_g(k * 1e3)} mm for {_g(b.mass_kg)} "
                          f"kg: a body {_g(k * 2.45e3)} mm across"
                          + (f"; mass in grams? ({_g(b.mass_kg)} g = {_g(b.mass_kg / 1000)} kg "
                             f"gives k = {_g(k_g * 1e3)} mm)" if lo <= k_g <= hi
                             else "; mass or inertia in another unit?"), "body_gyration")


@rule("gimbal.joints[*].origin", "gimbal.camera.origin", "plant.bodies[*].com_m")
def lengths_in_metres(cfg) -> Iterator[Finding]:
    """Offsets inside the gimbal at most 2 m.  Basis: joint offsets, the camera's offset
    and a link's centre of mass lie within the gimbal, centimetres to a metre; 30 for a
    30 mm offset is a millimetre slip.  (The first joint's origin, the mounting point in
    the base frame, may be far: not checked.)"""
    vecs = [(f"gimbal.joints[{i}].origin", j.origin)
            for i, j in enumerate(cfg.gimbal.joints) if i > 0]
    vecs.append(("gimbal.camera.origin", cfg.gimbal.camera.origin))
    for i, b in enumerate(cfg.plant.bodies or ()):
        vecs.append((f"plant.bodies[{i}].com_m", b.com_m))
    for key, v in vecs:
        n = math.sqrt(sum(x * x for x in v))
        if n > LENGTH_MAX_M:
            yield Finding(key, "warning",
                          f"{[float(_g(x)) for x in v]} is {_g(n)} m from its joint, more "
                          f"than the {LENGTH_MAX_M:g} m a gimbal spans; a value in mm? "
                          f"({[float(_g(x / 1000)) for x in v]} m)", "lengths_in_metres")


@rule("plant.gravity_m_s2")
def gravity(cfg) -> Iterator[Finding]:
    """|g| zero or 1.5 … 30 m/s².  Basis: standard gravity is 9.81 m/s² (the Moon 1.6,
    a 3 g test 29); 1 is gravity written in g, 9810 in mm/s²."""
    g = math.sqrt(sum(x * x for x in cfg.plant.gravity_m_s2))
    if g != 0.0 and not 1.5 <= g <= 30.0:
        yield Finding("plant.gravity_m_s2", "warning",
                      f"|g| = {_g(g)} m/s² (standard gravity 9.81); a value in "
                      f"{'g' if g < 1.5 else 'mm/s²'}?", "gravity")


# --------------------------------------------------------------------------- the layer

def known_keys() -> list[str]:
    """Every key a rule can name (``[*]`` for an index): what ``checks.ignore`` lists."""
    return sorted({k for r in RULES for k in r.keys} | set(SWEEP_KEYS))


_INDEX = re.compile(r"\[\d+\]")


def _norm(key: str) -> str:
    return _INDEX.sub("[*]", key)


def _is_prefix(prefix: str, key: str) -> bool:
    return key == prefix or key.startswith(prefix + ".") or key.startswith(prefix + "[")


def ignored(key: str, ignore: Iterable[str]) -> bool:
    """Is a finding on ``key`` silenced by ``ignore`` (keys or sections, ``[*]`` any index)?"""
    for entry in ignore:
        if _is_prefix(entry, key) or _is_prefix(_norm(entry), _norm(key)):
            return True
    return False


@dataclass(frozen=True)
class Checks:
    """The ``checks:`` section: ``ignore`` lists the keys (or sections) whose plausibility
    warnings are silenced, e.g. ``[hardware.motor.rotor_inertia_kg_m2]``."""

    ignore: tuple[str, ...] = spec((), doc="config keys or sections: warnings silenced")

    def __validate__(self, path: str) -> None:
        keys = known_keys()
        for i, entry in enumerate(self.ignore):
            e = _norm(entry)
            if not any(_is_prefix(e, k) for k in keys):
                hint = difflib.get_close_matches(e, keys, n=1)
                extra = f" (did you mean {hint[0]!r}?)" if hint else ""
                where = f"{path}.ignore[{i}]" if path else f"ignore[{i}]"
                raise ConfigError(where, f"{entry!r} names no checked key{extra}; the checked "
                                         f"keys are listed in README.md (Units and "
                                         f"plausibility)")


def findings(cfg) -> list[Finding]:
    """Every finding of every rule on ``cfg`` (a loaded :class:`~.root.Config`), errors
    first, one per key (the first rule's)."""
    every = sorted((f for r in RULES for f in r(cfg)), key=lambda f: f.level != "error")
    out, seen = [], set()
    for f in every:   # stable: errors first, then each key's first rule
        if f.key not in seen:
            seen.add(f.key)
            out.append(f)
    return out


def _silence_hint(key: str) -> str:
    return f" (to silence: checks: {{ignore: [{key}]}})"


def check_config(cfg, file: str | None = None) -> list[Finding]:
    """Run every rule: the first error raises a one-line :class:`ConfigError` (file, key);
    each warning not silenced by ``cfg.checks.ignore`` is issued as a
    :class:`PlausibilityWarning`.  Returns the warnings shown."""
    found = findings(cfg)
    for f in found:
        if f.level == "error":
            raise ConfigError(f.key, f.text, file=file)
    shown = [f for f in found if not ignored(f.key, cfg.checks.ignore)]
    where = f"{file}: " if file else ""
    for f in shown:
        warnings.warn(PlausibilityWarning(f"{where}{f.key}: {f.text}{_silence_hint(f.key)}"),
                      stacklevel=2)
    return shown


# --------------------------------------------------------------------------- sweep values

def _set(obj, path: list[str], value):
    if len(path) == 1:
        return dataclasses.replace(obj, **{path[0]: value})
    return dataclasses.replace(obj, **{path[0]: _set(getattr(obj, path[0]), path[1:], value)})


#: sweep ``plant.X`` (SI, PlantModel's field) → (config key, SI value → config value)
SWEEP_KEYS: dict[str, tuple[str, Callable[[float], Any]]] = {
    "plant.backlash_width": ("hardware.gearhead.backlash_deg", math.degrees),
    "plant.gear_ratio": ("hardware.gearhead.ratio", float),
    "plant.rotor_inertia": (_MOTOR + "rotor_inertia_kg_m2", float),
    "plant.torque_constant": (_MOTOR + "torque_constant_Nm_per_A", float),
    "plant.back_emf": (_MOTOR + "back_emf_V_s_per_rad", float),
    "plant.resistance": (_MOTOR + "resistance_ohm", float),
    "plant.inductance": (_MOTOR + "inductance_H", float),
    "plant.rated_current": (_MOTOR + "rated_current_A", float),
    "plant.coulomb": ("plant.friction.coulomb_Nm", float),
    "plant.stribeck": ("plant.friction.stribeck_Nm", float),
    "plant.supply_voltage": ("hardware.driver.supply_V", float),
    "plant.current_limit": ("hardware.driver.current_limit_A", float),
}
_SWEEP_UNITS = {"plant.backlash_width": "rad", "plant.rotor_inertia": "kg·m²",
                "plant.torque_constant": "N·m/A", "plant.back_emf": "V·s/rad",
                "plant.resistance": "Ω", "plant.inductance": "H", "plant.rated_current": "A",
                "plant.coulomb": "N·m", "plant.stribeck": "N·m", "plant.supply_voltage": "V",
                "plant.current_limit": "A", "plant.gear_ratio": ""}
#: what a sweep value probably meant, by parameter
_SWEEP_HINTS = {"plant.backlash_width":
                lambda v: f"meant {_g(v)}°? that is {_g(math.radians(v))} rad"}
#: most value combinations of the plant axes checked together (beyond: each value alone)
MAX_SWEEP_COMBOS = 4096


def _sweep_key(param: str, cfg):
    """(config key, conversion) of a sweep axis: a ``plant.X`` of :data:`SWEEP_KEYS`, or an
    axis written as the config key of a number itself (``hardware.gearhead.backlash_deg``);
    None for any other axis."""
    if param in SWEEP_KEYS:
        return SWEEP_KEYS[param]
    node = cfg
    for p in param.split("."):
        if not dataclasses.is_dataclass(node) or p not in {f.name for f in
                                                           dataclasses.fields(node)}:
            return None
        node = getattr(node, p)
    return (param, float) if isinstance(node, float) else None


def _num(v) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else 0.0


def check_sweep_axes(axes, mode: str, cfg, file: str | None = None) -> list[str]:
    """The config rules over a sweep's ``plant.*`` values: each combination of the plant
    axes' values is set into the base config ``cfg`` (through :data:`SWEEP_KEYS`, SI →
    the config's units) and checked; a finding the base config does not have already is
    an error (ConfigError naming ``axes[i].values[j]``) or a warning
    (:class:`PlausibilityWarning`; ``cfg.checks.ignore`` silences it by the config key or
    the sweep's ``plant.X``).  ``axes``: objects with ``param`` and ``points()``."""
    import itertools

    plant = [(i, ax.param, list(enumerate(ax.points()))) for i, ax in enumerate(axes)
             if _sweep_key(ax.param, cfg)]
    if not plant:
        return []
    if sum(len(p) for _, _, p in plant) > MAX_SWEEP_COMBOS:   # a long axis: its extremes
        mode = "alone"
        plant = [(i, param, p if len(p) <= 2 else [min(p, key=lambda jv: _num(jv[1])),
                                                   max(p, key=lambda jv: _num(jv[1]))])
                 for i, param, p in plant]
    base = {(f.key, f.message) for f in findings(cfg)}
    if mode == "zip":
        n = min(len(p) for _, _, p in plant)
        combos = [tuple(p[c] for _, _, p in plant) for c in range(n)]
    elif mode != "alone" and math.prod(len(p) for _, _, p in plant) <= MAX_SWEEP_COMBOS:
        combos = list(itertools.product(*[p for _, _, p in plant]))
    else:   # each value alone, the other axes at the base config's value
        combos = [tuple(jv if a == b else (None, None) for b in range(len(plant)))
                  for a, (_, _, p) in enumerate(plant) for jv in p]
    shown, out = set(), []
    for combo in combos:
        c = cfg
        what = []
        for (i, param, _), (j, v) in zip(plant, combo):
            if j is None:
                continue
            key, conv = _sweep_key(param, cfg)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                continue   # the sweep's own validation reports it
            try:
                c = _set(c, key.split("."), conv(float(v)))
            except (TypeError, ValueError):
                continue
            unit = _SWEEP_UNITS.get(param, "")
            conv_txt = "" if conv is float else f": {key.rsplit('.', 1)[1]} {_g(conv(float(v)))}"
            hint = _SWEEP_HINTS.get(param, lambda v: "")(float(v))
            units = f" (SI units{conv_txt})" if param in SWEEP_KEYS else ""
            what.append((i, j, param, key, f"{param} = {_g(float(v))}"
                         f"{' ' + unit if unit else ''}{units}", hint))
        if not what or c.hardware.motor.back_emf_V_s_per_rad <= 0 \
                or c.hardware.motor.torque_constant_Nm_per_A <= 0 \
                or c.hardware.motor.resistance_ohm <= 0 or c.hardware.motor.rated_current_A <= 0 \
                or c.hardware.motor.rotor_inertia_kg_m2 <= 0 or c.hardware.gearhead.ratio <= 0:
            continue   # a non-positive constant: not a unit question
        try:
            found = findings(c)
        except (ValueError, ZeroDivisionError, OverflowError):
            continue
        for f in found:
            if (f.key, f.message) in base or (f.key, f.message) in shown:
                continue
            # the axis whose key the finding names, else the first plant axis
            i, j, param, key, txt, hint = next((w for w in what if w[3] == f.key), what[0])
            if f.level != "error" and (ignored(f.key, cfg.checks.ignore)
                                       or ignored(param, cfg.checks.ignore)):
                continue
            shown.add((f.key, f.message))
            body = f"{f.message}; {hint}" if hint and key == f.key else f.text
            msg = f"{txt}: {f.key}: {body}"
            if f.level == "error":
                raise ConfigError(f"axes[{i}].values[{j}]", msg, file=file)
            where = f"{file}: " if file else ""
            text = (f"{where}axes[{i}].values[{j}]: {msg} (to silence: the base config's "
                    f"checks: {{ignore: [{param}]}})")
            warnings.warn(PlausibilityWarning(text), stacklevel=2)
            out.append(text)
    return out
