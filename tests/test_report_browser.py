"""`gcs analyze`'s index.html in a real browser: Debian's chromium, headless, driven over the DevTools protocol
(the `websockets` package): every image loads, and the console shows no error or exception."""

from __future__ import annotations

import asyncio
import json
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from gcs_scripts.analyze import analyze
from sitl.log_tools import synthetic_samples
from sitl.recorder import McapRecorder
from sitl.testing import stop_process_group

websockets = pytest.importorskip("websockets", reason="the DevTools client needs websockets (pip install -e '.[dev]')")

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--no-first-run", "--allow-file-access-from-files"]


@pytest.fixture(scope="session")
def chromium() -> str:
    """Debian's chromium; installed with apt-get when missing (root, Debian; package lists refreshed if the
    first try fails). A browser that cannot be had fails the test: the report is only checked in a real one."""
    if not os.path.exists(CHROMIUM) and shutil.which("apt-get") and os.geteuid() == 0:
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        for cmd in (["apt-get", "install", "-y", "-q", "chromium"], ["apt-get", "update", "-q"],
                    ["apt-get", "install", "-y", "-q", "chromium"]):
            if os.path.exists(CHROMIUM):
                break
            try:
                subprocess.run(cmd, env=env, capture_output=True, timeout=900)
            except subprocess.TimeoutExpired:
                pass
    if not os.path.exists(CHROMIUM):
        pytest.fail(f"{CHROMIUM} is absent and `apt-get install -y chromium` did not install it")
    return CHROMIUM


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("report")
    log = str(d / "paper.mcap")
    meta = {"mission": "paper_table1.plan", "wind": "table3", "controller": "pid-mpc", "seed": 3}
    rec = McapRecorder(log, meta, (-2.2128, -80.9563, 2.0), 0, writer="direct")
    for s in synthetic_samples(12.0, seed=3):
        rec.on_sample(s)
    rec.close({**meta, "wall_time_s": 0.5})
    analyze(log, str(d / "out"))
    return d / "out" / "index.html"


async def _inspect(browser_ws: str, url: str, timeout_s: float) -> dict:
    async with websockets.connect(browser_ws, max_size=None, ping_interval=None) as ws:
        ids = iter(range(1, 10**6))
        pending: dict[int, asyncio.Future] = {}
        errors: list[str] = []
        loaded = asyncio.Event()

        async def reader() -> None:
            async for raw in ws:
                msg = json.loads(raw)
                if "id" in msg and msg["id"] in pending:
                    pending.pop(msg["id"]).set_result(msg)
                method = msg.get("method", "")
                p = msg.get("params", {})
                if method == "Runtime.exceptionThrown":
                    errors.append(p["exceptionDetails"].get("text", "exception"))
                elif method == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                    errors.append(" ".join(str(a.get("value", a.get("description"))) for a in p.get("args", [])))
                elif method == "Log.entryAdded" and p["entry"].get("level") == "error":
                    errors.append(p["entry"].get("text", ""))
                elif method == "Page.loadEventFired":
                    loaded.set()

        async def call(method: str, session: str | None = None, **params) -> dict:
            i = next(ids)
            pending[i] = asyncio.get_running_loop().create_future()
            msg = {"id": i, "method": method, "params": params}
            if session:
                msg["sessionId"] = session
            await ws.send(json.dumps(msg))
            reply = await asyncio.wait_for(pending[i], timeout_s)
            assert "error" not in reply, reply
            return reply["result"]

        task = asyncio.create_task(reader())
        try:
            target = (await call("Target.createTarget", url="about:blank"))["targetId"]
            session = (await call("Target.attachToTarget", targetId=target, flatten=True))["sessionId"]
            for domain in ("Page", "Runtime", "Log"):
                await call(f"{domain}.enable", session)
            await call("Page.navigate", session, url=url)
            await asyncio.wait_for(loaded.wait(), timeout_s)
            expr = ("JSON.stringify(Array.from(document.images).map(i => [i.getAttribute('src'), i.complete, "
                    "i.naturalWidth]))")
            res = await call("Runtime.evaluate", session, expression=expr, returnByValue=True)
            await asyncio.sleep(0.3)  # late console messages
            return {"images": json.loads(res["result"]["value"]), "errors": errors}
        finally:
            task.cancel()


def test_report_page_renders_with_every_image_and_no_console_error(chromium, report, tmp_path):
    # The profile lives in pytest's tmp_path (not a TemporaryDirectory removed on exit): chromium's helper
    # processes may still write into it for a moment after the browser is stopped. The browser runs in its
    # own process group so that stopping it stops its zygote and renderers too.
    profile = tmp_path / "chromium-profile"
    proc = subprocess.Popen([chromium, *FLAGS, f"--user-data-dir={profile}", "--remote-debugging-port=0",
                             "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        browser_ws = None
        end = time.monotonic() + 60
        while browser_ws is None and time.monotonic() < end:
            line = proc.stderr.readline()
            if not line and proc.poll() is not None:
                break
            m = re.search(r"DevTools listening on (ws://\S+)", line)
            browser_ws = m.group(1) if m else None
        assert browser_ws, "chromium did not start its DevTools endpoint"
        result = asyncio.run(_inspect(browser_ws, report.as_uri(), 60.0))
    finally:
        stop_process_group(proc, 10.0)
    pngs = sorted(p.name for p in report.parent.glob("*.png"))
    assert sorted(src for src, _, _ in result["images"]) == pngs and pngs
    assert all(done and width > 0 for _, done, width in result["images"]), result["images"]
    assert result["errors"] == []


def test_report_page_has_units_the_run_and_the_papers_figures(report):
    text = report.read_text()
    for needed in ("paper_table1.plan", "table3", "pid-mpc", "<td class='num'>3</td>",
                   "The paper's figures beside this flight's", "max abs deviation (m), Table III random wind",
                   "<td class='num'>rpm</td>", "<td class='num'>m</td>"):
        assert needed in text, needed


def test_a_linked_flights_page_names_the_uploaded_mission(tmp_path):
    log = str(tmp_path / "run.mcap")
    rec = McapRecorder(log, {"mission": "", "wind": "none", "controller": "pid", "seed": 0}, (-2.2, -80.9, 2.0), 0,
                       writer="direct")
    rec.mavlink_dict(0.0, "in", "MISSION_COUNT", {"count": 7, "mission_type": 0}, None)
    for s in synthetic_samples(2.0, seed=1):
        rec.on_sample(s)
    rec.close({})
    analyze(log, str(tmp_path / "out"))
    text = (tmp_path / "out" / "index.html").read_text()
    assert "uploaded over MAVLink (7 items)" in text and "<td class='num'>pid</td>" in text
