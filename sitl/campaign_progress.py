"""Progress of `sitl campaign` on stderr: a rich progress bar on a terminal, else one plain line per batch.

Counts flights (done, failed) and the campaign's throughput so far in simulated seconds per wall second.
Nothing here touches stdout: the summary line and campaign.json stay the command's output.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class CampaignProgress:
    def __init__(self, total: int, already: int = 0, stream: TextIO | None = None, tty: bool | None = None) -> None:
        self.stream = stream or sys.stderr
        self.total = total
        self.done = already
        self.failed = 0
        self.sim_s = 0.0
        self.t0 = time.perf_counter()
        self._bar = None
        if tty if tty is not None else getattr(self.stream, "isatty", lambda: False)():
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._bar = Progress(TextColumn("campaign"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("{task.fields[note]}"), TimeRemainingColumn(),
                                 console=Console(file=self.stream), transient=False)
            self._task = self._bar.add_task("flights", total=total, completed=already, note="")
            self._bar.start()
        elif already:
            self._line(f"campaign: resuming, {already}/{total} flights already recorded")

    def _line(self, text: str) -> None:
        print(text, file=self.stream, flush=True)

    def rate(self) -> float:
        wall = time.perf_counter() - self.t0
        return self.sim_s / wall if wall > 0 else 0.0

    def batch(self, records: list[dict]) -> None:
        self.done += len(records)
        bad = [r for r in records if "error" in r]
        self.failed += len(bad)
        self.sim_s += sum(r["metrics"].get("sim_time_s", 0.0) for r in records if "metrics" in r)
        seeds = [r["seed"] for r in records]
        note = f"{self.failed} failed, {self.rate():.1f} sim-s/s"
        if self._bar is not None:
            self._bar.update(self._task, completed=self.done, note=note)
        else:
            span = f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {min(seeds)}-{max(seeds)}"
            self._line(f"campaign: {self.done}/{self.total} flights ({span} done), {note}")
        for r in bad:
            msg = f"campaign: seed {r['seed']} failed: {r['error']['type']}: {r['error']['message']}"
            if self._bar is not None:
                self._bar.console.print(msg, markup=False, highlight=False)
            else:
                self._line(msg)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
