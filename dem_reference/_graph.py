"""The stage graph of a DEM plan, and its execution: in this process, or on Dask.

A plan (the reference, a map) is a set of `StageCall`s: a pipeline function, its
arguments, and the call whose stage it starts from. Every stage is content-addressed in
the cache (`_cache._stage`), so executing a call twice, here or on two workers at once,
computes it at most twice and stores it once; a finished stage is never redone and a stage
whose worker died leaves only a temporary folder, so it is redone.

Executors:
- `run_serial`: one stage at a time in this process (each LAMMPS run in a worker process,
  with the call's `ranks` MPI ranks);
- `run_dask`: the graph as Dask tasks with their real dependencies on any
  `distributed.Client` (a `LocalCluster`, a running scheduler, or a dask-jobqueue cluster;
  `make_client`). Dask reschedules the tasks of a worker that dies; nothing here retries.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ._cache import Progress, Stage, StageMissing, cache_root, mpi_ranks, pinned_deck
from ._engine import DemError
from ._params import Numerics, as_record, stable_hash

__all__ = [
    "StageCall",
    "execute",
    "run_serial",
    "run_dask",
    "run_calls",
    "make_client",
    "jobqueue_cluster",
    "SCHEDULERS",
]

#: The pipeline functions a stage runs (the prefixes of their Dask keys).
STAGE_FUNCTIONS = (
    "settle_bed",
    "change_gravity",
    "add_cohesion",
    "similar_bed",
    "relax_bed",
    "ramp_gravity",
    "run_impact",
    "run_plate",
    "run_tensile",
)

#: `--scheduler` values besides a `tcp://host:port` address.
SCHEDULERS = ("serial", "local", "slurm", "pbs")


@dataclass(frozen=True, eq=False)
class StageCall:
    """One stage of a plan, not yet executed.

    Attributes:
        fn: the pipeline function (`settle_bed`, `change_gravity`, `add_cohesion`,
            `similar_bed`, `run_impact`, `run_plate`, `run_tensile`).
        parent: the call whose stage `fn` starts from (None for `settle_bed`).
        args: positional arguments after the parent stage.
        kwargs: keyword arguments (without `root` and `progress`, which the executor gives).
        deck: the deck version the stage is keyed with (None: this code's; `pin_deck`).
        ranks: MPI ranks LAMMPS runs the stage with (the plan's `ranks`; the executor sets
            `mpi_ranks`); how it runs, not what it computes, so never in the stage's key.
    """

    fn: Callable[..., Stage]
    parent: StageCall | None
    args: tuple = ()
    kwargs: dict[str, Any] = field(default_factory=dict)
    deck: int | None = None
    ranks: int = 1

    @property
    def node_id(self) -> str:
        """A stable name of the call: function, arguments and parent (a Dask key)."""
        cached = self.__dict__.get("_node_id")
        if cached is None:
            record = {
                "fn": self.fn.__name__,
                # The ranks were a field of `Numerics` when these ids were first given: they
                # stay in the numerics' record so that every id stays as it was.
                "args": [
                    {**as_record(a), "ranks": self.ranks} if isinstance(a, Numerics) else as_record(a)
                    for a in self.args
                ],
                "kwargs": as_record(self.kwargs),
                "parent": self.parent.node_id if self.parent else None,
                # Only when pinned, so the ids of calls of the current deck stay as they were.
                **({"deck": self.deck} if self.deck is not None else {}),
            }
            cached = f"{self.fn.__name__}-{stable_hash(record)}"
            object.__setattr__(self, "_node_id", cached)
        return cached

    def chain(self) -> list[StageCall]:
        """This call and its ancestors, oldest first."""
        out, call = [], self
        while call is not None:
            out.append(call)
            call = call.parent
        return out[::-1]


def execute(
    call: StageCall, parent: Stage | None, root: Path | None = None, progress: Progress | None = None
) -> Stage:
    """Run (or find in the cache) one stage, given its parent's stage (keyed with the
    call's pinned deck version, if any: `pinned_deck`)."""
    kw = {**call.kwargs, "root": root, "progress": progress}
    with pinned_deck(call.deck), mpi_ranks(call.ranks):
        if call.parent is None:
            return call.fn(*call.args, **kw)
        return call.fn(parent, *call.args, **kw)


def pin_deck(call: StageCall, deck: int | None, memo: dict | None = None) -> StageCall:
    """`call` and its ancestors keyed with deck version `deck` (shared ancestors stay shared
    through `memo`, keyed by each call's node id as given, and its ranks).

    The memo is keyed by content, never by `id(call)`: a caller's calls may be freed once
    pinned, and a new call at a freed address would be handed another call's pinned copy
    (it happened: one plate drag got its sibling's speed, depending on the allocator)."""
    if deck is None:
        return call
    memo = {} if memo is None else memo
    # The ranks too: a node id holds them only where a `Numerics` argument does.
    key = (call.node_id, call.ranks)
    if key not in memo:
        parent = pin_deck(call.parent, deck, memo) if call.parent is not None else None
        memo[key] = StageCall(call.fn, parent, call.args, call.kwargs, deck, call.ranks)
    return memo[key]


def run_serial(
    call: StageCall, memo: dict[str, Any], root: Path | None = None, progress: Progress | None = None
) -> Stage:
    """Execute a call and its ancestors in this process; `memo` (node_id -> Stage or the
    exception it raised) spares repeated work across calls.

    Raises:
        DemError, StageMissing: from this stage or an ancestor (re-raised for every call
            that needs a failed stage).
    """
    for c in call.chain():
        if c.node_id in memo:
            continue
        parent = memo[c.parent.node_id] if c.parent is not None else None
        if isinstance(parent, BaseException):
            memo[c.node_id] = parent
            continue
        try:
            memo[c.node_id] = execute(c, parent, root, progress)
        except (DemError, StageMissing) as exc:
            memo[c.node_id] = exc
    out = memo[call.node_id]
    if isinstance(out, BaseException):
        raise out
    return out


def run_dask(
    calls: Sequence[tuple[str, StageCall]],
    client,
    *,
    root: Path | None = None,
    log: Callable[[str], None] = print,
) -> tuple[dict[str, Stage], list[str]]:
    """Execute labelled calls as Dask tasks with their dependencies; return the stages by
    label and the failures (`label: message`).

    Each stage is one task keyed by its `node_id`, so a bed shared by many impacts is
    computed once. Progress: one line per finished task with its wall time and an ETA
    from the mean task time so far.
    """
    from distributed import as_completed

    from ._cache import lookup_only

    root = Path(root) if root is not None else cache_root()
    # A stage is content-addressed within one cache: the key names the cache too, or a
    # cluster that still holds a result would hand it to a run on another cache.
    where = stable_hash({"root": str(root.resolve())})[:8]
    # Stages already in the cache are read here and never become tasks: as tasks they
    # finish in milliseconds, Dask then judges every task of that function too short to
    # move, and a stage whose parent sits on a busy worker waits there while another
    # worker idles (measured: 8 impacts queued behind a 50-minute bed). A cached parent is
    # handed to its children as a plain value, so they can start on any worker.
    cached: dict[str, Any] = {}
    with lookup_only():
        for _, call in calls:
            with contextlib.suppress(DemError, StageMissing):
                run_serial(call, cached, root)
    futures: dict[str, Any] = {}

    def submit(call: StageCall, priority: int):
        if call.node_id not in futures:
            if isinstance(cached.get(call.node_id), Stage):
                futures[call.node_id] = cached[call.node_id]
            else:
                parent = submit(call.parent, priority) if call.parent is not None else None
                futures[call.node_id] = client.submit(
                    execute, call, parent, root, key=f"{call.node_id}-{where}", pure=False, priority=priority
                )
        return futures[call.node_id]

    # The plan's order is its priority (partial results are most useful in that order);
    # Dask alone would start whatever is ready, a costly late stage as soon as any other.
    wanted = {label: submit(call, len(calls) - k) for k, (label, call) in enumerate(calls)}
    stages: dict[str, Stage] = {label: f for label, f in wanted.items() if isinstance(f, Stage)}
    labels = {f.key: label for label, f in wanted.items() if not isinstance(f, Stage)}
    tasks = [f for f in futures.values() if not isinstance(f, Stage)]
    log(f"{len(futures) - len(tasks)} stages found in the cache; {len(tasks)} to compute")
    failures: list[str] = []
    t0, done, total = time.time(), 0, len(tasks)
    for fut in as_completed(tasks):
        done += 1
        eta = (time.time() - t0) / done * (total - done)
        name = labels.get(fut.key, fut.key)
        if fut.status == "error":
            exc = fut.exception()
            if name in wanted:
                failures.append(f"{name}: {exc}")
            log(f"[{done}/{total}] FAILED {name}: {exc}")
            continue
        st = fut.result()
        if name in wanted:
            stages[name] = st
        log(
            f"[{done}/{total}] done {name} [{st.kind} {st.key}] stage wall {st.info['wall_s']:.0f} s, "
            f"ETA {eta / 60:.1f} min"
        )
    return stages, failures


def run_calls(
    calls: Sequence[tuple[str, StageCall]],
    *,
    root: Path | None = None,
    client=None,
    progress: Progress | None = None,
    log: Callable[[str], None] = print,
) -> list[str]:
    """Execute labelled calls (`run_dask` with a `client`, else `run_serial` one after
    another, logging each with an ETA); return the failures (`label: message`), never
    stopping at one. Every plan's `run_*` goes through here."""
    if client is not None:
        return run_dask(calls, client, root=root, log=log)[1]
    memo: dict[str, Any] = {}
    failures = []
    start, computed = time.time(), 0
    for i, (label, call) in enumerate(calls, 1):
        t0 = time.time()
        try:
            st = run_serial(call, memo, root, progress)
        except DemError as exc:
            failures.append(f"{label}: {exc}")
            log(f"[{i}/{len(calls)}] FAILED {label}: {exc}")
            continue
        took = time.time() - t0
        computed += took > 1.0  # found in the cache: no time
        eta = (time.time() - start) / max(computed, 1) * (len(calls) - i) if computed else 0.0
        log(
            f"[{i}/{len(calls)}] done {label} [{st.kind} {st.key}] in {took:.0f} s, ETA {eta / 60:.0f} min (at most)"
        )
    return failures


def make_client(
    scheduler: str = "local",
    *,
    ranks: int = 1,
    workers: int | None = None,
    queue: str | None = None,
    cores: int | None = None,
    memory: str | None = None,
    walltime: str | None = None,
    jobs: int = 1,
    log: Callable[[str], None] = print,
):
    """A `distributed.Client` for `scheduler`.

    Arguments:
        scheduler: `local` (a `LocalCluster` on this machine), `tcp://host:port` (a running
            Dask scheduler), or `slurm` / `pbs` (a dask-jobqueue cluster of `jobs` batch jobs).
        ranks: MPI ranks of each LAMMPS run; a local cluster gets cores // ranks workers of
            one thread each, so the ranks of concurrent runs do not share cores.
        workers: number of local workers (default cores // ranks).
        queue, cores, memory, walltime: batch job options (`slurm`, `pbs`): queue or
            partition, cores and memory per job (e.g. "16GB"), walltime ("02:00:00").
        jobs: batch jobs to start.

    Raises:
        drft.ParameterError: an unknown scheduler, or batch options missing.
    """
    import dask
    from distributed import Client, LocalCluster

    from drft._errors import ParameterError

    if scheduler == "local":
        n = workers or max(1, (os.cpu_count() or 1) // max(1, ranks))
        # Until a stage of a kind has finished, Dask guesses 0.5 s for it and will not move
        # such a task to an idle worker; a DEM stage takes minutes.
        dask.config.set(
            {"distributed.scheduler.default-task-durations": dict.fromkeys(STAGE_FUNCTIONS, "60s")}
        )
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0")
        client = Client(cluster)
    elif scheduler.startswith("tcp://"):
        client = Client(scheduler)
    elif scheduler in ("slurm", "pbs"):
        if not (cores and memory and walltime):
            raise ParameterError(
                "cores/memory/walltime",
                (cores, memory, walltime),
                f"all three given for --scheduler {scheduler}",
            )
        cluster = jobqueue_cluster(
            scheduler, queue=queue, cores=cores, memory=memory, walltime=walltime, ranks=ranks
        )
        cluster.scale(jobs=jobs)
        client = Client(cluster)
    else:
        raise ParameterError("scheduler", scheduler, f"one of {SCHEDULERS[1:]} or tcp://HOST:PORT")
    if client.dashboard_link:
        log(f"Dask dashboard: {client.dashboard_link}")
    return client


def jobqueue_cluster(kind: str, *, queue: str | None, cores: int, memory: str, walltime: str, ranks: int = 1):
    """A dask-jobqueue cluster (`slurm` or `pbs`), not yet scaled: each batch job runs
    cores // ranks Dask workers of one thread, so every LAMMPS run has `ranks` cores for its
    MPI ranks. `cluster.job_script()` shows what would be submitted."""
    import dask_jobqueue

    workers = max(1, cores // max(1, ranks))
    # Dask sees `workers` cores (one thread each); the batch system reserves all `cores`.
    if kind == "slurm":
        return dask_jobqueue.SLURMCluster(
            queue=queue, cores=workers, processes=workers, memory=memory, walltime=walltime, job_cpu=cores
        )
    return dask_jobqueue.PBSCluster(
        queue=queue,
        cores=workers,
        processes=workers,
        memory=memory,
        walltime=walltime,
        resource_spec=f"select=1:ncpus={cores}:mem={memory}",
    )


def cost_model(stages: Iterable[Stage]) -> dict[str, float]:
    """Seconds per (grain x step) for each stage kind, from measured stages' `wall_s`,
    `steps` (planned bound) and grain count: the median over stages of that kind."""
    per: dict[str, list[float]] = {}
    for st in stages:
        i = st.info
        n, steps = i.get("n_grains"), i.get("steps")
        if n and steps:
            per.setdefault(st.kind, []).append(i["wall_s"] / (n * steps))
    return {k: sorted(v)[len(v) // 2] for k, v in per.items() if v and all(math.isfinite(x) for x in v)}
