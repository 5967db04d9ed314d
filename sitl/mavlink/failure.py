"""The failure-injection microservice: MAV_CMD_INJECT_FAILURE (param1 FAILURE_UNIT, param2 FAILURE_TYPE,
param3 instance, 0 = all), answered as PX4 answers it (DENIED while SYS_FAILURE_EN = 0, else ACCEPTED or
UNSUPPORTED), so MAVSDK's Failure plugin works. The fault itself is applied by `sitl.faults.inject_failure`,
the function headless `--inject` calls too. Motor FAILURE_TYPE_WRONG is partial thrust: param4 in (0, 1) is
the remaining fraction (default 0.5; not a PX4 field).
"""

from __future__ import annotations

import math

from sitl.faults import inject_failure
from sitl.mavlink.links import mavlink

M = mavlink


class FailureService:
    def __init__(self, server) -> None:
        self.s = server
        server.commands.register(M.MAV_CMD_INJECT_FAILURE, self.inject)

    def inject(self, link, cmd) -> tuple[int, str]:
        vals = (cmd.p1, cmd.p2, cmd.p3)
        if not all(math.isfinite(v) for v in vals):
            return M.MAV_RESULT_DENIED, "failure injection refused: non-finite parameter"
        unit, ftype, instance = (int(v + 0.5) for v in vals)  # PX4 rounds the float params this way
        value = cmd.p4 if math.isfinite(cmd.p4) and 0.0 < cmd.p4 < 1.0 else None
        return inject_failure(self.s.sim, unit, ftype, instance, value), ""
