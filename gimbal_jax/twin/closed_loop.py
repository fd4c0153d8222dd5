"""NumPy twin of the closed loop (``gimbal_jax.sim.loop``) — the sim benchmark's baseline.

The same controller, trajectories, disturbances, hash RNG and replicate initial
conditions (one implementation each, in gimbal_jax/components/, run here under
NumPy) and a NumPy closed-form IK drive the NumPy plant twin
(``twin.plant``) in a plain Python loop, one case at a time.  No JAX.
Supports the analytic IK (the bench's "analytic" baseline); other solvers
are the JAX loop's business.
"""
from __future__ import annotations

import numpy as np

from ..components import controller as _ctl
from ..components import disturbances as _dist
from ..components import trajectories as _traj
from ..components.analytic_ik import closed_form_ik
from ..components.replicates import initial_conditions
from . import plant as P
from ..runtime.kinematics import pointing_error

# ---------------------------------------------------------------- shared elementwise code

def disturbance(scenario: int, t: float, step: int, seed: int, n: int,
                dt: float = 1e-3) -> np.ndarray:
    """Paper Table 2, S2 by its PSD (components/disturbances.py)."""
    return _dist.disturbance_torque(np.int32(scenario), np.float64(t), step, np.uint32(seed),
                                    n, dt, 1.0, np)


def target_point(trajectory: int, t: float, distance: float = 10.0) -> np.ndarray:
    """Target (3,) m at time t (components/trajectories.py)."""
    return _traj.target_point(np.int32(trajectory), np.float64(t), distance, np)


# ---------------------------------------------------------------- closed-form IK (two-axis)

def analytic_ik(chain, target, q_prev) -> np.ndarray:
    """The closed form of components/analytic_ik.py (the JAX solver's own) on NumPy:
    (2,) rad, the admissible branch nearest q_prev."""
    q, _ = closed_form_ik(chain["origins"], chain["axes"], chain["limits"],
                          chain["cam_origin"], chain["cam_los"], np.asarray(target, float),
                          np.asarray(q_prev, float), np)
    return q


# ---------------------------------------------------------------- controller

def controller_step(g, s, q_meas, q_ref, omega_ff, dt, gear_ratio, back_emf):
    """components/controller.py on dicts of (n,) arrays: returns (voltage, state dict)."""
    v, st, _ = _ctl.controller_step(_ctl.Gains(**{k: g[k] for k in _ctl.Gains._fields}),
                                    _ctl.ControllerState(**s), q_meas, q_ref, omega_ff, dt,
                                    gear_ratio, back_emf, np)
    return v, st._asdict()


def simulate(params: dict, gains: dict, *, scenario: int, trajectory: int, seed: int,
             n_steps: int, dt: float = 1e-3, ik_every: int = 20, random_phase: bool = True,
             random_gap: bool = True, initial_error_deg: float = 0.05) -> dict:
    """One closed-loop run with the analytic IK held over each IK period (no
    prediction, no delay), the replicate's initial conditions drawn from the seed as
    in sim/loop.py.  params: NumPy plant params (twin.plant); gains: dict of (n,)
    arrays.  Returns mean LOS error (deg) and the error trace (rad)."""
    chain = {k: params[k] for k in ("origins", "axes", "limits", "cam_origin", "cam_los")}
    n = chain["axes"].shape[0]
    ic = initial_conditions(np.uint32(seed), n, _traj.PERIODS_S[trajectory],
                            params["backlash_width"], random_phase=random_phase,
                            random_gap=random_gap, initial_error_deg=initial_error_deg,
                            dtype=np.float64, xp=np)
    phase = float(ic.phase_s)
    q_ref = analytic_ik(chain, target_point(trajectory, phase), np.zeros(n))
    # moving with the target at t = 0, as sim/loop.py: (3 z₀ − 4 z₋₁ + z₋₂)/(2T)
    t_ik = ik_every * dt
    z_m2 = analytic_ik(chain, target_point(trajectory, phase - 2.0 * t_ik), q_ref)
    z_m1 = analytic_ik(chain, target_point(trajectory, phase - t_ik), z_m2)
    q0 = q_ref + ic.error_rad
    st = P.init(params, q0, (3.0 * q_ref - 4.0 * z_m1 + z_m2) / (2.0 * t_ik))
    st = st._replace(theta=params["gear_ratio"] * (q0 + ic.gap_rad))
    _, q_meas = P.encoder_reading(params, st)
    cs = _ctl.controller_init(q_meas, np)._asdict()
    errs = np.empty(n_steps)
    for s in range(n_steps):
        t = s * dt
        if s % ik_every == 0:
            tgt = st.base_rotation.T @ target_point(trajectory, t + phase)
            q_ref = analytic_ik(chain, tgt, q_ref)
        _, q_meas = P.encoder_reading(params, st)
        v, cs = controller_step(gains, cs, q_meas, q_ref, np.zeros(n), dt,
                                params["gear_ratio"], params["back_emf"])
        st, _ = P.step_info(params, st, v, disturbance(scenario, t, s, seed, n, dt), dt)
        errs[s] = pointing_error(chain, st.q,
                                 st.base_rotation.T @ target_point(trajectory, t + dt + phase))
    return {"los_error_deg": float(np.degrees(errs.mean())), "errors_rad": errs}
