"""CPU time of a running process and of its children, read from /proc (Linux), for the benchmarks that measure
a vehicle process and its log writer (bench_foxglove.py, bench_vehicle_cpu.py)."""

from __future__ import annotations

import os
from pathlib import Path

TICKS = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    """utime + stime of one process (0 once it is gone)."""
    try:
        st = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(st[11]) + int(st[12])) / TICKS  # fields 14 and 15 of stat


def children(pid: int) -> list[int]:
    """The process's children, whichever of its threads started them."""
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def tree_cpu_s(pid: int) -> float:
    """The process's CPU and its children's, while they run."""
    return cpu_s(pid) + sum(cpu_s(c) for c in children(pid))
