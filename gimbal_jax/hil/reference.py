"""The hardware loop's scenario in simulation (no JAX): the same planner and device
logic over an ideal link, for the report's "simulator beside it".
"""
from __future__ import annotations

import math

import numpy as np

from ..names import TRAJECTORIES
from . import protocol as pr
from .planner import Planner

__all__ = ["simulate_reference"]


def simulate_reference(solver, firmware, trajectory: str, duration_s: float,
                       ik_rate_hz: float = 50.0, max_slew: float = 3.0,
                       margin: float = 1e-4, settle_s: float = 0.2, phase_s: float = 0.0,
                       disturbance_t0_s: float | None = None,
                       backlash_gap_rad=None) -> dict:
    """The same scenario in simulation: the same planner and firmware (plant twin +
    controller) in lockstep over an ideal link (no latency, no loss), starting at
    rest at the trajectory's start pose (its phase ``phase_s``, s), held there for
    ``settle_s`` (as the host loop settles after homing).

    The firmware's plant plays its own disturbance scenario (``PlantTwin(...,
    scenario=)``) on its clock; ``disturbance_t0_s``: the device's plant clock (s since
    its power-up) when the hardware loop's tracking started (the log's
    ``tracking_start`` event): the reference's plant clock is set to it at trajectory
    time 0, so the disturbance falls at the same trajectory time on both paths; None:
    the reference's own clock (power-up at the start of the settle).
    ``backlash_gap_rad``: (n,) rad, the gearhead's position in its backlash at the start
    (motor angle / N − load angle, as a replicate's gap); None: centred.

    Returns LOS error stats (deg) from the encoder angles (``los_error_deg``, what the
    host measures), from the payload's angles (``payload_los_error_deg``), and the
    trace (trajectory time s, encoder LOS error deg)."""
    traj = TRAJECTORIES.index(trajectory)
    pl = Planner(solver, traj, ik_rate_hz, max_slew, margin, phase_s=phase_s)
    q0 = pl.ik(0.0, np.zeros(firmware.n))
    pl.q_ik = q0
    pl.q_cmd = np.clip(q0, pl.lo, pl.hi)
    fw = firmware
    plant = fw.plant
    gap = 0.0 if backlash_gap_rad is None else np.asarray(backlash_gap_rad, float)
    plant.state = plant.state._replace(q=q0.copy(),
                                       theta=(q0 + gap) * plant.params["gear_ratio"])
    settle = int(round(settle_s / fw.dt))
    if disturbance_t0_s is not None and hasattr(plant, "steps"):
        plant.steps = int(round(disturbance_t0_s / fw.dt)) - settle
    fw.handle(pr.Frame(pr.ENABLE, 0, b""))
    fw.sp = (fw.t, pl.q_cmd.copy(), np.zeros(fw.n))
    for _ in range(settle):
        fw.last_heartbeat = fw.t
        fw.tick()
    steps = int(round(duration_s / fw.dt))
    every = max(1, int(round(1.0 / (ik_rate_hz * fw.dt))))
    t0 = fw.t
    errs, true_errs, ts = [], [], []
    q_meas = plant.counts_to_angle(fw.last_counts)
    for s in range(steps):
        if s % every == 0:
            q, ff = pl.plan(s * fw.dt, q_meas)
            fw.sp = (fw.t, q, ff)
        fw.last_heartbeat = fw.t
        fw.tick()
        counts = fw.counts_now
        q_meas = plant.counts_to_angle(counts)
        t = fw.t - t0
        tgt = pl.target(t)
        tgt = tgt.tolist()   # the closed-form error (FastChain, tested equal to the FK's)
        errs.append(math.degrees(solver.fc.error(q_meas.tolist(), tgt)))
        true_errs.append(math.degrees(solver.fc.error(np.asarray(plant.q).tolist(), tgt)))
        ts.append(t)
    return {"los_error_deg": _summary(errs), "payload_los_error_deg": _summary(true_errs),
            "t": ts, "err_deg": errs}


def _summary(errs) -> dict:
    e = np.asarray(errs)
    return {"mean": float(e.mean()), "p95": float(np.percentile(e, 95)), "max": float(e.max())}
