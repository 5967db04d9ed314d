"""The compiled stretch (`fly_stretch`, numba): many control periods of a headless flight in one call, over the
array layouts below; the contract (what it covers, where it stops, what it mirrors) is in
sitl/dynamics/flight_kernel.py's docstring, whose FlightKernel packs the state, calls it and unpacks it."""

from __future__ import annotations

import math

from numba import njit

from autopilot import battery_compiled as BC
from autopilot.compiled_cache import track
from autopilot.control import compiled as C
from autopilot.control import mpc_compiled as mc
from autopilot.control import wall_clock as _wall_clock
from autopilot.control.compiled import PS_N
from autopilot.control.wall_clock import monotonic_s
from autopilot.estimation import ekf_compiled as EC
from sitl import battery as _battery
from sitl.battery import AVIONICS_W, CELL_RESISTANCE_OHM, EFFICIENCY
from sitl.dynamics import kernels as _kernels
from sitl.dynamics.kernels import quad_step
from sitl.sensors import compiled as SC

MAX_STRETCH = 20000  # physics steps per call at most (buffers)
WIND_BLOCK = 20000  # steps of wind evaluated at once for an element (reused by its next stretches)
# an element without an end (the touchdown, the pad): stretches and wind blocks of this many steps at most, so
# a touchdown that lands in 0.3 s does not evaluate 20 s of wind it never flies
OPEN_STRETCH = 2000
NS = 108  # sample row: t, pos 1-3, vel 4-6, quat 7-10, euler 11-13, omega 14-16, on_ground 17, ref pos 18-20,
# ref vel 21-23, ref acc 24-26, ref yaw 27, attitude setpoint 28-30, wind 31-33, wind force 34-36, U 37-40,
# rotor speeds 41-44, rotor commands 45-48, a_cmd 49-51, lat lon alt 52-54, idle 55, pid-mpc: a_pid 56-58,
# delta 59-62, d_hat 63-65; realistic sensing (sample_fields.fill_sensing): the estimate pos 66-68, vel 69-71,
# quat 72-75, euler 76-78; IMU t 79, gyro 80-82, accel 83-85; GPS t 86, lat lon alt 87-89, vel 90-92, eph 93,
# epv 94, satellites 95, fix 96; baro t 97, pressure 98, temperature 99; mag t 100, field 101-103
NS_PID = 66  # the columns a PID flight with ideal sensing writes (0-65): its rows are only this wide
RD_N = 21  # reading: pos 0-2, vel 3-5, quat 6-9, euler 10-12, omega 13-15, accel 16-18, on_ground 19, t 20
CK_N = 27  # checks: element end 0, fault time or data-link deadline 1, fd armed 2, fd roll on 3, roll limit 4,
# fd pitch on 5, pitch limit 6, battery level 7, fence exit 8, next fence check 9, fence period 10, airborne seen 11,
# last control time 12, samples wanted 13, landed 14, land-detector ground time 15 (NaN: none), navigator
# touchdown timer running 16, its start 17 (NaN: none), navigator landed 18, LAND_CONFIRM_S 19,
# LANDED_CONFIRM_S 20, touchdown time pending 21, landed since 22 (NaN: none), idle on the ground 23,
# COM_DISARM_LAND 24, idle rotor speed 25, pid-mpc as reset() left it (AdaptivePidMpc.at_reset) 26
(EXIT_WINDOW, EXIT_ELEMENT, EXIT_FAULT, EXIT_GROUND, EXIT_FAILURE_DETECTOR, EXIT_BATTERY, EXIT_FENCE,
 EXIT_TOUCHDOWN, EXIT_MPC, EXIT_SENSING, EXIT_NOISE) = range(11)
SNAP_N = SC.SS_N + SC.LS_N + EC.ES_N + 16 + RD_N + 6  # a control step's sensing, to take back (_snapshot)
KIND_PID, KIND_MPC = 0, 1  # the controller: PidCascade, AdaptivePidMpc with its compiled upper level
SL_N = 7  # pid-mpc's last solve as its log internals carry it: solve_ms 0, status code 1 (mpc_compiled.status_code),
# fallback 2, iterations 3; the wall-time budget s 4 (0: none), the stage code 5, solves in this stretch 6
SV_N = 4096  # solves one stretch records at most (rows: wall s, status, iterations, over budget)
BW_N = 14  # world battery: consumed 0, energy 1, current 2, power 3, voltage 4, last t 5, has last 6, km 7,
# cells 8, V charged 9, V empty 10, capacity 11, off 12, OCV exponent 13


@njit(cache=True, inline="always")
def battery_update(bw, t, w0, w1, w2, w3):
    """sitl.battery.Battery.update in place on bw."""
    dt = 0.0 if bw[6] == 0.0 else t - bw[5]
    bw[5], bw[6] = t, 1.0
    km = bw[7]
    shaft = 0.0
    for w in (w0, w1, w2, w3):
        aw = abs(w)
        shaft += km * aw * aw * aw
    power = shaft / EFFICIENCY + AVIONICS_W
    n = bw[8]
    rem = 1.0 - bw[0] / bw[11]
    rem = rem if rem > 0.0 else 0.0
    soc = 0.0 if 0.0 > rem else rem
    soc = 1.0 if 1.0 < soc else soc
    vc, ve = bw[9], bw[10]
    ocv = (ve + (vc - ve) * (1.0 - math.pow(1.0 - soc, bw[13]))) * n
    r = CELL_RESISTANCE_OHM * n
    disc = ocv * ocv - 4.0 * r * power
    current = (ocv - math.sqrt(disc)) / (2.0 * r) if disc > 0 else ocv / (2.0 * r)
    bw[2], bw[3] = current, power
    if bw[12] != 0.0:
        ocv = ve * n
    bw[4] = ocv - current * r
    if dt > 0:
        bw[0] += current * dt / 3.6
        bw[1] += power * dt


@njit(cache=True, inline="always")
def _read(s, a, clock, rd):
    for i in range(13):
        rd[i if i < 10 else i + 3] = s[i]
    C.quat_to_euler(s[6], s[7], s[8], s[9], rd, 10)
    rd[16], rd[17], rd[18] = a[3], a[4], a[5]
    rd[19] = a[10]
    rd[20] = clock[0]


@njit(cache=True, inline="always")
def _swap(snap, o, v, back):
    """v into snap[o:], or (back) snap[o:] into v; returns the offset after v."""
    for i in range(v.shape[0]):
        if back:
            v[i] = snap[o + i]
        else:
            snap[o + i] = v[i]
    return o + v.shape[0]


@njit(cache=True, inline="always")
def _snapshot(ss, last, es, x, rd, hist, nk, snap, snap_nk, back, full):
    """The state one control step's sensing and estimation can change (the history row it may write next) into
    the snapshot, or (back) the snapshot into the state; the covariance apart (_snapshot_p). Array by array,
    element by element. Not `full`: the reading and the last GPS fix's fields of the measurements only. The rest
    is read back only at a step that is taken back, and a step is taken back only at the stretch's first control
    step or when the estimator hands it back (EXIT_SENSING), which `_may_hand_back` tells before the sensing
    runs; the reading and the fix's quality from before the step are read at any step the stretch stops after
    (KernelSensing.unpack: ekf_compiled.reading_of reads the fix's fields, M_GPS .. M_GPS + 11, and no other
    measurement)."""
    o = ss.shape[0]
    if full:
        _swap(snap, 0, ss, back)
        o = _swap(snap, o, last, back)
    else:
        _swap(snap, o + EC.M_GPS, last[EC.M_GPS:EC.M_GPS + 12], back)
        o += last.shape[0]
    if full:
        _swap(snap, o, es, back)
        _swap(snap, o + es.shape[0], x, back)
    o = _swap(snap, o + es.shape[0] + x.shape[0], rd, back)
    if full:
        r = (int(es[EC.S_HI]) + 1) % EC.HIST_N
        for i in range(hist.shape[1]):
            if back:
                hist[r, i] = snap[o + i]
            else:
                snap[o + i] = hist[r, i]
        for i in range(4):
            if back:
                nk[i] = snap_nk[i]
            else:
                snap_nk[i] = nk[i]


@njit(cache=True, inline="always")
def _may_hand_back(ss, gq, ep, es, t):
    """Whether ekf_step at IMU time t may return 1 (the reference's step), from the state before the sensing:
    a GPS fix may arrive (its checks may fail), or with none the validity timeouts may already be out (without a
    fix only the baro's time moves, and only forward: if they hold before the step they hold after it). Before
    the estimator flies (aligning, or its GPS checks running): at any step."""
    if es[EC.S_PHASE] != EC.PH_FLYING or t >= ss[SC.S_GPS_NEXT] - 1e-9:
        return True
    if ss[SC.S_COUNT] > 0 and gq[int(ss[SC.S_HEAD]), 0] <= t + 1e-9:
        return True
    tout = ep[EC.P_TOUT]
    return not (t - es[EC.S_TPOS] < tout and t - es[EC.S_TVEL] < tout and t - es[EC.S_THGT] < tout
                and t - es[EC.S_TGPS] < EC.E.GPS_TIMEOUT_S)


@njit(cache=True, inline="always")
def _snapshot_p(P, snap_p, back):
    """The covariance into its snapshot, or back: only at a step whose estimation may change it
    (ekf_compiled.may_change_p)."""
    n = P.shape[0]
    for i in range(n):
        for j in range(n):
            if back:
                P[i, j] = snap_p[i, j]
            else:
                snap_p[i, j] = P[i, j]


@njit(cache=True)
def _solved(mem, sl, sv, status, elapsed_s):
    """After a solve in the kernel: AdaptivePidMpc._update_compiled's wall-time budget (a late but valid solution
    held for the next control step), the solve recorded for its statistics, the log internals' last solve."""
    ok = status > 0
    over = mc.apply_budget(mem, sl[4], status, elapsed_s)
    n = int(sl[6])
    sv[n, 0], sv[n, 1], sv[n, 2], sv[n, 3] = elapsed_s, status, mem[mc.ITERS], 1.0 if over else 0.0
    sl[6] = n + 1
    sl[0] = elapsed_s * 1e3
    sl[1] = mc.OVER_BUDGET if over else status
    sl[2] = 1.0 if (not ok or over) else 0.0
    sl[3] = mem[mc.ITERS]


# nogil: no Python object inside (a worker's event loop runs beside it). _nrt=False: compiled without numba's
# reference counting (atomic increments and decrements around every array an inlined callee binds, 8-15 % of a
# stretch under perf); nothing here allocates (the EKF works in EC.workspace(), the mixer in mix_f), and the callees
# that are not inlined count references on their own
@njit(cache=True, nogil=True, _nrt=False)
def fly_stretch(k0, k_end, dt, ctrl_div, sample_div, ctrl_dt, integrator, s, a, pv, clock, pp, ps, el, ctl, rd,
                ref, bw, bm, ck, winds, wind_last, smp, kind, mem, mcfg, sensing, sp, ss, nk, gq, last,
                n_imu, n_gps, n_baro, n_mag, sgeo, ep, es, x, P, hist, snap, snap_nk, snap_p, ew, qpd, ws, pid_i,
                mix_f, sl, sv, disarmed):
    """Physics steps k0 .. k_end - 1 (k0 a control step) until an exit; returns (next step, samples, reason,
    whether step k's sensing ran).
    sensing: the realistic sensors (sitl/sensors/compiled.py) and the EKF (autopilot/estimation/ekf_compiled.py)
    give the reading. A step they hand back (EXIT_SENSING, EXIT_NOISE) is taken back (_snapshot) for the
    reference to take whole; at a step that stops after the reading (the element's end, the solve record full, a
    check that may act) the sensing stays done and the reference takes the step on from its control with that
    reading (but at k0, where the stretch made no progress: taken back)."""
    two = pp[C.P_TWO]
    k = k0
    ns = 0
    sensed = -1
    p_saved = False  # whether the last sensed step saved the covariance (it may change P)
    reason = EXIT_WINDOW
    want = ck[13] != 0.0
    read_k = -1  # the step whose state the reading rd holds (ideal sensing: its Euler angles are the sample's)
    # the next control and sample steps (k % ctrl_div == 0, k % sample_div == 0) counted, not divided for
    next_ctrl = k0 + (ctrl_div - k0 % ctrl_div) % ctrl_div
    next_sample = k0 + (sample_div - k0 % sample_div) % sample_div
    while k < k_end:
        t = k * dt
        if k == next_ctrl:
            next_ctrl += ctrl_div
            if t >= ck[1] - 1e-9:
                reason = EXIT_FAULT
                break
            if sensing:
                tc = clock[0]
                if SC.sense_blocked(sp, ss, nk, gq, tc, n_imu, n_gps, n_baro, n_mag):
                    reason = EXIT_NOISE  # more normals than drawn ahead (or a ring slot): the reference's step
                    break
                full = k == k0 or _may_hand_back(ss, gq, ep, es, tc)  # (a step that may be taken back)
                _snapshot(ss, last, es, x, rd, hist, nk, snap, snap_nk, False, full)
                sensed = k
                got = SC.sense_step(sp, ss, nk, gq, last, n_imu, n_gps, n_baro, n_mag, sgeo, s, a, tc)
                p_saved = full and EC.may_change_p(es, last, got)
                if p_saved:
                    _snapshot_p(P, snap_p, False)
                if EC.ekf_step(ep, es, x, P, hist, last, got, tc, a[10] != 0.0, rd, ew) != 0:
                    reason = EXIT_SENSING
                    break
            else:
                _read(s, a, clock, rd)
                read_k = k
            if t >= ck[0]:  # the element's end (after the reading: the reference's control takes the step on)
                reason = EXIT_ELEMENT
                break
            grounded = rd[19] != 0.0
            landed = ck[14] != 0.0
            # land detector (Autopilot._land_detect) and the navigator's touchdown timer: stop before either acts
            ground_t, since = ck[15], ck[17]
            if grounded:
                ground_t = t if math.isnan(ground_t) else ground_t
                if not landed and t - ground_t >= ck[19]:
                    reason = EXIT_GROUND
                    break
                if ck[16] != 0.0:
                    since = t if math.isnan(since) else since
                    if t - since >= ck[20] and ck[18] == 0.0:
                        reason = EXIT_GROUND
                        break
            else:
                ground_t = math.nan
                if landed and rd[2] > 0.05:
                    reason = EXIT_GROUND
                    break
                if ck[16] != 0.0:
                    since = math.nan
            # commander: failure detector (in flight), battery level, fence checks
            if not landed and ck[2] != 0.0 and ((ck[3] != 0.0 and abs(rd[10]) > ck[4])
                                                or (ck[5] != 0.0 and abs(rd[11]) > ck[6])):
                reason = EXIT_FAILURE_DETECTOR
                break
            if BC.monitor_charge_state(bm) > ck[7]:
                reason = EXIT_BATTERY
                break
            fence_due = t >= ck[9]
            if fence_due and ck[8] != 0.0 and not landed:
                reason = EXIT_FENCE
                break
            if ck[23] != 0.0:  # Commander._auto_disarm, idle on the ground since the last step
                if math.isnan(ck[22]) or (ck[24] >= 0 and t - ck[22] >= ck[24]):
                    reason = EXIT_GROUND
                    break
            if disarmed:  # Autopilot._reference disarmed: the reading at rest ("ground")
                ref[0], ref[1], ref[2] = rd[0], rd[1], rd[2]
                for i in range(3, 9):
                    ref[i] = 0.0
                ref[9], ref[10] = rd[12], 0.0
            else:
                C.element_sample(el, t, two, ref)
            idle = not disarmed and landed and ref[2] <= rd[2] + 0.02 and ref[5] <= 0.0
            solve = kind == KIND_MPC and not disarmed and not idle and not grounded and \
                mem[mc.SINCE] + 1.0 >= mcfg[mc.C_DIV]
            if kind == KIND_MPC and ((idle and ck[26] == 0.0) or (solve and sl[6] >= SV_N)):
                # a controller reset to run (idle on the ground, the controller not as reset() left it), or the
                # stretch's solve record full: AdaptivePidMpc's step
                reason = EXIT_MPC
                break
            if fence_due:
                ck[9] = t + ck[10]
            ck[15], ck[17] = ground_t, since
            if disarmed:  # Autopilot.update disarmed: no output (rotors stopped), the attitude as setpoint
                for i in range(8):
                    ctl[i] = 0.0
                ctl[8], ctl[9], ctl[10] = rd[10], rd[11], rd[12]
            elif idle:
                # idle on the ground (Autopilot.update): idle rotors, controller reset
                for i in range(4):
                    ctl[i], ctl[4 + i] = ck[25], 0.0
                ctl[8], ctl[9], ctl[10] = rd[10], rd[11], rd[12]
                for i in range(PS_N):
                    ps[i] = 0.0
                ck[23] = 1.0
            elif kind == KIND_MPC:
                # AdaptivePidMpc._update_compiled on a step without a solve: the PID's outer loop, the rotor
                # model and observer (mpc_compiled.mpc_observe), the held correction, the PID's inner loops
                ax, ay, az = C.pid_acceleration(pp, ps, rd, ref, ctrl_dt, grounded)
                if solve:  # _update_compiled's CompiledUpperLevel.step with a solve, timed around it as there
                    t0 = monotonic_s()
                    mc.mpc_observe(mem, mcfg, rd[6], rd[7], rd[8], rd[9], rd[16], rd[17], rd[18], ctrl_dt,
                                   grounded)
                    pid_i[0], pid_i[1], pid_i[2], pid_i[3] = ps[0], ps[1], ps[2], ps[5]
                    status = mc.mpc_solve(mem, mcfg, qpd, ws, rd, ref, pid_i, int(sl[5]))
                    _solved(mem, sl, sv, status, monotonic_s() - t0)
                else:
                    mc.mpc_observe(mem, mcfg, rd[6], rd[7], rd[8], rd[9], rd[16], rd[17], rd[18], ctrl_dt,
                                   grounded)
                dx, dy, dz, dr = mem[mc.DELTA], mem[mc.DELTA + 1], mem[mc.DELTA + 2], mem[mc.DELTA + 3]
                yaw_rate = ref[10] + dr if dr != 0.0 else ref[10]
                C.pid_from_acceleration(pp, ps, rd, ref, ax + dx, ay + dy, az + dz, yaw_rate, ctrl_dt, grounded, mix_f,
                                        ctl)
                for i in range(4):
                    mem[mc.CMD + i] = ctl[i]
                    ctl[17 + i] = mem[mc.DELTA + i]
                ctl[14], ctl[15], ctl[16] = ax, ay, az
                for i in range(3):
                    ctl[21 + i] = mem[mc.D_HAT + i]
                ck[23] = 0.0
                ck[26] = 0.0
            else:
                C.pid_update(pp, ps, rd, ref, ctrl_dt, grounded, mix_f, ctl)
                ck[23] = 0.0
            ck[12] = t
        if k == next_sample:
            next_sample += sample_div
            battery_update(bw, t, s[13], s[14], s[15], s[16])
            BC.monitor_update(bm, t, bw[4], bw[2])
            if want:
                row = smp[ns]
                row[0] = t
                for i in range(13):
                    row[1 + i if i < 10 else 4 + i] = s[i]
                if read_k == k:  # (the same state through the same function: the reading's angles)
                    row[11], row[12], row[13] = rd[10], rd[11], rd[12]
                else:
                    C.quat_to_euler(s[6], s[7], s[8], s[9], row, 11)
                row[17] = a[10]
                for i in range(10):
                    row[18 + i] = ref[i]
                row[28], row[29], row[30] = ctl[8], ctl[9], ctl[10]
                row[31], row[32], row[33] = wind_last[0], wind_last[1], wind_last[2]
                row[34], row[35], row[36] = a[0], a[1], a[2]
                for i in range(4):
                    row[37 + i] = a[6 + i]
                    row[41 + i] = s[13 + i]
                    row[45 + i] = ctl[i]
                row[49], row[50], row[51] = ctl[11], ctl[12], ctl[13]
                # (lat lon alt 52-54: filled when the rows are read, SampleBlock.rows: fill_geodetic)
                row[55] = 1.0 if disarmed else ck[23]  # (no internals in the log)
                for i in range(10):
                    row[56 + i] = ctl[14 + i]
                if kind == KIND_MPC:
                    for i in range(4):
                        row[104 + i] = sl[i]
                if sensing:
                    for i in range(13):
                        row[66 + i] = rd[i]
                    row[79] = last[0]
                    for i in range(6):
                        row[80 + i] = last[2 + i]
                    for i in range(9):
                        row[86 + i] = last[8 + i]
                    row[95], row[96] = last[19], last[18]
                    for i in range(7):
                        row[97 + i] = last[20 + i]
                ns += 1
        j = k - k0
        wx, wy, wz = winds[j, 0], winds[j, 1], winds[j, 2]
        quad_step(s, a, pv, dt, ctl[0], ctl[1], ctl[2], ctl[3], wx, wy, wz, integrator)
        clock[0] += dt
        wind_last[0], wind_last[1], wind_last[2] = wx, wy, wz
        k += 1
        if a[10] == 0.0:
            ck[11] = 1.0
        elif ck[11] != 0.0 and ck[21] != 0.0:
            reason = EXIT_TOUCHDOWN  # Simulation.step's touchdown time: Python records it
            break
    if sensed == k:  # stopped after this step's sensing, before its control
        if reason == EXIT_SENSING or k == k0:  # the reference takes it whole
            _snapshot(ss, last, es, x, rd, hist, nk, snap, snap_nk, True, True)
            if p_saved:
                _snapshot_p(P, snap_p, True)
            sensed = -1
        # else the reference takes it from its control on, on this reading (Simulation.presensed)
    return k, ns, reason, sensed == k


@njit(cache=True, nogil=True)
def fill_geodetic(rows, geo):
    """The sample rows' lat, lon, alt (columns 52-54) from their positions (columns 1-3): the kernel leaves them
    to whoever reads the rows (the metrics do not), with the arithmetic the kernel's step used (C.to_geodetic,
    geo = LocalFrame.geodetic_params() and 3.0)."""
    three = geo[16]
    for r in range(rows.shape[0]):
        row = rows[r]
        C.to_geodetic(geo, three, row[1], row[2], row[3], row, 52)


# numba's cache stamp: this file and what its kernels call or read (autopilot/compiled_cache.py)
track(globals(), C, BC, mc, _wall_clock, EC, _battery, _kernels, SC)
