"""Loop margins from a measured frequency response (analysis/margins.py) against the
closed forms of an integrator with a delay, L(s) = K e^{−sτ} / s: crossover ω_c = K,
PM = 90° − ω_c τ, phase crossover ω_p = π / (2τ), GM = −20 log10(K / ω_p)."""
from __future__ import annotations

import math

import numpy as np

from gimbal_jax.analysis.margins import margins_from_response


def test_integrator_with_delay():
    K, tau = 2 * math.pi * 100.0, 5e-4
    f = np.geomspace(5.0, 3000.0, 400)
    s = 2j * math.pi * f
    m = margins_from_response(f, K * np.exp(-s * tau) / s)
    assert math.isclose(m["gain_crossover_hz"], 100.0, rel_tol=1e-3)
    pm = 90.0 - math.degrees(K * tau)
    assert math.isclose(m["phase_margin_deg"], pm, abs_tol=0.05)
    wp = math.pi / (2 * tau)
    assert math.isclose(m["phase_crossover_hz"], wp / (2 * math.pi), rel_tol=2e-3)
    assert math.isclose(m["gain_margin_db"], -20 * math.log10(K / wp), abs_tol=0.02)
    assert math.isclose(m["delay_margin_s"], math.radians(pm) / K, rel_tol=2e-3)


def test_no_crossover_gives_nan():
    f = np.geomspace(10.0, 100.0, 20)
    m = margins_from_response(f, 0.1 * np.ones_like(f) + 0j)
    assert all(math.isnan(v) for v in m.values())
