"""Scenario files (TOML, contracts.md "Wind scenario file"), built-in scenarios and ``load_wind``.

A scenario is ``name = "..."`` plus any number of ``[[component]]`` tables; components add up. Each table
has ``model`` and the model's keys, and optionally ``window = "takeoff" | "cruise" | "landing" | "hold" |
"return" | "leg:N"`` or ``start_s`` / ``end_s`` (see sitl.wind.window). Anything unknown is refused with a
WindConfigError whose str() is one line naming the file, the component and the key.

Seeds: component i (0-based, in file order) draws from ``numpy.random.default_rng([seed, i])``, so the same
seed gives the same wind bit for bit and components do not share random streams.
"""

from __future__ import annotations

import copy
import functools
import math
import sys
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from sitl.wind.dryden import W20_KT, Dryden
from sitl.wind.models import (
    Component,
    Constant,
    Fourier,
    OneMinusCosine,
    Pulse,
    Scenario,
    Sinusoid,
    Step,
)
from sitl.wind.random_sinusoid import RandomSinusoid
from sitl.wind.window import Window

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

BUILTIN_SCENARIOS: tuple[str, ...] = ("none", "table3", "table4", "dryden-light", "dryden-moderate",
                                      "dryden-severe", "gust-1cos")
TOP_KEYS = ("name", "description", "component")
WINDOW_KEYS = ("window", "start_s", "end_s")


class WindConfigError(ValueError):
    """A scenario that cannot be used; str() is one line: ``FILE: component N: what is wrong``."""


class _Bad(ValueError):
    """Internal: a reason without the file/component prefix."""


# ---- value checkers: each takes (key, value) and returns the converted value or raises _Bad -------------

def _num(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _Bad(f"'{key}' must be a finite number, got {v!r}")
    return float(v)


def _pos(key: str, v: Any) -> float:
    x = _num(key, v)
    if x <= 0.0:
        raise _Bad(f"'{key}' must be > 0, got {v!r}")
    return x


def _nonneg(key: str, v: Any) -> float:
    x = _num(key, v)
    if x < 0.0:
        raise _Bad(f"'{key}' must be >= 0, got {v!r}")
    return x


def _pct(key: str, v: Any) -> float:
    x = _num(key, v)
    if not 0.0 < x <= 100.0:
        raise _Bad(f"'{key}' must be in (0, 100], got {v!r}")
    return x / 100.0


def _vec3(key: str, v: Any) -> tuple[float, float, float]:
    if not isinstance(v, list) or len(v) != 3:
        raise _Bad(f"'{key}' must be a list of 3 numbers [x_east, y_north, z_up], got {v!r}")
    x, y, z = (_num(key, e) for e in v)
    return (x, y, z)


def _nonneg3(key: str, v: Any) -> tuple[float, float, float]:
    out = _vec3(key, v)
    if min(out) < 0.0:
        raise _Bad(f"'{key}' must not be negative, got {v!r}")
    return out


def _pos3(key: str, v: Any) -> tuple[float, float, float]:
    out = _vec3(key, v)
    if min(out) <= 0.0:
        raise _Bad(f"'{key}' must be > 0 on every axis, got {v!r}")
    return out


def _pair(key: str, v: Any) -> tuple[float, float]:
    if not isinstance(v, list) or len(v) != 2:
        raise _Bad(f"'{key}' must be a list [low, high], got {v!r}")
    lo, hi = _num(key, v[0]), _num(key, v[1])
    if lo > hi:
        raise _Bad(f"'{key}' must have low <= high, got {v!r}")
    return (lo, hi)


def _pos_pair(key: str, v: Any) -> tuple[float, float]:
    lo, hi = _pair(key, v)
    if lo <= 0.0:
        raise _Bad(f"'{key}' must be > 0, got {v!r}")
    return (lo, hi)


def _pairs3(key: str, v: Any) -> tuple[tuple[float, float], ...]:
    if not isinstance(v, list) or len(v) != 3:
        raise _Bad(f"'{key}' must be 3 pairs [[x_lo, x_hi], [y_lo, y_hi], [z_lo, z_hi]], got {v!r}")
    return tuple(_pair(key, p) for p in v)


def _harmonics(key: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 1000:
        raise _Bad(f"'{key}' must be an integer in 1..1000, got {v!r}")
    return v


def _intensity(key: str, v: Any) -> str:
    if v not in W20_KT:
        raise _Bad(f"unknown intensity {v!r} (light, moderate, severe)")
    return v


# ---- models: allowed keys with their checkers, and a builder ------------------------------------------

Checker = Callable[[str, Any], Any]


def _only_one(p: dict, *keys: str, required: bool = True) -> str | None:
    given = [k for k in keys if k in p]
    if len(given) > 1:
        raise _Bad(f"give only one of {', '.join(repr(k) for k in keys)}")
    if required and not given:
        raise _Bad(f"missing key {keys[0]!r}" if len(keys) == 1 else
                   f"missing key: one of {', '.join(repr(k) for k in keys)}")
    return given[0] if given else None


def _need(p: dict, *keys: str) -> None:
    for k in keys:
        if k not in p:
            raise _Bad(f"missing key '{k}'")


def _need_duration(w: Window, key: str) -> None:
    if not w.bounded:
        raise _Bad(f"'{key}' needs a window with a duration (window = stage or leg:N, or start_s and end_s)")


def _build_constant(p: dict, w: Window, rng: Callable[[], np.random.Generator]) -> Component:
    _need(p, "velocity_mps")
    return Constant(p["velocity_mps"], window=w)


def _build_sinusoid(p: dict, w: Window, rng: Callable[[], np.random.Generator]) -> Component:
    _need(p, "amplitude_mps")
    k = _only_one(p, "frequency_hz", "period_s")
    f = p[k] if k == "frequency_hz" else 1.0 / p[k]
    return Sinusoid(p.get("mean_mps", (0.0, 0.0, 0.0)), p["amplitude_mps"], f, p.get("phase_rad", 0.0), window=w)


def _build_random_sinusoid(p: dict, w: Window, rng: Callable[[], np.random.Generator]) -> Component:
    explicit = ("mean_mps", "amplitude_mean_mps", "amplitude_sigma_mps")
    if "range_mps" in p:
        for k in explicit:
            if k in p:
                raise _Bad(f"give either 'range_mps' or {k!r}, not both")
        rng_axes = p["range_mps"]
        mean = tuple((lo + hi) / 2.0 for lo, hi in rng_axes)
        amp_mean = tuple((hi - lo) / 4.0 for lo, hi in rng_axes)
        amp_sigma = tuple((hi - lo) / 12.0 for lo, hi in rng_axes)
        clip = p.get("clip_mps", rng_axes)
    else:
        _need(p, "amplitude_mean_mps", "amplitude_sigma_mps")
        mean, amp_mean, amp_sigma = p.get("mean_mps", (0.0, 0.0, 0.0)), p["amplitude_mean_mps"], \
            p["amplitude_sigma_mps"]
        clip = p.get("clip_mps")
    return RandomSinusoid(mean, amp_mean, amp_sigma, rng(), interval_s=p.get("interval_s", (1.0, 4.0)),
                          frequency_hz=p.get("frequency_hz", (0.05, 0.5)), clip_mps=clip, window=w)


def _build_pulse(p: dict, w: Window, rng: Callable[[], np.random.Generator]) -> Component:
    _need(p, "velocity_mps")
    if "duty_pct" in p:
        if "t0_s" in p or "tf_s" in p:
            raise _Bad("give either 'duty_pct' or 't0_s'/'tf_s', not both")
        if p["duty_pct"] < 1.0:
            _need_duration(w, "duty_pct")
        return Pulse(p["velocity_mps"], duty=p["duty_pct"], window=w)
    t0, tf = p.get("t0_s", 0.0), p.get("tf_s", math.inf)
    if not tf > t0:
        raise _Bad(f"'tf_s' ({tf:g}) must be later than 't0_s' ({t0:g})")
    return Pulse(p["velocity_mps"], t0_s=t0, tf_s=tf, window=w)


def _build_step(p: dict, w: Window, rng: Callable[[], np.random.Generator]) -> Component:
    _need(p, "velocity_mps")
    k = _only_one(p, "t0_s", "duty_pct", required=False)
    if k == "duty_pct":
        if p["duty_pct"] < 1.0:
            _need_duration(w, "duty_pct")
        return Step(p["velocity_mps"], duty=p["duty_pct"], window=w)
    return Step(p["velocity_mps"], t0_s=p.get("t0_s", 0.0), window=w)


def _build_fourier(p: dict, w: Window, rng: Callable[[], np.random.Generator]) -> Component:
    _need(p, "velocity_mps", "period_s", "duty_pct")
    return Fourier(p["velocity_mps"], p["period_s"], p["duty_pct"], p.get("harmonics", 25), window=w)


def _build_dryden(p: dict, w: Window, rng: Callable[[], np.random.Generator]) -> Component:
    explicit = [k for k in ("sigma_mps", "scale_m") if k in p]
    if explicit and "intensity" in p:
        raise _Bad("give either 'intensity' or 'sigma_mps' and 'scale_m', not both")
    if len(explicit) == 1:
        raise _Bad("'sigma_mps' and 'scale_m' go together")
    return Dryden(rng(), intensity=p.get("intensity", "light"), sigma_mps=p.get("sigma_mps"),
                  scale_m=p.get("scale_m"), airspeed_mps=p.get("airspeed_mps"),
                  airspeed_min_mps=p.get("airspeed_min_mps", 1.0), update_hz=p.get("update_hz", 100.0), window=w)


def _build_one_minus_cosine(p: dict, w: Window, rng: Callable[[], np.random.Generator]) -> Component:
    _need(p, "amplitude_mps", "length_s")
    return OneMinusCosine(p["amplitude_mps"], p["length_s"], t0_s=p.get("t0_s", 0.0), hold_s=p.get("hold_s"),
                          window=w)


MODELS: dict[str, tuple[dict[str, Checker], Callable[..., Component]]] = {
    "constant": ({"velocity_mps": _vec3}, _build_constant),
    "sinusoid": ({"mean_mps": _vec3, "amplitude_mps": _vec3, "frequency_hz": _pos, "period_s": _pos,
                  "phase_rad": _num}, _build_sinusoid),
    "random-sinusoid": ({"range_mps": _pairs3, "mean_mps": _vec3, "amplitude_mean_mps": _vec3,
                         "amplitude_sigma_mps": _nonneg3, "interval_s": _pos_pair, "frequency_hz": _pair,
                         "clip_mps": _pairs3}, _build_random_sinusoid),
    "pulse": ({"velocity_mps": _vec3, "duty_pct": _pct, "t0_s": _nonneg, "tf_s": _pos}, _build_pulse),
    "step": ({"velocity_mps": _vec3, "t0_s": _nonneg, "duty_pct": _pct}, _build_step),
    "fourier": ({"velocity_mps": _vec3, "period_s": _pos, "duty_pct": _pct, "harmonics": _harmonics},
                _build_fourier),
    "dryden": ({"intensity": _intensity, "sigma_mps": _nonneg3, "scale_m": _pos3, "airspeed_mps": _pos,
                "airspeed_min_mps": _pos, "update_hz": _pos}, _build_dryden),
    "one-minus-cosine": ({"amplitude_mps": _vec3, "length_s": _pos, "t0_s": _nonneg, "hold_s": _nonneg},
                         _build_one_minus_cosine),
}


def _window_key(key: str, v: Any) -> Any:
    if key == "window":
        if not isinstance(v, str):
            raise _Bad(f"'window' must be a string (takeoff, cruise, landing, hold, return or leg:N), got {v!r}")
        return v
    return _nonneg(key, v)


def parse_component(table: Any) -> tuple[Callable, dict, Window]:
    """One [[component]] table checked -> (builder, checked parameters, window); raises _Bad with a short
    reason. What a seed does not change: a campaign checks a scenario once and builds it per flight."""
    if not isinstance(table, dict):
        raise _Bad("must be a table ([[component]])")
    if "model" not in table:
        raise _Bad("missing key 'model'")
    model = table["model"]
    if model not in MODELS:
        raise _Bad(f"unknown model {model!r} ({', '.join(MODELS)})")
    checkers, builder = MODELS[model]
    params: dict[str, Any] = {}
    win: dict[str, Any] = {}
    for key, value in table.items():
        if key == "model":
            continue
        if key in WINDOW_KEYS:
            win[key] = _window_key(key, value)
        elif key in checkers:
            params[key] = checkers[key](key, value)
        else:
            raise _Bad(f"unknown key {key!r}")
    try:
        window = Window.parse(win.get("window"), win.get("start_s"), win.get("end_s"))
    except ValueError as e:
        raise _Bad(str(e)) from None
    return builder, params, window


def _built(builder: Callable, params: dict, window: Window, index: int, seed: int) -> Component:
    # (the checked values are immutable: numbers, tuples, strings; the dict itself is the component's own)
    return builder(dict(params), window, lambda: np.random.default_rng([seed, index]))


def parse_scenario(data: Any, label: str, default_name: str = "wind") -> tuple[str, list]:
    """A parsed scenario document checked -> (name, [(builder, parameters, window), ...]); raises
    WindConfigError naming ``label`` and the component."""
    if not isinstance(data, dict):
        raise WindConfigError(f"{label}: not a TOML table")
    for key in data:
        if key not in TOP_KEYS:
            raise WindConfigError(f"{label}: unknown key {key!r} (name, description, [[component]])")
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise WindConfigError(f"{label}: 'name' must be a non-empty string")
    if "description" in data and not isinstance(data["description"], str):
        raise WindConfigError(f"{label}: 'description' must be a string")
    tables = data.get("component", [])
    if not isinstance(tables, list):
        raise WindConfigError(f"{label}: 'component' must be an array of tables ([[component]])")
    parts = []
    for i, table in enumerate(tables):
        try:
            parts.append(parse_component(table))
        except _Bad as e:
            raise WindConfigError(f"{label}: component {i + 1}: {e}") from None
    return name, parts


def build_scenario(parsed: tuple[str, list], seed: int, label: str) -> Scenario:
    """parse_scenario's result -> the Scenario of one seed (each component's generator from (seed, index))."""
    seed = _check_seed(seed)
    name, parts = parsed
    comps = []
    for i, (builder, params, window) in enumerate(parts):
        try:
            comps.append(_built(builder, params, window, i, seed))
        except _Bad as e:
            raise WindConfigError(f"{label}: component {i + 1}: {e}") from None
    return Scenario(name, comps, seed=seed, source=label)


def scenario_from_dict(data: Any, seed: int, label: str, default_name: str = "wind") -> Scenario:
    """A parsed scenario document -> Scenario. ``label`` names the source in error messages."""
    _check_seed(seed)
    return build_scenario(parse_scenario(data, label, default_name), seed, label)


def parse_toml_text(text: str, label: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = " ".join(str(e).split())
        raise WindConfigError(f"{label}: invalid TOML: {msg}") from None


def builtin_text(name: str) -> str:
    """The TOML text of a built-in scenario."""
    return resources.files("sitl.wind.scenarios").joinpath(f"{name}.toml").read_text(encoding="utf-8")


@functools.cache
def _builtin_data(name: str) -> dict:
    """A built-in scenario's parsed TOML, read once per process (a campaign builds its wind per flight)."""
    return parse_toml_text(builtin_text(name), name)


@functools.cache
def _builtin_parsed(name: str) -> tuple[str, list]:
    """A built-in scenario checked once per process (parse_scenario): a flight only builds it for its seed."""
    return parse_scenario(copy.deepcopy(_builtin_data(name)), name, default_name=name)


def load_wind(spec: str, seed: int) -> Scenario:
    """A wind model from a built-in scenario name (BUILTIN_SCENARIOS) or a path to a scenario .toml file.

    The result implements WindModel (``.name``, ``velocity_mps(t_s, pos_m, stage)``) and ``reset()``.
    Raises WindConfigError (one line, naming the file and key) for anything it cannot use.
    """
    spec = str(spec)
    if spec in BUILTIN_SCENARIOS:
        return build_scenario(_builtin_parsed(spec), seed, spec)
    path = Path(spec)
    if not path.is_file():
        raise WindConfigError(f"{spec}: no such built-in scenario or file (built-ins: "
                              f"{', '.join(BUILTIN_SCENARIOS)})")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise WindConfigError(f"{spec}: cannot read: {e}") from None
    return scenario_from_dict(parse_toml_text(text, spec), seed, spec, default_name=path.stem)


def _check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise WindConfigError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)
