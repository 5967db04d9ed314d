"""`gcs record OUT.mcap`: log what the ground station receives, as an MCAP file.

Topics
- /gcs/location: foxglove.LocationFix (protobuf; schema = its FileDescriptorSet), one per MAVSDK position
  update (GLOBAL_POSITION_INT): latitude, longitude, altitude AMSL.
- /mavlink/in/NAME: every MAVLink message received, its fields as JSON (schema "mavlink.NAME", jsonschema).

Raw MAVLink comes from MAVSDK's mavlink_direct plugin (subscribe to all messages; fields arrive as JSON with
the MAVLink field names), so the recorder shares the one MAVSDK connection: no second socket, and it can
run beside nothing else on the same udpin port. Times: log_time and publish_time are the ground station's
wall clock at receipt (ns since the Unix epoch), not the vehicle's simulation time.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import time
from pathlib import Path
from typing import Any

from gcs_scripts.errors import EXIT_INPUT, GcsError
from gcs_scripts.link import Link
from logformat.protobuf import file_descriptor_set


class GroundRecorder:
    """An MCAP writer for the two kinds of ground topics; small chunks so an interrupted file keeps most data."""

    def __init__(self, path: str, url: str, tlog: str | None = None) -> None:
        from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
        from mcap.writer import CompressionType, Writer

        self._LocationFix = LocationFix
        try:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            self._file = open(path, "wb")  # noqa: SIM115 (closed in close())
        except OSError as exc:
            raise GcsError(f"{path}: cannot write: {exc.strerror}", EXIT_INPUT) from None
        self.path = path
        self._w = Writer(self._file, chunk_size=64 * 1024, compression=CompressionType.ZSTD)
        self._w.start(profile="", library="coastal-sitl gcs record")
        sid = self._w.register_schema("foxglove.LocationFix", "protobuf", file_descriptor_set(LocationFix))
        self._fix_ch = self._w.register_channel("/gcs/location", "protobuf", sid)
        self._mav_ch: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self._seq = 0
        self._w.add_metadata("gcs_record", {"url": url, "started_unix_ns": str(time.time_ns()),
                                            "source": "MAVSDK telemetry + mavlink_direct"})
        self.tlog = None
        if tlog:
            from gcs_scripts.tlog import TlogWriter

            try:
                self.tlog = TlogWriter(tlog)
            except OSError as exc:
                raise GcsError(f"{tlog}: cannot write: {exc.strerror}", EXIT_INPUT) from None

    def location(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> None:
        now = time.time_ns()
        msg = self._LocationFix()
        msg.timestamp.FromNanoseconds(now)
        msg.frame_id = "gcs"
        msg.latitude, msg.longitude, msg.altitude = float(lat_deg), float(lon_deg), float(alt_amsl_m)
        msg.position_covariance_type = self._LocationFix.PositionCovarianceType.UNKNOWN
        self._add(self._fix_ch, "/gcs/location", msg.SerializeToString(), now)

    def mavlink(self, name: str, fields_json: str, sysid: int = 1, compid: int = 1) -> None:
        """One received message: JSON on /mavlink/in/NAME, and (with --tlog) its MAVLink frame, re-encoded
        from the fields (MAVSDK delivers decoded messages), with the same timestamp."""
        if not name:
            return
        now = time.time_ns()
        ch = self._mav_ch.get(name)
        if ch is None:
            schema = json.dumps({"title": f"mavlink.{name}", "type": "object"}).encode()
            sid = self._w.register_schema(f"mavlink.{name}", "jsonschema", schema)
            ch = self._mav_ch[name] = self._w.register_channel(f"/mavlink/in/{name}", "json", sid)
        try:
            data = json.dumps(json.loads(fields_json or "{}"), allow_nan=False).encode()
        except ValueError:
            data = _nan_safe(fields_json)
        self._add(ch, f"/mavlink/in/{name}", data, now)
        if self.tlog is not None:
            self.tlog.message(now // 1000, name, json.loads(data), sysid, compid)

    def _add(self, ch: int, topic: str, data: bytes, now: int) -> None:
        self._seq += 1
        self._w.add_message(ch, log_time=now, data=data, publish_time=now, sequence=self._seq)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._w.finish()
        self._file.close()
        if self.tlog is not None:
            self.tlog.close()


def _nan_safe(fields_json: str) -> bytes:
    """JSON with NaN/Infinity turned into null (JSON has no NaN; libmav may write it)."""

    def clean(v: Any) -> Any:
        if isinstance(v, float) and (v != v or v in (float("inf"), float("-inf"))):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list):
            return [clean(x) for x in v]
        return v

    try:
        return json.dumps(clean(json.loads(fields_json)), allow_nan=False).encode()
    except ValueError:
        return json.dumps({"_unparsed": fields_json}).encode()


async def record(link: Link, out: str, duration_s: float | None, quiet: bool = False,
                 tlog: str | None = None) -> int:
    rec = GroundRecorder(out, link.url, tlog)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)

    async def positions() -> None:
        async for p in link.telemetry.subscribe_position():
            rec.location(p.latitude_deg, p.longitude_deg, p.absolute_altitude_m)

    async def raw() -> None:
        async for m in link.mavlink_direct.subscribe_message(""):
            rec.mavlink(m.message_name, m.fields_json, m.system_id, m.component_id)

    tasks = [asyncio.create_task(positions()), asyncio.create_task(raw())]
    t0 = time.monotonic()
    try:
        if duration_s is None:
            await stop.wait()
        else:
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(stop.wait(), duration_s)
    finally:
        for t in tasks:
            t.cancel()
        for t in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t
        rec.close()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.remove_signal_handler(sig)
    if not quiet:
        n_mav = sum(v for k, v in rec.counts.items() if k.startswith("/mavlink/"))
        kinds = len([k for k in rec.counts if k.startswith("/mavlink/")])
        print(f"recorded {time.monotonic() - t0:.1f} s to {out}: {rec.counts.get('/gcs/location', 0)} locations, "
              f"{n_mav} MAVLink messages of {kinds} kinds")
        if rec.tlog is not None:
            lost = f" ({sum(rec.tlog.failed.values())} not encodable: {sorted(rec.tlog.failed)})" \
                if rec.tlog.failed else ""
            print(f"tlog {tlog}: {rec.tlog.count} frames{lost}")
    return 0
