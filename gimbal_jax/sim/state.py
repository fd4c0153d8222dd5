"""The closed loop's state: what the scans of ``loop.simulate`` carry, grouped by owner.

:class:`LoopState` is the outer scan's carry (one IK period to the next) and, with
``predictor=None`` (the predictor is constant over a period), the inner scan's (one
control step to the next).  Shapes: n joints; dtype the loop's float dtype unless noted.
Nothing here is a metric yet: :class:`Sums` holds the running sums the metrics
(``loop.RunMetrics``) are computed from at the end of the run.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

from .metrics import ReversalSums
from .sensing import AuxState, AuxSums


class Sensors(NamedTuple):
    """The motor encoder the controller reads, and the auxiliary sensors."""

    q_meas: Any      # (n,) rad: the encoders' load angle (mid-count, model/encoders.py)
    #                  read at the end of the last step, the next step's sample (S2)
    enc_delay: Any   # (d_enc, n) rad: the encoder's delay line, oldest first (D1)
    aux: AuxState    # load-side encoder and payload gyro (sim/sensing.py)


class Sums(NamedTuple):
    """Running sums, extrema and counters over the control steps (the IK's over the
    periods); e is the true LOS error (rad) towards the true target after each step."""

    err: Any           # () rad: Σ e
    err_sq: Any        # () rad²: Σ e²
    err_max: Any       # () rad: max e
    window_err: Any    # () rad: Σ e inside the disturbance window (disturbances.WINDOW_S)
    window_steps: Any  # () –: steps inside that window (float: the mean's divisor)
    enc_err: Any       # () rad: Σ LOS error as the encoders see it (paper's metric)
    work_abs: Any      # () J: Σ |τ q̇| Δt over joints (paper's formula as written)
    work_pos: Any      # () J: Σ max(τ q̇, 0) Δt over joints
    elec_energy: Any   # () J: Σ max(V i, 0) Δt drawn from the supply, all motors
    saturated: Any     # () int32: steps with a saturated voltage
    current_peak: Any  # (n,) A: max over steps of the step's RMS current (sub-steps)
    current_sq: Any    # (n,) A²·steps: Σ mean-square current over the step (I²t, T7)
    winding_peak: Any  # (n,) K: max winding temperature rise (two-node model, T2/T4)
    settle_run: Any    # () int32: consecutive steps inside the settling band after the step
    settle_time: Any   # () s: settling time after the step trajectory's step; NaN until then
    ik_iterations: Any  # () –: Σ over IK calls of the iterations, total over stages
    ik_stage_iterations: Any  # (3,) –: Σ FABRIK iterations, DE/PSO/GA generations, LM steps
    ik_error: Any      # () rad: Σ over IK calls of the solver's own pointing error
    aux: AuxSums       # the load encoder's and the gyro's sums (sim/sensing.py)
    track_lost: Any = None  # () int32: IK periods with the target outside the field of
    #                         view (camera tracker, sim/tracking.py); 0 for the ideal one
    window_err_sq: Any = None  # () rad²: Σ e² inside the disturbance window
    jitter_vec: Any = None  # (w, 3) rad: Σ of the error vector over the current exposure
    #                         window of each length (metrics.JITTER_WINDOWS_S)
    jitter_sq: Any = None   # (w,) rad²: Σ |error vector|² over the current window
    jitter_var: Any = None  # (w,) rad²: Σ over finished windows of their variance (J1)
    jitter_n: Any = None    # (w,) –: finished windows (after metrics.START_S)
    s3_peak: Any = None     # () rad: max e after S3's onset (metrics.S3_WATCH_S)
    s3_last: Any = None     # () s: the last time e was over the recovery threshold there
    probe: Any = None       # (4,) V: the loop-breaking probe's lock-in sums (None: no probe)
    reversal: Any = None    # ReversalSums: the reversal transients' state (metrics.py, R1)

    @classmethod
    def zeros(cls, n: int, dtype, aux: AuxSums, n_windows: int = 2) -> "Sums":
        """The sums at t = 0: zeros, no settling time yet (NaN)."""
        zero = jnp.zeros((), dtype)
        zn = jnp.zeros(n, dtype)
        return cls(err=zero, err_sq=zero, err_max=zero, window_err=zero, window_steps=zero,
                   enc_err=zero, work_abs=zero, work_pos=zero, elec_energy=zero,
                   saturated=jnp.int32(0), current_peak=zn, current_sq=zn, winding_peak=zn,
                   settle_run=jnp.int32(0), settle_time=jnp.asarray(jnp.nan, dtype),
                   ik_iterations=zero, ik_stage_iterations=jnp.zeros(3, dtype),
                   ik_error=zero, aux=aux, track_lost=jnp.int32(0), window_err_sq=zero,
                   jitter_vec=jnp.zeros((n_windows, 3), dtype),
                   jitter_sq=jnp.zeros(n_windows, dtype),
                   jitter_var=jnp.zeros(n_windows, dtype),
                   jitter_n=jnp.zeros(n_windows, dtype), s3_peak=zero,
                   s3_last=jnp.asarray(-1.0, dtype), reversal=ReversalSums.zeros(dtype))


class LoopState(NamedTuple):
    """The closed loop between two control steps."""

    plant: Any          # PlantState (model/plant.py): joint and rotor angles/rates, currents,
    #                     time, base attitude
    thermal: Any        # ThermalState: (n,) K winding and housing rises (components/thermal.py)
    controller: Any     # ControllerState (cascaded PI) or StabState (stabilised)
    voltage_delay: Any  # (control_delay_steps, n) V: the computation delay line (D1)
    predictor: Any      # PredictorState (components/predictor.py), updated once per IK
    #                     period; None inside a period (the inner scan does not carry it)
    sensors: Sensors
    sums: Sums
    base_hold: Any = None  # (n,) rad: Δq_b, the joint counter-rotation integrated from the
    #                        base IMU since t = 0 (the inertial hold, loop._reference);
    #                        None without a base IMU
