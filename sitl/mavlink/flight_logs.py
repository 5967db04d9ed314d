"""The vehicle's flight logs: log download (LOG_* messages, PX4's mavlink_log_handler) and the FTP folder.

The logs are the files of the vehicle's log directory (where `--log` writes its MCAP, and the ULog files
beside it): `*.mcap` and `*.ulg`, oldest first, numbered from 0 in that order.
LOG_REQUEST_LIST (start, end) -> one LOG_ENTRY per log in [start, end] (id, num_logs, last_log_num, time_utc
= the file's modification time, size); no logs -> one LOG_ENTRY with num_logs 0 (PX4: clients would time
out otherwise). LOG_REQUEST_DATA (id, ofs, count) -> LOG_DATA packets of up to 90 bytes from ofs until count
bytes or the end, paced per tick; a request past the end gets one LOG_DATA with count 0. LOG_REQUEST_END
stops a transfer; LOG_ERASE removes the logs except the one being written.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from sitl.mavlink.links import mavlink

M = mavlink
LOG_SUFFIXES = (".mcap", ".ulg")
DATA_LEN = 90
DATA_PER_TICK = 48


def log_dir_of(server) -> Path | None:
    path = getattr(server.recorder, "path", None) if server.recorder is not None else None
    return Path(path).resolve().parent if path else None


def list_logs(directory: Path | None) -> list[Path]:
    if directory is None or not directory.is_dir():
        return []
    files = [f for f in directory.iterdir() if f.is_file() and f.suffix in LOG_SUFFIXES]
    return sorted(files, key=lambda f: (f.stat().st_mtime, f.name))


class LogService:
    def __init__(self, server) -> None:
        self.s = server
        self.transfer: dict | None = None
        for t in ("LOG_REQUEST_LIST", "LOG_REQUEST_DATA", "LOG_ERASE", "LOG_REQUEST_END"):
            server.register(t, self.handle)
        server.register_tick(self.tick)

    def directory(self) -> Path | None:
        return log_dir_of(self.s)

    def logs(self) -> list[Path]:
        return list_logs(self.directory())

    def handle(self, link, msg) -> None:
        if not self.s.for_me(msg):
            return
        t = msg.get_type()
        if t == "LOG_REQUEST_LIST":
            self._list(link, int(msg.start), int(msg.end))
        elif t == "LOG_REQUEST_DATA":
            self._data(link, int(msg.id), int(msg.ofs), int(msg.count))
        elif t == "LOG_REQUEST_END":
            self._stop()
        elif t == "LOG_ERASE":
            self._stop()
            current = getattr(self.s.recorder, "path", None)
            for f in self.logs():
                if current is None or f != Path(current).resolve():
                    with contextlib.suppress(OSError):
                        f.unlink()

    def _list(self, link, start: int, end: int) -> None:
        logs = self.logs()
        n = len(logs)
        if n == 0:
            self.s.send(link, M.MAVLink_log_entry_message(0, 0, 0, 0, 0))
            return
        for i in range(max(start, 0), min(end, n - 1) + 1):
            st = logs[i].stat()
            self.s.send(link, M.MAVLink_log_entry_message(i, n, n - 1, int(st.st_mtime), st.st_size))

    def _stop(self) -> None:
        if self.transfer is not None:
            self.transfer["fh"].close()
        self.transfer = None

    def _data(self, link, log_id: int, ofs: int, count: int) -> None:
        self._stop()
        logs = self.logs()
        if not 0 <= log_id < len(logs):
            self.s.send(link, M.MAVLink_log_data_message(log_id, ofs, 0, [0] * DATA_LEN))
            return
        size = logs[log_id].stat().st_size
        if ofs >= size:
            self.s.send(link, M.MAVLink_log_data_message(log_id, ofs, 0, [0] * DATA_LEN))
            return
        end = size if count >= size - ofs else ofs + count
        self.transfer = {"fh": open(logs[log_id], "rb"), "id": log_id, "ofs": ofs, "end": end,  # noqa: SIM115
                         "link": link}

    def tick(self, now: float) -> None:
        tr = self.transfer
        if tr is None:
            return
        fh = tr["fh"]
        for _ in range(DATA_PER_TICK):
            n = min(DATA_LEN, tr["end"] - tr["ofs"])
            if n <= 0:
                self._stop()
                return
            fh.seek(tr["ofs"])
            data = fh.read(n)
            if not data:
                self._stop()
                return
            self.s.send(tr["link"], M.MAVLink_log_data_message(tr["id"], tr["ofs"], len(data),
                                                               list(data.ljust(DATA_LEN, b"\0"))))
            tr["ofs"] += len(data)
