"""Hardware-loop log: append-only JSON lines, one flushed line per record (no JAX).

Non-finite numbers (a device sending NaN) are written as null.  A crash leaves a
readable log: every record is one complete line, and a torn last
line is skipped by :func:`read_log`.  Record types: ``header`` (configuration,
units), ``telemetry``, ``command``, ``event`` and a final ``summary``.
"""
from __future__ import annotations

import json
import math

__all__ = ["JsonLog", "LOG_FORMAT", "LOG_VERSION", "UNITS", "read_log", "rounded"]

LOG_FORMAT = "gimbal_jax.hil.log"
LOG_VERSION = 1
UNITS = {"t_host": "s (host monotonic clock since start)", "t_dev": "s (device clock)",
         "t_traj": "s (trajectory time)", "q": "rad", "qd": "rad/s", "gyro": "rad/s",
         "voltage": "V", "current": "A", "counts": "encoder counts", "err_deg": "deg",
         "compute_ms": "ms", "rtt_ms": "ms"}



class JsonLog:
    """Append-only JSON-lines log, one flushed line per record."""

    def __init__(self, path: str | None):
        self.path = path
        self.fh = open(path, "a", encoding="utf-8") if path else None
        self.records = 0

    def write(self, rec: dict) -> None:
        if self.fh is None:
            return
        try:
            line = json.dumps(rec, separators=(",", ":"), allow_nan=False)
        except ValueError:     # a NaN or inf from a misbehaving device: logged as null
            line = json.dumps(_finite(rec), separators=(",", ":"), allow_nan=False)
        self.fh.write(line + "\n")
        self.fh.flush()
        self.records += 1

    def close(self) -> None:
        if self.fh is not None:
            self.fh.close()
            self.fh = None


def _finite(x):
    """``x`` with every non-finite float replaced by None (JSON null)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def read_log(path: str) -> list[dict]:
    """The records of a log; a torn last line (crash mid-write) is skipped."""
    out = []
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return out



def rounded(a, k=7):
    """A list of floats rounded to k digits (what a log record holds)."""
    return [round(float(x), k) for x in a]
