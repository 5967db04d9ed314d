"""Reports of failed flights written as they happen (FLAKY_KEEP=DIR, set by benchmarks/flakiness.py), so a long
run's failures can be read before it ends, and survive an interrupted run."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


@pytest.hookimpl(trylast=True)
def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    keep = os.environ.get("FLAKY_KEEP")
    if not keep or not report.failed:
        return
    name = report.nodeid.split("::")[-1].replace("[", "-").strip("]")
    parts = [f"{report.when} failed: {report.nodeid}", str(report.longrepr)]
    parts += [f"--- {title}\n{text}" for title, text in report.sections]
    (Path(keep) / f"{name}.{report.when}.live.txt").write_text("\n\n".join(parts))
