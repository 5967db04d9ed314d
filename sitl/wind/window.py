"""When a wind component is on, and the window-relative time it sees.

A component is zero outside its window. Inside, it is evaluated at the window-relative time
tau = t_s - (window start), and it may also use the window's planned duration (duty cycles, eq. 8-10).
The MAVLink vehicle does not know in advance when a stage starts, so stage and leg windows take their timing
from the RefSample the flight loop passes with every call. Fields read, exactly:

- ``window = "takeoff" | "cruise" | "landing" | "hold" | "return"``: on while ``stage.stage`` equals the name;
  start ``stage.stage_t0_s``, duration ``stage.stage_duration_s``.
- ``window = "leg:N"`` (N >= 1): on while ``stage.leg == N``; start ``stage.leg_t0_s``, duration
  ``stage.leg_duration_s``; when ``leg_duration_s <= 0`` (not filled in) it falls back to ``stage_t0_s`` and
  ``stage_duration_s``.
- ``start_s`` / ``end_s`` (sim time): on for start_s <= t_s < end_s (end_s absent: for ever; start_s absent: 0).
- no window: always on, tau = t_s, duration unknown (infinite).

A stage or leg window stays on while the stage lasts, even past its planned duration. A duration that is
not finite and positive is "unknown": shapes defined by a duty fraction of the window are then off.
"""

from __future__ import annotations

import math

from autopilot.types import RefSample

STAGE_NAMES = ("takeoff", "cruise", "landing", "hold", "return")

ALWAYS, STAGE, LEG, TIME = 0, 1, 2, 3


class Window:
    """A component's window. ``span`` returns (tau, duration) inside it and None outside."""

    __slots__ = ("kind", "stage_name", "leg", "start_s", "end_s", "label")

    def __init__(self, kind: int = ALWAYS, stage_name: str = "", leg: int = 0, start_s: float = 0.0,
                 end_s: float = math.inf) -> None:
        self.kind = kind
        self.stage_name = stage_name
        self.leg = leg
        self.start_s = start_s
        self.end_s = end_s
        if kind == STAGE:
            self.label = stage_name
        elif kind == LEG:
            self.label = f"leg:{leg}"
        elif kind == TIME:
            self.label = f"{start_s:g}..{end_s:g} s"
        else:
            self.label = "always"

    @classmethod
    def parse(cls, window: str | None = None, start_s: float | None = None,
              end_s: float | None = None) -> Window:
        """Build a window from the scenario-file keys; raises ValueError with a short reason."""
        if window is not None and (start_s is not None or end_s is not None):
            raise ValueError("give either 'window' or 'start_s'/'end_s', not both")
        if window is not None:
            if window in STAGE_NAMES:
                return cls(STAGE, stage_name=window)
            if window.startswith("leg:"):
                num = window[4:]
                if num.isdigit() and int(num) >= 1:
                    return cls(LEG, leg=int(num))
            raise ValueError(f"unknown window {window!r} (takeoff, cruise, landing, hold, return or leg:N)")
        if start_s is None and end_s is None:
            return cls(ALWAYS)
        s = 0.0 if start_s is None else float(start_s)
        e = math.inf if end_s is None else float(end_s)
        if not e > s:
            raise ValueError(f"end_s ({e:g}) must be later than start_s ({s:g})")
        return cls(TIME, start_s=s, end_s=e)

    def span(self, t_s: float, stage: RefSample) -> tuple[float, float] | None:
        """(tau, duration) if the window is open at t_s, else None."""
        k = self.kind
        if k == ALWAYS:
            return (t_s, math.inf)
        if k == STAGE:
            if stage.stage != self.stage_name:
                return None
            tau = t_s - stage.stage_t0_s
            return None if tau < 0.0 else (tau, stage.stage_duration_s)
        if k == LEG:
            if stage.leg != self.leg:
                return None
            d = stage.leg_duration_s
            if d > 0.0:
                tau = t_s - stage.leg_t0_s
            else:
                tau, d = t_s - stage.stage_t0_s, stage.stage_duration_s
            return None if tau < 0.0 else (tau, d)
        if t_s < self.start_s or t_s >= self.end_s:
            return None
        return (t_s - self.start_s, self.end_s - self.start_s)

    def step_span(self, stage: RefSample) -> tuple[int, float, float, float, float]:
        """The window over times t in one stage, as parameters (a compiled loop reads them; span_series applies
        them to an array): (mode, t_off, lo, hi, duration) with mode 0 closed, 1 tau = t - t_off open while
        tau >= 0 (stage, leg), 2 tau = t always open, 3 tau = t - lo open while lo <= t < hi (start_s / end_s)."""
        k = self.kind
        if k == ALWAYS:
            return 2, 0.0, 0.0, 0.0, math.inf
        if k == STAGE or k == LEG:
            if (k == STAGE and stage.stage != self.stage_name) or (k == LEG and stage.leg != self.leg):
                return 0, 0.0, 0.0, 0.0, 0.0
            if k == LEG and stage.leg_duration_s > 0.0:
                return 1, stage.leg_t0_s, 0.0, 0.0, stage.leg_duration_s
            return 1, stage.stage_t0_s, 0.0, 0.0, stage.stage_duration_s
        return 3, self.start_s, self.start_s, self.end_s, self.end_s - self.start_s

    def span_series(self, t_s, stage: RefSample):
        """`span` over an array of times: (open mask, tau array, duration), the same arithmetic per element."""
        import numpy as np

        mode, t_off, lo, hi, d = self.step_span(stage)
        if mode == 2:
            return np.ones(t_s.shape, bool), t_s, d
        if mode == 0:
            return np.zeros(t_s.shape, bool), t_s, d
        if mode == 1:
            tau = t_s - t_off
            return tau >= 0.0, tau, d
        return (t_s >= lo) & (t_s < hi), t_s - lo, d

    def may_open(self, stage_name: str, leg: int) -> bool:
        """False if the window cannot be open while flying (stage_name, leg); lets a sum skip components."""
        if self.kind == STAGE:
            return stage_name == self.stage_name
        if self.kind == LEG:
            return leg == self.leg
        return True

    @property
    def bounded(self) -> bool:
        """True if the window has a planned duration (stage, leg, or both start_s and end_s)."""
        return self.kind in (STAGE, LEG) or (self.kind == TIME and math.isfinite(self.end_s))


def known_duration(duration_s: float) -> bool:
    return 0.0 < duration_s < math.inf
