"""Whether numba's disk cache holds the compiled flight core, so a command can say that its first run compiles.

A fresh install compiles the kernels at the first `--core numba` flight (about a minute on two cores; `make
venv` does it ahead, `make warm`), and nothing would show why that flight takes so long to start. The flight
kernel (`stretch_kernel.fly_stretch`) stands for the rest: they are compiled and invalidated together.
"""

from __future__ import annotations

import sys

NOTICE = ("compiling the flight kernels (numba, once per install or kernel change: about a minute on two cores); "
          "later runs load them from the cache")


def kernels_cached() -> bool:
    """True when the flight kernel's cache index has an entry for the current sources (numba drops an index whose
    source stamp differs, autopilot/compiled_cache.py); True too when this numba keeps its cache otherwise (no
    notice is better than a wrong one)."""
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
