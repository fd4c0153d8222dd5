"""Summaries of batch results over seeds: mean ± SD per metric (NaN-aware)."""
from __future__ import annotations

import numpy as np

from .loop import TRACES, RunMetrics

SCALAR_METRICS = tuple(f for f in RunMetrics._fields if f not in TRACES)

#: units of each per-run metric, for tables
UNITS = {
    "los_error_deg": "deg", "los_error_sd_deg": "deg", "los_error_rms_deg": "deg",
    "los_error_p95_deg": "deg", "los_error_max_deg": "deg", "window_error_deg": "deg",
    "settling_time_s": "s", "energy_abs_J": "J", "energy_pos_J": "J",
    "electrical_energy_J": "J", "ik_iterations": "iterations", "ik_error_rad": "rad",
    "ik_fabrik_iterations": "iterations", "ik_de_generations": "generations",
    "ik_polish_steps": "steps",
    "saturated_steps": "steps", "encoder_los_error_deg": "deg", "current_peak_A": "A",
    "current_rms_A": "A", "current_rms_over_rated": "–", "electrical_power_W": "W",
    "winding_rise_max_K": "K", "winding_over_limit": "flag",
    "load_encoder_los_error_deg": "deg", "gyro_error_rms_deg_s": "deg/s",
    "window_rms_deg": "deg", "los_error_p99_deg": "deg", "los_jitter_10ms_urad": "µrad",
    "los_jitter_33ms_urad": "µrad", "s3_peak_deg": "deg", "s3_recovery_s": "s",
    "track_lost_fraction": "–", "reversal_peak_deg": "deg", "reversal_duration_s": "s",
}

#: how current_peak_A and current_rms_A are defined (simulate --help, README, reports)
CURRENT_DEFINITION = (
    "current_peak_A and current_rms_A are on one time base, the plant's sub-steps "
    "(0.1 ms at 1 kHz and 10 sub-steps; i: a sub-step's mean armature current): "
    "current_rms_A = max over joints of sqrt(mean of i^2 over the run); current_peak_A "
    "= max over joints and control periods of sqrt(mean of i^2 over the period), the "
    "largest 1-period RMS current, so peak >= RMS")


def summarize_runs(metrics: RunMetrics, index=None) -> dict:
    """{``metric.mean``, ``metric.sd``, ``metric.n``} over the selected runs.

    ``n`` counts finite values (settling time is NaN when a run never settles or
    has no step); SD is the sample SD (ddof = 1), NaN for n < 2.
    """
    out = {}
    for name in SCALAR_METRICS:
        x = np.asarray(getattr(metrics, name), np.float64)
        if index is not None:
            x = x[index]
        x = x[np.isfinite(x)]
        n = int(x.size)
        out[f"{name}.mean"] = float(x.mean()) if n else float("nan")
        out[f"{name}.sd"] = float(x.std(ddof=1)) if n > 1 else float("nan")
        out[f"{name}.n"] = n
    return out
