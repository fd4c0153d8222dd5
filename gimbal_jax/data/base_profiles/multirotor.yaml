# Base motion: a small multirotor (2-5 kg camera drone) in hover, the gimbal mounted on
# the airframe behind elastomer vibration isolators.  One-sided PSDs per base axis
# (x forward/roll, y right/pitch, z down/yaw), interpolated log-log (components/base_motion.py).
# Sources: [E] engineering estimates, no measured data of a specific airframe:
#   - attitude-loop wobble 0.5-5 Hz: about 1 deg/s RMS in roll and pitch (the order of the
#     hover rate noise in PX4/ArduPilot-class flight logs), half of that in yaw;
#   - propeller blade-pass band 80-250 Hz behind the isolators: about 0.5 deg/s RMS angular
#     and 2 m/s^2 RMS linear (isolator corner ~20 Hz);
#   - position-hold drift 0.1-2 Hz: about 0.3 m/s^2 RMS horizontal, 0.2 vertical.
# Integrated (components/base_motion.band_variance): see `gimbal-jax base-profile`.
name: multirotor in hover (isolated gimbal mount)
source: "[E] estimates, reasoning in the file header"
rate_psd:                 # (rad/s)^2/Hz
  frequency_hz: [0.1, 0.5, 5.0, 20.0, 80.0, 120.0, 180.0, 250.0, 400.0]
  x: [1.0e-6, 6.8e-5, 6.8e-5, 1.0e-6, 2.0e-7, 6.0e-7, 6.0e-7, 2.0e-7, 1.0e-9]
  y: [1.0e-6, 6.8e-5, 6.8e-5, 1.0e-6, 2.0e-7, 6.0e-7, 6.0e-7, 2.0e-7, 1.0e-9]
  z: [2.5e-7, 1.7e-5, 1.7e-5, 2.5e-7, 5.0e-8, 1.5e-7, 1.5e-7, 5.0e-8, 2.5e-10]
accel_psd:                # (m/s^2)^2/Hz
  frequency_hz: [0.1, 2.0, 10.0, 80.0, 120.0, 180.0, 250.0, 400.0]
  x: [0.05, 0.05, 1.0e-4, 5.0e-3, 3.0e-2, 3.0e-2, 5.0e-3, 1.0e-5]
  y: [0.05, 0.05, 1.0e-4, 5.0e-3, 3.0e-2, 3.0e-2, 5.0e-3, 1.0e-5]
  z: [0.02, 0.02, 1.0e-4, 5.0e-3, 3.0e-2, 3.0e-2, 5.0e-3, 1.0e-5]
