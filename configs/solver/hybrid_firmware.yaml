# Solver parameters for the deployed hybrid: `gimbal-jax export --params
# configs/solver/hybrid_firmware.yaml [--target c]`. The defaults of hybrid.yaml (the
# paper's settings plus the 3-step polish) with DE's stall rule on: DE also stops after
# 3 generations that improve its best pointing error by no more than 1e-6 rad, so a
# target out of reach (its optimum on a joint limit) or on the azimuth axis ends after
# 3 generations instead of the whole budget of 25 (reports/benchmarks/firmware.md: the
# worst self-test solve on the emulated Cortex-M7). Measured with the NumPy runtime on
# 360 targets in every direction (158 reach DE): no status changes; 3 clamped solves end
# with a larger error (by up to 0.058 rad) than the full budget finds.
solver:
  name: hybrid
  seed: 0
  fabrik:
    tol: 1.0e-4             # rad (paper Table 1)
    max_iterations: 15      # paper Table 1
    joint_gain: [1.0]
  de:
    strategy: best1bin
    bound_rule: reinit
    pop_size: 50            # paper Table 1
    generations: 25
    F: 0.8                  # paper Table 1
    CR: 0.9                 # paper Table 1
    tol: 1.0e-4             # rad
    stall_generations: 3    # generations without an improvement > stall_tol (0 = off)
    stall_tol: 1.0e-6       # rad
  hybrid:
    n_spread: 25
    spread_deg: 0.5
    polish_steps: 3
  weights:
    motion: 0.0
    smooth: 0.0
    limit: 0.0
    margin_deg: 5.0
    roll: 0.0
    inertia: [1.0]
