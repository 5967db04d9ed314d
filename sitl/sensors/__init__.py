"""The world's sensors: the autopilot's only window on the simulated world.

`SensorModel` (sitl/sensors/ideal.py): `--sensors ideal`, the paper's assumption (the state itself, optionally
with the legacy SIM_GPS_NOISE / SIM_IMU_NOISE perturbations). `SensorSuite` (sitl/sensors/suite.py):
`--sensors realistic`, raw IMU, GPS, barometer and magnetometer samples with noise, bias, drift and latency
for the onboard estimator (autopilot/estimation). Figures and sources: docs/sensing.md.
"""

from sitl.sensors.ideal import SensorModel
from sitl.sensors.suite import SensorSuite

__all__ = ["SensorModel", "SensorSuite"]
