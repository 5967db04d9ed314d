"""ULog export: the paper mission flown with `sitl fly --log --ulog`, and the same MCAP through
`gcs analyze --ulog`, read back with pyulog (PX4's own reader)."""

from __future__ import annotations

import io
import math
import struct

import numpy as np
import pytest
from pyulog import ULog

from autopilot.params import PARAM_TABLE
from gcs_scripts.mcap_read import read_log, sample_records
from gcs_scripts.ulog_export import export_ulog
from logformat.px4 import TOPICS, quat_ned_frd
from logformat.ulog import UlogWriter
from sitl.cli import main as sitl_main

PLAN = "missions/paper_table1.plan"


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    d = tmp_path_factory.mktemp("ulog")
    mcap = d / "paper.mcap"
    assert sitl_main(["fly", PLAN, "--log", str(mcap), "--ulog", "--quiet"]) == 0
    ground = d / "ground.ulg"
    log = read_log(str(mcap))
    records = sample_records(log)
    export_ulog(log, records, str(ground))  # what `gcs analyze --ulog` writes, without the figures
    return {"vehicle": ULog(str(d / "paper.ulg")), "ground": ULog(str(ground)), "records": records}


@pytest.mark.parametrize("side", ["vehicle", "ground"])
def test_topics_present_and_timestamps_monotone(flown, side):
    ulog = flown[side]
    data = {d.name: d.data for d in ulog.data_list}
    assert set(data) == set(TOPICS)
    n = len(flown["records"])
    for name, d in data.items():
        t = d["timestamp"]
        assert len(t) > 0 and np.all(np.diff(t.astype(np.int64)) >= 0), name
    for name in ("vehicle_local_position", "vehicle_attitude", "sensor_combined", "actuator_outputs"):
        t = data[name]["timestamp"].astype(np.int64)
        assert len(t) == n and np.all(np.diff(t) == 10_000), name  # 100 Hz of sim time, every sample


@pytest.mark.parametrize("side", ["vehicle", "ground"])
def test_local_position_is_the_mcap_truth_in_ned(flown, side):
    lp = next(d.data for d in flown[side].data_list if d.name == "vehicle_local_position")
    recs = flown["records"]
    east = np.array([r["pos_m"][0] for r in recs])
    north = np.array([r["pos_m"][1] for r in recs])
    up = np.array([r["pos_m"][2] for r in recs])
    assert np.max(np.abs(lp["x"] - north)) <= 1e-6
    assert np.max(np.abs(lp["y"] - east)) <= 1e-6
    assert np.max(np.abs(lp["z"] + up)) <= 1e-6
    assert np.array_equal(lp["timestamp"], np.array([round(r["t_s"] * 1e6) for r in recs], dtype=np.uint64))
    assert lp["z"].min() < -1.0  # it climbed: NED z is negative up


@pytest.mark.parametrize("side", ["vehicle", "ground"])
def test_parameters_equal_the_parameter_table(flown, side):
    params = flown[side].initial_parameters
    assert set(params) == {p.name for p in PARAM_TABLE}
    for p in PARAM_TABLE:
        if p.type == "INT32":
            assert params[p.name] == int(p.default), p.name
        else:
            assert params[p.name] == float(np.float32(p.default)), p.name


def test_vehicle_and_ground_exports_agree(flown):
    v = {d.name: d.data for d in flown["vehicle"].data_list}
    g = {d.name: d.data for d in flown["ground"].data_list}
    for name in ("vehicle_local_position", "vehicle_attitude", "sensor_combined", "vehicle_status"):
        for field, values in v[name].items():
            assert np.array_equal(values, g[name][field], equal_nan=True), (name, field)


def test_attitude_quaternion_is_frd_to_ned():
    # level, nose east (ENU yaw 0) -> NED yaw +90 deg: q = (cos 45, 0, 0, sin 45)
    w, x, y, z = quat_ned_frd(0.0, 0.0, 0.0)
    assert (w, x, y) == pytest.approx((math.sqrt(0.5), 0.0, 0.0)) and z == pytest.approx(math.sqrt(0.5))
    # nose north (ENU yaw 90 deg) -> NED yaw 0: identity
    assert quat_ned_frd(0.0, 0.0, math.pi / 2) == pytest.approx((1.0, 0.0, 0.0, 0.0))


def test_writer_bytes_follow_the_spec():
    buf = io.BytesIO()
    w = UlogWriter(buf, 123)
    w.add_format("t", ["uint64_t timestamp", "float[2] v"])
    w.subscribe("t")
    w.write("t", (5, 1.0, 2.0))
    raw = buf.getvalue()
    assert raw[:7] == b"ULog\x01\x12\x35" and raw[7] == 1 and struct.unpack("<Q", raw[8:16])[0] == 123
    assert struct.unpack("<HB", raw[16:19]) == (40, ord("B"))  # flag bits right after the header
    assert raw.endswith(struct.pack("<HBH", 2 + 16, ord("D"), 0) + struct.pack("<Q2f", 5, 1.0, 2.0))
