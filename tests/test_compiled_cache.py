"""numba's disk cache keys a compiled function on its own file only; autopilot/compiled_cache.py adds the
sources a kernel calls to its stamp. The truth: after a callee in another file changes, the caller returns the
new callee's result on the next run, not the cached old one."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

LOW = "from numba import njit\n\n\n@njit(cache=True)\ndef f():\n    return {}\n"
HIGH = ("from numba import njit\n\nfrom autopilot.compiled_cache import track\nfrom kpkg import low\n\n\n"
        "@njit(cache=True)\ndef g():\n    return low.f() + 10\n\n\ntrack(globals(), low)\n")


def _run(tmp: Path) -> str:
    env = {**os.environ, "PYTHONPATH": f"{tmp}{os.pathsep}{ROOT}", "NUMBA_CACHE_DIR": str(tmp / "cache")}
    out = subprocess.run([sys.executable, "-c", "from kpkg import high; print(high.g())"], cwd=tmp, env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


@pytest.mark.timeout(300)
def test_a_cached_kernel_is_recompiled_when_a_file_it_calls_changes(tmp_path):
    pkg = tmp_path / "kpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "low.py").write_text(LOW.format(1))
    (pkg / "high.py").write_text(HIGH)
    assert _run(tmp_path) == "11"
    assert any((tmp_path / "cache").rglob("high.g-*.nbi"))  # (the caller was cached)
    (pkg / "low.py").write_text(LOW.format(2))
    assert _run(tmp_path) == "12"
    assert _run(tmp_path) == "12"  # (and cached again as such)
