"""``simulate --save DIR --trace-rate HZ``: per-run time traces an engineer can overlay.

``DIR/traces.csv`` holds one row per run and trace sample — the LOS error and the LOS
azimuth/elevation (base frame) the simulator keeps every ``SimSpec.trace_every`` control
steps (``RunMetrics.trace_deg``, ``los_azel_deg``) — with the run's index into
``DIR/runs.npz`` (the same arrays, one row per run), its scenario, trajectory and seed,
and the sample time.  Sample ``i`` (0-based) of a run is the state after control step
``(i + 1) · trace_every``, at ``t_s = (i + 1) · trace_every / control rate`` from the run's
start (the time axis of the sweep report's figures).  Units are in the column names.

NumPy and the standard library only (no JAX).
"""
from __future__ import annotations

import math

import numpy as np

from .. import limits
from .common import UserError

TRACE_FILE = "traces.csv"
COLUMNS = ("run", "scenario", "trajectory", "seed", "t_s", "los_error_deg", "los_az_deg",
           "los_el_deg")

#: sim.loop.SimSpec.trace_every's default (not imported: it loads JAX; tests/test_traces.py
#: checks the two agree)
DEFAULT_EVERY = 10

#: the help of ``simulate --trace-rate`` (also what ``--help`` says about formats)
HELP = ("Hz: with --save, also write DIR/traces.csv, one row per run and sample: "
        + ", ".join(COLUMNS) + " (t_s from the run's start; az/el of the LOS in the base "
        "frame), sampled at this rate (up to the control rate; the sample period, a whole "
        "number of control steps, must divide the IK period or be a multiple of it); "
        "runs.npz then holds the same traces (trace_deg, los_azel_deg) and their times "
        "(trace_t_s); every metric, the percentiles included (of every control step), is "
        "the same with or without it. CSV and NPZ only: a "
        "MATLAB .mat would need scipy, which gimbal_jax does not depend on (MATLAB reads "
        "the CSV with readtable). Default: no traces.csv; runs.npz keeps the traces every "
        f"{DEFAULT_EVERY} control steps (100 Hz at 1 kHz)")


def _rates_that_work(control_hz: float, ik_every: int, n_steps: int) -> str:
    fine = [control_hz / d for d in range(1, ik_every + 1) if ik_every % d == 0]
    ik_hz = control_hz / ik_every
    m_max = n_steps // ik_every          # at least one sample per run
    shown = [m for m in (2, 3, 4, 5, 10) if m <= m_max]
    text = ", ".join(f"{r:.4g}" for r in fine) + " Hz"
    if m_max == 2:
        text += f", or {ik_hz / 2:.4g} Hz"
    elif shown:
        text += (f", or {ik_hz:.4g}/m Hz for a whole m from 2 to {m_max} ("
                 + ", ".join(f"{ik_hz / m:.4g}" for m in shown)
                 + (", …)" if m_max > shown[-1] else ")"))
    return text


def trace_every(flag: str, rate_hz, control_hz: float, ik_every: int, n_steps: int) -> int:
    """Control steps between trace samples for ``rate_hz``: a whole number that divides
    ``ik_every`` or is a multiple of it (``SimSpec``'s rule), at most the run's steps;
    else one :class:`UserError` naming the flag and the rates that work."""
    ik_hz = control_hz / ik_every
    works = _rates_that_work(control_hz, ik_every, n_steps)
    why = (f"expected a rate whose sample period is a whole number of control steps "
           f"({control_hz:g} Hz) that divides the IK period ({ik_every} steps at "
           f"{ik_hz:g} Hz) or is a multiple of it, at least one sample per run: {works}")
    ok = (isinstance(rate_hz, (int, float)) and not isinstance(rate_hz, bool)
          and math.isfinite(rate_hz) and 0.0 < rate_hz <= control_hz)
    every = control_hz / rate_hz if ok else 0.0
    ok = ok and abs(every - round(every)) <= 1e-9 * max(1.0, every)
    k = int(round(every)) if ok else 0
    if not ok or (ik_every % k and k % ik_every) or k > n_steps:
        raise UserError(f"{flag} {rate_hz:g}: {why}" if isinstance(rate_hz, (int, float))
                        else f"{flag} {rate_hz!r}: {why}")
    return k


def check_rows(flag: str, n_runs: int, n_samples: int) -> None:
    """Rows of traces.csv against ``limits.MAX_TRACE_ROWS``, before anything runs."""
    rows = n_runs * n_samples
    if rows > limits.MAX_TRACE_ROWS:
        raise UserError(f"{flag}: {n_runs} runs × {n_samples} samples = {rows} trace rows, "
                        f"more than the maximum {limits.MAX_TRACE_ROWS} of one command; ask "
                        f"for a lower rate, fewer seeds or a shorter --duration")


def sample_times(n_samples: int, every: int, control_hz: float) -> np.ndarray:
    """(n_samples,) s: the time of each trace sample from the run's start."""
    return (np.arange(1, n_samples + 1, dtype=np.float64) * every) / control_hz


def write_csv(fh, trace_deg, los_azel_deg, t_s, scenario, trajectory, seed) -> None:
    """Write the CSV to the text file ``fh``: trace_deg (R, T), los_azel_deg (R, T, 2),
    t_s (T,), scenario/trajectory/seed (R,).  The traces with the digits that give
    their values back exactly (9 significant digits for float32, 17 under --x64), the
    times with 9."""
    wide = np.result_type(trace_deg, los_azel_deg).itemsize > 4
    g = "%.17g" if wide else "%.9g"
    tr = np.asarray(trace_deg, np.float64)
    azel = np.asarray(los_azel_deg, np.float64)
    t = np.asarray(t_s, np.float64)
    fh.write(",".join(COLUMNS) + "\n")
    for r in range(tr.shape[0]):
        block = np.column_stack([t, tr[r], azel[r, :, 0], azel[r, :, 1]])
        prefix = f"{r},{scenario[r]},{trajectory[r]},{int(seed[r])},"
        np.savetxt(fh, block, fmt=f"{prefix}%.9g,{g},{g},{g}")
