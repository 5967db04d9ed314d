"""Shared by the campaign tests: a short plan (take-off to 3 m, one waypoint, land: ~10 s of sim time)."""

from __future__ import annotations

import copy
import json
from pathlib import Path

PAPER = Path(__file__).resolve().parent.parent / "missions" / "paper_table1.plan"


def write_short_plan(path: Path) -> Path:
    """The paper plan's take-off, first waypoint and landing, at 3 m."""
    data = json.loads(PAPER.read_text())
    items = data["mission"]["items"]
    take = next(copy.deepcopy(it) for it in items if it["command"] == 22)
    wp = next(copy.deepcopy(it) for it in items if it["command"] == 16)
    land = next(copy.deepcopy(it) for it in items if it["command"] == 21)
    for it in (take, wp):
        it["params"][6] = 3
        it["Altitude"] = 3
    land["params"][4:6] = wp["params"][4:6]
    for i, it in enumerate((take, wp, land), start=1):
        it["doJumpId"] = i
    data["mission"]["items"] = [take, wp, land]
    path.write_text(json.dumps(data), encoding="utf-8")
    return path
