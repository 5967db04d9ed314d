"""How fast `sitl run` really runs: the speed factor it held (sim seconds per wall second), and a warning when
it cannot hold the requested --speed.

The vehicle steps the physics so that sim time = speed x wall time; when the CPU cannot keep up it runs
slower (and forgives the debt, sitl/vehicle.py). `PaceMonitor` measures the factor over a sliding wall-time
window and says so once when it falls below LOW_FRACTION of the request, and once more when it holds the
speed again (hysteresis, so a factor near the threshold does not flood the link). The whole run's factor is
printed on stop as `held NNx` (the wording is a promise: contracts.md).
"""

from __future__ import annotations

from collections import deque

WINDOW_S = 3.0  # wall seconds the held factor is measured over
LOW_FRACTION = 0.9  # below this fraction of --speed (over a full window) the vehicle says it cannot hold it
OK_FRACTION = 0.97  # back above this: it holds the speed again
REPEAT_S = 30.0  # a continuing shortfall is reported again after this many wall seconds


class PaceMonitor:
    """Feed (wall time, sim time) pairs; `update` returns a message when the held factor changes state."""

    def __init__(self, speed: float, wall0: float, sim0: float) -> None:
        self.speed = float(speed)
        self.wall0, self.sim0 = wall0, sim0
        self.points: deque[tuple[float, float]] = deque([(wall0, sim0)])
        self.slow = False
        self.last_report_wall = -1e18
        self.lowest = float("inf")  # lowest windowed factor seen (for the summary)

    def restart(self, wall: float, sim: float) -> None:
        """Start the window again (after a stall, which is reported on its own); the whole-run factor keeps
        counting from the start."""
        self.points.clear()
        self.points.append((wall, sim))

    def window_factor(self) -> float | None:
        """Sim seconds per wall second over the last window, None until a full window has passed."""
        (w0, s0), (w1, s1) = self.points[0], self.points[-1]
        if w1 - w0 < WINDOW_S * 0.999:
            return None
        return (s1 - s0) / (w1 - w0)

    def held(self, wall: float, sim: float) -> float:
        """The factor held since the start."""
        return (sim - self.sim0) / max(wall - self.wall0, 1e-9)

    def update(self, wall: float, sim: float) -> str | None:
        pts = self.points
        pts.append((wall, sim))
        while len(pts) > 2 and wall - pts[1][0] >= WINDOW_S:
            pts.popleft()
        f = self.window_factor()
        if f is None:
            return None
        self.lowest = min(self.lowest, f)
        if not self.slow and f < LOW_FRACTION * self.speed:
            self.slow = True
            self.last_report_wall = wall
            return f"cannot hold speed {self.speed:g}x: held {f:.1f}x"
        if self.slow and f >= OK_FRACTION * self.speed:
            self.slow = False
            return f"holding speed {self.speed:g}x again"
        if self.slow and wall - self.last_report_wall >= REPEAT_S:
            self.last_report_wall = wall
            return f"still cannot hold speed {self.speed:g}x: held {f:.1f}x"
        return None
