"""The flight software's battery estimate, from the power module's voltage and current readings (never the
world's battery model), as PX4's Battery library (lib/battery) makes it when the capacity is known:

- voltage-based state of charge: the load-compensated cell voltage V/n + I R (BAT1_R_INTERNAL) placed linearly
  between BAT1_V_EMPTY and BAT1_V_CHARGED;
- coulomb counting of the measured current over sim time against BAT1_CAPACITY;
- fused as PX4's estimateStateOfCharge: each reading pulls the estimate toward the voltage-based one with the
  weight 0.03 (1 - soc_v) (the lower the voltage, the harder: no deep discharge), takes off the charge used
  since the last reading, and never reports more than the coulomb count allows.

So a pack that reads empty (battery OFF injected in the world) is seen at once, and a normal drain is followed
by its coulomb count. Warning levels are PX4's: BAT_LOW_THR, BAT_CRIT_THR and BAT_EMERGEN_THR.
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
        self.soc = 1.0  # the fused state of charge
        self._initialized = False
        self._last_t: float | None = None

    def update(self, t_s: float, voltage_v: float, current_a: float) -> None:
        """A power-module reading at sim time t_s."""
        dt = 0.0 if self._last_t is None else t_s - self._last_t
        self._last_t = t_s
        self.voltage_v, self.current_a = float(voltage_v), float(current_a)
        used_mah = self.current_a * dt / 3.6 if dt > 0 else 0.0
        self.consumed_mah += used_mah
        if dt > 0:
            self.energy_j += self.voltage_v * self.current_a * dt
        soc_v = self.soc_voltage_based
        if not self._initialized:
            self._initialized = True
            self.soc = soc_v
        w = 0.03 * (1.0 - soc_v)
        soc = (1.0 - w) * self.soc + w * soc_v - used_mah / float(self.params["BAT1_CAPACITY"])
        self.soc = max(0.0, min(soc, self.coulomb_remaining))

    def state(self) -> tuple:
        """(voltage, current, consumed mAh, energy J, soc, initialized 0/1, time of the last reading or 0):
        what `update` carries from one reading to the next (the compiled core steps it as an array)."""
        return (self.voltage_v, self.current_a, self.consumed_mah, self.energy_j, self.soc,
                1.0 if self._initialized else 0.0, self._last_t if self._last_t is not None else 0.0)

    def set_state(self, v) -> None:
        """The inverse of `state` (after a stretch stepped by the compiled core)."""
        self.voltage_v, self.current_a, self.consumed_mah, self.energy_j, self.soc = (float(x) for x in v[:5])
        self._initialized = v[5] != 0.0
        self._last_t = float(v[6]) if self._initialized else None

    @property
    def soc_voltage_based(self) -> float:
        """State of charge from the load-compensated cell voltage (linear between empty and charged)."""
        p = self.params
        ve, vc = float(p["BAT1_V_EMPTY"]), float(p["BAT1_V_CHARGED"])
        v = self.voltage_v / self.cells + self.current_a * float(p["BAT1_R_INTERNAL"])
        return min(1.0, max(0.0, (v - ve) / (vc - ve)))

    @property
    def coulomb_remaining(self) -> float:
        return max(0.0, 1.0 - self.consumed_mah / float(self.params["BAT1_CAPACITY"]))

    @property
    def cells(self) -> int:
        return int(self.params["BAT1_N_CELLS"])

    @property
    def cell_voltage_v(self) -> float:
        return self.voltage_v / self.cells

    @property
    def remaining(self) -> float:
        return self.soc

    @property
    def time_remaining_s(self) -> float:
        if self.current_a <= 0.1:
            return math.inf
        return self.soc * float(self.params["BAT1_CAPACITY"]) * 3.6 / self.current_a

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
