"""`gcs analyze LOG.mcap --ulog OUT.ulg`: a vehicle log as a PX4 ULog (Flight Review, pyulog, PlotJuggler).

The mapping to PX4's topics is logformat.px4, the same the vehicle uses for `sitl fly|run --ulog`: the rebuilt
samples, the vehicle's BATTERY_STATUS messages (/mavlink/out/BATTERY_STATUS), the /events log and the
parameters of the run_config record, merged in log-time order.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

from gcs_scripts.mcap_read import FlightLog, parse_metadata
from logformat.px4 import Px4UlogExporter, params_from_run_config

_LEVEL = {1: "debug", 2: "info", 3: "warning", 4: "error", 5: "fatal"}  # foxglove.Log levels


def export_ulog(log: FlightLog, records: list[dict[str, Any]], out_path: str) -> dict[str, int]:
    """Write the ULog; returns the number of samples, battery readings and events written."""
    cfg = parse_metadata(log.metadata.get("run_config"))
    epoch = int(cfg.get("log_start_epoch_ns", 0) or 0)
    home = tuple(cfg.get("log_home_lla") or (0.0, 0.0, 0.0))
    rate = float(cfg.get("log_sample_rate_hz", 100.0) or 100.0)
    raw_params = cfg.get("params", {})
    params = params_from_run_config({"params": raw_params if isinstance(raw_params, (dict, str)) else {}})
    info = {"ver_sw": str(cfg.get("version", "")), "sys_toolchain": "coastal-sitl gcs analyze",
            **{k: str(cfg.get(k, "")) for k in ("mission", "wind", "controller", "seed")}}
    items: list[tuple[float, int, str, Any]] = [(r["t_s"], 0, "s", r) for r in records]
    for m in log.messages("/mavlink/out/BATTERY_STATUS"):
        if isinstance(m.data, dict):
            items.append(((m.log_time_ns - epoch) / 1e9, 1, "b", m.data))
    for m in log.messages("/events"):
        items.append(((m.log_time_ns - epoch) / 1e9, 2, "e", m.data))
    items.sort(key=lambda x: (x[0], x[1]))
    Path(out_path).parent.mkdir(parents=True, exist_ok=True)
    counts = {"samples": 0, "battery": 0, "events": 0}
    with open(out_path, "wb") as f:
        x = Px4UlogExporter(f, params, info, home, rate)  # type: ignore[arg-type]
        for t_s, _, kind, payload in items:
            if kind == "s":
                x.sample(SimpleNamespace(**payload))
                counts["samples"] += 1
            elif kind == "b":
                x.battery_from_mavlink(t_s, payload)
                counts["battery"] += 1
            else:
                x.event(t_s, _LEVEL.get(getattr(payload, "level", 2), "info"), str(getattr(payload, "message", "")))
                counts["events"] += 1
        x.close()
    return counts


__all__ = ["export_ulog"]
