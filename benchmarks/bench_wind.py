"""Per-call cost of the wind models on the 1 kHz physics path (a script printing a table, not a test).

    .venv/bin/python benchmarks/bench_wind.py [--seconds 50] [--repeat 3]

Each model is called once per 1 ms of the paper's 50 s mission (Table I timing, sitl.wind.timeline), with
pre-built RefSample objects, as the flight loop would. "per call" includes the Python call; "net" subtracts
the same loop calling a function that returns a constant tuple. Best of --repeat runs.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from sitl.wind import BUILTIN_SCENARIOS, load_wind  # noqa: E402
from sitl.wind.dryden import Dryden  # noqa: E402
from sitl.wind.models import (  # noqa: E402
    Constant,
    Fourier,
    OneMinusCosine,
    Pulse,
    Sinusoid,
    Step,
)
from sitl.wind.random_sinusoid import RandomSinusoid  # noqa: E402
from sitl.wind.timeline import PaperTimeline  # noqa: E402
from sitl.wind.window import Window  # noqa: E402

ZERO = (0.0, 0.0, 0.0)


def components() -> list[tuple[str, object]]:
    rng = np.random.default_rng
    return [
        ("constant (always)", Constant((1.0, 2.0, 0.0))),
        ("constant (window cruise)", Constant((1.0, 2.0, 0.0), window=Window.parse("cruise"))),
        ("sinusoid eq. 6", Sinusoid((1.0, 0.0, 0.0), (0.5, 0.5, 0.2), 0.2)),
        ("random-sinusoid eq. 6-7", RandomSinusoid((1.5, 0.5, 1.0), (0.75, 0.25, 0.5), (0.25, 0.08, 0.2),
                                                   rng([0, 0]))),
        ("pulse eq. 8 (leg:2, duty 40 %)", Pulse((1.0, 0.0, 0.0), duty=0.4, window=Window.parse("leg:2"))),
        ("step eq. 9 (t0 = 12 s)", Step((0.0, 2.0, 0.0), t0_s=12.0)),
        ("fourier eq. 10 (N = 25)", Fourier((0.0, 1.5, 2.0), 4.0, 0.1, 25)),
        ("fourier eq. 10 (N = 200)", Fourier((0.0, 1.5, 2.0), 4.0, 0.1, 200)),
        ("one-minus-cosine", OneMinusCosine((0.0, 3.0, 0.0), 2.0, t0_s=25.0, hold_s=4.0)),
        ("dryden moderate (ref. airspeed)", Dryden(rng([0, 0]), intensity="moderate")),
        ("dryden moderate (pinned 1 m/s)", Dryden(rng([0, 0]), intensity="moderate", airspeed_mps=1.0)),
        ("dryden explicit sigma/scale", Dryden(rng([0, 0]), sigma_mps=(1, 1, 0.5), scale_m=(20, 20, 5),
                                               airspeed_mps=1.0)),
        ("dryden moderate at 1 kHz updates", Dryden(rng([0, 0]), intensity="moderate", update_hz=1000.0)),
    ]


def time_calls(fn, items, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        if hasattr(fn, "__self__") and hasattr(fn.__self__, "reset"):
            fn.__self__.reset()
        t0 = time.perf_counter()
        for t, p, r in items:
            fn(t, p, r)
        best = min(best, time.perf_counter() - t0)
    return best / len(items)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=50.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    tl = PaperTimeline()
    items = []
    for k in range(int(args.seconds * 1000)):
        t = k * 1e-3
        pos, ref = tl(t)
        items.append((t, pos, ref))

    def baseline(t, p, r):
        return ZERO

    base = time_calls(baseline, items, args.repeat)
    print(f"# wind per-call cost, {len(items)} calls (1 kHz over {args.seconds:g} s), best of {args.repeat}; "
          f"Python {platform.python_version()} on {platform.machine()}")
    print(f"# loop + call baseline: {base * 1e6:.3f} us")
    print(f"| {'model':40s} | per call [us] | net [us] |")
    print(f"|{'-' * 42}|---------------|----------|")
    rows = [(n, c) for n, c in components()] + [(f"scenario {s}", load_wind(s, 0)) for s in BUILTIN_SCENARIOS]
    for name, model in rows:
        per = time_calls(model.velocity_mps, items, args.repeat)
        print(f"| {name:40s} | {per * 1e6:13.3f} | {(per - base) * 1e6:8.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
