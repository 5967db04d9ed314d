"""MCAP flight log: the entry point the flight loop and scripts use.

The parts, one job each (see docs/logging.md):

- logformat/schema.py: every topic, field, unit and encoding (the one schema, shared with the ground side);
- sitl/logs/encode.py: JSON/protobuf encoding derived from it;
- sitl/logs/writer.py: DirectMcapRecorder, the writer in this process (foxglove-sdk's MCAP writer);
- sitl/logs/process.py: ProcessRecorder, the same in a child process fed through a pipe (the default);
- sitl/logs/live.py: the live Foxglove WebSocket server and 3D scene;
- sitl/log_tools.py: `sitl log recover|info|ulog|tlog`.
"""

from __future__ import annotations

from typing import Any

from sitl.logs.encode import dumps, file_descriptor_set, metadata_strings
from sitl.logs.process import ProcessRecorder
from sitl.logs.writer import DirectMcapRecorder

__all__ = ["DirectMcapRecorder", "McapRecorder", "ProcessRecorder", "dumps", "file_descriptor_set",
           "metadata_strings"]


def McapRecorder(path: str | None, metadata: dict, home_lla: tuple[float, float, float],  # noqa: N802
                 start_epoch_ns: int | None = None, *, writer: str = "process",
                 **options: Any) -> ProcessRecorder | DirectMcapRecorder:
    """A SampleSink writing the flight to an MCAP file Foxglove opens as it is.

    ``writer="process"`` (default): encoding and writing in a child process (:class:`ProcessRecorder`);
    ``writer="direct"``: in this process (:class:`DirectMcapRecorder`). ``process``: a writer process started
    earlier (:class:`sitl.logs.process.WriterProcess`), taken over or, direct, ended. Both have on_sample, on_event,
    reference_path, mavlink, flush, start_live and close(summary).
    """
    process = options.pop("process", None)  # a WriterProcess started earlier (sitl.logs.process)
    if writer == "process":
        return ProcessRecorder(path, metadata, home_lla, start_epoch_ns, process=process, **options)
    if process is not None:
        process.discard()
    if writer == "direct":
        return DirectMcapRecorder(path, metadata, home_lla, start_epoch_ns, **options)
    raise ValueError(f"writer must be 'process' or 'direct', not {writer!r}")


def add_log_subparser(subparsers: Any) -> Any:
    """`sitl log ...` lives in sitl.log_tools; re-exported here for the CLI's plug-in table."""
    from sitl.log_tools import add_log_subparser as add

    return add(subparsers)


def run_log_command(args: Any) -> int:
    from sitl.log_tools import run_log_command as run

    return run(args)
