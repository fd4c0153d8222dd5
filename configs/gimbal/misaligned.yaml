# A two-axis gimbal with assembly errors, for benchmarks and tests of the iterative solvers:
# elevation axis turned 2 deg about z (not perpendicular to the camera's nominal LOS),
# camera boresight turned 1 deg in azimuth, 1 cm lateral offset of the elevation axis.
# The LOS is then not perpendicular to the elevation axis, so no closed form applies
# (the analytic solver refuses it).  Geometry values are an engineering example [E].
gimbal:
  joints:
    - {name: azimuth,   axis: [0, 0, 1], origin: [0.0, 0.0, 0.0], limits_deg: [-170, 170]}
    - name: elevation
      axis: [0.0348994967, 0.9993908270, 0.0]        # 2 deg about z
      origin: [0.03, 0.01, 0.05]
      limits_deg: [-45, 90]
  camera:
    origin: [0.02, 0.0, 0.01]
    los: [0.9998476952, 0.0174524064, 0.0]            # 1 deg boresight error
    up: [0, 0, 1]
