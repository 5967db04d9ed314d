"""`sitl run` reports the speed factor it held: `held NNx` on stop, and a STATUSTEXT plus a stderr line when it
cannot hold the requested --speed (sitl/pace.py)."""

from __future__ import annotations

import re

import pytest
from vehicle_fixtures import PyGcs, vehicle_starter, wait_until

from sitl.pace import LOW_FRACTION, OK_FRACTION, REPEAT_S, WINDOW_S, PaceMonitor


def feed(mon: PaceMonitor, factor: float, t0: float, s0: float, wall_s: float, step_s: float = 0.01):
    msgs = []
    t, s = t0, s0
    for _ in range(int(round(wall_s / step_s))):
        t += step_s
        s += factor * step_s
        m = mon.update(t, s)
        if m:
            msgs.append((t, m))
    return msgs, t, s


def test_monitor_reports_a_shortfall_once_and_the_recovery_once():
    mon = PaceMonitor(20.0, 0.0, 0.0)
    msgs, t, s = feed(mon, 20.0, 0.0, 0.0, 10.0)
    assert msgs == []
    msgs, t, s = feed(mon, 8.0, t, s, 10.0)
    assert len(msgs) == 1 and msgs[0][1].startswith("cannot hold speed 20x: held ")
    held = float(re.search(r"held ([0-9.]+)x", msgs[0][1]).group(1))
    assert held <= LOW_FRACTION * 20.0 + 0.05  # (one decimal in the text)
    msgs, t, s = feed(mon, 20.0, t, s, 10.0)
    assert [m for _, m in msgs] == ["holding speed 20x again"]
    assert mon.lowest < LOW_FRACTION * 20.0
    assert mon.held(t, s) == pytest.approx(s / t)


def test_monitor_waits_for_a_full_window_and_repeats_a_long_shortfall():
    mon = PaceMonitor(50.0, 100.0, 0.0)
    msgs, t, s = feed(mon, 1.0, 100.0, 0.0, WINDOW_S * 0.9)
    assert msgs == [] and mon.window_factor() is None  # not judged on less than a window
    msgs, t, s = feed(mon, 1.0, t, s, 2 * REPEAT_S + WINDOW_S)
    assert [m.split(":")[0] for _, m in msgs] == ["cannot hold speed 50x", "still cannot hold speed 50x",
                                                   "still cannot hold speed 50x"]
    # hysteresis: between the two thresholds nothing changes
    msgs, t, s = feed(mon, 50.0 * (LOW_FRACTION + OK_FRACTION) / 2, t, s, 2 * WINDOW_S)
    assert msgs == []


@pytest.fixture
def vehicles(tmp_path):
    yield from vehicle_starter(tmp_path)


def test_unholdable_speed_is_said_on_statustext_stderr_and_in_the_held_line(vehicles, tmp_path):
    """--speed 1e6 asks for a 1 ms physics step every nanosecond of wall time: no CPU holds that."""
    v = vehicles("--duration", "1e9", speed=1e6, controller="pid")
    gcs = PyGcs(v.port)
    try:
        assert gcs.connect(30.0) is not None, v.output()
        st = gcs.wait("STATUSTEXT", 30.0, lambda m: "cannot hold speed" in m.text)
        assert st is not None, v.output()
        assert st.severity <= 4  # MAV_SEVERITY_WARNING or worse
    finally:
        gcs.close()
    assert v.stop() == 0
    out = v.output()
    assert wait_until(lambda: "sitl run: cannot hold speed 1e+06x" in v.output(), 5.0), out
    m = re.search(r"stopped \(SIGINT\) at sim ([0-9.]+) s, held ([0-9.]+)x", v.output())
    assert m is not None, v.output()
    assert 0.0 < float(m.group(2)) < 1e6
    assert "asked for --speed 1e+06, held" in v.output()
