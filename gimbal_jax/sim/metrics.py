"""What the closed loop's ISP metrics average over (docs/conventions.md#metrics).

Every figure a report prints says what it averages over; these are the rules.

* **Start-up** is excluded from the jitter and the p99 by a stated rule: the first
  ``START_S`` = 0.5 s (the replicate's initial joint error, 0.05° SD, and the rate loop's
  start settle well inside it: the stabilised design's error is back under 0.002° by
  0.1 s in every seed of tests/test_isp.py).
* **Jitter over an exposure window** T_e (``JITTER_WINDOWS_S``: 10 ms and 33 ms, a
  fast and a 30 frames/s camera exposure): the line of sight's error vector e(t) (the
  camera ray minus the unit direction to the true target, rad, small angle) is cut into
  consecutive windows of T_e from START_S; the jitter is the RMS over windows of the
  spread inside each window,

      J(T_e) = √( mean_w [ mean_{t∈w} |e(t)|² − |mean_{t∈w} e(t)|² ] )            (J1)

  the smear an exposure of T_e would see (the window's mean is the pointing offset, not
  jitter).
* **The disturbance window** [1, 5] s: ``window_error_deg`` (mean) and
  ``window_rms_deg``; NaN for a run that never reaches it.
* **S3's step** (0.10 N·m at 2.0 s): ``s3_peak_deg``, the largest error in
  ``S3_WATCH_S`` = [2.0, 3.0) s, and ``s3_recovery_s``, the time from the onset to the
  last step there with the error over ``RECOVERY_DEG`` = 0.002° (0 when never over;
  NaN for other scenarios or runs that end before 3 s).
"""
from __future__ import annotations

START_S = 0.5
JITTER_WINDOWS_S = (0.010, 0.033)
S3_WATCH_S = (2.0, 3.0)
RECOVERY_DEG = 0.002

__all__ = ["JITTER_WINDOWS_S", "RECOVERY_DEG", "S3_WATCH_S", "START_S", "window_steps"]


def window_steps(dt: float) -> tuple[int, ...]:
    """The exposure windows in whole control steps of dt s (at least 2)."""
    return tuple(max(2, round(w / dt)) for w in JITTER_WINDOWS_S)
