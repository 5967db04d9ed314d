"""`sitl campaign` on the local engine: batches in worker processes equal the same flights flown here (a
flight is a pure function), runs.jsonl is the record, and bad input is one line."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from campaign_helpers import write_short_plan

from sitl.campaign import fly_one, split_batches
from sitl.campaign_batch import FlightSpec, deterministic_view
from sitl.campaign_store import CampaignStore, identity


def campaign(*args: str, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sitl.cli", "campaign", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.slow
def test_campaign_runs_match_local_flights(tmp_path):
    plan = write_short_plan(tmp_path / "short.plan")
    out = tmp_path / "out"
    r = campaign(str(plan), "--wind", "table3", "--controller", "pid", "--runs", "3", "--workers", "2",
                 "--batch-size", "2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    data = json.loads((out / "campaign.json").read_text())
    assert [m["seed"] for m in data["runs"]] == [1, 2, 3]  # by seed, whatever order the batches returned in
    assert data["aggregate"]["runs"] == 3 and data["aggregate"]["failed"] == 0 and data["failed"] == []
    for m in data["runs"]:
        assert deterministic_view(m) == deterministic_view(fly_one(str(plan), "table3", "pid", m["seed"], {}))
    assert data["runs"][0]["deviation_m"] != data["runs"][1]["deviation_m"]
    lines = (out / "runs.jsonl").read_text().splitlines()
    assert json.loads(lines[0])["campaign"]["controller"] == "pid"
    assert sorted(json.loads(x)["seed"] for x in lines[1:]) == [1, 2, 3]
    # not a terminal: one plain progress line per batch (two batches: seeds 1-2 and 3)
    assert sum(1 for x in r.stderr.splitlines() if x.startswith("campaign: ") and " flights (" in x) == 2


def _one_line_error(r: subprocess.CompletedProcess, *words: str) -> None:
    assert r.returncode != 0 and "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and all(w in lines[0] for w in words), r.stderr


def test_campaign_refuses_bad_plan(tmp_path):
    r = campaign(str(tmp_path / "nope.plan"), "--runs", "1", "--out", str(tmp_path), timeout=60)
    _one_line_error(r, "no such file")


def test_campaign_refuses_bad_batch_size(tmp_path):
    plan = write_short_plan(tmp_path / "short.plan")
    _one_line_error(campaign(str(plan), "--batch-size", "0", "--out", str(tmp_path / "o"), timeout=60),
                    "--batch-size 0")


def test_campaign_refuses_bad_resume_dir(tmp_path):
    plan = write_short_plan(tmp_path / "short.plan")
    _one_line_error(campaign(str(plan), "--resume", "--out", str(tmp_path / "empty"), timeout=60),
                    "--resume", "no campaign to resume")


def test_campaign_refuses_to_resume_another_campaign(tmp_path):
    plan = write_short_plan(tmp_path / "short.plan")
    out = tmp_path / "o"
    CampaignStore(out).start(identity(FlightSpec(plan=str(plan), wind="table3", controller="pid")))
    r = campaign(str(plan), "--wind", "table3", "--controller", "pid-mpc", "--resume", "--out", str(out), timeout=60)
    _one_line_error(r, "another campaign", "controller", "'pid'", "'pid-mpc'")
    assert len((out / "runs.jsonl").read_text().splitlines()) == 1  # untouched
    (out / "runs.jsonl").write_text("not json\n")
    _one_line_error(campaign(str(plan), "--resume", "--out", str(out), timeout=60), "line 1")


@pytest.mark.parametrize(("n", "size", "workers"), [(1000, 16, 2), (100, 8, 3), (37, 16, 2), (40, 5, 2), (1, 16, 1)])
def test_batches_take_every_seed_once_in_order_and_taper_at_the_end(n, size, workers):
    seeds = list(range(7, 7 + n))
    plain = split_batches(seeds, size, workers)
    tapered = split_batches(seeds, size, workers, taper=True)
    for batches in (plain, tapered):
        assert [s for b in batches for s in b] == seeds and all(batches)
    assert all(len(b) == size for b in plain[:-1])
    if size < 8:  # (too small to quarter)
        assert tapered == plain
        return
    tail = tapered[-(2 * workers * 4):] if n >= 2 * workers * size else tapered
    assert all(len(b) <= size // 4 for b in tail)  # the last 2 x workers batches' seeds, in quarters
    assert all(len(b) <= size for b in tapered)
