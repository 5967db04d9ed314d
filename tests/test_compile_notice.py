"""A first `--core numba` run says it is compiling (about a minute) instead of starting silently: with an empty
numba cache the flight kernel is not cached and `sitl fly` prints the notice on stderr before anything else."""

from __future__ import annotations

import os
import select
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_an_empty_cache_is_seen_as_cold(tmp_path):
    code = "from sitl.dynamics.compile_state import kernels_cached; print(kernels_cached())"
    env = {**_env(), "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env, cwd=ROOT)
    assert out.stdout.strip() == "False", out.stderr


def test_a_cold_sitl_fly_says_it_compiles_first(tmp_path):
    env = {**_env(), "NUMBA_CACHE_DIR": str(tmp_path)}
    p = subprocess.Popen([sys.executable, "-m", "sitl.cli", "fly", "missions/paper_table1.plan", "--quiet"],
                         stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env, cwd=ROOT)
    try:
        ready, _, _ = select.select([p.stderr], [], [], 60.0)  # the first line, long before the compile ends
        line = p.stderr.readline() if ready else ""
    finally:
        p.kill()
        p.wait(timeout=30)
        p.stderr.close()
    assert line.startswith("sitl fly: compiling the flight kernels"), line


def _env() -> dict:
    return {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}


def test_a_warm_cache_is_remembered_per_sources_without_numba(tmp_path):
    """A cache found warm is remembered with a digest of the sources: the next check of the same sources imports
    neither numba nor the kernels; a marker for other sources (an edit, another numba) is not believed."""
    code = ("import sys; from sitl.dynamics import compile_state as cs; m = cs._warm_marker(); "
            "m.write_text(sys.argv[1] if sys.argv[1] != 'key' else cs._sources_key()); "
            "print(cs.kernels_cached(), 'numba' in sys.modules)")
    env = {**_env(), "NUMBA_CACHE_DIR": str(tmp_path)}  # an empty cache: numba's own check says cold
    for marker, want in (("key", "True False"), ("0" * 64, "False True")):
        out = subprocess.run([sys.executable, "-c", code, marker], capture_output=True, text=True, timeout=60,
                             env=env, cwd=ROOT)
        assert out.stdout.strip() == want, out.stderr
