# Base motion: a ~1000 t vessel in a moderate sea (sea state 4), the gimbal on a mast.
# One-sided PSDs per base axis (x forward/roll, y starboard/pitch, z down/yaw).
# Sources: [E] engineering estimates:
#   - roll at periods 8-12 s, about +-5 deg: 2 deg/s RMS rate in 0.06-0.2 Hz; pitch about
#     a third of it, yaw a fifth (the usual ordering of ship motions in moderate seas);
#   - hull and machinery vibration 5-50 Hz: about 0.05 deg/s RMS;
#   - heave and surge 0.06-0.2 Hz: about 0.5 m/s^2 RMS vertical; machinery 10-100 Hz
#     0.1 m/s^2 RMS.
name: ship in a moderate sea (sea state 4)
source: "[E] estimates, reasoning in the file header"
rate_psd:                 # (rad/s)^2/Hz
  frequency_hz: [0.03, 0.06, 0.2, 0.5, 5.0, 50.0, 200.0]
  x: [1.0e-5, 8.7e-3, 8.7e-3, 1.0e-7, 1.6e-8, 1.6e-8, 1.0e-10]
  y: [1.0e-6, 1.0e-3, 1.0e-3, 1.0e-8, 1.6e-8, 1.6e-8, 1.0e-10]
  z: [4.0e-7, 3.5e-4, 3.5e-4, 5.0e-9, 1.6e-8, 1.6e-8, 1.0e-10]
accel_psd:                # (m/s^2)^2/Hz
  frequency_hz: [0.03, 0.06, 0.2, 0.5, 10.0, 100.0, 200.0]
  x: [1.0e-4, 0.3, 0.3, 1.0e-5, 1.0e-4, 1.0e-4, 1.0e-6]
  y: [1.0e-4, 0.3, 0.3, 1.0e-5, 1.0e-4, 1.0e-4, 1.0e-6]
  z: [1.0e-4, 1.8, 1.8, 1.0e-5, 1.0e-4, 1.0e-4, 1.0e-6]
