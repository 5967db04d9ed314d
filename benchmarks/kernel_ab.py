"""The compiled flight kernel's time a step, this tree against a git revision, interleaved in one process.

On a shared host two processes run at speeds up to 1.5x apart, so a kernel change of 10-25 % cannot be
measured process against process. This tool copies the revision's `autopilot` and `sitl` packages (git
archive) under other names (`autopilot_rev`, `sitl_rev`, their imports rewritten), so that both kernels load
side by side. It flies one Table III flight with each to capture its longest compiled stretch. Then it runs
the two stretches alternately, `--runs` times each, and reports the minimum time a step of each and their
ratio. The copy is kept in the temp directory (kernel-ab-SHA), so the revision's kernels compile once, about
a minute. Not part of `make bench`:

    .venv/bin/python benchmarks/kernel_ab.py REV [--controller pid|pid-mpc] [--sensors ideal|realistic]
                                             [--runs N]
"""

from __future__ import annotations

import argparse
import importlib
import io
import platform
import re
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PLAN = ROOT / "missions" / "paper_table1.plan"
IMPORT = re.compile(r"\b(from|import) (autopilot|sitl)(\.|\b)")


def copy_revision(rev: str, into: Path) -> None:
    """autopilot/ and sitl/ of `rev` as autopilot_rev/ and sitl_rev/ below `into`, imports rewritten."""
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "autopilot", "sitl"], check=True,
                         capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(tar)) as t:
        for m in t.getmembers():
            if not m.isfile():
                continue
            top, _, rest = m.name.partition("/")
            out = into / f"{top}_rev" / rest
            out.parent.mkdir(parents=True, exist_ok=True)
            data = t.extractfile(m).read()
            if out.suffix == ".py":
                text = IMPORT.sub(lambda g: f"{g[1]} {g[2]}_rev{g[3]}", data.decode())
                text = text.replace('resources.files("sitl.', 'resources.files("sitl_rev.')
                data = text.encode()
            out.write_bytes(data)


def _copy_args(args):
    return [a.copy() if isinstance(a, np.ndarray) else (tuple(x.copy() for x in a) if isinstance(a, tuple) else a)
            for a in args]


def capture(pkg: str, controller: str, sensors: str):
    """(the kernel, the arguments of the longest stretch of one flight) from package `pkg`."""
    fk = importlib.import_module(f"{pkg}.dynamics.flight_kernel")
    cb = importlib.import_module(f"{pkg}.campaign_batch")
    kernel = fk.fly_stretch
    best: dict = {}

    def keep(*args):
        before = _copy_args(args)
        got = kernel(*args)
        if got[0] - args[0] > best.get("steps", 0):
            best.update(steps=got[0] - args[0], args=before)
        return got

    fk.fly_stretch = keep
    try:
        cb.fly_batch(cb.FlightSpec(plan=str(PLAN), wind="table3", controller=controller, sensors=sensors), [1])
    finally:
        fk.fly_stretch = kernel
    return kernel, best["args"]


def per_step_s(kernel, args) -> float:
    a = _copy_args(args)
    t = time.perf_counter()
    got = kernel(*a)
    return (time.perf_counter() - t) / (got[0] - a[0])


def ab_arguments(doc: str, sensors: str, runs: int) -> argparse.Namespace:
    """The A/B tools' command line: REV [--controller] [--sensors] [--runs]."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("rev")
    ap.add_argument("--controller", default="pid", choices=["pid", "pid-mpc"])
    ap.add_argument("--sensors", default=sensors, choices=["ideal", "realistic"])
    ap.add_argument("--runs", type=int, default=runs)
    return ap.parse_args()


def load_revision(rev: str) -> None:
    """`rev`'s packages importable as autopilot_rev / sitl_rev (copied once into the temp directory)."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", rev], check=True, capture_output=True,
                         text=True).stdout.strip()
    copy = Path(tempfile.gettempdir()) / f"kernel-ab-{sha[:12]}"
    if not (copy / "sitl_rev").is_dir():
        copy_revision(sha, copy)
    sys.path.insert(0, str(copy))


def main() -> int:
    args = ab_arguments(__doc__, "ideal", 100)
    load_revision(args.rev)
    old = capture("sitl_rev", args.controller, args.sensors)
    new = capture("sitl", args.controller, args.sensors)
    best = {"rev": float("inf"), "tree": float("inf")}
    for i in range(args.runs):
        order = (("rev", old), ("tree", new)) if i % 2 == 0 else (("tree", new), ("rev", old))
        for name, (kernel, kargs) in order:
            best[name] = min(best[name], per_step_s(kernel, kargs))
    print(f"machine: {platform.machine()}, python {platform.python_version()}; {args.controller}, "
          f"{args.sensors} sensing, {args.runs} runs each, interleaved")
    print(f"{args.rev}: {1e9 * best['rev']:.1f} ns a step; this tree: {1e9 * best['tree']:.1f} ns a step; "
          f"tree / {args.rev}: {best['tree'] / best['rev']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
