"""Suite-wide scheduling for pytest-xdist (`make test` runs `pytest -n auto`, `--dist loadgroup` is the default).

- Tests that use a module- or session-scoped fixture of their own module (a shared flight, a shared vehicle,
  a shared log) are put in one xdist group per module, so that the fixture is built once, on one worker,
  instead of once per worker.
- Tests marked `slow` (the long end-to-end flights) are started first, so that the short tests fill the
  workers' time around them instead of a long test starting last and running alone. A group with a slow
  test moves as a whole and keeps its order.

Neither changes what a test asserts; without xdist both are harmless (the order is still deterministic).
"""

from __future__ import annotations

import pytest

SHARED_SCOPES = ("module", "package", "session")


def _uses_shared_fixture(item: pytest.Item) -> bool:
    """Whether the test uses a module/session-scoped fixture defined in its own module."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    module_id = item.nodeid.split("::")[0]
    return any(fdef.scope in SHARED_SCOPES and fdef.baseid == module_id
               for name in item.fixturenames for fdef in info.name2fixturedefs.get(name, ()))


def _group(item: pytest.Item) -> str | None:
    marks = list(item.iter_markers("xdist_group"))
    return str(marks[0].args[0]) if marks and marks[0].args else None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if _group(item) is None and _uses_shared_fixture(item):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))
    # slow tests first (stable sort); a group moves as a whole, its members keep their order (they may depend
    # on it: they share a vehicle)
    slow_groups = {_group(it) for it in items if it.get_closest_marker("slow") is not None} - {None}

    def first(item: pytest.Item) -> bool:
        g = _group(item)
        return g in slow_groups if g is not None else item.get_closest_marker("slow") is not None

    items.sort(key=lambda it: 0 if first(it) else 1)
