"""Per-target solver status codes, shared by the JAX solvers and the NumPy runtime.

Failures are data (one int per lane, diffrax-style), so one bad target never
spoils a batch.  Codes are ordered by severity; a batch summary counts each.
"""
from __future__ import annotations

import enum


class Status(enum.IntEnum):
    OK = 0            #: solved to tolerance inside the joint limits
    CLAMPED = 1       #: the exact solution lies outside the limits; angles clamped
    NOT_CONVERGED = 2 #: iterative solver ran its budget without reaching tolerance
    SINGULAR = 3      #: target on the azimuth axis; previous azimuth kept
    UNREACHABLE = 4   #: target inside the offset circle / behind the camera
    INVALID = 5       #: non-finite target; previous (or clamped) angles returned


def status_names(codes) -> dict[str, int]:
    """Count of each status name in an iterable of codes (zero counts omitted)."""
    counts: dict[str, int] = {}
    for c in codes:
        name = Status(int(c)).name.lower()
        counts[name] = counts.get(name, 0) + 1
    return {s.name.lower(): counts[s.name.lower()] for s in Status if s.name.lower() in counts}
