"""A campaign's output directory: DIR/runs.jsonl as the flights arrive, DIR/campaign.json at the end.

runs.jsonl: line 1 is `{"campaign": IDENTITY}` (what makes two campaigns the same: the plan's and a wind
file's content hashes, wind, controller, sensors, parameters, step), then one record per flight in the order
they arrive (`{"seed": s, "metrics": {...}}` or `{"seed": s, "error": {"type", "message"}}`), each line
flushed to disk when its batch returns. A campaign killed at any point leaves at most one partial last line;
`--resume` drops it, refuses a directory that holds another campaign (naming the field that differs), and
flies only the seeds without a record, so the resumed campaign.json equals an uninterrupted one (less the
wall-clock fields, campaign_batch.WALL_FIELDS). A record of a lost worker (`"type": "WorkerLost"`) is flown
again on resume; a flight that raised is a property of its inputs and stays recorded.

campaign.json = {"runs": [metrics, ... by seed], "failed": [{"seed", "type", "message"}, ...],
"aggregate": {...}} for the seeds the command asked for (contracts.md: "runs" and "aggregate" as before).
"""

from __future__ import annotations

import hashlib
import json
import os
import statistics
from pathlib import Path

from sitl.campaign_batch import FlightSpec

FORMAT = 1
RUNS_FILE = "runs.jsonl"
SUMMARY_FILE = "campaign.json"
LOST = "WorkerLost"  # the error type of a flight whose worker died twice (see campaign.py)


class StoreError(ValueError):
    """A directory that cannot be resumed (one line, naming the file and what is wrong)."""


def _sha256(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def identity(spec: FlightSpec) -> dict:
    ident = {"format": FORMAT, "plan": Path(spec.plan).name, "plan_sha256": _sha256(spec.plan),
             "wind": spec.wind if not Path(spec.wind).is_file() else Path(spec.wind).name,
             "controller": spec.controller, "sensors": spec.sensors, "dt_s": spec.dt_s,
             "params": {k: spec.params[k] for k in sorted(spec.params)}}
    if Path(spec.wind).is_file():
        ident["wind_sha256"] = _sha256(spec.wind)
    return ident


class CampaignStore:
    def __init__(self, out_dir: str | Path | None) -> None:
        """out_dir None: records kept in memory only (the Python API without an output directory)."""
        self.dir = Path(out_dir) if out_dir is not None else None
        self.runs_path = self.dir / RUNS_FILE if self.dir is not None else None
        self.records: dict[int, dict] = {}

    # ------------------------------------------------------------------ opening
    def start(self, ident: dict) -> None:
        """A new campaign: runs.jsonl restarted with its identity line."""
        self.records = {}
        if self.dir is None:
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        with open(self.runs_path, "w", encoding="utf-8") as f:
            f.write(json.dumps({"campaign": ident}) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def resume(self, ident: dict) -> None:
        """Load the records of the same campaign, dropping a partial last line; refuse anything else."""
        if self.runs_path is None:
            raise StoreError("resuming needs an output directory")
        if not self.runs_path.is_file():
            raise StoreError(f"{self.runs_path}: no campaign to resume (run without --resume first)")
        raw = self.runs_path.read_bytes()
        lines = raw.split(b"\n")
        keep = len(raw) if raw.endswith(b"\n") else len(raw) - len(lines[-1])
        complete = lines[:-1]  # the last element is b"" or a partial line cut by a kill
        if not complete:
            raise StoreError(f"{self.runs_path}: empty, no campaign identity line")
        try:
            head = json.loads(complete[0])
            old = head["campaign"]
        except (ValueError, KeyError, TypeError):
            raise StoreError(f"{self.runs_path}: line 1 is not a campaign identity line") from None
        if not isinstance(old, dict):
            raise StoreError(f"{self.runs_path}: line 1 is not a campaign identity line")
        for key in sorted(set(old) | set(ident)):
            if old.get(key) != ident.get(key):
                raise StoreError(f"{self.runs_path}: another campaign ({key} {old.get(key)!r} there, "
                                 f"{ident.get(key)!r} asked)")
        records: dict[int, dict] = {}
        for n, line in enumerate(complete[1:], start=2):
            try:
                rec = json.loads(line)
                seed = int(rec["seed"])
                ok = isinstance(rec.get("metrics"), dict) or isinstance(rec.get("error"), dict)
            except (ValueError, KeyError, TypeError):
                ok = False
            if not ok:
                raise StoreError(f"{self.runs_path}: line {n} is not a flight record")
            records[seed] = rec
        if keep != len(raw):
            with open(self.runs_path, "r+b") as f:  # drop the partial line before appending
                f.truncate(keep)
        self.records = {s: r for s, r in records.items() if r.get("error", {}).get("type") != LOST}

    # ------------------------------------------------------------------ writing
    def pending(self, seeds: list[int]) -> list[int]:
        return [s for s in seeds if s not in self.records]

    def append(self, records: list[dict]) -> None:
        if self.runs_path is None:
            for rec in records:
                self.records[int(rec["seed"])] = rec
            return
        with open(self.runs_path, "a", encoding="utf-8") as f:
            for rec in records:
                f.write(json.dumps(rec) + "\n")
            f.flush()
            os.fsync(f.fileno())
        for rec in records:
            self.records[int(rec["seed"])] = rec

    def summary(self, seeds: list[int]) -> dict:
        runs = [self.records[s]["metrics"] for s in seeds if s in self.records and "metrics" in self.records[s]]
        failed = [{"seed": s, **self.records[s]["error"]} for s in seeds
                  if s in self.records and "error" in self.records[s]]
        agg = aggregate(runs)
        agg["failed"] = len(failed)
        return {"runs": runs, "failed": failed, "aggregate": agg}

    def write_summary(self, seeds: list[int]) -> dict:
        result = self.summary(seeds)
        if self.dir is None:
            return result
        tmp = self.dir / (SUMMARY_FILE + ".tmp")
        tmp.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
        os.replace(tmp, self.dir / SUMMARY_FILE)
        return result


def aggregate(runs: list[dict]) -> dict:
    def col(key_path):
        vals = []
        for r in runs:
            v = r
            for k in key_path:
                v = v[k] if v is not None else None
            if v is not None:
                vals.append(v)
        return vals

    out: dict = {"runs": len(runs), "landed": sum(1 for r in runs if r["landed"])}
    rms = col(("deviation_m", "rms_3d"))
    if rms:
        out["rms_3d"] = {"mean": statistics.fmean(rms), "median": statistics.median(rms), "max": max(rms),
                         "stdev": statistics.stdev(rms) if len(rms) > 1 else 0.0}
    for i, axis in enumerate("xyz"):
        v = [r["deviation_m"]["max_abs"][i] for r in runs if r["deviation_m"]["max_abs"][i] is not None]
        if v:
            out[f"max_abs_{axis}"] = {"median": statistics.median(v), "max": max(v)}
    rec = col(("recovery_time_s",))
    out["recovery_time_s"] = {"median": statistics.median(rec), "max": max(rec)} if rec else None
    return out
