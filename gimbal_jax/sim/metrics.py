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
* **Reversal transients** (the triangle waves ``moving20``/``moving45`` reverse abruptly:
  components/trajectories.reversal_times, from the trajectory's definition and the
  replicate's phase).  For each reversal at t_r, the pre-reversal level is the largest
  error in the ``REVERSAL_PRE_S`` = 0.2 s before it, [t_r − 0.2, t_r); the watch window is
  ``REVERSAL_WATCH_S`` = 1 s after it, [t_r, t_r + 1).  ``reversal_peak_deg`` is the
  largest error in the watch window; ``reversal_duration_s`` is the time from t_r to the
  last step there with the error over the threshold

      θ = max(REVERSAL_FACTOR · pre-reversal level, RECOVERY_DEG)   (2 × the level)   (R1)

  (0 when never over: the transient stayed inside twice the band the error had just
  before).  The level is the pre-reversal *peak*, not its RMS, so the threshold sits
  above the error's own noise band (a threshold at 2 × RMS is crossed by sensor noise
  and S2's draws late in the window, and the duration would read the window's length).
  Both are the max over the run's counted reversals: those whose pre-reversal window
  starts after start-up (t_r ≥ START_S + 0.2 s) and whose watch window closes before the
  run ends; NaN for a trajectory without reversals or a run with none counted.  The
  figures include whatever else acts in the watch window (S1–S3, base motion): they
  are the error after a reversal, not a reversal's share of it.
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

START_S = 0.5
JITTER_WINDOWS_S = (0.010, 0.033)
S3_WATCH_S = (2.0, 3.0)
RECOVERY_DEG = 0.002
#: reversal transients (R1): the pre-reversal window, the watch window (s), the factor
REVERSAL_PRE_S = 0.2
REVERSAL_WATCH_S = 1.0
REVERSAL_FACTOR = 2.0

__all__ = ["JITTER_WINDOWS_S", "RECOVERY_DEG", "REVERSAL_FACTOR", "REVERSAL_PRE_S",
           "REVERSAL_WATCH_S", "ReversalSums", "S3_WATCH_S", "START_S", "reversal_metrics",
           "reversal_step", "reversal_transients", "window_steps"]


def _check_windows():
    """The pre-reversal and watch windows of two reversals must not overlap (one set of
    running sums serves every reversal)."""
    from ..components.trajectories import REVERSAL_SPACING_S

    gap = min(s for s in REVERSAL_SPACING_S if s > 0.0)
    if REVERSAL_PRE_S + REVERSAL_WATCH_S >= gap:
        raise ValueError(f"reversal windows {REVERSAL_PRE_S} + {REVERSAL_WATCH_S} s overlap "
                         f"the next reversal ({gap:.3g} s later)")


_check_windows()


def window_steps(dt: float) -> tuple[int, ...]:
    """The exposure windows in whole control steps of dt s (at least 2)."""
    return tuple(max(2, round(w / dt)) for w in JITTER_WINDOWS_S)


class ReversalSums(NamedTuple):
    """The reversal transients' running state (R1) in the loop's sums; scalars, the
    loop's dtype.  One pre-reversal window or watch window is open at a time."""

    pre_peak: Any   # rad: max error in the current pre-reversal window (0 after a watch)
    t_rev: Any      # s: the reversal whose watch window is open (NaN: none open)
    peak: Any       # rad: max error in the open watch window
    over: Any       # s: time since t_rev of the last step over the threshold there
    peak_max: Any   # rad: max over the counted reversals of their peak
    over_max: Any   # s: max over the counted reversals of their duration
    count: Any      # –: reversals counted (float: the loop's dtype)

    @classmethod
    def zeros(cls, dtype) -> "ReversalSums":
        import jax.numpy as jnp

        zero = jnp.zeros((), dtype)
        return cls(pre_peak=zero, t_rev=jnp.asarray(jnp.nan, dtype), peak=zero, over=zero,
                   peak_max=zero, over_max=zero, count=zero)


def reversal_step(rs: ReversalSums, err, t1, around) -> ReversalSums:
    """Add the error err (rad) at time t1 (s, the end of a control step) to the reversal
    sums; around: (t_last, t_next, has) of components/trajectories.reversals_around at
    t1.  A watch window is closed (and counted, if its pre-reversal window was after
    start-up) at the first step past it, so a run that ends inside one leaves it out."""
    import jax.numpy as jnp

    t_last, t_next, has = around
    since = t1 - t_last
    in_pre = has & (t_next - t1 <= REVERSAL_PRE_S)
    in_watch = has & (since < REVERSAL_WATCH_S)
    # close the watch window of the last reversal at the first step past it
    open_ = ~jnp.isnan(rs.t_rev)
    close = open_ & ~(in_watch & (t_last == rs.t_rev))
    counted = close & (rs.t_rev - REVERSAL_PRE_S >= START_S)
    zero = jnp.zeros_like(err)
    peak_max = jnp.where(counted, jnp.maximum(rs.peak_max, rs.peak), rs.peak_max)
    over_max = jnp.where(counted, jnp.maximum(rs.over_max, rs.over), rs.over_max)
    count = rs.count + counted.astype(err.dtype)
    pre_peak = jnp.where(close, zero, rs.pre_peak)
    peak = jnp.where(close, zero, rs.peak)
    over = jnp.where(close, zero, rs.over)
    t_rev = jnp.where(close, jnp.nan, rs.t_rev)
    # this step
    thr = jnp.maximum(REVERSAL_FACTOR * pre_peak,
                      jnp.asarray(math.radians(RECOVERY_DEG), err.dtype))
    t_rev = jnp.where(in_watch, t_last, t_rev)
    peak = jnp.where(in_watch, jnp.maximum(peak, err), peak)
    over = jnp.where(in_watch & (err > thr), since, over)
    pre_peak = jnp.where(in_pre, jnp.maximum(pre_peak, err), pre_peak)
    return ReversalSums(pre_peak=pre_peak, t_rev=t_rev, peak=peak, over=over,
                        peak_max=peak_max, over_max=over_max, count=count)


def reversal_metrics(rs: ReversalSums):
    """(reversal_peak rad, reversal_duration s) of the run: max over the counted
    reversals, NaN with none counted."""
    import jax.numpy as jnp

    some = rs.count > 0
    return (jnp.where(some, rs.peak_max, jnp.nan), jnp.where(some, rs.over_max, jnp.nan))


def reversal_transients(err, dt: float, trajectory, phase=0.0):
    """(peak rad, duration s, reversals counted) of R1 over a whole error sequence
    err (N,) rad, err[i] at t = (i + 1) dt — the loop's per-step rule
    (:func:`reversal_step`) scanned over it; for tests and recorded traces."""
    import jax
    import jax.numpy as jnp

    from ..components.trajectories import reversals_around

    err = jnp.asarray(err)
    dtype = err.dtype
    traj = jnp.asarray(trajectory, jnp.int32)
    ph = jnp.asarray(phase, dtype)
    dt_ = jnp.asarray(dt, dtype)

    def step(rs, x):
        i, e = x
        t1 = (i + 1).astype(dtype) * dt_
        return reversal_step(rs, e, t1, reversals_around(traj, t1, ph, jnp)), None

    rs, _ = jax.lax.scan(step, ReversalSums.zeros(dtype),
                         (jnp.arange(err.shape[0]), err))
    peak, dur = reversal_metrics(rs)
    return peak, dur, rs.count
