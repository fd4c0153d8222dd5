# Base motion: a small fixed-wing UAV (10-25 kg, piston engine) in light turbulence.
# One-sided PSDs per base axis (x forward/roll, y right/pitch, z down/yaw).
# Sources: [E] engineering estimates:
#   - turbulence response 0.1-3 Hz: about 2 deg/s RMS in roll, 1.5 in pitch, 1 in yaw,
#     falling at -20 dB/decade above the airframe's short-period bandwidth (the shape of
#     a Dryden-type gust spectrum filtered by the airframe);
#   - engine band 50-150 Hz: about 0.2 deg/s RMS angular, 3 m/s^2 RMS linear;
#   - gust load factor 0.1-3 Hz: about 1 m/s^2 RMS vertical.
name: small fixed-wing UAV in light turbulence
source: "[E] estimates, reasoning in the file header"
rate_psd:                 # (rad/s)^2/Hz
  frequency_hz: [0.05, 0.1, 3.0, 30.0, 50.0, 150.0, 300.0]
  x: [1.0e-5, 4.2e-4, 4.2e-4, 4.2e-6, 1.2e-7, 1.2e-7, 1.0e-9]
  y: [1.0e-5, 2.4e-4, 2.4e-4, 2.4e-6, 1.2e-7, 1.2e-7, 1.0e-9]
  z: [1.0e-5, 1.0e-4, 1.0e-4, 1.0e-6, 1.2e-7, 1.2e-7, 1.0e-9]
accel_psd:                # (m/s^2)^2/Hz
  frequency_hz: [0.05, 0.1, 3.0, 30.0, 50.0, 150.0, 300.0]
  x: [1.0e-3, 0.1, 0.1, 1.0e-3, 0.09, 0.09, 1.0e-4]
  y: [1.0e-3, 0.1, 0.1, 1.0e-3, 0.09, 0.09, 1.0e-4]
  z: [1.0e-3, 0.35, 0.35, 1.0e-3, 0.09, 0.09, 1.0e-4]
