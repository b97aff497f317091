"""`drft dem`: the LAMMPS DEM reference, its behaviour maps, its null control and its summary.

`reference`, `map` and `control` compute the missing stages (serially in this process, or
as Dask tasks with `--scheduler`) and export the tables; `summary` lists what a reference
folder holds.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import re
import sys
import time
from pathlib import Path

from ._cli_common import FailedComputation, count, out_folder

__all__ = ["add_commands", "HANDLERS", "FLAGS"]

_TCP = re.compile(r"^tcp://[^\s:/]+:\d{1,5}$")


def _compute_options(
    p: argparse.ArgumentParser, what: str, default_out: str, ranks_of: str = "reference"
) -> None:
    import dem_reference as dem
    from dem_reference._graph import SCHEDULERS

    # The default is the plan's own (`reference` also for the maps, which use its beds).
    ranks = {"reference": dem.REFERENCE_PLAN, "arms": dem.ARM_PLAN, "pad": dem.PAD_PLAN}[ranks_of].ranks
    p.add_argument(
        "--ranks",
        type=int,
        default=ranks,
        help=f"MPI ranks of each LAMMPS run (default {ranks})",
    )
    p.add_argument(
        "--cache",
        type=Path,
        default=None,
        help="stage cache folder (default $DRFT_DEM_CACHE or ~/.cache/drft/dem)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help=f"output folder: new, empty, or a previous export of the same kind (default: {default_out}); "
        "the export adds the cached runs to the ones it holds and touches no other file",
    )
    p.add_argument("--export-only", action="store_true", help=f"compute nothing; export the cached {what}")
    p.add_argument(
        "--replace",
        action="store_true",
        help="keep only the cached runs in --out, dropping the ones the cache lacks (the previous files are "
        "copied to a backup folder beside --out first), also over a damaged export",
    )
    g = p.add_argument_group("where the stages run")
    g.add_argument(
        "--scheduler",
        default="local",
        metavar="{" + ",".join(SCHEDULERS) + ",tcp://HOST:PORT}",
        help="local: a Dask cluster on this machine, cores // ranks workers (default); serial: one stage at "
        "a time in this process, no Dask; slurm, pbs: Dask on batch jobs; tcp://HOST:PORT: a running Dask "
        "scheduler",
    )
    g.add_argument("--workers", type=int, default=None, help="local Dask workers (default cores // ranks)")
    g.add_argument("--queue", default=None, help="batch queue or partition (slurm, pbs)")
    g.add_argument("--cores", type=int, default=None, help="cores per batch job (slurm, pbs; required there)")
    g.add_argument(
        "--memory", default=None, help="memory per batch job, e.g. 16GB (slurm, pbs; required there)"
    )
    g.add_argument(
        "--walltime", default=None, help="walltime per batch job, e.g. 02:00:00 (slurm, pbs; required)"
    )
    g.add_argument("--jobs", type=int, default=None, help="batch jobs to start (slurm, pbs; default 1)")


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add `dem` and its subcommands to the `drft` parser."""
    d = sub.add_parser("dem", help="the LAMMPS DEM reference", description="The bundled DEM reference.")
    dsub = d.add_subparsers(dest="dem_command", required=True, parser_class=type(d))
    r = dsub.add_parser(
        "reference",
        help="regenerate the bundled reference (resumable; hours)",
        description="Compute every missing stage of the reference plan (cached in "
        "$DRFT_DEM_CACHE or ~/.cache/drft/dem) and export the tables.",
    )
    _compute_options(r, "stages", "the bundled data folder")
    _plan_option(r)
    mp = dsub.add_parser(
        "map",
        help="the DEM behaviour maps (speed x angle; resumable; hours)",
        description="Compute the DEM behaviour map's missing impacts (cached like the reference) "
        "and export them to the bundled data folder's maps/.",
    )
    mp.add_argument(
        "--gravity",
        nargs="+",
        choices=["earth", "moon", "bennu"],
        default=None,
        help="only these gravities (default: each map's own)",
    )
    mp.add_argument(
        "--paper",
        action="store_true",
        help="the paper's full maps (3 gravities x 4 gamma_s x 13 speeds x 11 angles x 3 locations) "
        "instead of the bundled sub-grid",
    )
    mp.add_argument(
        "--speeds",
        nargs="+",
        type=float,
        default=None,
        help="Earth impact speeds [m/s], Froude-scaled elsewhere (a custom grid; default the paper's 13)",
    )
    mp.add_argument(
        "--angles",
        nargs="+",
        type=float,
        default=None,
        help="impact angles [deg] (a custom grid; default the paper's 11)",
    )
    mp.add_argument(
        "--gamma-s",
        nargs="+",
        type=float,
        default=None,
        help="gamma_s [J/m^2], the same at every gravity (a custom grid; default the paper's four)",
    )
    mp.add_argument(
        "--locations",
        nargs="+",
        type=float,
        default=None,
        help="impact locations per cell, fractions of the bed width (a custom grid; default 0.3 0.55 0.8)",
    )
    mp.add_argument(
        "--plan",
        action="store_true",
        help="compute nothing: print the impacts, how many are cached, and the predicted core-hours "
        "per gravity and gamma_s (cost model fitted to the measured stages)",
    )
    _compute_options(mp, "impacts", "the bundled maps folder")
    c = dsub.add_parser(
        "control",
        help="the null control of the reference plan (resumable)",
        description="Compute the null-control stages of the reference plan (the Earth bed mapped "
        "by exact similarity to each gravity; tasks labelled 'control ...') and export "
        "the reference tables, control_divergence.csv included.",
    )
    _compute_options(c, "stages", "the bundled data folder")
    a = dsub.add_parser(
        "arms",
        help="why the DEM does not collapse: the arms experiment (resumable; hours)",
        description="Compute the arms experiment (one-factor-at-a-time arms A0-A4 and A12, each an "
        "ensemble of release points at Earth and another gravity from the same bed; "
        "dem_reference.ARM_PLANS: the main series, a second bed seed, L = 2 r_mean, the stiffness arms "
        "with E reached gradually) and export it "
        "to the bundled arms folder.",
    )
    a.add_argument(
        "--series",
        nargs="+",
        default=None,
        metavar="NAME",
        help="just these series of dem_reference.ARM_PLANS (main, seed2, L2r, Eramp, dt2, dt2k, L2r6, big, "
        "bennu, n16, plates6); default: all",
    )
    a.add_argument(
        "--only",
        nargs="+",
        default=None,
        metavar="PREFIX",
        help="just the tasks whose label starts with one of these, e.g. 'arm earth' 'arm A0 moon'",
    )
    _compute_options(a, "arm impacts", "the bundled arms folder", ranks_of="arms")
    _plan_option(a)
    pd_ = dsub.add_parser(
        "pad",
        help="does the disc's calibration transfer to a flat pad? The pad ensemble (resumable)",
        description="Compute the pad experiment (dem_reference.PAD_PLAN: a flat pad of width 2a and "
        "thickness a/2, one rigid clump of discs, released into the reference's Earth bed at Fr 5.5, "
        "20 and 45 deg, at the arms' eight release points) and export it to the bundled pad folder.",
    )
    pd_.add_argument(
        "--only",
        nargs="+",
        default=None,
        metavar="PREFIX",
        help="just the tasks whose label starts with one of these, e.g. 'pad earth angle 20'",
    )
    _compute_options(pd_, "pad impacts", "the bundled pad folder", ranks_of="pad")
    _plan_option(pd_)
    b = dsub.add_parser(
        "bundle-beds",
        help="bundle finished beds of the cache, restored instead of recomputed",
        description="Bundle finished bed stages of the stage cache (their folder names, e.g. "
        "relax-15b5bf1131b494e7) as states in dem_reference/data/states/: a cache that lacks such a "
        "stage restores it, checked as a cached stage is (parameters, seal, checksums), instead of "
        "computing it. For beds that take hours (a Bennu bed at the paper's stiffness).",
    )
    b.add_argument("stages", nargs="+", metavar="STAGE", help="a bed stage folder name in the cache")
    b.add_argument(
        "--cache",
        type=Path,
        default=None,
        help="stage cache folder (default $DRFT_DEM_CACHE or ~/.cache/drft/dem)",
    )
    b.add_argument("--out", type=Path, default=None, help="states folder (default: the bundled one)")
    s = dsub.add_parser("summary", help="list the bundled runs", description="List the bundled DEM runs.")
    s.add_argument("--data", type=Path, default=None, help="reference folder (default: the bundled one)")
    s.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object (non-finite values, such as an infinite Bond number: null)",
    )


def _plan_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--plan",
        action="store_true",
        help="compute nothing: print every task in computing order, whether it is cached, and the "
        "predicted core-hours of what is missing (beds included; cost model measured on the bundled runs)",
    )


def _print_plan(tasks, root, bundled=()) -> int:
    from dem_reference._cost import measure_cost, price_tasks

    table = price_tasks(tasks, root=root, bundled=bundled)
    model = measure_cost(root=root)
    print(
        f"cost model: {model.per_grain_step:.3g} core-s per grain-step ({model.n_impacts} measured impacts), "
        f"impacts run {model.impact_fraction:.2f} of their planned length"
    )
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print(
        f"total: {len(table)} tasks, {int(table['cached'].sum())} cached, {int(table['bundled'].sum())} bundled, "
        f"{table['core_hours'].sum():.3g} core-hours to go"
    )
    return 0


def _progress_printer():
    last = {"t": 0.0, "label": None}

    def progress(label: str, step: int, total: int) -> None:
        now = time.time()
        if label != last["label"] or now - last["t"] > 10 or step >= total:
            last.update(t=now, label=label)
            print(f"  {label}: step {step}/{total} ({100 * step / max(total, 1):.0f}%)", flush=True)

    return progress


def _log(s: str) -> None:
    print(s, flush=True)


def _check_scheduler(args) -> None:
    """Refuse scheduler options that are unknown, out of range or do not apply, before anything runs."""
    from dem_reference._graph import SCHEDULERS
    from drft import ParameterError

    sched = args.scheduler
    if sched not in SCHEDULERS and not _TCP.match(sched):
        raise ParameterError("--scheduler", sched, f"one of {', '.join(SCHEDULERS)} or tcp://HOST:PORT")
    for flag, value in (
        ("--ranks", args.ranks),
        ("--workers", args.workers),
        ("--cores", args.cores),
        ("--jobs", args.jobs),
    ):
        count(flag, value)
    batch = sched in ("slurm", "pbs")
    if args.workers is not None and sched != "local":
        raise ParameterError("--workers", args.workers, "only with --scheduler local")
    for flag, value in (
        ("--queue", args.queue),
        ("--cores", args.cores),
        ("--memory", args.memory),
        ("--walltime", args.walltime),
        ("--jobs", args.jobs),
    ):
        if value is not None and not batch:
            raise ParameterError(flag, value, "only with --scheduler slurm or pbs")
    if batch:
        for flag, value in (
            ("--cores", args.cores),
            ("--memory", args.memory),
            ("--walltime", args.walltime),
        ):
            if value is None:
                raise ParameterError(
                    flag,
                    None,
                    f"a value: --cores, --memory and --walltime are required with --scheduler {sched}",
                )


@contextlib.contextmanager
def _client(args):
    """A Dask client for `--scheduler` (None for serial), closed afterwards with the cluster it started."""
    if args.scheduler == "serial" or args.export_only:
        yield None
        return
    from dem_reference import _graph

    client = _graph.make_client(
        args.scheduler,
        ranks=args.ranks,
        workers=args.workers,
        queue=args.queue,
        cores=args.cores,
        memory=args.memory,
        walltime=args.walltime,
        jobs=args.jobs or 1,
        log=_log,
    )
    try:
        yield client
    finally:
        cluster = getattr(client, "cluster", None) if not args.scheduler.startswith("tcp://") else None
        client.close()
        if cluster is not None:
            cluster.close()


def _cache_to_read(cache: Path | None) -> None:
    """A stage cache that is only read (`--plan`, `--export-only`): a read-only one is fine,
    a file is not (`--cache`, or `$DRFT_DEM_CACHE` when it is not given)."""
    import dem_reference as dem
    from drft import ParameterError

    path = cache if cache is not None else dem.cache_root()
    if path.exists() and not path.is_dir():
        flag = "--cache" if cache is not None else "--cache (default $DRFT_DEM_CACHE)"
        raise ParameterError(flag, str(path), "a stage cache folder (this is an existing file)")


def _check_paths(args):
    """The cache, checked before anything runs (the output folder is `_target`'s)."""
    out = args.out
    cache = args.cache
    if cache is not None and not args.export_only:
        cache = out_folder(cache, "--cache")
    else:
        _cache_to_read(cache)
    return out, cache


def _plan(ranks: int):
    import dem_reference as dem

    return dataclasses.replace(dem.REFERENCE_PLAN, ranks=ranks)


def _command(args) -> str:
    return f"drft dem {args.dem_command}" + (" --export-only" if args.export_only else "")


def _target(args, kind: str, out, cache) -> None:
    """The export target checked before anything is computed (one line and exit 2 if refused)."""
    import dem_reference as dem

    dem.check_export_target(out, kind, root=cache, replace=args.replace)


def _exported(prov: dict, out, what: str) -> None:
    """One line on what the export holds, and what `--replace` removed."""
    rows = prov.get("rows", {})
    cache = sum(len(r.get("cache", [])) for r in rows.values())
    carried = sum(len(r.get("carried", [])) for r in rows.values())
    missing = prov.get("missing", [])
    damaged = len(prov.get("cache_damaged", []))
    unverified = len(prov.get("unverified", []))
    print(
        f"exported to {out}: {cache} rows from the cache, {carried} carried over from the previous export; "
        f"{len(missing)} {what} missing"
        + (f"; {damaged} damaged stages in the cache (provenance.json: cache_damaged)" if damaged else "")
        + (f"; {unverified} cached stages predate checksums (unverified)" if unverified else "")
    )
    replaced = prov.get("replaced")
    if replaced:
        dropped = sum(len(v) for v in replaced.get("dropped", {}).values())
        print(
            f"--replace: dropped {dropped} rows the cache lacks and {len(replaced.get('removed', []))} files; "
            f"the previous files are in {replaced['backup']}"
        )


def _hours(seconds) -> str:
    """A wall time [s] as hours, or what it is when it is not a number."""
    try:
        return f"{float(seconds) / 3600:.2f} h"
    except (TypeError, ValueError):
        return str(seconds)


def _reference(args, only: tuple[str, ...] | None = None) -> int:
    import dem_reference as dem

    plan = _plan(args.ranks)
    if getattr(args, "plan", False):
        missing = set(dem.missing_labels(dem.load_reference(dem.DATA_DIR)["provenance"]))
        bundled = {c.node_id for label, c in dem.plan_tasks(plan) if label not in missing}
        return _print_plan(dem.plan_tasks(plan, only), args.cache, bundled)
    _check_scheduler(args)
    out, cache = _check_paths(args)
    out = out or dem.DATA_DIR
    _target(args, "reference", out, cache)
    failures = []
    if not args.export_only:
        with _client(args) as client:
            failures = dem.run_reference(
                plan, root=cache, progress=_progress_printer(), log=_log, client=client, only=only
            )
    prov = dem.export_reference(plan, root=cache, out=out, replace=args.replace, command=_command(args))
    controls = [m for m in prov.get("missing", []) if m.startswith("control")]
    _exported(prov, out, f"stages ({len(controls)} of the null control)")
    if failures:
        raise FailedComputation(f"{len(failures)} stages failed: " + "; ".join(failures))
    return 0


def _map(args) -> int:
    import dem_reference as dem

    _check_scheduler(args)
    ref_plan = _plan(args.ranks)
    grid = {
        k: tuple(v)
        for k, v in (
            ("speeds_earth", args.speeds),
            ("angles_deg", args.angles),
            ("locations", args.locations),
        )
        if v
    }
    if grid or args.gamma_s:
        # A custom grid: the paper's protocol (MapPlan's defaults) with what was given.
        from drft import PAPER_GAMMA_S

        gammas = args.gamma_s or PAPER_GAMMA_S
        base = [dem.MapPlan(gamma_s=gs, **grid) for gs in gammas]
    else:
        base = dem.PAPER_MAP_PLANS if args.paper else dem.MAP_PLANS
    plans = [
        dataclasses.replace(
            p, reference=ref_plan, **({"gravities": tuple(args.gravity)} if args.gravity else {})
        )
        for p in base
    ]
    if args.plan:
        _cache_to_read(args.cache)
        table = dem.plan_map(plans, root=args.cache)
        cost, fraction, n = dem.measured_cost(args.cache)
        print(
            f"cost model: {cost:.3g} core-s per grain-step, impacts run {fraction:.2f} of their planned steps "
            f"({n} measured impacts{'; none measured: the default' if n == 0 else ''})"
        )
        print(table.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
        print(
            f"total: {int(table['impacts'].sum())} impacts, {int(table['cached'].sum())} cached, "
            f"{table['core_hours'].sum():.3g} core-hours to go (beds not counted)"
        )
        return 0
    out, cache = _check_paths(args)
    out = out or dem.MAP_DIR
    _target(args, "maps", out, cache)
    failures = []
    if not args.export_only:
        with _client(args) as client:
            failures = dem.run_map(plans, root=cache, progress=_progress_printer(), log=_log, client=client)
    prov = dem.export_map(plans, root=cache, out=out, command=_command(args), replace=args.replace)
    _exported(prov, out, "impacts")
    if failures:
        raise FailedComputation(f"{len(failures)} map impacts failed: " + "; ".join(failures))
    return 0


def _fmt(v, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def _summary(args) -> int:
    import dem_reference as dem

    from ._io import json_text
    from .dem_figure import dem_traj_cells

    summary = dem.reference_summary(args.data or dem.DATA_DIR, parameter="--data")
    cells = dem_traj_cells(dem.load_reference(args.data or dem.DATA_DIR, parameter="--data"))
    summary["dem_traj"] = cells.to_dict("records")
    if args.json:
        print(json_text(summary))
        return 0
    print(
        f"LAMMPS {summary['lammps_version']}, exported {summary['date']}, "
        f"total wall {_hours(summary['wall_s_total'])} of the reference's stages"
    )
    nan = float("nan")
    print(f"outcomes by drft's classifier {summary['classifier']} (re-classified now from the trajectories)")
    print("impacts:")
    for i in summary["impacts"]:
        groups = "".join(
            f" {k} {_fmt(i[k], '.3g')}"
            for k in ("pi_e", "pi_eta", "adhesion_elastic", "length")
            if i.get(k) is not None
        )
        arm = (
            f" [{i['arm']}{'' if i.get('impactor_cohesion') in (None, True) else ', impactor cohesionless'}]"
            if i.get("arm")
            else ""
        )
        print(
            f"  {i['gravity']:>6} Bo {i['bond_dem']:<9.3g} gamma_s {i['gamma_s']:<9.4g} J/m^2  loc "
            f"{i['location']:.2f}  Fr {i['froude']:.2f} {i['angle_deg']:.0f} deg  -> {i['outcome'] or '-':<10} "
            f"({i['rows']} rows, max depth {i['max_depth'] * 1e3:.2f} mm){groups}{arm} audit {i.get('audit') or '-'}"
        )
    print("beds:")
    for b in summary["beds"]:
        rest = (
            ""
            if b.get("at_rest") is None
            else (
                f"  {'at rest' if b['at_rest'] else 'NOT at rest'} (rms {_fmt(b['rest_rms_max'], '.3g')} <= "
                f"{_fmt(b['rest_limit'], '.3g')} sqrt(g r_mean))"
            )
        )
        grains = b.get("n_grains")
        print(
            f"  {b.get('gravity', '-'):>6} gamma_s {_fmt(b.get('gamma_s', nan), '<9.4g')} packing "
            f"{_fmt(b.get('packing_fraction', nan), '.3f')}"
            f" ({'-' if grains is None or grains != grains else int(grains)} grains){rest}"
        )
    print(
        f"plates: {summary['plates']} runs; tensile tests: {summary['tensile_tests']}; "
        f"DEM map impacts: {summary['map_impacts']} ({len(summary['map_missing'])} more in the map plans); "
        f"arm impacts: {summary['arm_impacts']} in series {', '.join(summary['arm_series']) or '-'} and "
        f"{summary['arm_plates']} arm plate runs ({len(summary['arm_missing'])} more in the arms plans)"
    )
    print("audit (ok / unaudited / failed) per table:")
    for name, counts in summary["audit"].items():
        bad = sum(v for k, v in counts.items() if k not in ("ok", "unaudited"))
        by_deck = ", ".join(f"deck {k} {v}" for k, v in summary.get("decks", {}).get(name, {}).items())
        print(f"  {name}: {counts.get('ok', 0)} / {counts.get('unaudited', 0)} / {bad}  ({by_deck})")
    for f in summary["failed"]:
        print(
            f"  FAILED {f['table']} {f['run_id']} ({f['audit']}{', series ' + f['series'] if f['series'] else ''})"
        )
    print("the paper's Fig. DEM_traj (paper arm, L = 1 m; location: outcome; the paper's statement):")
    for (gravity, bond), grp in cells.groupby(["gravity", "bond_dem"], sort=False):
        locs = ", ".join(f"{r.location:g}: {r.outcome}" for r in grp.itertuples())
        said = grp["paper_outcome"].iloc[0] or "not stated"
        print(f"  {gravity:>6} Bo {bond:<9.3g} {locs}  (majority {grp['majority'].iloc[0]}; paper {said})")
    rest = ", ".join(f"{e:.3f} at {v} m/s" for v, e in summary["restitution"].items())
    print(
        f"grain-grain restitution (measured): {rest}; the paper's table says {summary['restitution_paper']}"
    )
    if summary["missing"]:
        print(
            f"missing from the plan ({len(summary['missing'])}): " + "; ".join(summary["missing"]),
            file=sys.stdout,
        )
    return 0


def _arms(args) -> int:
    import dem_reference as dem
    from drft import ParameterError

    _check_scheduler(args)
    out, cache = _check_paths(args)
    out = out or dem.ARMS_DIR
    plans = [dataclasses.replace(p, ranks=args.ranks) for p in dem.ARM_PLANS]
    names = [p.name for p in plans]
    if args.series and not set(args.series) <= set(names):
        raise ParameterError(
            "--series", args.series, f"series of dem_reference.ARM_PLANS: {', '.join(names)}"
        )
    only = tuple(args.only) if args.only else None
    series = tuple(args.series) if args.series else None
    if args.plan:
        ref = dem.load_reference(dem.DATA_DIR)
        done = set(ref["arm_runs"]["series"]) if "series" in ref["arm_runs"] else set()
        missing = set(dem.missing_labels(ref["arm_provenance"]))
        bundled = {c.node_id for label, c in dem.arm_tasks(plans, series=tuple(done)) if label not in missing}
        return _print_plan(dem.arm_tasks(plans, only=only, series=series), args.cache, bundled)
    _target(args, "arms", out, cache)
    failures = []
    if not args.export_only:
        with _client(args) as client:
            failures = dem.run_arms(plans, root=cache, client=client, only=only, series=series, log=_log)
    prov = dem.export_arms(plans, root=cache, out=out, command=_command(args), replace=args.replace)
    _exported(prov, out, "stages")
    if failures:
        raise FailedComputation(f"{len(failures)} stages failed: " + "; ".join(failures))
    return 0


def _pad(args) -> int:
    import dem_reference as dem

    _check_scheduler(args)
    out, cache = _check_paths(args)
    out = out or dem.PAD_DIR
    plan = dataclasses.replace(dem.PAD_PLAN, ranks=args.ranks)
    only = tuple(args.only) if args.only else None
    if args.plan:
        # Tasks whose runs the bundled pad export holds (computed elsewhere) are not priced.
        done = dem.load_reference(dem.DATA_DIR)["pad_provenance"].get("tasks", {})
        bundled = {c.node_id for label, c in dem.pad_tasks(plan) if label in done}
        return _print_plan(dem.pad_tasks(plan, only), args.cache, bundled)
    _target(args, "pad", out, cache)
    failures = []
    if not args.export_only:
        with _client(args) as client:
            failures = dem.run_pad(plan, root=cache, client=client, only=only, log=_log)
    prov = dem.export_pad(plan, root=cache, out=out, command=_command(args), replace=args.replace)
    _exported(prov, out, "pad impacts")
    if failures:
        raise FailedComputation(f"{len(failures)} stages failed: " + "; ".join(failures))
    return 0


def _dem(args) -> int:
    if args.dem_command == "arms":
        return _arms(args)
    if args.dem_command == "pad":
        return _pad(args)
    if args.dem_command == "reference":
        return _reference(args)
    if args.dem_command == "control":
        return _reference(args, only=("control",))
    if args.dem_command == "map":
        return _map(args)
    if args.dem_command == "bundle-beds":
        return _bundle_beds(args)
    return _summary(args)


def _bundle_beds(args) -> int:
    import dem_reference as dem
    from dem_reference._cache import cache_root

    root = args.cache if args.cache is not None else cache_root()
    for name in args.stages:
        path = dem.bundle_state(Path(root) / name, args.out)
        _log(f"bundled {name}: {path} ({path.stat().st_size / 1e3:.0f} kB)")
    return 0


HANDLERS: dict = {"dem": _dem}
#: Library parameter names and the flags that set them, per subcommand.
FLAGS = {
    "dem": {
        "scheduler": "--scheduler",
        "cores/memory/walltime": "--cores/--memory/--walltime",
        "data_dir": "--data",
        "out": "--out",
        "ranks": "--ranks",
        "gamma_s": "--gamma-s",
        "locations": "--locations",
        "speeds_earth": "--speeds",
        "speed_earth": "--speeds",
        "angles_deg": "--angles",
        "angle_deg": "--angles",
    }
}
