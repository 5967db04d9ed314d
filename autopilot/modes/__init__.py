"""Flight modes beyond the navigator's: Orbit, Follow Me, manual sticks (Position, Altitude, Stabilized,
Acro) and attitude / body-rate setpoints (offboard), each a small object the Autopilot asks for a reference
(RefSample) or an attitude setpoint (AttitudeSetpoint) every control step."""

from autopilot.modes.attitude import AttitudeControl, AttitudeSetpoint
from autopilot.modes.follow import FollowTarget
from autopilot.modes.manual import ATTITUDE_STICK_MODES, ManualSticks, rc_lost
from autopilot.modes.orbit import Orbit

__all__ = ["ATTITUDE_STICK_MODES", "AttitudeControl", "AttitudeSetpoint", "FollowTarget", "ManualSticks", "Orbit",
           "rc_lost"]
