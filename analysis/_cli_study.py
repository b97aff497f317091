"""`drft scaling`, `drft reproduce`, `drft fit plate` and `drft fit dem`: the study's checks and fits."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._cli_common import FIGURE_FORMATS, headless, out_folder

__all__ = ["add_commands", "HANDLERS", "FLAGS"]


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add `scaling`, `reproduce` and `fit` to the `drft` parser."""
    import drft

    from ._paper import COLLAPSE_ANGLE, COLLAPSE_COHESION_EARTH, COLLAPSE_FROUDE

    d = {"froude": COLLAPSE_FROUDE, "angle_deg": COLLAPSE_ANGLE, "cohesion_earth": COLLAPSE_COHESION_EARTH}
    sc = sub.add_parser(
        "scaling",
        help="Froude/Bond collapse: symbolic and numerical",
        description="Symbolic residual of the scaled equations and numerical collapse across gravities.",
    )
    sc.add_argument(
        "--froude",
        type=float,
        default=None,
        help=f"Froude number of the numerical check (default {d['froude']:g})",
    )
    sc.add_argument(
        "--angle", type=float, default=None, help=f"impact angle [deg] (default {d['angle_deg']:g})"
    )
    sc.add_argument(
        "--cohesion",
        type=float,
        default=None,
        help=f"Earth cohesive traction [Pa] (default {d['cohesion_earth']:g})",
    )
    sc.add_argument("--json", action="store_true", help="print one JSON object (non-finite values: null)")
    rp = sub.add_parser(
        "reproduce",
        help="the study: figures, tables and report.md",
        description="Reproduce the paper's claims from the bundled DEM reference and fresh DRFT runs.",
    )
    rp.add_argument("--quick", action="store_true", help="reduced maps, no calibration (a few minutes)")
    rp.add_argument("--out", type=Path, default=Path("report"), help="report folder (default ./report)")
    rp.add_argument(
        "--format",
        default=FIGURE_FORMATS[0],
        choices=list(FIGURE_FORMATS),
        help=f"figure format (default {FIGURE_FORMATS[0]})",
    )
    fp = sub.add_parser("fit", help="fit coefficients to DEM records", description="Fit DRFT coefficients.")
    fsub = fp.add_subparsers(dest="fit_command", required=True, parser_class=type(fp))
    pl = fsub.add_parser(
        "plate",
        help="alpha and lambda from plate-drag records",
        description="alpha_x, alpha_z and lambda from plate runs: either time series (RUNS: run_id, "
        "speed, height; RECORDS: run_id, depth_centroid, fx, fz) or one table of averaged rows "
        "(--table: depth, speed, force, width, g). Signs: in RECORDS fx, fz are the force of the "
        "grains on the plate along its motion and up (the drag is negative fx); in --table force "
        "is the drag itself (positive). A negative fitted alpha_x is refused.",
    )
    pl.add_argument(
        "runs",
        type=Path,
        nargs="?",
        metavar="RUNS",
        help="plate runs CSV (run_id, speed [m/s], height [m] (plate extent across the motion); "
        "optional g [m/s^2], length [m], plate_froude)",
    )
    pl.add_argument(
        "records",
        type=Path,
        nargs="?",
        metavar="RECORDS",
        help="plate records CSV (run_id, depth_centroid [m], fx, fz [N] on the plate, +x along the "
        "motion, +z up; optional stress_x, stress_z [Pa], steady)",
    )
    pl.add_argument(
        "--table",
        type=Path,
        default=None,
        help="instead of RUNS RECORDS: one averaged row per run, CSV with depth [m] (plate centroid), "
        "speed [m/s], force [N] (the drag, positive), width [m] (plate extent across the motion), "
        "g [m/s^2]; optional length [m] (out of plane, default 1), force_err [N], lift, lift_err [N]",
    )
    pl.add_argument(
        "--plot", type=Path, default=None, help="draw the fit to this figure file (png, pdf, svg)"
    )
    rho_c = drft.Medium().critical_density
    pl.add_argument(
        "--rho-c",
        type=float,
        default=rho_c,
        help=f"critical density [kg/m^3] (default packing x grain density = {rho_c:g})",
    )
    pl.add_argument("--json", action="store_true", help="print one JSON object (non-finite values: null)")
    from .skill import FIT_ITERATIONS, HOLDOUTS, MODEL_FORMS

    dm = fsub.add_parser(
        "dem",
        help="k_alpha, k_lam (and k_coh) from the bundled DEM impact ensembles",
        description="Calibrate DRFT on ensembles of DEM impacts (every impact of a cell: members up to the "
        "null control's divergence time, ensemble means after), one fit per DEM Bond number, with standard "
        "errors; a fit that does not converge is reported as such, without numbers.",
    )
    dm.add_argument(
        "--holdout",
        choices=["none", *HOLDOUTS],
        default="none",
        help="fit only the train split of this hold-out (default none: every impact)",
    )
    dm.add_argument(
        "--max-iterations",
        type=int,
        default=FIT_ITERATIONS,
        help=f"optimiser iterations per fit (default {FIT_ITERATIONS})",
    )
    dm.add_argument(
        "--forms",
        nargs="+",
        choices=list(MODEL_FORMS),
        default=None,
        metavar="MODEL",
        help=f"held-out skill of these models ({', '.join(MODEL_FORMS)}): each fitted on the train split of "
        "--holdout (default none: every hold-out) and scored with the paper's coefficients on both splits; "
        "--out is then the folder of drft_skill.csv, drft_skill_fits.csv and drft_prob.csv "
        "(drft reproduce's tables, which score fit and deep-pull)",
    )
    dm.add_argument(
        "--out",
        type=Path,
        default=None,
        help="also write the table as CSV (with .units.json); with --forms the folder of the skill tables",
    )


def _scaling(args) -> int:
    from ._io import json_text
    from .scaling import scaling_report

    given = {
        k: v
        for k, v in (("froude", args.froude), ("angle_deg", args.angle), ("cohesion_earth", args.cohesion))
        if v is not None
    }
    rep = scaling_report(**given)
    if args.json:
        print(json_text(rep))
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
    print(
        "Any rigid body (outline, alpha(beta, gamma), cohesion profile arbitrary), scaled with a, sqrt(a/g), m g:"
    )
    print(f"  g* system minus g system at equal groups: {rep['body_residual']}")
    print("  groups: " + "; ".join(f"{k} = {v}" for k, v in rep["body_groups"].items()))
    print(
        f"Numerical (Fr {rep['froude']:g}, {rep['angle_deg']:g} deg, c = {rep['cohesion_earth']:g} Pa on Earth):"
    )
    print(f"  Bond-scaled c: max deviation {rep['max_deviation']:.3g} a, outcomes {rep['outcomes']}")
    print(
        f"  unscaled c:    max deviation {rep['max_deviation_unscaled']:.3g} a, outcomes {rep['outcomes_unscaled']}"
    )
    return 0


def _outside_bundle(out: Path) -> None:
    """Refuse a report folder in the bundled DEM reference, which `reproduce` reads."""
    import dem_reference as dem
    from drft import ParameterError

    data = Path(dem.DATA_DIR).resolve()
    target = out.resolve()
    if target == data or data in target.parents:
        raise ParameterError(
            "--out", str(out), f"a folder outside the bundled DEM reference ({data}), which reproduce reads"
        )


def _reproduce(args) -> int:
    from .reproduce import reproduce

    out = out_folder(args.out, "--out")
    _outside_bundle(out)
    headless()
    path = reproduce(out, quick=args.quick, fmt=args.format, log=lambda s: print(s, flush=True))
    print(f"report: {path}")
    return 0


def _fit_dem(args) -> int:
    import dem_reference as dem

    from ._io import check_output_path, write_csv
    from .skill import FIT_UNITS, fit_dem

    if args.max_iterations < 1:
        import drft

        raise drft.ParameterError("--max-iterations", args.max_iterations, "an integer >= 1")
    if args.forms is not None:
        return _fit_dem_forms(args)
    out = check_output_path(args.out, parameter="--out") if args.out is not None else None
    table = fit_dem(
        dem.load_reference(dem.DATA_DIR),
        holdout=None if args.holdout == "none" else args.holdout,
        max_iterations=args.max_iterations,
        log=lambda s: print(s, flush=True),
    )
    for _, r in table.iterrows():
        head = f"Bo {r['bond_dem']:.3g}: {r['n_ensembles']} ensembles, {r['n_impacts']} impacts: "
        if not r["converged"]:
            print(head + f"not converged in {r['iterations']} iterations (no result)")
            continue
        print(
            head + f"k_alpha = {r['k_alpha']:.4g} +- {r['k_alpha_err']:.2g}, k_lam = {r['k_lam']:.4g} +- "
            f"{r['k_lam_err']:.2g}, k_coh = {r['k_coh']:.4g} +- {r['k_coh_err']:.2g}, rms {r['rms']:.3g} a"
        )
    if out is not None:
        write_csv(out, table, FIT_UNITS)
    return 0 if table["converged"].all() else 1


def _fit_dem_forms(args) -> int:
    """`drft fit dem --forms ...`: the held-out skill table of the models (`skill.skill_table`)."""
    import math

    import dem_reference as dem
    import drft

    from ._io import check_output_path
    from .skill import HOLDOUTS, skill_table, write_skill

    if args.out is None:
        raise drft.ParameterError("--out", None, "a folder for the skill tables with --forms")
    out = check_output_path(args.out, parameter="--out", directory=True)
    holdouts = HOLDOUTS if args.holdout == "none" else (args.holdout,)
    skill, fits, prob = skill_table(
        dem.load_reference(dem.DATA_DIR),
        holdouts=holdouts,
        models=tuple(dict.fromkeys(args.forms)),
        max_iterations=args.max_iterations,
        log=lambda s: print(s, flush=True),
    )
    for _, r in skill[skill["split"] == "held-out"].iterrows():
        bo = "inf" if math.isinf(r["bond_dem"]) else f"{r['bond_dem']:.3g}"
        print(
            f"{r['holdout']} held-out {r['model']} Bo {bo}: agreement {r['outcome_agreement']:.2f} "
            f"(ceiling {r['ceiling']:.2f}), rms {r['rms_a']:.2f} a, {r['n_impacts']} impacts"
        )
    for _, r in fits[~fits["converged"].astype(bool)].iterrows():
        print(
            f"{r['holdout']} {r['model']} Bo {r['bond_dem']:.3g}: not converged in {r['iterations']} iterations"
        )
    for path in write_skill(skill, fits, prob, out):
        print(f"wrote {path}")
    return 0 if fits["converged"].astype(bool).all() else 1


def _fit(args) -> int:
    if args.fit_command == "dem":
        return _fit_dem(args)
    from drft import ParameterError

    from ._cli_common import check_outputs, figure_suffix, out_file
    from ._io import json_text, read_table
    from .fitting import PLATE_AVERAGES, PLATE_RECORDS, PLATE_RUNS, fit_plate, fit_plate_table

    if args.table is not None and (args.runs is not None or args.records is not None):
        raise ParameterError("--table", str(args.table), "either --table or RUNS RECORDS, not both")
    if args.table is None and (args.runs is None or args.records is None):
        raise ParameterError("RUNS", args.runs, "RUNS and RECORDS CSV files, or --table AVERAGES.csv")
    plot = out_file(args.plot, "--plot")
    if plot is not None:
        figure_suffix(plot, "--plot")
        inputs = [("--table", args.table)] if args.table else [("RUNS", args.runs), ("RECORDS", args.records)]
        check_outputs([("--plot", plot)], inputs)
    if args.table is not None:
        f = fit_plate_table(read_table(args.table, PLATE_AVERAGES, parameter="--table"), rho_c=args.rho_c)
    else:
        runs = read_table(args.runs, PLATE_RUNS, parameter="RUNS")
        records = read_table(args.records, PLATE_RECORDS, parameter="RECORDS")
        f = fit_plate(runs, records, rho_c=args.rho_c)
    if plot is not None:
        from ._io import save_figure
        from .figures import plate_fits

        headless()
        save_figure(plate_fits({"plate runs": f}), plot, dpi=150)
    per = f.pop("runs")
    if args.json:
        print(json_text({**f, "runs": per}))
        return 0
    print(
        f"alpha_x = {f['alpha_x'] / 1e6:.4g} +- {f['alpha_x_err'] / 1e6:.2g} N/cm^3 (depth slope), "
        f"intercept c_x = {f['c_x']:.4g} +- {f['c_x_err']:.2g} Pa"
    )
    print(
        f"alpha_z = {f['alpha_z'] / 1e6:.4g} +- {f['alpha_z_err'] / 1e6:.2g} N/cm^3, "
        f"intercept c_z = {f['c_z']:.4g} +- {f['c_z_err']:.2g} Pa ({f['alpha_method']})"
    )
    print(f"lambda = {f['lambda']:.4g} +- {f['lambda_err']:.2g}")
    given = "" if f["g_given"] else ", g not given: Earth assumed"
    print(f"zeta(li2013) = {f['zeta_li2013']:.4g} N/m^3 at Earth gravity (bed g = {f['g']:g} m/s^2{given})")
    if plot is not None:
        print(f"figure written to {plot}")
    return 0


HANDLERS: dict = {"scaling": _scaling, "reproduce": _reproduce, "fit": _fit}
#: Library parameter names and the flags that set them, per subcommand.
FLAGS = {
    "scaling": {"froude": "--froude", "angle_deg": "--angle", "cohesion_earth": "--cohesion"},
    "fit": {
        "rho_c": "--rho-c",
        "runs": "RUNS",
        "records": "RECORDS",
        "table": "--table",
        "max_iterations": "--max-iterations",
    },
    "reproduce": {},
}
