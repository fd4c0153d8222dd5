"""The claims' own experiments (issue 29), each run by ``gimbal-jax reproduce`` and
giving rows of the claims registry (experiments/claims.py) by the report's one verdict
rule (experiments/verdicts.py):

* :mod:`.ik_study`, :mod:`.ik_study_report`: cold-start IK convergence (error against
  iteration and evaluations, iterations to plateau) and time/work against joint count,
  population and generations (claims 1, 5, 7);
* :mod:`.ik_workspace`, :mod:`.workspace_claims`: the IK-only spread over the workspace
  and near the joint stops, the oscillation metric, two against three axes, and the
  closed-loop claims on continuous, reversing and near-limit trajectories (claims 2–4);
* :mod:`.protocol20`: the study's experimental protocol (20 °/s targets, calibrated
  impulses) in the simulator and over the hardware loop on the virtual device (claim 8).
"""
