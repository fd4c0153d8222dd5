"""Sections a config file leaves out: which defaults it took, said in one line, and the
refusal where a default cannot stand for the user's gimbal.

``load_config`` records, on the loaded :class:`~.root.Config`, the sections its file did
not write (:func:`defaults_taken`).  The commands that use them say so in one line
(:func:`defaults_note`); a gimbal-only file stays a complete config.  The one section
without a sound default is ``plant.bodies`` for a gimbal that is not the two-axis
example's build: the default bodies are that example's yoke and camera, placed in its
joint frames (:func:`check_sound_defaults` refuses it).

Imports only the standard library.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

from .schema import ConfigError

#: the sections a note covers, outermost first (a parent left out covers its children)
SECTIONS = ("gimbal.camera", "hardware", "hardware.motor", "hardware.gearhead",
            "hardware.encoder", "hardware.driver", "plant", "plant.bodies",
            "plant.friction", "plant.backlash", "controller")

_ATTR = "_defaults_taken"


def omitted(data: Any) -> tuple[str, ...]:
    """The :data:`SECTIONS` a parsed YAML mapping does not write (a parent left out
    stands for its children)."""
    out: list[str] = []
    for path in SECTIONS:
        if any(path.startswith(o + ".") for o in out):
            continue
        node = data
        for p in path.split("."):
            if not isinstance(node, Mapping) or node.get(p) is None:
                out.append(path)
                break
            node = node[p]
    return tuple(out)


def record(cfg, data: Any) -> None:
    """Remember on ``cfg`` which sections its file left out (not a dataclass field:
    equality, ``to_dict`` and hashes are unchanged)."""
    object.__setattr__(cfg, _ATTR, omitted(data))


def defaults_taken(cfg) -> tuple[str, ...]:
    """The sections ``cfg``'s file left out (empty for a config not from ``load_config``)."""
    return getattr(cfg, _ATTR, ())


def describe(path: str) -> str:
    """What the default of a section is, from the defaults themselves."""
    from .controller import Controller
    from .gimbal import Camera
    from .hardware import Hardware
    from .plant import DEFAULT_BODIES, Plant

    hw, pl = Hardware(), Plant()
    m, g, e, d = hw.motor, hw.gearhead, hw.encoder, hw.driver
    motor = f"{m.model} data sheet"
    gear = f"{g.ratio:g}:1 gearhead, {g.backlash_deg:g}° backlash"
    enc = f"{e.cpr}-CPR encoder on the {e.side}"
    drv = f"{d.supply_V:g} V, {d.current_limit_A:g} A driver"
    bodies = "the two-axis example's yoke and camera, " + " and ".join(
        f"{b.mass_kg:g} kg" for b in DEFAULT_BODIES)
    cam = Camera()
    return {
        "gimbal.camera": f"at the last joint's origin, line of sight {list(cam.los)}",
        "hardware": f"the paper's: {m.model}, {gear}, {enc}, {drv}, "
                    f"{hw.control_rate_hz:g} Hz",
        "hardware.motor": motor,
        "hardware.gearhead": gear,
        "hardware.encoder": enc,
        "hardware.driver": drv,
        "plant": f"{bodies}; the example's friction and gear stiffness; fixed base",
        "plant.bodies": bodies,
        "plant.friction": f"Coulomb {pl.friction.coulomb_Nm:g} N·m, viscous "
                          f"{pl.friction.viscous_Nm_s_per_rad:g} N·m·s/rad",
        "plant.backlash": f"stiffness {pl.backlash.stiffness_Nm_per_rad:g} N·m/rad",
        "controller": f"{Controller().kind}, default gains, setpoint held between IK "
                      f"updates",
    }[path]


def defaults_note(cfg, file: str | None = None, uses=("gimbal", "hardware", "plant",
                                                      "controller")) -> str | None:
    """One line naming the sections ``cfg``'s file left out that a command using the
    sections ``uses`` takes from the defaults, and what those are; None when none."""
    taken = [p for p in defaults_taken(cfg) if p.split(".", 1)[0] in uses]
    if not taken:
        return None
    where = f"{file}: " if file else ""
    return (f"{where}not written, defaults taken: "
            + "; ".join(f"{p} ({describe(p)})" for p in taken))


#: how far a gimbal may be from the two-axis example and still take its default bodies
#: (misaligned.yaml, with its 2° axis and 1 cm offset, is the example's build)
EXAMPLE_AXIS_DEG, EXAMPLE_ORIGIN_M = 5.0, 0.02


def _example_mismatch(gimbal) -> str | None:
    from .plant import DEFAULT_BODIES

    ex_axes = ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0))
    ex_origins = ((0.0, 0.0, 0.0), (0.03, 0.0, 0.05))
    if gimbal.n_joints != len(DEFAULT_BODIES):
        return f"it has {gimbal.n_joints} joints, the example 2"
    for i, (j, a, o) in enumerate(zip(gimbal.joints, ex_axes, ex_origins)):
        cos = max(-1.0, min(1.0, sum(x * y for x, y in zip(j.axis, a))))
        ang = math.degrees(math.acos(cos))
        if ang > EXAMPLE_AXIS_DEG:
            return (f"joint {i} ({j.name}) turns about {list(j.axis)}, {ang:.0f}° from the "
                    f"example's {list(a)}")
        dist = math.dist(j.origin, o)
        if dist > EXAMPLE_ORIGIN_M:
            return (f"joint {i} ({j.name}) sits at {list(j.origin)}, {dist * 100:.0f} cm from "
                    f"the example's {list(o)}")
    return None


def check_sound_defaults(cfg, file: str | None = None) -> None:
    """Refuse a default without sound meaning for this gimbal: ``plant.bodies`` left out
    on a gimbal other than the two-axis example's build.  A one-line ConfigError."""
    if cfg.plant.bodies is not None:
        return
    why = _example_mismatch(cfg.gimbal)
    if why:
        raise ConfigError("plant.bodies",
                          f"missing: the default bodies are the two-axis example's yoke and "
                          f"camera in its joint frames, and this gimbal is another ({why}); "
                          f"write plant.bodies, one {{mass_kg, com_m, inertia_kg_m2}} per "
                          f"joint, outermost first", file=file)
