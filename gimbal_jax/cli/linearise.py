"""``gimbal-jax linearise --config CFG --out FILE``: the linear loop of each joint as a
model other tools load (NumPy ``.npz`` or MATLAB ``.mat``), a Bode plot of its loop
transfer, and its margins and bandwidths.

Per joint, around the pose ``--pose`` (default q = 0; the load inertia J_load = M_jj(q)),
the drive train with its coupling in contact (the gear's teeth in contact for the
cascaded PI, the rotor–payload stiffness of a direct drive), every limit inactive:

- ``controller.kind: stabilised``: :func:`gimbal_jax.tune.linear.matrices` and
  :func:`~gimbal_jax.tune.linear.open_loop` (jacfwd of one control period of the
  controller's own step function, the gyro filter and its sample delay, the computation
  delay line), in float64;
- ``controller.kind: cascaded_pi``: :func:`gimbal_jax.analysis.stability.closed_loop`
  on the exact ZOH drive train (``coupled`` mode, lossless gear), with the load torque and
  the encoder noise as inputs and the config's computation delay as a delay line on the
  voltage (the one of tune/linear.py).

Written per joint (label ``J``: the config's joint name when MATLAB-safe): the closed loop
z_{k+1} = Φ z + Γ u, y = C z + D u (``J_Phi``, ``J_Gamma``, ``J_C``, ``J_D``) with outputs
y = (q, e_los, v): the joint's load angle, its share of the line-of-sight error
s (q_r − q) (s = |a × LOS| at the pose: 1 for the shipped two-axis geometry at q = 0, the
azimuth's cos(elevation) elsewhere) and the applied voltage; and the loop broken at the
motor voltage (docs/conventions.md#loop-margins) z_{k+1} = A z + B v_a, v_c = C z + D v_a
(``J_A``, ``J_B``, ``J_C_open``, ``J_D_open``), loop transfer L = −(C (zI − A)⁻¹ B + D)
and A + B C = Φ (D = 0); names and units of states, inputs and outputs beside them.

Margins (analysis/margins.margins_from_response, the rule of the sine sweep and of
``gimbal-jax tune``): the first gain crossover f_c above ``--f-min``, the phase margin
there, the gain margin at the first phase crossover above f_c, the delay margin
PM / (360° f_c); the symmetric disk margin α = min 2|1 + L| / |1 − L|; then every gain
crossover (bisected) with its phase margin ∠(−L), the smallest |PM| among them and the
smallest delay that reaches −1 at any of them (several crossovers: the first one's
figures are not the loop's worst).  Bandwidth: the lowest frequency where the q_r → q
response (no feed-forward) falls 3 dB below its DC gain.
"""
from __future__ import annotations

import math
import os

from .common import (UserError, atomic_write, check_float, check_int, check_out_file, check_scipy,
                     config_note, default_config_path, print_json, setup_jax)

FORMATS = (".npz", ".mat")
OUTPUTS = ("q", "e_los", "v")
OUTPUT_UNITS = ("rad", "rad", "V")
#: the grid of the bandwidth search: this many log-spaced points from BW_F_MIN_HZ to Nyquist
BW_F_MIN_HZ, BW_POINTS = 1e-3, 4000


def add_parser(sub) -> None:
    p = sub.add_parser(
        "linearise", help="write each joint's linear loop (NPZ/.mat), print its margins",
        description="Linearise each joint's closed loop (the config's controller on its "
                    "drive train, teeth in contact, at --pose) and write it as a discrete "
                    "state-space model: the closed loop (Phi, Gamma, C, D; outputs q, e_los, "
                    "v) and the loop broken at the motor voltage (A, B, C_open, D_open; "
                    "L = -(C_open (zI - A)^-1 B + D_open)), with state, input and output "
                    "names and units, as FILE.npz or FILE.mat (by the ending; .mat needs "
                    "scipy), and a Bode plot of L per joint beside it (FILE's stem + "
                    "_bode.png).  Prints per joint the gain crossover, phase, gain, delay and "
                    "disk margins and the closed-loop bandwidth (-3 dB of q_r -> q).")
    p.add_argument("--config", default=None, help="config YAML (default two_axis.yaml)")
    p.add_argument("--out", required=True, metavar="FILE",
                   help="model file, ending in .npz (NumPy) or .mat (MATLAB, needs scipy)")
    p.add_argument("--pose", default=None, metavar="DEG,...",
                   help="joint angles in degrees, one per joint, where the load inertia "
                        "diag M(q) is taken (default: 0 for every joint)")
    p.add_argument("--f-min", type=float, default=1.0,
                   help="Hz: lowest frequency of the margin grid, which runs to 0.98 of "
                        "Nyquist (as gimbal-jax tune's)")
    p.add_argument("--points", type=int, default=4000,
                   help="log-spaced frequencies of the margin grid")
    p.add_argument("--no-plot", action="store_true", help="do not write the Bode plot")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.set_defaults(func=run)


# ------------------------------------------------------------------ the models

def _names_units(kind: str, delay: int, gyro_delay: int = 0, observer: bool = True):
    """(states, state units, inputs, input units) of one joint's loop."""
    plant = (("i", "A"), ("theta", "rad"), ("omega", "rad/s"), ("q", "rad"), ("qd", "rad/s"))
    if kind == "stabilised":
        ctl = (("y_gyro", "rad/s"), ("int_pos", "rad s"), ("int_rate", "rad"),
               ("d_hat", "N m"), ("w_prev", "rad/s"), ("tau_prev", "N m"), ("ref", "rad"),
               ("ref_rate", "rad/s"))
        if not observer:
            ctl = tuple(s for s in ctl if s[0] != "d_hat")
        inputs = (("tau_d", "N m"), ("n_gyro", "rad/s"), ("n_enc", "rad"), ("q_r", "rad"),
                  ("qd_r", "rad/s"), ("qdd_r", "rad/s^2"))
    else:
        ctl = (("q_prev", "rad"), ("omega_hat", "rad/s"), ("int_e_pos", "rad s"),
               ("int_e_vel", "rad"))
        inputs = (("tau_d", "N m"), ("n_enc", "rad"), ("q_r", "rad"), ("qd_r", "rad/s"))
    states = (plant + ctl + tuple((f"v_buf{k}", "V") for k in range(delay))
              + tuple((f"gyro_buf{k}", "rad/s") for k in range(gyro_delay)))
    return ([s for s, _ in states], [u for _, u in states], [s for s, _ in inputs],
            [u for _, u in inputs])


def _delay_line(P, Q, b, K, Kr, d: int):
    """The loop z' = P z + Q u + b v_a, v_ctl = K z + Kr u with the controller's voltage
    applied ``d`` periods later (a delay line as in tune/linear.py: the plant gets its
    head, the new voltage enters its tail).  Returns (Φ, Γ, K_v, D_v, A, B, C): the
    closed loop, the applied voltage K_v z + D_v u, and the loop broken at the voltage
    (v_c = C z, the voltage the loop would apply)."""
    import numpy as np

    n, m = P.shape[0], Q.shape[1]
    if d == 0:
        return P + np.outer(b, K), Q + np.outer(b, Kr), K, Kr, P, b, K
    N = n + d
    A = np.zeros((N, N))
    A[:n, :n] = P
    for k in range(d - 1):
        A[n + k, n + k + 1] = 1.0
    A[N - 1, :n] = K
    G = np.zeros((N, m))
    G[:n] = Q
    G[N - 1] = Kr
    B = np.zeros(N)
    B[:n] = b
    C = np.zeros(N)
    C[n] = 1.0
    return A + np.outer(B, C), G, C, np.zeros(m), A, B, C


def _cascaded(cfg, params, J, dt: float, delay: int) -> list[dict]:
    """Per joint: the cascaded PI loop of analysis/stability.py (coupled mode)."""
    import numpy as np

    from ..analysis import stability as st
    from ..sim.controller import controller_from_config
    from ..model.plant import plant_model_from_config

    gains = controller_from_config(cfg, plant_model_from_config(cfg), dt).gains
    out = []
    for j in range(len(J)):
        g = st._gains_of(gains, j)
        N, ke = st._joint(params, "gear_ratio", j), st._joint(params, "back_emf", j)
        A, B, C = st.joint_plant(params, j, J[j], "coupled")
        ad, bd = st.discretise(A, B, dt)             # as loop_modes: Φ is its Φ exactly
        b_tau = np.zeros((st.N_PLANT, 1))
        b_tau[st.I_QD, 0] = 1.0 / J[j]
        gam_tau = st.discretise(A, b_tau, dt)[1][:, 0]
        cl = st.closed_loop(ad, bd, C, g, dt, N, ke)
        # the encoder reading y enters the controller's rows and K linearly: its
        # coefficients are closed_loop's with y = the first plant state, less with y = 0
        e0 = np.zeros(st.N_PLANT)
        e0[0] = 1.0
        c1, c0 = (st.closed_loop(ad, bd, c, g, dt, N, ke) for c in (e0, 0.0 * e0))
        q_n, k_n = c1["phi0"][:, 0] - c0["phi0"][:, 0], c1["K"][0] - c0["K"][0]
        q_tau = np.zeros(st.N_Z)
        q_tau[:st.N_PLANT] = gam_tau
        Q = np.column_stack([q_tau, q_n, cl["gam_r"]])        # tau_d, n_enc, q_r, qd_r
        Kr = np.concatenate([[0.0, k_n], cl["Kr"]])
        phi, gam, kv, dv, a, b, c = _delay_line(cl["phi0"], Q, cl["gam_u"], cl["K"], Kr,
                                                delay)
        states, su, inputs, iu = _names_units("cascaded_pi", delay)
        out.append(dict(Phi=phi, Gamma=gam, Kv=kv, Dv=dv, A=a, B=b[:, None], C_open=c[None],
                        D_open=np.zeros((1, 1)), states=states, state_units=su,
                        inputs=inputs, input_units=iu, i_q=st.I_Q,
                        u_r=inputs.index("q_r")))
    return out


_JIT = {}


def _stab_jit():
    """linear.matrices and linear.open_loop of one joint, jitted once (dt and the
    delays static): ~1.8 s of compilation, against ~6 s run op by op."""
    if "f" not in _JIT:
        import functools

        import jax

        from ..tune import linear

        @functools.partial(jax.jit, static_argnums=(3, 4, 5))
        def both(g, plant, alpha, dt, delay, gyro_delay):
            return (linear.matrices(g, plant, alpha, dt, delay, gyro_delay),
                    linear.open_loop(g, plant, alpha, dt, delay, gyro_delay))
        _JIT["f"] = both
    return _JIT["f"]


def _stabilised(cfg, plant, params, J, dt: float, delay: int) -> list[dict]:
    """Per joint: tune/linear.py's loop of the stabilised controller (nominal plant)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from ..sim.controller import controller_from_config
    from ..tune import design, linear

    try:
        _, _, alpha, _ = design.control_figures(cfg, plant, dt, delay)
    except ValueError as e:
        raise UserError(f"{e}") from None
    ctl = controller_from_config(cfg, plant, dt, jnp.float64)
    gd = design.gyro_delay_samples(cfg, dt)
    observer = bool(np.any(np.asarray(ctl.gains.dob_hz) > 0))
    samples = linear.plant_samples(params, dt, J, 0.0, corners=False)
    keep = np.array([i for i in range(linear.n_states(delay, gd))
                     if observer or i != linear.I_DHAT])
    out = []
    for j in range(len(J)):
        g = jax.tree.map(lambda x: jnp.asarray(np.asarray(x, np.float64)[j]), ctl.gains)
        p = samples[j][0]
        p = linear.JointPlant(jnp.asarray(p.ad), jnp.asarray(p.bd),
                              *(jnp.asarray(float(v)) for v in p[2:]))
        (phi, gam, kv, dv), (a, b, c, d) = _stab_jit()(g, p, jnp.asarray(alpha), dt, delay, gd)
        f = lambda x: np.asarray(x, np.float64)
        phi, gam, kv, dv, a, b, c, d = map(f, (phi, gam, kv, dv, a, b, c, d))
        # no observer (f_dob = 0): its state d̂ stays 0, an exactly marginal decoupled
        # mode (eigenvalue 1), removed as tune/linear.figures removes it
        phi, gam, kv, a, b, c = (phi[np.ix_(keep, keep)], gam[keep], kv[keep],
                                 a[np.ix_(keep, keep)], b[keep], c[keep])
        states, su, inputs, iu = _names_units("stabilised", delay, gd, observer)
        out.append(dict(Phi=phi, Gamma=gam, Kv=kv, Dv=dv, A=a, B=b[:, None], C_open=c[None],
                        D_open=np.reshape(d, (1, 1)), states=states, state_units=su,
                        inputs=inputs, input_units=iu, i_q=linear.st.I_Q,
                        u_r=linear.U_R))
    return out


def los_sensitivity(cfg, pose) -> list[float]:
    """Per joint, |a_j × LOS| at ``pose`` (rad): the LOS error (rad) one radian of that
    joint's error makes (0 for a roll joint about the LOS)."""
    import numpy as np

    from ..runtime.kinematics import chain_arrays_from_config, forward

    ch = chain_arrays_from_config(cfg.gimbal)
    pose_ = forward(ch, np.asarray(pose, np.float64))
    return [float(np.linalg.norm(np.cross(pose_.joint_rotations[j] @ ch["axes"][j], pose_.los)))
            for j in range(len(ch["axes"]))]


def linear_models(cfg, pose=None) -> dict:
    """The per-joint linear loops of a config (see the module docstring).

    pose: (n,) rad (default zeros).  Returns {"dt", "kind", "delay_steps", "pose",
    "load_inertia", "los_sensitivity", "joints": [dict of Phi, Gamma, C, D, A, B, C_open,
    D_open (float64 NumPy) and the names/units]}."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from ..analysis.stability import load_inertia_at
    from ..model.plant import plant_model_from_config, plant_model_to_numpy
    from ..sim.loop import sim_controller_keywords

    n = len(cfg.gimbal.joints)
    pose = np.zeros(n) if pose is None else np.asarray(pose, np.float64)
    dt = 1.0 / cfg.hardware.control_rate_hz
    kind = cfg.controller.kind
    delay = sim_controller_keywords(cfg.controller, dt)["control_delay_steps"]
    with jax.enable_x64(True):
        plant = plant_model_from_config(cfg, jnp.float64)
        params = plant_model_to_numpy(plant)
        J = load_inertia_at(params, pose)
        if kind == "stabilised":
            joints = _stabilised(cfg, plant, params, J, dt, delay)
        else:
            joints = _cascaded(cfg, params, J, dt, delay)
    s = los_sensitivity(cfg, pose)
    for jm, sj in zip(joints, s):
        nz, nu = jm["Phi"].shape[0], jm["Gamma"].shape[1]
        C = np.zeros((3, nz))
        D = np.zeros((3, nu))
        C[0, jm["i_q"]] = 1.0
        C[1, jm["i_q"]], D[1, jm["u_r"]] = -sj, sj
        C[2], D[2] = jm.pop("Kv"), jm.pop("Dv")
        jm.update(C=C, D=D, outputs=list(OUTPUTS), output_units=list(OUTPUT_UNITS))
    return dict(dt=dt, kind=kind, delay_steps=delay, pose=pose, load_inertia=J,
                los_sensitivity=s, joints=joints)


# ------------------------------------------------------------------ figures

def loop_response(A, B, C, D, freq_hz, dt: float):
    """L(e^{j2πfΔt}) = −(C (zI − A)⁻¹ B + D), complex (len(freq_hz),), SISO."""
    import numpy as np

    f = np.atleast_1d(np.asarray(freq_hz, np.float64))
    z = np.exp(2j * math.pi * f * dt)
    m = z[:, None, None] * np.eye(A.shape[0]) - A[None]
    x = np.linalg.solve(m, np.broadcast_to(B.astype(complex), (f.size,) + B.shape))
    return -((C @ x)[:, 0, 0] + D[0, 0])


def joint_figures(jm: dict, dt: float, f_min_hz: float = 1.0, points: int = 4000) -> dict:
    """Margins, crossovers and the bandwidth of one joint's model (module docstring)."""
    import numpy as np

    from ..analysis.margins import margins_from_response
    from ..analysis.stability import bisect_log

    A, B, Co, Do = jm["A"], jm["B"], jm["C_open"], jm["D_open"]
    f = np.geomspace(f_min_hz, 0.98 * 0.5 / dt, points)   # tune/linear.margin_frequencies
    L = loop_response(A, B, Co, Do, f, dt)
    out = {k: float(v) for k, v in margins_from_response(f, L).items()}
    alpha = float(np.min(2.0 * np.abs(1.0 + L) / np.abs(1.0 - L)))
    out["disk_margin"] = alpha
    if alpha < 2.0:
        out["disk_gain_margin_db"] = 20.0 * math.log10((2.0 + alpha) / (2.0 - alpha))
    else:
        out["disk_gain_margin_db"] = math.inf
    out["disk_phase_margin_deg"] = math.degrees(2.0 * math.atan(alpha / 2.0))
    L1 = lambda x: loop_response(A, B, Co, Do, [x], dt)[0]
    mag = np.log(np.abs(L))
    cross = []
    for i in np.nonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))[0]:
        fc = bisect_log(lambda x: math.log(abs(L1(x))), f[i], f[i + 1])
        cross.append((fc, math.degrees(np.angle(-L1(fc)))))
    out["gain_crossovers"] = [[fc, pm] for fc, pm in cross]
    if cross:
        fw, pw = min(cross, key=lambda t: abs(t[1]))
        out["min_phase_margin_deg"], out["min_phase_margin_hz"] = pw, fw
        # extra delay τ turns L by −2π f τ: −1 is reached at a crossover after PM (mod 360°)
        out["min_delay_margin_s"] = min((pm % 360.0) / (360.0 * fc) for fc, pm in cross)
    else:
        out.update(min_phase_margin_deg=math.nan, min_phase_margin_hz=math.nan,
                   min_delay_margin_s=math.nan)
    ev = np.linalg.eigvals(jm["Phi"])
    out["spectral_radius"] = float(np.max(np.abs(ev)))
    out["stable"] = bool(out["spectral_radius"] < 1.0)
    out["open_loop_unstable_poles"] = int(np.sum(np.abs(np.linalg.eigvals(A)) > 1 + 1e-9))
    out.update(closed_loop_bandwidth(jm, dt))
    return out


def closed_loop_bandwidth(jm: dict, dt: float) -> dict:
    """The −3 dB bandwidth of q_r → q (no feed-forward): the lowest frequency where
    |T| < |T(1)| / √2, T(z) = C_q (zI − Φ)⁻¹ Γ_r; its DC gain |T(1)| and peak |T|."""
    import numpy as np

    from ..analysis.stability import bisect_log

    phi = jm["Phi"]
    c = jm["C"][0]
    g = jm["Gamma"][:, jm["u_r"]]
    n = phi.shape[0]

    def T(freq):
        z = np.exp(2j * math.pi * np.atleast_1d(np.asarray(freq, np.float64)) * dt)
        m = z[:, None, None] * np.eye(n) - phi[None]
        return np.linalg.solve(m, np.broadcast_to(g.astype(complex), (z.size, n))[..., None]
                               )[..., 0] @ c

    try:
        dc = abs(float(c @ np.linalg.solve(np.eye(n) - phi, g)))
    except np.linalg.LinAlgError:
        dc = math.nan
    f = np.geomspace(BW_F_MIN_HZ, 0.5 / dt, BW_POINTS)
    mag = np.abs(T(f))
    out = {"dc_gain": dc, "bandwidth_hz": math.nan,
           "peak_gain_db": float(20 * np.log10(np.max(mag)))}
    if not math.isfinite(dc) or dc == 0:
        return out
    below = np.nonzero(mag < dc / math.sqrt(2.0))[0]
    if below.size and below[0] > 0:
        i = below[0]
        out["bandwidth_hz"] = bisect_log(lambda x: abs(T(x)[0]) - dc / math.sqrt(2.0),
                                      f[i - 1], f[i])
    return out


# ------------------------------------------------------------------ files

def arrays(models: dict, labels, names, config_path: str) -> dict:
    """The arrays of the model file (keys in the module docstring)."""
    import numpy as np

    out = {"dt": np.float64(models["dt"]), "joints": np.asarray(list(labels)),
           "joint_names": np.asarray(list(names)), "controller": np.asarray(models["kind"]),
           "config": np.asarray(os.path.abspath(config_path)),
           "pose_rad": np.asarray(models["pose"], np.float64),
           "load_inertia_kg_m2": np.asarray(models["load_inertia"], np.float64),
           "los_sensitivity": np.asarray(models["los_sensitivity"], np.float64),
           "delay_steps": np.int64(models["delay_steps"]),
           "open_inputs": np.asarray(["v_a"]), "open_outputs": np.asarray(["v_c"]),
           "loop_sign": np.float64(-1.0),
           "description": np.asarray(
               "per joint J: closed loop z[k+1] = J_Phi z + J_Gamma u, y = J_C z + J_D u "
               "(names J_states, J_inputs, J_outputs; units J_*_units); loop broken at the "
               "motor voltage z[k+1] = J_A z + J_B v_a, v_c = J_C_open z + J_D_open v_a, "
               "loop transfer L = -(J_C_open (zI - J_A)^-1 J_B + J_D_open) "
               "(negative feedback: 1 + L = 0 at a closed-loop pole); sample time dt s")}
    for lab, jm in zip(labels, models["joints"]):
        for k in ("Phi", "Gamma", "C", "D", "A", "B", "C_open", "D_open"):
            out[f"{lab}_{k}"] = np.asarray(jm[k], np.float64)
        for k in ("states", "state_units", "inputs", "input_units", "outputs", "output_units"):
            out[f"{lab}_{k}"] = np.asarray(jm[k])
    return out


def _check_scipy(path: str) -> None:
    check_scipy(f"--out {path}", f"write {os.path.splitext(path)[0]}.npz")


def write_model(path: str, data: dict) -> None:
    import numpy as np

    if path.lower().endswith(".mat"):
        _check_scipy(path)
        import scipy.io

        mat = {k: (v.astype(object) if v.dtype.kind == "U" and v.ndim else
                   (str(v) if v.dtype.kind == "U" else v)) for k, v in data.items()}
        atomic_write(path, lambda fh: scipy.io.savemat(fh, mat, do_compression=True,
                                                       oned_as="row"))
    else:
        atomic_write(path, lambda fh: np.savez_compressed(fh, **data))


def bode_path(path: str) -> str:
    return os.path.splitext(path)[0] + "_bode.png"


def write_bode(path: str, models: dict, names, figures: list, f_min_hz: float,
               points: int) -> None:
    """|L| (dB) and ∠L (deg) per joint, crossovers marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    dt = models["dt"]
    f = np.geomspace(f_min_hz, 0.98 * 0.5 / dt, points)
    n = len(names)
    fig, ax = plt.subplots(2, n, figsize=(5.2 * n, 6.4), sharex=True, squeeze=False)
    for j, (name, jm, fg) in enumerate(zip(names, models["joints"], figures)):
        L = loop_response(jm["A"], jm["B"], jm["C_open"], jm["D_open"], f, dt)
        ph = np.degrees(np.unwrap(np.angle(L)))
        ph = ph - 360.0 * np.ceil(ph[0] / 360.0)
        ax[0, j].semilogx(f, 20 * np.log10(np.abs(L)), lw=1.2)
        ax[0, j].axhline(0.0, color="k", lw=0.6)
        ax[1, j].semilogx(f, ph, lw=1.2)
        ax[1, j].axhline(-180.0, color="k", lw=0.6)
        for fc, _ in fg["gain_crossovers"]:
            ax[0, j].axvline(fc, color="tab:orange", lw=0.6, ls="--")
        if math.isfinite(fg["phase_crossover_hz"]):
            ax[1, j].axvline(fg["phase_crossover_hz"], color="tab:red", lw=0.6, ls="--")
        ax[0, j].set_title(f"{name}: PM {fg['phase_margin_deg']:.1f}° at "
                           f"{fg['gain_crossover_hz']:.3g} Hz, GM {fg['gain_margin_db']:.2f} dB",
                           fontsize=9)
        ax[0, j].set_ylabel("|L| (dB)")
        ax[1, j].set_ylabel("∠L (deg)")
        ax[1, j].set_xlabel("frequency (Hz)")
        for a in ax[:, j]:
            a.grid(True, which="both", lw=0.3)
    fig.suptitle(f"loop transfer L at the motor voltage ({models['kind']}, "
                 f"{1.0 / dt:g} Hz); dashed: gain crossovers (orange), phase crossover (red)",
                 fontsize=9)
    fig.tight_layout()
    atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=110))
    plt.close(fig)


# ------------------------------------------------------------------ command

def _parse_pose(text, cfg):
    import numpy as np

    joints = cfg.gimbal.joints
    if text is None:
        return np.zeros(len(joints))
    try:
        vals = [float(s) for s in str(text).split(",")]
    except ValueError:
        raise UserError(f"--pose {text}: expected {len(joints)} angles in degrees, "
                        f"comma-separated (e.g. {','.join('0' for _ in joints)})") from None
    if len(vals) != len(joints):
        raise UserError(f"--pose {text}: expected {len(joints)} angles in degrees (one per "
                        f"joint: {', '.join(j.name for j in joints)}), found {len(vals)}")
    for v, j in zip(vals, joints):
        lo, hi = j.limits_deg
        if not (math.isfinite(v) and lo <= v <= hi):
            raise UserError(f"--pose {text}: {j.name} {v:g} deg is outside its limits "
                            f"[{lo:g}, {hi:g}] deg")
    return np.radians(vals)


def _f(x, fmt):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) \
        else format(x, fmt)


def run(args) -> int:
    out = os.fspath(args.out)
    ext = os.path.splitext(out)[1].lower()
    if ext not in FORMATS:
        raise UserError(f"--out {out}: unknown model format {ext or '(no ending)'!r}; "
                        f"expected a path ending in .npz (NumPy) or .mat (MATLAB)")
    check_out_file("--out", out)
    if ext == ".mat":
        _check_scipy(out)
    if not args.no_plot:
        check_out_file("--out", bode_path(out))
    check_int("--points", args.points, 16, 100_000, "a number of frequencies")
    config_path = args.config or default_config_path()
    from ..config import load_config
    from ..config.sections import check_sound_defaults
    cfg = load_config(config_path)
    check_sound_defaults(cfg, config_path)
    dt = 1.0 / cfg.hardware.control_rate_hz
    check_float("--f-min", args.f_min, 0.0, 0.49 / dt, unit="of Hz")
    if cfg.controller.kind == "stabilised" and not cfg.hardware.gyro.present:
        raise UserError(f"{config_path}: controller.kind stabilised reads a payload rate "
                        f"gyro: set hardware.gyro.present: true")
    pose = _parse_pose(args.pose, cfg)
    setup_jax(args)
    import time

    from .traces import joint_labels

    t0 = time.perf_counter()
    models = linear_models(cfg, pose)
    names = [j.name for j in cfg.gimbal.joints]
    labels = joint_labels(names)
    figs = [joint_figures(jm, dt, args.f_min, args.points) for jm in models["joints"]]
    write_model(out, arrays(models, labels, names, config_path))
    png = None
    if not args.no_plot:
        png = bode_path(out)
        write_bode(png, models, names, figs, args.f_min, args.points)
    config_note(cfg, config_path)
    mode = ("teeth in contact" if cfg.hardware.gearhead.backlash_deg > 0
            else "no free play: the rotor-load coupling spring")
    doc = {"config": config_path, "controller": models["kind"], "dt_s": dt,
           "computation_delay_steps": models["delay_steps"],
           "drive_train": f"coupled ({mode}), every limit inactive",
           "pose_deg": [math.degrees(x) for x in pose], "out": out, "bytes": os.path.getsize(out),
           "bode": png, "seconds": time.perf_counter() - t0, "joints": {}}
    for name, lab, J, s, fg, jm in zip(names, labels, models["load_inertia"],
                                       models["los_sensitivity"], figs, models["joints"]):
        doc["joints"][name] = dict(label=lab, load_inertia_kg_m2=float(J), los_sensitivity=s,
                                   n_states=int(jm["Phi"].shape[0]), **fg)
    if args.json:
        print_json(doc)
        return 0
    print(f"linearise: {config_path} · {models['kind']} · {1.0 / dt:g} Hz · "
          f"computation delay {models['delay_steps']} period(s) · drive train coupled ({mode}) "
          f"· pose "
          f"[{', '.join(f'{math.degrees(x):g}' for x in pose)}] deg · loop broken at the motor "
          f"voltage, L = -v_c/v_a")
    print(f"{'joint':<12}{'J_load':>10} {'f_c':>8} {'PM':>7} {'f_180':>8} {'GM':>7} "
          f"{'DM':>8} {'disk':>6} {'BW':>8} {'rho':>9}")
    print(f"{'':<12}{'[kg m2]':>10} {'[Hz]':>8} {'[deg]':>7} {'[Hz]':>8} {'[dB]':>7} "
          f"{'[ms]':>8} {'alpha':>6} {'[Hz]':>8} {'':>9}")
    for name, r in doc["joints"].items():
        print(f"{name:<12}{r['load_inertia_kg_m2']:>10.4g} {_f(r['gain_crossover_hz'], '8.2f')} "
              f"{_f(r['phase_margin_deg'], '7.1f')} {_f(r['phase_crossover_hz'], '8.1f')} "
              f"{_f(r['gain_margin_db'], '7.2f')} {_f(r['delay_margin_s'] * 1e3, '8.3f')} "
              f"{_f(r['disk_margin'], '6.3f')} {_f(r['bandwidth_hz'], '8.2f')} "
              f"{r['spectral_radius']:>9.6f}")
    for name, r in doc["joints"].items():
        gc = r["gain_crossovers"]
        extra = []
        if not r["stable"]:
            extra.append(f"CLOSED LOOP UNSTABLE (rho {r['spectral_radius']:.6f}): the margins "
                         f"describe a loop that is already unstable")
        elif r["open_loop_unstable_poles"]:
            extra.append(f"{r['open_loop_unstable_poles']} open-loop poles outside the unit "
                         f"circle: the classical margins do not read as stability")
        if len(gc) > 1:
            extra.append(f"{len(gc)} gain crossovers (" + ", ".join(
                f"{fc:.3g} Hz {pm:.1f}°" for fc, pm in gc) + ")" + (
                f": smallest |PM| {r['min_phase_margin_deg']:.1f}° at "
                f"{r['min_phase_margin_hz']:.3g} Hz, smallest delay margin "
                f"{r['min_delay_margin_s'] * 1e3:.3g} ms" if r["stable"] else ""))
        if r["stable"]:
            extra.append(f"disk margin α {r['disk_margin']:.3f} guarantees "
                         f"±{r['disk_gain_margin_db']:.2f} dB and "
                         f"±{r['disk_phase_margin_deg']:.1f}° together")
        print(f"  {name}: " + "; ".join(extra))
    print(f"wrote {out} ({doc['bytes'] / 1024:.1f} kB): per joint the closed loop (Phi, "
          f"Gamma, C, D; outputs q, e_los, v) and the loop broken at the motor voltage (A, B, "
          f"C_open, D_open), names and units" + (f"; {png}" if png else ""))
    return 0
