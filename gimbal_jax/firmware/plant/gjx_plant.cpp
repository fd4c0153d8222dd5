// Native (C++17, float64) port of the NumPy plant twin's two-axis fast path
// (gimbal_jax/twin/plant.py step_info_two_axis: _period, _FastPlant, _inv2, and the drive
// sub-step of gimbal_jax/components/drive_substep.py with the laws of drivetrain.py and
// backlash.py), for the virtual device at 4 kHz (firmware/native_plant.py loads it).
//
// A test-locked port, not a second truth: tests/test_native_plant.py checks it equals the
// NumPy PlantTwin bit for bit.  Every expression is written in the Python's operation
// order (Python evaluates a + b + c as (a + b) + c), and the library is built without
// floating-point contraction (-ffp-contract=off): an FMA would round differently.  The one
// fused multiply-add of the twin (_inv2's _fma, rounded once by math.fsum) is std::fma.
//
// Scope: n = 2 joints, a still base (omega_b = 0, no linear acceleration: R_b stays, the
// gravity in base axes g_base is handed in), both friction modes (hard: set-valued
// Coulomb; smooth: tanh secant), multirate rigid terms (rigid_every > 1: linearised once
// per group) or exact per sub-step.  The per-period drive constants that NumPy computes
// with its own exp/expm1 (decay, frac) come in precomputed (GjxPlantParams), so libm is
// used only where the twin uses Python's math module (cos, sin, exp, tanh, fma).
//
// Host only (no board runs a plant); not part of the flashed core.
#include "gjx_plant.hpp"

#include <cmath>
#include <cstddef>

namespace {

using gjx_plant::N;


struct V3 {
    double x, y, z;
};
struct M9 {
    double a[9];
};

constexpr V3 Z3{0.0, 0.0, 0.0};

inline V3 add3(V3 a, V3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline V3 sub3(V3 a, V3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline V3 scale3(V3 a, double s) { return {a.x * s, a.y * s, a.z * s}; }
inline double dot3(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline V3 cross3(V3 a, V3 b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline V3 v3(const double* p) { return {p[0], p[1], p[2]}; }

// runtime/kinematics.py _rot9: Rodrigues R = cI + s[a]x + (1 - c) a a^T, row-major.
inline M9 rot9(V3 a, double c, double s) {
    const double x = a.x, y = a.y, z = a.z, C = 1.0 - c;
    return {{c + x * x * C, x * y * C - z * s, x * z * C + y * s, y * x * C + z * s,
             c + y * y * C, y * z * C - x * s, z * x * C - y * s, z * y * C + x * s,
             c + z * z * C}};
}

// _mm9: A B, row-major 3x3.
inline M9 mm9(const M9& A, const M9& B) {
    const double* a = A.a;
    const double* b = B.a;
    return {{a[0] * b[0] + a[1] * b[3] + a[2] * b[6], a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
             a[0] * b[2] + a[1] * b[5] + a[2] * b[8], a[3] * b[0] + a[4] * b[3] + a[5] * b[6],
             a[3] * b[1] + a[4] * b[4] + a[5] * b[7], a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
             a[6] * b[0] + a[7] * b[3] + a[8] * b[6], a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
             a[6] * b[2] + a[7] * b[5] + a[8] * b[8]}};
}

// _mv9: A v.
inline V3 mv9(const M9& A, V3 v) {
    const double* a = A.a;
    return {a[0] * v.x + a[1] * v.y + a[2] * v.z, a[3] * v.x + a[4] * v.y + a[5] * v.z,
            a[6] * v.x + a[7] * v.y + a[8] * v.z};
}

// ------------------------------------------------------------------ rigid body (_FastPlant)

struct Geometry {          // _FastPlant.geometry: P, A, PC, Rc, IW per link
    V3 P[N], A[N], PC[N], Rc[N];
    M9 IW[N];
};

Geometry geometry(const GjxPlantParams& p, const double q[N]) {
    // forward kinematics T = prod Trans(o_i) Rot(axis_i, q_i)
    Geometry g;
    M9 R{{1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0}};
    V3 pos = Z3;
    for (int i = 0; i < N; ++i) {
        pos = add3(pos, mv9(R, v3(p.origins[i])));
        R = mm9(R, rot9(v3(p.axes[i]), std::cos(q[i]), std::sin(q[i])));
        const V3 r = mv9(R, v3(p.com[i]));
        g.P[i] = pos;
        g.A[i] = mv9(R, v3(p.axes[i]));
        g.PC[i] = add3(pos, r);
        g.Rc[i] = r;
        M9 I;
        for (int e = 0; e < 9; ++e) I.a[e] = p.inertia[i][e];
        const M9 Rt{{R.a[0], R.a[3], R.a[6], R.a[1], R.a[4], R.a[7], R.a[2], R.a[5], R.a[8]}};
        g.IW[i] = mm9(mm9(R, I), Rt);   // R I R^T
    }
    return g;
}

struct Jac {               // Jv[i][j] = a_j x (p_ci - P_j), j <= i
    V3 v[N][N];
};

Jac jacobians(const Geometry& g) {
    Jac J{};
    for (int i = 0; i < N; ++i)
        for (int j = 0; j <= i; ++j) J.v[i][j] = cross3(g.A[j], sub3(g.PC[i], g.P[j]));
    return J;
}

// M = sum_i m_i J_v,i^T J_v,i + J_w,i^T I_w,i J_w,i (IWa[i][k] = I_w,i a_k).
void mass_matrix(const GjxPlantParams& p, const Geometry& g, const Jac& J,
                 const V3 IWa[N][N], double M[N][N]) {
    double Mv[N][N] = {}, Mw[N][N] = {};
    for (int i = 0; i < N; ++i)
        for (int j = 0; j <= i; ++j)
            for (int k = 0; k <= i; ++k) {
                Mv[j][k] += p.mass[i] * dot3(J.v[i][j], J.v[i][k]);
                Mw[j][k] += dot3(g.A[j], IWa[i][k]);
            }
    for (int j = 0; j < N; ++j)
        for (int k = 0; k < N; ++k) M[j][k] = Mv[j][k] + Mw[j][k];
}

// h(q, qd, t) by recursive Newton-Euler with qdd = 0 (Luh, Walker & Paul 1980), gravity as
// an upward acceleration of the base; base rate wb, its derivative wbd.
void rnea(const GjxPlantParams& p, const Geometry& g, const double qd[N], V3 wb, V3 wbd,
          V3 gb, double tau[N]) {
    V3 w = wb, wd = wbd;
    V3 acc{-gb.x, -gb.y, -gb.z};
    V3 prev = Z3;
    V3 F[N], Nm[N];
    for (int i = 0; i < N; ++i) {
        const V3 d = sub3(g.P[i], prev);   // a_P = a + wd x d + w x (w x d)
        acc = add3(add3(acc, cross3(wd, d)), cross3(w, cross3(w, d)));
        const V3 aq = scale3(g.A[i], qd[i]);
        wd = add3(wd, cross3(w, aq));
        w = add3(w, aq);
        const V3 r = g.Rc[i];
        const V3 a_c = add3(add3(acc, cross3(wd, r)), cross3(w, cross3(w, r)));
        F[i] = scale3(a_c, p.mass[i]);                                    // Newton
        Nm[i] = add3(mv9(g.IW[i], wd), cross3(w, mv9(g.IW[i], w)));      // Euler, about the COM
        prev = g.P[i];
    }
    V3 f = Z3, nm = Z3;
    for (int i = N - 1; i >= 0; --i) {
        const V3 arm = (i + 1 < N) ? sub3(g.P[i + 1], g.P[i]) : Z3;
        nm = add3(add3(add3(Nm[i], cross3(g.Rc[i], F[i])), nm), cross3(arm, f));  // about P_i
        f = add3(F[i], f);
        tau[i] = dot3(g.A[i], nm);
    }
}

void rigid_terms(const GjxPlantParams& p, const double q[N], const double qd[N], V3 wb,
                 V3 wbd, V3 gb, double M[N][N], double h[N]) {
    const Geometry g = geometry(p, q);
    V3 IWa[N][N];
    for (int i = 0; i < N; ++i)
        for (int k = 0; k < N; ++k) IWa[i][k] = mv9(g.IW[i], g.A[k]);
    mass_matrix(p, g, jacobians(g), IWa, M);
    rnea(p, g, qd, wb, wbd, gb, h);
}

struct Lin {               // _FastPlant.linearisation
    double q0[N], qd0[N], mass[N][N], dmass[N][N][N], bias[N], E[N][N][N], K[N][N],
        B[N][N], c0[N];
};

// c(v)_i = sum_jk E_ijk v_j v_k (_coriolis, two joints written out).
void coriolis(const double E[N][N][N], const double v[N], double c[N]) {
    const double v0 = v[0], v1 = v[1];
    for (int i = 0; i < N; ++i)
        c[i] = ((E[i][0][0] * v0 * v0 + E[i][0][1] * v0 * v1) + E[i][1][0] * v1 * v0) +
               E[i][1][1] * v1 * v1;
}

void linearisation(const GjxPlantParams& p, const double q[N], const double qd[N], V3 wb,
                   V3 wbd, V3 gb, Lin& L) {
    const Geometry g = geometry(p, q);
    const Jac J = jacobians(g);
    V3 IWa[N][N];
    for (int i = 0; i < N; ++i)
        for (int k = 0; k < N; ++k) IWa[i][k] = mv9(g.IW[i], g.A[k]);
    mass_matrix(p, g, J, IWa, L.mass);
    rnea(p, g, qd, wb, wbd, gb, L.bias);
    // dM/dq_k and dJv/dq_k from how joint k turns the distal geometry:
    // da_j = a_k x a_j, dP_j = a_k x (P_j - P_k) (j > k), dp_ci = a_k x (p_ci - P_k),
    // d(R I R^T)_i = [a_k]x I_w - I_w [a_k]x (i >= k)
    for (int i = 0; i < N; ++i)
        for (int j = 0; j < N; ++j) {
            L.K[i][j] = 0.0;
            for (int k = 0; k < N; ++k) L.dmass[i][j][k] = 0.0;
        }
    for (int k = 0; k < N; ++k) {
        const V3 ak = g.A[k], Pk = g.P[k];
        V3 da[N], dP[N];
        for (int j = 0; j < N; ++j) {
            da[j] = j > k ? cross3(ak, g.A[j]) : Z3;
            dP[j] = j > k ? cross3(ak, sub3(g.P[j], Pk)) : Z3;
        }
        const M9 S{{0.0, -ak.z, ak.y, ak.z, 0.0, -ak.x, -ak.y, ak.x, 0.0}};
        for (int i = k; i < N; ++i) {
            const V3 dpc = cross3(ak, sub3(g.PC[i], Pk));
            V3 dJv[N];
            for (int j = 0; j <= i; ++j)
                dJv[j] = add3(cross3(da[j], sub3(g.PC[i], g.P[j])),
                              cross3(g.A[j], sub3(dpc, dP[j])));
            const M9 SI = mm9(S, g.IW[i]), IS = mm9(g.IW[i], S);
            M9 dI;
            for (int e = 0; e < 9; ++e) dI.a[e] = SI.a[e] - IS.a[e];
            const double mi = p.mass[i];
            V3 Iwda[N];
            for (int l = 0; l <= i; ++l) Iwda[l] = mv9(g.IW[i], da[l]);
            for (int j = 0; j <= i; ++j) {
                for (int l = 0; l <= i; ++l)
                    L.dmass[j][l][k] +=
                        mi * (dot3(dJv[j], J.v[i][l]) + dot3(J.v[i][j], dJv[l])) +
                        dot3(da[j], IWa[i][l]) + dot3(g.A[j], mv9(dI, g.A[l])) +
                        dot3(g.A[j], Iwda[l]);
                // G_j = -sum_i m_i g^T Jv_i[:, j]  =>  K_jk = -sum_i m_i g^T dJv_i[:, j]/dq_k
                L.K[j][k] -= mi * dot3(gb, dJv[j]);
            }
        }
    }
    for (int i = 0; i < N; ++i)
        for (int j = 0; j < N; ++j)
            for (int k = 0; k < N; ++k)
                L.E[i][j][k] = L.dmass[i][j][k] - 0.5 * L.dmass[j][k][i];
    // qd-w_b cross terms: B[:, k] = h(e_k) - h(0) - E[:, k, k] (RNEA, qdd = 0)
    const double zero[N] = {0.0, 0.0};
    double h0[N];
    rnea(p, g, zero, wb, wbd, gb, h0);
    for (int k = 0; k < N; ++k) {
        double e[N] = {0.0, 0.0}, hk[N];
        e[k] = 1.0;
        rnea(p, g, e, wb, wbd, gb, hk);
        for (int i = 0; i < N; ++i) L.B[i][k] = hk[i] - h0[i] - L.E[i][k][k];
    }
    for (int i = 0; i < N; ++i) {
        L.q0[i] = q[i];
        L.qd0[i] = qd[i];
    }
    coriolis(L.E, L.qd0, L.c0);
}

// (M, h) to first order about L (_linearised_terms_fast): M = M0 + dM/dq d,
// h = h0 + (c(qd) - c(qd0)) + B (qd - qd0) + K d, d = q - q0.
void linearised_terms(const Lin& L, const double q[N], const double qd[N], double M[N][N],
                      double h[N]) {
    const double d0 = q[0] - L.q0[0], d1 = q[1] - L.q0[1];
    const double e0 = qd[0] - L.qd0[0], e1 = qd[1] - L.qd0[1];
    for (int i = 0; i < N; ++i)
        for (int j = 0; j < N; ++j)
            M[i][j] = L.mass[i][j] + (L.dmass[i][j][0] * d0 + L.dmass[i][j][1] * d1);
    double c[N];
    coriolis(L.E, qd, c);
    for (int i = 0; i < N; ++i)
        h[i] = ((L.bias[i] + (c[i] - L.c0[i])) + (L.B[i][0] * e0 + L.B[i][1] * e1)) +
               (L.K[i][0] * d0 + L.K[i][1] * d1);
}

// _inv2: the inverse of [[a00, a01], [a10, a11]] as np.linalg.inv rounds it (LAPACK gesv:
// LU with partial pivoting, reciprocal pivots, the triangular solves with one FMA).
void inv2(const double A[N][N], double X[N][N]) {
    double a00 = A[0][0], a01 = A[0][1], a10 = A[1][0], a11 = A[1][1];
    const bool swap = std::fabs(a10) > std::fabs(a00);   // partial pivoting: row 1 first
    if (swap) {
        double t = a00; a00 = a10; a10 = t;
        t = a01; a01 = a11; a11 = t;
    }
    const double r0 = 1.0 / a00;          // L = [[1, 0], [l, 1]], U = [[a00, a01], [0, u11]]
    const double l = a10 * r0;
    const double u11 = a11 - l * a01;
    const double r1 = 1.0 / u11;
    const double x1 = -l * r1;            // right-hand side (1, 0)
    const double x0 = std::fma(-a01, x1, 1.0) * r0;
    const double z1 = r1;                 // right-hand side (0, 1)
    const double z0 = (-a01 * z1) * r0;
    if (swap) {                           // P I: the columns of I swapped
        X[0][0] = z0; X[0][1] = x0; X[1][0] = z1; X[1][1] = x1;
    } else {
        X[0][0] = x0; X[0][1] = z0; X[1][0] = x1; X[1][1] = z1;
    }
}

// ------------------------------------------------------------------ drive laws (floats)

// Python's max(a, b) / min(a, b): the first unless the second is strictly beyond it.
inline double pmax(double a, double b) { return b > a ? b : a; }
inline double pmin(double a, double b) { return b < a ? b : a; }
inline double pclip(double x, double lo, double hi) { return pmin(pmax(x, lo), hi); }
inline double psign(double x) { return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : x); }

// TwoSum (Knuth, TAOCP vol. 2 4.2.2): hi + lo + inc -> (hi', lo'), hi' + lo' exact.
inline void two_sum(double hi, double lo, double inc, double& s_out, double& lo_out) {
    const double b = lo + inc;
    const double s = hi + b;
    const double bb = s - hi;
    s_out = s;
    lo_out = (hi - (s - bb)) + (b - bb);
}

// drivetrain._tanh_over_x: tanh(x)/x, series 1 - x^2/3 below |x| < 1e-3.
inline double tanh_over_x(double x) {
    if (std::fabs(x) < 1e-3) return 1.0 - x * x / 3.0;
    return std::tanh(x) / x;
}

// drivetrain.friction_level: tau_C + tau_S exp(-(v/v_S)^2) (a zero tau_S: tau_C + 0).
inline double friction_level(double v, double coulomb, double stribeck, double vs) {
    if (stribeck == 0.0) return coulomb + 0.0;
    const double u = v / vs;
    return coulomb + stribeck * std::exp(-(u * u));
}

// drivetrain.friction_damping: secant damping tau_f(v)/v (hard mode: the viscous part).
inline double friction_damping(double v, double viscous, double coulomb, double stribeck,
                               double vs, bool smooth, double width) {
    if (!smooth) return viscous + 0.0;
    const double level = friction_level(v, coulomb, stribeck, vs);
    const double smooth_part = level * tanh_over_x(v / width) / width;
    return viscous + smooth_part;
}

// backlash.contact_torque: the unilateral law (bilateral k delta + c delta_dot, b = 0).
inline double contact_torque(double delta, double ddot, double width, double k, double c) {
    const double half = 0.5 * width;
    const double up = k * (delta - half) + c * ddot;
    const double lo = k * (delta + half) + c * ddot;
    const double tau = delta > half ? pmax(up, 0.0) : (delta < -half ? pmin(lo, 0.0) : 0.0);
    const double bilateral = k * delta + c * ddot;
    return width > 0 ? tau : bilateral;
}

// backlash.contact_midpoint, (B1)-(B3): mean contact torque over the sub-step.
inline double contact_midpoint(double delta, double s_free, double mobility, double width,
                               double k, double c, double h) {
    const double beta = 0.5 * h * h * mobility;                     // (B1)
    const double kappa = 0.5 * k + c / h;
    const double half = 0.5 * width;
    const double mid = delta + 0.5 * s_free;
    const double v = s_free / h;
    const bool up = (mid > half) && (k * (mid - half) + c * v > 0);
    const bool lo = (mid < -half) && (k * (mid + half) + c * v < 0);
    const double side = up ? 1.0 : (lo ? -1.0 : 0.0);
    const double edge = side * half;
    const double tau = (k * (delta - edge) + kappa * s_free) / (1.0 + kappa * beta);  // (B3)
    if (!(width > 0)) return tau;
    if (side == 0) return 0.0;
    const bool beyond = side * (delta + 0.5 * (s_free - beta * tau) - edge) >= 0;
    if (beyond) return tau;
    return (s_free - 2.0 * (edge - delta)) / beta;                  // grazing
}

// drivetrain.coulomb_step (one joint, hard mode): implicit set-valued Coulomb friction.
inline double coulomb_step(double v, double level, double h, double mob, bool smooth) {
    if (smooth) return v;
    const bool stick = std::fabs(v) <= mob * h * level;
    const double impulse = stick ? -v / mob : -psign(v) * h * level;
    return stick ? 0.0 : v + mob * impulse;
}

struct Drive {             // DriveState of one joint
    double q, qd, theta, omega, current, q_lo, theta_lo;
};

struct Free {              // drive_substep.FreeMotion of one joint
    double current, mean, v_term, load, motor, delta, level, inv_jh, w_free, impulse;
    bool limited;
};

struct Diag {              // drive_substep.SubstepDiagnostics of one joint
    double tau, work_abs, work_pos, elec, elec_pos, current, current_sq;
    bool limited;
};

// motor_current, friction, rotor_free (model/plant.py steps 2, 3, 5).
Free free_motion(const GjxPlantJoint& d, bool smooth, double width, double h, const Drive& x,
                 double voltage, double tau_d) {
    Free f;
    // motor_current: rl_step i(h) = i_ss + (i - i_ss) e^{-a}, mean with (1 - e^{-a})/a
    const double om = x.omega, R = d.resistance, ke = d.back_emf, lim = d.current_limit;
    const double v_drive = voltage - ke * om;
    const double i_ss = v_drive / R;
    double i_new = i_ss + (x.current - i_ss) * d.decay;
    const double i_mean = i_ss + (x.current - i_ss) * d.frac;
    f.limited = std::fabs(i_new) > lim;
    i_new = pclip(i_new, -lim, lim);
    f.current = i_new;
    f.mean = pclip(i_mean, -lim, lim);
    f.v_term = f.limited ? R * i_new + ke * om : voltage;
    // friction
    const double qd = x.qd, inv_n = d.inv_ratio;
    f.load = friction_damping(qd, d.viscous, d.coulomb, d.stribeck, d.stribeck_velocity,
                              smooth, width);
    f.delta = x.theta * inv_n - x.q;
    const double tau_c0 = smooth ? contact_torque(f.delta, om * inv_n - qd, d.backlash_width,
                                                  d.backlash_stiffness, d.backlash_damping)
                                 : 0.0;
    f.motor = friction_damping(om, 0.0, d.motor_coulomb + d.b_loss * std::fabs(tau_c0) * inv_n,
                               0.0, 1.0, smooth, width * d.gear_ratio);
    f.level = friction_level(qd, d.coulomb, d.stribeck, d.stribeck_velocity);
    // rotor_free: J_m w' = k_t i - D_m w, semi-implicit; the load's impulse
    f.inv_jh = 1.0 / (d.rotor_inertia + h * f.motor);
    f.w_free = om + h * (d.torque_constant * f.mean - f.motor * om) * f.inv_jh;
    f.impulse = h * (tau_d - f.load * x.qd);
    return f;
}

// One drive sub-step of both joints (drive_substep.drive_substep, JointFloats layout).
void drive_substep(const GjxPlantParams& p, double h, Drive x[N], const double u[N],
                   const double tau_d[N], const double M[N][N], const double bias[N],
                   Diag diag[N]) {
    const bool smooth = p.smooth > 0.5;
    Free fm[N];
    for (int j = 0; j < N; ++j) fm[j] = free_motion(p.joint[j], smooth, p.width, h, x[j], u[j],
                                                    tau_d[j]);
    // load_free: (M + h D) qd* = M qd + h (tau_d - h_bias - D qd)
    double Mh[N][N], A[N][N];
    for (int a = 0; a < N; ++a)
        for (int b = 0; b < N; ++b) Mh[a][b] = M[a][b] + (a == b ? h * fm[a].load : 0.0);
    inv2(Mh, A);
    double rhs[N], v_free[N];
    for (int a = 0; a < N; ++a) rhs[a] = fm[a].impulse - h * bias[a];
    for (int a = 0; a < N; ++a) v_free[a] = x[a].qd + ((0.0 + A[a][0] * rhs[0]) + A[a][1] * rhs[1]);
    // contact (B1)-(B3) and the rotor's stick/slip
    double tau[N], imp[N], om_new[N];
    for (int j = 0; j < N; ++j) {
        const GjxPlantJoint& d = p.joint[j];
        const Free& f = fm[j];
        const double inv_n = d.inv_ratio;
        const double mobility = d.a_rev * f.inv_jh * inv_n * inv_n + A[j][j];
        const double s_free = h * (0.5 * (x[j].omega + f.w_free) * inv_n - v_free[j]);
        tau[j] = contact_midpoint(f.delta, s_free, mobility, d.backlash_width,
                                  d.backlash_stiffness, d.backlash_damping, h);
        imp[j] = h * tau[j];
        // rotor_stick_slip: reaction -a h tau/N, Coulomb at tau_m0 + b|tau|/N
        const double level_m = d.motor_coulomb + d.b_loss * std::fabs(tau[j]) * inv_n;
        const double w_star = f.w_free - h * d.a_rev * tau[j] * inv_n * f.inv_jh;
        om_new[j] = coulomb_step(w_star, level_m, h, f.inv_jh, smooth);
    }
    // load_stick_slip: the contact impulses through A, then the coupled Coulomb step
    double kick[N], v_star[N], qd_new[N];
    for (int a = 0; a < N; ++a) {
        kick[a] = (0.0 + A[a][0] * imp[0]) + A[a][1] * imp[1];
        v_star[a] = v_free[a] + kick[a];
    }
    if (smooth) {
        for (int a = 0; a < N; ++a) qd_new[a] = v_star[a];
    } else {   // drivetrain.coulomb_step_components, one Jacobi sweep
        bool stick[N];
        double cimp[N];
        for (int i = 0; i < N; ++i) {
            const double mob = A[i][i];
            stick[i] = std::fabs(v_star[i]) <= mob * h * fm[i].level;
            cimp[i] = stick[i] ? -v_star[i] / mob : -psign(v_star[i]) * h * fm[i].level;
        }
        for (int i = 0; i < N; ++i) {
            const double v = v_star[i] + ((0.0 + A[i][0] * cimp[0]) + A[i][1] * cimp[1]);
            qd_new[i] = stick[i] ? 0.0 : v;
        }
    }
    // integrate: q+ = q + h (qd+ - kick/2), theta+ = theta + h (w + w+)/2, compensated
    for (int j = 0; j < N; ++j) {
        Drive& s = x[j];
        const Free& f = fm[j];
        double q, q_lo, th, th_lo;
        two_sum(s.q, s.q_lo, h * (qd_new[j] - 0.5 * kick[j]), q, q_lo);
        two_sum(s.theta, s.theta_lo, 0.5 * h * (s.omega + om_new[j]), th, th_lo);
        const double p_mech = tau[j] * qd_new[j];
        const double p_elec = f.v_term * f.mean;
        diag[j] = {tau[j], std::fabs(p_mech) * h, pmax(p_mech, 0.0) * h, p_elec * h,
                   pmax(p_elec, 0.0) * h, f.mean, f.mean * f.mean, f.limited};
        s = {q, qd_new[j], th, om_new[j], f.current, q_lo, th_lo};
    }
}

}  // namespace

extern "C" {

std::size_t gjx_plant_sizeof_params() { return sizeof(GjxPlantParams); }
std::size_t gjx_plant_sizeof_state() { return sizeof(GjxPlantState); }
std::size_t gjx_plant_sizeof_info() { return sizeof(GjxPlantInfo); }

// One control period dt (s) of twin/plant.py _period on the fast path: voltage (2,) V as
// commanded (saturated here at +-supply), tau_d (2,) N m on the load axes.  Advances
// *state, writes *info.  Returns 0, or -1 when rigid_every does not divide substeps.
int gjx_plant_step(const GjxPlantParams* p, GjxPlantState* st, const double* voltage,
                   const double* tau_d, double dt, GjxPlantInfo* info) {
    const int n_sub = static_cast<int>(p->substeps);
    int r = static_cast<int>(p->rigid_every);
    if (r > n_sub) r = n_sub;
    if (n_sub < 1 || r < 1 || n_sub % r) return -1;
    const double h = dt / n_sub;
    double u[N];
    for (int j = 0; j < N; ++j) {
        const double s = p->joint[j].supply_voltage;
        u[j] = voltage[j] < -s ? -s : (voltage[j] > s ? s : voltage[j]);   // np.clip
        info->voltage[j] = u[j];
        info->voltage_saturated[j] = std::fabs(voltage[j]) > s ? 1.0 : 0.0;
    }
    Drive x[N];
    for (int j = 0; j < N; ++j)
        x[j] = {st->q[j], st->qd[j], st->theta[j], st->omega[j], st->current[j], st->q_lo[j],
                st->theta_lo[j]};
    const V3 gb = v3(p->g_base);
    // per-field sums over the sub-steps, from Python's sum(): 0 + d_0 + d_1 + ...
    double tot[8][N] = {};
    Lin lin;
    for (int k = 0; k < n_sub; ++k) {
        const double q[N] = {x[0].q, x[1].q}, qd[N] = {x[0].qd, x[1].qd};
        double M[N][N], bias[N];
        if (r > 1) {   // multirate: linearised once per group (still base: w_b = 0)
            if (k % r == 0) linearisation(*p, q, qd, Z3, Z3, gb, lin);
            linearised_terms(lin, q, qd, M, bias);
        } else {
            rigid_terms(*p, q, qd, Z3, Z3, gb, M, bias);
        }
        Diag dg[N];
        drive_substep(*p, h, x, u, tau_d, M, bias, dg);
        for (int j = 0; j < N; ++j) {
            tot[0][j] += dg[j].tau;
            tot[1][j] += dg[j].work_abs;
            tot[2][j] += dg[j].work_pos;
            tot[3][j] += dg[j].elec;
            tot[4][j] += dg[j].elec_pos;
            tot[5][j] += dg[j].current;
            tot[6][j] += dg[j].current_sq;
            tot[7][j] += dg[j].limited ? 1.0 : 0.0;
        }
    }
    two_sum(st->t, st->t_lo, dt, st->t, st->t_lo);   // compensated t <- t + dt
    for (int j = 0; j < N; ++j) {
        st->q[j] = x[j].q;
        st->qd[j] = x[j].qd;
        st->theta[j] = x[j].theta;
        st->omega[j] = x[j].omega;
        st->current[j] = x[j].current;
        st->q_lo[j] = x[j].q_lo;
        st->theta_lo[j] = x[j].theta_lo;
        info->tau_drive[j] = tot[0][j] / n_sub;
        info->work_abs[j] = tot[1][j];
        info->work_pos[j] = tot[2][j];
        info->elec[j] = tot[3][j];
        info->elec_pos[j] = tot[4][j];
        info->current_mean[j] = tot[5][j] / n_sub;
        info->current_sq_mean[j] = tot[6][j] / n_sub;
        info->current_limited[j] = tot[7][j] > 0 ? 1.0 : 0.0;
    }
    return 0;
}

// The gravity torque G(q) (2,) N m holding the payload at q against the gravity g (3,)
// m/s^2 in base axes: h(q, 0) by the recursive Newton-Euler of the fast path (the
// stabilised controller's tau_g(q), twin/gimbal.py gravity_torque, which runs the general
// NumPy RNEA: equal to round-off, tests/test_native_plant.py).
void gjx_plant_gravity(const GjxPlantParams* p, const double* q, const double* g,
                       double* tau) {
    const double qv[N] = {q[0], q[1]}, zero[N] = {0.0, 0.0};
    rnea(*p, geometry(*p, qv), zero, Z3, Z3, v3(g), tau);
}

// k periods, voltage and tau_d (k, 2) each, info (k) (a benchmark's inner loop).
int gjx_plant_run(const GjxPlantParams* p, GjxPlantState* st, const double* voltage,
                  const double* tau_d, double dt, int k, GjxPlantInfo* info) {
    for (int i = 0; i < k; ++i)
        if (gjx_plant_step(p, st, voltage + 2 * i, tau_d + 2 * i, dt, info + i) != 0) return -1;
    return 0;
}

}  // extern "C"
