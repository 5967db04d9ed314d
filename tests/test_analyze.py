"""`gcs analyze`: metrics recomputed from a vehicle log equal the run's; figures, CSV and index; ground logs."""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys

import numpy as np
import pymap3d
import pytest
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from mcap.writer import CompressionType, Writer

from autopilot.mission.metrics import FlightSeries, compute_metrics
from gcs_scripts.analyze import add_analyze_subparser, analyze, run_analyze
from sitl.log_tools import synthetic_samples
from sitl.recorder import McapRecorder, file_descriptor_set

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HOME = (-2.2128, -80.9563, 2.0)
VEHICLE_FIGURES = ["fig09_position_deviation.png", "fig09_attitude.png", "fig10_attitude_deviation.png",
                   "fig11_track_3d.png", "fig11_track_top.png", "fig12_controls.png", "rotor_speeds.png",
                   "fig13_wind_x.png", "fig14_wind_y.png", "fig15_wind_z.png"]
VEHICLE_CSV = ["position.csv", "attitude.csv", "controls.csv", "rotors.csv", "wind.csv"]
META = {"mission": "paper_table1.plan", "wind": "table3", "controller": "pid-mpc", "seed": 4, "wall_time_s": 0.75,
        "mpc": {"solves": 10, "solve_time_ms": {"median": 0.5, "p99": 0.9}}}


def assert_close(a, b, rel=1e-9, path="metrics"):
    """Equal structure; floats equal within rel (None and NaN only match themselves)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), path
        for k in a:
            assert_close(a[k], b[k], rel, f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert isinstance(b, (list, tuple)) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_close(x, y, rel, f"{path}[{i}]")
    elif isinstance(a, float) and not isinstance(a, bool):
        assert isinstance(b, (int, float)) and math.isclose(a, b, rel_tol=rel, abs_tol=1e-12), (path, a, b)
    else:
        assert a == b, (path, a, b)


def run_metrics(samples) -> dict:
    """The run's metrics as sitl.sim.run_metrics makes them (estimation error added when the samples carry an
    estimate, as the synthetic ones do)."""
    from autopilot.mission.estimation_metrics import add_estimation_error

    m = add_estimation_error(compute_metrics(FlightSeries.from_records(samples), dict(META)), samples)
    return json.loads(json.dumps(m))


def write_vehicle_log(path: str, samples, summary: dict | None) -> None:
    cfg = {"plan": "missions/paper_table1.plan", "mission": META["mission"], "wind": META["wind"],
           "controller": META["controller"], "seed": str(META["seed"]), "params": json.dumps({"SIM_MASS": 1.5})}
    rec = McapRecorder(path, cfg, HOME, 1_750_000_000_000_000_000)
    rec.reference_path(0.0, [(0.0, 0.0, 0.0, 0.0), (2.0, 0.0, 5.0, 0.0), (6.0, 4.0, 5.0, 0.79)])
    for s in samples:
        rec.on_sample(s)
    rec.close(summary)


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    d = tmp_path_factory.mktemp("vehicle")
    samples = list(synthetic_samples(10.0, seed=4))
    metrics = run_metrics(samples)
    log = str(d / "flight.mcap")
    write_vehicle_log(log, samples, metrics)
    out = str(d / "report")
    return samples, metrics, log, out, analyze(log, out)


@pytest.mark.slow
def test_metrics_from_the_log_equal_the_runs(vehicle):
    samples, metrics, _, out, result = vehicle
    assert result["kind"] == "vehicle" and result["samples"] == len(samples) and result["complete"]
    assert_close(metrics, result["metrics"])
    with open(os.path.join(out, "metrics.json")) as f:
        assert_close(metrics, json.load(f))


def test_vehicle_report_files(vehicle):
    samples, _, _, out, result = vehicle
    for name in VEHICLE_FIGURES:
        with open(os.path.join(out, name), "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n", name
    for name in VEHICLE_CSV:
        with open(os.path.join(out, name), newline="") as f:
            rows = list(csv.reader(f))
        assert rows[0][0] == "t_s" and len(rows) == len(samples) + 1, name
        assert [float(r[0]) for r in rows[1:]] == [s.t_s for s in samples]
    with open(os.path.join(out, "position.csv"), newline="") as f:
        row = next(r for i, r in enumerate(csv.DictReader(f)) if i == 123)
    s = samples[123]
    assert float(row["dev_y_m"]) == s.pos_m[1] - s.ref_pos_m[1]
    index = open(os.path.join(out, "index.md")).read()
    for name in VEHICLE_FIGURES + VEHICLE_CSV:
        assert f"({name})" in index
    assert "| deviation: mean abs | x " in index and "| m |" in index  # with its unit
    assert "<img" in open(os.path.join(out, "index.html")).read()
    assert set(result["files"]) >= set(VEHICLE_FIGURES + VEHICLE_CSV + ["metrics.json", "index.md"])


def test_truncated_vehicle_log_is_analysed_up_to_its_last_chunk(vehicle, tmp_path):
    samples, _, log, _, _ = vehicle
    data = open(log, "rb").read()
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(data[: len(data) * 2 // 3])
    result = analyze(str(broken), str(tmp_path / "out"))
    n = result["samples"]
    assert not result["complete"] and 0 < n < len(samples)
    # no summary in a killed log: wall time is unknown, the rest equals the metrics of the surviving samples
    from autopilot.mission.estimation_metrics import add_estimation_error

    expected = json.loads(json.dumps(add_estimation_error(compute_metrics(
        FlightSeries.from_records(samples[:n]), {**META, "wall_time_s": None, "mpc": None}), samples[:n])))
    assert_close(expected, result["metrics"])


def _ground_log(path: str, with_home: bool = True) -> dict:
    """A ground-station log as `gcs record` writes it: LocationFix on /gcs/location, raw MAVLink JSON."""
    t0 = 1_760_000_000_000_000_000
    w = Writer(path, chunk_size=4096, compression=CompressionType.ZSTD)
    w.start(library="test ground log")
    sid = w.register_schema("foxglove.LocationFix", "protobuf", file_descriptor_set(LocationFix))
    fix_ch = w.register_channel("/gcs/location", "protobuf", sid)
    chans: dict[str, int] = {}

    def mav(name: str, t_ns: int, fields: dict) -> None:
        if name not in chans:
            s = w.register_schema(f"mavlink.{name}", "jsonschema", b'{"type":"object"}')
            chans[name] = w.register_channel(f"/mavlink/in/{name}", "json", s)
        w.add_message(chans[name], t_ns, json.dumps(fields).encode(), t_ns)

    home = (-2.2, -80.95, 3.0)
    if with_home:
        mav("HOME_POSITION", t0, {"latitude": round(home[0] * 1e7), "longitude": round(home[1] * 1e7),
                                  "altitude": round(home[2] * 1e3)})
    enu, att, times = [], [], []
    for k in range(200):
        t = k * 0.1
        t_ns = t0 + k * 100_000_000
        e, n, u = 10 * math.sin(0.1 * t), 5 * (1 - math.cos(0.1 * t)), min(5.0, t) if k else 0.0
        if not with_home and k == 0:
            home = pymap3d.enu2geodetic(e, n, u, *home)
        lat, lon, alt = pymap3d.enu2geodetic(e, n, u, *home)
        msg = LocationFix(frame_id="gcs", latitude=float(lat), longitude=float(lon), altitude=float(alt))
        msg.timestamp.FromNanoseconds(t_ns)
        w.add_message(fix_ch, t_ns, msg.SerializeToString(), t_ns)
        roll, pitch, yaw = 0.01 * k % 0.3, -0.02, (0.05 * k) % (2 * math.pi) - math.pi
        mav("ATTITUDE", t_ns + 1000, {"time_boot_ms": k * 100, "roll": roll, "pitch": pitch, "yaw": yaw,
                                      "rollspeed": 0.0, "pitchspeed": 0.0, "yawspeed": None})
        if k % 10 == 0:
            state = 1 if k in (0, 190) else (3 if k < 30 else (4 if k > 150 else 2))
            mav("EXTENDED_SYS_STATE", t_ns + 2000, {"vtol_state": 0, "landed_state": state})
            mav("HEARTBEAT", t_ns + 3000, {"type": 2, "autopilot": 12, "base_mode": 157, "custom_mode": 0})
        enu.append((e, n, u))
        att.append((roll, pitch, yaw))
        times.append((t_ns - t0) / 1e9)
    w.finish()
    return {"enu": np.array(enu), "att": np.array(att), "t": np.array(times), "home": home}


def test_ground_log_track_attitude_and_null_metrics(tmp_path, vehicle):
    truth = _ground_log(str(tmp_path / "ground.mcap"))
    out = tmp_path / "out"
    result = analyze(str(tmp_path / "ground.mcap"), str(out))
    assert result["kind"] == "ground" and result["position_source"] == "foxglove.LocationFix"
    for name in ("track_3d.png", "track_top.png", "altitude.png", "attitude.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    track = np.loadtxt(out / "track.csv", delimiter=",", skiprows=1)
    assert open(out / "track.csv").readline().startswith("t_s,")
    np.testing.assert_allclose(track[:, 0], truth["t"], atol=1e-9)
    np.testing.assert_allclose(track[:, 4:7], truth["enu"], atol=1e-6)  # ENU about HOME_POSITION
    att = np.loadtxt(out / "attitude.csv", delimiter=",", skiprows=1)
    roll, pitch, yaw = truth["att"].T
    np.testing.assert_allclose(att[:, 1], roll)
    np.testing.assert_allclose(att[:, 2], -pitch)  # FRD -> FLU
    d = att[:, 3] - (math.pi / 2 - yaw)  # NED heading -> ENU yaw, up to whole turns
    np.testing.assert_allclose(np.angle(np.exp(1j * d)), 0.0, atol=1e-12)
    metrics = json.loads((out / "metrics.json").read_text())
    # same keys as a vehicle log's metrics, less the estimator's (only a vehicle log knows whether one ran)
    assert set(metrics) == set(vehicle[1]) - {"sensors", "estimation_error"}
    assert metrics["deviation_m"]["mean_abs"] is None and metrics["sim_time_s"] is None
    assert metrics["rotor_rpm"] == {"min": None, "max": None}
    assert metrics["landed"] is True
    assert "| landed | yes |" in (out / "index.md").read_text()


def test_ground_log_without_home_uses_the_first_fix(tmp_path):
    truth = _ground_log(str(tmp_path / "g.mcap"), with_home=False)
    analyze(str(tmp_path / "g.mcap"), str(tmp_path / "out"))
    track = np.loadtxt(tmp_path / "out" / "track.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(track[:, 4:7], truth["enu"] - truth["enu"][0], atol=1e-6)


def test_ground_log_written_by_gcs_record(tmp_path):
    record = pytest.importorskip("gcs_scripts.record")
    path = str(tmp_path / "rec.mcap")
    rec = record.GroundRecorder(path, "udpin://0.0.0.0:14540")
    for k in range(20):
        rec.location(-2.2 + 1e-6 * k, -80.95, 10.0 + 0.1 * k)
        rec.mavlink("ATTITUDE", json.dumps({"time_boot_ms": k, "roll": 0.1, "pitch": 0.2, "yaw": 0.3}))
    rec.close()
    result = analyze(path, str(tmp_path / "out"))
    assert result["kind"] == "ground" and result["attitude_source"] == "ATTITUDE"
    track = np.loadtxt(tmp_path / "out" / "track.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(track[:, 6], 0.1 * np.arange(20), atol=1e-6)  # up, about the first fix


def _args(argv):
    p = argparse.ArgumentParser(prog="gcs")
    add_analyze_subparser(p.add_subparsers(dest="cmd"))
    return p.parse_args(argv)


def test_cli(vehicle, tmp_path, capsys):
    args = _args(["analyze", vehicle[2], "--out", str(tmp_path / "r")])
    assert args.func(args) == 0
    assert "vehicle log" in capsys.readouterr().out
    assert (tmp_path / "r" / "metrics.json").is_file()


@pytest.mark.parametrize("content", [None, b"garbage", "empty-mcap"])
def test_cli_bad_input_is_one_line_and_non_zero(tmp_path, capsys, content):
    log = tmp_path / "bad.mcap"
    if content == "empty-mcap":
        w = Writer(str(log))
        w.start()
        w.finish()
    elif content is not None:
        log.write_bytes(content)
    code = run_analyze(_args(["analyze", str(log), "--out", str(tmp_path / "o")]))
    err = capsys.readouterr().err.strip()
    assert code != 0 and len(err.splitlines()) == 1 and "bad.mcap" in err


def test_ground_side_does_not_import_sitl():
    code = ("import sys, gcs_scripts.analyze, gcs_scripts.mcap_read; "
            "bad = [m for m in sys.modules if m == 'sitl' or m.startswith('sitl.')]; "
            "sys.exit(1 if bad else 0)")
    assert subprocess.run([sys.executable, "-c", code], cwd=REPO, timeout=60).returncode == 0


def test_analysis_without_numba_gives_the_compiled_passs_metrics(vehicle, tmp_path):
    """`gcs analyze` in a process of its own computes the metrics with numpy, without importing numba, and they
    equal, bit for bit, those of the compiled pass (here, with numba loaded, as in a flight's process)."""
    import autopilot.mission.metrics_compiled  # noqa: F401 (loads numba: compute_metrics takes the compiled pass)

    _, _, log, _, _ = vehicle
    compiled = analyze(log, str(tmp_path / "c"))["metrics"]
    code = ("import json, sys; from gcs_scripts.analyze import analyze; "
            f"r = analyze({log!r}, {str(tmp_path / 'o')!r}); "
            "print(json.dumps(r['metrics'])); sys.exit(2 if 'numba' in sys.modules else 0)")
    run = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert json.loads(run.stdout.strip().splitlines()[-1]) == json.loads(json.dumps(compiled))


def test_segments_are_the_runs_of_one_stage_among_the_window_indices():
    """metrics.segments (arrays) against the definition, a run at a time: random stages, windows with gaps."""
    from types import SimpleNamespace

    from autopilot.mission.metrics import segments

    def by_definition(stage, idx):
        out = []
        for i in idx:
            if out and out[-1][0] == stage[i] and out[-1][2] == i:
                out[-1] = (stage[i], out[-1][1], i + 1)
            else:
                out.append((stage[i], int(i), int(i) + 1))
        return out

    rng = np.random.default_rng(6)
    for _ in range(200):
        n = int(rng.integers(0, 60))
        stage = [str(x) for x in rng.choice(["takeoff", "cruise", "landing"], n, p=[0.1, 0.8, 0.1])]
        idx = np.nonzero(rng.random(n) < 0.8)[0]
        assert segments(SimpleNamespace(stage=stage), idx) == by_definition(stage, idx)


def test_recovery_time_is_the_first_held_return_under_the_threshold():
    """metrics.recovery_time (runs as arrays) against the definition, sample by sample: from the peak wind the
    deviation first grows, then the first run under twice the calm level that lasts 1 s (or one still running
    at the end of the window after 0.2 s) gives the time."""
    from types import SimpleNamespace

    from autopilot.mission.metrics import recovery_time

    def by_definition(t, wind, dev3, calm):
        f = np.linalg.norm(wind, axis=1)
        if len(t) == 0 or f.max() <= 1e-9:
            return None
        k0 = int(np.argmax(f))
        thresh = 2.0 * max(calm, 1e-3)
        k = k0
        while k < len(t) and dev3[k] <= thresh and t[k] - t[k0] < 0.5:
            k += 1
        start = None
        for j in range(k, len(t)):
            if dev3[j] <= thresh:
                start = j if start is None else start
                if t[j] - t[start] >= 1.0:
                    return float(t[start] - t[k0])
            else:
                start = None
        if start is not None and t[-1] - t[start] >= 0.2:
            return float(t[start] - t[k0])
        return None

    rng = np.random.default_rng(7)
    found = 0
    for _ in range(300):
        n = int(rng.integers(0, 400))
        t = np.cumsum(rng.uniform(0.005, 0.02, n))
        wind = rng.normal(0.0, 1.0, (n, 3)) * (rng.random() < 0.95)
        dev3 = np.abs(0.05 + np.cumsum(rng.normal(0.0, 0.004, n))) * (rng.random(n) < 0.97)
        calm = float(rng.uniform(0.0, 0.05))
        s = SimpleNamespace(t_s=t, wind_mps=wind)
        got = recovery_time(s, np.arange(n), dev3, calm)
        assert got == by_definition(t, wind, dev3, calm)
        found += got is not None
    assert 30 < found < 270  # both outcomes drawn


def test_deviation_statistics_are_their_definitions():
    """metrics._stats: mean |d|, max |d| and rms per axis and the rms of the 3-D norm, to rounding."""
    from autopilot.mission.metrics import _stats

    d = np.random.default_rng(8).normal(0.0, 1.0, (1001, 3))
    got = _stats(d)
    for i in range(3):
        col = [float(v) for v in d[:, i]]
        assert got["mean_abs"][i] == pytest.approx(sum(abs(v) for v in col) / len(col), rel=1e-12)
        assert got["max_abs"][i] == max(abs(v) for v in col)
        assert got["rms"][i] == pytest.approx(math.sqrt(sum(v * v for v in col) / len(col)), rel=1e-12)
    norm2 = [float(x * x + y * y + z * z) for x, y, z in d]
    assert got["rms_3d"] == pytest.approx(math.sqrt(sum(norm2) / len(norm2)), rel=1e-12)
    assert _stats(np.zeros((0, 3)))["rms_3d"] is None


def test_metrics_shortcuts_are_numpys_arithmetic():
    """compute_metrics' shortcuts give numpy's general forms bit for bit: the row norms np.linalg.norm's, the
    (3, N) mean/max |d| _stats' subset, and the rpm extremes of the rates scaled after the min/max (a positive
    factor keeps the order) those of the scaled rates; on random series with signed zeros and ties."""
    from autopilot.mission import metrics as M

    rng = np.random.default_rng(12)
    for n in (1, 7, 8, 129, 5000):
        d = rng.normal(0.0, 1.0, (n, 3)) * 10.0 ** rng.integers(-6, 3, (n, 3))
        d[0, 0] = -0.0
        assert np.array_equal(M._row_norms(d), np.linalg.norm(d, axis=1))
        full = M._stats(d)
        assert M._abs_stats(np.ascontiguousarray(d.T)) == {k: full[k] for k in ("mean_abs", "max_abs")}
        r = np.abs(d) * 1e3
        r[n // 2] = r[0]
        assert (r.min() * M.RPM_PER_RADPS, r.max() * M.RPM_PER_RADPS) == \
            ((r * M.RPM_PER_RADPS).min(), (r * M.RPM_PER_RADPS).max())


def test_compiled_window_arrays_are_numpys():
    """metrics_compiled.window_arrays (one compiled pass over a one-run window) gives _window's numpy arrays bit
    for bit: random series with references below the ground, signed zeros, NaN, yaw far outside +-pi, and both
    layouts (views into sample rows, arrays of their own)."""
    from autopilot.mission import metrics as M

    rng = np.random.default_rng(21)
    n = 3000
    rows = rng.normal(0.0, 1.0, (n, 45)) * 10.0 ** rng.integers(-6, 3, (n, 45))
    rows[:40, 20] = -0.0  # ref z
    rows[40:80, 20] = -rng.random(40)  # below the ground
    rows[100, 1] = np.nan
    rows[:, 13] *= 50.0  # yaw
    for views in (True, False):
        col = (lambda c, w=1: rows[:, c] if w == 1 else rows[:, c:c + w]) if views else \
            (lambda c, w=1: np.array(rows[:, c] if w == 1 else rows[:, c:c + w]))
        s = M.FlightSeries(t_s=np.arange(n) * 0.01, pos_m=col(1, 3), ref_pos_m=col(18, 3), euler_rad=col(11, 3),
                           att_sp_rad=col(28, 3), ref_yaw_rad=col(27), heading_rad=rng.uniform(-4.0, 4.0, n),
                           u=col(37, 4), rotor_radps=col(41, 4), wind_mps=col(31, 3),
                           on_ground=np.zeros(n, bool), in_mission=np.ones(n, bool), stage=["cruise"] * n)
        idx = np.arange(5, n - 7)
        got = M._window(s, idx, M._selector(idx))  # (one run: the compiled pass)
        gap = np.concatenate([idx[:10], idx[11:]])  # (not one run: numpy)
        want = M._window(s, idx, idx)
        assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(got, want, strict=True))
        assert len(M._window(s, gap, M._selector(gap))[3]) == len(gap)
        # the compiled row norms (recovery_time's wind) are _row_norms' numbers
        from autopilot.mission.metrics_compiled import row_norms

        assert np.array_equal(row_norms(s.wind_mps, 5, n - 7), M._row_norms(s.wind_mps[5:n - 7]), equal_nan=True)
