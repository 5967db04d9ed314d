"""Realistic sensing: the sensor models obey their physics and parameters, the EKF converges, faults land on time.

Truths only (no figure from an earlier run): a resting IMU measures gravity; GPS error spread equals its
parameter; the barometer follows the standard atmosphere; the magnetometer follows the World Magnetic Model;
the estimator aligns and its covariance shrinks; a flight is a function of its seed; an injected fault acts at
its sim time and is acked as PX4 acks it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.estimation.ekf import EkfEstimator, pressure_altitude_m
from autopilot.mission.geo import LocalFrame
from autopilot.params import ParamStore
from sitl.dynamics.quadrotor import Quadrotor, euler_to_quat
from sitl.faults import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    TYPES,
    UNITS,
    inject_failure,
    parse_inject,
)
from sitl.sensors import SensorSuite, atmosphere
from sitl.sensors.models import GpsModel, earth_field_enu_gauss
from sitl.sim import DEFAULT_HOME, SimConfig, Simulation

G = 9.81


def _resting(yaw: float = 0.0) -> Quadrotor:
    q = Quadrotor(yaw_rad=yaw)
    q.last_accel_body = (0.0, 0.0, G)  # what the dynamics report on the pad
    return q


def test_resting_imu_reads_gravity_up_in_flu_with_its_noise():
    p = ParamStore({"SIM_ACC_BIAS": 0.0, "SIM_ACC_RW": 0.0, "SIM_GYRO_BIAS": 0.0, "SIM_GYRO_RW": 0.0})
    suite = SensorSuite(p, np.random.default_rng(3), DEFAULT_HOME)
    q = _resting()
    acc, gyr = [], []
    for k in range(4000):
        q.t_s = k * 0.002
        imu = suite.read(q).imu
        acc.append(imu.accel_mps2)
        gyr.append(imu.gyro_radps)
    acc, gyr = np.array(acc), np.array(gyr)
    n = len(acc)
    sa, sg = p["SIM_ACC_NOISE"], p["SIM_GYRO_NOISE"]
    assert abs(acc[:, 2].mean() - G) < 5 * sa / math.sqrt(n)  # FLU: +g on body z (FRD would read -g)
    assert np.all(np.abs(acc[:, :2].mean(axis=0)) < 5 * sa / math.sqrt(n))
    assert np.allclose(acc.std(axis=0), sa, rtol=0.08)
    assert np.allclose(gyr.std(axis=0), sg, rtol=0.08)


def test_turn_on_bias_comes_from_the_seed():
    p = ParamStore()
    a = SensorSuite(p, np.random.default_rng(7), DEFAULT_HOME).imu.gyro_bias()
    b = SensorSuite(p, np.random.default_rng(7), DEFAULT_HOME).imu.gyro_bias()
    c = SensorSuite(p, np.random.default_rng(8), DEFAULT_HOME).imu.gyro_bias()
    assert a == b != c


def test_gps_error_spread_matches_its_parameter():
    sigma = 0.7
    p = ParamStore({"SIM_GPS_H_NOISE": sigma, "SIM_GPS_WHITE": 0.0, "SIM_GPS_TAU_S": 0.2})
    frame = LocalFrame(DEFAULT_HOME)
    gps = GpsModel(p, np.random.default_rng(11), frame)
    east = []
    t = 0.0
    for _ in range(6000):
        gps.measure(t, (0.0, 0.0, 10.0), (0.0, 0.0, 0.0))
        fix = gps.deliver(t + 1.0)
        east.append(frame.to_enu(fix.lat_deg, fix.lon_deg, fix.alt_m)[0])
        t += 1.0 / p["SIM_GPS_RATE_HZ"]
    assert abs(np.std(east) - sigma) < 0.06 * sigma
    assert abs(np.mean(east)) < 0.1 * sigma


def test_gps_fix_arrives_after_its_latency():
    p = ParamStore({"SIM_GPS_DELAY_S": 0.2})
    gps = GpsModel(p, np.random.default_rng(0), LocalFrame(DEFAULT_HOME))
    gps.measure(1.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert gps.deliver(1.19) is None
    assert gps.deliver(1.2).t_s == pytest.approx(1.2)


def test_barometer_follows_the_standard_atmosphere():
    assert atmosphere.pressure_pa(0.0) == pytest.approx(101325.0)
    assert atmosphere.pressure_pa(1000.0) == pytest.approx(89874.6, abs=1.0)  # ISA table
    assert atmosphere.pressure_pa(5000.0) == pytest.approx(54019.9, abs=5.0)
    for h in (-50.0, 2.0, 300.0, 4000.0):
        assert pressure_altitude_m(atmosphere.pressure_pa(h)) == pytest.approx(h, abs=1e-6)


def test_magnetometer_sees_the_world_magnetic_model_in_the_body_frame():
    from pygeomag import GeoMag

    r = GeoMag().calculate(glat=DEFAULT_HOME[0], glon=DEFAULT_HOME[1], alt=DEFAULT_HOME[2] / 1000, time=2026.9)
    e, n, u = earth_field_enu_gauss(*DEFAULT_HOME)
    assert math.hypot(e, n, u) == pytest.approx(r.f * 1e-5, rel=1e-9)
    assert math.degrees(math.atan2(e, n)) == pytest.approx(r.d, abs=1e-9)  # declination: east of north


def test_the_estimators_declination_lookup_is_the_world_magnetic_model_to_a_ten_thousandth_rad():
    """The flight software looks the declination up on a 0.001 deg grid (as PX4 reads a table): within 2e-5 rad of
    the model at the fix itself on the paper's coast and in Europe, within 1e-4 rad where the field turns fast
    (600 km from the south magnetic pole)."""
    from pygeomag import GeoMag

    from autopilot.estimation.ekf import declination_rad

    model, rng = GeoMag(), np.random.default_rng(8)
    for lat0, lon0, tol in ((DEFAULT_HOME[0], DEFAULT_HOME[1], 2e-5), (47.4, 8.5, 2e-5), (-60.0, 140.0, 1e-4)):
        for _ in range(40):
            lat, lon, alt = lat0 + rng.normal(0.0, 0.05), lon0 + rng.normal(0.0, 0.05), rng.uniform(-20.0, 400.0)
            exact = math.radians(model.calculate(glat=lat, glon=lon, alt=alt / 1000.0, time=2026.9).d)
            assert abs(declination_rad(lat, lon, alt) - exact) < tol


def test_sensor_parameters_take_effect_live():
    p = ParamStore({"SIM_ACC_BIAS": 0.0, "SIM_ACC_RW": 0.0})
    suite = SensorSuite(p, np.random.default_rng(1), DEFAULT_HOME)
    q = _resting()
    quiet = np.std([suite.read(q).imu.accel_mps2[0] for _ in range(2000)])
    p.set("SIM_ACC_NOISE", 1.0)
    loud = np.std([suite.read(q).imu.accel_mps2[0] for _ in range(2000)])
    assert loud == pytest.approx(1.0, rel=0.08) and quiet < 0.1


def _ground_sim(seed: int = 0, **kw) -> Simulation:
    return Simulation(SimConfig(controller="pid", sensors="realistic", seed=seed, params={"CTRL_TYPE": 0}, **kw))


def test_ekf_aligns_on_a_resting_vehicle_and_its_covariance_shrinks():
    sim = _ground_sim()
    est = sim.estimator
    assert not est.ready and not sim.estimator.update(sim.sensors.read(sim.quad)).estimator_ready
    sim.step(1300)
    assert est.ready
    p0 = np.trace(est.P)
    sim.step(8000)
    r = sim.autopilot.last_reading
    assert np.trace(est.P) < p0
    assert r.estimator_ready and r.pos_valid and r.vel_valid and r.hgt_valid and r.att_valid
    truth = sim.quad
    assert math.dist(r.pos_m, truth.pos_m) < 5 * sim.params["SIM_GPS_H_NOISE"] + 0.5
    assert abs(math.remainder(r.euler_rad[2] - truth.euler_rad()[2], 2 * math.pi)) < 0.1
    assert abs(r.euler_rad[0]) < 0.02 and abs(r.euler_rad[1]) < 0.02
    gb = np.array(est.x[10:13])
    assert np.all(np.abs(gb - np.array(sim.sensors.imu.gyro_bias())) < 2e-3)


def test_heading_alignment_at_any_yaw():
    for yaw in (-2.5, 0.4, 3.0):
        p = ParamStore()
        suite = SensorSuite(p, np.random.default_rng(5), DEFAULT_HOME)
        est = EkfEstimator(p, DEFAULT_HOME)
        q = _resting(yaw)
        q.quat = euler_to_quat(0.0, 0.0, yaw)
        for k in range(800):
            q.t_s = k * 0.002
            r = est.update(suite.read(q))
        assert est.aligned
        assert abs(math.remainder(r.euler_rad[2] - yaw, 2 * math.pi)) < 0.1


def test_flight_is_a_function_of_its_seed():
    a, b, c = _ground_sim(4), _ground_sim(4), _ground_sim(5)
    for s in (a, b, c):
        s.step(1500)
    assert a.autopilot.last_reading == b.autopilot.last_reading
    assert a.autopilot.last_reading.pos_m != c.autopilot.last_reading.pos_m


def test_gps_off_is_seen_at_its_time_and_position_goes_invalid_after_the_dead_reckoning_limit():
    sim = _ground_sim(faults=[parse_inject("3:gps:off")])
    sim.step(3010)
    est = sim.estimator
    last_fix = est.last_gps.t_s
    assert 3.0 - 1.0 / sim.params["SIM_GPS_RATE_HZ"] < last_fix <= 3.0 + 1e-9
    injected = [t for t, _, text in sim.events if text == "failure injected: gps off"]
    assert injected == [pytest.approx(3.0)]
    assert sim.autopilot.last_reading.pos_valid  # still dead-reckoning
    sim.step(3100)  # to 6.1 s: 3.1 s without GPS
    stopped = [t for t, _, text in sim.events if "GPS data stopped" in text]
    assert stopped and last_fix + 1.0 <= stopped[0] <= last_fix + 1.01  # the 1 s GPS timeout
    sim.step(int(sim.params["EKF2_NOAID_TOUT"] * 1e-3))
    r = sim.autopilot.last_reading
    assert not r.pos_valid and not r.vel_valid and r.hgt_valid and r.att_valid
    assert not r.estimator_ready and "GPS" in r.estimator_reason
    assert sim.autopilot.ready_to_fly()[0] is False


def test_injection_acks_as_px4():
    sim = _ground_sim()
    assert inject_failure(sim, UNITS["gps"], TYPES["off"]) == MAV_RESULT_DENIED  # SYS_FAILURE_EN = 0
    sim.params.set("SYS_FAILURE_EN", 1)
    assert inject_failure(sim, UNITS["gps"], TYPES["off"]) == MAV_RESULT_ACCEPTED
    assert inject_failure(sim, UNITS["servo"], TYPES["off"]) == MAV_RESULT_UNSUPPORTED
    assert inject_failure(sim, UNITS["baro"], TYPES["slow"]) == MAV_RESULT_UNSUPPORTED
    assert inject_failure(sim, UNITS["motor"], TYPES["off"], 2) == MAV_RESULT_ACCEPTED
    assert sim.quad.thrust_factor == (1.0, 0.0, 1.0, 1.0)
    assert inject_failure(sim, UNITS["motor"], TYPES["ok"], 0) == MAV_RESULT_ACCEPTED
    assert sim.quad.thrust_factor == (1.0, 1.0, 1.0, 1.0)


def test_partial_motor_thrust_scales_its_lift():
    q = Quadrotor()
    w = (600.0, 600.0, 600.0, 600.0)
    full = q.inputs(w)[0]
    q.thrust_factor = (0.5, 1.0, 1.0, 1.0)
    assert q.inputs(w)[0] == pytest.approx(full * 7 / 8)


def test_stuck_baro_repeats_its_last_value():
    sim = _ground_sim(faults=[parse_inject("1.5:baro:stuck")])
    seen = []
    for _ in range(1000):
        sim.step(2)
        b = sim.sensors.last["baro"]
        if b is not None and b.t_s > 1.6:
            seen.append(b.pressure_pa)
    assert len(seen) > 5 and len(set(seen)) == 1


@pytest.mark.parametrize("text, why", [
    ("22:gps", "expected T:UNIT:TYPE"), ("x:gps:off", "not a number"), ("5:lidar:off", "unknown unit"),
    ("5:gps:melt", "unknown type"), ("5:gps:0.5", "thrust factor"), ("5:motor9:off", "instance"),
])
def test_inject_spec_errors_are_one_line(text, why):
    with pytest.raises(ValueError, match=why):
        parse_inject(text)


def test_inject_spec_forms():
    f = parse_inject("30:motor1:0.5")
    assert (f.t_s, f.unit, f.ftype, f.instance, f.value) == (30.0, UNITS["motor"], TYPES["wrong"], 1, 0.5)
    g = parse_inject("22:gps:off")
    assert (g.unit, g.ftype, g.instance, g.value) == (UNITS["gps"], TYPES["off"], 0, None)


def test_gyro_off_invalidates_the_attitude():
    sim = _ground_sim(faults=[parse_inject("2:gyro:off")])
    sim.step(2000)
    assert sim.autopilot.last_reading.att_valid
    sim.step(1000)
    r = sim.autopilot.last_reading
    assert not r.att_valid and not r.pos_valid and not r.estimator_ready
    assert sim.estimator.status()["flags"] & 1 == 0  # ESTIMATOR_ATTITUDE cleared (AHRS bit follows)
