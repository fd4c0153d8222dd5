# The study's experimental protocol in the simulator (issue 29 claim 8): targets moving at
# 20 deg/s (moving20, a triangle between ±60°) with a small calibrated impulse on the
# gimbal structure (S3: 0.10 N·m on every joint in [2, 2.1) s, paper Table 2) and the
# same runs with no disturbance for reference; the paper design, hybrid IK at 50 Hz,
# the paper's 8 s runs.  Run by `gimbal-jax reproduce` beside the hardware-loop run of
# the same protocol on the virtual device (gimbal_jax/studies/protocol20.py); alone:
# `gimbal-jax sweep sweeps/protocol_20dps.yaml --out runs/protocol_20dps`
description: 20 deg/s + impulse protocol (paper design, simulator)
base_config: ../configs/gimbal/two_axis.yaml
solvers: [hybrid]
scenarios: [none, S3]
trajectories: [moving20]
seeds: 8
simulation: {duration_s: 8.0, ik_rate_hz: 50}
chunk_size: 16
