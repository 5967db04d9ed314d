"""The flight software's battery estimate, from the power module's voltage and current readings (never the
world's battery model): coulomb counting over sim time against BAT1_CAPACITY, as PX4's Battery library does when
the capacity is known, and PX4's warning levels from BAT_LOW_THR, BAT_CRIT_THR and BAT_EMERGEN_THR.
"""

from __future__ import annotations

import math

WARNING_NONE, WARNING_LOW, WARNING_CRITICAL, WARNING_EMERGENCY = 1, 2, 3, 4  # = MAV_BATTERY_CHARGE_STATE
WARNING_WORDS = {WARNING_LOW: "low", WARNING_CRITICAL: "critical", WARNING_EMERGENCY: "emergency"}


class BatteryMonitor:
    def __init__(self, params) -> None:
        self.params = params
        self.voltage_v = float(params["BAT1_V_CHARGED"]) * int(params["BAT1_N_CELLS"])
        self.current_a = 0.0
        self.consumed_mah = 0.0
        self.energy_j = 0.0
        self._last_t: float | None = None

    def update(self, t_s: float, voltage_v: float, current_a: float) -> None:
        """A power-module reading at sim time t_s."""
        dt = 0.0 if self._last_t is None else t_s - self._last_t
        self._last_t = t_s
        self.voltage_v, self.current_a = float(voltage_v), float(current_a)
        if dt > 0:
            self.consumed_mah += self.current_a * dt / 3.6
            self.energy_j += self.voltage_v * self.current_a * dt

    @property
    def cells(self) -> int:
        return int(self.params["BAT1_N_CELLS"])

    @property
    def cell_voltage_v(self) -> float:
        return self.voltage_v / self.cells

    @property
    def remaining(self) -> float:
        return max(0.0, 1.0 - self.consumed_mah / float(self.params["BAT1_CAPACITY"]))

    @property
    def time_remaining_s(self) -> float:
        if self.current_a <= 0.1:
            return math.inf
        return (float(self.params["BAT1_CAPACITY"]) - self.consumed_mah) * 3.6 / self.current_a

    @property
    def charge_state(self) -> int:
        """PX4's battery warning: EMERGENCY / CRITICAL / LOW below the thresholds, else NONE (OK)."""
        r, p = self.remaining, self.params
        if r < p["BAT_EMERGEN_THR"]:
            return WARNING_EMERGENCY
        if r < p["BAT_CRIT_THR"]:
            return WARNING_CRITICAL
        if r < p["BAT_LOW_THR"]:
            return WARNING_LOW
        return WARNING_NONE
