"""Mission execution: turns the mission's items into reference segments (eq. 18-19) and tracks progress.

Items are taken in order. DO_CHANGE_SPEED sets the speed of the legs that follow (speed type 0/1 horizontal,
2 climb, 3 descent). Runs of NAV_WAYPOINT items with no hold time are flown through as one chain (quintic
legs with via velocities); the chain stops at a waypoint with a hold time, at the last item, and before any
other item. NAV_TAKEOFF flies from where the vehicle is to the item (stage `takeoff`); NAV_LAND flies to the
item's point on the ground and touches down (stage `landing`: one descending leg when the approach is at least
45 degrees steep, else level to above the point first, as PX4's MOVE_TO_LAND); NAV_RETURN_TO_LAUNCH climbs to
RTL_RETURN_ALT, flies home and lands. NAV_LOITER_TIME holds p1 s at its point, NAV_LOITER_UNLIM holds there for good,
NAV_DELAY holds p1 s where the vehicle is, DO_JUMP repeats (p2 times) from item p1. Camera and gimbal items
are skipped. A stop point counts as reached when its leg's reference has ended and the vehicle is within the
acceptance radius (p2, else NAV_ACC_RAD); until then the reference waits there.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from autopilot.guidance.segments import AtPoint, Hold, Limits, Segment, plan_chain
from autopilot.mission.geo import LocalFrame
from autopilot.mission.model import (
    AMSL_FRAMES,
    DO_CHANGE_SPEED,
    DO_JUMP,
    NAV_DELAY,
    NAV_LAND,
    NAV_LOITER_TIME,
    NAV_LOITER_UNLIM,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    Mission,
    MissionItem,
)
from autopilot.mission.path import land_approach
from autopilot.types import RefSample, Vec3

ROUTE_TOLERANCE_M = 0.75  # a fly-through chain may leave the straight legs by at most this much
TOUCHDOWN_SPEED_FRACTION = 0.5  # below the ground the reference keeps descending at this x MPC_LAND_SPEED
LANDED_CONFIRM_S = 0.3


def limits_from_params(p, v_xy: float | None = None, v_up: float | None = None,
                       v_down: float | None = None) -> Limits:
    return Limits(
        v_xy_mps=v_xy or p["MPC_XY_CRUISE"], v_up_mps=v_up or p["MPC_Z_VEL_MAX_UP"],
        v_down_mps=v_down or p["MPC_Z_VEL_MAX_DN"], a_xy_mps2=p["MPC_ACC_HOR"], a_up_mps2=p["MPC_ACC_UP_MAX"],
        a_down_mps2=p["MPC_ACC_DOWN_MAX"], yaw_rate_radps=math.radians(p["MPC_YAWRAUTO_MAX"]),
    )


class Touchdown(AtPoint):
    """After a landing leg: keep descending slowly until the land detector confirms contact."""

    __slots__ = ("t0", "pos", "yaw", "speed", "leg", "item", "stage_t0", "stage_duration", "T", "heading")

    def __init__(self, t0: float, pos: Vec3, yaw: float, speed: float, leg: int, item: int,
                 stage_t0: float, stage_duration: float) -> None:
        self.t0, self.pos, self.yaw, self.speed, self.leg, self.item = t0, pos, yaw, speed, leg, item
        self.stage_t0, self.stage_duration, self.T, self.heading = stage_t0, stage_duration, math.inf, yaw

    def sample(self, t: float) -> RefSample:
        dz = max(-1.0, -self.speed * (t - self.t0))
        return RefSample((self.pos[0], self.pos[1], self.pos[2] + dz), (0.0, 0.0, -self.speed if dz > -1 else 0.0),
                         (0.0, 0.0, 0.0), self.yaw, 0.0, "landing", self.leg, self.stage_t0,
                         self.stage_duration, self.heading, self.t0, 0.0)


class MissionNavigator:
    """Flies a Mission from a start state; the Autopilot calls `update` every control step."""

    def __init__(self, mission: Mission, frame: LocalFrame, params,
                 emit: Callable[[str, str], None] | None = None,
                 on_reached: Callable[[int], None] | None = None) -> None:
        self.mission = mission
        self.frame = frame
        self.params = params
        self.emit = emit or (lambda level, text: None)
        self.on_reached = on_reached or (lambda seq: None)
        self.seq = 0
        self.finished = False
        self.landed = False
        self.active: list = []  # queue of Segment / Hold / Touchdown
        self.v_xy = self.v_up = self.v_down = None
        self.jumps_done: dict[int, int] = {}
        self.leg = 0
        self._ground_since: float | None = None
        self._pending_reach: list[tuple[object, int, float]] = []  # (element, item, acceptance radius)
        self.last_ref: RefSample | None = None
        self._waiting = False

    # ------------------------------------------------------------------ geometry
    def item_position(self, it: MissionItem, here: Vec3) -> Vec3:
        """ENU position of an item; NaN latitude/longitude mean 'here', NaN altitude 'current altitude'."""
        if math.isnan(it.x) or math.isnan(it.y):
            e, n = here[0], here[1]
        else:
            e, n = self.frame.horizontal_enu(it.x, it.y)
        if math.isnan(it.z):
            u = here[2]
        elif it.frame in AMSL_FRAMES:
            u = it.z - self.frame.alt0
        else:
            u = it.z
        return (e, n, u)

    def _limits(self) -> Limits:
        return limits_from_params(self.params, self.v_xy, self.v_up, self.v_down)

    def _acc_radius(self, it: MissionItem) -> float:
        r = it.param2 if it.command == NAV_WAYPOINT and not math.isnan(it.param2) and it.param2 > 0 else 0.0
        return r or self.params["NAV_ACC_RAD"]

    # ------------------------------------------------------------------ planning
    def start(self, t: float, pos: Vec3, yaw: float, seq: int = 0) -> None:
        self.seq = seq
        for it in self.mission.items[:seq]:  # resuming: the speeds set by the items already flown still hold
            if it.command == DO_CHANGE_SPEED:
                self._apply_speed(it)
        self.finished = self.landed = False
        self.active = []
        self._pending_reach = []
        self.leg = 0
        self._plan_next(t, pos, yaw)

    def _plan_next(self, t: float, pos: Vec3, yaw: float) -> None:
        """Plan the next nav element from the current item on; skips and applies non-nav items."""
        items = self.mission.items
        guard = 0
        while self.seq < len(items):
            guard += 1
            if guard > 10 * len(items) + 100:
                self.emit("error", "mission: DO_JUMP loop without a nav item, holding")
                break
            it = items[self.seq]
            cmd = it.command
            if cmd == DO_CHANGE_SPEED:
                self._apply_speed(it)
                self._reached(self.seq)
                self.seq += 1
                continue
            if cmd == DO_JUMP:
                target, repeat = int(it.param1), int(it.param2) if not math.isnan(it.param2) else 0
                done = self.jumps_done.get(self.seq, 0)
                if repeat < 0 or done < repeat:
                    self.jumps_done[self.seq] = done + 1
                    self.emit("info", f"mission: jump to item {target} ({done + 1}/{repeat})")
                    self.seq = target
                else:
                    self.seq += 1
                continue
            if cmd == NAV_DELAY:
                hold_s = it.param1 if not math.isnan(it.param1) and it.param1 >= 0 else 0.0
                h = Hold(t, pos, yaw, hold_s, "hold", self.leg, self.seq)
                self.active = [h]
                self._pending_reach = [(h, self.seq, math.inf)]
                self.seq += 1
                return
            if cmd == NAV_RETURN_TO_LAUNCH:
                self._plan_return(t, pos, yaw, self.seq)
                self.seq += 1
                return
            if cmd in (NAV_TAKEOFF, NAV_LAND, NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_WAYPOINT):
                self._plan_position_run(t, pos, yaw)
                return
            # camera / gimbal / markers: skipped (validated earlier)
            self.seq += 1
        if not self.active:
            self.finished = True
            h = Hold(t, pos, yaw, math.inf, "hold", self.leg, -1)
            self.active = [h]

    def _apply_speed(self, it: MissionItem) -> None:
        speed = it.param2
        if not math.isnan(speed) and speed > 0:
            kind = 1 if math.isnan(it.param1) else int(it.param1)
            if kind in (0, 1):
                self.v_xy = speed
            elif kind == 2:
                self.v_up = speed
            elif kind == 3:
                self.v_down = speed

    def _skip_same_speed(self, seq: int, passed: dict[int, list[int]]) -> int:
        """MAVSDK's Mission plugin puts a DO_CHANGE_SPEED after every waypoint that has a speed. One that leaves
        the horizontal speed as it is does not end a fly-through chain (PX4 does not stop there either): step
        over it when a waypoint follows, and count it reached with the waypoint before it."""
        items = self.mission.items
        k = seq
        skipped = []
        while k < len(items) and items[k].command == DO_CHANGE_SPEED:
            it = items[k]
            kind = 1 if math.isnan(it.param1) else int(it.param1)
            same = kind in (0, 1) and (math.isnan(it.param2) or it.param2 <= 0
                                       or it.param2 == (self.v_xy or self.params["MPC_XY_CRUISE"]))
            if not same:
                return seq
            skipped.append(k)
            k += 1
        if not skipped or k >= len(items) or items[k].command != NAV_WAYPOINT:
            return seq
        passed[seq - 1] = skipped
        return k

    def _plan_position_run(self, t: float, pos: Vec3, yaw: float) -> None:
        items = self.mission.items
        first = items[self.seq]
        lim = self._limits()
        points = [pos]
        idx: list[int] = []
        yaws: list[float | None] = []
        here = pos
        stage = {NAV_TAKEOFF: "takeoff", NAV_LAND: "landing"}.get(first.command, "cruise")
        seq = self.seq
        passed: dict[int, list[int]] = {}  # waypoint index -> speed items flown through right after it
        while seq < len(items):
            it = items[seq]
            if it.command not in (NAV_TAKEOFF, NAV_LAND, NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_WAYPOINT):
                break
            if idx and (it.command != NAV_WAYPOINT or stage != "cruise"):
                break
            p = self.item_position(it, here)
            if it.command == NAV_LAND:
                p = (p[0], p[1], 0.0 if math.isnan(it.z) or it.frame not in AMSL_FRAMES else p[2])
                if not math.isnan(it.z) and it.frame not in AMSL_FRAMES:
                    p = (p[0], p[1], it.z)
            points.append(p)
            idx.append(seq)
            yaws.append(math.pi / 2 - math.radians(it.param4) if it.command == NAV_WAYPOINT
                        and not math.isnan(it.param4) else None)
            here = p
            seq += 1
            hold = it.param1 if it.command in (NAV_WAYPOINT, NAV_LOITER_TIME) and not math.isnan(it.param1) else 0
            if it.command != NAV_WAYPOINT or hold > 0:
                break
            if stage == "cruise":
                seq = self._skip_same_speed(seq, passed)
        if stage == "landing" and len(points) == 2:
            segs = self._landing_legs(t, points[0], points[1], lim, yaw, idx[0])
        else:
            segs = plan_chain(t, points, lim, yaw, stage, self.leg + 1, idx, yaws)
        while len(points) > 2:
            k = first_cutting_via(segs, points, ROUTE_TOLERANCE_M)
            if k is None:
                break
            # the chain would cut the corner at points[k] by more than the tolerance: stop there instead
            points, idx, yaws = points[:k + 1], idx[:k], yaws[:k]
            segs = plan_chain(t, points, lim, yaw, stage, self.leg + 1, idx, yaws)
        self.leg += len(segs)
        last = items[idx[-1]]
        self.active = list(segs)
        self._pending_reach = []
        for s in segs[:-1]:
            if s.item == idx[-1]:
                continue  # the level leg of a landing: the item is reached only on the ground
            self._pending_reach.append((s, s.item, 0.0))
            self._pending_reach.extend((s, k, 0.0) for k in passed.get(s.item, ()))
        self._pending_reach.append((segs[-1], idx[-1], self._acc_radius(last)))
        end, end_yaw = segs[-1].end, segs[-1].yaw1
        if last.command == NAV_LAND:
            td = Touchdown(segs[-1].t_end, end, end_yaw, self.params["MPC_LAND_SPEED"] * TOUCHDOWN_SPEED_FRACTION,
                           segs[-1].leg, idx[-1], segs[-1].stage_t0, segs[-1].stage_duration)
            self.active.append(td)
            self._pending_reach[-1] = (td, idx[-1], -1.0)  # reached when landed
        else:
            hold = last.param1 if last.command in (NAV_WAYPOINT, NAV_LOITER_TIME) and not math.isnan(last.param1) \
                else 0.0
            if last.command == NAV_LOITER_UNLIM:
                hold = math.inf
            if hold > 0:
                self.active.append(Hold(segs[-1].t_end, end, end_yaw, hold, "hold", segs[-1].leg, idx[-1]))
        self.seq = idx[-1] + 1

    def _landing_legs(self, t: float, here: Vec3, land: Vec3, lim: Limits, yaw: float, item: int) -> list[Segment]:
        """NAV_LAND: one leg (eq. 18) from here down to the point on the ground, as the paper's stage III (P4 to
        P5: 2 m across, 5 m down), when the approach is at least as steep as 45 degrees or within the acceptance
        radius. A shallower approach is flown as PX4's MOVE_TO_LAND: level to above the point, then straight
        down, so that an altitude estimate off by dz does not put the touchdown dz / slope short of the point
        (a 15 m descent over a 724 m last leg touched down 35 m short with a 0.7 m baro/EKF bias)."""
        points = [here, *land_approach(here, land, self.params["NAV_ACC_RAD"])]
        segs: list[Segment] = []
        for a, b in zip(points, points[1:], strict=False):  # each leg from rest to rest
            t0, yaw0 = (segs[-1].t_end, segs[-1].yaw1) if segs else (t, yaw)
            segs += plan_chain(t0, [a, b], lim, yaw0, "landing", self.leg + 1 + len(segs), [item])
        for s in segs:
            s.stage_t0, s.stage_duration = t, segs[-1].t_end - t
        return segs

    def _plan_return(self, t: float, pos: Vec3, yaw: float, item: int) -> None:
        segs, td = plan_return(t, pos, yaw, self.params, self.leg + 1)
        self.leg += len(segs)
        for s in segs:
            s.item = item
        self.active = [*segs, td]
        td.item = item
        self._pending_reach = [(td, item, -1.0)]

    # ------------------------------------------------------------------ running
    def _reached(self, seq: int) -> None:
        if seq >= 0:
            self.on_reached(seq)

    def update(self, t: float, pos: Vec3, on_ground: bool) -> RefSample:
        """Reference for time t; advances through elements and items. `pos` is the estimated position."""
        if self._pending_reach and not self.landed:
            td = self._pending_reach[0][0]
            if isinstance(td, Touchdown) and td is not self.active[0] and any(e is td for e in self.active):
                # down before the landing leg's reference is (it descends slower than the vehicle may): the land
                # detector decides, as PX4's, so the item is reached before the auto-disarm (COM_DISARM_LAND)
                self._check_landed(t, td, on_ground)
        while True:
            el = self.active[0]
            if isinstance(el, Touchdown):
                ref = el.sample(t)
                self._check_landed(t, el, on_ground)
                break
            if t < el.t_end:
                ref = el.sample(t)
                break
            if self._pending_reach and self._pending_reach[0][0] is el:
                _, item, radius = self._pending_reach[0]
                if 0.0 < radius < math.inf and math.dist(pos, el.end) > radius:
                    self._waiting = True
                    ref = el.sample(el.t_end)
                    break  # hold the reference at the stop point until the vehicle is there
                self._pop_reach(el)
            lag = t - el.t_end if self._waiting else 0.0
            self._waiting = False
            self.active.pop(0)
            if not self.active:
                self._plan_next(el.t_end + lag, el.end, el.yaw1)
            elif lag > 0.0:
                for other in self.active:  # the vehicle arrived late: shift what follows
                    other.t0 += lag
                    if hasattr(other, "stage_t0"):
                        other.stage_t0 += lag
        self.last_ref = ref
        return ref

    def _check_landed(self, t: float, el: Touchdown, on_ground: bool) -> None:
        if not on_ground:
            self._ground_since = None
            return
        if self._ground_since is None:
            self._ground_since = t
        if t - self._ground_since >= LANDED_CONFIRM_S and not self.landed:
            self.landed = True
            self.finished = True
            self._pop_reach(el)
            self.emit("info", "mission: landed")

    def _pop_reach(self, el) -> None:
        while self._pending_reach and self._pending_reach[0][0] is el:
            _, item, _ = self._pending_reach.pop(0)
            self._reached(item)

    @property
    def touchdown_timer_s(self) -> float | None:
        """Since when the vehicle has been on the ground during a touchdown (None: it is not)."""
        return self._ground_since

    @touchdown_timer_s.setter
    def touchdown_timer_s(self, t: float | None) -> None:
        self._ground_since = t

    def touchdown_timer_runs(self) -> bool:
        """Whether `update` runs the touchdown timer now (the active element is a Touchdown, or a pending one
        follows the active landing leg)."""
        if not self.active:
            return False
        if isinstance(self.active[0], Touchdown):
            return True
        if self._pending_reach and not self.landed:
            td = self._pending_reach[0][0]
            return isinstance(td, Touchdown) and td is not self.active[0] and any(e is td for e in self.active)
        return False

    @property
    def current_seq(self) -> int:
        """The item being flown (MISSION_CURRENT.seq)."""
        if self._pending_reach:
            return self._pending_reach[0][1]
        return min(self.seq, max(len(self.mission.items) - 1, 0))


def _leg(a: Vec3, b: Vec3) -> tuple[Vec3, Vec3, float]:
    """A leg a -> b as (a, its direction b - a, that direction's squared length)."""
    d = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
    return a, d, d[0] * d[0] + d[1] * d[1] + d[2] * d[2]


def _dist_to(p: Vec3, a: Vec3, d: Vec3, L2: float) -> float:
    """Distance from p to the leg (a, d, L2) of _leg: to its nearest point, the ends included."""
    u = 0.0 if L2 <= 0.0 else ((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1] + (p[2] - a[2]) * d[2]) / L2
    u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
    return math.dist(p, (a[0] + u * d[0], a[1] + u * d[1], a[2] + u * d[2]))


def first_cutting_via(segs: list[Segment], points: list[Vec3], tol_m: float, samples: int = 24) -> int | None:
    """Index (in points) of the first via point around which the chain's reference leaves the polyline
    (its two neighbouring legs) by more than tol_m; None when the whole chain stays within it."""
    n = len(segs)
    for i, seg in enumerate(segs):
        legs = [_leg(points[j], points[j + 1]) for j in (i - 1, i, i + 1) if 0 <= j < n]
        worst = 0.0
        for k in range(1, samples):
            p = seg.position_m(seg.t0 + seg.T * k / samples)
            best = math.inf  # (the nearest of the legs; then the farthest sample: min and max, written out)
            for a, d, L2 in legs:
                x = _dist_to(p, a, d, L2)
                if x < best:
                    best = x
            if best > worst:
                worst = best
        if worst > tol_m:
            # the bulge of leg i comes from the via velocities at its ends: stop at its first via point
            return i if i >= 1 else 1
    return None


def plan_return(t: float, pos: Vec3, yaw: float, params, first_leg: int,
                home_en: tuple[float, float] = (0.0, 0.0)) -> tuple[list[Segment], Touchdown]:
    """Return to launch: climb to RTL_RETURN_ALT (if lower), fly home at that height, land at home."""
    lim = limits_from_params(params)
    alt = max(pos[2], params["RTL_RETURN_ALT"])
    segs: list[Segment] = []
    t0 = t
    here = pos
    legs = [(here[0], here[1], alt), (home_en[0], home_en[1], alt)]
    for target, stage in zip(legs, ("return", "return"), strict=True):
        if math.dist(here, target) > 0.05:
            s = plan_chain(t0, [here, target], lim, segs[-1].yaw1 if segs else yaw, stage,
                           first_leg + len(segs))[0]
            segs.append(s)
            t0 = s.t_end
            here = target
    ground = (home_en[0], home_en[1], 0.0)
    s = plan_chain(t0, [here, ground], lim, segs[-1].yaw1 if segs else yaw, "landing", first_leg + len(segs))[0]
    segs.append(s)
    td = Touchdown(s.t_end, ground, s.yaw1, params["MPC_LAND_SPEED"] * TOUCHDOWN_SPEED_FRACTION, s.leg, -1,
                   s.stage_t0, s.stage_duration)
    return segs, td
