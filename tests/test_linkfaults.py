"""The link-fault injector's statistics and rules (sitl/mavlink/linkfaults.py), on a virtual wall clock.

Bounds are binomial: a count of N independent trials of probability p must lie within K standard deviations
of N p (K = 5: a false alarm about once in 1.7 million runs), so no number here comes from an earlier run.
"""

from __future__ import annotations

import math
import random
import subprocess
import sys

import pytest

from sitl.mavlink.linkfaults import (
    BITS_PER_BYTE,
    BUFFER_S,
    FRAME_OVERHEAD_B,
    Faults,
    Injector,
    LinkFaultError,
    LinkFaultPlan,
    LinkFaults,
    Pipe,
    load_scenario,
    parse_option,
)

K = 5.0


def within_binomial(count: int, n: int, p: float) -> bool:
    sd = math.sqrt(n * p * (1 - p))
    return abs(count - n * p) <= K * sd + 1


def pipe(seed: int = 1, **kw) -> Pipe:
    return Pipe(Faults(**kw), random.Random(seed), lambda _t: False)


def run(p: Pipe, n: int, period_s: float = 0.001, size_b: int = 40, drain_s: float = 5.0) -> list:
    """Push datagrams 0..n-1 every period_s; return (payload, delivered_at) in delivery order."""
    out = []
    t = 0.0
    for i in range(n):
        t = i * period_s
        out += [(x, t) for x in p.pop_due(t)]
        p.push(i, size_b, t)
    t_end = t + drain_s
    while t < t_end:
        t += 0.001
        out += [(x, t) for x in p.pop_due(t)]
    return out


@pytest.mark.parametrize("loss", [0.1, 0.3, 0.5])
def test_loss_rate_is_binomial(loss):
    n = 20000
    p = pipe(loss=loss)
    got = run(p, n)
    lost = n - len(got)
    assert lost == p.stats.lost
    assert within_binomial(lost, n, loss)
    assert [x for x, _ in got] == sorted(x for x, _ in got)  # loss alone never reorders


def test_same_seed_same_fate_other_seed_other_fate():
    kw = dict(loss=0.2, duplicate=0.05, reorder=0.05, latency_ms=30, jitter_ms=20)
    a = [x for x, _ in run(pipe(7, **kw), 3000)]
    b = [x for x, _ in run(pipe(7, **kw), 3000)]
    c = [x for x, _ in run(pipe(8, **kw), 3000)]
    assert a == b
    assert a != c


def test_fate_of_a_datagram_does_not_depend_on_timing():
    """Four draws per datagram whatever happens: the same seed drops the same datagrams at any send rate."""
    kw = dict(loss=0.3)
    fast = {x for x, _ in run(pipe(3, **kw), 2000, period_s=0.0001)}
    slow = {x for x, _ in run(pipe(3, **kw), 2000, period_s=0.01)}
    assert fast == slow


def test_reorder_swaps_neighbours_only():
    n, prob = 20000, 0.05
    p = pipe(reorder=prob)
    got = [x for x, _ in run(p, n)]
    assert sorted(got) == list(range(n))  # nothing lost or invented
    assert all(abs(x - i) <= 1 for i, x in enumerate(got))  # a held datagram goes right after its successor
    late = sum(1 for i in range(1, n) if got[i] < got[i - 1])
    assert 0 < late <= p.stats.reordered  # two held in a row make one inversion, not two
    assert within_binomial(p.stats.reordered, n, prob)


def test_jitter_changes_delay_never_order_and_latency_is_a_floor():
    lat_ms, jit_ms = 80.0, 30.0
    p = pipe(latency_ms=lat_ms, jitter_ms=jit_ms)
    got = run(p, 2000, period_s=0.002)
    assert [x for x, _ in got] == list(range(2000))
    for x, t in got:
        sent = x * 0.002
        assert t - sent >= (lat_ms - jit_ms) * 1e-3 - 1e-9
        assert t - sent <= (lat_ms + jit_ms) * 1e-3 + 0.001 + 1e-9  # FIFO waits only for earlier, due sooner


def test_duplicates_are_binomial_and_adjacent():
    n, prob = 20000, 0.03
    p = pipe(duplicate=prob)
    got = [x for x, _ in run(p, n)]
    dups = len(got) - n
    assert dups == p.stats.duplicated
    assert within_binomial(dups, n, prob)
    assert sorted(set(got)) == list(range(n))
    assert got == sorted(got)  # the copy comes right after the original


def test_bandwidth_spaces_datagrams_by_their_transmission_time_and_drops_past_the_buffer():
    bps, size = 57600.0, 100
    p = pipe(bandwidth_bps=bps)
    tx_s = (size + FRAME_OVERHEAD_B) * BITS_PER_BYTE / bps
    for i in range(1000):  # a burst far beyond the pipe: the buffer holds BUFFER_S of it
        p.push(i, size, 0.0)
    accepted = 1000 - p.stats.overflow
    assert accepted == math.floor(BUFFER_S / tx_s) + 1
    times = []
    t = 0.0
    while len(times) < accepted:
        t += tx_s / 4
        times += [t] * len(p.pop_due(t))
    # the k-th datagram leaves when k+1 transmissions are done (to the sampling step)
    assert abs(times[-1] - accepted * tx_s) <= tx_s / 4 + 1e-9
    rate_bps = (accepted * (size + FRAME_OVERHEAD_B) * BITS_PER_BYTE) / times[-1]
    assert rate_bps <= bps * (1 + 1e-9)


def test_outage_windows_drop_both_directions_on_schedule():
    inj = Injector(LinkFaults(outage_s=3.0, outage_every_s=10.0), 0, now=100.0)
    assert not inj.in_outage(100.0 + 9.99)
    for t in (10.0, 11.5, 12.99, 20.0, 32.0):
        assert inj.in_outage(100.0 + t)
    for t in (0.0, 5.0, 13.01, 19.9, 25.0):
        assert not inj.in_outage(100.0 + t)
    inj.out.push(b"x", 1, 111.0)
    inj.inb.push(b"y", 1, 111.0)
    assert inj.out.stats.outage == 1 and inj.inb.stats.outage == 1


def test_radio_status_reports_the_link():
    lf = LinkFaults(out=Faults(loss=0.25), inb=Faults(loss=0.5), radio=True)
    inj = Injector(lf, 0, now=0.0)
    assert inj.radio_status_due(0.5) is None
    rssi, remrssi, txbuf, _n, _rn, rxerrors, _f = inj.radio_status_due(1.0)
    assert (rssi, remrssi, txbuf) == (127, round(254 * 0.75), 100)
    for i in range(100):
        inj.inb.push(i, 10, 1.0)
    assert inj.radio_status_due(2.0)[5] == inj.inb.stats.lost


def test_options_per_link_and_direction_and_scenario_file(tmp_path):
    plan = LinkFaultPlan()
    parse_option(plan, "loss", "0.1")
    parse_option(plan, "loss", "14550:out=0.3")
    parse_option(plan, "latency_ms", "in=40,out=80")
    f = tmp_path / "radio.toml"
    f.write_text("seed = 9\nreorder = 0.02\n[out]\njitter_ms = 30\n[port.14550]\nradio = true\n"
                 "outage_s = 3\noutage_every_s = 60\n[port.14550.in]\nduplicate = 0.01\n")
    load_scenario(plan, str(f))
    plan.check()
    a, b = plan.for_port(14540), plan.for_port(14550)
    assert (a.out.loss, a.inb.loss, b.out.loss, b.inb.loss) == (0.1, 0.1, 0.3, 0.1)
    assert (a.inb.latency_ms, a.out.latency_ms, a.out.jitter_ms, a.inb.jitter_ms) == (40, 80, 30, 0)
    assert a.seed == b.seed == 9 and a.out.reorder == 0.02
    assert not a.radio and b.radio and b.outage_s == 3 and b.inb.duplicate == 0.01 and b.out.duplicate == 0
    assert LinkFaultPlan().for_port(14540) is None


@pytest.mark.parametrize("key,text", [("loss", "1.5"), ("loss", "x"), ("latency_ms", "-3"),
                                      ("loss", "sideways=0.1"), ("jitter_ms", "99999999:1")])
def test_bad_values_are_one_line_errors(key, text):
    with pytest.raises(LinkFaultError) as e:
        parse_option(LinkFaultPlan(), key, text)
    assert "\n" not in str(e.value) and text in str(e.value)


def test_cli_refuses_bad_link_options_without_traceback(tmp_path):
    for extra in (["--link-loss", "2"], ["--link-outage-s", "3"], ["--require-signing"],
                  ["--link-scenario", str(tmp_path / "missing.toml")]):
        r = subprocess.run([sys.executable, "-m", "sitl.cli", "run", "--mavlink", "udpout:127.0.0.1:9",
                            "--log", str(tmp_path / "x.mcap"), *extra], capture_output=True, text=True, timeout=60)
        assert r.returncode != 0
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
