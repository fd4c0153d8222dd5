"""Base-motion profiles: PSD tables of the platform's angular rate and linear acceleration.

A profile is a YAML file (the shipped ones in gimbal_jax/data/base_profiles/, or a user's
file named by path in ``plant.base_motion.kind``), checked like a config: one
:class:`ConfigError` naming the file and key.  Format::

    name: multirotor in hover
    source: "[E] ..."             # where the numbers come from (required)
    rate_psd:                      # one-sided, (rad/s)^2/Hz, per base axis
      frequency_hz: [0.1, ...]     # strictly increasing, > 0, at least 2
      x: [...]                     # >= 0, one per frequency; y and z likewise
    accel_psd:                     # one-sided, (m/s^2)^2/Hz (optional)
      frequency_hz: [...]
      x: [...]

The tables are interpolated log-log and synthesised per case
(components/base_motion.py, (B2)).
"""
from __future__ import annotations

import difflib
import functools
import os
from dataclasses import dataclass

import numpy as np

from .loader import read_yaml
from .schema import ConfigError, parse, spec

__all__ = ["PROFILE_DIR", "load_profile", "profile_names", "resolve_profile"]

#: the shipped profiles
PROFILE_DIR = os.path.join(os.path.dirname(os.path.dirname(__file__)), "data", "base_profiles")
#: the kinds of ``plant.base_motion`` that are not profiles
BUILTIN_KINDS = ("none", "sinusoid")


@dataclass(frozen=True)
class PsdTable:
    frequency_hz: tuple[float, ...] = spec(gt=0, increasing=True, min_items=2)
    x: tuple[float, ...] = spec(ge=0)
    y: tuple[float, ...] = spec(ge=0)
    z: tuple[float, ...] = spec(ge=0)

    def __validate__(self, path: str) -> None:
        m = len(self.frequency_hz)
        for axis in ("x", "y", "z"):
            if len(getattr(self, axis)) != m:
                raise ConfigError(f"{path}.{axis}", f"expected {m} values (one per "
                                  f"frequency_hz), found {len(getattr(self, axis))}")
        if self.frequency_hz[-1] > 5000.0:
            raise ConfigError(f"{path}.frequency_hz", f"expected frequencies up to 5000 Hz "
                              f"(a base motion, not acoustics), found {self.frequency_hz[-1]:g}")


@dataclass(frozen=True)
class ProfileFile:
    name: str = spec(doc="what the profile describes")
    source: str = spec(doc="where its numbers come from ([DS], [E] with reasoning …)")
    rate_psd: PsdTable | None = spec(None, doc="(rad/s)^2/Hz")
    accel_psd: PsdTable | None = spec(None, doc="(m/s^2)^2/Hz")

    def __validate__(self, path: str) -> None:
        if self.rate_psd is None and self.accel_psd is None:
            raise ConfigError(path or "profile", "expected rate_psd, accel_psd or both")


def profile_names() -> list[str]:
    """The shipped profiles' names (file stems), sorted."""
    return sorted(f[:-5] for f in os.listdir(PROFILE_DIR) if f.endswith(".yaml"))


def resolve_profile(kind: str, path: str = "plant.base_motion.kind") -> str:
    """The file of a profile named by ``kind`` (a shipped name or a YAML path), or one
    ConfigError at ``path`` saying what is accepted."""
    if kind in profile_names():
        return os.path.join(PROFILE_DIR, kind + ".yaml")
    if kind.endswith((".yaml", ".yml")):
        if not os.path.isfile(kind):
            raise ConfigError(path, f"base-motion profile file {kind!r} not found")
        return kind
    allowed = list(BUILTIN_KINDS) + profile_names()
    hint = difflib.get_close_matches(kind, allowed, n=1)
    extra = f" (did you mean {hint[0]!r}?)" if hint else ""
    raise ConfigError(path, f"unknown base motion {kind!r}{extra}; expected one of "
                            f"{', '.join(allowed)} or a profile .yaml file")


@functools.lru_cache(maxsize=32)
def _load(file: str, mtime: float):
    from ..components.base_motion import Profile

    data = read_yaml(file)
    try:
        pf = parse(ProfileFile, data)
    except ConfigError as e:
        raise e.with_file(file) from None

    def table(t):
        if t is None:
            return np.zeros(0), np.zeros((3, 0))
        return np.array(t.frequency_hz), np.array([t.x, t.y, t.z], dtype=np.float64)

    return Profile(pf.name, *table(pf.rate_psd), *table(pf.accel_psd)), pf.source


def load_profile(kind: str, path: str = "plant.base_motion.kind"):
    """(Profile, source) of a profile named by ``kind`` (shipped name or YAML path)."""
    file = resolve_profile(kind, path)
    try:
        return _load(os.path.abspath(file), os.path.getmtime(file))
    except ConfigError as e:   # name the config key and the profile file with its key
        where = f"{e.path}: " if e.path else ""
        raise ConfigError(path, f"profile {file}: {where}{e.detail}") from None
