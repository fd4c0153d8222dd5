"""Per-run time traces an engineer can overlay: the simulator's and a hardware log's.

``simulate --save DIR --trace-rate HZ`` writes ``DIR/traces.csv`` (and, by
``--trace-format``, ``traces.npz`` / ``traces.mat``): one row per run and trace sample
with the run's index into ``DIR/runs.npz``, its scenario, trajectory and seed, the
sample time and the signals of :data:`QUANTITIES` (``sim.loop.TraceSignals`` and the LOS
traces ``RunMetrics.trace_deg`` / ``los_azel_deg``).  Sample ``i`` (0-based) of a run is
the state after control step ``(i + 1) · trace_every``, at ``t_s = (i + 1) · trace_every
/ control rate`` from the run's start (the time axis of the sweep report's figures).

``report LOG --csv OUT`` writes a hardware-loop log's tracking telemetry
(``hil.report.telemetry_traces``) in the same format: ``t_s`` the trajectory time and
the columns the log has, under the same names (:func:`columns`), so the two files
overlay column by column.  Units are in the column names.

NumPy and the standard library only (no JAX; scipy, for .mat, imported when asked for).
"""
from __future__ import annotations

import math
import os
import re

import numpy as np

from .. import limits
from . import common
from .common import UserError

TRACE_FILE = "traces.csv"
FORMATS = ("csv", "npz", "mat")
#: the leading columns of the simulator's file (one row per run and sample)
RUN_COLUMNS = ("run", "scenario", "trajectory", "seed")

#: (key, per joint, unit, what) in the column order; a column is ``{key}_{joint}_{unit}``
#: per joint, else ``{key}_{unit}``.  ``sim``: only the simulator has it.
QUANTITIES = (
    ("q", True, "rad", "the true load angle (sim)"),
    ("q_enc", True, "rad", "the motor encoder's reading of the load angle"),
    ("q_cmd", True, "rad", "the reference angle the joint controller tracks"),
    ("qd", True, "rad_s", "the true joint rate (sim)"),
    ("gyro", True, "rad_s", "the payload gyro's reading as joint rates (where there is "
                            "one)"),
    ("v", True, "V", "the commanded motor voltage"),
    ("i", True, "A", "the mean motor current over the control period"),
    ("tau_dist", True, "Nm", "the scenario's disturbance torque (sim)"),
    ("los_error", False, "deg", "the true LOS error (sim)"),
    ("los_error_enc", False, "deg", "the LOS error as the encoders see it"),
    ("los_az", False, "deg", "the LOS azimuth in the base frame (sim)"),
    ("los_el", False, "deg", "the LOS elevation in the base frame (sim)"),
)
_KEYS = tuple(q[0] for q in QUANTITIES)

#: sim.loop.SimSpec.trace_every's default (not imported: it loads JAX; tests/test_traces.py
#: checks the two agree)
DEFAULT_EVERY = 10

#: the columns in words (``--help`` of simulate and report)
COLUMNS_HELP = ("t_s, then per joint (config name J) q_J_rad, q_enc_J_rad, q_cmd_J_rad, "
                "qd_J_rad_s, gyro_J_rad_s (with a gyro), v_J_V, i_J_A, tau_dist_J_Nm, then "
                "los_error_deg, los_error_enc_deg, los_az_deg, los_el_deg")

#: the help of ``simulate --trace-rate``
HELP = ("Hz: with --save, also write DIR/traces.csv (--trace-format: also or instead "
        "traces.npz, traces.mat), one row per run and sample: "
        + ", ".join(RUN_COLUMNS) + ", " + COLUMNS_HELP + " (t_s from the run's start; q "
        "the true load angle, q_enc the motor encoder's reading, q_cmd the reference the "
        "controller tracked, qd the true joint rate, gyro the gyro's reading as joint "
        "rates, v the commanded voltage, i the mean current over the control period, "
        "tau_dist the scenario's disturbance torque; los_error the true LOS error, "
        "los_error_enc as the encoders see it; az/el of the LOS in the base frame), "
        "sampled at this rate (up to the control rate; the sample period, a whole "
        "number of control steps, must divide the IK period or be a multiple of it); "
        "runs.npz then holds the LOS traces (trace_deg, los_azel_deg) at that rate and "
        "their times (trace_t_s); every metric, the percentiles included (of every "
        "control step), is the same with or without it. About 0.23 kB of CSV per row "
        "with two joints (0.26 kB with a gyro). Default: no traces file; runs.npz keeps "
        f"the LOS traces every {DEFAULT_EVERY} control steps (100 Hz at 1 kHz)")

FORMAT_HELP = ("with --trace-rate: the traces' formats, a comma list of csv (DIR/traces.csv, "
               "units in the header), npz (DIR/traces.npz: one array per column, (runs, "
               "samples), t_s (samples,), and run, scenario, trajectory, seed (runs,)) and "
               "mat (DIR/traces.mat, the same arrays for MATLAB's load; needs scipy). "
               "Default: csv")


def joint_labels(names) -> list[str]:
    """The joints' labels in the column names: the config's names when every one is a
    MATLAB-safe identifier (a letter, then letters, digits, _; at most 40), else
    ``joint0``, ``joint1``, … for all of them (the simulator and a log of the same
    config label alike)."""
    names = [str(n) for n in names]
    if all(re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,39}", n) for n in names):
        return names
    return [f"joint{k}" for k in range(len(names))]


def columns(signals: dict, labels) -> list[tuple[str, np.ndarray]]:
    """(column name, values (..., T)) in :data:`QUANTITIES`' order, for the keys of
    ``signals`` that are present and not None: a per-joint signal (..., T, n) gives one
    column per joint."""
    unknown = set(signals) - set(_KEYS)
    if unknown:
        raise ValueError(f"unknown trace quantities {sorted(unknown)}")
    out = []
    for key, per_joint, unit, _ in QUANTITIES:
        a = signals.get(key)
        if a is None:
            continue
        a = np.asarray(a)
        if per_joint:
            if a.shape[-1] != len(labels):
                raise ValueError(f"{key}: {a.shape[-1]} joints, expected {len(labels)}")
            out += [(f"{key}_{lab}_{unit}", a[..., k]) for k, lab in enumerate(labels)]
        else:
            out.append((f"{key}_{unit}", a))
    return out


def format_of(flag: str, path: str) -> str:
    """The format a trace file's path asks for by its ending (.csv, .npz, .mat)."""
    ext = os.path.splitext(os.fspath(path))[1].lower().lstrip(".")
    if ext not in FORMATS:
        raise UserError(f"{flag} {path}: unknown trace format {ext or '(no ending)'!r}; "
                        f"expected a path ending in .csv, .npz or .mat")
    return ext


def parse_formats(flag: str, text: str) -> tuple[str, ...]:
    """``--trace-format csv,npz,mat`` → the formats in that order, each once."""
    out = []
    for f in str(text).split(","):
        f = f.strip().lower()
        if f not in FORMATS:
            raise UserError(f"{flag} {text}: unknown trace format {f!r}; expected a comma "
                            f"list of {', '.join(FORMATS)}")
        if f not in out:
            out.append(f)
    return tuple(out)


def check_scipy(flag: str) -> None:
    """.mat traces need scipy (``common.check_scipy``); the way out is the CSV."""
    common.check_scipy(flag, "the CSV: MATLAB reads it with readtable")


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


def _as_runs(cols, n_t):
    return [(name, np.asarray(a).reshape(-1, n_t)) for name, a in cols]


def write_csv(fh, t_s, cols, runs=None, *, digits: int | None = 9,
              time_digits: int | None = 9) -> None:
    """Write the CSV to the text file ``fh``: t_s (T,) s, cols (name, (R, T) or (T,)) from
    :func:`columns`; ``runs``: the simulator's (scenario, trajectory, seed), each (R,),
    for the leading columns :data:`RUN_COLUMNS` (None: no leading columns, one run).
    Values with ``digits`` significant digits (9 give float32 back exactly, 17 float64;
    None: the shortest decimal that gives the float64 back, Python's repr), the times
    with ``time_digits``; NaN as ``nan``."""
    t = np.asarray(t_s, np.float64)
    cols = _as_runs(cols, t.size)
    n_runs = cols[0][1].shape[0] if cols else 1
    head = (RUN_COLUMNS if runs is not None else ()) + ("t_s",) + tuple(c for c, _ in cols)
    fh.write(",".join(head) + "\n")
    for r in range(n_runs):
        block = np.column_stack([t] + [np.asarray(a[r], np.float64) for _, a in cols])
        prefix = ""
        if runs is not None:
            sc, tr, seed = runs
            prefix = f"{r},{sc[r]},{tr[r]},{int(seed[r])},"
        if digits is None or time_digits is None:   # shortest round trip, row by row
            fmt_t = repr if time_digits is None else (lambda x: f"{x:.{time_digits}g}")
            fmt_v = repr if digits is None else (lambda x: f"{x:.{digits}g}")
            for row in block.tolist():
                fh.write(prefix + ",".join([fmt_t(row[0])] + [fmt_v(x) for x in row[1:]])
                         + "\n")
            continue
        fmt = ",".join([f"%.{time_digits}g"] + [f"%.{digits}g"] * len(cols))
        np.savetxt(fh, block, fmt=prefix.replace("%", "%%") + fmt)


def _arrays(t_s, cols, runs) -> dict:
    """The NPZ/MAT arrays: one per column ((R, T), or (T,) without ``runs``), t_s (T,),
    and with ``runs`` run, scenario, trajectory, seed (R,); ``columns`` the CSV header."""
    t = np.asarray(t_s, np.float64)
    out = {"t_s": t}
    head = ("t_s",)
    if runs is not None:
        sc, tr, seed = runs
        out.update(run=np.arange(len(seed)), scenario=np.asarray(sc),
                   trajectory=np.asarray(tr), seed=np.asarray(seed))
        head = RUN_COLUMNS + head
    for name, a in cols:
        a = np.asarray(a)
        out[name] = a.reshape(-1, t.size) if runs is not None else a.reshape(t.size)
    out["columns"] = np.asarray(head + tuple(c for c, _ in cols))
    return out


def write(path: str, fmt: str, t_s, cols, runs=None, *, digits: int | None = 9,
          time_digits: int | None = 9) -> None:
    """Write the traces to ``path`` (atomically) as ``fmt`` (csv, npz or mat); see
    :func:`write_csv` and :func:`_arrays`.  In a .mat the strings are cell arrays and the
    vectors rows (MATLAB: ``s = load(path); plot(s.t_s, s.q_enc_azimuth_rad(1, :))``)."""
    from .common import atomic_write

    if fmt == "csv":
        atomic_write(path, lambda fh: write_csv(fh, t_s, cols, runs, digits=digits,
                                                time_digits=time_digits), text=True)
    elif fmt == "npz":
        atomic_write(path, lambda fh: np.savez_compressed(fh, **_arrays(t_s, cols, runs)))
    elif fmt == "mat":
        check_scipy(path)
        import scipy.io

        arrays = {k: (v.astype(object) if v.dtype.kind == "U" else v)
                  for k, v in _arrays(t_s, cols, runs).items()}
        atomic_write(path, lambda fh: scipy.io.savemat(fh, arrays, do_compression=True,
                                                       oned_as="row"))
    else:
        raise UserError(f"{path}: unknown trace format {fmt!r}; expected one of "
                        f"{', '.join(FORMATS)}")
