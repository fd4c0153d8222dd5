"""Hardware-loop log: append-only JSON lines, one line per record (no JAX).

Every record but telemetry is flushed as it is written; telemetry lines (1-4 kHz) at least
every :data:`TELEMETRY_FLUSH_S` (and with the next other record), so a 4 kHz run does not
pay a write per frame.  Non-finite numbers (a device sending NaN) are written as null.  A
crash leaves a readable log: every record is one complete line, a torn last line is
skipped by :func:`read_log`, and a killed host loses at most the last
:data:`TELEMETRY_FLUSH_S` of telemetry.  Record types: ``header`` (configuration,
units), ``telemetry``, ``command``, ``event`` and a final ``summary``.
"""
from __future__ import annotations

import json
import math
import time

__all__ = ["JsonLog", "LOG_FORMAT", "LOG_VERSION", "TELEMETRY_FLUSH_S", "UNITS", "read_log",
           "rounded"]

LOG_FORMAT = "gimbal_jax.hil.log"
LOG_VERSION = 1
UNITS = {"t_host": "s (host monotonic clock since start)", "t_dev": "s (device clock)",
         "t_traj": "s (trajectory time)", "q": "rad", "qd": "rad/s", "gyro": "rad/s",
         "voltage": "V", "current": "A", "counts": "encoder counts", "err_deg": "deg",
         "compute_ms": "ms", "rtt_ms": "ms"}


#: s of telemetry lines a log holds back at most before it flushes them
TELEMETRY_FLUSH_S = 0.02


class JsonLog:
    """Append-only JSON-lines log, one line per record (flushed as the module says)."""

    def __init__(self, path: str | None):
        self.path = path
        self.fh = open(path, "a", encoding="utf-8") if path else None
        self.records = 0
        self._flushed = time.monotonic()

    def write(self, rec: dict) -> None:
        if self.fh is None:
            return
        try:
            line = json.dumps(rec, separators=(",", ":"), allow_nan=False)
        except ValueError:     # a NaN or inf from a misbehaving device: logged as null
            line = json.dumps(_finite(rec), separators=(",", ":"), allow_nan=False)
        self.fh.write(line + "\n")
        self.records += 1
        now = time.monotonic()
        if rec.get("type") != "telemetry" or now - self._flushed >= TELEMETRY_FLUSH_S:
            self.fh.flush()
            self._flushed = now

    def flush(self) -> None:
        if self.fh is not None:
            self.fh.flush()
            self._flushed = time.monotonic()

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
    if hasattr(a, "tolist") and getattr(a, "dtype", None) == "float64":
        a = a.tolist()                 # a float64 array: its Python floats in one call
        if isinstance(a, list):
            return [round(x, k) for x in a]
        a = [a]
    return [round(float(x), k) for x in a]
