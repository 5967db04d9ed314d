"""The same campaign code on an existing Dask cluster: a scheduler and workers started here as separate
processes on loopback (ports chosen by the scheduler, read back from its scheduler file), `sitl campaign
--scheduler`, and results equal to the embedded local engine's."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from campaign_helpers import write_short_plan

from sitl.campaign import run_campaign
from sitl.campaign_batch import deterministic_view
from sitl.testing import dask_cluster as existing_cluster


@pytest.fixture
def dask_cluster(tmp_path):
    """`dask scheduler` and `dask worker` (2 worker processes, 1 thread each) as their own processes."""
    work = tmp_path / "workers"  # the workers run elsewhere: the campaign must not rely on its own cwd
    work.mkdir()
    with existing_cluster(work) as address:
        yield address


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
