# Solver parameters for `gimbal-jax export --params configs/solver/hybrid.yaml`.
# The hybrid FABRIK -> DE -> LM polish at the paper's settings (Table 1) plus our
# 3-step Levenberg-Marquardt polish; every key is optional (these are the defaults).
solver:
  name: hybrid              # hybrid | fabrik | de
  seed: 0                   # seed of the runtime's numpy Generator
  fabrik:
    tol: 1.0e-4             # rad (paper Table 1)
    max_iterations: 15      # paper Table 1
    joint_gain: [1.0]       # 1 or one per joint
  de:
    strategy: best1bin      # rand1bin | best1bin | current_to_best1bin
    bound_rule: reinit      # reinit | reflect | midpoint | clip
    pop_size: 50            # paper Table 1
    generations: 25
    F: 0.8                  # paper Table 1
    CR: 0.9                 # paper Table 1
    tol: 1.0e-4             # rad
    stall_generations: 0    # stop after this many generations that improve the best error
                            # by <= stall_tol (0 = off, the paper's; hybrid_firmware.yaml: 3)
    stall_tol: 1.0e-6       # rad
  hybrid:
    n_spread: 25            # members drawn around the FABRIK seed (default pop_size/2)
    spread_deg: 0.5
    polish_steps: 3         # 0 = the hybrid as published
  weights:                  # objective weights (0 = the paper's objective: pointing error)
    motion: 0.0
    smooth: 0.0
    limit: 0.0
    margin_deg: 5.0
    roll: 0.0
    inertia: [1.0]
