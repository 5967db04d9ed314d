"""Scenario files: the contracts.md format, one-line errors naming file and key, built-ins, seeds."""

from __future__ import annotations

import numpy as np
import pytest

from sitl.wind import BUILTIN_SCENARIOS, WindConfigError, load_wind
from sitl.wind.dryden import Dryden
from sitl.wind.models import Constant, OneMinusCosine, Step
from sitl.wind.timeline import PaperTimeline

CONTRACT_EXAMPLE = """
name = "coastal-afternoon"
[[component]]                 # components add up
model = "constant"
velocity_mps = [2.0, -1.0, 0.0]
[[component]]
model = "dryden"
intensity = "moderate"        # light | moderate | severe, or sigma_mps = [..] and scale_m = [..]
[[component]]
model = "one-minus-cosine"
amplitude_mps = [0.0, 3.0, 0.0]
start_s = 25.0
length_s = 2.0
[[component]]
model = "step"                # also pulse (eq. 8), sinusoid (eq. 6), random-sinusoid (eq. 6-7), fourier (eq. 10)
velocity_mps = [0.0, 2.0, 0.0]
window = "cruise"             # takeoff | cruise | landing | "leg:N", or start_s / end_s
"""


def write(tmp_path, monkeypatch, text, name="wind.toml"):
    monkeypatch.chdir(tmp_path)
    (tmp_path / name).write_text(text)
    return name


def test_contract_example_loads(tmp_path, monkeypatch):
    w = load_wind(write(tmp_path, monkeypatch, CONTRACT_EXAMPLE), 0)
    assert w.name == "coastal-afternoon"
    assert [type(c) for c in w.components] == [Constant, Dryden, OneMinusCosine, Step]
    pos, ref = PaperTimeline()(30.0)
    assert w.velocity_mps(30.0, pos, ref)  # runs


def test_unknown_key_is_one_line_naming_file_component_and_key(tmp_path, monkeypatch):
    text = """[[component]]
model = "constant"
velocity_mps = [1.0, 0.0, 0.0]
[[component]]
model = "sinusoid"
amplitud = [1.0, 0.0, 0.0]
frequency_hz = 0.2
"""
    with pytest.raises(WindConfigError) as e:
        load_wind(write(tmp_path, monkeypatch, text), 0)
    assert str(e.value) == "wind.toml: component 2: unknown key 'amplitud'"
    assert isinstance(e.value, ValueError)


@pytest.mark.parametrize("body, needle", [
    ('model = "gusty"', "component 1: unknown model 'gusty'"),
    ('model = "dryden"\nintensity = "extreme"', "component 1: unknown intensity 'extreme'"),
    ('model = "constant"\nvelocity_mps = [1.0, 0.0, 0.0]\nwindow = "cruising"', "unknown window 'cruising'"),
    ('model = "constant"\nvelocity_mps = [1.0, 0.0, 0.0]\nwindow = "leg:0"', "unknown window 'leg:0'"),
    ('model = "constant"\nvelocity_mps = [1.0, 0.0, 0.0]\nwindow = 3', "'window' must be a string"),
    ('model = "constant"\nvelocity_mps = [1.0, 0.0, 0.0]\nwindow = "cruise"\nstart_s = 3.0', "not both"),
    ('model = "constant"\nvelocity_mps = [1.0, 0.0]', "'velocity_mps' must be a list of 3 numbers"),
    ('model = "constant"', "component 1: missing key 'velocity_mps'"),
    ('velocity_mps = [1.0, 0.0, 0.0]', "component 1: missing key 'model'"),
    ('model = "pulse"\nvelocity_mps = [1.0, 0.0, 0.0]\nduty_pct = 40', "'duty_pct' needs a window"),
    ('model = "pulse"\nvelocity_mps = [1.0, 0.0, 0.0]\nduty_pct = 140\nwindow = "cruise"', "(0, 100]"),
    ('model = "fourier"\nvelocity_mps = [1.0, 0.0, 0.0]\nperiod_s = 4.0', "missing key 'duty_pct'"),
    ('model = "dryden"\nsigma_mps = [1.0, 1.0, 1.0]', "'sigma_mps' and 'scale_m' go together"),
    ('model = "sinusoid"\namplitude_mps = [1, 0, 0]\nfrequency_hz = 1.0\nperiod_s = 2.0', "only one of"),
    ('model = "constant"\nvelocity_mps = [1.0, 0.0, 0.0]\nstart_s = 5.0\nend_s = 2.0', "must be later"),
])
def test_bad_components_are_refused_in_one_line(tmp_path, monkeypatch, body, needle):
    with pytest.raises(WindConfigError) as e:
        load_wind(write(tmp_path, monkeypatch, "[[component]]\n" + body + "\n"), 0)
    msg = str(e.value)
    assert msg.startswith("wind.toml: ") and needle in msg and "\n" not in msg


@pytest.mark.parametrize("text, needle", [
    ('nmae = "x"', "wind.toml: unknown key 'nmae'"),
    ("[[component]\nmodel = 1", "wind.toml: invalid TOML"),
    ('component = 3', "wind.toml: 'component' must be an array of tables"),
])
def test_bad_files_are_refused_in_one_line(tmp_path, monkeypatch, text, needle):
    with pytest.raises(WindConfigError) as e:
        load_wind(write(tmp_path, monkeypatch, text), 0)
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_unknown_spec_and_bad_seed(tmp_path):
    with pytest.raises(WindConfigError, match="no such built-in scenario or file"):
        load_wind(str(tmp_path / "missing.toml"), 0)
    with pytest.raises(WindConfigError, match="seed"):
        load_wind("table3", -1)


def run_mission(w):
    tl = PaperTimeline()
    w.reset()
    return np.array([w.velocity_mps(float(t), *tl(float(t))) for t in np.arange(0.0, 52.0, 0.005)])


@pytest.mark.parametrize("name", BUILTIN_SCENARIOS)
def test_builtins_load_and_are_deterministic_per_seed(name):
    w = load_wind(name, 11)
    assert w.name == name
    a = run_mission(w)
    assert np.array_equal(a, run_mission(load_wind(name, 11)))
    random = name == "table3" or name.startswith("dryden")
    assert np.array_equal(a, run_mission(load_wind(name, 12))) != random
    assert (np.abs(a).max() == 0.0) == (name == "none")


@pytest.mark.parametrize("name", ["table3", "dryden-moderate"])
def test_a_builtin_checked_once_builds_as_the_file_does_and_flights_share_nothing(name, tmp_path, monkeypatch):
    """A built-in is checked once per process and built per seed: it gives the wind its own TOML file gives, and a
    scenario built for another seed in between (as a campaign's next flight) changes nothing of it."""
    from sitl.wind.config import builtin_text

    path = write(tmp_path, monkeypatch, builtin_text(name))
    a = load_wind(name, 5)
    load_wind(name, 6).reset()
    assert np.array_equal(run_mission(a), run_mission(load_wind(path, 5)))
    b, c = load_wind(name, 7), load_wind(name, 7)
    run_mission(b)
    assert all(x is not y for x, y in zip(b.components, c.components, strict=True))
    assert np.array_equal(run_mission(b), run_mission(c))


def test_component_random_streams_are_independent(tmp_path, monkeypatch):
    comp = '[[component]]\nmodel = "dryden"\nintensity = "light"\n'
    w = load_wind(write(tmp_path, monkeypatch, comp + comp), 0)
    a = run_mission(type(w)("a", [w.components[0]]))
    b = run_mission(type(w)("b", [w.components[1]]))
    assert not np.array_equal(a, b)


def test_table4_reading():
    tl = PaperTimeline()
    v = run_mission(load_wind("table4", 0))
    t = np.arange(0.0, 52.0, 0.005)
    legs = np.array([tl(float(x))[1].leg for x in t])
    for leg, duty in ((2, 0.4), (4, 0.6)):
        on = v[legs == leg, 0] > 0.5
        assert abs(on.mean() - duty) < 0.002 and np.all(v[legs == leg, 0] <= 1.0)
    assert np.all(v[(legs == 3) | (legs == 1) | (legs == 5), 0] == 0.0)
    y2 = v[legs == 2, 1]
    assert np.median(y2) == pytest.approx(2.0, abs=0.05)  # the step, Fourier pulses on top 10 % of the time
    assert y2.max() == pytest.approx(3.5, abs=0.2)
    z = v[:, 2]
    assert np.all(z[(legs != 2) & (legs != 3)] == 0.0) and z.max() == pytest.approx(2.0, abs=0.2)
