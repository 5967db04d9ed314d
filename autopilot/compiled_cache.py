"""Keeps numba's disk cache honest across files.

numba (`cache=True`) stamps a compiled function with its own source file's time and size only: a kernel that
calls njit functions of other files, or reads their module constants (frozen into the machine code), loads its
old compilation after any of those files changed, and silently runs the old code. `track(globals(), *deps)`
at the end of a kernel module adds a digest of the dependency modules' sources (each dependency's own digest
when it is tracked too, so the digest is transitive) to the cache stamp of every cached function the module
defines: a change anywhere below a kernel recompiles it at its next call. A fresh clone compiles everything
anyway (`make warm`); this matters to whoever edits a kernel.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from types import ModuleType

DIGEST_NAME = "KERNEL_SOURCES_DIGEST"


def _module_digest(m: ModuleType) -> str:
    got = getattr(m, DIGEST_NAME, None)
    if got is not None:
        return got
    return hashlib.sha256(Path(m.__file__).read_bytes()).hexdigest()


def track(namespace: dict, *deps: ModuleType) -> str:
    """Stamp the namespace's cached numba functions with the digest of its own file and of `deps`; returns the
    digest (also stored in the namespace, for the modules that depend on this one)."""
    from numba.core.registry import CPUDispatcher

    h = hashlib.sha256(Path(namespace["__file__"]).read_bytes())
    for m in deps:
        h.update(_module_digest(m).encode())
    digest = h.hexdigest()
    namespace[DIGEST_NAME] = digest
    for v in list(namespace.values()):
        if not isinstance(v, CPUDispatcher) or v.py_func.__module__ != namespace["__name__"]:
            continue
        cache_file = getattr(getattr(v, "_cache", None), "_cache_file", None)
        stamp = getattr(cache_file, "_source_stamp", None)
        if stamp is not None:  # (numba's index stores the stamp and drops an index whose stamp differs)
            cache_file._source_stamp = (stamp, digest[:16])
    return digest
