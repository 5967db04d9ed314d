"""The worker side of `sitl campaign`: one task flies a batch of seeds in one worker process.

A flight is a pure function of (plan, wind, controller, sensors, parameters, seed): `FlightSpec` holds all of
it but the seed, so a batch is `(spec, [seed, ...])` and its results equal the same seeds flown one at a time
(tests/test_campaign_batch.py). What the flights of a batch share is paid once per batch: the plan parsed and
validated, the parameter table; what a worker process shares is paid once per process and kept between batches
(imports, OSQP, numba's compiled kernels loaded from their disk cache, `--core numba`; the local engine's
workers inherit all of it from the main process, which `warm_process` loads before they are forked).

`fly_batch` is the one place that decides how a batch's flights are stepped. Each flight runs through
`Simulation` / `fly_headless` (the compiled core when `spec.core` selects it and it covers the configuration:
it falls back by itself otherwise), one after the other, and a batch shares its set-up (the plan here; per
process the parameter table, the wind configuration, the QP's matrices and the loaded kernels). Stepping
flights in lockstep pays only where the compiler vectorises the loop over flights: in
benchmarks/bench_lockstep.py's column layout the flight core's quadrotor step ran 3.5-4x faster at 256 flights
and slower at 64 or fewer, with the same bits; the flight core itself is not laid out that way (docs/scaling.md,
"Fifteenth session"). A lockstep driver would take the same `(spec, seeds)` and return the same records, so
the campaign engine, its store and its tests would not change.

A record is `{"seed": s, "metrics": {...}}` or, for a flight that raised, `{"seed": s, "error": {"type":
"ValueError", "message": "first line"}}`: one flight's failure never takes the rest of its batch.
"""

from __future__ import annotations

import gc
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

# metrics fields measured on the wall clock: they differ between two runs of the same flight
WALL_FIELDS = ("wall_time_s", "real_time_factor")


@dataclass(frozen=True)
class FlightSpec:
    """Everything a campaign's flights share; with a seed it is one flight."""

    plan: str  # absolute path of the .plan / .waypoints file
    wind: str = "none"
    controller: str = "pid-mpc"
    params: dict = field(default_factory=dict)
    sensors: str = "ideal"  # the paper's assumption; `--sensors realistic` adds the sensor models and EKF
    core: str | None = None  # None: $SITL_CORE or numba (SimConfig's default)
    dt_s: float = 0.001

    @property
    def mission_name(self) -> str:
        return Path(self.plan).name


class _Prepared:
    """What a batch pays once: the parsed plan (copied per flight: a flight may not see another's state)."""

    def __init__(self, spec: FlightSpec) -> None:
        from autopilot.mission.qgc import load_mission

        self.spec = spec
        self.mission = load_mission(spec.plan)

    def simulation(self, seed: int):
        from sitl.sim import SimConfig, Simulation

        s = self.spec
        params = dict(s.params)
        if s.controller == "pid":
            params.setdefault("CTRL_TYPE", 0)  # as `sitl fly` does
        cfg = SimConfig(mission=self.mission.copy(), wind=s.wind, controller=s.controller, seed=seed,
                        dt_s=s.dt_s, params=params, mission_name=s.mission_name, sensors=s.sensors)
        if s.core:
            cfg.core = s.core
        return Simulation(cfg)

    def fly(self, seed: int) -> dict:
        from sitl.sim import SampleCollector, fly_headless, run_metrics

        sim = self.simulation(seed)
        col = SampleCollector()
        sim.sinks.append(col)
        wall = fly_headless(sim)
        return run_metrics(sim, col, wall, self.spec.mission_name)


WARM_SIM_S = 12.0  # the warm-up flight's length: the pad, the take-off and a cruise leg's first seconds


def warm_process(spec: FlightSpec, seed: int) -> None:
    """Load in this process what a worker's first flight of `spec` loads: the flight software's and the world's
    modules, numba and the compiled kernels from their disk cache (compiled when it is cold), the metrics'
    compiled pass. It flies the first WARM_SIM_S of the flight of `seed` and computes the metrics of those
    samples, and throws both away; with `--core python` it builds the simulation only (nothing compiled to
    load). The local engine then forks its workers from this process (campaign.py), so they start with all of
    it loaded instead of each paying it (~0.6-0.7 s a worker on the development VM). A flight that raises here
    is left to its worker, which records it."""
    from sitl.sim import SampleCollector, fly_headless, run_metrics

    try:
        sim = _Prepared(spec).simulation(seed)
        if sim.cfg.core != "numba":  # (the reference loop: nothing compiled to load, the modules are)
            return
        col = SampleCollector()
        sim.sinks.append(col)
        fly_headless(sim, max_sim_s=WARM_SIM_S)
        run_metrics(sim, col, 1.0, spec.mission_name)
    except Exception:  # noqa: BLE001 - its worker flies it again and records what it raises
        pass


def error_record(seed: int, exc: BaseException) -> dict:
    text = str(exc).strip()
    return {"seed": seed, "error": {"type": type(exc).__name__,
                                    "message": text.splitlines()[0] if text else type(exc).__name__}}


_heap_frozen = False


def _freeze_worker_heap() -> None:
    """Once per campaign worker process, after its first flight: what is alive then (imports, the compiled
    kernels, dask's worker) goes to the collector's permanent generation (gc.freeze), so the full collections a
    flight's allocations trigger no longer walk it. Only in a dask worker (never in the caller's process),
    and only with SITL_CAMPAIGN_GC_FREEZE unset or 1."""
    global _heap_frozen
    if _heap_frozen or os.environ.get("SITL_CAMPAIGN_GC_FREEZE", "1") != "1":
        return
    _heap_frozen = True
    try:
        from distributed import get_worker

        get_worker()
    except (ImportError, ValueError):
        return
    gc.collect()
    gc.freeze()


def fly_batch(spec: FlightSpec, seeds: list[int], fly: Callable[[FlightSpec, int], dict] | None = None) -> list[dict]:
    """Fly `seeds` one after the other in this process; one record per seed, in the order given.

    `fly(spec, seed) -> metrics` replaces the flight (tests inject faults with it); by default the batch's
    shared set-up (`_Prepared`) is built once and flies every seed."""
    records: list[dict] = []
    prepared: _Prepared | None = None
    for seed in seeds:
        try:
            if fly is not None:
                metrics = fly(spec, seed)
            else:
                if prepared is None:
                    prepared = _Prepared(spec)
                metrics = prepared.fly(seed)
                _freeze_worker_heap()
            records.append({"seed": seed, "metrics": metrics})
        except Exception as exc:  # a flight that raises is recorded; the batch goes on
            records.append(error_record(seed, exc))
    return records


def fly_single(spec: FlightSpec, seed: int) -> dict:
    """One flight, nothing shared: the reference a batch is compared with."""
    return _Prepared(spec).fly(seed)


def deterministic_view(metrics: dict) -> dict:
    """The metrics less what the wall clock measured (WALL_FIELDS, the MPC's solve times): equal for equal
    flights, so a resumed or remote campaign can be compared with an uninterrupted local one."""
    out = {k: v for k, v in metrics.items() if k not in WALL_FIELDS}
    if isinstance(out.get("mpc"), dict):
        out["mpc"] = {k: v for k, v in out["mpc"].items() if k != "solve_time_ms"}
    return out

