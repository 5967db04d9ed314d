"""The link-fault injector end to end: through the sitl_vehicle fixture, MAVSDK mission round trips through
a lossy, duplicating, reordering link (a small run of benchmarks/bench_lossy_transfers.py), the radio's
RADIO_STATUS, exposure warnings and --require-signing."""

from __future__ import annotations

import asyncio
import random
import subprocess
import sys

import pytest
from vehicle_fixtures import ROOT, PyGcs, free_udp_port, mavlink, vehicle_starter

sys.path.insert(0, str(ROOT / "benchmarks"))
import bench_lossy_transfers as blt  # noqa: E402

M = mavlink
KEY = bytes(range(32))


@pytest.fixture
def vehicles(tmp_path):
    yield from vehicle_starter(tmp_path)


@pytest.mark.sitl_vehicle(speed=10, controller="pid", core="python", link_faults={"loss": "in=0.3", "radio": True},
                          link_seed=4,
                          link_faults_on="pymavlink")
def test_fixture_radio_reports_the_bad_link(sitl_vehicle):
    assert "link faults on" in sitl_vehicle.output()
    gcs = PyGcs(sitl_vehicle.pymavlink_port)
    try:
        assert gcs.connect(15.0)
        rs = gcs.wait("RADIO_STATUS", 5.0)
        assert rs is not None and rs.get_srcSystem() == 1
        assert (rs.rssi, rs.remrssi, rs.txbuf) == (round(254 * 0.7), 254, 100)
    finally:
        gcs.close()


@pytest.mark.slow
def test_mavsdk_round_trips_through_loss_duplication_and_reordering():
    r = blt.run_loss(0.05, 2, seed=3, duplicate=0.02, reorder=0.02, latency_ms=0.0)
    assert r["never_partial"], r["results"]
    # the retry budget allows >= 99.95 % a trip at 5 % loss each way: 2 of 2 fail about once in 1000 runs
    assert r["ceiling"] >= 0.999
    assert r["succeeded"] == r["trips"], r["errors"]


def test_ceiling_formulas_are_probabilities_that_fall_with_loss_and_length():
    assert blt.download_ceiling(40, 0.0, 0.0) == 1.0
    assert abs(blt.download_ceiling(40, 0.2, 0.2) - (1 - 0.36 ** 5) ** 41) < 1e-12
    for n in (30, 50):
        c = [blt.round_trip_ceiling(n, p, p) for p in (0.1, 0.2, 0.3, 0.5)]
        assert all(0.0 <= x <= 1.0 for x in c) and c == sorted(c, reverse=True)
    assert blt.download_ceiling(50, 0.2, 0.2) < blt.download_ceiling(30, 0.2, 0.2)


def test_a_link_beyond_loopback_is_announced_as_reachable(tmp_path):
    port = free_udp_port()
    r = subprocess.run([sys.executable, "-m", "sitl.cli", "run", "--mavlink", f"udpin:0.0.0.0:{port}",
                        "--mavlink", "udpout:127.0.0.1:9", "--speed", "10", "--duration", "0.5",
                        "--controller", "pid", "--log", str(tmp_path / "x.mcap")],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    warned = [ln for ln in r.stderr.splitlines() if "reachable from the network" in ln]
    assert len(warned) == 1 and f"udpin:0.0.0.0:{port}" in warned[0]  # the loopback link is not


def test_require_signing_ignores_unsigned_traffic(vehicles):
    v = vehicles("--signing-key", KEY.hex(), "--require-signing", speed=5.0)
    unsigned = PyGcs(v.port)
    try:
        unsigned.pump(2.0)  # frames arrive (signed) but the vehicle hears nothing from us
        assert unsigned.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                     timeout_s=2.0) is None
    finally:
        unsigned.close()
    signed = PyGcs(v.port, key=KEY)
    try:
        assert signed.connect(10.0)
        ack = signed.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, timeout_s=3.0)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    finally:
        signed.close()
    assert v.alive()


def test_the_injector_in_testing_vehicle_builds_the_cli_flags():
    from sitl.testing import link_fault_args

    assert link_fault_args({"loss": 0.1, "radio": True}, 5) == ["--link-loss", "0.1", "--link-radio",
                                                                "--link-seed", "5"]
    assert link_fault_args({"latency_ms": "in=20"}, None, (14550,)) == ["--link-latency-ms", "14550:in=20"]
    assert asyncio.iscoroutinefunction(blt.trips)


def test_parameters_and_fence_and_rally_transfers_through_a_lossy_link():
    """MAVSDK's own retries over 10 % loss each way (+ reordering each way, duplication of what the vehicle
    receives): the whole parameter list, set and read back, then a fence, a rally and two mission uploads back
    to back (benchmarks/back_to_back_uploads.py runs these over many seeds). Budgets: each step 5+ attempts; the
    rest, after a lost final ACK, is how the vehicle's questions spend MAVSDK's tries (docs/links.md, "Quiet after
    an ambiguous answer": these uploads over other link seeds, 2 runs in 192 failed before it, 0 in 200 after). The
    vehicle's own frames are not duplicated: a final MISSION_ACK the link delivers
    twice can reach MAVSDK's next upload, which it ends with PROTOCOL_ERROR whatever the vehicle does
    (docs/links.md, "Back-to-back uploads on a lossy link"; that measured ~2 % of uploads)."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionItem as RawItem
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
    from mavsdk.asyncio.plugins.param import ParamAsync

    from autopilot.params import PARAM_TABLE
    from sitl.testing import vehicle

    lat0, lon0 = int(blt.HOME[0] * 1e7), int(blt.HOME[1] * 1e7)
    fence = [RawItem(s, 5, 5001, 0, 1, 4.0, 0.0, 0.0, 0.0, lat0 + dx, lon0 + dy, 0.0, 1)
             for s, (dx, dy) in enumerate([(-5000, -5000), (-5000, 5000), (5000, 5000), (5000, -5000)])]
    rally = [RawItem(s, 6, 5100, 0, 1, 0.0, 0.0, 0.0, 0.0, lat0 + 1000 * s, lon0, 20.0, 2) for s in range(3)]
    first, second = blt.make_items(random.Random(5), 6), blt.make_items(random.Random(6), 4)

    async def body(url: str) -> None:
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
            await m.add_any_connection(url)
            system = await m.first_autopilot(timeout_s=20.0)
            assert system is not None
            p, raw = ParamAsync(system), MissionRawAsync(system)
            allp = await p.get_all_params()
            assert len(allp.int_params) + len(allp.float_params) == len(PARAM_TABLE)
            for alt in (7.5, 9.0, 11.25):
                await p.set_param_float("MIS_TAKEOFF_ALT", alt)
                assert await p.get_param_float("MIS_TAKEOFF_ALT") == alt
            # back to back, no pause: the vehicle's questions about each final ACK (sitl/mavlink/final_ack.py) meet
            # the next upload, sometimes one whose MISSION_COUNT was lost
            await raw.upload_geofence(fence)
            await raw.upload_rally_points(rally)
            for mission in (first, second):
                await raw.upload_mission(mission)

    faults = {"loss": 0.1, "duplicate": "in=0.02", "reorder": 0.02}
    # link seed 7: the n-th datagram meets the same fate in every run, and seed 5 lost 4 of MAVSDK's datagrams
    # 27-33, where the first parameter reads after get_all fall: 4 of a read's 6 tries, in most runs (a vehicle
    # log showed exactly those lost), and the read failed in ~5 % of runs on a loaded machine. Seed 7 loses no
    # more than 2 of any 7 of MAVSDK's first 150 datagrams (14 of 150 in all): the 10 % the budget is about
    with vehicle(speed=10, controller="pid", core="python", home=blt.HOME, link_faults=faults, link_seed=7,
                 link_faults_on="mavsdk", startup_timeout_s=60) as v:
        asyncio.run(asyncio.wait_for(body(v.mavsdk_url), 120))
        clean = blt.CleanLink(v.pymavlink_url)
        try:
            c = clean.conn
            assert clean.stored() == [blt.raw_key(it) for it in second]  # the second mission, whole
            for mt, want in ((1, fence), (2, rally)):
                c.mav.mission_request_list_send(1, 1, mt)
                cnt = c.recv_match(type="MISSION_COUNT", blocking=True, timeout=3.0,
                                   condition=f"MISSION_COUNT.mission_type=={mt}")
                assert cnt is not None and cnt.count == len(want)  # stored whole
        finally:
            clean.close()
