"""Realistic sensing's side of a compiled stretch (sitl/dynamics/flight_kernel.py, `--sensors realistic`): the
arrays the compiled sensors (sitl/sensors/compiled.py) and the compiled EKF (autopilot/estimation/ekf_compiled.py)
work on, packed from the SensorSuite and the EkfEstimator before a stretch and unpacked into them after it, so
that between stretches they hold what the reference would have left.

While neither the suite nor the estimator has stepped in Python since the last stretch (only the control of an
MPC solve step ran), the arrays still hold their state and are not packed again (`_synced`). Each sensor's
normals are drawn ahead to cover the stretch (`_Normals.rows`, numpy's ziggurat compiled: sitl/sensors/normals.py).
"""

from __future__ import annotations

import numpy as np

from autopilot.estimation import ekf_compiled as EC
from autopilot.estimation.ekf import EkfEstimator
from sitl.dynamics.stretch_kernel import RD_N, SNAP_N
from sitl.sensors import compiled as SC
from sitl.sensors.normals import fill_normals
from sitl.sensors.suite import SensorSuite


class KernelSensing:
    """The sensing arrays of one simulation's flight kernel, and their packing (`pack`, `unpack`)."""

    def __init__(self, sim, rd: np.ndarray, geo: np.ndarray) -> None:
        self.sim, self.rd = sim, rd  # (rd: the kernel's reading, which the EKF writes)
        self.ss, self.last, self.es = np.zeros(SC.SS_N), np.zeros(SC.LS_N), np.zeros(EC.ES_N)
        self.gq, self.nk = np.zeros((SC.RING_N, SC.GQ_N)), np.zeros(4, dtype=np.int64)
        self.snap, self.snap_nk, self.snap_p = np.zeros(SNAP_N), np.zeros(4, dtype=np.int64), np.zeros((15, 15))
        self.sp, self.ep = np.zeros(SC.SP_N), np.zeros(EC.EP_N)
        self.ew = EC.workspace()  # the EKF's scratch arrays (a step allocates nothing)
        self._no_est = (np.zeros(16), np.zeros((15, 15)), np.zeros((EC.HIST_N, 6)))
        self._no_noise = tuple(np.zeros((1, n)) for n in (12, 9, 2, 3))  # (placeholders: warm-up, ideal sensing)
        realistic = type(sim.sensors) is SensorSuite
        self.sgeo = np.array([*sim.sensors.gps.frame.geodetic_params(), 3.0]) if realistic else geo
        if realistic:  # each sensor's first noise block drawn through the compiled ziggurat (the same numbers)
            for m in (sim.sensors.imu, sim.sensors.gps, sim.sensors.baro, sim.sensors.mag):
                if m.noise.buf is None:
                    m.noise.rows(1, fill_normals)
        # (last IMU sample, estimator time) as the last stretch left the suite and the estimator
        self._synced: tuple | None = None

    def arrays(self, n_imu, n_gps, n_baro, n_mag, x, P, hist) -> tuple:
        """fly_stretch's sensing arguments, in its order."""
        return (self.sp, self.ss, self.nk, self.gq, self.last, n_imu, n_gps, n_baro, n_mag, self.sgeo, self.ep,
                self.es, x, P, hist, self.snap, self.snap_nk, self.snap_p, self.ew)

    def idle_arrays(self) -> tuple:
        """The same arguments with placeholders (the warm-up call, ideal sensing: never read)."""
        return self.arrays(*self._no_noise, *self._no_est)

    def parameters(self) -> None:
        """The parameter-derived arrays, after any parameter set."""
        sim = self.sim
        self.sp = SC.pack_params(sim.sensors, sim.quad)
        self.ep = EC.pack_params(sim.estimator)
        self._synced = None

    def covers(self) -> bool:
        """Whether the compiled sensors and EKF can stand for the reference's at this control step: no fault
        active, each sensor sampled once (no GPS fix yet is fine: the kernel hands back the first, the rows show
        none), the estimator in a phase the kernel covers (before flying only disarmed: the kernel keeps no
        position-loss failsafe timer)."""
        sim = self.sim
        suite, est = sim.sensors, sim.estimator
        if type(suite) is not SensorSuite or type(est) is not EkfEstimator or suite.faults.active \
                or suite._t_prev is None or any(suite.last[u] is None for u in ("imu", "baro", "mag")):
            return False
        ph = EC.phase(est)
        return ph is not None and (ph == EC.PH_FLYING or not sim.autopilot.armed)

    def _noise(self, bound: int) -> list:
        """Each sensor's normals for a stretch of `bound` steps (its rows drawn ahead to cover it: one per
        control step for the IMU, one per sample period for the others), their indices into self.nk."""
        sim, sp = self.sim, self.sp
        suite = sim.sensors
        steps_s = bound * sim.dt_s
        need = bound // sim.ctrl_div + 2
        out = []
        for j, (m, period) in enumerate(((suite.imu, 0.0), (suite.gps, sp[SC.P_GPS_PERIOD]),
                                         (suite.baro, sp[SC.P_BARO_PERIOD]), (suite.mag, sp[SC.P_MAG_PERIOD]))):
            n = need if period <= 0.0 else min(need, int(steps_s / period) + 2)
            out.append(m.noise.rows(n, fill_normals))
            self.nk[j] = m.noise.k
        return out

    def pack(self, bound: int) -> tuple | None:
        """The suite's and the estimator's state into the arrays, and the normals for `bound` steps: fly_stretch's
        sensing arguments (None: a state they cannot hold)."""
        suite, est = self.sim.sensors, self.sim.estimator
        s = self._synced
        synced = s is not None and suite.last["imu"] is s[0] and est.last_imu is s[0] and est.t_s == s[1] \
            and suite._t_prev == s[1]  # (then the arrays still hold the suite's and the estimator's state)
        if not synced:
            if not SC.pack_state(suite, self.ss, self.last, self.gq, self.nk):
                return None
            EC.pack_state(est, self.es)
            ep = self.ep
            ep[EC.P_DECL] = est.declination_rad or 0.0
            ep[EC.P_BARO_ORIGIN] = EC.nan_if_none(est.baro_origin_m)
            ep[EC.P_GOOD_SINCE] = EC.nan_if_none(est._gps_good_since)
        return self.arrays(*self._noise(bound), est.x, est.P, est._hist)

    def unpack(self, k: int, sensed: bool):
        """The arrays back into the suite and the estimator; returns the reading of the last control step that
        ran (EkfEstimator._output's). sensed: step k's sensing ran too (the state is as after it): its reading
        goes to Simulation.presensed for the reference's control of step k."""
        sim = self.sim
        suite, est = sim.sensors, sim.estimator
        imu = SC.unpack_state(suite, self.ss, self.last, self.gq, self.nk)
        EC.unpack_state(est, self.es, imu, suite.last["gps"])
        before = est if self.es[EC.S_PHASE] != EC.PH_FLYING else None  # (a stretch stays in its phase)
        est._reading = EC.reading_of(self.rd, self.last, before)
        self._synced = (imu, est.t_s)
        if not sensed:
            return est._reading
        sim.presensed = (k, est._reading)
        o = SC.SS_N + SC.LS_N + EC.ES_N + 16  # the snapshot's reading and measurements from before step k
        return EC.reading_of(self.snap[o:o + RD_N], self.snap[SC.SS_N:SC.SS_N + SC.LS_N], before)
