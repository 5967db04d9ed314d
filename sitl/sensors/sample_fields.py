"""The realistic-sensing fields of a FlightSample: the estimate and the latest raw sample of each sensor
(logged on /estimate/state and /sensors/raw, logformat/schema.py)."""

from __future__ import annotations


def fill_sensing(s, reading, estimator, last: dict) -> None:
    if reading is not None:
        s.est_pos_m, s.est_vel_mps, s.est_quat = reading.pos_m, reading.vel_mps, reading.quat
        s.est_euler_rad = reading.euler_rad
        s.est_flags = estimator.flags()
    imu, gps, baro, mag = last.get("imu"), last.get("gps"), last.get("baro"), last.get("mag")
    if imu is not None:
        s.imu_t_s, s.imu_gyro_radps, s.imu_accel_mps2 = imu.t_s, imu.gyro_radps, imu.accel_mps2
    if gps is not None:
        s.gps_t_s, s.gps_lla, s.gps_vel_mps = gps.t_s, (gps.lat_deg, gps.lon_deg, gps.alt_m), gps.vel_enu_mps
        s.gps_eph_m, s.gps_epv_m, s.gps_satellites, s.gps_fix = gps.eph_m, gps.epv_m, gps.satellites, gps.fix_type
    if baro is not None:
        s.baro_t_s, s.baro_pa, s.baro_temp_c = baro.t_s, baro.pressure_pa, baro.temperature_c
    if mag is not None:
        s.mag_t_s, s.mag_gauss = mag.t_s, mag.field_gauss
