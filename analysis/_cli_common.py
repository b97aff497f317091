"""What the `drft` subcommands share: the error and exit policy, the medium options, flag names.

Handlers parse and call library functions. `run_command` runs one and turns what it
raises into an exit code and one line: 2 for bad input, 1 for a failed computation or an
output that could not be written (`analysis._io.OutputError`, a full disk), 130/143 when
stopped by SIGINT/SIGTERM (`analysis._entry.stop_policy`), 141 quietly when stdout is a
closed pipe (`drft ... | head -1`).

Errors name the command-line flag: a library `ParameterError` about `angle_deg` is shown as
`--angle` (`as_flag`), and a value the command line turns into another (a Bond number into
a cohesion, `given_as`) is refused under the flag the user typed, with the value typed.
Outputs are checked before anything is computed: each path can be created
(`out_file`, `out_folder`, `check_outputs`) and none replaces an input or another output.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import math
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import drft
from drft import ParameterError

__all__ = [
    "FailedComputation",
    "run_command",
    "as_flag",
    "given_as",
    "check_outputs",
    "csv_outputs",
    "csv_inputs",
    "medium_args",
    "impactor_from",
    "parse_shape",
    "body_from",
    "SHAPE_FORM",
    "BOND_HELP",
    "cohesion_from_bond",
    "medium_from",
    "escape_from",
    "escape_args",
    "envelope_warning",
    "out_file",
    "out_folder",
    "count",
    "figure_suffix",
    "headless",
    "progress_bar",
    "MEDIUM_FLAGS",
    "FIGURE_FORMATS",
]

#: Figure formats the command line writes.
FIGURE_FORMATS = ("png", "pdf", "svg")

#: Library parameter names of the medium and impactor options, and their flags.
MEDIUM_FLAGS = {
    "alpha_model": "--alpha-model",
    "zeta": "--zeta",
    "lam": "--lam",
    "packing": "--packing",
    "radius": "--radius",
    "density": "--impactor-density",
    "mass": "--impactor-mass",
    "inertia": "--impactor-inertia",
    "shape": "--shape",
    "grain_density": "--density",
    "escape_speed": "--escape-speed",
    "friction_angle_deg": "--friction-angle",
    "pull_off": "--pull-off",
    "surface_rise": "--surface-rise",
    "drag_depth": "--drag-depth",
    "static_weakening": "--static-weakening",
    "bulk_density": "--bulk-density",
    "cohesion_mc": "--mc-cohesion",
    "escape_apex": "--escape-apex",
}


class FailedComputation(RuntimeError):
    """A computation failed (a LAMMPS error, a non-finite solution); the CLI exits 1 with this message."""


def as_flag(exc: ParameterError, flags: dict[str, str]) -> ParameterError:
    """`exc` with its parameter named by its command-line flag, where `flags` has one."""
    flag = flags.get(exc.name)
    if flag is None or type(exc) is not ParameterError:
        return exc
    return ParameterError(flag, exc.value, exc.accepted)


@contextlib.contextmanager
def given_as(flag: str, typed, names: Sequence[str], what: str | None = None) -> Iterator[None]:
    """Refusals of the library parameters `names`, computed from `flag`, shown as `flag` with the value typed.

    Arguments:
        flag: the option the user typed (`--bond`).
        typed: the value typed there.
        names: the library parameters computed from it (`cohesion`).
        what: what the flag accepts, in words; None keeps the library's accepted range
            (the library checks the flag's own quantity under another name, as `dt`).

    A flag not given (`typed` None) changes nothing.
    """
    if typed is None:
        yield
        return
    try:
        yield
    except ParameterError as exc:
        if exc.name not in names or type(exc) is not ParameterError:
            raise
        accepted = (
            exc.accepted
            if what is None
            else f"{what}: it gives {exc.name} = {exc.value!r}, outside {exc.accepted}"
        )
        raise ParameterError(flag, typed, accepted) from None


def _line(text: str) -> None:
    try:
        print(text, file=sys.stderr)
    except (OSError, ValueError):  # stderr closed too: nothing left to tell
        pass


def _quiet_stdout() -> None:
    from ._entry import _quiet_stdout as quiet

    quiet()


def run_command(
    handler: Callable[[argparse.Namespace], int],
    args: argparse.Namespace,
    *,
    flags: dict[str, str],
    stopped: str = "nothing was written",
    grace: float = 1.0,
    failures: tuple[type[BaseException], ...] = (),
) -> int:
    """Run one subcommand under the command line's error, signal and pipe policy; its exit code.

    Arguments:
        handler: the subcommand; returns its exit code.
        args: its parsed options.
        flags: library parameter names and the flags that set them (`as_flag`).
        stopped: what is true of the outputs when SIGINT/SIGTERM stop it.
        grace: seconds it gets to stop before the process is ended (`analysis._entry`).
        failures: more exception types that are a failed computation (exit 1, their message).

    Returns:
        0 done; 2 bad input (`ParameterError`, one line naming the flag); 1 a failed
        computation or an output that could not be written (one line); 130/143 stopped by
        SIGINT/SIGTERM; 141 stdout is a closed pipe (nothing printed).
    """
    from ._entry import exit_code, stop_policy
    from ._io import OutputError

    with stop_policy(stopped, grace) as policy:
        try:
            return handler(args)
        except ParameterError as exc:
            _line(f"drft: error: {as_flag(exc, flags)}")
            return 2
        except (FailedComputation, *failures) as exc:
            _line(f"drft: failed: {exc}")
            return 1
        except KeyboardInterrupt as exc:
            policy.tell(exit_code(exc) - 128)
            return exit_code(exc)
        except BrokenPipeError:
            _quiet_stdout()
            return 141
        except OutputError as exc:
            _line(f"drft: failed: {exc}; nothing was written")
            return 1
        except OSError as exc:
            if exc.errno == errno.EPIPE:
                _quiet_stdout()
                return 141
            where = f" ({exc.filename})" if exc.filename else ""
            _line(f"drft: failed: {exc.strerror or exc}{where}")
            return 1


def count(flag: str, value: int | None, lo: int = 1) -> int | None:
    """An integer option checked: >= lo (None passes)."""
    if value is not None and value < lo:
        raise ParameterError(flag, value, f"an integer >= {lo}")
    return value


def out_file(path: Path | None, flag: str) -> Path | None:
    """An output file checked before anything is computed (None passes)."""
    from ._io import check_output_path

    return None if path is None else check_output_path(path, parameter=flag)


def out_folder(path: Path | None, flag: str) -> Path | None:
    """An output folder checked before anything is computed (None passes)."""
    from ._io import check_output_path

    return None if path is None else check_output_path(path, parameter=flag, directory=True)


def csv_outputs(flag: str, path: Path) -> list[tuple[str, Path]]:
    """A CSV output and its units file, as `check_outputs` takes them."""
    from ._io import units_path

    return [(flag, path), (flag, units_path(path))]


def csv_inputs(flag: str, path: Path) -> list[tuple[str, Path]]:
    """A CSV input and its units file, as `check_outputs` takes them."""
    return csv_outputs(flag, path)


def check_outputs(outputs: Sequence[tuple[str, Path]], inputs: Sequence[tuple[str, Path]] = ()) -> None:
    """Check, before computing, every file a command will write: each can be created or
    replaced (`check_output_path`), and none replaces an input or another output.

    Arguments:
        outputs: (flag, path) of each file written, units files included (`csv_outputs`).
        inputs: (flag, path) of each file read.
    """
    from ._io import check_distinct, check_output_path

    for flag, path in outputs:
        check_output_path(path, parameter=flag)
    check_distinct(outputs, inputs)


def figure_suffix(path: Path, flag: str) -> Path:
    """A figure file whose suffix names a format the command line writes."""
    if path.suffix.lstrip(".").lower() not in FIGURE_FORMATS:
        raise ParameterError(
            flag, str(path), "a figure file ending in " + ", ".join(f".{f}" for f in FIGURE_FORMATS)
        )
    return path


def headless() -> None:
    """Draw without a display: the command line only writes figure files."""
    import matplotlib

    matplotlib.use("Agg")


def medium_args(p: argparse.ArgumentParser) -> None:
    """The impactor and medium options (defaults: the library's)."""
    m, imp = drft.Medium(), drft.Impactor()
    p.add_argument(
        "--alpha-model",
        default=m.alpha_model,
        choices=list(drft.ALPHA_MODELS),
        help=f"quasi-static resistive model (default {m.alpha_model})",
    )
    p.add_argument(
        "--zeta",
        type=float,
        default=None,
        help=f"alpha scale at Earth gravity [N/m^3] (default: vertical plate alpha_x = "
        f"{drft.PAPER_ALPHA_X / 1e6:g} N/cm^3)",
    )
    p.add_argument(
        "--lam", type=float, default=None, help=f"inertial shape factor lambda [-] (default {m.lam:g})"
    )
    p.add_argument(
        "--packing", type=float, default=None, help=f"packing fraction in (0, 1) (default {m.packing:g})"
    )
    p.add_argument("--radius", type=float, default=None, help=f"impactor radius [m] (default {imp.radius:g})")
    p.add_argument(
        "--density",
        type=float,
        default=None,
        help=f"grain material density of the medium [kg/m^3] (default {m.grain_density:g})",
    )
    # One of density and mass: the library lets the mass override the density, a user who
    # types both has made a mistake.
    mass = p.add_mutually_exclusive_group()
    mass.add_argument(
        "--impactor-density",
        type=float,
        default=None,
        help=f"impactor density [kg/m^3], independent of the grains' (default {imp.density:g}); "
        "mass per length density pi radius^2",
    )
    mass.add_argument(
        "--impactor-mass",
        type=float,
        default=None,
        help=f"impactor mass per unit length [kg/m] instead of --impactor-density (default {imp.mass:.6g})",
    )
    p.add_argument(
        "--impactor-inertia",
        type=float,
        default=None,
        help="impactor moment of inertia per unit length about its centre [kg m^2/m], in (0, mass "
        "radius^2] (a thin ring is the upper bound; default mass radius^2 / 2, a uniform disc; "
        "with --shape: in (0, mass x (largest distance from the centre)^2], default the uniform shape's)",
    )

    p.add_argument(
        "--shape",
        default=None,
        help=f"impactor shape instead of the disc of --radius: {SHAPE_FORM}; its mass from "
        "--impactor-density or --impactor-mass, its inertia from --impactor-inertia (default: uniform)",
    )

    p.add_argument(
        "--friction-angle",
        type=float,
        default=None,
        help="soil internal friction angle [deg]: alpha from the 3D-RFT scaling with --bulk-density "
        "(drft.medium_from_soil; instead of --zeta, --packing)",
    )
    p.add_argument(
        "--bulk-density", type=float, default=None, help="soil bulk density [kg/m^3] (with --friction-angle)"
    )
    p.add_argument(
        "--pull-off",
        type=float,
        default=None,
        help="model form: submerged elements leaving the grains are held by a pull-off stress of this "
        "multiple of the cohesion [-] (default: none, the paper's model)",
    )
    p.add_argument(
        "--surface-rise",
        type=float,
        default=None,
        help="model form: the free surface rises by this [-] x the lowest point's depth x |v|^2 / (2 g a), "
        "a the radius or the --shape half-width (default: none, the paper's fixed surface)",
    )
    p.add_argument(
        "--drag-depth",
        type=float,
        default=None,
        help="model form: the inertial drag of an element at depth d is (lam + this [-] x d / a) "
        "rho_c (v.n)^2, a the radius (default: none, the paper's depth-independent lambda)",
    )
    p.add_argument(
        "--static-weakening",
        type=float,
        default=None,
        help="model form: the quasi-static traction of an element moving at speed |v| is multiplied by "
        "exp(-this [-] x |v| / sqrt(g a)), a the radius: the full bearing at rest (default: none, the "
        "paper's rate-independent alpha)",
    )
    p.add_argument(
        "--mc-cohesion",
        type=float,
        default=None,
        help="soil Mohr-Coulomb cohesion [Pa] (with --friction-angle): DRFT traction c / tan(phi)",
    )


def escape_args(p: argparse.ArgumentParser) -> None:
    """The options of flights followed to their landing (`drft.simulate`, `drft.sweep`)."""
    p.add_argument(
        "--escape-speed",
        type=float,
        default=None,
        help="the body's escape speed [m/s]: a disc leaving the surface this fast has escaped "
        "(default: none; drft.BODIES[name].escape_speed for the small bodies)",
    )
    p.add_argument(
        "--escape-apex",
        type=float,
        default=None,
        help="a flight rising this high above the surface [m] has escaped (default: every flight "
        "is followed to its landing)",
    )


def escape_from(args) -> dict:
    """The escape options of `simulate` / `sweep` (None where not given)."""
    return {"escape_speed": args.escape_speed, "escape_apex": args.escape_apex}


def envelope_warning(cases: Sequence[str], total: int = 1) -> None:
    """One line on stderr when cases lie outside `drft.VALIDITY_ENVELOPE` (nothing otherwise)."""
    from drft._envelope import envelope_text

    outside = [c for c in cases if c]
    if not outside:
        return
    where = outside[0] if total == 1 else f"{len(outside)} of {total} cases, e.g. {outside[0]}"
    _line(
        f"drft: warning: outside the validity envelope ({where}); the model was compared against "
        f"{envelope_text()} only"
    )


def _given(args, names) -> dict:
    return {k: getattr(args, k) for k in names if getattr(args, k, None) is not None}


def impactor_from(args) -> drft.Impactor:
    """The impactor of the options (library defaults where not given; its density is
    `--impactor-density` or its mass `--impactor-mass`, independent of the grains'; its
    moment of inertia `--impactor-inertia`)."""
    kw = _given(args, ("radius",))
    for flag, name in (
        ("impactor_density", "density"),
        ("impactor_mass", "mass"),
        ("impactor_inertia", "inertia"),
    ):
        if getattr(args, flag, None) is not None:
            kw[name] = getattr(args, flag)
    return drft.Impactor(**kw)


#: What `--shape` accepts (`parse_shape`).
SHAPE_FORM = (
    "disc:R, ellipse:A,B (semi-axes along x, then z) or polygon:x1,z1,x2,z2,... (at least 3 "
    "vertices, convex, counter-clockwise, centroid at the origin), lengths in metres"
)
_SHAPE_SIZES = {
    "disc": "one number",
    "ellipse": "two numbers",
    "polygon": "an even count of at least 6 numbers",
}


def parse_shape(
    spec: str,
    *,
    density: float | None = None,
    mass: float | None = None,
    inertia: float | None = None,
    flag: str = "--shape",
):
    """The shape a `--shape` value names: `disc:R`, `ellipse:A,B`, `polygon:x1,z1,x2,z2,...` [m].

    The one parser of the option (`simulate`, `sweep`, `contours`).

    Arguments:
        spec: the value as typed (case of the kind ignored, spaces around numbers allowed).
        density, mass, inertia: the body's [kg/m^3], [kg/m], [kg m^2/m] (None: the
            library's default density, the uniform body's inertia).
        flag: the option named in errors.

    Returns:
        A `drft.Disc`, `drft.Ellipse` or `drft.Polygon`.

    Raises:
        drft.ParameterError: naming `flag`, the value as typed and `SHAPE_FORM` for a
            malformed value or one the shape refuses (a non-convex polygon, a negative
            radius); naming `density`, `mass` or `inertia` when one of those is refused.
    """
    kind, sep, rest = str(spec).partition(":")
    kind = kind.strip().lower()
    if not sep or kind not in _SHAPE_SIZES:
        raise ParameterError(flag, spec, SHAPE_FORM)
    try:
        numbers = [float(v) for v in rest.split(",")]
    except ValueError:
        raise ParameterError(
            flag, spec, f"{SHAPE_FORM}; {kind}: {_SHAPE_SIZES[kind]}, comma-separated"
        ) from None
    n = len(numbers)
    if {"disc": n != 1, "ellipse": n != 2, "polygon": n < 6 or n % 2}[kind]:
        raise ParameterError(flag, spec, f"{SHAPE_FORM}; {kind}: {_SHAPE_SIZES[kind]}, here {n}")
    body = {"density": drft.GRAIN_DENSITY if density is None else density, "mass": mass, "inertia": inertia}
    try:
        if kind == "disc":
            return drft.Disc(numbers[0], **body)
        if kind == "ellipse":
            return drft.Ellipse(numbers[0], numbers[1], **body)
        return drft.Polygon(list(zip(numbers[::2], numbers[1::2], strict=True)), **body)
    except ParameterError as exc:
        if exc.name in ("density", "mass", "inertia") or type(exc) is not ParameterError:
            raise
        raise ParameterError(flag, spec, f"{SHAPE_FORM}; here {exc.name}: {exc.accepted}") from None


def body_from(args) -> tuple[drft.Impactor, object]:
    """(impactor, shape) of the options: `--shape` parsed (`parse_shape`; a disc becomes its
    `drft.Impactor`, shape None), or the disc of `impactor_from` and shape None.

    Raises:
        drft.ParameterError: `--radius` with `--shape` (the shape gives the size), or as
            `parse_shape`.
    """
    spec = getattr(args, "shape", None)
    if spec is None:
        return impactor_from(args), None
    if getattr(args, "radius", None) is not None:
        raise ParameterError("--radius", args.radius, "not with --shape (the shape gives its size)")
    shape = parse_shape(
        spec,
        density=getattr(args, "impactor_density", None),
        mass=getattr(args, "impactor_mass", None),
        inertia=getattr(args, "impactor_inertia", None),
    )
    if isinstance(shape, drft.Disc):
        return shape.impactor, None
    return drft.Impactor(), shape


#: What `--bond` means (`simulate`, `contours`): the validity envelope's Bo_c (`drft.VALIDITY_ENVELOPE`).
BOND_HELP = (
    "Bond number Bo_c [-]: rho g a / c for the disc, m g / (pi h c) for a --shape of mass m and half-width h"
)


def cohesion_from_bond(bond: float, g: float, body) -> float:
    """The traction c [Pa] of a Bond number Bo_c [-] (`--bond`) for a body at gravity g [m/s^2].

    Bo_c as the validity envelope defines it (`drft.VALIDITY_ENVELOPE`): c = rho g a / Bo_c
    for the disc (`drft.Impactor`, radius a), c = m g / (pi h Bo_c) for a shape of mass m
    [kg/m] and half-width h [m], i.e. the disc's with the density m / (pi h^2) of the disc
    of radius h and the shape's mass (not the shape's own density m / area).

    Raises:
        ParameterError: Bo_c not > 0 (inf: 0 Pa), named `bond`.
    """
    if isinstance(body, drft.Impactor):  # the disc's own rho: its c stays bit-identical
        return drft.traction_from_bond(bond, g, body.half_width, body.density)
    h = body.half_width
    return drft.traction_from_bond(bond, g, h, body.mass / (math.pi * h**2))


def medium_from(args, impactor: drft.Impactor, cohesion: float | None = None) -> drft.Medium:
    """The medium of the options (library defaults where not given; grain density `--density`)."""
    if getattr(args, "friction_angle", None) is not None:
        return _soil_medium(args, cohesion)
    for flag in ("bulk_density", "mc_cohesion"):
        if getattr(args, flag, None) is not None:
            raise ParameterError(
                f"--{flag.replace('_', '-')}", getattr(args, flag), "only with --friction-angle"
            )
    kw = _given(args, ("packing", "lam", "zeta", "alpha_model", *drft.MEDIUM_FORMS))
    if getattr(args, "density", None) is not None:
        kw["grain_density"] = args.density
    if cohesion is not None:
        kw["cohesion"] = cohesion
    return drft.Medium(**kw)


def _soil_medium(args, cohesion: float | None) -> drft.Medium:
    """`drft.medium_from_soil` of --friction-angle, --bulk-density, --mc-cohesion."""
    import dataclasses

    for flag in ("zeta", "packing"):
        if getattr(args, flag, None) is not None:
            raise ParameterError(
                f"--{flag}", getattr(args, flag), "not with --friction-angle (it sets alpha)"
            )
    if args.bulk_density is None:
        raise ParameterError("--bulk-density", None, "a bulk density [kg/m^3] with --friction-angle")
    if args.mc_cohesion is not None and cohesion not in (None, 0.0):
        raise ParameterError("--mc-cohesion", args.mc_cohesion, "not with --cohesion or --bond")
    kw = {"lam": args.lam} if args.lam is not None else {}
    if args.density is not None:
        kw["grain_density"] = args.density
    m = drft.medium_from_soil(
        bulk_density=args.bulk_density,
        friction_angle_deg=args.friction_angle,
        cohesion_mc=args.mc_cohesion or 0.0,
        **kw,
    )
    m = dataclasses.replace(m, **_given(args, drft.MEDIUM_FORMS))
    return (
        m if cohesion is None or args.mc_cohesion is not None else dataclasses.replace(m, cohesion=cohesion)
    )


class progress_bar:  # noqa: N801 - used as a context manager, like open()
    """A tqdm bar for `drft.sweep(progress=...)`, created at the first tick.

    So a sweep refused before its first integration prints only its one error line.
    """

    def __init__(self, enabled: bool = True, desc: str = "sweep"):
        self.enabled, self.desc, self.bar = enabled, desc, None

    def __enter__(self):
        return self.tick if self.enabled else None

    def tick(self, done: int, total: int) -> None:
        if self.bar is None:
            from tqdm import tqdm

            from ._entry import progress_shown

            self.bar = tqdm(total=total, unit="traj", desc=self.desc)
            progress_shown(True)
        self.bar.total = total
        self.bar.n = done
        self.bar.refresh()

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            from ._entry import progress_shown

            self.bar.close()
            progress_shown(False)
