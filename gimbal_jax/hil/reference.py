"""The hardware loop's scenario in simulation (no JAX): the same planner and device
logic over an ideal link, for the report's "simulator beside it".
"""
from __future__ import annotations

import math

import numpy as np

from ..names import TRAJECTORIES
from ..runtime.kinematics import pointing_error
from . import protocol as pr
from .planner import Planner, target_point

__all__ = ["simulate_reference"]


def simulate_reference(solver, firmware, trajectory: str, duration_s: float,
                       ik_rate_hz: float = 50.0, max_slew: float = 3.0,
                       margin: float = 1e-4, settle_s: float = 0.2) -> dict:
    """The same scenario in simulation: the same planner and firmware (plant twin +
    controller) in lockstep over an ideal link (no latency, no loss), starting at
    rest at the trajectory's start pose, held there for ``settle_s`` (as the host
    loop settles after homing).  Returns LOS error stats (deg) and the trace."""
    traj = TRAJECTORIES.index(trajectory)
    pl = Planner(solver, traj, ik_rate_hz, max_slew, margin)
    q0 = pl.ik(0.0, np.zeros(firmware.n))
    pl.q_ik = q0
    pl.q_cmd = np.clip(q0, pl.lo, pl.hi)
    fw = firmware
    plant = fw.plant
    plant.state = plant.state._replace(q=q0.copy(), theta=q0 * plant.params["gear_ratio"])
    fw.handle(pr.Frame(pr.ENABLE, 0, b""))
    fw.sp = (fw.t, pl.q_cmd.copy(), np.zeros(fw.n))
    for _ in range(int(round(settle_s / fw.dt))):
        fw.last_heartbeat = fw.t
        fw.tick()
    steps = int(round(duration_s / fw.dt))
    every = max(1, int(round(1.0 / (ik_rate_hz * fw.dt))))
    t0 = fw.t
    errs, ts = [], []
    q_meas = plant.counts_to_angle(fw.last_counts)
    for s in range(steps):
        t = fw.t - t0
        if s % every == 0:
            q, ff = pl.plan(s * fw.dt, q_meas)
            fw.sp = (fw.t, q, ff)
        fw.last_heartbeat = fw.t
        fw.tick()
        counts = fw.counts_now
        q_meas = plant.counts_to_angle(counts)
        t = fw.t - t0
        errs.append(math.degrees(pointing_error(solver.chain, q_meas, target_point(traj, t))))
        ts.append(t)
    e = np.asarray(errs)
    return {"los_error_deg": {"mean": float(e.mean()), "p95": float(np.percentile(e, 95)),
                              "max": float(e.max())}, "t": ts, "err_deg": errs}
