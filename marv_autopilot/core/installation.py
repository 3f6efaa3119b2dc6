"""Where MARV's sensors sit on the hull: one place for the navigator that corrects for them and the
simulated INS that reports from them.

Body-frame positions (x forward, y starboard, m) relative to the centre of mass, which is the
model's origin and the point the published state refers to. The INS reports at its IMU; the
configured lever arms (MARV system reference, §6.1) place the IMU 1.13 m ahead of the
reference point and the primary GNSS antenna 0.03 m to starboard of the IMU.
"""

MARV_IMU_POSITION = (1.13, 0.03)
MARV_GNSS1_POSITION = (1.13, 0.06)
