# IK complexity (issue 29 claim 7; paper section 3: FABRIK O(n), DE O(G N D)):
# time per solve against joints (synthetic revolute chains), DE population and
# generations, fixed work (tolerance off), plus exact traced-work and evaluation counts.
# Run by gimbal_jax.studies.ik_study.run_complexity (inside `gimbal-jax reproduce`).
kind: ik_complexity
joints: [2, 3, 4, 6]     # FABRIK compiles grow ~n² (unrolled sweeps): 8 joints cost ~30 s
populations: [10, 50, 200]
generations: [10, 25, 50]
population: 50          # N while n or G vary (paper Table 1)
generation: 25          # G while n or N vary (paper Table 3: DE 25 iterations)
base_joints: 2          # n while N or G vary
fabrik_iterations: 15   # paper Table 1
batch: 64
calls: 3
repeats: 5
seed: 0
