"""The same campaign code on an existing Dask cluster: a scheduler and workers started here as separate
processes on loopback (ports chosen by the scheduler, read back from its scheduler file), `sitl campaign
--scheduler`, and results equal to the embedded local engine's."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest
from campaign_helpers import write_short_plan

from sitl.campaign import run_campaign
from sitl.campaign_batch import deterministic_view
from sitl.testing import stop_process_group


@pytest.fixture
def dask_cluster(tmp_path):
    """`dask scheduler` and `dask worker` (2 worker processes, 1 thread each) as their own processes."""
    sched_file = tmp_path / "scheduler.json"
    work = tmp_path / "workers"  # the workers run elsewhere: the campaign must not rely on its own cwd
    work.mkdir()
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "start_new_session": True}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", "0", "--no-dashboard",
                               "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(sched_file)],
                              cwd=work, **quiet)]
    try:
        deadline = time.monotonic() + 60
        address = None
        while address is None and time.monotonic() < deadline and procs[0].poll() is None:
            try:  # the scheduler writes its file in more than one step: wait until it parses
                address = json.loads(sched_file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                time.sleep(0.05)
        assert address is not None, "the dask scheduler did not start"
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                       "--nworkers", "2", "--nthreads", "1", "--host", "127.0.0.1",
                                       "--no-dashboard", "--local-directory", str(work)], cwd=work, **quiet))
        from dask.distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=90)
        yield address
    finally:
        for p in reversed(procs):
            stop_process_group(p)


@pytest.mark.slow
def test_campaign_on_an_existing_cluster_equals_the_local_engine(tmp_path, dask_cluster):
    plan = write_short_plan(tmp_path / "short.plan")
    out = tmp_path / "remote"
    r = subprocess.run([sys.executable, "-m", "sitl.cli", "campaign", str(plan), "--wind", "table3",
                        "--controller", "pid", "--runs", "3", "--batch-size", "2", "--scheduler", dask_cluster,
                        "--out", str(out)], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    remote = json.loads((out / "campaign.json").read_text())
    local = run_campaign(str(plan), "table3", "pid", 3, workers=1, batch_size=1, progress=False)
    assert [m["seed"] for m in remote["runs"]] == [1, 2, 3] and remote["failed"] == []
    assert [deterministic_view(m) for m in remote["runs"]] == [deterministic_view(m) for m in local["runs"]]
    assert remote["aggregate"] == json.loads(json.dumps(local["aggregate"]))
