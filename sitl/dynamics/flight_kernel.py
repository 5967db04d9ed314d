"""The compiled flight core: many control periods of a headless flight in one numba call (`--core numba`).

Per physics step, exactly as `Simulation.step` (sitl/sim.py, the reference) does it: at a control step the ideal
sensor reading (the true state, as sitl/sensors/ideal.py hands it over), the guidance sample (eq. 18-19), the PID
cascade (eq. 13) and the mixer (autopilot/control/compiled.py: the flight software's kernels); at a sample step
the world's battery (sitl/battery.py), the flight software's battery estimate and one sample row; then the wind
of that step (evaluated for the whole stretch beforehand: the wind model declares `position_free`) and the
dynamics (eq. 1-5, sitl/dynamics/kernels.py). The kernel returns to Python whenever the reference's discrete
logic must decide (autopilot/stretch.py lists it: the end of the guidance element, i.e. waypoint acceptance and
every stage or mode change; ground contact, i.e. touchdown and the land detector; a battery level or the
failure detector about to act; a fault due; a fence check that could act; the end of the window asked for), and
the reference then takes that step. Samples go to the sinks as the reference's FlightSample objects.

pid-mpc with its compiled upper level (MPC_QP_SOLVER 1, autopilot/control/mpc_compiled.py) runs in the kernel:
per control step the PID's outer loop (eq. 13, a_PID), the rotor model and disturbance observer
(`mpc_observe`), every MPC_RATE_HZ period the solve (eq. 14-17, `mpc_solve`, timed on perf_counter's clock by
autopilot/control/wall_clock.py, the wall-time budget applied as there), the correction delta and the PID's
inner loops and mixer on a_PID + delta, as `AdaptivePidMpc._update_compiled` does; the solves are recorded
and counted by `AdaptivePidMpc.stretch_solved` after the stretch. The kernel stops before a controller reset
(idle on the ground), and when its record of solves is full, and AdaptivePidMpc takes that step. The sample
rows carry a_PID, delta, d_hat and the last solve's time, status, fallback and iterations; the gains stay as
they are over a stretch.

Realistic sensing (`--sensors realistic`, the default of `sitl fly`): at a control step the reading is the
onboard EKF's instead of the true state: the world's sensors sample the state (sitl/sensors/compiled.py:
SensorSuite.read with its models' noise rows, read from their numpy blocks), the estimator updates on those
samples only (autopilot/estimation/ekf_compiled.py: EkfEstimator.update, ekf_core's maths) and hands the
reading over; the sample rows carry the estimate and the latest raw samples (fill_sensing's fields). The
kernel covers it while nothing discrete happens: no fault active, the estimator aligned, using GPS with its
checks passed and every validity flag true; and disarmed before that, the alignment's sums on the pad and the
steps after it while the GPS checks run (ekf_compiled.phase; each fix and the alignment's last step are the
reference's). Each sensor's normals are drawn ahead to cover the stretch (`_Normals.rows`). A step at which
the reference would decide (more normals needed than drawn ahead, a GPS ring full, a GPS fix failing the
checks, a GPS timeout, a fusion timeout EKF2_NOAID_TOUT about to change a flag) is taken back (the sensing
state saved before it) and the reference takes it whole; at a step that stops after the reading (the guidance
element's end, a check that may act) the sensing stands and the reference takes the step on from its control
with the kernel's reading (`Simulation.presensed`; the step is always the next one the loop takes). KernelSensing
(sitl/dynamics/kernel_sensing.py) packs and unpacks the arrays: after a stretch the suite, its
models and the estimator hold what the reference would have left (x, P and the history are the estimator's own
arrays, updated in place); while neither steps in Python between two stretches (only the control of an MPC
solve step ran) they are not packed again.

Disarmed (on the pad before arming, after the auto-disarm; Autopilot.stretch_idle) a control step runs no
controller: the reference is the reading at rest ("ground"), the output nothing, the rows carry no internals;
the land detector and the commander's checks as armed.

What the kernels do not cover keeps the per-period loop (sitl/dynamics/period.py) or the reference: ideal
sensors with noise, realistic sensing with a fault active or the estimator not flying in flight (a GPS
outage, failing GPS checks) and on the pad before the first fix arrives, pid-mpc with the Python/OSQP upper level
(MPC_QP_SOLVER 0), wind that reads the position (Dryden), other modes. A linked vehicle (`sitl run`) is
covered: the kernel stops before the data-link timeout could act, and applies a real-time solve's wall-time
budget as the reference does. tests/test_flight_kernel.py and tests/test_flight_kernel_sensing.py hold whole
flights equal to the reference bit for bit.

This module is the Python side (FlightKernel: packing the state, a stretch, its samples and the state it
leaves); the compiled stretch itself, `fly_stretch` and its layouts, is sitl/dynamics/stretch_kernel.py.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot import battery_compiled as BC
from autopilot.autopilot import IDLE_RADPS, LAND_CONFIRM_S
from autopilot.commander import FENCE_CHECK_S
from autopilot.control import compiled as C
from autopilot.control import mpc_compiled as mc
from autopilot.control.mpc import AdaptivePidMpc
from autopilot.control.pid import PidCascade
from autopilot.estimation.ekf import EkfEstimator, PassThroughEstimator
from autopilot.navigator import LANDED_CONFIRM_S, Touchdown
from autopilot.types import ControlOutput, RefSample, SensorReading
from sitl.dynamics.kernel_sensing import KernelSensing
from sitl.dynamics.period import step_periods
from sitl.dynamics.sample_block import SampleBlock
from sitl.dynamics.stretch_kernel import (
    BW_N,
    CK_N,
    EXIT_MPC,
    EXIT_NOISE,
    EXIT_SENSING,
    EXIT_TOUCHDOWN,
    EXIT_WINDOW,
    KIND_MPC,
    KIND_PID,
    MAX_STRETCH,
    NS,
    NS_PID,
    OPEN_STRETCH,
    RD_N,
    SL_N,
    SV_N,
    WIND_BLOCK,
    fill_geodetic,
    fly_stretch,
)
from sitl.sensors.ideal import SensorModel
from sitl.sensors.normals import fill_normals
from sitl.sensors.suite import SensorSuite

_WARMED: set[str] = set()  # what FlightKernel._warm has loaded in this process ("kernel", "sensing")


class FlightKernel:
    """The per-simulation buffers and the Python side of a stretch (Simulation.step's `--core numba` path)."""

    def __init__(self, sim) -> None:
        self.sim = sim
        self.smp = np.zeros((2, NS))  # (the warm-up call and stretches with no sink: no row is written)
        self.rd, self.ref, self.ctl = np.zeros(RD_N), np.zeros(11), np.zeros(24)
        self.ck, self.clock, self.wind_last = np.zeros(CK_N), np.zeros(1), np.zeros(3)
        self.ps, self.bw, self.bm = np.zeros(C.PS_N), np.zeros(BW_N), np.zeros(BC.BM_N)
        self.ctrl = ctrl = sim.autopilot.controller
        self.mpc = type(ctrl) is AdaptivePidMpc  # its compiled upper level (flight_kernel_for)
        self.kind = KIND_MPC if self.mpc else KIND_PID
        self.pid = ctrl.pid if self.mpc else ctrl  # the PidCascade whose kernels run (pid_state, pack_pid)
        self._no_mem = (np.zeros(mc.MEM_SIZE), np.zeros(mc.CFG_SIZE))
        z1, z2 = np.zeros(1), np.zeros((1, 1))  # the QP's arrays' types, for the pid kernel (never read)
        self._no_qp = ((z2, z2, z2, z2, z1, z1, z2, z1, z1),
                       (z1, z1, z1, z1, z1, z1, z2, z2, z1, z1, z1, z1, np.zeros(1, dtype=np.int64),
                        np.zeros(1, dtype=np.int8), np.zeros(1, dtype=np.int8), z1))
        self.pid_i, self.sl, self.sv = np.zeros(4), np.zeros(SL_N), np.zeros((SV_N, 4))
        self.mix_f = np.zeros(4)  # the mixer's scratch (the kernel allocates nothing)
        self._stop_k = -1  # the step at which the last stretch stopped for an MPC solve or after its sensing
        self.geo = np.array([*sim.autopilot.frame.geodetic_params(), 3.0])
        self.sensing = type(sim.sensors) is SensorSuite  # realistic sensing: the compiled sensors and EKF
        self.sn = KernelSensing(sim, self.rd, self.geo)  # their arrays (placeholders with ideal sensing)
        self._dirty = True  # parameter-derived arrays to rebuild (any parameter set)
        self._el = None  # (element, its t0, packed, its stage sample, end time)
        self._winds = None  # (first step, series (n, 3)) for the cached element
        sim.params.subscribe(self._on_param)
        self.stretches = 0  # how many compiled calls made progress (tests, benchmarks)
        self.stalls = 0  # how many stopped at their first step (the reference took it)
        self.exits = [0] * (EXIT_NOISE + 1)  # calls per exit reason (stretch_kernel.EXIT_*)
        self.steps = 0
        self.last_reason = EXIT_WINDOW
        self._warm()

    def _on_param(self, name: str, value) -> None:
        self._dirty = True

    def _warm(self) -> None:
        """Load the kernel from numba's disk cache now (start-up), not in the first stretch of the flight: once
        per process (the next simulations' calls find it loaded; a campaign worker flies many)."""
        what = "sensing" if self.sensing else "kernel"
        if what in _WARMED:
            return
        _WARMED.update(("kernel", what))
        sim = self.sim
        fly_stretch(0, 0, sim.dt_s, sim.ctrl_div, sim.sample_div, sim.dt_s, 0, np.zeros(17), np.zeros(11),
                    np.zeros(20), self.clock, np.zeros(C.PP_N), self.ps, np.zeros(C.EL_N), self.ctl, self.rd,
                    self.ref, self.bw, self.bm, self.ck, np.zeros((1, 3)), self.wind_last, self.smp,
                    KIND_PID, *self._no_mem, 0, *self.sn.idle_arrays(), *self._no_qp,
                    self.pid_i, self.mix_f, self.sl, self.sv, 0)
        fill_geodetic(self.smp[:0], self.geo)
        if self.sensing:
            fill_normals(np.random.default_rng(0), np.empty((1, 1)))  # (a throwaway generator)

    def _parameters(self) -> None:
        sim, p = self.sim, self.sim.params
        self.pp = C.pack_pid(self.pid)
        ck = self.ck
        ck[3], ck[4] = float(p["FD_FAIL_R"] > 0), math.radians(p["FD_FAIL_R"])
        ck[5], ck[6] = float(p["FD_FAIL_P"] > 0), math.radians(p["FD_FAIL_P"])
        ck[10], ck[19], ck[20] = FENCE_CHECK_S, LAND_CONFIRM_S, LANDED_CONFIRM_S
        ck[24], ck[25] = p["COM_DISARM_LAND"], IDLE_RADPS
        self.bm[:] = BC.pack_monitor(sim.autopilot.battery)
        b = sim.battery
        self.bw[7:] = (float(p["SIM_KM"]), float(b.cells), float(p["BAT1_V_CHARGED"]), float(p["BAT1_V_EMPTY"]),
                       b.capacity_mah, 0.0, 1.6)
        if self.sensing:
            self.sn.parameters()
        self._el = self._winds = None
        self._dirty = False

    def covered(self) -> tuple | None:
        """(element, commander inputs, timers) if the state lets a stretch start at this control step."""
        sim = self.sim
        if self.sensing:
            if not self.sn.covers():
                return None
        elif type(sim.sensors) is not SensorModel or not sim.sensors.ideal \
                or type(sim.estimator) is not PassThroughEstimator:
            return None
        if sim.autopilot.controller is not self.ctrl:
            return None
        if not sim.autopilot.armed:  # on the pad, or after the auto-disarm: no element (None)
            got = sim.autopilot.stretch_idle()
            return None if got is None else (None, *got)
        return sim.autopilot.stretch_element(sim.dt_s * sim.ctrl_div)

    def _element(self, el):
        """(packed element, its stage sample, end time), cached while the element and its start stay."""
        c = self._el
        if el is None:  # disarmed: the reference is the reading at rest, its stage "ground" (the wind's windows)
            if c is None or c[0] is not None:
                c = self._el = (None, 0.0, np.zeros(C.EL_N), RefSample((0.0, 0.0, 0.0), stage="ground"), math.inf)
                self._winds = None
            return c[2], c[3], c[4]
        if c is None or c[0] is not el or c[1] != el.t0:
            t_end = el.t_end if type(el) is not Touchdown else math.inf  # a touchdown lasts until the landing
            c = self._el = (el, el.t0, C.pack_element(el), el.sample(el.t0), t_end)
            self._winds = None
        return c[2], c[3], c[4]

    def _wind(self, ref0, k0: int, bound: int, limit: int) -> np.ndarray:
        """The wind of steps k0 .. k0 + bound - 1 (a position-free model: a function of time and stage), from
        a block evaluated once for up to `limit` steps of the element."""
        w = self._winds
        if w is None or k0 < w[0] or k0 + bound > w[0] + len(w[1]):
            sim = self.sim
            n = max(bound, min(limit, WIND_BLOCK))
            steps = getattr(sim.wind, "series_steps_mps", None)  # (a Scenario: one pass per component)
            series = steps(k0, n, sim.dt_s, ref0) if steps is not None else \
                sim.wind.series_mps(np.arange(k0, k0 + n) * sim.dt_s, ref0)
            if sim.wind_scale != 1.0:
                series = series * sim.wind_scale
            w = self._winds = (k0, np.ascontiguousarray(series, dtype=np.float64))
        return w[1][k0 - w[0]:k0 - w[0] + bound]

    def run(self, end: int) -> int:
        """One stretch from sim.step_index (a control step) up to `end` at most; returns the steps taken."""
        sim = self.sim
        if sim.step_index == self._stop_k:  # (nothing ran since: the kernel would stop here again)
            return 0
        got = self.covered()
        if got is None:
            return 0
        if self._dirty:
            self._parameters()
        el, (fence_inert, fd_armed, fence_next_t, bat_level, link_t), timers = got
        elv, ref0, t_end = self._element(el)
        quad, ap, dt = sim.quad, sim.autopilot, sim.dt_s
        k0 = sim.step_index
        limit = OPEN_STRETCH  # (an element without an end: the touchdown, the pad)
        if t_end < math.inf:
            limit = min(MAX_STRETCH * 8, int((t_end - k0 * dt) / dt) + 2 * sim.ctrl_div + 2)
        bound = max(1, min(end - k0, limit, MAX_STRETCH))
        winds = self._wind(ref0, k0, bound, max(limit, bound))
        ck = self.ck
        ck[0] = t_end
        ck[1] = min(sim.fault_schedule[0].t_s if sim.fault_schedule else math.inf, link_t)  # (either: stop)
        ck[2] = 1.0 if fd_armed else 0.0
        ck[7] = bat_level
        ck[8] = 0.0 if fence_inert else 1.0
        ck[9], ck[11], ck[12] = fence_next_t, float(sim.airborne_seen), -1.0
        ck[13] = 1.0 if sim.sinks else 0.0
        ground_t, td_active, since, nav_landed = timers
        ck[14] = 1.0 if ap.landed else 0.0
        ck[15] = math.nan if ground_t is None else ground_t
        ck[16] = 1.0 if td_active else 0.0
        ck[17] = math.nan if since is None else since
        ck[18] = 1.0 if nav_landed else 0.0
        ck[21] = 1.0 if sim.touchdown_t is None and ref0.stage == "landing" else 0.0
        ck[22] = math.nan if ap.landed_since_s is None else ap.landed_since_s
        disarmed = el is None
        ck[23] = 1.0 if ap.idle_on_ground and not disarmed else 0.0  # (the auto-disarm acts only armed)
        self.ctl[0:4] = sim.rotor_cmd
        self.wind_last[:] = sim.wind_mps
        self.clock[0] = quad.t_s
        bw, bm, ps = self.bw, self.bm, self.ps
        bw[:7] = sim.battery.state()
        bw[12] = 1.0 if sim.battery.faults is not None and sim.battery.faults.battery == "off" else 0.0
        bm[:7] = ap.battery.state()
        ps[:] = C.pid_state(self.pid)
        mem, mcfg = (self.ctrl.compiled.mem, self.ctrl.compiled.cfg) if self.mpc else self._no_mem
        qpd, ws = self._no_qp
        sl = self.sl
        kind = KIND_PID if disarmed else self.kind  # (disarmed, no controller runs)
        ck[26] = 1.0 if self.mpc and self.ctrl.at_reset else 0.0  # (idle steps need no reset: the kernel's)
        if kind == KIND_MPC:  # the last solve as the log internals carry it, the budget, the stage's code
            cu = self.ctrl.compiled
            qpd, ws = cu.qpd, cu.ws
            last = self.ctrl.stretch_internals()
            sl[:] = (last["solve_ms"], mc.status_code(last["status"]), float(last["fallback"]), last["iters"],
                     self.ctrl.qp.cfg.budget_s, cu.stage_code(ref0.stage), 0.0)
        if self.sensing:
            sensing = self.sn.pack(bound)
            if sensing is None:
                return 0
        else:
            sensing = self.sn.idle_arrays()
        mode = quad.prepare(dt)
        in_mission = sim.in_mission_window()
        # this stretch's sample rows: a fresh buffer the block keeps (no copy); the warm-up's when none is taken
        # (a PID flight with ideal sensing writes no column past NS_PID: narrower rows, less memory to touch)
        smp = np.empty((bound // max(sim.sample_div, 1) + 2, NS if self.mpc or self.sensing else NS_PID)) \
            if sim.sinks else self.smp
        k, ns, reason, sensed = fly_stretch(k0, k0 + bound, dt, sim.ctrl_div, sim.sample_div, dt * sim.ctrl_div,
                                            mode, quad.s, quad.a, quad.pv, self.clock, self.pp, ps, elv, self.ctl,
                                            self.rd, self.ref, bw, bm, ck, winds, self.wind_last, smp,
                                            kind, mem, mcfg, int(self.sensing), *sensing, qpd, ws,
                                            self.pid_i, self.mix_f, sl, self.sv, int(disarmed))
        self.last_reason = reason
        self.exits[reason] += 1
        if kind == KIND_MPC and sl[6] > 0:
            self.ctrl.stretch_solved(self.sv[:int(sl[6])])
        if reason in (EXIT_MPC, EXIT_SENSING) or sensed:  # (a step handed back would be handed back again)
            self._stop_k = k
        if k == k0:
            self.stalls += 1
            return 0
        self._commit(el, k, ns, ps, bw, bm, in_mission, reason, sensed, smp)
        self.stretches += 1
        self.steps += k - k0
        return k - k0

    def _commit(self, el, k, ns, ps, bw, bm, in_mission, reason, sensed, smp) -> None:
        sim, ap, quad, ck = self.sim, self.sim.autopilot, self.sim.quad, self.ck
        quad.stepped(float(self.clock[0]))
        C.set_pid_state(self.pid, ps)
        if self.mpc:
            self.ctrl.stretch_done(still_reset=ck[26] != 0.0)
        sim.battery.set_state(bw[:7].tolist())
        ap.battery.set_state(bm[:7].tolist())
        if ck[12] >= 0.0:  # a control step ran: the reading, reference and output it left
            t_c = float(ck[12])
            if self.sensing:
                reading = self.sn.unpack(k, sensed)
            else:
                r = self.rd.tolist()
                reading = SensorReading(r[20], (r[0], r[1], r[2]), (r[3], r[4], r[5]), (r[6], r[7], r[8], r[9]),
                                        (r[10], r[11], r[12]), (r[13], r[14], r[15]), (r[16], r[17], r[18]),
                                        r[19] != 0.0)
                sim.estimator.update(reading)
            c = self.ctl.tolist()
            g, since = float(ck[15]), float(ck[17])
            if el is None:  # disarmed (Autopilot.update): the reading at rest, no output
                ref = RefSample(reading.pos_m, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), reading.euler_rad[2], 0.0, "ground")
                out = ControlOutput((0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), reading.euler_rad)
                ap.stretch_idle_end(t_c, reading, ref, out, float(ck[9]), None if math.isnan(g) else g)
                sim.ref = ref
                sim.rotor_cmd = out.rotor_cmd_radps
            else:
                self._commit_armed(el, t_c, reading, c, g, since)
        self._commit_world(k, ns, in_mission, reason, smp)

    def _commit_armed(self, el, t_c: float, reading, c: list, g: float, since: float) -> None:
        """The autopilot's state after a stretch flown armed (its last control step at t_c)."""
        sim, ap, ck = self.sim, self.sim.autopilot, self.ck
        ref = el.sample(t_c)
        idle = ck[23] != 0.0
        internals = {} if idle else {"a_cmd": (c[11], c[12], c[13])}
        if self.mpc and not idle:  # AdaptivePidMpc._apply's
            internals.update({"a_pid": (c[14], c[15], c[16]), "delta": self.ctrl.delta,
                              "d_hat": (c[21], c[22], c[23]), **self.ctrl.stretch_internals()})
        out = ControlOutput((c[4], c[5], c[6], c[7]), (c[0], c[1], c[2], c[3]), (c[8], c[9], c[10]), internals)
        ap.stretch_end(t_c, reading, ref, out, float(ck[9]), None if math.isnan(g) else g,
                       None if math.isnan(since) else since, idle)
        sim.ref = ref
        sim.rotor_cmd = out.rotor_cmd_radps

    def _commit_world(self, k: int, ns: int, in_mission: bool, reason: int, smp: np.ndarray) -> None:
        sim, quad, ck, dt = self.sim, self.sim.quad, self.ck, self.sim.dt_s
        sim.wind_mps = tuple(self.wind_last.tolist())
        if ck[11] != 0.0:
            sim.airborne_seen = True
        sim.step_index = k
        sim.t_s = k * dt
        if quad.on_ground and sim.airborne_seen and sim.touchdown_t is None and sim.ref.stage == "landing" \
                and reason == EXIT_TOUCHDOWN:
            sim.touchdown_t = (k - 1) * dt + dt
        if ns:
            self._samples(smp[:ns], in_mission)

    def _samples(self, rows: np.ndarray, in_mission: bool) -> None:
        """The stretch's sample rows to the sinks: a SampleBlock to those that take blocks, the reference's
        FlightSample objects to the others."""
        sim = self.sim
        ref = sim.ref
        armed = sim.autopilot.armed
        ns = len(rows)
        block = SampleBlock(rows, ref.stage, ref.leg, ref.heading_rad, sim.autopilot.mode,
                            in_mission, self.ctrl.stretch_internals() if self.mpc and armed else None,
                            sim.estimator.flags() if self.sensing else None, armed, geo=self.geo)
        records = None
        for sink in sim.sinks:
            on_block = getattr(sink, "on_block", None)
            if on_block is not None:
                on_block(block)
                continue
            if records is None:
                records = block.records()
            for s in records:
                sink.on_sample(s)
        sim.samples_taken += ns

    def step(self, sim, n: int) -> None:
        """Advance n physics steps as `Simulation.step` does: compiled stretches where covered, else one control
        period at a time through the per-period loop."""
        end = sim.step_index + n
        while sim.step_index < end:
            k = sim.step_index
            if k % sim.ctrl_div == 0 and self.run(end) > 0:
                continue
            step_periods(sim, min(sim.ctrl_div - k % sim.ctrl_div, end - k))
        sim.t_s = sim.step_index * sim.dt_s

    def step_until(self, sim, done, chunk: int, end: int) -> None:
        """`Simulation.step(chunk)` until done() after a chunk, or up to step `end` (a chunk end): what
        wait_estimator_ready steps on the pad. done() is the estimator's readiness, which only a step of the
        reference loop changes (the kernel covers the alignment, not its end, and the steps after it until the
        GPS checks pass are the reference's): so compiled stretches run across chunk ends, done() is checked
        after each step of the reference, and once true the chunk it became true in is finished."""
        base = sim.step_index
        while sim.step_index < end and not done():
            k = sim.step_index
            if k % sim.ctrl_div == 0 and self.run(end) > 0:
                continue
            step_periods(sim, min(sim.ctrl_div - k % sim.ctrl_div, end - k))
            if done():
                self.step(sim, (base - sim.step_index) % chunk)
        sim.t_s = sim.step_index * sim.dt_s

    def step_chunks(self, sim, chunk: int, limit_s: float, acts=None) -> None:
        """`Simulation.step_chunks`: chunks of `chunk` steps, as many as run without a step of the reference
        loop (then the state fly_headless reads between chunks is as at the last chunk it read), ending at the
        end of the chunk in which one ran (with `acts`: one after which acts() holds), or at the first chunk end
        at or past limit_s."""
        dt = sim.dt_s
        base = sim.step_index
        last = base + chunk
        while last * dt < limit_s:
            last += chunk * max(1, int((limit_s / dt - last) / chunk) - 1)
        dirty = False
        while True:
            k = sim.step_index
            if k > base and (k - base) % chunk == 0 and (dirty or k >= last):
                break
            nxt = base + ((k - base) // chunk + 1) * chunk  # the next chunk end after k
            if k % sim.ctrl_div == 0 and self.run(nxt if dirty else last) > 0:
                if not dirty and self.last_reason == EXIT_TOUCHDOWN:  # the touchdown time fly_headless reads
                    dirty = acts is None or acts()
                continue
            step_periods(sim, min(sim.ctrl_div - k % sim.ctrl_div, nxt - k))
            dirty = dirty or acts is None or acts()
        sim.t_s = sim.step_index * dt


def flight_kernel_for(sim) -> FlightKernel | None:
    """A FlightKernel if this simulation's configuration can ever be covered (compiled dynamics, PID or pid-mpc's
    compiled upper level, ideal sensing or the realistic suite with the EKF, position-free wind with a series),
    else None; the state is checked again at every stretch."""
    ctrl = sim.autopilot.controller
    if not hasattr(sim.quad, "run_period"):
        return None
    if type(ctrl) is not PidCascade and not (type(ctrl) is AdaptivePidMpc and ctrl.compiled is not None):
        return None
    w = sim.wind
    if not getattr(w, "position_free", False) or not hasattr(w, "series_mps"):
        return None
    if type(sim.sensors) is SensorSuite:
        return FlightKernel(sim) if type(sim.estimator) is EkfEstimator else None
    if type(sim.sensors) is not SensorModel:
        return None
    return FlightKernel(sim)
