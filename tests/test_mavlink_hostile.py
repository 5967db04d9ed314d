"""Hostile and broken input: nothing kills the vehicle, a mission is replaced only by a complete valid transfer,
and with a signing key only correctly signed frames are obeyed."""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest
from vehicle_fixtures import PyGcs, mavlink, vehicle_starter

M = mavlink
NAN = math.nan
LAT0, LON0 = -22128000, -809563000  # sitl.sim.DEFAULT_HOME in degE7


@pytest.fixture
def vehicles(tmp_path):
    yield from vehicle_starter(tmp_path)


def responsive(gcs: PyGcs) -> bool:
    gcs.send(M.MAVLink_param_request_read_message(1, 1, b"MIS_TAKEOFF_ALT", -1))
    return gcs.wait("PARAM_VALUE", 2.0, lambda m: m.param_id == "MIS_TAKEOFF_ALT") is not None


def wp(seq, lat=LAT0 + 2000, lon=LON0 + 1500, alt=10.0, cmd=16, mission_type=0):
    return M.MAVLink_mission_item_int_message(1, 1, seq, 6, cmd, 0, 1, 0.0, 2.0, 0.0, NAN, lat, lon, alt,
                                              mission_type)


def upload(gcs: PyGcs, items: list, mission_type: int = 0, skip: set | None = None, dup: bool = False):
    """Serve the vehicle's item requests; returns the final MISSION_ACK (or None)."""
    gcs.send(M.MAVLink_mission_count_message(1, 1, len(items), mission_type))
    end = time.monotonic() + 10.0
    skip = set(skip or ())
    while time.monotonic() < end:
        m = gcs.wait(("MISSION_REQUEST_INT", "MISSION_ACK"), 3.0)
        if m is None:
            return None
        if m.get_type() == "MISSION_ACK":
            return m
        if m.seq in skip:
            skip.discard(m.seq)  # drop it once: the vehicle must ask again
            continue
        gcs.send(items[m.seq])
        if dup:
            gcs.send(items[m.seq])
    return None


def download(gcs: PyGcs, mission_type: int = 0) -> list:
    gcs.send(M.MAVLink_mission_request_list_message(1, 1, mission_type))
    c = gcs.wait("MISSION_COUNT", 1.5, lambda m: m.mission_type == mission_type)
    out = []
    for s in range(c.count):
        gcs.send(M.MAVLink_mission_request_int_message(1, 1, s, mission_type))
        out.append(gcs.wait("MISSION_ITEM_INT", 1.0, lambda m, s=s: m.seq == s))
    gcs.send(M.MAVLink_mission_ack_message(1, 1, 0, mission_type))
    return out


def key_of(m):
    return (m.seq, m.frame, m.command, m.x, m.y, m.z, m.param2, m.mission_type)


def test_transfers_replace_the_mission_only_when_complete_and_valid(vehicles):
    v = vehicles(speed=5.0)
    gcs = PyGcs(v.port)
    try:
        assert gcs.connect(15.0)
        good = [wp(0), wp(1, lat=LAT0 + 4000), wp(2, lat=LAT0 + 4000, lon=LON0 - 3000),
                wp(3, cmd=21, alt=0.0)]
        # lost items are re-requested; duplicates are harmless
        ack = upload(gcs, good, skip={1, 2}, dup=True)
        assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED and ack.mission_type == 0
        stored = [key_of(m) for m in download(gcs)]
        assert stored == [key_of(m) for m in good]
        # invalid content: refused with a reason, the good mission stays
        bad = [wp(0), wp(1, lat=950000000), wp(2)]
        ack = upload(gcs, bad)
        assert ack is not None and ack.type == M.MAV_MISSION_INVALID_PARAM5_X
        assert [key_of(m) for m in download(gcs)] == stored
        bad = [wp(0), wp(1, cmd=31337)]
        ack = upload(gcs, bad)
        assert ack is not None and ack.type == M.MAV_MISSION_UNSUPPORTED
        # an abandoned transfer: the vehicle re-requests, gives up, keeps the good one
        gcs.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
        assert gcs.wait("MISSION_REQUEST_INT", 1.0, lambda m: m.seq == 0)
        gcs.send(good[0])
        rerequests = 0
        end = time.monotonic() + 6.0
        cancelled = None
        while time.monotonic() < end and cancelled is None:
            m = gcs.wait(("MISSION_REQUEST_INT", "MISSION_ACK"), 1.0)
            if m is None:
                continue
            if m.get_type() == "MISSION_REQUEST_INT":
                assert m.seq in (0, 1)  # item 1 again, every second time a probe for 0 (docs/links.md)
                rerequests += m.seq == 1
            else:
                cancelled = m
        assert rerequests >= 2 and cancelled is not None and cancelled.type != M.MAV_MISSION_ACCEPTED
        assert [key_of(m) for m in download(gcs)] == stored
        # items of another mission type inside a mission transfer: refused
        gcs.send(M.MAVLink_mission_count_message(1, 1, 2, 0))
        assert gcs.wait("MISSION_REQUEST_INT", 1.0)
        gcs.send(wp(0, mission_type=1))
        ack = gcs.wait("MISSION_ACK", 1.0)
        assert ack is not None and ack.type != M.MAV_MISSION_ACCEPTED
        assert [key_of(m) for m in download(gcs)] == stored
        # out-of-range requests
        gcs.send(M.MAVLink_mission_request_int_message(1, 1, 99, 0))
        assert gcs.wait("MISSION_ACK", 1.0).type == M.MAV_MISSION_INVALID_SEQUENCE
        assert v.alive()
    finally:
        gcs.close()


def _fuzz_messages(rng: np.random.Generator, n: int) -> list:
    floats = [NAN, math.inf, -math.inf, 0.0, -1.0, 1e30, -1e30, 21196.0, 1.0, 3.0, 4.0, 400.0, 512.0]

    def f():
        return float(rng.choice(floats)) if rng.random() < 0.5 else float(rng.normal(0, 1e3))

    def i32():
        return int(rng.integers(-(2**31), 2**31 - 1))

    cmds = [400, 22, 21, 20, 192, 178, 224, 176, 300, 512, 511, 510, 520, 410, 185, 17, 31000, 0, 65535]
    out = []
    for _ in range(n):
        k = int(rng.integers(0, 12))
        if k == 0:
            out.append(M.MAVLink_command_long_message(1, int(rng.choice([0, 1])), int(rng.choice(cmds)), 0,
                                                      f(), f(), f(), f(), f(), f(), f()))
        elif k == 1:
            out.append(M.MAVLink_command_int_message(1, 1, int(rng.integers(0, 20)), int(rng.choice(cmds)), 0, 0,
                                                     f(), f(), f(), f(), i32(), i32(), f()))
        elif k == 2:
            name = bytes(rng.integers(1, 255, int(rng.integers(0, 17))).astype(np.uint8))
            out.append(M.MAVLink_param_set_message(1, 1, name, f(), int(rng.integers(0, 12))))
        elif k == 3:
            out.append(M.MAVLink_param_request_read_message(1, 1, b"X" * int(rng.integers(0, 17)),
                                                            int(rng.integers(-32768, 32767))))
        elif k == 4:
            out.append(M.MAVLink_mission_count_message(1, 1, int(rng.integers(0, 65535)),
                                                       int(rng.choice([0, 1, 2, 3, 255]))))
        elif k == 5:
            out.append(M.MAVLink_mission_item_int_message(1, 1, int(rng.integers(0, 65535)), int(rng.integers(0, 40)),
                                                          int(rng.integers(0, 65535)), 0, 1, f(), f(), f(), f(),
                                                          i32(), i32(), f(), int(rng.integers(0, 4))))
        elif k == 6:
            out.append(M.MAVLink_mission_request_int_message(1, 1, int(rng.integers(0, 65535)),
                                                             int(rng.integers(0, 256))))
        elif k == 7:
            out.append(M.MAVLink_set_mode_message(1, int(rng.integers(0, 256)), int(rng.integers(0, 2**32))))
        elif k == 8:
            out.append(M.MAVLink_set_position_target_local_ned_message(0, 1, 1, int(rng.integers(0, 30)),
                                                                       int(rng.integers(0, 65535)), f(), f(), f(),
                                                                       f(), f(), f(), f(), f(), f(), f(), f()))
        elif k == 9:
            out.append(M.MAVLink_mission_set_current_message(1, 1, int(rng.integers(0, 65535))))
        elif k == 10:
            out.append(M.MAVLink_timesync_message(int(rng.integers(0, 2**62)), int(rng.integers(0, 2**62))))
        else:
            out.append(M.MAVLink_mission_clear_all_message(1, 1, int(rng.choice([0, 1, 2, 7, 255]))))
    return out


def test_garbage_and_malformed_messages_do_not_kill_the_vehicle(vehicles):
    v = vehicles(speed=5.0)
    gcs = PyGcs(v.port)
    rng = np.random.default_rng(11)
    try:
        assert gcs.connect(15.0)
        assert responsive(gcs)
        for k in range(400):  # random datagrams, some with a MAVLink start byte
            data = bytearray(rng.integers(0, 256, int(rng.integers(1, 300))).astype(np.uint8).tobytes())
            if k % 3 == 0:
                data[0] = 0xFD
            gcs.send_raw(bytes(data))
        frame = M.MAVLink_param_request_read_message(1, 1, b"MIS_TAKEOFF_ALT", -1).pack(gcs.mav)
        for cut in range(1, len(frame)):  # every truncation of a valid frame
            gcs.send_raw(frame[:cut])
        broken = bytearray(frame)
        broken[-1] ^= 0xFF  # bad CRC
        gcs.send_raw(bytes(broken))
        unknown = bytearray(frame)
        unknown[7:10] = (60123).to_bytes(3, "little")  # an id nobody knows
        gcs.send_raw(bytes(unknown))
        gcs.pump(0.2)
        for m in _fuzz_messages(rng, 1500):
            gcs.send(m)
            if rng.random() < 0.05:
                gcs.pump(0.0)
        gcs.pump(0.5)
        assert v.alive(), v.output()[-2000:]
        assert responsive(gcs)
        ack = gcs.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_SYS_STATUS, 0)  # fuzz may have
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED  # turned the stream off: back to default
        st = gcs.wait("SYS_STATUS", 3.0)
        assert st is not None and st.errors_comm > 0  # the bad frames were counted
        assert "Traceback" not in v.output()
    finally:
        gcs.close()


def test_signing_drops_unsigned_and_badly_signed_frames(vehicles):
    key = os.urandom(32)
    v = vehicles("--signing-key", key.hex(), speed=5.0)
    good = PyGcs(v.port, key=key)
    try:
        hb = good.connect(15.0)
        assert hb is not None and hb._msgbuf[2] & 0x01  # the vehicle signs its frames
        assert good.mav.signing.goodsig_count > 0
        assert responsive(good)
        # unsigned: dropped
        good.mav.signing.sign_outgoing = False
        assert not responsive(good)
        # signed with another key: dropped
        good.mav.signing.secret_key = os.urandom(32)
        good.mav.signing.sign_outgoing = True
        good.mav.signing.allow_unsigned_callback = lambda *_: True
        assert not responsive(good)
        good.mav.signing.secret_key = key
        good.mav.signing.timestamp += 1000
        assert responsive(good)
        assert v.alive()
    finally:
        good.close()


def test_non_finite_and_absurd_command_params_are_answered_and_refused(vehicles):
    """Every command gets its COMMAND_ACK within QGC's 1.2 s, whatever its params; absurd ones are refused."""
    v = vehicles(speed=5.0)
    gcs = PyGcs(v.port)
    inf = math.inf
    try:
        assert gcs.connect(15.0)
        assert gcs.wait("HEARTBEAT", 5.0) is not None
        time.sleep(0.5)  # past the estimator alignment
        denied = [
            (M.MAV_CMD_DO_SET_MISSION_CURRENT, inf),
            (M.MAV_CMD_SET_MESSAGE_INTERVAL, inf, 100000),
            (M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, -inf),
            (M.MAV_CMD_REQUEST_MESSAGE, inf),
            (M.MAV_CMD_DO_SET_MODE, 1, inf),
            (M.MAV_CMD_DO_CHANGE_SPEED, 1, inf),
        ]
        # PX4's answers: ARM_DISARM param1 is rounded, anything but 0 or 1 is UNSUPPORTED; a take-off that
        # cannot be flown is a refused mode change (TEMPORARILY_REJECTED)
        refused = [(M.MAV_RESULT_DENIED, c) for c in denied] + [
            (M.MAV_RESULT_UNSUPPORTED, (M.MAV_CMD_COMPONENT_ARM_DISARM, 1.5)),
            (M.MAV_RESULT_UNSUPPORTED, (M.MAV_CMD_COMPONENT_ARM_DISARM, inf)),
            (M.MAV_RESULT_UNSUPPORTED, (M.MAV_CMD_COMPONENT_ARM_DISARM, NAN)),
            (M.MAV_RESULT_TEMPORARILY_REJECTED, (M.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, inf)),
        ]
        for want, (cmd, *params) in refused:
            ack = gcs.command_long(cmd, *params)
            assert ack is not None, (cmd, params)
            assert ack.result == want, (cmd, params, ack.result)
        hb = gcs.wait("HEARTBEAT", 3.0)
        assert hb is not None and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        assert gcs.wait("GLOBAL_POSITION_INT", 3.0) is not None  # the -inf interval did not switch it off
        assert v.alive() and "Traceback" not in v.output()
    finally:
        gcs.close()
