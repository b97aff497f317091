"""The `drft` command line: parses arguments and calls library functions, nothing more.

Bad input gets one line naming the parameter, its value and the accepted range, and exit
code 2; no traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse prints usage + message)
        raise _UsageError(f"{self.prog}: error: {message}")


class _UsageError(Exception):
    pass


def _enable_compile_cache() -> None:
    import jax

    cache = Path(os.environ.get("DRFT_JAX_CACHE", Path.home() / ".cache" / "drft" / "jax"))
    try:
        cache.mkdir(parents=True, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", str(cache))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    except (OSError, AttributeError):  # a read-only home only costs compile time
        pass


def _medium_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--alpha-model", default="li2013", choices=["li2013", "normal"],
                   help="quasi-static resistive model (default li2013)")
    p.add_argument("--zeta", type=float, default=None,
                   help="alpha scale at Earth gravity [N/m^3] (default: vertical plate alpha_x = 1.12 N/cm^3)")
    p.add_argument("--lam", type=float, default=0.9, help="inertial shape factor lambda [-] (default 0.9)")
    p.add_argument("--packing", type=float, default=0.82, help="packing fraction in (0, 1) (default 0.82)")
    p.add_argument("--radius", type=float, default=None, help="impactor radius [m] (default 7.58e-3)")
    p.add_argument("--density", type=float, default=None, help="impactor and grain density [kg/m^3] (default 2600)")


def _build() -> argparse.ArgumentParser:
    parser = _Parser(prog="drft", description="DRFT disc impacts into granular media, with cohesion, across gravities.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("simulate", help="one impact", description="Integrate one impact and print its summary.")
    s.add_argument("--gravity", default="earth", help="earth, moon, bennu or g in m/s^2 (default earth)")
    sp = s.add_mutually_exclusive_group(required=True)
    sp.add_argument("--speed", type=float, help="impact speed [m/s]")
    sp.add_argument("--froude", type=float, help="Froude number v / sqrt(g a) [-]")
    s.add_argument("--angle", type=float, required=True, help="impact angle from the horizontal [deg], in (0, 90]")
    sc = s.add_mutually_exclusive_group()
    sc.add_argument("--cohesion", type=float, help="cohesive traction c [Pa] (default 0)")
    sc.add_argument("--bond", type=float, help="Bond number rho g a / c [-] (inf: cohesionless)")
    s.add_argument("--start", default="release", choices=["release", "contact"],
                   help="start 2 cm above the surface (release) or at first contact")
    _medium_args(s)
    s.add_argument("--out", type=Path, help="write the trajectory as CSV t,x,z,phi,u,w,omega (SI)")
    s.add_argument("--dt", type=float, default=None,
                   help="output time step [s] (default: 401 rows over the trajectory's own duration)")
    s.add_argument("--plot", type=Path, default=None, help="draw the trajectory to this figure file (png, pdf, svg)")
    s.add_argument("--json", action="store_true", help="print one JSON object instead of text")

    w = sub.add_parser("sweep", help="a behaviour-map grid (default: the paper's)",
                       description="Speeds x angles per gravity and cohesion (default: the paper's 13 Earth speeds, "
                                   "Froude-scaled, x 11 angles); each trajectory stops once its outcome is certain.")
    w.add_argument("--gravity", nargs="+", default=["earth", "moon", "bennu"], help="gravities (names or m/s^2)")
    wv = w.add_mutually_exclusive_group()
    wv.add_argument("--speeds", nargs="+", type=float, default=None,
                    help="Earth impact speeds [m/s], Froude-scaled to each gravity (default: 1.0 to 7.0 step 0.5)")
    wv.add_argument("--froude", nargs="+", type=float, default=None, help="Froude numbers (the same at every gravity)")
    w.add_argument("--angles", nargs="+", type=float, default=None,
                   help="impact angles [deg] (default: 20 to 70 step 5)")
    w.add_argument("--full", action="store_true",
                   help="run every trajectory to rest, escape or t_max (x_final, t_end then mean the end)")
    w.add_argument("--cohesion", nargs="+", type=float, default=[0.0], help="cohesive tractions [Pa]")
    w.add_argument("--cohesion-scaling", default="none", choices=["none", "bond"],
                   help="use cohesions as given at every gravity (none) or as Earth values Bond-scaled (bond)")
    _medium_args(w)
    w.add_argument("--out", type=Path, required=True, help="CSV file, one row per case")
    w.add_argument("--no-progress", action="store_true", help="no progress bar")

    from . import cli_more

    cli_more.add_commands(sub)
    return parser


def _impactor_medium(args):
    import drft

    imp_kw = {k: v for k, v in (("radius", args.radius), ("density", args.density)) if v is not None}
    impactor = drft.Impactor(**imp_kw)
    medium = drft.Medium(
        grain_density=impactor.density, packing=args.packing, lam=args.lam, alpha_model=args.alpha_model,
        zeta=args.zeta,
    )
    return impactor, medium


def _simulate(args) -> int:
    import equinox as eqx

    import drft

    from .tables import TRAJECTORY_UNITS, summary, trajectory_frame

    g = drft.resolve_gravity(args.gravity)
    impactor, medium = _impactor_medium(args)
    if args.froude is not None:
        speed = drft.speed_from_froude(drft._errors.check_positive("froude", args.froude), g, impactor.radius)
    else:
        speed = args.speed
    if args.bond is not None:
        if not (args.bond > 0):
            raise drft.ParameterError("bond", args.bond, "> 0 (inf for no cohesion)")
        cohesion = drft.traction_from_bond(args.bond, g, impactor.radius, impactor.density)
    else:
        cohesion = 0.0 if args.cohesion is None else args.cohesion
    medium = eqx.tree_at(lambda m: m.cohesion, medium, cohesion)
    drft.Medium.__check_init__(medium)
    traj = drft.simulate(gravity=g, speed=speed, angle_deg=args.angle, impactor=impactor, medium=medium,
                         start=args.start, dt=args.dt)
    if traj.status == "failed":
        from .cli_more import FailedComputation

        raise FailedComputation("the solution became non-finite (NaN); no outcome")
    if traj.outcome == "unresolved" and traj.status == "max_steps":
        print(f"drft: warning: the solver hit its step limit after {traj.n_steps} steps; outcome unresolved",
              file=sys.stderr)
    if args.out is not None:
        from ._io import write_csv

        write_csv(args.out, trajectory_frame(traj), TRAJECTORY_UNITS)
    if args.plot is not None:
        from .cli_more import plot_trajectories

        plot_trajectories([traj], [f"{traj.outcome}"], args.plot, title=(
            f"{drft.gravity_name(g)}, Fr {drft.froude(speed, g, impactor.radius):.3g}, {args.angle:g} deg, "
            f"c = {cohesion:.3g} Pa"))
    obs = traj.observables
    info = {"gravity": g, "speed": speed, "froude": drft.froude(speed, g, impactor.radius), "angle_deg": args.angle,
            "cohesion": cohesion, **summary(traj), "classifier": drft.CLASSIFIER_VERSION,
            "t_contact": obs.t_contact, "x_contact": obs.x_contact, "t_deepest": obs.t_deepest,
            "t_exit": obs.t_exit, "bottom_exit": obs.bottom_exit, "t_decided": obs.t_decided,
            "n_flights": obs.n_flights, "rows": len(traj.t)}
    info = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in info.items()}
    if args.json:
        print(json.dumps(info))
    else:
        print(f"outcome    {info['outcome']}  (terminal condition: {info['status']}, {info['n_steps']} steps)")
        print(f"impact     v = {speed:.6g} m/s (Fr {info['froude']:.4g}) at {args.angle:g} deg, g = {g:g} m/s^2, c = {cohesion:g} Pa")
        print(f"duration   {info['t_end']:.6g} s")
        print(f"max depth  {info['max_depth'] * 1e3:.4g} mm (deepest point of the disc below the surface, exact)")
        if info["x_contact"] is not None:
            print(f"contact    t = {obs.t_contact:.6g} s at x = {obs.x_contact:.6g} m (first contact, crater start)")
        print(f"final      x = {info['x_final']:.6g} m, z = {info['z_final']:.6g} m, phi = {info['phi_final']:.4g} rad")
        print(f"           u = {info['u_final']:.4g} m/s, w = {info['w_final']:.4g} m/s, omega = {info['omega_final']:.4g} rad/s")
        if args.out is not None:
            print(f"trajectory written to {args.out} ({len(traj.t)} rows)")
        if args.plot is not None:
            print(f"figure written to {args.plot}")
    return 0


def _sweep(args) -> int:
    from ._io import write_csv
    from .tables import SWEEP_UNITS, run_sweep

    impactor, medium = _impactor_medium(args)
    grid = {}
    if args.speeds is not None:
        grid["speeds_earth"] = args.speeds
    if args.froude is not None:
        grid["froudes"] = args.froude
    if args.angles is not None:
        grid["angles_deg"] = args.angles
    df = run_sweep(args.gravity, args.cohesion, cohesion_scaling=args.cohesion_scaling, impactor=impactor,
                   medium=medium, progress=not args.no_progress, stop_when_decided=not args.full, **grid)
    write_csv(args.out, df, SWEEP_UNITS)
    counts = df.groupby(["gravity", "cohesion"])["outcome"].value_counts().unstack(fill_value=0)
    print(counts.to_string())
    print(f"{len(df)} cases written to {args.out}")
    return 0


def _dem_error():
    try:
        from dem_reference import DemError
    except ImportError:  # pragma: no cover - dem_reference ships with drft
        return ()
    return DemError


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 1 failed computation, 2 bad input)."""
    from drft import ParameterError

    parser = _build()
    try:
        args = parser.parse_args(argv)
    except _UsageError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help
        return int(exc.code or 0)
    _enable_compile_cache()
    handlers = {"simulate": _simulate, "sweep": _sweep}
    from . import cli_more

    handlers.update(cli_more.HANDLERS)
    try:
        return handlers[args.command](args)
    except ParameterError as exc:
        print(f"drft: error: {exc}", file=sys.stderr)
        return 2
    except (cli_more.FailedComputation, _dem_error()) as exc:
        print(f"drft: failed: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("drft: interrupted (completed stages are kept)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())


