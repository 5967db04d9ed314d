"""The International Standard Atmosphere's troposphere (ISO 2533, valid to 11 km): static pressure and
temperature at a geometric altitude AMSL. The world's barometer reads this; the flight software inverts it.
"""

from __future__ import annotations

P0_PA = 101325.0
T0_K = 288.15
LAPSE_K_PER_M = 0.0065
EXPONENT = 5.25588  # g M / (R L)


def temperature_k(alt_amsl_m: float) -> float:
    return T0_K - LAPSE_K_PER_M * alt_amsl_m


def pressure_pa(alt_amsl_m: float) -> float:
    return P0_PA * (temperature_k(alt_amsl_m) / T0_K) ** EXPONENT
