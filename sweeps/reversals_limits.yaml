# Abrupt direction changes and targets near the joint limits (paper section 3.2-3.3: "DE
# excels in situations involving ... abrupt direction changes", "particularly impressive
# performance near joint limits where FABRIK tends to show oscillations"), on the paper's
# two-axis hardware and protocol (8 s, 1 kHz, IK at 50 Hz):
#   moving20, moving45: triangle waves reversing abruptly every 6 s / 2.67 s
#     (reversal_peak_deg, reversal_duration_s: sim/metrics.py R1);
#   near_limits: azimuth to 3 deg of its +170 deg stop and elevation to ~1.1 deg of its
#     -45 deg stop at the same instant (components/trajectories.py), inside the limits.
# studies/workspace_claims.py reads the runs (and the LOS traces for the oscillation
# metric).
description: abrupt reversals and targets near the joint limits (paper design)
base_config: ../configs/gimbal/two_axis.yaml
solvers: [fabrik, de, hybrid, pso, ga]
scenarios: [S1, S2, S3]
trajectories: [moving20, moving45, near_limits]
seeds: 3
simulation: {duration_s: 8.0, ik_rate_hz: 50, prediction: none, delay_steps: 0}
chunk_size: 128
