"""The sample rows of one compiled stretch (sitl/dynamics/flight_kernel.py writes them, NS columns in the order
given there) as the sinks take them: FlightSample objects for the reference's sinks, arrays for the metrics."""

from __future__ import annotations

import itertools

import numpy as np

from autopilot.control.mpc_status import status_text
from sitl.sample import FlightSample


class SampleBlock:
    """Consecutive samples of one compiled stretch as the kernel wrote them (rows of NS columns) with what is
    constant over the stretch. `records()`: the reference's FlightSample objects; `series_of_parts` reads the
    metrics' arrays (autopilot/mission/metrics.py) from the rows, the same numbers without the objects."""

    __slots__ = ("_rows", "stage", "leg", "heading_rad", "mode", "in_mission", "mpc", "est_flags", "armed",
                 "_geo")

    def __init__(self, rows: np.ndarray, stage: str, leg: int, heading_rad: float, mode: str,
                 in_mission: bool, mpc: dict | None = None, est_flags: int | None = None, armed: bool = True,
                 geo: np.ndarray | None = None) -> None:
        self._rows, self.stage, self.leg, self.heading_rad = rows, stage, leg, heading_rad
        self.mode, self.in_mission = mode, in_mission
        self.mpc = mpc  # pid-mpc: AdaptivePidMpc.stretch_internals (its gains; each row has its last solve)
        self.est_flags = est_flags  # realistic sensing: ESTIMATOR_STATUS_FLAGS (all valid over a stretch)
        self.armed = armed  # False: a stretch on the pad or after the auto-disarm (rows without internals)
        # the kernel's geodetic parameters while the rows' lat lon alt (52-54) are still to fill (None: filled)
        self._geo = geo

    @property
    def rows(self) -> np.ndarray:
        """The rows, every column filled (lat lon alt computed on first read: stretch_kernel.fill_geodetic)."""
        if self._geo is not None:
            from sitl.dynamics.stretch_kernel import fill_geodetic

            fill_geodetic(self._rows, self._geo)
            self._geo = None
        return self._rows

    @property
    def kinematic_rows(self) -> np.ndarray:
        """The rows without waiting for lat lon alt: what the metrics and the estimation error read."""
        return self._rows

    _STATE = ("stage", "leg", "heading_rad", "mode", "in_mission", "mpc", "est_flags", "armed")

    def __getstate__(self):  # (to the log writer's process: the rows complete, it has no compiled code)
        return (self.rows, *(getattr(self, k) for k in self._STATE))

    def __setstate__(self, state) -> None:
        self._rows, self._geo = state[0], None
        for k, v in zip(self._STATE, state[1:], strict=True):
            setattr(self, k, v)

    @property
    def sensing(self) -> bool:
        """Whether the rows carry the estimate and the raw samples (sample_fields.fill_sensing's)."""
        return self.est_flags is not None

    def __len__(self) -> int:
        return len(self._rows)

    def records(self) -> list[FlightSample]:
        """Built column by column: the tuples and the objects are made by C loops, not per-row bytecode."""
        c = self.rows.T.tolist()
        rep = itertools.repeat
        if self.mpc is None:
            internals = [{} if idle else {"a_cmd": a} for idle, a in _z(c[55], _z(c[49], c[50], c[51]))]
        else:  # AdaptivePidMpc._apply's, key for key; the last solve's from its columns (solves in the stretch)
            g = self.mpc["gains"]
            internals = [{} if idle else {"a_cmd": a, "a_pid": p, "delta": d, "d_hat": h, "solve_ms": ms,
                                          "status": status_text(code), "fallback": fb != 0.0, "iters": int(it),
                                          "gains": g}
                         for idle, a, p, d, h, ms, code, fb, it in _z(
                             c[55], _z(c[49], c[50], c[51]), _z(c[56], c[57], c[58]), _z(c[59], c[60], c[61], c[62]),
                             _z(c[63], c[64], c[65]), c[104], c[105], c[106], c[107])]
        sensing = ()
        if self.est_flags is not None:  # FlightSample's fields after internals, in order
            gps = (c[86], _z(c[87], c[88], c[89]), _z(c[90], c[91], c[92]), c[93], c[94], map(int, c[95]),
                   map(int, c[96]))
            if any(t != t for t in c[86]):  # rows from before the first fix (its time nan): None, as fill_sensing
                gps = tuple(zip(*(_gps_fields(r) for r in _z(*c[86:97])), strict=True))
            sensing = (_z(c[66], c[67], c[68]), _z(c[69], c[70], c[71]), _z(c[72], c[73], c[74], c[75]),
                       _z(c[76], c[77], c[78]), rep(self.est_flags), c[79], _z(c[80], c[81], c[82]),
                       _z(c[83], c[84], c[85]), *gps, c[97], c[98], c[99], c[100], _z(c[101], c[102], c[103]))
        return list(map(
            FlightSample, c[0], _z(c[1], c[2], c[3]), _z(c[4], c[5], c[6]), _z(c[7], c[8], c[9], c[10]),
            _z(c[11], c[12], c[13]), _z(c[14], c[15], c[16]), _z(c[52], c[53], c[54]), map(bool, c[17]),
            _z(c[18], c[19], c[20]), _z(c[21], c[22], c[23]), _z(c[24], c[25], c[26]), c[27],
            _z(c[28], c[29], c[30]), rep(self.stage), rep(self.leg), rep(self.heading_rad), _z(c[31], c[32], c[33]),
            _z(c[34], c[35], c[36]), _z(c[37], c[38], c[39], c[40]), _z(c[41], c[42], c[43], c[44]),
            _z(c[45], c[46], c[47], c[48]), rep(self.armed), rep(self.mode), rep(self.in_mission), internals, *sensing))


# the row columns the metrics read (FlightSeries' arrays): FlightSample field -> first column, width
_METRIC_COLUMNS = (("t_s", 0, 1), ("pos_m", 1, 3), ("euler_rad", 11, 3), ("on_ground", 17, 1), ("ref_pos_m", 18, 3),
                   ("ref_yaw_rad", 27, 1), ("att_sp_rad", 28, 3), ("wind_mps", 31, 3), ("u", 37, 4),
                   ("rotor_radps", 41, 4))
_METRIC_WIDTH = 45  # the columns above all lie in the first 45


def _rows_of_records(records: list) -> np.ndarray:
    """FlightSample objects as the first _METRIC_WIDTH columns of sample rows (the metrics' columns filled)."""
    out = np.zeros((len(records), _METRIC_WIDTH))
    for name, c, w in _METRIC_COLUMNS:
        col = [getattr(r, name) for r in records]
        out[:, c:c + w] = np.asarray(col, dtype=float).reshape(len(records), w)
    return out


def series_of_parts(parts: list):
    """The metrics' FlightSeries of consecutive parts (SampleBlocks and lists of FlightSample objects, in flight
    order): their rows' metric columns copied once into one array and read as views, the per-sample constants of
    each part repeated. The same numbers as FlightSeries.concat of each part's series, in one copy instead of one
    per field and part."""
    from autopilot.mission.metrics import FlightSeries

    parts = [p for p in parts if len(p)]
    # the FlightSample parts' rows in one pass (the reference's steps between stretches leave many short lists)
    listed = [r for p in parts if not isinstance(p, SampleBlock) for r in p]
    listed_rows = _rows_of_records(listed) if listed else None
    at = 0
    rows, lengths, heading, in_mission, stage = [], [], [], [], []
    for p in parts:
        n = len(p)
        lengths.append(n)
        if isinstance(p, SampleBlock):
            rows.append(p.kinematic_rows[:, :_METRIC_WIDTH])
            heading.append(p.heading_rad)
            in_mission.append(p.in_mission)
            stage.append((p.stage,) * n)
        else:
            rows.append(listed_rows[at:at + n])
            at += n
            heading.append(np.fromiter((r.heading_rad for r in p), dtype=float, count=n))
            in_mission.append(np.fromiter((bool(r.in_mission) for r in p), dtype=bool, count=n))
            stage.append([str(r.stage) for r in p])
    r = np.concatenate(rows) if rows else np.zeros((0, _METRIC_WIDTH))

    def per_sample(values, dtype):
        out = np.empty(len(r), dtype)
        a = 0
        for n, v in zip(lengths, values, strict=True):
            out[a:a + n] = v  # (a part's constant, or its array)
            a += n
        return out

    columns = {name: r[:, c] if w == 1 else r[:, c:c + w] for name, c, w in _METRIC_COLUMNS}
    columns["on_ground"] = columns["on_ground"] != 0.0
    return FlightSeries(**columns, heading_rad=per_sample(heading, float), in_mission=per_sample(in_mission, bool),
                        stage=list(itertools.chain.from_iterable(stage)))


def _gps_fields(r: tuple) -> tuple:
    """One row's GPS fields (columns 86-96: t, lat lon alt, vel ENU, eph, epv, satellites, fix) as FlightSample
    holds them; all None before the first fix."""
    if r[0] != r[0]:
        return (None,) * 7
    return r[0], r[1:4], r[4:7], r[7], r[8], int(r[9]), int(r[10])


def _z(*columns):
    return zip(*columns, strict=True)
