"""The one flight loop. Headless `sitl fly` and the MAVLink vehicle `sitl run` step this same Simulation; the
vehicle only adds a scaled wall clock and links.

Each physics step (dt, 1 ms by default, explicit Euler as in the paper): every control period the sensors
are read and the autopilot computes rotor commands (held in between: zero-order hold); the wind model gives
V_B for the time, position and stage (eq. 6-10); the dynamics advance (eq. 1-5); every 10 ms of sim time a
FlightSample goes to the sinks (metrics, MCAP recorder).

A flight is a pure function of (plan, wind, controller, seed, parameters): all randomness comes from one
numpy SeedSequence spawned per consumer, and nothing reads the wall clock here.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from autopilot.autopilot import Autopilot, make_controller
from autopilot.control.base import Airframe
from autopilot.mission.model import Mission
from autopilot.params import ParamStore
from autopilot.types import RefSample
from sitl.battery import Battery
from sitl.dynamics.compile_state import default_core
from sitl.dynamics.quadrotor import QuadParams
from sitl.dynamics.quadrotor_compiled import make_quadrotor
from sitl.faults import FaultSpec, FaultState, inject_failure
from sitl.sample import SAMPLE_RATE_HZ, FlightSample, SampleSink
from sitl.sensors import SensorModel, SensorSuite
from sitl.sensors.sample_fields import fill_sensing
from sitl.wind.base import NoWind, WindModel

SENSOR_PARAMS_IDEAL = ("SIM_GPS_NOISE", "SIM_GPS_LAT_S", "SIM_IMU_NOISE", "SIM_IMU_BIAS", "SIM_ATT_NOISE")
DEFAULT_HOME = (-2.2128, -80.9563, 2.0)  # Salinas, Santa Elena, on Ecuador's shore (lat, lon, alt AMSL)


def load_wind_model(spec: str, seed: int) -> WindModel:
    if spec in ("", "none", None):
        return NoWind()
    from sitl.wind import load_wind  # the wind package's entry point

    return load_wind(spec, seed)


@dataclass
class SimConfig:
    mission: Mission | None = None
    wind: str = "none"
    controller: str = "pid-mpc"
    seed: int = 0
    dt_s: float = 0.001
    integrator: str = "euler"
    home: tuple[float, float, float] | None = None
    params: dict = field(default_factory=dict)
    mission_name: str = ""
    # core: "numba" (compiled: sitl/dynamics/kernels.py, the per-period loop and the flight kernel; the
    # reference's results, tests/test_compiled_core.py and test_flight_kernel.py) or "python" (the readable
    # reference, step by step); the default comes from SITL_CORE, else numba
    core: str = field(default_factory=default_core)
    sensors: str = "ideal"  # ideal (the paper's: the state itself) | realistic (sensor models + EKF)
    faults: list[FaultSpec] = field(default_factory=list)  # scheduled failures (`--inject`), sim times


class Simulation:
    """World + flight software, stepped on simulated time."""

    def __init__(self, cfg: SimConfig, params: ParamStore | None = None, wind: WindModel | None = None) -> None:
        self.cfg = cfg
        self.params = params or ParamStore(cfg.params)
        if cfg.dt_s <= 0 or cfg.dt_s > 0.02:
            raise ValueError(f"--dt {cfg.dt_s}: must be in (0, 0.02] s")
        seeds = np.random.SeedSequence(cfg.seed).spawn(2)
        self.rng_sensors = np.random.default_rng(seeds[0])
        self.home = cfg.home or (cfg.mission.home if cfg.mission and cfg.mission.home else DEFAULT_HOME)
        self.quad = make_quadrotor(cfg.core, QuadParams.from_params(self.params), cfg.integrator)
        self.wind = wind if wind is not None else load_wind_model(cfg.wind, cfg.seed)
        self.faults = FaultState()
        self.sensors, self.estimator = make_sensing(cfg.sensors, self.params, self.rng_sensors, self.home,
                                                    self.faults)
        self.fault_schedule = sorted(cfg.faults, key=lambda f: f.t_s)
        if self.fault_schedule:
            self.params.set("SYS_FAILURE_EN", 1)  # asking for a fault on the command line enables injection
        self.battery = Battery(self.params, self.faults)  # the world's pack; the autopilot reads its power module
        controller = make_controller(cfg.controller, self.params, Airframe.from_params(self.params))
        self.autopilot = Autopilot(self.params, self.home, controller, cfg.mission)
        self.sinks: list[SampleSink] = []
        self.autopilot.listeners_event.append(self._event)
        self.params.subscribe(self._on_param)
        self.dt_s = cfg.dt_s
        self.step_index = 0
        self.t_s = 0.0
        self._set_rates()
        self.rotor_cmd = (0.0, 0.0, 0.0, 0.0)
        self.ref: RefSample = RefSample((0.0, 0.0, 0.0))
        self.wind_mps = (0.0, 0.0, 0.0)
        self.wind_scale = float(self.params["WIND_SCALE"])
        self.airborne_seen = False
        self.touchdown_t: float | None = None
        self.events: list[tuple[float, str, str]] = []
        self.samples_taken = 0
        self._period_step = None  # the compiled core's loop, one control period per call (same flight)
        # (step, reading): the compiled flight kernel stopped after that control step's sensing and estimation
        # (sitl/dynamics/flight_kernel.py); the step goes on from its control with this reading
        self.presensed: tuple | None = None
        if cfg.core == "numba":
            from sitl.dynamics.period import period_stepper

            self._period_step = period_stepper(self)

    @property
    def flight_kernel(self):
        """The compiled flight kernel that steps this simulation in stretches (sitl/dynamics/flight_kernel.py),
        or None (the reference loop, or the per-period loop alone)."""
        return getattr(self._period_step, "__self__", None)

    def use_period_loop(self) -> None:
        """Step one control period per compiled call (sitl/dynamics/period.py) instead of the flight kernel's
        stretches: the same flight, every control step through the autopilot's own update (tests and
        benchmarks compare the two, or time the controller). Nothing changes without a flight kernel."""
        if self.flight_kernel is not None:
            from sitl.dynamics.period import step_periods

            self._period_step = step_periods

    def _set_rates(self) -> None:
        self.ctrl_div = max(1, int(round(1.0 / (self.params["CTRL_RATE_HZ"] * self.dt_s))))
        self.sample_div = max(1, int(round(1.0 / (SAMPLE_RATE_HZ * self.dt_s))))

    def _on_param(self, name: str, value) -> None:
        if name in SENSOR_PARAMS_IDEAL:
            self.sensors.refresh()
        elif name.startswith("SIM_"):
            self.quad.p = QuadParams.from_params(self.params)
        elif name == "CTRL_RATE_HZ":
            self._set_rates()
        elif name == "WIND_SCALE":
            self.wind_scale = float(value)

    def _due_faults(self, t: float) -> None:
        while self.fault_schedule and t >= self.fault_schedule[0].t_s - 1e-9:
            f = self.fault_schedule.pop(0)
            inject_failure(self, f.unit, f.ftype, f.instance, f.value)

    def _estimator_events(self) -> None:
        events, self.estimator.events = self.estimator.events, []
        for _, level, text in events:
            self.autopilot.emit(level, text)  # the flight software announces it (STATUSTEXT, /events)

    def announce(self, level: str, text: str) -> None:
        """A world event (e.g. an injected failure): logged on /events, not sent as the vehicle's STATUSTEXT."""
        self._event(level, text)

    def _event(self, level: str, text: str) -> None:
        self.events.append((self.t_s, level, text))
        for s in self.sinks:
            s.on_event(self.t_s, level, text)

    # ------------------------------------------------------------------ the loop
    def control_and_sample(self, k: int, t: float) -> None:
        """What physics step k does before the physics: faults due, sensing, estimation and one control
        update on control steps; battery and the sample sink on sample steps. Shared by `step` and the
        compiled core's per-period loop (sitl/dynamics/period.py)."""
        quad, ap = self.quad, self.autopilot
        if k % self.ctrl_div == 0:
            if self.fault_schedule and t >= self.fault_schedule[0].t_s - 1e-9:
                self._due_faults(t)
            pre, self.presensed = self.presensed, None
            if pre is None:
                reading = self.estimator.update(self.sensors.read(quad))
            elif pre[0] == k:
                reading = pre[1]
            else:  # (the kernel hands its sensing only to the step the loop takes next)
                raise RuntimeError(f"sensing of step {pre[0]} left for step {k}")
            if self.estimator.events:
                self._estimator_events()
            out, self.ref = ap.update(t, reading, self.dt_s * self.ctrl_div)
            self.rotor_cmd = out.rotor_cmd_radps
        if k % self.sample_div == 0:
            bat = self.battery
            bat.update(t, quad.rotor_radps)
            ap.update_battery(t, bat.voltage_v, bat.current_a)
            self._sample(t)

    def step(self, n: int = 1) -> None:
        """Advance n physics steps."""
        if self._period_step is not None:
            return self._period_step(self, n)
        quad, dt = self.quad, self.dt_s
        wind = self.wind
        for _ in range(n):
            k = self.step_index
            t = k * dt
            self.t_s = t
            self.control_and_sample(k, t)
            w = wind.velocity_mps(t, quad.pos_m, self.ref)
            if self.wind_scale != 1.0:
                w = (w[0] * self.wind_scale, w[1] * self.wind_scale, w[2] * self.wind_scale)
            self.wind_mps = w
            quad.step(dt, self.rotor_cmd, w)
            self.step_index = k + 1
            if not quad.on_ground:
                self.airborne_seen = True
            elif self.airborne_seen and self.touchdown_t is None and self.ref.stage == "landing":
                self.touchdown_t = t + dt  # a gust that pushes it onto the pad during take-off is no landing
        self.t_s = self.step_index * dt

    def step_chunks(self, chunk: int, limit_s: float, acts=None) -> None:
        """fly_headless's stepping: one chunk of `chunk` steps; with the compiled flight core, as many chunks
        as run without a step of the reference loop (none of the state fly_headless reads between chunks can
        change in them), up to the chunk end at or past limit_s (sitl/dynamics/flight_kernel.py). `acts()`:
        whether the caller would act on the state at a chunk end; given, a step of the reference loop ends the
        call at its chunk's end only when it would (else the state it reads stays as it is until the next)."""
        fk = self.flight_kernel
        if fk is None:
            return self.step(chunk)
        fk.step_chunks(self, chunk, limit_s, acts)

    def in_mission_window(self) -> bool:
        """Metrics window: mission flying, from the start of take-off until touchdown (and not before the
        landing leg's reference has reached the ground)."""
        ap = self.autopilot
        if not (ap.armed and ap.mode == "MISSION") or ap.mission_finished:
            return False
        return self.touchdown_t is None or not ap.in_touchdown

    def _sample(self, t: float) -> None:
        if not self.sinks:
            return
        q, ap = self.quad, self.autopilot
        ref = self.ref
        out = ap.last_out
        s = FlightSample(
            t_s=t, pos_m=q.pos_m, vel_mps=q.vel_mps, quat=q.quat, euler_rad=q.euler_rad(),
            omega_radps=q.omega_radps, lla=ap.frame.to_geodetic(q.pos_m), on_ground=q.on_ground,
            ref_pos_m=ref.pos_m, ref_vel_mps=ref.vel_mps, ref_acc_mps2=ref.acc_mps2, ref_yaw_rad=ref.yaw_rad,
            att_sp_rad=out.att_sp_rad if out else (0.0, 0.0, 0.0), stage=ref.stage, leg=ref.leg,
            heading_rad=ref.heading_rad, wind_mps=self.wind_mps, wind_force_n=q.last_force_n, u=q.last_u,
            rotor_radps=q.rotor_radps, rotor_cmd_radps=self.rotor_cmd, armed=ap.armed, mode=ap.mode,
            in_mission=self.in_mission_window(), internals=out.internals if out else {},
        )
        self.samples_taken += 1
        if self.sensors.realistic:
            fill_sensing(s, ap.last_reading, self.estimator, self.sensors.last)
        for sink in self.sinks:
            sink.on_sample(s)


class SampleCollector:
    """A sink that keeps the samples (for metrics) and the events. The compiled flight core hands it blocks of
    samples kept as arrays (`on_block`, sitl/dynamics/flight_kernel.py): `samples` makes them FlightSample
    objects when first read; `series()` gives the metrics' arrays without making them."""

    def __init__(self) -> None:
        self._parts: list = [[]]  # lists of FlightSample and sample blocks, in flight order
        self.events: list[tuple[float, str, str]] = []

    @property
    def samples(self) -> list[FlightSample]:
        parts = self._parts
        if len(parts) > 1:
            head = parts[0]
            for p in parts[1:]:
                head.extend(p if isinstance(p, list) else p.records())
            del parts[1:]
        return parts[0]

    def on_sample(self, s: FlightSample) -> None:
        last = self._parts[-1]
        if not isinstance(last, list):
            last = []
            self._parts.append(last)
        last.append(s)

    def on_block(self, block) -> None:
        self._parts.append(block)

    def series(self):
        """The metrics' FlightSeries of all samples so far."""
        from autopilot.mission.metrics import FlightSeries

        if all(isinstance(p, list) for p in self._parts):  # (the reference's loop: FlightSample objects only)
            return FlightSeries.concat([FlightSeries.from_records(p) for p in self._parts])
        from sitl.dynamics.sample_block import series_of_parts

        return series_of_parts(self._parts)

    def estimate_arrays(self) -> tuple | None:
        """What the estimation error reads (estimation_metrics.estimate_arrays' layout: truth and estimate of
        position and attitude in the metrics window): from the FlightSample objects, and from the compiled
        core's blocks with realistic sensing their columns (no objects built); None when no sample carries an
        estimate (ideal sensing)."""
        from autopilot.mission.estimation_metrics import estimate_arrays

        parts, seen = [], False
        for p in self._parts:
            if isinstance(p, list):
                if any(s.est_pos_m is not None for s in p):
                    seen = True
                    parts.append(np.hstack(estimate_arrays(p)))
            elif p.sensing:
                seen = True
                if p.in_mission:
                    parts.append(p.kinematic_rows[:, _EST_COLUMNS])
        if not seen:
            return None
        if not parts:
            return estimate_arrays([])
        r = np.concatenate(parts)  # (n, 14): the four groups side by side, copied once
        return r[:, 0:3], r[:, 3:7], r[:, 7:10], r[:, 10:14]

    def on_event(self, t_s: float, level: str, text: str) -> None:
        self.events.append((t_s, level, text))


# the sample rows' columns estimate_arrays reads: truth position and quaternion, estimated position and quaternion
_EST_COLUMNS = np.r_[1:4, 7:11, 66:69, 72:76]


def nominal_duration_s(sim: Simulation) -> float:
    """An upper bound for a headless flight: generous, so a slow mission is never cut short."""
    n = len(sim.cfg.mission.items) if sim.cfg.mission else 1
    return 600.0 + 120.0 * n


def fly_headless(sim: Simulation, max_sim_s: float | None = None, after_landing_s: float = 0.5,
                 on_chunk=None) -> float:
    """Arm, start the mission at t = 0 and step until landed (plus a little) or the mission ended in a hold.
    `on_chunk()` runs after every 0.1 s of sim time (e.g. the log's MAVLink telemetry). Returns the wall time."""
    ap = sim.autopilot
    if not sim.estimator.ready:
        wait_estimator_ready(sim)
    else:
        ap.last_reading = sim.estimator.update(sim.sensors.read(sim.quad))  # on its pad at t = 0
    ok, why = ap.arm()
    if not ok:
        raise RuntimeError(f"cannot arm: {why}")
    ok, why = ap.set_mode("MISSION")
    if not ok:
        raise RuntimeError(f"cannot start the mission: {why}")
    limit = max_sim_s if max_sim_s is not None else nominal_duration_s(sim)
    wall0 = time.perf_counter()
    chunk = 100
    end_t: float | None = None

    def acts() -> bool:  # (the end conditions below: only a step of the reference loop changes what they read)
        return (sim.touchdown_t is not None and ap.landed) or (ap.mission_finished and not ap.nav.landed)

    while sim.t_s < limit:
        if on_chunk is None and end_t is not None:  # (nothing reads the state between chunks any more)
            sim.step(_chunks_until(sim, chunk, end_t, limit) * chunk)  # the chunks the loop would step, at once
            break
        if on_chunk is None and end_t is None:
            sim.step_chunks(chunk, limit, acts)
        else:
            sim.step(chunk)
        if on_chunk is not None:
            on_chunk()
        if end_t is None:
            if sim.touchdown_t is not None and ap.landed:
                end_t = sim.t_s + after_landing_s
            elif ap.mission_finished and not ap.nav.landed:
                end_t = sim.t_s + 2.0
        elif sim.t_s >= end_t:
            break
    return time.perf_counter() - wall0


def _chunks_until(sim: Simulation, chunk: int, end_t: float, limit: float) -> int:
    """How many chunks fly_headless's loop steps from here before a chunk end at or past end_t (or limit)."""
    k, dt, n = sim.step_index, sim.dt_s, 0
    while (k + n * chunk) * dt < limit:
        n += 1
        if (k + n * chunk) * dt >= end_t:
            break
    return n


def wait_estimator_ready(sim: Simulation, limit_s: float = 60.0, chunk: int = 10) -> None:
    """Step the disarmed vehicle on its pad until the estimator has aligned and passed its GPS checks, in
    chunks of `chunk` steps (it stops at the end of the chunk in which the estimator became ready). With the
    compiled flight core the chunks are not stepped one by one (`FlightKernel.step_until`), the same steps."""
    t_end = sim.t_s + limit_s
    fk = sim.flight_kernel
    if fk is not None and not sim.estimator.ready:
        # the chunks the loop below would step at most: the fewest n with (k + n chunk) dt >= t_end
        k, dt = sim.step_index, sim.dt_s
        n = max(0, int((t_end / dt - k) / chunk) - 2)
        while n > 0 and (k + (n - 1) * chunk) * dt >= t_end:
            n -= 1
        while (k + n * chunk) * dt < t_end:
            n += 1
        fk.step_until(sim, lambda: sim.estimator.ready, chunk, k + n * chunk)
    while not sim.estimator.ready and sim.t_s < t_end:
        sim.step(chunk)
    if not sim.estimator.ready:
        raise RuntimeError(f"cannot arm: {sim.estimator.status()['reason']}")


def make_sensing(kind: str, params, rng, home, faults: FaultState):
    """(sensor model, estimator) for `--sensors ideal | realistic`."""
    from autopilot.estimation.ekf import EkfEstimator, PassThroughEstimator

    if kind == "ideal":
        return SensorModel(params, rng), PassThroughEstimator()
    if kind == "realistic":
        return SensorSuite(params, rng, home, faults), EkfEstimator(params, home)
    raise ValueError(f"--sensors {kind!r}: expected ideal or realistic")


def run_metrics(sim: Simulation, collector: SampleCollector, wall_s: float, mission_name: str) -> dict:
    from autopilot.mission.metrics import compute_metrics

    meta = {"mission": mission_name, "wind": sim.cfg.wind, "controller": sim.cfg.controller,
            "seed": sim.cfg.seed, "wall_time_s": wall_s, "mpc": mpc_stats(sim)}
    from autopilot.mission.estimation_metrics import add_estimation_error

    return add_estimation_error(compute_metrics(collector.series(), meta), arrays=collector.estimate_arrays())


def mpc_stats(sim: Simulation) -> dict | None:
    ctrl = sim.autopilot.controller
    fn = getattr(ctrl, "solve_stats", None)
    return fn() if fn else None

