"""Further `drft` subcommands (scaling, maps, DEM), registered by `analysis.cli`."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

__all__ = ["FailedComputation", "HANDLERS", "add_commands", "plot_trajectories"]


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
    sc = sub.add_parser("scaling", help="Froude/Bond collapse: symbolic and numerical",
                        description="Symbolic residual of the scaled equations and numerical collapse across gravities.")
    sc.add_argument("--froude", type=float, default=8.0, help="Froude number of the numerical check (default 8)")
    sc.add_argument("--angle", type=float, default=40.0, help="impact angle [deg] (default 40)")
    sc.add_argument("--cohesion", type=float, default=300.0, help="Earth cohesive traction [Pa] (default 300)")
    sc.add_argument("--json", action="store_true", help="print one JSON object")
    mp = sub.add_parser("map", help="behaviour maps with separation lines",
                        description="Behaviour maps over (Fr, angle), rows gravity, columns cohesion, with the "
                                    "paper's and fitted separation lines; writes the figure and its tables.")
    mp.add_argument("--gravity", nargs="+", default=["earth", "moon", "bennu"], help="gravities")
    mp.add_argument("--gamma-s", nargs="+", type=float, default=[0.0, 0.1, 0.2, 1.0],
                    help="gamma_s [J/m^2]; DRFT uses the paper's tensile fit c = sigma(gamma_s) (default paper values)")
    mp.add_argument("--from-csv", type=Path, default=None, help="plot this map table (sweep schema) instead")
    mp.add_argument("--out", type=Path, required=True, help="output folder")
    mp.add_argument("--format", default="png", choices=["png", "pdf", "svg"], help="figure format (default png)")
    ct = sub.add_parser("contours", help="trajectory contours (any trajectories) and depth / run-out maps",
                        description="Without trajectory options: the paper's Figure matlab_implementation "
                                    "(Fr 25.7, 40 deg, c = 0 and 1000 Pa Bond-scaled, three gravities, scaled "
                                    "coordinates) and contour maps of depth and run-out. With --speeds/--froude "
                                    "and --angles (and/or --csv): those trajectories, one panel.")
    ct.add_argument("--out", type=Path, required=True, help="output folder")
    ct.add_argument("--format", default="png", choices=["png", "pdf", "svg"], help="figure format (default png)")
    ct.add_argument("--gravity", nargs="+", default=None, help="gravities (names or m/s^2; default earth)")
    cv = ct.add_mutually_exclusive_group()
    cv.add_argument("--speeds", nargs="+", type=float, default=None, help="impact speeds [m/s]")
    cv.add_argument("--froude", nargs="+", type=float, default=None,
                    help="Froude numbers (default figure: 25.7)")
    ct.add_argument("--angle", "--angles", dest="angles", nargs="+", type=float, default=None,
                    help="impact angles [deg] (default figure: 40)")
    cc = ct.add_mutually_exclusive_group()
    cc.add_argument("--cohesion", nargs="+", type=float, default=None, help="cohesive tractions [Pa] (default 0)")
    cc.add_argument("--bond", nargs="+", type=float, default=None, help="Bond numbers rho g a / c (inf: none)")
    ct.add_argument("--csv", nargs="+", type=Path, default=None,
                    help="trajectory CSVs written by `drft simulate --out` to draw as well")
    ct.add_argument("--si", action="store_true", help="axes in metres (default: scaled, x/a and z/a)")
    ct.add_argument("--outline-every", type=float, default=2.0,
                    help="time between disc outlines [sqrt(a/g)] (default 2)")
    ct.add_argument("--start", default="release", choices=["release", "contact"], help="start of the trajectories")
    from .cli import _medium_args

    _medium_args(ct)
    rp = sub.add_parser("reproduce", help="the study: figures, tables and report.md",
                        description="Reproduce the paper's claims from the bundled DEM reference and fresh DRFT runs.")
    rp.add_argument("--quick", action="store_true", help="reduced maps, no calibration (a few minutes)")
    rp.add_argument("--out", type=Path, default=Path("report"), help="report folder (default ./report)")
    rp.add_argument("--format", default="png", choices=["png", "pdf", "svg"], help="figure format (default png)")
    fp = sub.add_parser("fit", help="fit coefficients to DEM records", description="Fit DRFT coefficients.")
    fsub = fp.add_subparsers(dest="fit_command", required=True, parser_class=type(fp))
    pl = fsub.add_parser("plate", help="alpha and lambda from plate-drag records",
                         description="alpha_x, alpha_z and lambda from plate runs (CSV with run_id, speed, height) "
                                     "and records (CSV with run_id, depth_centroid, fx, fz).")
    pl.add_argument("files", nargs=2, type=Path, metavar="FILE", help="runs.csv records.csv")
    pl.add_argument("--rho-c", type=float, default=0.82 * 2600, help="critical density [kg/m^3] (default 2132)")
    pl.add_argument("--json", action="store_true", help="print one JSON object")
    d = sub.add_parser("dem", help="the LAMMPS DEM reference", description="The bundled DEM reference.")
    dsub = d.add_subparsers(dest="dem_command", required=True, parser_class=type(d))
    r = dsub.add_parser("reference", help="regenerate the bundled reference (resumable; hours)",
                        description="Compute every missing stage of the reference plan (cached in "
                                    "$DRFT_DEM_CACHE or ~/.cache/drft/dem) and export the tables.")
    r.add_argument("--ranks", type=_positive_int("ranks"), default=2, help="MPI ranks (default 2)")
    r.add_argument("--cache", type=Path, default=None, help="stage cache folder")
    r.add_argument("--out", type=Path, default=None, help="output folder (default: the bundled data folder)")
    r.add_argument("--export-only", action="store_true", help="compute nothing; export the cached stages")
    r.add_argument("--replace", action="store_true",
                   help="export even if that drops bundled runs the cache does not hold")
    mp = dsub.add_parser("map", help="the DEM behaviour maps (speed x angle; resumable; hours)",
                         description="Compute the DEM behaviour map's missing impacts (cached like the reference) "
                                     "and export them to the bundled data folder's maps/.")
    mp.add_argument("--gravity", nargs="+", choices=["earth", "moon", "bennu"], default=None,
                    help="only these gravities (default: each map's own)")
    mp.add_argument("--ranks", type=_positive_int("ranks"), default=2, help="MPI ranks (default 2)")
    mp.add_argument("--cache", type=Path, default=None, help="stage cache folder")
    mp.add_argument("--out", type=Path, default=None, help="output folder (default: the bundled maps folder)")
    mp.add_argument("--export-only", action="store_true", help="compute nothing; export the cached impacts")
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
        prov = dem.export_reference(plan, root=args.cache, out=out, replace=args.replace,
                                    command="drft dem reference" + (" --export-only" if args.export_only else ""))
        print(f"exported to {out}; {len(prov['missing'])} stages missing")
        if failures:
            raise FailedComputation(f"{len(failures)} stages failed: " + "; ".join(failures))
        return 0
    if args.dem_command == "map":
        ref_plan = dataclasses.replace(dem.REFERENCE_PLAN,
                                       numerics=dataclasses.replace(dem.REFERENCE_PLAN.numerics, ranks=args.ranks))
        plans = [dataclasses.replace(p, reference=ref_plan,
                                     **({"gravities": tuple(args.gravity)} if args.gravity else {}))
                 for p in dem.MAP_PLANS]
        failures = []
        if not args.export_only:
            failures = dem.run_map(plans, root=args.cache, progress=_progress_printer(),
                                   log=lambda s: print(s, flush=True))
        prov = dem.export_map(plans, root=args.cache, out=args.out or dem.MAP_DIR,
                              command="drft dem map" + (" --export-only" if args.export_only else ""))
        print(f"exported to {args.out or dem.MAP_DIR}; {len(prov['missing'])} impacts missing")
        if failures:
            raise FailedComputation(f"{len(failures)} map impacts failed: " + "; ".join(failures))
        return 0
    summary = dem.reference_summary(args.data or dem.DATA_DIR)
    if args.json:
        print(json.dumps(summary, default=str))
        return 0
    print(f"LAMMPS {summary['lammps_version']}, exported {summary['date']}, total wall {summary['wall_s_total']}")
    print(f"outcomes by drft's classifier {summary.get('classifier')} (re-classified now from the trajectories)")
    print("impacts:")
    for i in summary["impacts"]:
        print(f"  {i['gravity']:>6} Bo {i['bond']:<9.3g} gamma_s {i['gamma_s']:<9.4g} J/m^2  loc {i['location']:.2f}"
              f"  Fr {i['froude']:.2f} {i['angle_deg']:.0f} deg  -> {i['outcome']:<10} ({i['rows']} rows,"
              f" max depth {i['max_depth'] * 1e3:.2f} mm)")
    print("beds:")
    for b in summary["beds"]:
        print(f"  {b['gravity']:>6} gamma_s {b['gamma_s']:<9.4g} packing {b['packing_fraction']:.3f}"
              f" ({int(b['n_grains'])} grains)")
    print(f"plates: {summary['plates']} runs; tensile tests: {summary['tensile_tests']}; "
          f"DEM map impacts: {summary['map_impacts']} ({len(summary['map_missing'])} more in the map plans)")
    rest = ", ".join(f"{e:.3f} at {v} m/s" for v, e in summary["restitution"].items())
    print(f"grain-grain restitution (measured): {rest}; the paper's table says {summary['restitution_paper']}")
    if summary["missing"]:
        print(f"missing from the plan ({len(summary['missing'])}): " + "; ".join(summary["missing"]), file=sys.stdout)
    return 0


def _scaling(args) -> int:
    from .scaling import scaling_report

    rep = scaling_report(froude=args.froude, angle_deg=args.angle, cohesion_earth=args.cohesion)
    if args.json:
        print(json.dumps(rep))
        return 0
    print("Vertical DRFT form:", rep["equation"])
    print("Residual of the g* equation with t* = t sqrt(g/g*), v ~ sqrt(g), alpha ~ g:")
    print(f"  c* = c g*/g (constant Bond number): {rep['symbolic_residual']}")
    print(f"  c* = c (cohesion not scaled):       {rep['symbolic_residual_unscaled']}")
    print(f"  c* = c g/g* (the paper's wording):  {rep['symbolic_residual_paper_text']}")
    print(f"  LaTeX (unscaled): {rep['symbolic_residual_unscaled_latex']}")
    print("Per-element 2D tractions (Fx, Fz, torque), starred minus s^2 x unstarred:")
    print(f"  scaled:   {rep['element_residual']}")
    print(f"  unscaled: {rep['element_residual_unscaled']}")
    print(f"Numerical (Fr {rep['froude']:g}, {rep['angle_deg']:g} deg, c = {rep['cohesion_earth']:g} Pa on Earth):")
    print(f"  Bond-scaled c: max deviation {rep['max_deviation']:.3g} a, outcomes {rep['outcomes']}")
    print(f"  unscaled c:    max deviation {rep['max_deviation_unscaled']:.3g} a, outcomes {rep['outcomes_unscaled']}")
    return 0


def _figure_out(args, name: str) -> Path:
    args.out.mkdir(parents=True, exist_ok=True)
    return args.out / f"{name}.{args.format}"


def _map(args) -> int:
    import pandas as pd

    import drft

    from ._io import save_figure, write_csv
    from .figures import behaviour_maps
    from .separation import published_lines_on_grid
    from .tables import SWEEP_UNITS, run_sweep

    if args.from_csv is not None:
        df = pd.read_csv(args.from_csv)
    else:
        cohesions = [drft.tensile_strength_fit(g) for g in args.gamma_s]
        df = run_sweep(args.gravity, cohesions, progress=True)
    fig = behaviour_maps(df)
    path = save_figure(fig, _figure_out(args, "behaviour_maps"), dpi=150)
    write_csv(args.out / "behaviour_maps.csv", df, SWEEP_UNITS)
    write_csv(args.out / "separation_fits.csv", pd.DataFrame(fig.fits))
    speeds = sorted(df["speed"].unique())
    lines = [published_lines_on_grid(float(m["g"].iloc[0]), float(gs), m["speed"].unique(), m["angle_deg"].unique())
             for (grav, gs), m in df.groupby(["gravity", "gamma_s"])]
    write_csv(args.out / "published_lines.csv", pd.DataFrame(lines))
    print(f"figure {path}; tables in {args.out} ({len(df)} cases, {len(speeds)} speeds)")
    for row in lines:
        print(f"  g {row['g']:g} gamma_s {row['gamma_s']:.3g}: pi5 {row['pi5_min']:.3g}..{row['pi5_max']:.3g}; "
              f"published lines real on {100 * row['fraction_real_rc']:.0f}% (rc) / "
              f"{100 * row['fraction_real_ro']:.0f}% (ro) of the speeds")
    return 0


def plot_trajectories(trajs, labels, path: Path, *, csvs=(), si: bool = False, outline_every: float = 2.0,
                      title: str | None = None):
    """One figure of DRFT trajectories (and trajectory CSVs); returns the drawn table."""
    import matplotlib.pyplot as plt

    from ._io import save_figure
    from .figures import trajectory_panel

    curves = [{"t": tr.t, "x": tr.state[:, 0], "z": tr.state[:, 1], "phi": tr.state[:, 2], "radius": tr.radius,
               "g": tr.g, "label": lab} for tr, lab in zip(trajs, labels, strict=True)]
    curves += list(csvs)
    fig, ax = plt.subplots(figsize=(9, 3.4))
    table = trajectory_panel(ax, curves, si=si, outline_every=outline_every)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    save_figure(fig, Path(path), dpi=150)
    plt.close(fig)
    return table


def _csv_curve(path: Path, g: float, radius: float) -> dict:
    import pandas as pd

    import drft

    if not path.exists():
        raise drft.ParameterError("csv", str(path), "an existing trajectory CSV (drft simulate --out)")
    df = pd.read_csv(path)
    need = ["t", "x", "z", "phi"]
    if not set(need) <= set(df.columns) or len(df) == 0:
        raise drft.ParameterError("csv", str(path), "a CSV with columns t,x,z,phi,u,w,omega")
    return {"t": df["t"].to_numpy(), "x": df["x"].to_numpy(), "z": df["z"].to_numpy(), "phi": df["phi"].to_numpy(),
            "radius": radius, "g": g, "label": path.name, "ls": "--"}


def _contours(args) -> int:
    import equinox as eqx

    import drft

    from ._io import save_figure, write_csv
    from .cli import _impactor_medium
    from .figures import depth_runout_maps, trajectory_contours
    from .tables import SWEEP_UNITS, run_sweep

    own = any(v is not None for v in (args.speeds, args.csv, args.gravity, args.cohesion, args.bond)) or (
        args.froude is not None and len(args.froude) > 1) or (args.angles is not None and len(args.angles) > 1)
    if not own:
        fig = trajectory_contours(froude=args.froude[0] if args.froude else 25.7,
                                  angle_deg=args.angles[0] if args.angles else 40.0)
        p1 = save_figure(fig, _figure_out(args, "trajectory_contours"), dpi=150)
        write_csv(args.out / "trajectory_contours.csv", fig.table,
                  {"cohesion_earth": "Pa", "t_scaled": "sqrt(a/g)", "x_scaled": "a", "z_scaled": "a"})
        df = run_sweep(["earth"], [0.0, 1000.0], progress=True, stop_when_decided=False)
        fig2 = depth_runout_maps(df)
        p2 = save_figure(fig2, _figure_out(args, "depth_runout"), dpi=150)
        write_csv(args.out / "depth_runout.csv", df, SWEEP_UNITS)
        print(f"figures {p1}, {p2}; tables in {args.out}")
        return 0
    impactor, medium = _impactor_medium(args)
    gravities = [drft.resolve_gravity(g) for g in (args.gravity or ["earth"])]
    trajs, labels = [], []
    if args.speeds is not None or args.froude is not None or args.angles is not None:
        if args.angles is None:
            raise drft.ParameterError("angles", None, "one or more impact angles [deg] with --speeds/--froude")
        for g in gravities:
            speeds = args.speeds if args.speeds is not None else [
                drft.speed_from_froude(drft._errors.check_positive("froude", f), g, impactor.radius)
                for f in (args.froude or [])]
            if not speeds:
                raise drft.ParameterError("speeds", None, "--speeds or --froude with --angles")
            if args.bond is not None:
                cohesions = []
                for bo in args.bond:
                    if not bo > 0:
                        raise drft.ParameterError("bond", bo, "> 0 (inf for no cohesion)")
                    cohesions.append(drft.traction_from_bond(bo, g, impactor.radius, impactor.density))
            else:
                cohesions = args.cohesion or [0.0]
            for c in cohesions:
                med = eqx.tree_at(lambda m: m.cohesion, medium, c)
                drft.Medium.__check_init__(med)
                for v in speeds:
                    for ang in args.angles:
                        tr = drft.simulate(gravity=g, speed=v, angle_deg=ang, impactor=impactor, medium=med,
                                           start=args.start)
                        trajs.append(tr)
                        labels.append(f"{drft.gravity_name(g)} Fr {drft.froude(v, g, impactor.radius):.3g} "
                                      f"{ang:g} deg c {c:.3g} Pa: {tr.outcome}")
    csvs = [_csv_curve(p, gravities[0], impactor.radius) for p in (args.csv or [])]
    path = _figure_out(args, "trajectories")
    table = plot_trajectories(trajs, labels, path, csvs=csvs, si=args.si, outline_every=args.outline_every)
    write_csv(args.out / "trajectories.csv", table, {"t_scaled": "sqrt(a/g)", "x_scaled": "a", "z_scaled": "a",
                                                     "t": "s", "x": "m", "z": "m", "phi": "rad"})
    print(f"figure {path}; table {args.out / 'trajectories.csv'} ({len(trajs) + len(csvs)} trajectories)")
    return 0


def _reproduce(args) -> int:
    from .reproduce import reproduce

    path = reproduce(args.out, quick=args.quick, fmt=args.format, log=lambda s: print(s, flush=True))
    print(f"report: {path}")
    return 0


def _fit(args) -> int:
    import pandas as pd

    import drft

    from .fitting import fit_plate

    runs_path, rec_path = args.files
    for p in (runs_path, rec_path):
        if not p.exists():
            raise drft.ParameterError("FILE", str(p), "an existing CSV file")
    f = fit_plate(pd.read_csv(runs_path), pd.read_csv(rec_path), rho_c=drft._errors.check_positive("rho_c", args.rho_c))
    per = f.pop("runs")
    if args.json:
        print(json.dumps({**f, "runs": per.to_dict("records")}))
    else:
        print(f"alpha_x = {f['alpha_x'] / 1e6:.4g} +- {f['alpha_x_err'] / 1e6:.2g} N/cm^3, "
              f"alpha_z = {f['alpha_z'] / 1e6:.4g} +- {f['alpha_z_err'] / 1e6:.2g} N/cm^3, "
              f"lambda = {f['lambda']:.4g} +- {f['lambda_err']:.2g}, zeta(li2013) = {f['zeta_li2013']:.4g} N/m^3")
    return 0


HANDLERS: dict = {"reproduce": _reproduce, "fit": _fit, "dem": _dem, "scaling": _scaling, "map": _map, "contours": _contours}
