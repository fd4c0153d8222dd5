"""Linear stability of the discrete cascaded controller on each joint's drive train.

NumPy only (no JAX, no SciPy).  Per joint, the linear discrete-time closed loop
of :mod:`gimbal_jax.sim.controller` (1 kHz) around the drive train of
:mod:`gimbal_jax.model.drivetrain`, in two modes of the backlash:

``coupled``  teeth in contact: rotor and load joined by the contact spring k and
             damper c (the free play's offset b/2 is a constant, irrelevant to
             stability).  Plant states x = (i, θ, ω, q, q̇):
                 L di/dt  = V − R i − k_e ω
                 J_m ω̇    = k_t i − κ τ_c / N
                 J_load q̈ = τ_c − b q̇,        τ_c = k (θ/N − q) + c (ω/N − q̇)
``gap``      inside the free play: no contact torque (τ_c = 0): the motor drives
             only its own rotor J_m, the load coasts on its viscous friction.

J_load is the joint's effective load inertia, an input (``load_inertia``): the
diagonal of the rigid-body mass matrix M(q) at the pose of interest (see
:func:`load_inertia_at`).  κ is the gear-loss factor on the rotor's reaction
torque (``gear_loss``): "lossless" κ = 1 (default), "reversible" κ = (η + 1/η)/2
(the plant's reversible part, drivetrain.gear_loss_split; the Coulomb-like
remainder b|τ_c|/N is not linear and is dropped), "driving" κ = 1/η (motor
drives the load: the load sees N η τ_m), "backdriven" κ = η.  The load always
sees τ_c itself, as in model/plant.py.

Dropped by the linearisation: Coulomb/Stribeck friction (load and motor), the
voltage/ω_ref clamps and anti-windup (inactive for small signals), the current
limit, encoder quantisation and noise, gravity's stiffness and the rigid-body
coupling between joints (each joint is analysed alone with J_load = M_jj).

Sampling, as in sim/loop.py: at the start of period k the encoder angle
y_k = θ_k/N (motor encoder, ``encoder_on_motor`` = 1) or q_k (load encoder) is
read, :func:`gimbal_jax.sim.controller.controller_step` computes V_k at once
(no computation delay) and V_k is held over the period (zero-order hold); the
continuous plant is discretised exactly, x_{k+1} = A_d x_k + B_d V_k with
[[A_d, B_d], [0, I]] = expm([[A, B], [0, 0]] Δt) (:func:`expm`: Padé 8
scaling and squaring, own code).  Controller states (q_prev, ω̂, ∫e_pos, ∫e_vel)
follow controller_step's difference equations exactly:

    α = 1 − exp(−2π f_v Δt)
    ω̂_{k+1} = ω̂_k + α ((y_k − q_prev,k)/Δt − ω̂_k);   q_prev,k+1 = y_k
    e_k = r_k − y_k;  ω_ref,k = Kp_p e_k + Ki_p I_k + k_ff ω_ff,k;  I_{k+1} = I_k + Δt e_k
    ev_k = ω_ref,k − ω̂_{k+1};  V_k = Kp_v ev_k + Ki_v J_k + k_emf N k_e ω_ref,k
    J_{k+1} = J_k + Δt ev_k

The closed loop z_{k+1} = Φ z_k + Γ (r_k, ω_ff,k), z = (x, q_prev, ω̂, I, J),
9 states.  Its spectral radius ρ(Φ) < 1 is the stability check.

Decoupled marginal modes (gap mode): with no spring the load block (q, q̇)
receives nothing from the rest of z (Φ[load, rest] = 0 exactly, by
construction), so Φ is block triangular and its spectrum is the union of the
load block's, {1, exp(−b Δt/J_load)} — the coasting load's position and speed,
which no controller can affect — and that of the rest (rotor + controller).
The gap mode's ``spectral_radius`` is that of the rest; the load block's
eigenvalues are reported apart as ``decoupled_eigenvalues``.  Nothing is removed
by looking at eigenvalue values.  (With a load-side encoder the rest is then
not fed back at all in the gap and comes out marginal/unstable, correctly.)
The coupled mode has no such exclusion: its ρ is that of the whole Φ.

Margins (discrete frequency response, z = e^{jωΔt}, 0 < ω ≤ π/Δt): the loop
is broken at the voltage input, u → plant → encoder → controller → V, with
loop gain L(z) = −K (zI − Φ₀)⁻¹ Γ_u (negative-feedback convention, 1 + L = 0
at a closed-loop pole).  ``crossover_rad_s`` / ``phase_margin_deg`` /
``gain_margin_db`` are those of the velocity loop alone (position loop open:
Kp_p = Ki_p = 0, hence ω_ref = 0); ``full_*`` the same for the whole cascade
broken at the voltage.  Phase margin = ∠(−L) at a gain crossover |L| = 1, the
one closest to 0 over all crossovers (a drive-train resonance adds crossovers
where L is near +1, 150–180° away from −1: those are not the critical ones);
gain margin = −20 log10 |L| at a phase crossover (L real negative), the one
closest to 0 dB, signed; ``*_gain_reduction_margin_db`` the closest one with
|L| > 1 (conditionally stable loops: how much the gain may drop).  Margins read as stability only when the open loop has no
poles outside the unit circle (``*_open_loop_unstable_poles`` = 0); ρ is the
authoritative check.

Measured (default gains, Δt = 1 ms, J_load = diag M(0) of two_axis.yaml, lossless
gear; tests/test_stability.py): the data-sheet drive (J_m = 3.8e-7 kg m²,
k_t = k_e = 0.016, L = 178 µH) is stable in both modes (gap: velocity loop
ω_c ≈ 591 rad/s, PM ≈ 51°, GM ≈ 9.7 dB); with J_m = 3.8e-8 the gap mode is
unstable (ρ ≈ 1.089, an oscillation near 0.3 of the sample rate) while the
coupled mode stays (barely) stable: the rotor oscillates whenever it is in the
free play.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

__all__ = ["MODES", "GEAR_LOSS", "closed_loop", "discretise", "expm", "frequency_response",
           "joint_plant", "load_inertia_at", "loop_modes", "margins", "summary"]

MODES = ("coupled", "gap")
GEAR_LOSS = ("lossless", "reversible", "driving", "backdriven")
GAIN_FIELDS = ("kp_pos", "ki_pos", "kp_vel", "ki_vel", "k_ff", "k_emf", "vel_filter_hz",
               "omega_max", "v_max")
# z layout: plant (i, θ, ω, q, q̇), then controller (q_prev, ω̂, ∫e_pos, ∫e_vel)
I_CUR, I_TH, I_OM, I_Q, I_QD, I_P, I_W, I_IP, I_IV = range(9)
N_PLANT, N_Z = 5, 9
LOAD = (I_Q, I_QD)

# ----------------------------------------------------------------- matrix exponential

_PADE_M = 8
_PADE_C = [math.factorial(2 * _PADE_M - j) * math.factorial(_PADE_M)
           / (math.factorial(2 * _PADE_M) * math.factorial(j) * math.factorial(_PADE_M - j))
           for j in range(_PADE_M + 1)]
_PADE_THETA = 0.5   # ‖X‖₁ after scaling; Padé-8 truncation error ~1e-24 there


def expm(a: np.ndarray) -> np.ndarray:
    """e^A for a square real or complex matrix: diagonal Padé [8/8] approximant of
    A/2^s with ‖A/2^s‖₁ ≤ 0.5, then s squarings (scaling and squaring)."""
    a = np.asarray(a)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"expm needs a square matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("expm: non-finite entries")
    n = a.shape[0]
    norm = np.max(np.sum(np.abs(a), axis=0)) if n else 0.0
    s = max(0, int(math.ceil(math.log2(norm / _PADE_THETA)))) if norm > 0 else 0
    x = a / (2.0 ** s)
    eye = np.eye(n, dtype=x.dtype)
    num = _PADE_C[0] * eye
    den = _PADE_C[0] * eye
    power = eye
    for j in range(1, _PADE_M + 1):
        power = power @ x
        num = num + _PADE_C[j] * power
        den = den + ((-1) ** j) * _PADE_C[j] * power
    r = np.linalg.solve(den, num)
    for _ in range(s):
        r = r @ r
    return r


def discretise(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ẋ = A x + B u over dt:
    (A_d, B_d) = (e^{A dt}, ∫₀^dt e^{A s} ds B), from the augmented exponential."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64).reshape(a.shape[0], -1)
    n, m = b.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = a * dt
    aug[:n, n:] = b * dt
    e = expm(aug)
    return e[:n, :n], e[:n, n:]


# ----------------------------------------------------------------- plant

def _joint(params: Mapping, name: str, j: int) -> float:
    """Joint j's value of a per-joint (n,) entry (a scalar applies to every joint)."""
    v = np.asarray(params[name], dtype=np.float64).reshape(-1)
    return float(v[j] if v.size > 1 else v[0])


def _gear_factor(efficiency: float, gear_loss: str) -> float:
    eta = efficiency
    if gear_loss == "lossless":
        return 1.0
    if gear_loss == "reversible":
        return 0.5 * (eta + 1.0 / eta)
    if gear_loss == "driving":
        return 1.0 / eta
    if gear_loss == "backdriven":
        return eta
    raise ValueError(f"gear_loss must be one of {GEAR_LOSS}, got {gear_loss!r}")


def joint_plant(params: Mapping, j: int, load_inertia: float, mode: str,
                gear_loss: str = "lossless") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous drive train of joint j: (A (5, 5), B (5, 1), C (5,)) with states
    (i, θ, ω, q, q̇), input V and output the encoder's load-angle reading y."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    g = lambda name: _joint(params, name, j)
    R, L, kt, ke = g("resistance"), g("inductance"), g("torque_constant"), g("back_emf")
    Jm, N, k, c, b = (g("rotor_inertia"), g("gear_ratio"), g("backlash_stiffness"),
                      g("backlash_damping"), g("viscous"))
    Jl = float(load_inertia)
    if min(R, L, Jm, N, Jl) <= 0:
        raise ValueError("resistance, inductance, rotor_inertia, gear_ratio and the load "
                         "inertia must be positive")
    kappa = _gear_factor(g("efficiency"), gear_loss)
    on_motor = g("encoder_on_motor") > 0.5 if "encoder_on_motor" in params else True
    if mode == "gap":
        k = c = 0.0
    A = np.zeros((N_PLANT, N_PLANT))
    A[I_CUR, I_CUR], A[I_CUR, I_OM] = -R / L, -ke / L
    A[I_TH, I_OM] = 1.0
    # J_m ω̇ = k_t i − κ/N [k (θ/N − q) + c (ω/N − q̇)]
    A[I_OM, I_CUR] = kt / Jm
    A[I_OM, I_TH] = -kappa * k / (N * N * Jm)
    A[I_OM, I_OM] = -kappa * c / (N * N * Jm)
    A[I_OM, I_Q] = kappa * k / (N * Jm)
    A[I_OM, I_QD] = kappa * c / (N * Jm)
    A[I_Q, I_QD] = 1.0
    # J_l q̈ = k (θ/N − q) + c (ω/N − q̇) − b q̇
    A[I_QD, I_TH] = k / (N * Jl)
    A[I_QD, I_OM] = c / (N * Jl)
    A[I_QD, I_Q] = -k / Jl
    A[I_QD, I_QD] = -(c + b) / Jl
    B = np.zeros((N_PLANT, 1))
    B[I_CUR, 0] = 1.0 / L
    C = np.zeros(N_PLANT)
    if on_motor:
        C[I_TH] = 1.0 / N
    else:
        C[I_Q] = 1.0
    return A, B, C


# ----------------------------------------------------------------- controller + loop

def _gains_of(gains, j: int) -> dict:
    if hasattr(gains, "_asdict"):
        gains = gains._asdict()
    out = {}
    for f in GAIN_FIELDS:
        v = np.asarray(gains[f], dtype=np.float64)
        out[f] = float(v.reshape(-1)[j] if v.ndim else v)
    return out


def closed_loop(ad: np.ndarray, bd: np.ndarray, c: np.ndarray, g: Mapping, dt: float,
                gear_ratio: float, back_emf: float) -> dict:
    """The discrete loop of the plant (A_d, B_d, C) and controller_step's equations.

    g: scalar gains of one joint.  Returns Φ₀ (9, 9) (loop open at the voltage),
    Γ_u (9,) (the voltage's column), K (9,) and K_r (2,) (V = K z + K_r (r, ω_ff)),
    Γ_r (9, 2) (references, loop open), and the closed loop Φ = Φ₀ + Γ_u K,
    Γ = Γ_r + Γ_u K_r.
    """
    alpha = 1.0 - math.exp(-2.0 * math.pi * g["vel_filter_hz"] * dt)
    e = np.eye(N_Z)
    y = np.zeros(N_Z)
    y[:N_PLANT] = c
    w_new = (1.0 - alpha) * e[I_W] + (alpha / dt) * (y - e[I_P])       # ω̂_{k+1}
    err, err_r = -y, np.array([1.0, 0.0])                              # e_k = r − y
    wref = g["kp_pos"] * err + g["ki_pos"] * e[I_IP]
    wref_r = g["kp_pos"] * err_r + np.array([0.0, g["k_ff"]])
    ev, ev_r = wref - w_new, wref_r
    emf = g["k_emf"] * gear_ratio * back_emf
    K = g["kp_vel"] * ev + g["ki_vel"] * e[I_IV] + emf * wref
    Kr = g["kp_vel"] * ev_r + emf * wref_r

    phi0 = np.zeros((N_Z, N_Z))
    gam_r = np.zeros((N_Z, 2))
    phi0[:N_PLANT, :N_PLANT] = ad
    phi0[I_P] = y
    phi0[I_W] = w_new
    phi0[I_IP] = e[I_IP] + dt * err
    gam_r[I_IP] = dt * err_r
    phi0[I_IV] = e[I_IV] + dt * ev
    gam_r[I_IV] = dt * ev_r
    gam_u = np.zeros(N_Z)
    gam_u[:N_PLANT] = np.asarray(bd).reshape(-1)
    return dict(phi0=phi0, gam_u=gam_u, K=K, Kr=Kr, gam_r=gam_r,
                phi=phi0 + np.outer(gam_u, K), gam=gam_r + np.outer(gam_u, Kr))


def frequency_response(phi0, gam_u, K, w, dt) -> np.ndarray:
    """Loop gain L(e^{jωΔt}) = −K (zI − Φ₀)⁻¹ Γ_u at the frequencies w (rad/s)."""
    w = np.atleast_1d(np.asarray(w, dtype=np.float64))
    z = np.exp(1j * w * dt)
    n = phi0.shape[0]
    m = z[:, None, None] * np.eye(n)[None] - phi0[None]
    rhs = np.broadcast_to(gam_u.astype(complex), (w.size, n))[..., None]
    return -(np.linalg.solve(m, rhs)[..., 0] @ K)


def bisect_log(f, lo, hi, iters=60):
    """The root of f between lo and hi (> 0, f changing sign), bisected in log scale."""
    flo = f(lo)
    for _ in range(iters):
        mid = math.sqrt(lo * hi)
        fm = f(mid)
        if (fm > 0) == (flo > 0):
            lo, flo = mid, fm
        else:
            hi = mid
    return math.sqrt(lo * hi)


def margins(phi0, gam_u, K, dt, w_min: float = 1e-2, n_freq: int = 4000) -> dict:
    """Crossovers and margins of L = −K (zI − Φ₀)⁻¹ Γ_u on [w_min, π/Δt].

    Every gain crossover (|L| = 1) and phase crossover (L real < 0, the Nyquist
    frequency included) on a log grid refined by bisection, listed in
    ``gain_crossovers`` [(ω, ∠(−L) deg)] and ``phase_crossovers`` [(ω, −20 log10 |L|)].
    phase_margin_deg = the ∠(−L) closest to 0 (the closest approach to −1 at unit
    gain; its sign says on which side, with several crossovers only locally
    meaningful), crossover_rad_s its frequency; gain_margin_db = the
    −20 log10 |L| closest to 0 dB (signed: negative where |L| > 1 there),
    phase_crossover_rad_s its frequency; gain_reduction_margin_db = the negative
    one closest to 0 (|L| > 1: a gain drop by that much reaches −1; for a
    conditionally stable loop, e.g. the full cascade's low-frequency crossing);
    open_loop_unstable_poles: eigenvalues of Φ₀
    with |z| > 1 + 1e-9.  None where a quantity does not exist.
    """
    w_nyq = math.pi / dt
    w = np.geomspace(w_min, w_nyq, n_freq)
    L = frequency_response(phi0, gam_u, K, w, dt)
    L1 = lambda x: frequency_response(phi0, gam_u, K, [x], dt)[0]
    out = dict(crossover_rad_s=None, phase_margin_deg=None, gain_margin_db=None,
               phase_crossover_rad_s=None, gain_reduction_margin_db=None,
               open_loop_unstable_poles=int(np.sum(np.abs(np.linalg.eigvals(phi0)) > 1 + 1e-9)))
    mag = np.log(np.abs(L))
    gc = []
    for i in np.nonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))[0]:
        wc = bisect_log(lambda x: math.log(abs(L1(x))), w[i], w[i + 1])
        gc.append((wc, math.degrees(np.angle(-L1(wc)))))
    if gc:
        out["crossover_rad_s"], out["phase_margin_deg"] = min(gc, key=lambda t: abs(t[1]))
    cands = [bisect_log(lambda x: L1(x).imag, w[i], w[i + 1])
             for i in np.nonzero(np.sign(L.imag[:-1]) != np.sign(L.imag[1:]))[0]
             if L.real[i] < 0 or L.real[i + 1] < 0]
    if L[-1].real < 0:
        cands.append(w_nyq)
    pc = []
    for wp in cands:
        lp = L1(wp)
        if lp.real < 0:
            pc.append((wp, -20.0 * math.log10(abs(lp))))
    down = [t for t in pc if t[1] < 0]
    if pc:
        out["phase_crossover_rad_s"], out["gain_margin_db"] = min(pc, key=lambda t: abs(t[1]))
    if down:
        out["gain_reduction_margin_db"] = max(down, key=lambda t: t[1])[1]
    out["gain_crossovers"], out["phase_crossovers"] = gc, pc
    return out


# ----------------------------------------------------------------- per joint

def load_inertia_at(params: Mapping, q) -> np.ndarray:
    """diag M(q) (n,): each joint's effective load inertia at the pose q, from the
    NumPy twin (gimbal_jax.twin.plant.mass_matrix; ``params`` as from
    twin.plant.params_from_config or model.plant.plant_model_to_numpy)."""
    from ..twin.plant import mass_matrix  # NumPy only
    return np.diag(mass_matrix(params, np.asarray(q, dtype=np.float64))).copy()


def _spectrum(phi: np.ndarray, keep) -> tuple[float, complex, np.ndarray]:
    ev = np.linalg.eigvals(phi[np.ix_(keep, keep)])
    i = int(np.argmax(np.abs(ev)))
    return float(np.abs(ev[i])), complex(ev[i]), ev


def loop_modes(params: Mapping, gains, dt: float, load_inertia, *,
               gear_loss: str = "lossless", modes=MODES, tol: float = 1e-9) -> list[dict]:
    """Linear stability of each joint's loop in the ``coupled`` and ``gap`` modes.

    params: per-joint (n,) arrays as from model.plant.plant_model_to_numpy (or
    twin.plant.params_from_config); gains: sim.controller.Gains or a dict of (n,)
    arrays with its fields; dt: control period (s); load_inertia: (n,) J_load per
    joint (kg m², e.g. :func:`load_inertia_at`); gear_loss: see the module doc.

    One dict per (joint, mode), joint-major: joint, mode, spectral_radius, stable
    (ρ < 1 − tol), dominant_eigenvalue, dominant_hz / dominant_damping (of the
    continuous equivalent s = ln z/Δt), oscillatory_radius (the largest |z| of the
    complex eigenvalues: ρ itself is often the slow real pole near the position
    PI's zero −Ki_p/Kp_p), min_damping (smallest ζ = −Re s/|s| over all
    eigenvalues), eigenvalues, decoupled_eigenvalues (the
    gap mode's coasting load, excluded from ρ; empty for coupled), the velocity
    loop's crossover_rad_s, phase_margin_deg, gain_margin_db,
    phase_crossover_rad_s, gain_reduction_margin_db, open_loop_unstable_poles,
    gain_crossovers, phase_crossovers (see :func:`margins`),
    the same with a ``full_`` prefix for the whole cascade broken at the voltage,
    nyquist_rad_s, gear_factor.
    """
    n = int(np.size(params["gear_ratio"]))
    J = np.broadcast_to(np.asarray(load_inertia, dtype=np.float64).reshape(-1), (n,))
    rows = []
    for j in range(n):
        g = _gains_of(gains, j)
        N, ke = _joint(params, "gear_ratio", j), _joint(params, "back_emf", j)
        for mode in modes:
            A, B, C = joint_plant(params, j, J[j], mode, gear_loss)
            ad, bd = discretise(A, B, dt)
            cl = closed_loop(ad, bd, C, g, dt, N, ke)
            phi = cl["phi"]
            if mode == "gap":
                rest = [i for i in range(N_Z) if i not in LOAD]
                # the load block must be fed by nothing else (block-triangular Φ)
                if np.any(phi[np.ix_(list(LOAD), rest)] != 0.0):
                    raise RuntimeError("gap mode: the load block is not decoupled")
                decoupled = np.linalg.eigvals(phi[np.ix_(list(LOAD), list(LOAD))])
            else:
                rest, decoupled = list(range(N_Z)), np.zeros(0, complex)
            rho, dom, ev = _spectrum(phi, rest)
            s = np.log(dom) / dt if dom != 0 else complex(-np.inf)
            osc = ev[np.abs(ev.imag) > 1e-12]
            sc = np.log(ev[ev != 0].astype(complex)) / dt
            row = dict(joint=j, mode=mode, spectral_radius=rho, stable=bool(rho < 1.0 - tol),
                       dominant_eigenvalue=dom, dominant_hz=abs(s) / (2 * math.pi),
                       dominant_damping=(-s.real / abs(s)) if np.isfinite(abs(s)) and abs(s) > 0
                       else None,
                       oscillatory_radius=float(np.max(np.abs(osc))) if osc.size else None,
                       min_damping=float(np.min(-sc.real / np.abs(sc))) if sc.size else None,
                       eigenvalues=ev, decoupled_eigenvalues=decoupled,
                       nyquist_rad_s=math.pi / dt,
                       gear_factor=_gear_factor(_joint(params, "efficiency", j), gear_loss))
            # velocity loop alone (position loop open) and the whole cascade, at V
            gv = dict(g, kp_pos=0.0, ki_pos=0.0, k_ff=0.0)
            clv = closed_loop(ad, bd, C, gv, dt, N, ke)
            row.update(margins(clv["phi0"], clv["gam_u"], clv["K"], dt))
            row.update({"full_" + k: v for k, v in
                        margins(cl["phi0"], cl["gam_u"], cl["K"], dt).items()})
            rows.append(row)
    return rows


def summary(rows: list[dict]) -> str:
    """A plain-text table of :func:`loop_modes` rows."""
    f = lambda v, fmt: "—" if v is None else format(v, fmt)
    lines = ["joint mode     rho       stable  wc_vel[rad/s] PM_vel[deg] GM_vel[dB] "
             "wc_full  PM_full  GM_full"]
    for r in rows:
        lines.append(
            f"{r['joint']:>5} {r['mode']:<8} {r['spectral_radius']:.6f} {str(r['stable']):<7} "
            f"{f(r['crossover_rad_s'], '13.1f')} {f(r['phase_margin_deg'], '11.1f')} "
            f"{f(r['gain_margin_db'], '10.2f')} {f(r['full_crossover_rad_s'], '8.1f')} "
            f"{f(r['full_phase_margin_deg'], '8.1f')} {f(r['full_gain_margin_db'], '8.2f')}")
    return "\n".join(lines)
