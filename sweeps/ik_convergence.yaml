# Cold-start IK convergence (issue 29 claims 1 and 5; paper section 3, Figure 2):
# every solver from one fixed far initial guess, best pointing error per iteration and
# per objective evaluation, iterations to the plateau per target.
# Run by gimbal_jax.studies.ik_study.run_convergence (inside `gimbal-jax reproduce`).
kind: ik_convergence
gimbal: ../configs/gimbal/two_axis.yaml     # relative to this file
solvers: [fabrik, de, hybrid, pso, ga]
targets: {source: reference, count: 64, seed: 0}
initial_fraction: 0.05        # q0 = lo + 0.05 (hi - lo): (-153, -38.25) deg, every target
iterations: 200               # budget of every solver (hybrid: FABRIK + DE in total)
population: 50                # paper Table 1
fabrik_iterations: 15         # the hybrid's FABRIK stage (paper Table 1)
seed: 0
plateau: {threshold_rad: 1.0e-4}   # paper Table 1's convergence threshold; no factor rule
