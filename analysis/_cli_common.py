"""What the `drft` subcommands share: the error types, the medium options, flag names.

Handlers parse and call library functions. Errors name the command-line flag: a library
`ParameterError` about `angle_deg` is shown as `--angle` (`as_flag`), and values that the
command line turns into others (a Froude number into a speed, a Bond number into a
cohesion) are checked by the library function that converts them, under their own name.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import drft
from drft import ParameterError

__all__ = [
    "FailedComputation",
    "as_flag",
    "medium_args",
    "impactor_from",
    "medium_from",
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
    "density": "--density",
    "grain_density": "--density",
}


class FailedComputation(RuntimeError):
    """A computation failed (a LAMMPS error, a non-finite solution); the CLI exits 1 with this message."""


def as_flag(exc: ParameterError, flags: dict[str, str]) -> ParameterError:
    """`exc` with its parameter named by its command-line flag, where `flags` has one."""
    flag = flags.get(exc.name)
    if flag is None or type(exc) is not ParameterError:
        return exc
    return ParameterError(flag, exc.value, exc.accepted)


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
        help=f"impactor and grain density [kg/m^3] (default {imp.density:g})",
    )


def _given(args, names) -> dict:
    return {k: getattr(args, k) for k in names if getattr(args, k, None) is not None}


def impactor_from(args) -> drft.Impactor:
    """The impactor of the options (library defaults where not given)."""
    return drft.Impactor(**_given(args, ("radius", "density")))


def medium_from(args, impactor: drft.Impactor, cohesion: float | None = None) -> drft.Medium:
    """The medium of the options: grains of the impactor's density (library defaults where not given)."""
    kw = _given(args, ("packing", "lam", "zeta", "alpha_model"))
    if cohesion is not None:
        kw["cohesion"] = cohesion
    return drft.Medium(grain_density=impactor.density, **kw)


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

            self.bar = tqdm(total=total, unit="traj", desc=self.desc)
        self.bar.total = total
        self.bar.n = done
        self.bar.refresh()

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.close()
