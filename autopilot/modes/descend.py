"""PX4's Descend (the commander's fallback without a position estimate, COM_POS_FS): level attitude, no
position correction, a vertical-velocity descent, landed by the land detector.

PX4's Descend sinks at MPC_LAND_SPEED all the way down; its slower final phase (the land speed profile's crawl
at MPC_LAND_CRWL below MPC_LAND_ALT3) needs a distance to the ground, which PX4 takes from a range finder.
Here the estimator's barometric height above home gives it: above 2 x MPC_LAND_ALT3 the reference sinks at
MPC_LAND_SPEED, below MPC_LAND_ALT3 at MPC_LAND_CRWL, linearly in between. The crawl does not stop at the
baro zero (a baro error of some centimetres either way would otherwise make the vehicle hover above the
ground or hit it while braking): the vertical velocity setpoint stays on until the land detector confirms
contact, so the vehicle touches at the crawl speed. The height setpoint is the estimate itself (velocity
control, as PX4's Descend), so no height error builds up. Horizontally the reference follows the estimate (its
velocity while valid, else zero) and the heading is the current one.
"""

from __future__ import annotations

from autopilot.types import RefSample, SensorReading


def descend_speed_mps(height_m: float, params) -> float:
    """The land speed profile on the baro height above home: MPC_LAND_CRWL below MPC_LAND_ALT3, MPC_LAND_SPEED
    above twice that, linear in between."""
    v_land, v_crawl, h3 = params["MPC_LAND_SPEED"], params["MPC_LAND_CRWL"], params["MPC_LAND_ALT3"]
    v_crawl = min(v_crawl, v_land)
    if height_m <= h3:
        return v_crawl
    if height_m >= 2.0 * h3:
        return v_land
    return v_crawl + (v_land - v_crawl) * (height_m - h3) / h3


def descend_ref(s: SensorReading, params) -> RefSample:
    """The Descend reference for the reading s: sink at the profile's speed, hold nothing horizontally."""
    vz = -descend_speed_mps(s.pos_m[2], params)
    vx, vy = (s.vel_mps[0], s.vel_mps[1]) if s.vel_valid else (0.0, 0.0)
    return RefSample(s.pos_m, (vx, vy, vz), (0.0, 0.0, 0.0), s.euler_rad[2], 0.0, "landing")
