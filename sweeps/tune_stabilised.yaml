# gimbal-jax tune spec: the stabilised controller of two_axis_stabilised.yaml.
# `gimbal-jax tune sweeps/tune_stabilised.yaml --out reports/tune`
description: >
  Rate- and track-loop gains of the stabilised design, tuned on the linearised
  discrete loop (S2 variance with sensor noise, S1 sensitivity, tracking and step
  errors, spectral-radius and voltage penalties) over +-20 % plant uncertainty,
  under margin constraints at the motor voltage (GM >= 6 dB, PM >= 40 deg, stable
  with one more control period of delay) on every plant sample.
base_config: ../configs/gimbal/two_axis_stabilised.yaml
start: hand_set       # the config ships the tuned gains; start from the hand-set rule
parameters: [kp_pos, ki_pos, kp_rate, ki_rate]
bounds_factor: 20
optimizer: {name: adam, learning_rate: 0.05, steps: 150, clip_norm: 1.0}
objective: {uncertainty: 0.2, rho_max: 0.97, rho_reference_hz: 1000,
            gain_margin_db: 6.0, phase_margin_deg: 40.0, delay_margin_periods: 1}
validation:
  seeds: 8
  first_seed: 1000
  scenarios: [none, S1, S2, S3]
  trajectories: [circular, moving45]
  base_profiles: [none, multirotor]   # never seen by the objective
  duration_s: 8.0
  solver: analytic
checkpoint_every: 10
