"""QGroundControl's connection sequence replayed with pymavlink, with QGC's own timeouts, at --speed 1.

QGC (sysid 255, compid 190) heartbeats at 1 Hz, asks for AUTOPILOT_VERSION, AVAILABLE_MODES and
COMPONENT_METADATA with REQUEST_MESSAGE (each must be answered or its queue stalls: 1.2 s per command),
reads the whole parameter list, downloads mission, geofence and rally points (1.5 s for the count, 250 ms per
item), changes modes with the SET_MODE message (watching the heartbeat, 3 tries of 1.3 s) and takes off with
COMMAND_LONG NAV_TAKEOFF whose p7 is the altitude AMSL.
"""

from __future__ import annotations

import json
import math
import struct
import zlib

import pytest
from ftp_client import UdpFtp
from vehicle_fixtures import ROOT, PyGcs, mavlink, start_vehicle

from autopilot.mission.qgc import load_mission
from autopilot.params import INT32, PARAM_TABLE
from sitl.mavlink import extra_messages  # noqa: F401 - pymavlink decodes COMPONENT_METADATA / _INFORMATION
from sitl.mavlink.param_pack import crc32_part, unpack_params

M = mavlink
PLAN = ROOT / "missions" / "ecuador_manta_closed.plan"
QGC_CMD_TIMEOUT_S = 1.2
QGC_COUNT_TIMEOUT_S = 1.5
QGC_ITEM_TIMEOUT_S = 0.25
QGC_MODE_TRY_S = 1.3
HOLD = 50593792
LAND = 100925440


@pytest.fixture(scope="module")
def qgc(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("qgc")
    v = start_vehicle(tmp, "--mission", str(PLAN), speed=1.0)
    gcs = PyGcs(v.port)
    try:
        hb = gcs.connect(15.0)
        assert hb is not None, v.output()
        # QGC arms once the vehicle reports ready (PREARM_CHECK healthy: the estimator has aligned); each test
        # may be the first on its xdist worker
        ready = gcs.wait("SYS_STATUS", 10.0, lambda m: m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK)
        assert ready is not None, v.output()
        gcs.vehicle = v
        yield gcs
    finally:
        gcs.close()
        v.stop()


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or f32(a) == f32(b)


def test_identity_and_version(qgc):
    hb = qgc.wait("HEARTBEAT", 2.0, lambda m: m.get_srcComponent() == 1)
    assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.get_header().srcSystem == 1 and hb._msgbuf[0] == 0xFD  # MAVLink 2 framing
    ack = qgc.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert ack.target_system == 255 and ack.target_component == 190
    ver = qgc.wait("AUTOPILOT_VERSION", QGC_CMD_TIMEOUT_S)
    assert ver is not None
    for cap in (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT, M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT,
                M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT, M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE, M.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
                M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED, M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
                M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY):
        assert ver.capabilities & cap, cap
    major, minor, patch = ver.flight_sw_version >> 24, (ver.flight_sw_version >> 16) & 0xFF, \
        (ver.flight_sw_version >> 8) & 0xFF
    assert (major, minor, patch) >= (1, 4, 1)
    # what QGC asks next: each answered within its timeout
    for msg_id in (397, 395):  # COMPONENT_METADATA, COMPONENT_INFORMATION (its fallback)
        ack = qgc.command_long(M.MAV_CMD_REQUEST_MESSAGE, msg_id, 0)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, msg_id
    ack = qgc.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AVAILABLE_MODES, 0)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    modes = {}
    m = qgc.wait("AVAILABLE_MODES", QGC_CMD_TIMEOUT_S)
    while m is not None:
        modes[m.mode_index] = m
        if len(modes) == m.number_modes:
            break
        m = qgc.wait("AVAILABLE_MODES", QGC_CMD_TIMEOUT_S)
    assert modes and sorted(modes) == list(range(1, modes[1].number_modes + 1))
    by_custom = {x.custom_mode: x for x in modes.values()}
    assert {HOLD, LAND, 67371008, 84148224, 33816576} <= set(by_custom)
    assert by_custom[67371008].standard_mode == M.MAV_STANDARD_MODE_MISSION
    ack = qgc.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AVAILABLE_MODES, 99)
    assert ack.result == M.MAV_RESULT_DENIED
    ack = qgc.command_long(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert qgc.wait("AUTOPILOT_VERSION", QGC_CMD_TIMEOUT_S) is not None
    ack = qgc.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    home = qgc.wait("HOME_POSITION", QGC_CMD_TIMEOUT_S)
    plan = load_mission(PLAN)
    assert home.latitude == round(plan.home[0] * 1e7) and home.longitude == round(plan.home[1] * 1e7)


def test_full_parameter_list(qgc):
    qgc.send(M.MAVLink_param_request_list_message(1, 1))
    seen: dict[int, object] = {}
    counts = set()
    end_wait = 3.0  # QGC re-requests what is missing after 3 s of silence
    got = qgc.wait("PARAM_VALUE", end_wait)
    assert got.param_id == "_HASH_CHECK" and got.param_type == M.MAV_PARAM_TYPE_UINT32  # PX4: the hash first
    got = qgc.wait("PARAM_VALUE", end_wait)
    while got is not None:
        counts.add(got.param_count)
        assert got.param_index not in seen, f"index {got.param_index} twice"
        seen[got.param_index] = got
        if len(seen) == len(PARAM_TABLE):
            break
        got = qgc.wait("PARAM_VALUE", end_wait)
    assert counts == {len(PARAM_TABLE)}
    assert sorted(seen) == list(range(len(PARAM_TABLE)))
    for i, p in enumerate(PARAM_TABLE):
        m = seen[i]
        name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
        assert name == p.name
        assert m.param_type == (M.MAV_PARAM_TYPE_INT32 if p.type == INT32 else M.MAV_PARAM_TYPE_REAL32)
    # by name and by index; SYS_AUTOSTART (QGC looks for it) as a bytewise INT32
    qgc.send(M.MAVLink_param_request_read_message(1, 1, b"SYS_AUTOSTART", -1))
    m = qgc.wait("PARAM_VALUE", QGC_CMD_TIMEOUT_S, lambda x: x.param_id == "SYS_AUTOSTART")
    assert struct.unpack("<i", struct.pack("<f", m.param_value))[0] == 10016
    qgc.send(M.MAVLink_param_request_read_message(1, 1, b"", 3))
    assert qgc.wait("PARAM_VALUE", QGC_CMD_TIMEOUT_S, lambda x: x.param_index == 3) is not None
    # set with echo
    qgc.send(M.MAVLink_param_set_message(1, 1, b"RTL_RETURN_ALT", 22.5, M.MAV_PARAM_TYPE_REAL32))
    m = qgc.wait("PARAM_VALUE", QGC_CMD_TIMEOUT_S, lambda x: x.param_id == "RTL_RETURN_ALT")
    assert m.param_value == 22.5 and m.param_type == M.MAV_PARAM_TYPE_REAL32


def qgc_cache_hash(cache: dict[str, bytes]) -> int:
    """QGC's ParamHashCheckStateMachine::_computeCacheHash: CRC-32 over name and value bytes, names sorted."""
    crc = 0
    for name in sorted(cache):
        crc = crc32_part(name.encode(), crc)
        crc = crc32_part(cache[name], crc)
    return crc


def param_list(qgc) -> tuple[int, dict[str, bytes]]:
    """PARAM_REQUEST_LIST as QGC sends it: (the _HASH_CHECK value that comes first, {name: 4 value bytes})."""
    qgc.send(M.MAVLink_param_request_list_message(1, 1))
    first = qgc.wait("PARAM_VALUE", 3.0)
    assert first is not None and first.param_id == "_HASH_CHECK" and first.param_index == 65535
    cache: dict[str, bytes] = {}
    while len(cache) < len(PARAM_TABLE):
        m = qgc.wait("PARAM_VALUE", 3.0)
        assert m is not None, f"{len(cache)} of {len(PARAM_TABLE)} parameters"
        cache[m.param_id] = struct.pack("<f", m.param_value)
    return struct.unpack("<I", struct.pack("<f", first.param_value))[0], cache


def test_connect_with_ftp_metadata_and_param_hash(qgc):
    """QGC 5's connect: COMPONENT_METADATA, general.json and parameter metadata over FTP (CRCs as in
    general.json), param.pck over FTP, the parameter list opened by _HASH_CHECK; on the second connect the
    hash matches the cache, so QGC sends PARAM_SET _HASH_CHECK (no answer); a changed value changes the hash."""
    ftp = UdpFtp(qgc)
    ack = qgc.command_long(M.MAV_CMD_REQUEST_MESSAGE, 397)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    meta = qgc.wait("COMPONENT_METADATA", QGC_CMD_TIMEOUT_S)
    assert meta is not None and meta.uri.startswith("mftp://")
    general = ftp.download(meta.uri[len("mftp://"):])
    assert zlib.crc32(general) == meta.file_crc
    types = {t["type"]: t for t in json.loads(general)["metadataTypes"]}
    params_json = ftp.download(types[1]["uri"][len("mftp://"):])
    assert zlib.crc32(params_json) == types[1]["fileCrc"]
    described = {p["name"]: p for p in json.loads(params_json)["parameters"]}
    assert described["MIS_TAKEOFF_ALT"]["units"] == "m"
    pck = unpack_params(ftp.download("@PARAM/param.pck"))
    # first connect: the full list, which QGC caches
    hash1, cache = param_list(qgc)
    assert set(cache) == {p.name for p in PARAM_TABLE} == set(pck) == set(described)
    assert qgc_cache_hash(cache) == hash1
    for p in PARAM_TABLE:  # param.pck holds the values the list has
        want = struct.pack("<i", pck[p.name]) if p.type == INT32 else struct.pack("<f", pck[p.name])
        assert cache[p.name] == want, p.name
    # second connect: the hash check passes; QGC stops the stream
    hash2, _ = param_list(qgc)
    assert hash2 == qgc_cache_hash(cache)
    qgc.send(M.MAVLink_param_set_message(1, 1, b"_HASH_CHECK", struct.unpack("<f", struct.pack("<I", hash2))[0],
                                         M.MAV_PARAM_TYPE_UINT32))
    assert qgc.wait(("PARAM_VALUE", "PARAM_ERROR"), 0.5, lambda m: m.param_id == "_HASH_CHECK") is None
    qgc.send(M.MAVLink_param_request_read_message(1, 1, b"_HASH_CHECK", -1))
    m = qgc.wait("PARAM_VALUE", QGC_CMD_TIMEOUT_S, lambda x: x.param_id == "_HASH_CHECK")
    assert struct.unpack("<I", struct.pack("<f", m.param_value))[0] == hash2
    # a changed parameter: the cache no longer matches
    qgc.send(M.MAVLink_param_set_message(1, 1, b"RTL_DESCEND_ALT", 6.5, M.MAV_PARAM_TYPE_REAL32))
    assert qgc.wait("PARAM_VALUE", QGC_CMD_TIMEOUT_S, lambda x: x.param_id == "RTL_DESCEND_ALT") is not None
    qgc.send(M.MAVLink_param_request_read_message(1, 1, b"_HASH_CHECK", -1))
    m = qgc.wait("PARAM_VALUE", QGC_CMD_TIMEOUT_S, lambda x: x.param_id == "_HASH_CHECK")
    assert struct.unpack("<I", struct.pack("<f", m.param_value))[0] != hash2


def test_log_list_and_download(qgc):
    """QGC's log download: LOG_REQUEST_LIST (0, 0xFFFF) -> LOG_ENTRY per log, LOG_REQUEST_DATA -> LOG_DATA."""
    qgc.send(M.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    e = qgc.wait("LOG_ENTRY", QGC_CMD_TIMEOUT_S)
    assert e is not None and e.num_logs >= 1 and e.last_log_num == e.num_logs - 1
    qgc.send(M.MAVLink_log_request_data_message(1, 1, e.id, 0, 900))
    got = bytearray()
    while len(got) < 900:
        d = qgc.wait("LOG_DATA", 2.0, lambda m: m.id == e.id)
        assert d is not None and d.ofs == len(got)
        got += bytes(d.data[:d.count])
    assert got[:8] == b"\x89MCAP0\r\n"  # the vehicle's own MCAP log
    qgc.send(M.MAVLink_log_request_end_message(1, 1))


@pytest.mark.parametrize("mission_type", [0, 1, 2])
def test_mission_fence_rally_download(qgc, mission_type):
    plan = load_mission(PLAN)
    want = plan.of_type(mission_type)
    qgc.send(M.MAVLink_mission_request_list_message(1, 1, mission_type))
    count = qgc.wait("MISSION_COUNT", QGC_COUNT_TIMEOUT_S, lambda m: m.mission_type == mission_type)
    assert count is not None and count.count == len(want) > 0
    for seq, it in enumerate(want):
        qgc.send(M.MAVLink_mission_request_int_message(1, 1, seq, mission_type))
        m = qgc.wait("MISSION_ITEM_INT", QGC_ITEM_TIMEOUT_S, lambda x, s=seq: x.seq == s)
        assert m is not None, f"item {seq} not within {QGC_ITEM_TIMEOUT_S} s"
        assert (m.command, m.frame, m.mission_type) == (it.command, it.frame, mission_type)
        for a, b in ((m.param1, it.param1), (m.param2, it.param2), (m.param3, it.param3), (m.param4, it.param4),
                     (m.z, it.z)):
            assert same(a, b)
        if it.frame in (0, 3, 5, 6):
            assert m.x == round(it.x * 1e7) and m.y == round(it.y * 1e7)
    qgc.send(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_ACCEPTED, mission_type))


def test_streamed_rates(qgc):
    qgc.received.clear()
    qgc.rx_times.clear()
    window = 5.0
    qgc.pump(window)
    want = {"HEARTBEAT": 1, "SYS_STATUS": 1, "GPS_RAW_INT": 5, "GLOBAL_POSITION_INT": 5, "ATTITUDE": 15,
            "EXTENDED_SYS_STATE": 1, "BATTERY_STATUS": 0.5, "VFR_HUD": 4, "HOME_POSITION": 0.2,
            "LOCAL_POSITION_NED": 5, "ATTITUDE_QUATERNION": 10, "MISSION_CURRENT": 1, "ALTITUDE": 1}
    for name, hz in want.items():
        n = sum(1 for m in qgc.received if m.get_type() == name and m.get_srcComponent() == 1)
        assert n / window >= hz, f"{name}: {n / window:.2f} Hz < {hz} Hz"
    st = [m for m in qgc.received if m.get_type() == "SYS_STATUS"][-1]
    for bit in (M.MAV_SYS_STATUS_SENSOR_3D_GYRO, M.MAV_SYS_STATUS_SENSOR_3D_ACCEL, M.MAV_SYS_STATUS_SENSOR_3D_MAG,
                M.MAV_SYS_STATUS_SENSOR_GPS, M.MAV_SYS_STATUS_PREARM_CHECK):
        assert st.onboard_control_sensors_present & bit and st.onboard_control_sensors_enabled & bit
        assert st.onboard_control_sensors_health & bit
    assert st.voltage_battery > 10000
    gps = [m for m in qgc.received if m.get_type() == "GPS_RAW_INT"][-1]
    assert gps.fix_type == 3 and gps.satellites_visible >= 6
    ess = [m for m in qgc.received if m.get_type() == "EXTENDED_SYS_STATE"][-1]
    assert ess.landed_state == M.MAV_LANDED_STATE_ON_GROUND and ess.vtol_state == M.MAV_VTOL_STATE_MC


def test_unknown_command_and_set_mode(qgc):
    ack = qgc.command_long(31999, 1, 2, 3)
    assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED
    for _ in range(3):  # QGC: SET_MODE, then watch the heartbeats, up to 3 tries
        qgc.send(M.MAVLink_set_mode_message(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, HOLD))
        hb = qgc.wait("HEARTBEAT", QGC_MODE_TRY_S, lambda m: m.get_srcComponent() == 1 and m.custom_mode == HOLD)
        if hb is not None:
            break
    assert hb is not None, "Hold not shown in the heartbeat"


@pytest.mark.slow
def test_qgc_takeoff_and_landing(qgc):
    home_alt = load_mission(PLAN).home[2]
    ack = qgc.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    hb = qgc.wait("HEARTBEAT", 1.5, lambda m: m.get_srcComponent() == 1 and m.base_mode & 128)
    assert hb is not None
    ack = qgc.command_long(M.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, math.nan, math.nan, math.nan, home_alt + 3.0)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    up = qgc.wait("GLOBAL_POSITION_INT", 15.0, lambda m: m.relative_alt > 2900)
    assert up is not None
    hold = qgc.wait("HEARTBEAT", 10.0, lambda m: m.get_srcComponent() == 1 and m.custom_mode == HOLD)
    assert hold is not None
    pos = qgc.wait("GLOBAL_POSITION_INT", 1.0)
    assert abs(pos.relative_alt - 3000) < 300 and abs(pos.alt - (home_alt + 3.0) * 1000) < 300
    qgc.send(M.MAVLink_set_mode_message(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, LAND))
    assert qgc.wait("HEARTBEAT", QGC_MODE_TRY_S, lambda m: m.custom_mode == LAND) is not None
    assert qgc.wait("EXTENDED_SYS_STATE", 3.0, lambda m: m.landed_state == M.MAV_LANDED_STATE_LANDING)
    disarmed = qgc.wait("HEARTBEAT", 20.0, lambda m: m.get_srcComponent() == 1 and not m.base_mode & 128)
    assert disarmed is not None
    assert qgc.wait("EXTENDED_SYS_STATE", 2.0, lambda m: m.landed_state == M.MAV_LANDED_STATE_ON_GROUND)
    assert qgc.vehicle.alive()
