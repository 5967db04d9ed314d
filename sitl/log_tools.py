"""Flight-log tools: `sitl log recover` (rebuild a complete MCAP from a truncated one), `sitl log info`,
and a synthetic FlightSample stream for tests and benchmarks.

A log whose writer was killed (SIGKILL, power cut of the process) has no summary section and ends in a
partial chunk. Every chunk before that one is intact: it is read here with the mcap library's stream reader,
record by record, stopping at the first record that cannot be read, and written again with a summary so
Foxglove and indexed readers open it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from mcap.records import Attachment, Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from sitl.sample import SAMPLE_RATE_HZ, FlightSample


class LogError(Exception):
    """A log cannot be read at all (missing, not MCAP); the message is one line for the user."""


@dataclass
class TolerantRead:
    """What a tolerant pass over an MCAP file found."""

    complete: bool = False  # footer reached
    stop_reason: str | None = None  # why reading stopped early
    bad_chunks: int = 0
    records: int = 0
    extra: dict = field(default_factory=dict)


def iter_records(path: str, state: TolerantRead) -> Iterator[Any]:
    """Records of an MCAP file in file order (chunks opened), stopping quietly at the first unreadable one.

    Raises LogError if the file is missing or is not MCAP at all.
    """
    if not os.path.isfile(path):
        raise LogError(f"{path}: no such file")
    with open(path, "rb") as f:
        if f.read(8) != b"\x89MCAP0\r\n":
            raise LogError(f"{path}: not an MCAP file (bad magic)")
        f.seek(0)
        it = StreamReader(f, emit_chunks=True, record_size_limit=1 << 31).records
        while True:
            try:
                rec = next(it)
            except StopIteration:
                break
            except Exception as exc:  # truncated or corrupt tail: keep what came before
                state.stop_reason = f"{type(exc).__name__}: {exc}".strip().rstrip(":")
                break
            state.records += 1
            if isinstance(rec, Chunk):
                try:
                    inner = breakup_chunk(rec, validate_crc=True)
                except Exception:
                    state.bad_chunks += 1
                    continue
                yield from inner
            else:
                if isinstance(rec, Footer):
                    state.complete = True
                yield rec


def recover_log(src: str, dst: str) -> dict:
    """Copy every readable record of ``src`` into a complete, indexed MCAP file ``dst``.

    Returns stats: messages (total), topics {topic: count}, start_ns/end_ns (log times), start_s/end_s
    (sim seconds, from run_config's log_start_epoch_ns when present), complete (src had its footer),
    stop_reason, bad_chunks, metadata (names), attachments (names).
    """
    state = TolerantRead()
    if os.path.abspath(src) == os.path.abspath(dst):
        raise LogError(f"{dst}: output must differ from the input")
    records = iter_records(src, state)
    first = next(records, None)  # raises LogError before dst is created
    topics: dict[str, int] = {}
    metadata_names: list[str] = []
    attachment_names: list[str] = []
    t_min: int | None = None
    t_max = 0
    epoch_ns: int | None = None
    with open(dst, "wb") as out:
        w = Writer(out, chunk_size=256 * 1024, compression=CompressionType.ZSTD)
        w.start(profile="", library="coastal-sitl log recover")
        schema_map: dict[int, int] = {}
        channel_map: dict[int, int] = {}
        channel_topic: dict[int, str] = {}
        pending: dict[int, Channel] = {}

        def add_channel(ch: Channel) -> None:
            sid = schema_map.get(ch.schema_id, 0) if ch.schema_id else 0
            channel_map[ch.id] = w.register_channel(ch.topic, ch.message_encoding, sid, dict(ch.metadata))
            channel_topic[ch.id] = ch.topic

        def handle(rec: Any) -> None:
            nonlocal t_min, t_max, epoch_ns
            if isinstance(rec, Schema):
                if rec.id not in schema_map:
                    schema_map[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
                    for cid, ch in list(pending.items()):
                        if ch.schema_id == rec.id:
                            add_channel(pending.pop(cid))
            elif isinstance(rec, Channel):
                if rec.id not in channel_map:
                    if rec.schema_id and rec.schema_id not in schema_map:
                        pending[rec.id] = rec
                    else:
                        add_channel(rec)
            elif isinstance(rec, Message):
                cid = channel_map.get(rec.channel_id)
                if cid is None:
                    return
                w.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
                topic = channel_topic[rec.channel_id]
                topics[topic] = topics.get(topic, 0) + 1
                t_min = rec.log_time if t_min is None else min(t_min, rec.log_time)
                t_max = max(t_max, rec.log_time)
            elif isinstance(rec, Metadata):
                w.flush()
                w.add_metadata(rec.name, dict(rec.metadata))
                metadata_names.append(rec.name)
                if rec.name == "run_config" and "log_start_epoch_ns" in rec.metadata:
                    try:
                        epoch_ns = int(rec.metadata["log_start_epoch_ns"])
                    except ValueError:
                        pass
            elif isinstance(rec, Attachment):
                w.flush()
                w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
                attachment_names.append(rec.name)

        if first is not None:
            handle(first)
        for rec in records:
            handle(rec)
        if not state.complete:
            w.flush()
            w.add_metadata("recovery", {"source": os.path.basename(src),
                                        "stop_reason": state.stop_reason or "end of file before footer"})
        w.finish()
    stats: dict[str, Any] = {
        "source": src, "output": dst, "complete": state.complete, "stop_reason": state.stop_reason,
        "bad_chunks": state.bad_chunks, "messages": sum(topics.values()),
        "topics": dict(sorted(topics.items())),
        "start_ns": t_min, "end_ns": t_max if t_min is not None else None,
        "start_s": None, "end_s": None, "metadata": metadata_names, "attachments": attachment_names,
    }
    if epoch_ns is not None and t_min is not None:
        stats["start_s"] = (t_min - epoch_ns) / 1e9
        stats["end_s"] = (t_max - epoch_ns) / 1e9
    return stats


def log_info(path: str) -> dict:
    """Topics, counts and time range of a log, read the tolerant way (works on truncated logs too)."""
    state = TolerantRead()
    topics: dict[int, str] = {}
    counts: dict[str, int] = {}
    schemas: dict[int, str] = {}
    topic_schema: dict[str, str] = {}
    t_min: int | None = None
    t_max = 0
    meta: list[str] = []
    for rec in iter_records(path, state):
        if isinstance(rec, Schema):
            schemas[rec.id] = rec.name
        elif isinstance(rec, Channel):
            topics[rec.id] = rec.topic
            topic_schema[rec.topic] = schemas.get(rec.schema_id, "")
        elif isinstance(rec, Message):
            topic = topics.get(rec.channel_id, f"#{rec.channel_id}")
            counts[topic] = counts.get(topic, 0) + 1
            t_min = rec.log_time if t_min is None else min(t_min, rec.log_time)
            t_max = max(t_max, rec.log_time)
        elif isinstance(rec, Metadata):
            meta.append(rec.name)
    return {"path": path, "complete": state.complete, "stop_reason": state.stop_reason,
            "topics": {t: {"schema": topic_schema.get(t, ""), "messages": n}
                       for t, n in sorted(counts.items())},
            "start_ns": t_min, "end_ns": t_max if t_min is not None else None, "metadata": meta}


# ------------------------------------------------------------------------------------------------ CLI
def add_log_subparser(subparsers: Any) -> argparse.ArgumentParser:
    """Register `log recover SRC DST` and `log info LOG` under the given subparsers (`sitl log ...`)."""
    p = subparsers.add_parser("log", help="flight-log tools (recover a truncated MCAP, show its contents)")
    sub = p.add_subparsers(dest="log_command", metavar="{recover,info}")
    sub.required = True
    r = sub.add_parser("recover", help="rebuild a complete MCAP from one whose writer was killed")
    r.add_argument("src", metavar="BROKEN.mcap")
    r.add_argument("dst", metavar="FIXED.mcap")
    r.add_argument("--json", action="store_true", help="print the stats as JSON")
    i = sub.add_parser("info", help="topics, message counts and time range of a log")
    i.add_argument("log", metavar="LOG.mcap")
    i.add_argument("--json", action="store_true", help="print as JSON")
    p.set_defaults(func=run_log_command)
    return p


def run_log_command(args: argparse.Namespace) -> int:
    """Run `sitl log ...`; returns the exit code (0 ok, 2 bad input)."""
    cmd = getattr(args, "log_command", None)
    try:
        if cmd == "recover":
            stats = recover_log(args.src, args.dst)
            if args.json:
                print(json.dumps(stats, indent=2))
            else:
                span = ""
                if stats["start_s"] is not None:
                    span = f", sim time {stats['start_s']:.2f} .. {stats['end_s']:.2f} s"
                state = "complete input" if stats["complete"] else "truncated input"
                print(f"recovered {stats['messages']} messages on {len(stats['topics'])} topics "
                      f"({state}{span}) -> {args.dst}")
                for topic, n in stats["topics"].items():
                    print(f"  {topic}: {n}")
            return 0
        if cmd == "info":
            info = log_info(args.log)
            if args.json:
                print(json.dumps(info, indent=2))
            else:
                dur = 0.0 if info["start_ns"] is None else (info["end_ns"] - info["start_ns"]) / 1e9
                print(f"{args.log}: {'complete' if info['complete'] else 'truncated (no summary)'}, "
                      f"{dur:.2f} s, metadata {', '.join(info['metadata']) or '-'}")
                for topic, d in info["topics"].items():
                    print(f"  {topic} [{d['schema']}]: {d['messages']}")
            return 0
    except LogError as exc:
        print(f"sitl log {cmd}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"sitl log {cmd}: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print("sitl log: error: expected a command: recover or info", file=sys.stderr)
    return 2


# ------------------------------------------------------------------------------------- synthetic data
def synthetic_samples(duration_s: float = 10.0, seed: int = 0) -> Iterator[FlightSample]:
    """A plausible FlightSample stream at the sample rate (take-off, cruise, landing thirds), for tests and
    benchmarks of the logging path. Not physics: positions follow smooth curves plus seeded noise."""
    import numpy as np

    rng = np.random.default_rng(seed)
    n = int(round(duration_s * SAMPLE_RATE_HZ))
    hover = 676.0
    for i in range(n):
        t = i / SAMPLE_RATE_HZ
        frac = t / duration_s if duration_s > 0 else 0.0
        stage = "takeoff" if frac < 1 / 3 else ("cruise" if frac < 2 / 3 else "landing")
        ref = (4.0 * frac, 2.0 * math.sin(math.pi * frac), 5.0 * math.sin(math.pi * min(1.0, 1.5 * frac)))
        e = rng.normal(0.0, 0.02, 12).tolist()  # plain floats, like the flight loop's
        pos = (ref[0] + e[0], ref[1] + e[1], ref[2] + e[2])
        yaw = 0.3 * frac
        roll, pitch = float(e[3]), float(e[4])
        cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
        cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
        cr, sr = math.cos(roll / 2), math.sin(roll / 2)
        quat = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                cr * cp * sy - sr * sp * cy)
        rot = tuple(hover + float(v) * 50.0 for v in e[8:12])
        yield FlightSample(
            t_s=t, pos_m=pos, vel_mps=(float(e[5]), float(e[6]), float(e[7])), quat=quat,
            euler_rad=(roll, pitch, yaw), omega_radps=(float(e[5]), float(e[6]), 0.01),
            lla=(-2.2 + pos[1] / 111_320.0, -80.9 + pos[0] / 111_000.0, 10.0 + pos[2]), on_ground=i == 0,
            ref_pos_m=ref, ref_vel_mps=(0.4, 0.0, 0.0), ref_acc_mps2=(0.0, 0.0, 0.0), ref_yaw_rad=yaw,
            att_sp_rad=(0.0, 0.0, yaw), stage=stage, leg={"takeoff": 0, "cruise": 2, "landing": 4}[stage],
            heading_rad=0.25, wind_mps=(1.0 + float(e[0]), 0.5, 0.0), wind_force_n=(0.1, 0.025, 0.0),
            u=(14.7 + float(e[1]), 0.01 * float(e[2]), 0.01 * float(e[3]), 0.001 * float(e[4])),
            rotor_radps=rot, rotor_cmd_radps=rot, armed=True, mode="AUTO.MISSION", in_mission=i > 0,
            internals={"gains": {"kp_z": 6.0 + float(e[5])}, "solve_ms": abs(float(e[6])), "fallback": False},
            # realistic sensing: an estimate near the truth and raw sensor samples (the /estimate, /sensors topics)
            est_pos_m=(pos[0] + e[9], pos[1] + e[10], pos[2] + e[11]), est_vel_mps=(float(e[5]), float(e[6]), 0.0),
            est_quat=quat, est_euler_rad=(roll, pitch, yaw), est_flags=1023, imu_t_s=t,
            imu_gyro_radps=(float(e[5]), float(e[6]), 0.01), imu_accel_mps2=(e[7], e[8], 9.81 + e[9]),
            gps_t_s=t - (t % 0.125), gps_lla=(-2.2 + pos[1] / 111_320.0, -80.9 + pos[0] / 111_000.0, 10.0 + pos[2]),
            gps_vel_mps=(0.4 + e[10], e[11], 0.0), gps_eph_m=0.43, gps_epv_m=0.46, gps_satellites=14, gps_fix=3,
            baro_t_s=t - (t % 0.05), baro_pa=101200.0 - 12.0 * pos[2], baro_temp_c=15.0,
            mag_t_s=t - (t % 0.02), mag_gauss=(0.26, -0.01, -0.08),
        )
