"""Rows of the one parameter table (`autopilot/params.py` appends them) for sensing: the simulated sensors
(SIM_*, the world's truth about its sensors, read only by `sitl/sensors/`), the estimator (EKF2_*, what the
flight software believes about them, PX4's names and defaults) and failure injection (SYS_FAILURE_EN).

Every figure and its source is in docs/sensing.md. Rows: (name, type, default, min, max, unit, description).
"""

from __future__ import annotations

R, I = "REAL32", "INT32"

SENSING_ROWS: tuple[tuple, ...] = (
    # --- simulated IMU (PX4 gz x500 / SIH figures; InvenSense ICM-42688-P datasheet) ---
    ("SIM_IMU_RATE_HZ", R, 500.0, 100.0, 1000.0, "Hz", "Simulated IMU rate (capped by the control rate)"),
    ("SIM_GYRO_NOISE", R, 1.1e-3, 0.0, 1.0, "rad/s", "Gyro white noise per sample (1 sigma)"),
    ("SIM_GYRO_RW", R, 1.0e-4, 0.0, 0.1, "rad/s/sqrt(s)", "Gyro bias random walk"),
    ("SIM_GYRO_BIAS", R, 3.0e-3, 0.0, 0.5, "rad/s", "Gyro turn-on bias (1 sigma per axis, drawn from the seed)"),
    ("SIM_ACC_NOISE", R, 1.6e-2, 0.0, 5.0, "m/s^2", "Accelerometer white noise per sample (1 sigma)"),
    ("SIM_ACC_RW", R, 1.0e-3, 0.0, 1.0, "m/s^2/sqrt(s)", "Accelerometer bias random walk"),
    ("SIM_ACC_BIAS", R, 0.05, 0.0, 2.0, "m/s^2", "Accelerometer turn-on bias (1 sigma per axis, from the seed)"),
    ("SIM_ACC_VIB", R, 0.0, 0.0, 20.0, "m/s^2", "Vibration noise at full rotor speed (scales with (w/wmax)^2)"),
    # --- simulated GNSS (PX4 SensorGpsSim structure; u-blox class figures) ---
    ("SIM_GPS_RATE_HZ", R, 8.0, 1.0, 20.0, "Hz", "GPS solution rate (PX4 SensorGpsSim: 8 Hz)"),
    ("SIM_GPS_DELAY_S", R, 0.11, 0.0, 1.0, "s", "GPS latency (time of validity to delivery)"),
    ("SIM_GPS_H_NOISE", R, 0.3, 0.0, 20.0, "m", "GPS horizontal wandering error (Gauss-Markov, 1 sigma/axis)"),
    ("SIM_GPS_V_NOISE", R, 0.45, 0.0, 30.0, "m", "GPS vertical wandering error (Gauss-Markov, 1 sigma)"),
    ("SIM_GPS_TAU_S", R, 30.0, 0.1, 3600.0, "s", "GPS error correlation time (Gauss-Markov)"),
    ("SIM_GPS_WHITE", R, 0.05, 0.0, 10.0, "m", "GPS white position noise per fix (1 sigma)"),
    ("SIM_GPS_VELNOISE", R, 0.05, 0.0, 5.0, "m/s", "GPS velocity noise (1 sigma per axis)"),
    ("SIM_GPS_USED", I, 14, 0, 50, "", "Satellites used (PX4 SIM_GPS_USED; < 4: no fix)"),
    # --- simulated barometer (PX4 SensorBaroSim; TE MS5611 datasheet) ---
    ("SIM_BARO_RATE_HZ", R, 20.0, 1.0, 200.0, "Hz", "Barometer rate (PX4 SensorBaroSim: 20 Hz)"),
    ("SIM_BARO_NOISE", R, 1.0, 0.0, 100.0, "Pa", "Barometer white noise (1 sigma; PX4: 1 Pa)"),
    ("SIM_BARO_DRIFT", R, 0.1, 0.0, 10.0, "Pa/sqrt(s)", "Barometer drift (random walk)"),
    # --- simulated magnetometer (PX4 SensorMagSim; field from the WMM via pygeomag) ---
    ("SIM_MAG_RATE_HZ", R, 50.0, 1.0, 200.0, "Hz", "Magnetometer rate (PX4 SensorMagSim: 50 Hz)"),
    ("SIM_MAG_NOISE", R, 0.02, 0.0, 1.0, "gauss", "Magnetometer noise (1 sigma per axis; PX4: 0.02 G)"),
    # --- estimator (PX4 EKF2 names and defaults unless noted) ---
    ("EKF2_GYR_NOISE", R, 0.015, 0.0001, 0.1, "rad/s", "Rate gyro noise for covariance prediction"),
    ("EKF2_ACC_NOISE", R, 0.35, 0.01, 1.0, "m/s^2", "Accelerometer noise for covariance prediction"),
    ("EKF2_GYR_B_NOISE", R, 0.001, 0.0, 0.01, "rad/s^2", "Process noise for gyro bias prediction"),
    ("EKF2_ACC_B_NOISE", R, 0.003, 0.0, 0.01, "m/s^3", "Process noise for accelerometer bias prediction"),
    ("EKF2_GPS_P_NOISE", R, 0.5, 0.01, 10.0, "m", "Measurement noise for GPS position"),
    ("EKF2_GPS_V_NOISE", R, 0.3, 0.01, 5.0, "m/s", "Measurement noise for GPS velocity"),
    ("EKF2_GPS_P_GATE", R, 5.0, 1.0, 100.0, "SD", "Gate size for GPS horizontal position fusion"),
    ("EKF2_GPS_V_GATE", R, 5.0, 1.0, 100.0, "SD", "Gate size for GPS velocity fusion"),
    ("EKF2_GPS_DELAY", R, 110.0, 0.0, 300.0, "ms", "GPS measurement delay relative to IMU"),
    ("EKF2_BARO_NOISE", R, 3.5, 0.01, 15.0, "m", "Measurement noise for barometric altitude"),
    ("EKF2_BARO_GATE", R, 5.0, 1.0, 100.0, "SD", "Gate size for barometric height fusion"),
    ("EKF2_HEAD_NOISE", R, 0.3, 0.01, 1.0, "rad", "Measurement noise for magnetic heading fusion"),
    ("EKF2_HDG_GATE", R, 2.6, 1.0, 100.0, "SD", "Gate size for magnetic heading fusion"),
    ("EKF2_NOAID_TOUT", I, 5000000, 500000, 10000000, "us", "Maximum inertial dead-reckoning time"),
    ("EKF2_REQ_EPH", R, 3.0, 2.0, 100.0, "m", "Required EPH to use GPS"),
    ("EKF2_REQ_NSATS", I, 6, 4, 12, "", "Required satellite count to use GPS"),
    ("EKF2_REQ_GPS_H", R, 1.0, 0.0, 30.0, "s", "Required GPS health time on startup (PX4: 10 s)"),
    ("EKF2_GBIAS_INIT", R, 0.1, 0.0, 0.2, "rad/s", "1-sigma initial gyro bias uncertainty"),
    ("EKF2_ABIAS_INIT", R, 0.2, 0.0, 0.5, "m/s^2", "1-sigma initial accelerometer bias uncertainty"),
    # --- failure injection (PX4) ---
    ("SYS_FAILURE_EN", I, 0, 0, 1, "", "Enable failure injection (MAV_CMD_INJECT_FAILURE)"),
)
