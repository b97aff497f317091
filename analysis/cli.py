"""The `drft` command line: parses arguments and calls library functions, nothing more.

Subcommands: `simulate` and `sweep` (here), `map` and `contours` (`analysis._cli_maps`),
`scaling`, `reproduce` and `fit` (`analysis._cli_study`), `dem` (`analysis._cli_dem`).

Exit codes (`analysis._cli_common.run_command`, the same for every subcommand): 0 done; 2
bad input, with one line naming the command-line parameter, its value as typed and the
accepted range (outputs and inputs are checked before anything is computed: every output
path is tried, and none may replace an input or another output); 1 a failed computation,
or an output that could not be written (a full disk), with one line and no file left
behind; 130 / 143 stopped by SIGINT / SIGTERM, within about a second, with one line saying
what was written (`analysis._entry`); 141 stdout is a closed pipe (`drft ... | head -1`),
silently. `--json` output is
strict JSON: non-finite values (an infinite Bond number, a contact that never happened)
are written as `null`.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from ._cli_common import (
    BOND_HELP,
    MEDIUM_FLAGS,
    FailedComputation,
    body_from,
    check_outputs,
    cohesion_from_bond,
    csv_outputs,
    envelope_warning,
    escape_args,
    escape_from,
    figure_suffix,
    given_as,
    headless,
    medium_args,
    medium_from,
    out_file,
    progress_bar,
)

__all__ = ["main", "FailedComputation"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse prints usage + message)
        raise _UsageError(f"{self.prog}: error: {message}")


class _UsageError(Exception):
    pass


def _enable_compile_cache() -> None:
    import jax

    from ._entry import cache_folder

    env = os.environ.get("DRFT_JAX_CACHE")
    cache = Path(env) if env else cache_folder("jax")
    if cache is None:  # no home folder: compile every time rather than create one
        return
    try:
        cache.mkdir(parents=True, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", str(cache))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    except (OSError, AttributeError):  # a read-only home only costs compile time
        pass


def _add_commands(sub) -> None:
    import drft

    s = sub.add_parser(
        "simulate", help="one impact", description="Integrate one impact and print its summary."
    )
    s.add_argument(
        "--gravity",
        default="earth",
        help=f"a body ({', '.join(drft.BODIES)}) or g with an optional unit, e.g. 1.1e-4m/s^2 "
        "(plain numbers: m/s^2; default earth)",
    )
    sp = s.add_mutually_exclusive_group(required=True)
    sp.add_argument("--speed", type=float, help="impact speed [m/s] at the given gravity")
    sp.add_argument("--froude", type=float, help="Froude number v / sqrt(g a) [-]")
    s.add_argument(
        "--angle", type=float, required=True, help="impact angle from the horizontal [deg], in (0, 90]"
    )
    sc = s.add_mutually_exclusive_group()
    sc.add_argument("--cohesion", type=float, help="cohesive traction c [Pa] (default 0)")
    sc.add_argument("--bond", type=float, help=f"{BOND_HELP} (inf: cohesionless)")
    s.add_argument(
        "--start",
        default="release",
        choices=["release", "contact"],
        help="start 2 cm above the surface (release) or at first contact",
    )
    medium_args(s)
    escape_args(s)
    s.add_argument(
        "--no-sensitivity",
        action="store_true",
        help="skip the two extra solves (speed and angle changed by 1e-6) that flag a sensitive case",
    )
    s.add_argument("--out", type=Path, help="write the trajectory as CSV t,x,z,phi,u,w,omega (SI)")
    s.add_argument(
        "--forces", action="store_true", help="add the force history fx, fz [N/m] to the --out table"
    )
    s.add_argument(
        "--dt",
        type=float,
        default=None,
        help=f"output time step [s], at most the trajectory's duration (default: "
        f"{drft.SolverSettings().n_save} rows over each contact phase, flights sampled too)",
    )
    s.add_argument(
        "--plot", type=Path, default=None, help="draw the trajectory to this figure file (png, pdf, svg)"
    )
    s.add_argument("--json", action="store_true", help="print one JSON object (non-finite values: null)")

    w = sub.add_parser(
        "sweep",
        help="a behaviour-map grid (default: the paper's)",
        description="Speeds x angles per gravity and cohesion (default: the paper's Earth speeds, "
        "Froude-scaled, x its angles); each trajectory stops once its outcome is certain.",
    )
    w.add_argument(
        "--gravity",
        nargs="+",
        default=["earth", "moon", "bennu"],
        help="gravities: bodies (drft.BODIES) or g with an optional unit (plain numbers: m/s^2)",
    )
    wv = w.add_mutually_exclusive_group()
    wv.add_argument(
        "--speeds",
        nargs="+",
        type=float,
        default=None,
        help="impact speeds [m/s] at each gravity, as given",
    )
    wv.add_argument(
        "--earth-speeds",
        nargs="+",
        type=float,
        default=None,
        help="Earth impact speeds [m/s], Froude-scaled to each gravity, v sqrt(g/g_E): the paper's "
        f"convention (default: {min(drft.PAPER_SPEEDS):g} to {max(drft.PAPER_SPEEDS):g}, "
        f"{len(drft.PAPER_SPEEDS)} speeds)",
    )
    wv.add_argument(
        "--froude", nargs="+", type=float, default=None, help="Froude numbers (the same at every gravity)"
    )
    w.add_argument(
        "--angles",
        nargs="+",
        type=float,
        default=None,
        help=f"impact angles [deg] (default: {min(drft.PAPER_ANGLES):g} to {max(drft.PAPER_ANGLES):g}, "
        f"{len(drft.PAPER_ANGLES)} angles)",
    )
    w.add_argument(
        "--fast",
        action="store_true",
        help="stop each trajectory once its outcome is certain: faster, but run-out, loads and "
        "x_final are then those of where it stopped (run-out empty)",
    )
    w.add_argument(
        "--full",
        action="store_true",
        help="run every trajectory to rest, escape or t_max (the default since run-out is in every row)",
    )
    w.add_argument(
        "--no-sensitivity",
        action="store_true",
        help="skip the sensitivity runs (speed and angle changed by 1e-6; three times the work): "
        "the sensitive column is then empty",
    )
    w.add_argument(
        "--cohesion", nargs="+", type=float, default=[0.0], help="cohesive tractions [Pa] (default 0)"
    )
    w.add_argument(
        "--cohesion-scaling",
        default="none",
        choices=["none", "bond"],
        help="use cohesions as given at every gravity (none) or as Earth values Bond-scaled (bond)",
    )
    medium_args(w)
    escape_args(w)
    w.add_argument(
        "--draws",
        type=int,
        default=None,
        help="run every case over this many draws of the medium's parameters (--medium-spread) and "
        "write outcome probabilities per case to --out instead (a Brier score where the bundled DEM "
        "maps have the cell; name it *prob*.csv)",
    )
    w.add_argument(
        "--medium-spread",
        default=None,
        metavar="PARAM=REL,...",
        help="with --draws: log-normal relative spread of medium parameters, e.g. zeta=0.1,lam=0.2 "
        f"(among {', '.join(drft.SPREAD_PARAMETERS)}; each p drawn as p exp(REL z))",
    )
    w.add_argument("--seed", type=int, default=0, help="with --draws: seed of the draws (default 0)")
    w.add_argument("--out", type=Path, required=True, help="CSV file, one row per case")
    w.add_argument("--no-progress", action="store_true", help="no progress bar")


def _build() -> argparse.ArgumentParser:
    from . import _cli_dem, _cli_maps, _cli_study

    parser = _Parser(
        prog="drft", description="DRFT disc impacts into granular media, with cohesion, across gravities."
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_commands(sub)
    for module in (_cli_study, _cli_maps, _cli_dem):
        module.add_commands(sub)
    return parser


def _simulate(args) -> int:
    import drft

    from ._io import json_text, transaction, write_csv
    from .tables import FORCE_UNITS, TRAJECTORY_UNITS, summary, trajectory_frame

    out = out_file(args.out, "--out")
    plot = out_file(args.plot, "--plot")
    if plot is not None:
        figure_suffix(plot, "--plot")
    check_outputs([*(csv_outputs("--out", out) if out else []), *([("--plot", plot)] if plot else [])])
    g = drft.resolve_gravity(args.gravity)
    impactor, shape = body_from(args)
    body = impactor if shape is None else shape
    a = body.half_width  # the length unit of Fr and Bo_c
    with given_as("--froude", args.froude, ("speed",), "a Froude number v / sqrt(g a) > 0"):
        speed = drft.speed_from_froude(args.froude, g, a) if args.froude is not None else args.speed
        with given_as("--bond", args.bond, ("cohesion",), "a Bond number Bo_c > 0 (inf: none)"):
            cohesion = cohesion_from_bond(args.bond, g, body) if args.bond is not None else args.cohesion
            medium = medium_from(args, impactor, cohesion)
        with given_as("--dt", args.dt, ("dt",)):  # drft checks dt against the trajectory's duration
            traj = drft.simulate(
                gravity=g,
                speed=speed,
                angle_deg=args.angle,
                impactor=impactor,
                shape=shape,
                medium=medium,
                start=args.start,
                dt=args.dt,
                sensitivity=not args.no_sensitivity,
                **escape_from(args),
            )
    if traj.status == drft.Status.FAILED.label:
        raise FailedComputation("the solution became non-finite (NaN); no outcome")
    if traj.outcome == "unresolved" and traj.status == drft.Status.MAX_STEPS.label:
        print(
            f"drft: warning: the solver hit its step limit after {traj.n_steps} steps; outcome unresolved",
            file=sys.stderr,
        )
    envelope_warning([", ".join(traj.envelope)])
    fr = drft.froude(speed, g, a)
    with transaction():  # the table and the figure together, or neither
        if out is not None:
            units = {**TRAJECTORY_UNITS, **(FORCE_UNITS if args.forces else {})}
            write_csv(out, trajectory_frame(traj, forces=args.forces), units)
        if plot is not None:
            from ._io import save_figure
            from .figures import trajectory_panel, trajectory_table

            headless()
            fig = trajectory_panel(
                trajectory_table([traj], [traj.outcome]),
                shapes={traj.outcome: shape},
                title=(
                    f"{drft.gravity_name(g)}, Fr {fr:.3g}, {args.angle:g} deg, c = {medium.cohesion:.3g} Pa"
                ),
            )
            save_figure(fig, plot, dpi=150)
    obs = traj.observables
    info = {
        "gravity": g,
        "speed": speed,
        "froude": fr,
        "angle_deg": args.angle,
        "cohesion": medium.cohesion,
        "shape": args.shape or "disc",
        "half_width": a,
        **summary(traj),
        "classifier": drft.CLASSIFIER_VERSION,
        "t_contact": obs.t_contact,
        "x_contact": obs.x_contact,
        "t_deepest": obs.t_deepest,
        "t_exit": obs.t_exit,
        "bottom_exit": obs.bottom_exit,
        "t_decided": obs.t_decided,
        "n_flights": obs.n_flights,
        "rows": len(traj.t),
    }
    if args.json:
        print(json_text(info))
        return 0
    print(f"outcome    {info['outcome']}  (terminal condition: {info['status']}, {info['n_steps']} steps)")
    print(
        f"impact     v = {speed:.6g} m/s (Fr {fr:.4g}) at {args.angle:g} deg, g = {g:g} m/s^2, "
        f"c = {medium.cohesion:g} Pa"
    )
    print(f"duration   {info['t_end']:.6g} s")
    body = "disc" if shape is None else type(shape).__name__.lower()
    print(
        f"max depth  {info['max_depth'] * 1e3:.4g} mm (deepest point of the {body} below the surface, exact)"
    )
    print(f"run-out    {_runout_text(traj)}")
    if traj.sensitive:
        print("sensitive  yes: a 1e-6 relative change of the speed or angle changes the outcome or run-out")
    elif traj.sensitive is None:
        print("sensitive  not checked (--no-sensitivity)")
    print(
        f"loads      peak force {traj.peak_force:.4g} N/m at t = {traj.observables.t_peak_force:.4g} s; "
        f"peak deceleration {traj.peak_deceleration:.4g} g (body), {traj.peak_deceleration_earth:.4g} g (Earth); "
        f"impulse ({info['impulse_x']:.4g}, {info['impulse_z']:.4g}) N s/m"
    )
    if obs.x_contact is not None and math.isfinite(obs.x_contact):
        print(
            f"contact    t = {obs.t_contact:.6g} s at x = {obs.x_contact:.6g} m (first contact, crater start)"
        )
    print(
        f"final      x = {info['x_final']:.6g} m, z = {info['z_final']:.6g} m, phi = {info['phi_final']:.4g} rad"
    )
    print(
        f"           u = {info['u_final']:.4g} m/s, w = {info['w_final']:.4g} m/s, "
        f"omega = {info['omega_final']:.4g} rad/s"
    )
    if out is not None:
        print(f"trajectory written to {out} ({len(traj.t)} rows)")
    if plot is not None:
        print(f"figure written to {plot}")
    return 0


def _runout_text(traj) -> str:
    """The run-out line of `drft simulate`: the distance and what it is measured to."""
    r = traj.runout
    landed = f", {traj.n_landings} flight(s) followed to landing" if traj.n_landings else ""
    if traj.ending == "escape-speed":
        return f"{r:.6g} m to the last take-off; escaped (faster than the escape speed){landed}"
    if traj.ending == "escape-height":
        return f"{r:.6g} m to the last take-off; escaped (flight above --escape-apex){landed}"
    if traj.ending == "bouncing":
        return f"unknown: still bouncing after {traj.n_landings} landings"
    if not math.isfinite(r):
        return f"unknown (terminal condition {traj.status})"
    where = "at rest" if traj.status == "rest" else f"at the end ({traj.status}, still moving)"
    body = "disc" if traj.shape is None else type(traj.shape).__name__.lower()
    return f"{r:.6g} m from first contact to the {body} {where}{landed}"


def _sweep(args) -> int:
    import drft

    from ._io import write_csv
    from .tables import SWEEP_UNITS, sweep_frame

    out = out_file(args.out, "--out")
    check_outputs(csv_outputs("--out", out))
    impactor, shape = body_from(args)
    medium = medium_from(args, impactor)
    if args.fast and args.full:
        raise drft.ParameterError("--fast", True, "not together with --full")
    if args.draws is None and args.medium_spread is not None:
        raise drft.ParameterError("--medium-spread", args.medium_spread, "only with --draws")
    grid = {
        k: v
        for k, v in (
            ("speeds", args.speeds),
            ("speeds_earth", args.earth_speeds),
            ("froudes", args.froude),
            ("angles_deg", args.angles),
        )
        if v is not None
    }
    if args.draws is not None:
        return _sweep_draws(args, out, impactor, shape, medium, grid)
    with progress_bar(not args.no_progress) as tick:
        df = sweep_frame(
            drft.sweep(
                args.gravity,
                args.cohesion,
                cohesion_scaling=args.cohesion_scaling,
                impactor=impactor,
                shape=shape,
                medium=medium,
                progress=tick,
                stop_when_decided=args.fast,
                sensitivity=not (args.no_sensitivity or args.fast),
                **escape_from(args),
                **grid,
            )
        )
    envelope_warning(list(df["envelope"]), len(df))
    write_csv(out, df, SWEEP_UNITS)
    counts = df.groupby(["gravity", "cohesion"])["outcome"].value_counts().unstack(fill_value=0)
    print(counts.to_string())
    n_sens = int((df["sensitive"] == 1).sum())
    if n_sens:
        print(f"{n_sens} sensitive case(s): outcome or run-out flips under a 1e-6 change of speed or angle")
    print(f"{len(df)} cases written to {out}")
    return 0


def _spread(text: str | None) -> dict[str, float]:
    """--medium-spread PARAM=REL,... as {parameter: rel}."""
    import drft

    out = {}
    for item in (text or "").split(","):
        if not item.strip():
            continue
        name, eq, rel = item.partition("=")
        try:
            value = float(rel)
        except ValueError:
            value = None
        if not eq or value is None:
            raise drft.ParameterError(
                "--medium-spread", item, "PARAM=REL items separated by commas, REL a number"
            )
        out[name.strip()] = value
    return out


def _sweep_draws(args, out: Path, impactor, shape, medium, grid: dict) -> int:
    """`drft sweep --draws`: outcome probabilities per case (`drft.sweep_draws`)."""
    import dem_reference as dem
    import drft

    from ._io import write_csv
    from .compare import dem_map_frame
    from .tables import DRAWS_UNITS, draws_frame

    res = drft.sweep_draws(
        args.draws,
        spread=_spread(args.medium_spread),
        seed=args.seed,
        gravities=args.gravity,
        cohesions=args.cohesion,
        cohesion_scaling=args.cohesion_scaling,
        impactor=impactor,
        shape=shape,  # the library refuses a shape: --draws runs the disc
        medium=medium,
        **escape_from(args),
        **grid,
    )
    df = draws_frame(res, dem_map_frame(dem.load_reference(dem.DATA_DIR)))
    write_csv(out, df, DRAWS_UNITS)
    scored = df[df["n_dem"] > 0]
    if len(scored):
        print(
            f"Brier score against the bundled DEM maps: {scored['brier'].mean():.3f} (mean of {len(scored)} cells)"
        )
    print(f"{len(df)} cases x {args.draws} draws: outcome probabilities written to {out}")
    return 0


#: Library parameter names and the flags that set them, per subcommand.
FLAGS = {
    "simulate": {
        **MEDIUM_FLAGS,
        "gravity": "--gravity",
        "speed": "--speed",
        "froude": "--froude",
        "angle_deg": "--angle",
        "cohesion": "--cohesion",
        "bond": "--bond",
        "dt": "--dt",
        "start": "--start",
    },
    "sweep": {
        **MEDIUM_FLAGS,
        "gravity": "--gravity",
        "gravities": "--gravity",
        "speed": "--speeds",
        "speeds": "--speeds",
        "speed_earth": "--earth-speeds",
        "speeds_earth": "--earth-speeds",
        "froude": "--froude",
        "froudes": "--froude",
        "angle_deg": "--angles",
        "angles_deg": "--angles",
        "cohesion": "--cohesion",
        "cohesions": "--cohesion",
        "cohesion_scaling": "--cohesion-scaling",
        "n_draws": "--draws",
        "medium_spread": "--medium-spread",
        "seed": "--seed",
    },
}

#: What is true of the outputs when SIGINT or SIGTERM stops a subcommand.
_INTERRUPTED = {
    "simulate": "nothing was written",
    "sweep": "nothing was written (the table is written whole at the end)",
    "scaling": "nothing was written",
    "fit": "nothing was written",
    "map": "nothing was written (the figure and tables are put in place together at the end)",
    "contours": "nothing was written (the figures and tables are put in place together at the end)",
    "reproduce": "files already written are complete; the others and report.md were not written",
    "dem": (
        "stages that finished are kept in the stage cache, stopped long impacts at their last checkpoint "
        "(rerun the same command to continue); nothing was exported"
    ),
}


def _dem_error():
    try:
        from dem_reference import DemError
    except ImportError:  # pragma: no cover - dem_reference ships with drft
        return ()
    return (DemError,)


#: Seconds a stopped command gets to end on its own before the process is ended: a DEM
#: command stops its LAMMPS workers (each gets 10 s) and closes its Dask cluster.
_GRACE = {"dem": 30.0}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 1 failed computation or output not
    written, 2 bad input, 130/143 stopped by SIGINT/SIGTERM, 141 stdout a closed pipe)."""
    from . import _cli_dem, _cli_maps, _cli_study
    from ._cli_common import run_command

    parser = _build()
    try:
        args = parser.parse_args(argv)
    except _UsageError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help
        return int(exc.code or 0)
    _enable_compile_cache()
    handlers = {
        "simulate": _simulate,
        "sweep": _sweep,
        **_cli_study.HANDLERS,
        **_cli_maps.HANDLERS,
        **_cli_dem.HANDLERS,
    }
    flags = {**FLAGS, **_cli_study.FLAGS, **_cli_maps.FLAGS, **_cli_dem.FLAGS}.get(args.command, {})
    return run_command(
        handlers[args.command],
        args,
        flags=flags,
        stopped=_INTERRUPTED.get(args.command, "outputs may be missing"),
        grace=_GRACE.get(args.command, 0.5),
        failures=_dem_error(),
    )


if __name__ == "__main__":
    sys.exit(main())
