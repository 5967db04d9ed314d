"""A LiPo battery that drains with the power the rotors draw.

Rotor k turns at w_k against the drag torque k_m w_k^2 (eq. 1), so the shaft power is k_m w_k^3; the pack
delivers P = sum_k k_m w_k^3 / eta + P_avionics. Per cell, the open-circuit voltage falls from BAT1_V_CHARGED
to BAT1_V_EMPTY with the state of charge; the terminal voltage is OCV - I R with I from P = V I. The state of
charge integrates I over sim time from BAT1_CAPACITY. It is a SampleSink: the flight loop feeds it the rotor
speeds at the sample rate, so the drain is a pure function of the flight.

Failure injection (sitl/faults.py, PX4's battery_simulator): battery OFF makes the pack read empty: its
terminal voltage is that of an empty pack (BAT1_V_EMPTY per cell) at the current drawn, whatever its charge;
OK restores it. The flight software sees only this voltage and the current (its power module).
"""

from __future__ import annotations

import math

EFFICIENCY = 0.75  # motor and ESC, shaft power / electrical power
AVIONICS_W = 5.0
CELL_RESISTANCE_OHM = 0.008
LOW_FRACTION = 0.15  # PX4 BAT_LOW_THR
CRITICAL_FRACTION = 0.07  # PX4 BAT_CRIT_THR
EMERGENCY_FRACTION = 0.05  # PX4 BAT_EMERGEN_THR

CHARGE_OK, CHARGE_LOW, CHARGE_CRITICAL, CHARGE_EMERGENCY = 1, 2, 3, 4  # MAV_BATTERY_CHARGE_STATE


class Battery:
    def __init__(self, params, faults=None) -> None:
        self.params = params
        self.faults = faults  # the world's FaultState (sitl/faults.py); None: no injection
        self.consumed_mah = 0.0
        self.energy_j = 0.0
        self.current_a = 0.0
        self.power_w = AVIONICS_W
        self._last_t: float | None = None
        self.voltage_v = self.ocv_cell(1.0) * self.cells

    # ------------------------------------------------------------------ pack
    @property
    def cells(self) -> int:
        return int(self.params["BAT1_N_CELLS"])

    @property
    def capacity_mah(self) -> float:
        return float(self.params["BAT1_CAPACITY"])

    @property
    def remaining(self) -> float:
        """State of charge in [0, 1]."""
        return max(0.0, 1.0 - self.consumed_mah / self.capacity_mah)

    @property
    def cell_voltage_v(self) -> float:
        return self.voltage_v / self.cells

    @property
    def charge_state(self) -> int:
        r = self.remaining
        if r <= EMERGENCY_FRACTION:
            return CHARGE_EMERGENCY
        if r <= CRITICAL_FRACTION:
            return CHARGE_CRITICAL
        if r <= LOW_FRACTION:
            return CHARGE_LOW
        return CHARGE_OK

    @property
    def time_remaining_s(self) -> float:
        if self.current_a <= 0.1:
            return math.inf
        return (self.capacity_mah - self.consumed_mah) * 3.6 / self.current_a

    def ocv_cell(self, soc: float) -> float:
        """Open-circuit cell voltage: flat in the middle, falling away near empty."""
        vc, ve = float(self.params["BAT1_V_CHARGED"]), float(self.params["BAT1_V_EMPTY"])
        soc = min(max(soc, 0.0), 1.0)
        return ve + (vc - ve) * (1.0 - (1.0 - soc) ** 1.6)

    # ------------------------------------------------------------------ drain
    def update(self, t_s: float, rotor_radps) -> None:
        """Integrate the drain up to sim time t_s with the rotors at rotor_radps (rad/s)."""
        dt = 0.0 if self._last_t is None else t_s - self._last_t
        self._last_t = t_s
        km = float(self.params["SIM_KM"])
        shaft = 0.0
        for w in rotor_radps:
            aw = abs(w)
            shaft += km * aw * aw * aw
        power = shaft / EFFICIENCY + AVIONICS_W
        n = self.cells
        ocv = self.ocv_cell(self.remaining) * n
        r = CELL_RESISTANCE_OHM * n
        disc = ocv * ocv - 4.0 * r * power
        current = (ocv - math.sqrt(disc)) / (2.0 * r) if disc > 0 else ocv / (2.0 * r)
        self.current_a = current
        self.power_w = power
        if self.faults is not None and self.faults.battery == "off":  # PX4: force the battery empty
            ocv = float(self.params["BAT1_V_EMPTY"]) * n
        self.voltage_v = ocv - current * r
        if dt > 0:
            self.consumed_mah += current * dt / 3.6
            self.energy_j += power * dt

    def state(self) -> tuple:
        """(consumed mAh, energy J, current A, power W, voltage V, last update time, 1 if there was one):
        what `update` carries between calls (the compiled core, sitl/dynamics/flight_kernel.py)."""
        t = self._last_t
        return (self.consumed_mah, self.energy_j, self.current_a, self.power_w, self.voltage_v,
                0.0 if t is None else t, 0.0 if t is None else 1.0)

    def set_state(self, v) -> None:
        self.consumed_mah, self.energy_j, self.current_a, self.power_w, self.voltage_v = (float(x) for x in v[:5])
        self._last_t = float(v[5]) if v[6] != 0.0 else None

    # ------------------------------------------------------------------ SampleSink
    def on_sample(self, s) -> None:
        self.update(s.t_s, s.rotor_radps)

    def on_event(self, t_s: float, level: str, text: str) -> None:
        pass
