"""`sitl campaign`: Monte-Carlo flights over seeds, in batches, across processes (dask.distributed).

  sitl campaign PLAN --wind NAME --controller C --runs N [--workers K] [--scheduler ADDRESS] --out DIR
                [--batch-size B] [--resume] [--sensors ideal|realistic] [--core python|numba]

One dask task is a batch of seeds flown in one worker process (sitl/campaign_batch.py); batches go to a
LocalCluster of K processes, or unchanged to an existing scheduler (`--scheduler tcp://host:8786`). Results
are appended to DIR/runs.jsonl as batches return and summarised in DIR/campaign.json (sitl/campaign_store.py);
`--resume` flies only the seeds not yet recorded. A flight that raises is recorded (seed, error type,
message) and the campaign goes on; a batch whose worker died is flown again seed by seed, and a seed whose
worker dies again is recorded as lost. The exit code is 0 when every flight has metrics, 4 otherwise.
Progress goes to stderr (sitl/campaign_progress.py).

On Linux, with the kernels in numba's cache, the LocalCluster's workers are forked from this process after it
has flown the first seconds of the campaign's first flight (`warm_process`), so numba, the compiled kernels and
the modules are loaded once, not by every worker (docs/scaling.md, "Fourteenth session"). Otherwise
(SITL_CAMPAIGN_FORK=0, a cold cache, another system) each worker starts as a fresh interpreter (dask's
"spawn"). An existing cluster's workers are its own.
"""

from __future__ import annotations

import math
import os
import sys
from collections import deque
from collections.abc import Callable
from pathlib import Path

from sitl.campaign_batch import FlightSpec, fly_batch, fly_single, warm_process
from sitl.campaign_store import LOST, CampaignStore, StoreError, aggregate, identity
from sitl.dynamics.compile_state import default_core, kernels_cached, notice_if_cold

__all__ = ["aggregate", "fly_one", "run_campaign", "default_batch_size", "split_batches"]

SPARE_DEPTH = 2  # batches in flight per worker thread while no seed has been lost (_run_batches)
BATCHES_PER_WORKER = 4  # default batch size: the pending flights over (workers x this); see docs/scaling.md
MAX_DEFAULT_BATCH = 16


QUIET_WORKERS = {"distributed.worker.profile.enabled": False, "distributed.admin.system-monitor.gil.enabled": False,
                 "distributed.admin.tick.interval": "500ms", "distributed.worker.memory.monitor-interval": "1s"}
# dask starts its local workers with MALLOC_TRIM_THRESHOLD_=65536 (glibc gives freed memory back to the system
# beyond 64 KB at the heap's top): a flight's arrays are then faulted in afresh, ~2,950 page faults a flight against
# ~1,100 with glibc's own adaptive threshold, and a pid flight took 45-50 ms in a worker against 37 ms. None: not
# set, glibc's default (docs/scaling.md, fifth session)
WORKER_ENVIRON = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


class EngineError(RuntimeError):
    """The engine cannot start (e.g. no scheduler at the address): one line."""


def fly_one(plan: str, wind: str, controller: str, seed: int, params: dict, sensors: str = "ideal") -> dict:
    """One headless flight as a campaign flies it (the reference for a batch's results)."""
    return fly_single(FlightSpec(plan=str(Path(plan).resolve()), wind=wind, controller=controller,
                                 params=dict(params), sensors=sensors), seed)


def default_batch_size(pending: int, workers: int) -> int:
    """Enough batches to keep every worker busy to the end and show progress, few enough to pay a batch's
    set-up rarely: pending / (workers x BATCHES_PER_WORKER), at most MAX_DEFAULT_BATCH."""
    return max(1, min(MAX_DEFAULT_BATCH, math.ceil(pending / (max(1, workers) * BATCHES_PER_WORKER))))


def split_batches(seeds: list[int], size: int, workers: int, taper: bool = False) -> list[list[int]]:
    """The seeds in order, in batches of `size`; with `taper`, the last 2 x workers x size seeds in batches of
    a quarter of that (from size 8), so the workers run out of work within a short batch of each other (a
    spare waits behind each flying batch: the last ones handed out are not moved to a worker that falls
    idle)."""
    n = len(seeds)
    cut = max(0, n - 2 * max(1, workers) * size) if taper and size >= 8 else n  # (the tail from here, quartered)
    small = max(1, size // 4)
    return [seeds[i:min(i + size, cut)] for i in range(0, cut, size)] + \
        [seeds[i:i + small] for i in range(cut, n, small)]


def _wind_spec(wind: str) -> str:
    """A wind file by absolute path (a worker of an existing cluster may run elsewhere in the tree)."""
    from sitl.wind.config import BUILTIN_SCENARIOS

    if wind not in BUILTIN_SCENARIOS and wind not in ("", "none") and Path(wind).is_file():
        return str(Path(wind).resolve())
    return wind


def fork_workers() -> bool:
    """Whether the local engine forks its workers from this process, warmed first (Linux, unless
    SITL_CAMPAIGN_FORK=0), instead of starting each as a fresh interpreter (dask's default, "spawn"; macOS's
    system libraries are not safe to use after a fork)."""
    return sys.platform.startswith("linux") and os.environ.get("SITL_CAMPAIGN_FORK", "1") == "1"


def _warm_pays(spec: FlightSpec) -> bool:
    """Whether run_campaign hands the local engine a warm-up to fork its workers after (_open_client decides,
    fork_workers): not while the kernels still have to be compiled, which two spawned workers do side by side
    (a cold 20-flight campaign took 41.6 s spawned, 56.5 s compiling once here and then forking)."""
    if (spec.core or default_core()) != "numba":
        return True
    return kernels_cached()


_fork_hook = False


def _fresh_offload_after_fork() -> None:
    """Once per process: a forked child gets a new dask offload thread pool. The parent's pool (one thread,
    started once a scheduler in this process offloaded work: a campaign run before this one) is copied without
    its thread, and a task handed to it would wait forever."""
    global _fork_hook
    if _fork_hook:
        return
    _fork_hook = True

    def reset() -> None:
        from concurrent.futures import ThreadPoolExecutor

        import distributed.utils as du

        if hasattr(du, "_offload_executor"):
            du._offload_executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="Dask-Offload")

    os.register_at_fork(after_in_child=reset)


def _open_client(workers: int, scheduler: str | None, warm: Callable[[], None] | None = None):
    """(client, local cluster or None, worker threads). With `warm` (on a system where fork_workers holds) the
    local engine calls it, to load what the workers need into this process, and forks the workers from it;
    without, each worker starts afresh."""
    import dask
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="15s")
        except (OSError, ValueError) as exc:  # TimeoutError is an OSError
            raise EngineError(f"--scheduler {scheduler}: cannot connect ({type(exc).__name__})") from None
        return client, None, lambda: sum(client.nthreads().values())
    # a worker that dies fails its task at once (no silent re-runs of a batch); campaign.py retries it.
    # The workers' own housekeeping off or slowed: the statistical profiler (a thread walking every stack each
    # 10 ms), the GIL monitor and the 20 ms event-loop tick each take the GIL from the flight; the workers run
    # one long task at a time and nobody reads their profiles (docs/scaling.md: campaigns)
    method = "spawn"
    if warm is not None and fork_workers():
        # the workers as copies of this process once it has flown the first seconds of a flight: numba, the
        # kernels and the modules are loaded once for all of them (the main process hands out flights and
        # runs no compiled code after this)
        warm()
        _fresh_offload_after_fork()
        method = "fork"
    with dask.config.set({"distributed.scheduler.allowed-failures": 0, "distributed.worker.multiprocessing-method":
                          method, **QUIET_WORKERS, **WORKER_ENVIRON}):
        # no dashboard; the scheduler's own HTTP routes on a free loopback port, not on 8787
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None,
                               scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"})
    return Client(cluster), cluster, lambda: workers


def _run_batches(client, spec: FlightSpec, batches: list[list[int]], batch_fn: Callable,
                 on_records: Callable[[list[dict]], None], slots: Callable[[], int]) -> None:
    """Keep SPARE_DEPTH batches per worker thread in flight (`slots()`), one per thread once a seed has been
    lost; hand each one's records over as it returns.

    Not all of them at once: a worker that dies then holds only the batch it was flying and the one waiting
    for it, and the scheduler cannot count the batches queued behind them as killers. A lost batch is split
    into single seeds (flown again first, one per thread, none waiting); a seed lost a second time is
    recorded as LOST."""
    from dask.distributed import as_completed

    todo = deque(batches)
    owner: dict = {}
    losses: dict[int, int] = {}
    queue = as_completed()

    def fill() -> None:
        # one batch flying per worker thread and, while no seed has been lost, one more waiting for it: the
        # next batch starts as the last returns, not after the round trip through the scheduler and this
        # process (27 ms median, 5-6 % of a worker's time in a 1,000-flight campaign: docs/scaling.md). A
        # worker that dies fails the batch waiting for it too, so after a loss only one per thread
        depth = 1 if losses else SPARE_DEPTH
        while todo and len(owner) < depth * max(1, slots()):
            seeds = todo.popleft()
            fut = client.submit(batch_fn, spec, seeds, pure=False)
            owner[fut] = seeds
            queue.add(fut)

    fill()
    for fut in queue:
        seeds = owner.pop(fut)
        try:
            records = fut.result()
            got = {r["seed"] for r in records}
            records += [{"seed": s, "error": {"type": LOST, "message": "no record returned"}}
                        for s in seeds if s not in got]
        except Exception as exc:  # the worker died (KilledWorker) or the task could not run there
            records, again = [], []
            for s in seeds:
                losses[s] = losses.get(s, 0) + 1
                if losses[s] < 2:
                    again.append([s])
                else:
                    records.append(_lost_record(s, exc))
            todo.extendleft(reversed(again))  # flown again first, alone
        fut.release()
        if records:
            on_records(records)
        fill()


def _lost_record(seed: int, exc: BaseException) -> dict:
    if type(exc).__name__ == "KilledWorker":
        return {"seed": seed, "error": {"type": LOST, "message": "its worker process died twice while flying it"}}
    text = str(exc).strip().splitlines()
    return {"seed": seed, "error": {"type": type(exc).__name__, "message": text[0] if text else "task failed"}}


def run_campaign(plan: str, wind: str, controller: str, runs: int, workers: int = 2,
                 scheduler: str | None = None, params: dict | None = None, first_seed: int = 1, *,
                 out: str | Path | None = None, batch_size: int | None = None, resume: bool = False,
                 sensors: str = "ideal", core: str | None = None, progress: bool | None = None,
                 batch_fn: Callable = fly_batch) -> dict:
    """Fly seeds first_seed .. first_seed + runs - 1; returns campaign.json's content (also written to `out`).

    progress: None = on stderr (bar on a TTY), False = silent. `batch_fn(spec, seeds) -> records` is the
    task (tests wrap it to inject faults)."""
    from sitl.campaign_progress import CampaignProgress

    spec = FlightSpec(plan=str(Path(plan).resolve()), wind=_wind_spec(wind), controller=controller,
                      params=dict(params or {}), sensors=sensors, core=core)
    seeds = list(range(first_seed, first_seed + runs))
    store = CampaignStore(out)
    ident = identity(spec)
    if resume:
        store.resume(ident)
    else:
        store.start(ident)
    todo = store.pending(seeds)
    if todo:
        warm = (lambda: warm_process(spec, todo[0])) if not scheduler and _warm_pays(spec) else None
        client, cluster, slots = _open_client(workers, scheduler, warm)
        n_slots = max(1, slots())  # (an existing cluster's: asked of its scheduler)
        size = batch_size or default_batch_size(len(todo), n_slots)
        batches = split_batches(todo, size, n_slots, taper=batch_size is None)
        bar = CampaignProgress(len(seeds), len(seeds) - len(todo)) if progress is not False else None

        def on_records(records: list[dict]) -> None:
            store.append(records)
            if bar is not None:
                bar.batch(records)

        try:
            _run_batches(client, spec, batches, batch_fn, on_records, slots)
        finally:
            if bar is not None:
                bar.close()
            client.close()
            if cluster is not None:
                cluster.close()
    return store.write_summary(seeds)


def add_campaign_subparser(subparsers):
    p = subparsers.add_parser("campaign", help="Monte-Carlo flights over seeds (dask.distributed)")
    p.add_argument("plan")
    p.add_argument("--wind", default="none")
    p.add_argument("--controller", default="pid-mpc", choices=["pid", "pid-mpc"])
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--first-seed", type=int, default=1)
    p.add_argument("--workers", type=int, default=2,
                   help="local worker processes (default 2); on Linux forked from this process once it has "
                        "loaded the cached flight kernels (SITL_CAMPAIGN_FORK=0: each started afresh)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing dask scheduler (tcp://host:8786)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE")
    p.add_argument("--params", metavar="FILE")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--batch-size", type=int, default=None, metavar="B",
                   help="seeds per task, flown in one worker process (default: pending flights / "
                        f"(workers x {BATCHES_PER_WORKER}), at most {MAX_DEFAULT_BATCH}; the last 2 x workers batches' "
                        "seeds in quarter batches)")
    p.add_argument("--resume", action="store_true",
                   help="continue the campaign recorded in --out DIR/runs.jsonl: fly only the seeds not recorded")
    p.add_argument("--sensors", default="ideal", choices=["ideal", "realistic"],
                   help="ideal: the true state (the paper's assumption; default); realistic: sensor models + EKF")
    p.add_argument("--core", choices=["python", "numba"], default=None,
                   help="core in the workers: numba or python (default $SITL_CORE or numba)")
    return p


def run_campaign_command(args) -> int:
    from sitl.cli import EXIT_FLIGHT, CliError, load_params, load_plan, make_wind

    load_plan(args.plan)  # refuse a bad plan or wind here, with one line, before any worker starts
    make_wind(args.wind, 0)
    if args.runs < 1 or args.workers < 1:
        raise CliError("--runs and --workers must be at least 1", 2)
    if args.batch_size is not None and args.batch_size < 1:
        raise CliError(f"--batch-size {args.batch_size}: must be at least 1", 2)
    if args.first_seed < 0:
        raise CliError(f"--first-seed {args.first_seed}: must be non-negative", 2)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {out}: not a directory")
    params = load_params(args)
    # (cold, the local workers are spawned and compile side by side: _warm_pays)
    notice_if_cold(args.core or default_core(), "sitl campaign: each worker")
    try:
        result = run_campaign(args.plan, args.wind, args.controller, args.runs, args.workers, args.scheduler,
                              params, args.first_seed, out=out, batch_size=args.batch_size, resume=args.resume,
                              sensors=args.sensors, core=args.core)
    except StoreError as exc:
        raise CliError(f"--resume: {exc}") from None
    except EngineError as exc:
        raise CliError(str(exc)) from None
    except OSError as exc:
        raise CliError(f"--out {out}: {exc.strerror or exc}") from None
    agg = result["aggregate"]
    rms = agg.get("rms_3d") or {}
    failed = f", {agg['failed']} FAILED" if agg["failed"] else ""
    print(f"{args.runs} flights of {Path(args.plan).name} ({args.wind}, {args.controller}): "
          f"{agg['landed']} landed{failed}, rms_3d median {rms.get('median', float('nan')):.4f} m, "
          f"max {rms.get('max', float('nan')):.4f} m -> {out / 'campaign.json'}")
    return EXIT_FLIGHT if agg["failed"] else 0
