"""Realistic sensing in the compiled flight core (sitl/sensors/compiled.py, autopilot/estimation/ekf_compiled.py,
sitl/dynamics/flight_kernel.py) against the readable reference (SensorSuite + EkfEstimator per control step):
the tolerance is zero, bit for bit. The compiled sensor step draws the models' noise rows and gives their samples
and state; the compiled EKF step gives EkfEstimator.update's state, covariance, history, ratios, innovations and
reading on random samples (gated and rejected fixes included); its pieces (pymap3d's geodetic2enu, math.remainder,
F P F^T written out on F's entries) equal theirs; whole Table IV flights (pid, pid-mpc with MPC_QP_SOLVER 1) on the
numba core equal the python core's sample for sample, every field (the estimate and the raw samples included),
with the same events, and the kernel flies most of their steps; `sitl fly --log`'s MAVLink telemetry between
stretches is the reference's message for message; flights with a GPS fault, with GPS checks failing mid-flight
(the kernel hands those steps to the reference), and with failsafe thresholds and a motor fault (the kernel
stops after the reading) equal it too.

The covariance prediction writes F P F^T out on F's few entries, the same sums in the same order in both; the
product is also held to the dense F @ P @ F.T to rounding.
"""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from autopilot.estimation import ekf_compiled as EC
from autopilot.estimation import ekf_core as core
from autopilot.estimation import ekf_core_compiled as ECC
from autopilot.estimation.measurements import BaroSample, GpsSample, ImuSample, MagSample, RawSensors
from autopilot.mission.qgc import load_mission
from autopilot.params import ParamStore
from sitl.dynamics.flight_kernel import FlightKernel
from sitl.dynamics.quadrotor import QuadParams, euler_to_quat
from sitl.dynamics.quadrotor_compiled import make_quadrotor
from sitl.dynamics.stretch_kernel import EXIT_NOISE, EXIT_SENSING, RD_N, SNAP_N, _snapshot
from sitl.faults import parse_inject
from sitl.sensors import SensorSuite
from sitl.sensors import compiled as SC
from sitl.sensors import normals as NR
from sitl.sensors.normals import fill_normals
from sitl.sim import (
    DEFAULT_HOME,
    SampleCollector,
    SimConfig,
    Simulation,
    fly_headless,
    run_metrics,
    wait_estimator_ready,
)

ROOT = Path(__file__).resolve().parent.parent
PLAN = ROOT / "missions" / "paper_table1.plan"


# ---------------------------------------------------------------------------------------------- the sensors
def _random_state(q, rng, t: float) -> None:
    s, a = q.s, q.a
    s[0:3] = rng.standard_normal(3) * (30.0, 30.0, 10.0) + (0.0, 0.0, 10.0)
    s[3:6] = rng.standard_normal(3) * 3.0
    s[6:10] = euler_to_quat(*(rng.standard_normal(3) * (0.3, 0.3, 3.0)))
    s[10:13] = rng.standard_normal(3) * 0.5
    s[13:17] = rng.uniform(300.0, 900.0, 4)
    a[3:6] = rng.standard_normal(3) + (0.0, 0.0, 9.8)
    a[10] = float(rng.random() < 0.1)
    q.stepped(t)


@pytest.mark.parametrize("params", [{}, {"SIM_ACC_VIB": 2.0, "SIM_GPS_RATE_HZ": 10.0, "SIM_GPS_DELAY_S": 0.0,
                                          "SIM_BARO_RATE_HZ": 200.0, "SIM_GPS_USED": 3}])
def test_compiled_sensor_step_equals_the_models(params):
    """The same seed through SensorSuite.read and through sense_step (the reference taking the steps at which
    sense_blocked asks for a new block of normals, as the kernel does): the same samples, the same model state,
    over more than one block of every sensor's normals."""
    p = ParamStore(params)
    ref, fast = (SensorSuite(p, np.random.default_rng(11), DEFAULT_HOME) for _ in range(2))
    q = make_quadrotor("numba", QuadParams.from_params(p), "euler")
    rng = np.random.default_rng(5)
    sp = SC.pack_params(fast, q)
    geo = np.array([*fast.gps.frame.geodetic_params(), 3.0])
    ss, last, gq, nk = np.zeros(SC.SS_N), np.zeros(SC.LS_N), np.zeros((SC.RING_N, SC.GQ_N)), np.zeros(4, np.int64)
    compiled = blocked = gps = 0
    for k in range(6000):
        t = k * 0.002
        _random_state(q, rng, t)
        ra = ref.read(q)
        noise = [m.noise.arr for m in (fast.imu, fast.gps, fast.baro, fast.mag)]  # (the blocks in use only)
        if None in fast.last.values() or not SC.pack_state(fast, ss, last, gq, nk) \
                or SC.sense_blocked(sp, ss, nk, gq, q.t_s, *noise):
            blocked += None not in fast.last.values()
            rb = fast.read(q)
            assert (rb.imu, rb.gps, rb.baro, rb.mag) == (ra.imu, ra.gps, ra.baro, ra.mag)
        else:
            got = SC.sense_step(sp, ss, nk, gq, last, *noise, geo, q.s, q.a, q.t_s)
            SC.unpack_state(fast, ss, last, gq, nk)
            compiled += 1
            assert bool(got & SC.GOT_GPS) == (ra.gps is not None) and bool(got & SC.GOT_BARO) == (ra.baro is not None)
            assert bool(got & SC.GOT_MAG) == (ra.mag is not None)
            gps += ra.gps is not None
        assert fast.last == ref.last
        for a, b in ((fast.imu, ref.imu), (fast.gps, ref.gps), (fast.baro, ref.baro), (fast.mag, ref.mag)):
            assert a.noise.k == b.noise.k and vars(a).keys() == vars(b).keys()
            assert all(v == vars(b)[n] for n, v in vars(a).items() if n not in ("noise", "params", "frame", "v"))
        assert fast._t_prev == ref._t_prev
    assert compiled > 5000 and blocked >= 5 and gps > 40  # both paths ran, GPS fixes delivered through the ring


def test_a_step_snapshot_holds_what_the_reading_before_it_is_made_of():
    """_snapshot before a control step's sensing: a partial one (the step cannot be taken back) holds all that
    KernelSensing.unpack reads of the step before (reading_of: the reading, the last fix's fields); a full one
    taken back restores every array the sensing and estimation may change."""
    rng = np.random.default_rng(8)
    arrays = (rng.standard_normal(SC.SS_N), rng.standard_normal(SC.LS_N), rng.standard_normal(EC.ES_N),
              rng.standard_normal(16), rng.standard_normal(RD_N), rng.standard_normal((EC.HIST_N, 6)),
              rng.integers(0, 9, 4))
    ss, last, es, x, rd, hist, nk = arrays
    last[EC.M_GPS + 10], last[EC.M_GPS + 11] = 3.0, 11.0  # (fix type and satellites: whole numbers)
    es[EC.S_HI] = 5.0
    o = SC.SS_N + SC.LS_N + EC.ES_N + 16
    for full in (False, True):
        snap, snap_nk = np.zeros(SNAP_N), np.zeros(4, dtype=np.int64)
        _snapshot(ss, last, es, x, rd, hist, nk, snap, snap_nk, False, full)
        assert EC.reading_of(snap[o:o + RD_N], snap[SC.SS_N:SC.SS_N + SC.LS_N]) == EC.reading_of(rd, last)
    kept = [a.copy() for a in arrays]
    for a in arrays:  # the step's sensing and estimation write them
        a[...] = rng.integers(-9, 9, a.shape)
    _snapshot(ss, last, es, x, rd, hist, nk, snap, snap_nk, True, True)
    r = (5 + 1) % EC.HIST_N  # (the history row the step writes next: the only one kept)
    for a, b in zip((ss, last, es, x, rd, nk), (*kept[:5], kept[6]), strict=True):
        assert np.array_equal(a, b)
    assert np.array_equal(hist[r], kept[5][r])


def test_normals_drawn_ahead_are_the_normals_drawn_on_demand():
    """_Normals.rows / consumed (the compiled sensors' view, blocks drawn ahead) interleaved with draw(): the
    same numbers in the same order as draw() alone, across block boundaries and with every row taken."""
    from sitl.sensors.models import BLOCK, _Normals

    a, b = _Normals(np.random.default_rng(8), 3), _Normals(np.random.default_rng(8), 3)
    want = [a.draw() for _ in range(7 * BLOCK + 5)]
    gen = np.random.default_rng(8)  # the generator's own stream, block after block
    assert want == np.concatenate([gen.standard_normal((BLOCK, 3)) for _ in range(8)])[:len(want)].tolist()
    got: list = []
    rng = np.random.default_rng(9)
    while len(got) < len(want):
        if rng.random() < 0.5:
            got.append(b.draw())
            continue
        need = int(rng.choice([1, 3, BLOCK - 1, BLOCK, 2 * BLOCK + 7]))
        rows = b.rows(need, fill_normals if rng.random() < 0.5 else None)  # (the kernel's fill, numpy's)
        k0 = b.k
        assert len(rows) - k0 >= need
        take = min(need if rng.random() < 0.3 else int(rng.integers(0, need + 1)), len(want) - len(got))
        got.extend(rows[k0:k0 + take].tolist())
        b.consumed(k0 + take)
    assert got == want


@pytest.mark.parametrize("path", ["pcg64", "generator"])
def test_compiled_normals_are_numpys(path, monkeypatch):
    """fill_normals gives numpy's standard_normal bit for bit and leaves the generator where numpy would: over
    ~3 million draws (the ziggurat's rare wedge and tail branches included) and shapes of each sensor's rows,
    on both its paths (PCG64's state words in place; numba's port over the bit generator, the fallback)."""
    assert NR._LAYOUT_OK  # (this numpy's PCG64 struct as normals.py reads it; else only the fallback runs)
    if path == "generator":
        monkeypatch.setattr(NR, "_LAYOUT_OK", False)
    for seed, shape in ((0, (1024, 12)), (1, (3 * 1024, 9)), (2, (1024, 2)), (3, (5, 3))):
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        a.random(), b.random()  # (a generator part way through its stream, not only a fresh one)
        for _ in range(60 if shape[0] >= 1024 else 3):
            want = a.standard_normal(shape)
            got = np.empty(shape)
            fill_normals(b, got)
            assert np.array_equal(got, want)
        assert a.bit_generator.state == b.bit_generator.state
        assert a.random() == b.random()
    with pytest.raises(ValueError, match="C-contiguous"):
        fill_normals(np.random.default_rng(0), np.empty((4, 4))[:, :2])


# ---------------------------------------------------------------------------------------------- the estimator
def test_geodetic_to_enu_equals_pymap3d():
    est = Simulation(SimConfig(sensors="realistic")).estimator
    ep = EC.pack_params(est)
    rng = np.random.default_rng(2)
    h = est.frame
    for _ in range(5000):
        lat, lon = h.lat0 + rng.normal(0.0, 0.01), h.lon0 + rng.normal(0.0, 0.01)
        alt = h.alt0 + rng.normal(0.0, 50.0)
        e, n = EC.to_enu(ep, lat, lon, alt)
        assert (e, n) == h.to_enu(lat, lon, alt)[:2]


def test_remainder_equals_math_remainder():
    rng = np.random.default_rng(3)
    for x in [*rng.uniform(-30.0, 30.0, 20000).tolist(), *(k * math.pi for k in range(-9, 10)), 0.0, -0.0]:
        r = ECC.remainder(x, 2.0 * math.pi)
        assert r == math.remainder(x, 2.0 * math.pi) and math.copysign(1.0, r) == math.copysign(1.0, math.remainder(
            x, 2.0 * math.pi))


def test_covariance_prediction_is_f_p_ft_and_the_compiled_one_equals_it():
    """ekf_core.predict_covariance against its definition (the dense F @ P @ F.T + Q, F = I + E, to rounding), and
    the compiled one against ekf_core (the same bits) on random states and covariances, one workspace for all."""
    rng = np.random.default_rng(4)
    ew = EC.workspace()
    for _ in range(500):
        x, _ = core.new_state()
        x[6:10] = euler_to_quat(*rng.standard_normal(3))
        a = rng.standard_normal((15, 15))
        pa = a @ a.T
        pb, p0 = pa.copy(), pa.copy()
        f = rng.standard_normal(3) * 5.0
        T = float(rng.uniform(0.009, 0.02))
        q = rng.uniform(1e-4, 0.5, 4).tolist()
        core.predict_covariance(x, pa, f, T, *q)
        ECC.predict_covariance(x, pb, f[0], f[1], f[2], T, *q, ew)
        assert np.array_equal(pa, pb)
        F = np.eye(15)
        F[0:3, 3:6] += np.eye(3) * T
        F[3, 7], F[3, 8], F[4, 6], F[4, 8], F[5, 6], F[5, 7] = f[2] * T, -f[1] * T, -f[2] * T, f[0] * T, f[1] * T, \
            -f[0] * T
        R = core.quat_to_rot(x)
        F[3:6, 12:15] = -R * T
        F[6:9, 9:12] = -R * T
        dense = F @ p0 @ F.T + np.diag([0.0] * 3 + [q[0] ** 2 * T] * 3 + [q[1] ** 2 * T] * 3 + [q[2] ** 2 * T] * 3
                                       + [q[3] ** 2 * T] * 3)
        np.testing.assert_allclose(pa, dense, rtol=1e-12, atol=1e-12 * np.abs(dense).max())


def test_scalar_fusion_is_the_kalman_update_and_keeps_the_covariance_exactly_symmetric():
    """ekf_core.fuse_direct against the textbook update (P - P[:, i] P[i, :] / s, x + K innov, to rounding); both
    it and the compiled one (the same bits) leave P exactly symmetric, and so does predict_covariance, so the
    filter needs no symmetrising pass; a gated-out innovation leaves the state alone."""
    rng = np.random.default_rng(9)
    ew = EC.workspace()
    for _ in range(300):
        a = rng.standard_normal((15, 15))
        pa = a @ a.T + np.eye(15)
        pa[np.tril_indices(15, -1)] = pa.T[np.tril_indices(15, -1)]  # exactly symmetric to start
        pb, p0 = pa.copy(), pa.copy()
        xa, _ = core.new_state()
        xb = xa.copy()
        i, innov, r_var = int(rng.integers(15)), float(rng.normal(0.0, 0.1)), float(rng.uniform(0.01, 1.0))
        ra = core.fuse_direct(xa, pa, i, innov, r_var, 1e9)
        rb = ECC.fuse_direct(xb, pb, i, innov, r_var, 1e9, ew[1])
        assert ra == rb and np.array_equal(pa, pb) and np.array_equal(xa, xb)
        assert np.array_equal(pa, pa.T)
        s = p0[i, i] + r_var
        np.testing.assert_allclose(pa, p0 - np.outer(p0[:, i], p0[i, :]) / s, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(xa[0:6], p0[0:6, i] / s * innov, rtol=1e-12, atol=1e-15)
        f = rng.standard_normal(3)
        core.predict_covariance(xa, pa, f, 0.01, 0.3, 0.01, 1e-3, 1e-3)
        ECC.predict_covariance(xb, pb, f[0], f[1], f[2], 0.01, 0.3, 0.01, 1e-3, 1e-3, ew)
        assert np.array_equal(pa, pb) and np.array_equal(pa, pa.T)
    x, P = core.new_state()
    P[:, :] = np.eye(15)
    before = (x.copy(), P.copy())
    assert core.fuse_direct(x, P, 2, 10.0, 0.01, 3.0) > 1.0  # 10 m against sigma ~1 m at a 3-sigma gate
    assert np.array_equal(x, before[0]) and np.array_equal(P, before[1])


def _ready_estimator():
    sim = Simulation(SimConfig(sensors="realistic", seed=4))
    wait_estimator_ready(sim)
    return sim.estimator, sim.sensors


def _raw(rng, est, t: float, frame) -> RawSensors:
    raw = RawSensors(t_s=t, on_ground=bool(rng.random() < 0.2))
    raw.imu = ImuSample(t, 0.002, tuple(rng.standard_normal(3) * 0.3),
                        tuple(rng.standard_normal(3) * 0.5 + (0.0, 0.0, 9.81)))
    if rng.random() < 0.08:
        e, n, u = (est.x[0:3] + rng.standard_normal(3) * rng.choice([0.3, 20.0])).tolist()  # some gated out
        lat, lon, alt = frame.to_geodetic((e, n, u))
        v = tuple((est.x[3:6] + rng.standard_normal(3) * rng.choice([0.1, 5.0])).tolist())
        raw.gps = GpsSample(t, lat, lon, alt, v, 0.42, 0.68, 0.05, 3, 14)
    if rng.random() < 0.1:
        raw.baro = BaroSample(t, 101325.0 * (1.0 - 2.25577e-5 * (est.baro_origin_m + est.x[2] + rng.normal(
            0.0, rng.choice([0.5, 30.0])))) ** 5.25588, 15.0)
    if rng.random() < 0.25:
        yaw = float(rng.normal(0.0, 0.5))
        raw.mag = MagSample(t, (0.25 * math.cos(yaw), -0.25 * math.sin(yaw), -0.1))
    return raw


def _m(raw: RawSensors, last: np.ndarray) -> int:
    i = raw.imu
    last[0:8] = (i.t_s, i.dt_s, *i.gyro_radps, *i.accel_mps2)
    got = 0
    if raw.gps is not None:
        g = raw.gps
        last[8:20] = (g.t_s, g.lat_deg, g.lon_deg, g.alt_m, *g.vel_enu_mps, g.eph_m, g.epv_m, g.sacc_mps,
                      g.fix_type, g.satellites)
        got |= EC.GOT_GPS
    if raw.baro is not None:
        last[20:23] = (raw.baro.t_s, raw.baro.pressure_pa, raw.baro.temperature_c)
        got |= EC.GOT_BARO
    if raw.mag is not None:
        last[23:27] = (raw.mag.t_s, *raw.mag.field_gauss)
        got |= EC.GOT_MAG
    return got


def test_compiled_ekf_step_equals_the_estimator_on_random_samples():
    """One aligned estimator using GPS, copied: random IMU, GPS (near the estimate or far off: gated out), baro
    and mag samples through EkfEstimator.update and through ekf_step; where ekf_step hands the step back (1) the
    reference must announce or change something, and the copy takes that step through EkfEstimator.update (as
    in the flight kernel, which takes back what ekf_step changed)."""
    ref, suite = _ready_estimator()
    fast, _ = _ready_estimator()
    assert np.array_equal(fast.P, ref.P)
    ep, es, rd, ew = EC.pack_params(fast), np.zeros(EC.ES_N), np.zeros(21), EC.workspace()
    last = np.zeros(EC.M_N)
    g = ref.last_gps
    last[8:20] = (g.t_s, g.lat_deg, g.lon_deg, g.alt_m, *g.vel_enu_mps, g.eph_m, g.epv_m, g.sacc_mps, g.fix_type,
                  g.satellites)
    rng = np.random.default_rng(6)
    t0 = ref.t_s
    stepped = handed = 0
    for k in range(1, 4000):
        t = t0 + k * 0.002
        raw = _raw(rng, ref, t, suite.gps.frame)
        events = len(ref.events)
        EC.pack_state(fast, es)
        got = _m(raw, last)
        x, P, hist = fast.x.copy(), fast.P.copy(), fast._hist.copy()
        rc = EC.ekf_step(ep, es, fast.x, fast.P, fast._hist, last, got, t, raw.on_ground, rd, ew)
        r = ref.update(raw)
        if rc:
            handed += 1
            assert len(ref.events) > events or not all(ref.validity())
            fast.x[:], fast.P[:], fast._hist[:] = x, P, hist
            assert fast.update(raw) == r
            fast.events.clear()
            continue
        EC.unpack_state(fast, es, raw.imu, raw.gps or fast.last_gps)
        stepped += 1
        assert EC.reading_of(rd, last) == r
        assert np.array_equal(fast.x, ref.x) and np.array_equal(fast.P, ref.P) and np.array_equal(fast._hist, ref._hist)
        assert (fast.ratio, fast.innov, fast.rejected) == (ref.ratio, ref.innov, ref.rejected)
        assert [getattr(fast, n) for n in ("t_s", "_t_pred", "_f_sum", "_f_n", "_hist_i", "_hist_t",
                                           "t_last_pos_fuse", "t_last_vel_fuse", "t_last_hgt_fuse", "t_last_imu",
                                           "t_last_mag", "last_imu", "last_gps")] == \
               [getattr(ref, n) for n in ("t_s", "_t_pred", "_f_sum", "_f_n", "_hist_i", "_hist_t",
                                          "t_last_pos_fuse", "t_last_vel_fuse", "t_last_hgt_fuse", "t_last_imu",
                                          "t_last_mag", "last_imu", "last_gps")]
    assert stepped > 3000
    assert ref.rejected["pos"] > 0 and ref.rejected["baro"] > 0 and ref.t_last_pos_fuse > t0  # both outcomes ran


# ---------------------------------------------------------------------------------------------- whole flights
MPC1 = {"MPC_QP_SOLVER": 1}


def _flight(core_name: str, controller: str, seed: int, max_s: float | None = None, faults=(), params=None,
            at=None):
    cfg = SimConfig(mission=load_mission(PLAN), core=core_name, wind="table4", controller=controller, seed=seed,
                    sensors="realistic", params={**(MPC1 if controller == "pid-mpc" else {}), **(params or {})},
                    faults=list(faults))
    sim = Simulation(cfg)
    col = SampleCollector()
    sim.sinks.append(col)

    def on_chunk():  # (t, {name: value}): parameters set in flight, between two 0.1 s chunks
        for name, value in at[1].items():
            if sim.t_s >= at[0] and sim.params[name] != value:
                sim.params.set(name, value)

    fly_headless(sim, max_sim_s=max_s, on_chunk=None if at is None else on_chunk)
    return sim, col


def _without_wall_time(internals: dict) -> dict:
    return {k: v for k, v in internals.items() if k != "solve_ms"}


def _assert_same_flight(a, b):
    (sa, ca), (sb, cb) = a, b
    assert len(ca.samples) == len(cb.samples) > 1000
    names = [f.name for f in fields(ca.samples[0]) if f.name != "internals"]
    for x, y in zip(ca.samples, cb.samples, strict=True):
        assert [getattr(x, n) for n in names] == [getattr(y, n) for n in names]
        assert _without_wall_time(x.internals) == _without_wall_time(y.internals)
    assert all(s.est_pos_m is not None and s.gps_lla is not None for s in cb.samples[-100:])
    assert (sa.touchdown_t, sa.t_s, sa.events) == (sb.touchdown_t, sb.t_s, sb.events)
    ea, eb = sa.estimator, sb.estimator
    assert np.array_equal(ea.x, eb.x) and np.array_equal(ea.P, eb.P) and np.array_equal(ea._hist, eb._hist)
    assert np.array_equal(ea.P, ea.P.T)  # a whole flight's predictions, fusions and resets keep it symmetric
    assert (ea.ratio, ea.innov, ea.rejected, ea.status()) == (eb.ratio, eb.innov, eb.rejected, eb.status())
    assert sa.sensors.last == sb.sensors.last and list(sa.sensors.gps.pending) == list(sb.sensors.gps.pending)
    assert sa.battery.state() == sb.battery.state()


@pytest.mark.slow
@pytest.mark.parametrize(("controller", "seed"), [("pid-mpc", 1), ("pid", 2)])
def test_whole_table4_flight_on_realistic_sensing_equals_the_reference(controller, seed):
    """The paper plan in Table IV wind, realistic sensing, landed: the numba core (compiled stretches with the
    sensors and the EKF inside) against the python core, bit for bit; the metrics (estimation error included)."""
    a, b = _flight("python", controller, seed), _flight("numba", controller, seed)
    _assert_same_flight(a, b)
    sa, sb = a[0], b[0]
    assert sa.autopilot.landed and sb.autopilot.landed
    fk = sb.flight_kernel
    assert isinstance(fk, FlightKernel) and fk.sensing
    # the control steps with an MPC solve are the reference's (one in div), and so are the pad's first and last
    # tenth of a second (before the first fix; aligned, until the GPS checks pass)
    solve_share = 1.0 / sb.autopilot.controller.div if controller == "pid-mpc" else 0.0
    assert fk.steps > (0.95 - solve_share) * sb.step_index
    # the sensors' normals drawn ahead of each stretch: no step handed back for a new block
    assert fk.exits[EXIT_NOISE] == 0 and fk.stalls < 20
    ma, mb = (run_metrics(sim, col, 0.0, "paper") for sim, col in (a, b))
    ma.pop("mpc"), mb.pop("mpc")
    assert ma == mb and ma["sensors"] == "realistic"


@pytest.mark.parametrize("controller", ["pid", "pid-mpc"])
def test_a_realistic_stretch_allocates_nothing_per_step(controller, monkeypatch):
    """numba's allocator counted around every compiled call of a realistic flight: each call allocates the
    same few times (its array arguments, whatever its length), so no physics or control step allocates (the
    EKF's covariance prediction and fusions work in EC.workspace())."""
    from numba.core.runtime import _nrt_python as nrt

    from sitl.dynamics import flight_kernel

    counted = []
    inner = flight_kernel.fly_stretch

    def counting(*args):
        before = nrt.memsys_get_stats_alloc()
        got = inner(*args)
        counted.append((got[0] - args[0], nrt.memsys_get_stats_alloc() - before))
        return got

    monkeypatch.setattr(flight_kernel, "fly_stretch", counting)
    was = nrt.memsys_stats_enabled()
    nrt.memsys_enable_stats()
    try:
        sim, _ = _flight("numba", controller, 5, max_s=20.0)
    finally:
        if not was:
            nrt.memsys_disable_stats()
    assert sim.flight_kernel.sensing
    longest = max(n for n, _ in counted)
    assert longest > 2000  # long stretches were flown
    assert len({a for _, a in counted}) == 1, sorted(set(counted))[-5:]


def test_short_pid_flight_on_realistic_sensing_equals_the_reference():
    a, b = _flight("python", "pid", 3, max_s=12.0), _flight("numba", "pid", 3, max_s=12.0)
    _assert_same_flight(a, b)
    fk = b[0].flight_kernel
    assert fk.stretches > 0 and fk.steps > 0.75 * b[0].step_index


def test_gps_fault_failing_gps_checks_and_parameters_set_in_flight_equal_the_reference():
    """A GPS outage at 14 s (faults active: the reference flies from the fault on); SIM_GPS_USED set below
    EKF2_REQ_NSATS at 10 s (the fixes fail the checks: the kernel hands those steps back, then the estimator's
    GPS health is the reference's to track); sensor and estimator noises set at 10 s (the kernel repacks them
    and flies on): each equals the reference for 25 s."""
    noises = {"SIM_ACC_VIB": 3.0, "SIM_GPS_H_NOISE": 0.6, "SIM_BARO_RATE_HZ": 40.0, "EKF2_BARO_NOISE": 2.0,
              "EKF2_GPS_P_NOISE": 0.8, "EKF2_ACC_NOISE": 0.5}
    # (share of the steps in stretches at least: up to 10-14 s for the first two, nearly all for the third)
    for kw, share in (({"faults": [parse_inject("14:gps:off")]}, 0.3), ({"at": (10.0, {"SIM_GPS_USED": 5})}, 0.3),
                      ({"at": (10.0, noises)}, 0.9)):
        a, b = _flight("python", "pid", 1, max_s=25.0, **kw), _flight("numba", "pid", 1, max_s=25.0, **kw)
        _assert_same_flight(a, b)
        fk = b[0].flight_kernel
        assert fk.steps > share * b[0].step_index


def test_failsafe_thresholds_and_a_motor_fault_on_realistic_sensing_equal_the_reference():
    """The kernel's exits after the reading (a fence that can act, a battery warning level crossed, the failure
    detector's attitude threshold, a motor fault due at 12 s: tests/test_flight_kernel.py's flight) on the EKF's
    estimate, pid-mpc: the first 25 s equal the reference, the events included."""
    cfg = {"faults": [parse_inject("12:motor2:0.6")],
           "params": {"GF_ACTION": 1, "GF_MAX_HOR_DIST": 500.0, "BAT_LOW_THR": 0.5, "BAT1_CAPACITY": 300.0,
                      "FD_FAIL_R": 4.0}}
    a, b = (_flight(c, "pid-mpc", 3, max_s=25.0, **cfg) for c in ("python", "numba"))
    _assert_same_flight(a, b)
    texts = [e[2] for e in a[0].events]
    assert any("battery low" in t for t in texts) and any("Critical failure" in t for t in texts)
    assert b[0].quad.thrust_factor == (1.0, 0.6, 1.0, 1.0) and b[0].flight_kernel.stretches > 10


class _Log:
    """What `sitl fly --log` records of the MAVLink services (HeadlessTelemetry) and the samples."""

    def __init__(self) -> None:
        self.msgs: list = []
        self.samples: list = []

    def mavlink(self, t_s, direction, msg) -> None:
        d = msg.to_dict()
        self.msgs.append((t_s, direction, sorted(d.items())))

    def plan_geometry(self, geometry) -> None:
        pass

    def on_sample(self, s) -> None:
        self.samples.append(s)

    def on_event(self, *event) -> None:
        pass


def test_headless_telemetry_between_stretches_equals_the_reference():
    """`sitl fly --log`'s MAVLink telemetry reads the estimator and the sensors' last samples after every 0.1 s
    chunk: on the numba core (stretches in between) every message is the python core's, field for field."""
    from sitl.headless_mavlink import HeadlessTelemetry

    logs = []
    for core_name in ("python", "numba"):
        sim = Simulation(SimConfig(mission=load_mission(PLAN), core=core_name, wind="table4", controller="pid-mpc",
                                   seed=0, sensors="realistic", params=MPC1))
        log = _Log()
        sim.sinks.append(log)
        fly_headless(sim, max_sim_s=20.0, on_chunk=HeadlessTelemetry(sim, log).tick)
        logs.append((sim, log))
    (sa, la), (sb, lb) = logs
    assert len(la.msgs) == len(lb.msgs) > 200 and la.msgs == lb.msgs
    assert any(m[2] and dict(m[2]).get("mavpackettype") == "GPS_RAW_INT" for m in lb.msgs)
    names = [f.name for f in fields(la.samples[0]) if f.name != "internals"]
    assert all([getattr(x, n) for n in names] == [getattr(y, n) for n in names]
               for x, y in zip(la.samples, lb.samples, strict=True))
    assert sb.flight_kernel.steps > 0.6 * sb.step_index


def _log_messages(path) -> dict:
    from mcap.reader import make_reader

    out: dict = {}
    with open(path, "rb") as f:
        for _s, ch, m in make_reader(f).iter_messages():
            out.setdefault(ch.topic, []).append((m.log_time, m.data))
    return out


def test_mcap_log_through_sample_blocks_equals_the_reference(tmp_path):
    """The log writer process takes a compiled stretch's samples as one block (ProcessRecorder.on_block) and
    makes the FlightSample objects itself: with the same start epoch the MCAP file holds the python core's
    messages, topic for topic, byte for byte (pid: no wall-time solve_ms in /control)."""
    from sitl.headless_mavlink import HeadlessTelemetry
    from sitl.recorder import McapRecorder

    logs = []
    for core_name in ("python", "numba"):
        sim = Simulation(SimConfig(mission=load_mission(PLAN), core=core_name, wind="table4", controller="pid",
                                   seed=4, sensors="realistic"))
        path = tmp_path / f"{core_name}.mcap"
        rec = McapRecorder(path, {"core": "same"}, sim.home, start_epoch_ns=1_700_000_000_000_000_000)
        sim.sinks.append(rec)
        fly_headless(sim, max_sim_s=20.0, on_chunk=HeadlessTelemetry(sim, rec).tick)
        rec.close(summary={"done": True})
        logs.append((sim, _log_messages(path)))
    (sa, a), (sb, b) = logs
    assert sb.flight_kernel.steps > 0.6 * sb.step_index
    assert set(a) == set(b) and len(a["/truth/state"]) > 1500 and len(a["/estimate/state"]) > 1500
    for topic in a:
        assert a[topic] == b[topic], topic


def test_disarmed_on_the_pad_and_after_the_auto_disarm_equals_the_reference():
    """Disarmed (on the pad before arming, and after the landing's auto-disarm) the kernel flies the control
    steps too: no controller, the reference is the reading at rest, the land detector and the commander's
    checks kept; 15 s on the pad, the Table IV flight, 10 s after it, pid-mpc on realistic sensing: every
    sample field and event equal to the python core's, and most of the disarmed steps in stretches."""
    runs = []
    for core_name in ("python", "numba"):
        sim = Simulation(SimConfig(mission=load_mission(PLAN), core=core_name, wind="table4", controller="pid-mpc",
                                   seed=5, sensors="realistic"))
        col = SampleCollector()
        sim.sinks.append(col)
        sim.step(15000)
        fk = sim.flight_kernel
        pad = (fk.steps if fk is not None else 0, sim.step_index)
        fly_headless(sim)
        before = fk.steps if fk is not None else 0
        sim.step(10000)
        assert not sim.autopilot.armed  # the auto-disarm after the landing (COM_DISARM_LAND)
        after = ((fk.steps if fk is not None else 0) - before, 10000)
        runs.append((sim, col, pad, after))
    (sa, ca, _, _), (sb, cb, pad, after) = runs
    assert pad[0] > 0.8 * pad[1] and after[0] > 0.7 * after[1]  # (Python: the alignment's ends; idle until disarm)
    assert sa.events == sb.events and len(ca.samples) == len(cb.samples) > 7000
    names = [f.name for f in fields(ca.samples[0]) if f.name != "internals"]
    for x, y in zip(ca.samples, cb.samples, strict=True):
        assert [getattr(x, n) for n in names] == [getattr(y, n) for n in names]
        assert {k: v for k, v in x.internals.items() if k != "solve_ms"} == \
            {k: v for k, v in y.internals.items() if k != "solve_ms"}
    assert sum(not s.armed for s in cb.samples) > 2000


@pytest.mark.parametrize("seed", [3, 11])
def test_alignment_on_the_pad_in_the_kernel_equals_the_reference(seed):
    """wait_estimator_ready on both cores: the numba core's kernel sums the alignment's samples (align_step),
    then predicts and fuses baro and mag while the GPS checks run, and hands back each fix and the step that
    completes the alignment (none offered to it twice); the python core steps 10 at a time. The same step
    reached, the same estimator (attitude from the sums, baro origin, declination, covariance), the same
    samples and events, and most of the pad's steps compiled."""
    runs = []
    for core_name in ("python", "numba"):
        sim = Simulation(SimConfig(mission=load_mission(PLAN), core=core_name, wind="table3", controller="pid",
                                   seed=seed, sensors="realistic"))
        col = SampleCollector()
        sim.sinks.append(col)
        wait_estimator_ready(sim)
        runs.append((sim, col))
    (sa, ca), (sb, cb) = runs
    assert sa.estimator.ready and sb.estimator.ready and sa.step_index == sb.step_index
    ea, eb = sa.estimator, sb.estimator
    assert np.array_equal(ea.x, eb.x) and np.array_equal(ea.P, eb.P)
    assert (ea.baro_origin_m, ea.declination_rad, ea._align_n, ea._baro_n) == \
        (eb.baro_origin_m, eb.declination_rad, eb._align_n, eb._baro_n)
    assert sa.events == sb.events and ca.events == cb.events
    assert any("alignment complete" in e[2] for e in cb.events)
    names = [f.name for f in fields(ca.samples[0]) if f.name != "internals"]
    assert len(ca.samples) == len(cb.samples) > 100
    for x, y in zip(ca.samples, cb.samples, strict=True):
        assert [getattr(x, n) for n in names] == [getattr(y, n) for n in names]
    fk = sb.flight_kernel
    assert fk.steps > 0.8 * sb.step_index and fk.exits[EXIT_SENSING] > 0 and fk.stalls == 0


def test_gps_checks_failing_on_the_pad_equal_the_reference():
    """On the pad with 5 satellites (< EKF2_REQ_NSATS: the checks fail fix after fix, the alignment completes on
    its sums), then 14 from 2 s on (the checks pass after EKF2_REQ_GPS_H): the kernel's checks while aligning
    leave the reference's reason and times (it re-runs the last fix's checks at the end of a stretch), and both
    cores reach the same step, reason, estimator and events."""
    runs = []
    for core_name in ("python", "numba"):
        sim = Simulation(SimConfig(mission=load_mission(PLAN), core=core_name, wind="table3", controller="pid",
                                   seed=4, sensors="realistic", params={"SIM_GPS_USED": 5}))
        col = SampleCollector()
        sim.sinks.append(col)
        sim.step(700)
        mid = (sim.estimator.gps_fail_reason, sim.estimator._gps_good_since, sim.estimator.aligned)
        sim.step(1300)
        late = (sim.estimator.gps_fail_reason, sim.estimator.aligned, sim.estimator.ready)
        sim.params.set("SIM_GPS_USED", 14)
        wait_estimator_ready(sim)
        runs.append((sim, col, mid, late))
    (sa, ca, ma, la), (sb, cb, mb, lb) = runs
    assert ma == mb and ma[0] == "5 satellites < EKF2_REQ_NSATS" and ma[1] is None and not ma[2]
    assert la == lb and la[1] and not la[2]
    assert sa.step_index == sb.step_index and sb.estimator.ready
    ea, eb = sa.estimator, sb.estimator
    assert np.array_equal(ea.x, eb.x) and np.array_equal(ea.P, eb.P)
    assert (ea._gps_good_since, ea.gps_fail_reason, ea.baro_origin_m) == (eb._gps_good_since, eb.gps_fail_reason,
                                                                         eb.baro_origin_m)
    assert sa.events == sb.events and ca.events == cb.events
    names = [f.name for f in fields(ca.samples[0]) if f.name != "internals"]
    assert len(ca.samples) == len(cb.samples)
    for x, y in zip(ca.samples, cb.samples, strict=True):
        assert [getattr(x, n) for n in names] == [getattr(y, n) for n in names]
    assert sb.flight_kernel.steps > 0.5 * sb.step_index
