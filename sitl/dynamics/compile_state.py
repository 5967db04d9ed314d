"""Whether numba's disk cache holds the compiled flight core, so a command can say that its first run compiles.

A fresh install compiles the kernels at the first `--core numba` flight (about a minute on two cores; `make
venv` does it ahead, `make warm`), and nothing would show why that flight takes so long to start. The flight
kernel (`stretch_kernel.fly_stretch`) stands for the rest: they are compiled and invalidated together.
"""

from __future__ import annotations

import hashlib
import os
import sys
from importlib import metadata
from pathlib import Path

NOTICE = ("compiling the flight kernels (numba, once per install or kernel change: about a minute on two cores); "
          "later runs load them from the cache")


_ROOT = Path(__file__).resolve().parents[2]


def default_core() -> str:
    """The dynamics core when none is asked for: $SITL_CORE, else numba (SimConfig's default, `--core`'s)."""
    return os.environ.get("SITL_CORE", "numba")


def _warm_marker() -> Path:
    """Where a warm cache is remembered: beside numba's cache (NUMBA_CACHE_DIR, or the kernels' __pycache__), so
    emptying the cache forgets it too."""
    d = os.environ.get("NUMBA_CACHE_DIR")
    if d:
        return Path(d) / "coastal-sitl-kernels-warm.txt"
    return Path(__file__).parent / "__pycache__" / "kernels-warm.txt"


def _sources_key() -> str:
    """A digest of every flight-software and world source, this Python and this numba: what the kernels' cache
    stamps depend on (a superset: any change to either package forgets the warm cache)."""
    h = hashlib.sha256(f"{sys.version}|{metadata.version('numba')}".encode())  # (the cache dir: _warm_marker's place)
    for pkg in ("autopilot", "sitl"):
        for f in sorted((_ROOT / pkg).rglob("*.py")):
            h.update(f.relative_to(_ROOT).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def kernels_cached() -> bool:
    """True when the flight kernel's cache index has an entry for the current sources (numba drops an index whose
    source stamp differs, autopilot/compiled_cache.py); True too when this numba keeps its cache otherwise (no
    notice is better than a wrong one). A cache found warm is remembered with a digest of the sources
    (_sources_key, ~10 ms), so a later check of the same sources needs neither numba nor the kernels' modules
    (their import is ~0.3 s of `sitl campaign`'s start, in the process that only hands out the flights)."""
    marker = _warm_marker()
    try:
        key = _sources_key()
    except (OSError, metadata.PackageNotFoundError):
        key = None
    try:
        if key is not None and marker.read_text(encoding="ascii").strip() == key:
            return True
    except (OSError, ValueError):
        pass
    warm = _kernels_cached_by_numba()
    if warm and key is not None:
        try:
            marker.parent.mkdir(parents=True, exist_ok=True)
            marker.write_text(key + "\n", encoding="ascii")
        except OSError:
            pass  # (a read-only install: the check stays numba's)
    return warm


def _kernels_cached_by_numba() -> bool:
    try:
        from sitl.dynamics.stretch_kernel import fly_stretch

        if fly_stretch.overloads:
            return True
        cache_file = fly_stretch._cache._cache_file  # (numba internals: any change -> assume cached)
        return bool(cache_file._load_index())
    except Exception:  # noqa: BLE001 - a notice only
        return True


def notice_if_cold(core: str, prefix: str = "sitl") -> None:
    """One line on stderr before a numba flight whose kernels are not cached yet."""
    if core == "numba" and not kernels_cached():
        print(f"{prefix}: {NOTICE}", file=sys.stderr, flush=True)
