"""Further `drft` subcommands (scaling, maps, DEM), registered by `analysis.cli`."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

__all__ = ["FailedComputation", "HANDLERS", "add_commands"]


class FailedComputation(RuntimeError):
    """A computation failed (a LAMMPS error, say); the CLI exits 1 with this message."""


def _positive_int(name: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {text!r} is invalid; accepted: integer >= 1") from None
        if value < 1:
            raise argparse.ArgumentTypeError(f"{name} = {value!r} is invalid; accepted: integer >= 1")
        return value

    return parse


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add the subcommands of this module to the `drft` parser."""
    d = sub.add_parser("dem", help="the LAMMPS DEM reference", description="The bundled DEM reference.")
    dsub = d.add_subparsers(dest="dem_command", required=True, parser_class=type(d))
    r = dsub.add_parser("reference", help="regenerate the bundled reference (resumable; hours)",
                        description="Compute every missing stage of the reference plan (cached in "
                                    "$DRFT_DEM_CACHE or ~/.cache/drft/dem) and export the tables.")
    r.add_argument("--ranks", type=_positive_int("ranks"), default=2, help="MPI ranks (default 2)")
    r.add_argument("--cache", type=Path, default=None, help="stage cache folder")
    r.add_argument("--out", type=Path, default=None, help="output folder (default: the bundled data folder)")
    r.add_argument("--export-only", action="store_true", help="compute nothing; export the cached stages")
    s = dsub.add_parser("summary", help="list the bundled runs", description="List the bundled DEM runs.")
    s.add_argument("--data", type=Path, default=None, help="reference folder (default: the bundled one)")
    s.add_argument("--json", action="store_true", help="print one JSON object")


def _progress_printer():
    last = {"t": 0.0, "label": None}

    def progress(label: str, step: int, total: int) -> None:
        now = time.time()
        if label != last["label"] or now - last["t"] > 10 or step >= total:
            last.update(t=now, label=label)
            print(f"  {label}: step {step}/{total} ({100 * step / max(total, 1):.0f}%)", flush=True)

    return progress


def _dem(args) -> int:
    import dataclasses

    import dem_reference as dem

    if args.dem_command == "reference":
        plan = dataclasses.replace(dem.REFERENCE_PLAN,
                                   numerics=dataclasses.replace(dem.REFERENCE_PLAN.numerics, ranks=args.ranks))
        out = args.out or dem.DATA_DIR
        failures = []
        if not args.export_only:
            failures = dem.run_reference(plan, root=args.cache, progress=_progress_printer(),
                                         log=lambda s: print(s, flush=True))
        prov = dem.export_reference(plan, root=args.cache, out=out,
                                    command="drft dem reference" + (" --export-only" if args.export_only else ""))
        print(f"exported to {out}; {len(prov['missing'])} stages missing")
        if failures:
            raise FailedComputation(f"{len(failures)} stages failed: " + "; ".join(failures))
        return 0
    summary = dem.reference_summary(args.data or dem.DATA_DIR)
    if args.json:
        print(json.dumps(summary, default=str))
        return 0
    print(f"LAMMPS {summary['lammps_version']}, exported {summary['date']}, total wall {summary['wall_s_total']}")
    print("impacts:")
    for i in summary["impacts"]:
        print(f"  {i['gravity']:>6} Bo {i['bond']:<9.3g} gamma_s {i['gamma_s']:<9.4g} J/m^2  loc {i['location']:.2f}"
              f"  Fr {i['froude']:.2f} {i['angle_deg']:.0f} deg  -> {i['outcome']:<10} ({i['rows']} rows,"
              f" max depth {i['max_depth'] * 1e3:.2f} mm)")
    print("beds:")
    for b in summary["beds"]:
        print(f"  {b['gravity']:>6} gamma_s {b['gamma_s']:<9.4g} packing {b['packing_fraction']:.3f}"
              f" ({int(b['n_grains'])} grains)")
    print(f"plates: {summary['plates']} runs; tensile tests: {summary['tensile_tests']}")
    rest = ", ".join(f"{e:.3f} at {v} m/s" for v, e in summary["restitution"].items())
    print(f"grain-grain restitution (measured): {rest}; the paper's table says {summary['restitution_paper']}")
    if summary["missing"]:
        print(f"missing from the plan ({len(summary['missing'])}): " + "; ".join(summary["missing"]), file=sys.stdout)
    return 0


HANDLERS: dict = {"dem": _dem}
