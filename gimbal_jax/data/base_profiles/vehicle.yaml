# Base motion: a wheeled ground vehicle on rough terrain (~20 km/h), the gimbal on the
# roof.  One-sided PSDs per base axis (x forward/roll, y left/pitch, z up/yaw).
# Sources: [E] engineering estimates:
#   - body pitch/roll on the suspension 0.5-3 Hz: about 5 deg/s RMS (body modes of road
#     vehicles sit at 1-2 Hz; rough terrain gives a few degrees of pitch and roll);
#   - wheel-hop and powertrain band 10-100 Hz: about 0.5 deg/s RMS angular;
#   - linear vibration 2-200 Hz: about 0.5 g RMS vertical, half horizontally (the order
#     of MIL-STD-810H Method 514.8 ground-vehicle levels, as recalled: the standard
#     could not be opened in this offline build).
name: ground vehicle on rough terrain
source: "[E] estimates; linear levels of the order of MIL-STD-810H 514.8 (as recalled)"
rate_psd:                 # (rad/s)^2/Hz
  frequency_hz: [0.1, 0.5, 3.0, 10.0, 30.0, 100.0, 300.0]
  x: [5.0e-5, 2.7e-3, 2.7e-3, 1.0e-5, 1.0e-6, 1.0e-6, 1.0e-8]
  y: [5.0e-5, 2.7e-3, 2.7e-3, 1.0e-5, 1.0e-6, 1.0e-6, 1.0e-8]
  z: [2.0e-5, 7.0e-4, 7.0e-4, 3.0e-6, 3.0e-7, 3.0e-7, 3.0e-9]
accel_psd:                # (m/s^2)^2/Hz
  frequency_hz: [1.0, 2.0, 20.0, 200.0, 400.0]
  x: [1.0e-3, 0.06, 0.06, 0.06, 1.0e-3]
  y: [1.0e-3, 0.06, 0.06, 0.06, 1.0e-3]
  z: [1.0e-3, 0.12, 0.12, 0.12, 1.0e-3]
