"""The campaign engine's records: a flight that raises and a worker that dies take only themselves, the
campaign goes on, and `--resume` after a kill gives the campaign.json of an uninterrupted campaign."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cloudpickle
import pytest
from campaign_helpers import write_short_plan

from sitl.campaign import run_campaign
from sitl.campaign_batch import FlightSpec, deterministic_view, fly_batch, fly_single
from sitl.campaign_store import CampaignStore, identity

cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the faulty task below runs in worker processes


def _in_flight(want: int, timeout_s: float) -> int:
    """The campaign's tasks the scheduler counts as processing, polled until `want` or the timeout."""
    from distributed import get_client

    client = get_client()
    end = time.monotonic() + timeout_s
    while True:
        n = sum(len(v) for v in client.processing().values())
        if n >= want or time.monotonic() > end:
            return n
        time.sleep(0.05)


def faulty_batch(spec, seeds):
    """The real batch, except that seed 2's flight raises and seed 3's kills its worker process. The batch
    [1, 2] and the single [4] note beside the plan how many batches were in flight as they started (the
    spare waiting behind the first; none after a loss)."""
    if 3 in seeds:
        os._exit(17)
    note = Path(spec.plan).with_name(f"in-flight-{seeds[0]}.txt")
    if (1 in seeds and not note.exists()) or seeds == [4]:  # ([1, 2] flown again waits for nothing)
        seen = _in_flight(2, 10.0) if 1 in seeds else _in_flight(1, 0.0)
        with open(note, "a") as f:
            f.write(f"{seen}\n")

    def fly(spec, seed):
        if seed == 2:
            raise RuntimeError("cannot arm: injected by the test")
        return fly_single(spec, seed)

    return fly_batch(spec, seeds, fly=fly)


def test_failed_flight_and_dead_worker_are_recorded_then_resumed(tmp_path):
    plan = str(write_short_plan(tmp_path / "short.plan"))
    out = tmp_path / "out"
    res = run_campaign(plan, "none", "pid", 4, workers=1, out=out, batch_size=2, progress=False,
                       batch_fn=faulty_batch)
    # batch [1, 2]: 2 raised, 1 flew; batch [3, 4] died, was re-flown seed by seed: 3 died again, 4 flew
    assert [m["seed"] for m in res["runs"]] == [1, 4]
    # [3, 4] waited on the worker behind [1, 2]; after the loss the singles flew one at a time. ([1, 2] may
    # have been flown twice: a worker that dies before this process took the result it held loses it, and
    # the scheduler computes it again, then with nothing behind it)
    assert (tmp_path / "in-flight-1.txt").read_text().split() == ["2"]
    assert (tmp_path / "in-flight-4.txt").read_text().split() == ["1"]
    assert res["failed"] == [{"seed": 2, "type": "RuntimeError", "message": "cannot arm: injected by the test"},
                             {"seed": 3, "type": "WorkerLost", "message": res["failed"][1]["message"]}]
    assert res["aggregate"]["failed"] == 2 and res["aggregate"]["runs"] == 2
    # resume with the real task: the lost seed is flown again, the flight that raised stays recorded
    res2 = run_campaign(plan, "none", "pid", 4, workers=1, out=out, resume=True, progress=False)
    assert [m["seed"] for m in res2["runs"]] == [1, 3, 4]
    assert [f["seed"] for f in res2["failed"]] == [2]
    assert res2["runs"][0] == res["runs"][0]  # not flown again: the record as it was
    assert json.loads((out / "campaign.json").read_text()) == json.loads(json.dumps(res2))


def _reference(plan: str, seeds: list[int]) -> dict:
    """campaign.json of the same flights flown one at a time here."""
    store = CampaignStore(None)
    spec = FlightSpec(plan=plan, wind="table3", controller="pid")
    store.append([{"seed": s, "metrics": fly_single(spec, s)} for s in seeds])
    return store.summary(seeds)


def _view(summary: dict) -> dict:
    return {**summary, "runs": [deterministic_view(m) for m in summary["runs"]]}


KILL_RUNS = 40  # the killed campaign's flights: enough left to fly when the first is recorded


@pytest.mark.slow
def test_killed_campaign_resumes_to_the_uninterrupted_result(tmp_path):
    plan = str(write_short_plan(tmp_path / "short.plan"))
    out = tmp_path / "out"
    args = [sys.executable, "-m", "sitl.cli", "campaign", plan, "--wind", "table3", "--controller", "pid",
            "--runs", str(KILL_RUNS), "--workers", "1", "--batch-size", "1", "--out", str(out)]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    runs = out / "runs.jsonl"
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if runs.is_file() and len(runs.read_bytes().splitlines()) >= 2:  # identity + one flight
                break
            time.sleep(0.01)
        assert proc.poll() is None, "the campaign ended before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)  # the command and its dask worker processes
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
    assert not (out / "campaign.json").exists()
    recorded = [json.loads(x)["seed"] for x in runs.read_text().splitlines()[1:] if x.endswith("}")]
    # the kill fell mid-campaign (the wait above may time out, or every seed may be flown first: a short
    # flight takes ~7 ms, and a worker flies its batches back to back): some seeds recorded, some left, so
    # that --resume below has both kinds to handle
    assert 0 < len(recorded) < KILL_RUNS, recorded
    with open(runs, "a") as f:  # a write cut by the kill
        f.write(f'{{"seed": {KILL_RUNS}, "metr')
    r = subprocess.run(args + ["--resume"], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    got = json.loads((out / "campaign.json").read_text())
    seeds = list(range(1, KILL_RUNS + 1))
    assert _view(got) == _view(_reference(plan, seeds))
    lines = runs.read_text().splitlines()
    assert sorted(json.loads(x)["seed"] for x in lines[1:]) == seeds  # each seed once, partial line gone


def test_store_resume_keeps_records_and_refuses_other_campaigns(tmp_path):
    plan = str(write_short_plan(tmp_path / "short.plan"))
    spec = FlightSpec(plan=plan, wind="table3", controller="pid", params={"MPC_N": 20})
    store = CampaignStore(tmp_path)
    store.start(identity(spec))
    store.append([{"seed": 5, "error": {"type": "ValueError", "message": "x"}},
                  {"seed": 6, "error": {"type": "WorkerLost", "message": "y"}}])
    again = CampaignStore(tmp_path)
    again.resume(identity(spec))
    assert again.pending([5, 6, 7]) == [6, 7]
    for other in (FlightSpec(plan=plan, wind="table4", controller="pid", params={"MPC_N": 20}),
                  FlightSpec(plan=plan, wind="table3", controller="pid", params={"MPC_N": 21})):
        with pytest.raises(ValueError, match="another campaign"):
            CampaignStore(tmp_path).resume(identity(other))


def test_local_workers_keep_glibcs_own_trim_threshold(monkeypatch):
    """dask starts local workers with MALLOC_TRIM_THRESHOLD_=65536, which made every flight fault its arrays in
    afresh (2.7x the page faults, a pid flight 45-50 ms against 37 ms); the campaign's LocalCluster leaves it
    unset, so glibc's own adaptive threshold applies as in a plain process."""
    from sitl.campaign import _open_client

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    client, cluster, _ = _open_client(1, None)
    try:
        got = client.run(os.environ.get, "MALLOC_TRIM_THRESHOLD_")
    finally:
        client.close()
        cluster.close()
    assert list(got.values()) == [None]


def _kernel_loaded() -> bool:
    """In a worker: whether the flight kernel is loaded already (without importing or loading anything)."""
    m = sys.modules.get("sitl.dynamics.stretch_kernel")
    return m is not None and len(m.fly_stretch.overloads) > 0


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the local engine forks its workers on Linux only")
def test_local_workers_are_forked_from_the_warmed_process(tmp_path, monkeypatch):
    """The local engine warms this process (warm_process: the first seconds of a flight) and forks its workers
    from it, so a worker's first flight finds the kernels loaded; spawned (SITL_CAMPAIGN_FORK=0) a worker is a
    fresh interpreter that loads them itself."""
    from sitl.campaign import _open_client
    from sitl.campaign_batch import warm_process

    spec = FlightSpec(plan=str(write_short_plan(tmp_path / "short.plan")), wind="table3", controller="pid",
                      sensors="realistic")
    got = {}
    for fork in ("1", "0"):
        monkeypatch.setenv("SITL_CAMPAIGN_FORK", fork)
        warmed: list[bool] = []

        def warm(warmed=warmed) -> None:
            warm_process(spec, 1)
            warmed.append(True)

        client, cluster, _ = _open_client(1, None, warm)
        try:
            got[fork] = (list(client.run(_kernel_loaded).values()), warmed)
        finally:
            client.close()
            cluster.close()
    assert got["1"] == ([True], [True])
    assert got["0"] == ([False], [])
