"""`--ulog OUT.ulg`: the flight as a PX4 ULog, written beside the MCAP log by the same writer (process).

The mapping to PX4's topics is logformat.px4 (shared with `gcs analyze --ulog`); this adapter feeds it the
writer's samples, events and the vehicle's BATTERY_STATUS messages.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from logformat.px4 import Px4UlogExporter, params_from_run_config


def default_ulog_path(mcap_path: str) -> str:
    """Where `--ulog` without a path puts the ULog: next to the MCAP log, same name, suffix .ulg."""
    return str(Path(mcap_path).with_suffix(".ulg"))


class UlogSink:
    """An extra sink of DirectMcapRecorder (on_sample, on_path, on_event, on_mavlink, flush, close)."""

    def __init__(self, path: str, run_config: dict[str, str], home_lla: tuple[float, float, float],
                 sample_rate_hz: float) -> None:
        self.path = str(path)
        Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        cfg = dict(run_config)
        info = {"ver_sw": str(cfg.get("version", "")), "sys_toolchain": "coastal-sitl",
                "mission": str(cfg.get("mission", "")), "wind": str(cfg.get("wind", "")),
                "controller": str(cfg.get("controller", "")), "seed": str(cfg.get("seed", ""))}
        params = params_from_run_config(cfg) if "params" in cfg else {}
        self._x = Px4UlogExporter(self._file, params, info, home_lla, sample_rate_hz)
        self._closed = False

    def on_sample(self, s: Any, t_ns: int) -> None:
        self._x.sample(s)

    def on_path(self, poses: list) -> None:
        pass

    def on_geometry(self, geometry: dict) -> None:
        pass

    def on_event(self, t_s: float, level: str, text: str) -> None:
        self._x.event(t_s, level, text)

    def on_mavlink(self, t_s: float, direction: str, name: str, data: dict) -> None:
        if direction == "out" and name == "BATTERY_STATUS":
            self._x.battery_from_mavlink(t_s, data)

    def flush(self) -> None:
        if not self._closed:
            self._file.flush()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._x.close()
            self._file.close()


def run_config_dict(meta: dict[str, str]) -> dict[str, Any]:
    """run_config with its JSON-encoded keys decoded (params stays usable either way)."""
    out: dict[str, Any] = dict(meta)
    for key in json.loads(meta.get("log_json_keys", "[]")):
        try:
            out[key] = json.loads(meta[key])
        except (KeyError, ValueError):
            pass
    return out
